//! Interval bound propagation (IBP; Gowal et al. 2018, "On the Effectiveness of Interval Bound
//! Propagation for Training Verifiably Robust Models", Eq. 6): for an input box [l, u], a linear
//! layer y = xW + b maps the centre μ = (l + u)/2 and radius r = (u − l)/2 to μW + b and r|W|,
//! and a monotone activation maps the bounds elementwise. The output box contains f(x) for every x
//! in the input box. Every hidden activation is bounded — the Wocar-PPO release skips them
//! (a module-ordering bug), which makes its bounds unsound.
//!
//! Bounds are computed in f64 from the f32 weights; the network itself runs in f32, so a sampled
//! output can exceed a bound by float rounding (≈ 1e-6 relative), which the tests allow for.
use super::mlp::{Activation, Mlp};

/// Elementwise lower and upper bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct Bounds {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

impl Bounds {
    /// The L∞ ball of radius `eps` around `x`.
    pub fn ball(x: &[f64], eps: f64) -> Bounds {
        Bounds {
            lower: x.iter().map(|v| v - eps).collect(),
            upper: x.iter().map(|v| v + eps).collect(),
        }
    }
}

/// Propagates `input` through layers given as (W row-major `[in, out]`, b) with `activation`
/// between them (none after the last).
pub fn ibp_bounds(
    weights: &[(Vec<f32>, Vec<f32>)],
    activation: Activation,
    input: &Bounds,
) -> Bounds {
    let mut lo = input.lower.clone();
    let mut hi = input.upper.clone();
    for (k, (w, b)) in weights.iter().enumerate() {
        let (d_in, d_out) = (lo.len(), b.len());
        assert_eq!(
            w.len(),
            d_in * d_out,
            "layer {k}: weight size does not match the bounds"
        );
        let mu: Vec<f64> = lo.iter().zip(&hi).map(|(l, u)| 0.5 * (l + u)).collect();
        let r: Vec<f64> = lo.iter().zip(&hi).map(|(l, u)| 0.5 * (u - l)).collect();
        let mut nlo = vec![0.0; d_out];
        let mut nhi = vec![0.0; d_out];
        for j in 0..d_out {
            let (mut m, mut rad) = (b[j] as f64, 0.0);
            for i in 0..d_in {
                let wij = w[i * d_out + j] as f64;
                m += mu[i] * wij;
                rad += r[i] * wij.abs();
            }
            nlo[j] = m - rad;
            nhi[j] = m + rad;
        }
        if k + 1 < weights.len() {
            let f = |v: f64| match activation {
                Activation::Tanh => v.tanh(),
                Activation::Relu => v.max(0.0),
            };
            nlo.iter_mut().for_each(|v| *v = f(*v));
            nhi.iter_mut().for_each(|v| *v = f(*v));
        }
        lo = nlo;
        hi = nhi;
    }
    Bounds {
        lower: lo,
        upper: hi,
    }
}

impl Mlp {
    /// IBP bounds of this network's outputs over the input box.
    pub fn ibp(&self, input: &Bounds) -> Bounds {
        ibp_bounds(&self.weights(), self.activation(), input)
    }
}

impl Mlp {
    /// Batched IBP on tensors (one box per row), in the network's own float type: the same
    /// propagation as [`ibp_bounds`], for the thousands of boxes per iteration of Wocar-PPO.
    pub fn ibp_batch(
        &self,
        lower: burn::tensor::Tensor<2>,
        upper: burn::tensor::Tensor<2>,
    ) -> (burn::tensor::Tensor<2>, burn::tensor::Tensor<2>) {
        let n = self.layers.len();
        let (mut lo, mut hi) = (lower, upper);
        for (k, l) in self.layers.iter().enumerate() {
            let mu = (lo.clone() + hi.clone()) * 0.5;
            let r = (hi - lo) * 0.5;
            let w = l.weight.val();
            let mut m = mu.matmul(w.clone());
            if let Some(b) = &l.bias {
                m = m + b.val().unsqueeze::<2>();
            }
            let rad = r.matmul(w.abs());
            lo = m.clone() - rad.clone();
            hi = m + rad;
            if k + 1 < n {
                (lo, hi) = match self.activation {
                    Activation::Tanh => (super::mlp::tanh(lo), super::mlp::tanh(hi)),
                    Activation::Relu => (
                        burn::tensor::activation::relu(lo),
                        burn::tensor::activation::relu(hi),
                    ),
                };
            }
        }
        (lo, hi)
    }
}
