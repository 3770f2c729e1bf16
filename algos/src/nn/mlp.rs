//! A multi-layer perceptron with run-time sizes.
use burn::module::{Module, Param};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use nalgebra::DMatrix;
use rand::Rng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Hidden-layer activation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    Tanh,
    Relu,
}

/// Weight initialisation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Init {
    /// burn's default (uniform ±1/√fan_in, as PyTorch's `nn.Linear`).
    Default,
    /// Orthogonal weights with gain √2 on hidden layers and `output_gain` on the last, zero biases
    /// (CleanRL's `layer_init`, used by its PPO).
    Orthogonal,
}

/// What an [`Mlp`] is made of.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Layer widths, input first, output last: `[17, 64, 64, 6]`.
    pub sizes: Vec<usize>,
    pub activation: Activation,
    pub init: Init,
    /// Gain of the output layer under orthogonal init (CleanRL: 0.01 for the policy mean, 1 for values).
    pub output_gain: f64,
}

impl MlpConfig {
    pub fn new(sizes: Vec<usize>, activation: Activation) -> Self {
        Self {
            sizes,
            activation,
            init: Init::Default,
            output_gain: 1.0,
        }
    }
    pub fn orthogonal(mut self, output_gain: f64) -> Self {
        self.init = Init::Orthogonal;
        self.output_gain = output_gain;
        self
    }
    /// Builds the network on `device`, drawing the initial weights from `rng` (so that the same
    /// seed gives the same network, whatever else runs in the process).
    pub fn init(&self, device: &Device, rng: &mut StdRng) -> Mlp {
        self.init_with(device, rng)
    }
    /// [`init`](Self::init) with any generator (training loops use ChaCha12 directly, whose
    /// position can be checkpointed).
    pub fn init_with(&self, device: &Device, rng: &mut impl Rng) -> Mlp {
        assert!(
            self.sizes.len() >= 2 && self.sizes.iter().all(|&s| s > 0),
            "an MLP needs an input and an output size, all positive"
        );
        let n = self.sizes.len() - 1;
        let layers = (0..n)
            .map(|k| {
                let (i, o) = (self.sizes[k], self.sizes[k + 1]);
                let (w, b): (Vec<f32>, Vec<f32>) = match self.init {
                    Init::Orthogonal => {
                        let gain = if k + 1 == n {
                            self.output_gain
                        } else {
                            2f64.sqrt()
                        };
                        (orthogonal(i, o, gain, rng), vec![0f32; o])
                    }
                    Init::Default => {
                        let k = 1.0 / (i as f64).sqrt();
                        let mut u = || rng.random_range(-k..k) as f32;
                        (
                            (0..i * o).map(|_| u()).collect(),
                            (0..o).map(|_| u()).collect(),
                        )
                    }
                };
                (w, b)
            })
            .collect::<Vec<_>>();
        Mlp::from_weights(&self.sizes, self.activation, layers, device)
    }
}

/// A (semi-)orthogonal `[rows, cols]` matrix times `gain` (Saxe et al. 2013, as `torch.nn.init.orthogonal_`):
/// the Q factor of a Gaussian matrix, with signs fixed by R's diagonal so the draw is uniform.
fn orthogonal(rows: usize, cols: usize, gain: f64, rng: &mut impl Rng) -> Vec<f32> {
    let (big, small) = (rows.max(cols), rows.min(cols));
    let g = DMatrix::from_fn(big, small, |_, _| {
        <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng)
    });
    let qr = g.qr();
    let (mut q, r) = (qr.q(), qr.r());
    for c in 0..small {
        if r[(c, c)] < 0.0 {
            q.column_mut(c).neg_mut();
        }
    }
    // q is big × small with orthonormal columns; lay it out as rows × cols.
    let mut out = vec![0f32; rows * cols];
    for a in 0..rows {
        for b in 0..cols {
            let v = if rows >= cols { q[(a, b)] } else { q[(b, a)] };
            out[a * cols + b] = (gain * v) as f32;
        }
    }
    out
}

/// tanh(x) = 1 − 2 / (e^{2x} + 1), as tensor operations. The flex backend evaluates `tanh` with
/// the C library's scalar `tanhf` (≈ 10–30 ns per element, a third of PPO's run time in a profile);
/// this form costs ≈ 5 ns (measured by `cargo run --release --example tanh_bench`). It saturates
/// to ±1 exactly for large |x| (e^{2x} = ∞ or 0) and differs from `tanhf` by ≤ 1.8e-7 absolute.
pub fn tanh(x: Tensor<2>) -> Tensor<2> {
    ((x * 2.0).exp() + 1.0).recip() * (-2.0) + 1.0
}

/// The network: Linear → activation → … → Linear (no activation on the output).
#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    #[module(skip)]
    pub activation: Activation,
}

