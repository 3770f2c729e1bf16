//! The cost of `tanh` on the flex backend (the C library's scalar `tanhf`) against the composite
//! form `serl_algos::nn::mlp::tanh` = 1 − 2/(e^{2x} + 1), and their largest difference:
//! `cargo run --release --example tanh_bench`.
use burn::tensor::{Tensor, TensorData};
fn main() {
    let d = serl_algos::nn::device();
    let n = 65536 * 64;
    let v: Vec<f32> = (0..n)
        .map(|i| ((i % 1000) as f32 - 500.0) / 100.0)
        .collect();
    let x = Tensor::<2>::from_data(TensorData::new(v, [65536, 64]), &d);
    let exact = x.clone().tanh().into_data().try_to_vec::<f32>().unwrap();
    let fast = serl_algos::nn::mlp::tanh(x.clone())
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let worst = exact
        .iter()
        .zip(&fast)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    println!("max |tanhf − composite| = {worst:e}");
    for _ in 0..2 {
        let t = std::time::Instant::now();
        let y = x.clone().tanh();
        let _ = y.into_data();
        println!(
            "tanh {:?} ns/elem",
            t.elapsed().as_nanos() as f64 / n as f64
        );
        let t = std::time::Instant::now();
        let y = ((x.clone() * 2.0).exp() + 1.0).recip() * (-2.0) + 1.0;
        let _ = y.into_data();
        println!(
            "composite {:?} ns/elem",
            t.elapsed().as_nanos() as f64 / n as f64
        );
        let t = std::time::Instant::now();
        let y = x.clone().exp();
        let _ = y.into_data();
        println!("exp {:?} ns/elem", t.elapsed().as_nanos() as f64 / n as f64);
        let t = std::time::Instant::now();
        let y = x.clone() * 2.0 + 1.0;
        let _ = y.into_data();
        println!(
            "affine {:?} ns/elem",
            t.elapsed().as_nanos() as f64 / n as f64
        );
    }
}
