//! Weight averaging: the uniform mean of several networks' parameters, SWA's average
//! (Izmailov et al. 2018, "Averaging Weights Leads to Wider Optima and Better Generalization",
//! eq. for θ_SWA: the running mean of the weights visited late in training), as `torch.optim.
//! swa_utils.AveragedModel` computes it with its default averaging function. The networks here
//! have no batch normalisation, so SWA's pass to recompute its statistics is not needed.
//!
//! Used on the snapshots `train --keep-every` saves (`serl-bench average`): late in a DQN run
//! Adam still moves every weight by about the learning rate per step, so the greedy policy keeps
//! changing; the mean of the late snapshots is one candidate policy for that run.
use super::conv::ConvNet;
use crate::error::{AlgoError, Result};

/// θ̄ = (1/n) Σ θ_i over `nets`, each parameter summed in f64 in the order given and rounded
/// once. All nets must have the same architecture (input, layer geometries and sizes).
pub fn mean_of(nets: &[ConvNet]) -> Result<ConvNet> {
    let Some(first) = nets.first() else {
        return Err(AlgoError::Invalid("weight average: no networks".into()));
    };
    for (i, n) in nets.iter().enumerate().skip(1) {
        if !same_architecture(first, n) {
            return Err(AlgoError::Invalid(format!(
                "weight average: network {} has another architecture than network 0",
                i
            )));
        }
    }
    let mut mean = first.clone();
    let count = nets.len() as f64;
    let tensors: Vec<Vec<&Vec<f32>>> = nets.iter().map(|n| n.params().collect()).collect();
    for (t, out) in mean.params_mut().enumerate() {
        let mut sum = vec![0f64; out.len()];
        for net in &tensors {
            sum.iter_mut()
                .zip(net[t])
                .for_each(|(s, &x)| *s += x as f64);
        }
        out.iter_mut()
            .zip(sum)
            .for_each(|(v, s)| *v = (s / count) as f32);
    }
    Ok(mean)
}

fn same_architecture(a: &ConvNet, b: &ConvNet) -> bool {
    a.input == b.input
        && a.layers.len() == b.layers.len()
        && a.layers.iter().zip(&b.layers).all(|(x, y)| {
            x.geom == y.geom && x.inputs == y.inputs && x.out == y.out && x.w.len() == y.w.len()
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::conv::ConvSpec;

    fn net(seed: u64, hidden: usize) -> ConvNet {
        let conv = [ConvSpec {
            channels: 4,
            kernel: 3,
            stride: 2,
        }];
        ConvNet::new((9, 7, 2), &conv, &[hidden], 3, seed).unwrap()
    }

    /// Every parameter of the mean is the mean of the nets' (to f32 rounding); one net is its own
    /// mean; nets of other shapes and an empty list are refused.
    #[test]
    fn the_mean_is_elementwise_and_checks_shapes() {
        let nets = [net(1, 8), net(2, 8), net(3, 8)];
        let mean = mean_of(&nets).unwrap();
        for (t, p) in mean.params().enumerate() {
            for (j, v) in p.iter().enumerate() {
                let want: f64 = nets
                    .iter()
                    .map(|n| n.params().nth(t).unwrap()[j] as f64)
                    .sum::<f64>()
                    / 3.0;
                assert_eq!(*v, want as f32);
            }
        }
        assert_ne!(mean, nets[0]);
        assert_eq!(mean_of(&nets[..1]).unwrap(), nets[0]);
        assert!(mean_of(&[net(1, 8), net(2, 9)]).is_err());
        assert!(mean_of(&[]).is_err());
    }
}
