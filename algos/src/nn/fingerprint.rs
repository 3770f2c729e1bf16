//! A fingerprint of this machine's floating-point arithmetic as the networks do it.
//!
//! The same seed gives the same numbers on the same machine, not on every machine: `gemm` picks its
//! kernels by the CPU's instruction sets (AVX-512 where present, AVX2 otherwise) and its blocking by
//! the CPU's cache sizes, and both change the order of the sums in a matrix product. A Wocar-PPO π_0
//! trained from one seed on a CPU with AVX-512 and on one without is two different policies (Ant-v5
//! seed 0: J_0 1,790 and 1,044). [`arithmetic_fingerprint`] hashes the bits of a fixed set of
//! products through the paths training takes — `nn::dense` forward and backward (gemm) at batch sizes
//! from 1 to 2,048, burn's flex matmul, tanh — so that two machines with the same fingerprint
//! are expected to reproduce each other's runs bit for bit, and two with different ones are not.
//! It is a check, not a proof: a path it does not exercise could still differ.
use super::{Activation, Dense, MlpConfig, Tape, device};
use burn::tensor::{Tensor, TensorData};
use rand::SeedableRng;
use rand::rngs::StdRng;

/// FNV-1a over the bits of `values`, continuing from `h`.
fn hash(mut h: u64, values: &[f32]) -> u64 {
    for v in values {
        for b in v.to_bits().to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

/// A hash of the exact results of fixed network passes on this machine (module doc); printed as
/// 16 hex digits by [`arithmetic_fingerprint_hex`].
pub fn arithmetic_fingerprint() -> u64 {
    let dev = device();
    let mut h = 0xcbf2_9ce4_8422_2325;
    for (sizes, act) in [
        (vec![11, 64, 64, 3], Activation::Tanh),
        (vec![105, 256, 256, 8], Activation::Relu),
    ] {
        let mlp = MlpConfig::new(sizes.clone(), act).init(&dev, &mut StdRng::seed_from_u64(7));
        let net = Dense::from_mlp(&mlp);
        let (i, o) = (sizes[0], sizes[sizes.len() - 1]);
        for rows in [1usize, 64, 256, 2048] {
            let x: Vec<f32> = (0..rows * i)
                .map(|k| ((k * 7919) % 2001) as f32 / 1000.0 - 1.0)
                .collect();
            let mut tape = Tape::default();
            net.forward_tape(&x, rows, &mut tape);
            h = hash(h, tape.output());
            let dy: Vec<f32> = tape.output().iter().map(|y| 0.01 * y).collect();
            let mut grads = net.zeros_like();
            let dx = net.backward(&tape, &dy, Some(&mut grads), true);
            h = hash(h, &dx.unwrap_or_default());
            for g in grads.params() {
                h = hash(h, g);
            }
            let t = Tensor::<2>::from_data(TensorData::new(x, [rows, i]), &dev);
            let y = mlp
                .forward(t)
                .into_data()
                .try_to_vec::<f32>()
                .unwrap_or_default();
            debug_assert_eq!(y.len(), rows * o);
            h = hash(h, &y);
        }
    }
    h
}

/// [`arithmetic_fingerprint`] as 16 hex digits.
pub fn arithmetic_fingerprint_hex() -> String {
    format!("{:016x}", arithmetic_fingerprint())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fingerprint_is_stable_within_a_process_and_sees_a_changed_bit() {
        assert_eq!(arithmetic_fingerprint(), arithmetic_fingerprint());
        assert_ne!(
            hash(1, &[1.0]),
            hash(1, &[f32::from_bits(1.0f32.to_bits() + 1)])
        );
    }
}