impl Mlp {
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let n = self.layers.len();
        let mut h = x;
        for (k, l) in self.layers.iter().enumerate() {
            h = l.forward(h);
            if k + 1 < n {
                h = match self.activation {
                    Activation::Tanh => tanh(h),
                    Activation::Relu => relu(h),
                };
            }
        }
        h
    }
    /// The network of layer widths `sizes` with the given per-layer weights (`W` row-major
    /// `[in, out]`, `b`), as [`weights`](Self::weights) returns them.
    pub fn from_weights(
        sizes: &[usize],
        activation: Activation,
        layers: Vec<(Vec<f32>, Vec<f32>)>,
        device: &Device,
    ) -> Mlp {
        assert_eq!(layers.len() + 1, sizes.len(), "one (W, b) per layer");
        let layers = layers
            .into_iter()
            .zip(sizes.windows(2))
            .map(|((w, b), io)| {
                let (i, o) = (io[0], io[1]);
                assert!(
                    w.len() == i * o && b.len() == o,
                    "weights of an {i}→{o} layer"
                );
                let mut layer = LinearConfig::new(i, o).init(device);
                layer.weight =
                    Param::from_tensor(Tensor::<2>::from_data(TensorData::new(w, [i, o]), device));
                layer.bias = Some(Param::from_tensor(Tensor::<1>::from_data(
                    TensorData::new(b, [o]),
                    device,
                )));
                layer
            })
            .collect();
        Mlp { layers, activation }
    }
    /// Layer widths, input first.
    pub fn sizes(&self) -> Vec<usize> {
        let mut s = vec![self.layers[0].weight.val().dims()[0]];
        s.extend(self.layers.iter().map(|l| l.weight.val().dims()[1]));
        s
    }
    pub fn activation(&self) -> Activation {
        self.activation
    }
    /// Weights as plain vectors, per layer: (`W` row-major `[in, out]`, `b`).
    pub fn weights(&self) -> Vec<(Vec<f32>, Vec<f32>)> {
        self.layers
            .iter()
            .map(|l| {
                let w = l
                    .weight
                    .val()
                    .into_data()
                    .try_to_vec::<f32>()
                    .expect("f32 weights");
                let b = match &l.bias {
                    Some(b) => b.val().into_data().try_to_vec::<f32>().expect("f32 bias"),
                    None => vec![0.0; l.weight.val().dims()[1]],
                };
                (w, b)
            })
            .collect()
    }
    /// Forward pass on a batch together with the gradient of a loss with respect to the *input*,
    /// by hand-written backpropagation (no autodiff graph, no parameter gradients): `dl_dy` maps
    /// the output `y` to ∂L/∂y and the result is (y, ∂L/∂x). Used by the inner maximisations of
    /// Wocar-PPO (worst actions for Q, SGLD states for the policy) and by Lapse's attacks, where
    /// only input gradients are needed.
    pub fn forward_input_grad(
        &self,
        x: Tensor<2>,
        dl_dy: &dyn Fn(&Tensor<2>) -> Tensor<2>,
    ) -> (Tensor<2>, Tensor<2>) {
        let n = self.layers.len();
        let mut acts = Vec::with_capacity(n);
        let mut h = x;
        for (k, l) in self.layers.iter().enumerate() {
            h = l.forward(h);
            if k + 1 < n {
                h = match self.activation {
                    Activation::Tanh => tanh(h),
                    Activation::Relu => relu(h),
                };
                acts.push(h.clone());
            }
        }
        let y = h;
        let mut g = dl_dy(&y);
        for k in (0..n).rev() {
            g = g.matmul(self.layers[k].weight.val().transpose());
            if k > 0 {
                let a = &acts[k - 1];
                g = match self.activation {
                    Activation::Tanh => g * (a.clone().powi_scalar(2).neg() + 1.0),
                    Activation::Relu => g * a.clone().greater_elem(0.0).float(),
                };
            }
        }
        (y, g)
    }
    /// Polyak averaging, parameter by parameter: self ← τ·source + (1 − τ)·self (target networks;
    /// τ = 1 is a hard copy). The result holds no autodiff graph.
    pub fn polyak_from(&mut self, source: &Mlp, tau: f32) {
        for (t, s) in self.layers.iter_mut().zip(&source.layers) {
            let w = t.weight.val() * (1.0 - tau) + s.weight.val().detach() * tau;
            t.weight = Param::from_tensor(w.detach());
            if let (Some(tb), Some(sb)) = (&t.bias, &s.bias) {
                let b = tb.val() * (1.0 - tau) + sb.val().detach() * tau;
                t.bias = Some(Param::from_tensor(b.detach()));
            }
        }
    }
    /// Forward pass on one input given as f32 values, without autodiff (acting with batch 1).
    pub fn forward_one(&self, x: &[f32], device: &Device) -> Vec<f32> {
        let t = Tensor::<2>::from_data(TensorData::new(x.to_vec(), [1, x.len()]), device);
        self.forward(t)
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32 output")
    }
}
