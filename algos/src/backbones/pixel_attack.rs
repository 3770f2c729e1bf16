//! The attacked return of a Q-network policy on frames: at every step the observation is
//! perturbed within the L∞ ball of radius ε (pixel units / 255, clipped to [0, 1]) by projected
//! gradient descent on the greedy action's log-softmax — the untargeted PGD attack SA-DQN and
//! RADIAL-DQN evaluate with (Madry et al. 2018; Zhang et al. 2020) — and the policy acts greedily
//! on the perturbed frame. `steps` iterations of size `2.5·ε/steps` (Madry's rule), starting
//! from the clean frame.
use super::dqn::{DqnPolicy, argmax, scaled};
use crate::error::{AlgoError, Result};
use crate::nn::conv::ConvTape;
use serl_envs::{Action, Env};

/// PGD's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PgdAttack {
    pub eps: f32,
    pub steps: usize,
}

impl PgdAttack {
    /// The perturbed frame `x` (values in [0, 1]) that lowers the greedy action's probability.
    pub fn perturb(&self, p: &DqnPolicy, x: &[f32]) -> Vec<f32> {
        let a = p.actions;
        let greedy = argmax(&p.q_values(x, 1));
        let alpha = 2.5 * self.eps / self.steps.max(1) as f32;
        let mut adv = x.to_vec();
        let mut tape = ConvTape::default();
        for _ in 0..self.steps {
            p.net.forward_tape(&adv, 1, &mut tape);
            let q = p.q_of(tape.output());
            // ∂(−log softmax(q)[greedy])/∂q = softmax(q) − onehot(greedy): ascend it.
            let m = q.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
            let e: Vec<f32> = q.iter().map(|v| (v - m).exp()).collect();
            let z: f32 = e.iter().sum();
            let dq: Vec<f32> = (0..a)
                .map(|i| e[i] / z - if i == greedy { 1.0 } else { 0.0 })
                .collect();
            let dout = p.q_grad_to_output(&dq);
            let dx = p.net.backward(&tape, &dout, None, true).unwrap_or_default();
            for ((v, d), x0) in adv.iter_mut().zip(&dx).zip(x) {
                let step = *v + alpha * d.signum() * (*d != 0.0) as u8 as f32;
                *v = step.clamp(x0 - self.eps, x0 + self.eps).clamp(0.0, 1.0);
            }
        }
        adv
    }
}

/// Greedy returns over `episodes` episodes (seeds `seed`, `seed + 1`, …), under `attack` when
/// given.
pub fn evaluate(
    p: &DqnPolicy,
    env: &mut dyn Env,
    episodes: usize,
    seed: u64,
    attack: Option<PgdAttack>,
) -> Result<Vec<f64>> {
    if let Some(at) = attack
        && !(at.eps.is_finite() && at.eps >= 0.0 && at.steps > 0)
    {
        return Err(AlgoError::Invalid(format!(
            "the attack needs ε ≥ 0 and at least one step (got {at:?})"
        )));
    }
    let mut out = Vec::new();
    for e in 0..episodes {
        let (mut obs, _) = env.reset(Some(seed + e as u64))?;
        let mut ret = 0.0;
        loop {
            let x = scaled(&obs)?;
            let x = match attack {
                Some(at) if at.eps > 0.0 => at.perturb(p, &x),
                _ => x,
            };
            if x.len() != p.net.input_size() {
                return Err(AlgoError::Invalid(format!(
                    "the Q-network acts on {} values, the env gives {}",
                    p.net.input_size(),
                    x.len()
                )));
            }
            let s = env.step(&Action::Discrete(argmax(&p.q_values(&x, 1))))?;
            ret += s.reward;
            if s.terminated || s.truncated {
                break;
            }
            obs = s.obs;
        }
        out.push(ret);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::conv::{ConvNet, ConvSpec};

    #[test]
    fn pgd_stays_in_the_ball_and_lowers_the_greedy_margin() {
        let convs = [ConvSpec {
            channels: 4,
            kernel: 3,
            stride: 1,
        }];
        let net = ConvNet::new((6, 6, 1), &convs, &[8], 4, 3).unwrap();
        let p = DqnPolicy {
            net,
            actions: 3,
            dueling: true,
            quantiles: 1,
        };
        let x: Vec<f32> = (0..36).map(|i| (i as f32 * 0.37).sin().abs()).collect();
        let q = p.q_values(&x, 1);
        let g = argmax(&q);
        let margin = |q: &[f32]| {
            q[g] - (0..3)
                .filter(|&i| i != g)
                .map(|i| q[i])
                .fold(f32::NEG_INFINITY, f32::max)
        };
        let at = PgdAttack {
            eps: 0.05,
            steps: 10,
        };
        let adv = at.perturb(&p, &x);
        for (a, b) in adv.iter().zip(&x) {
            assert!((a - b).abs() <= 0.05 + 1e-6 && (0.0..=1.0).contains(a));
        }
        assert!(
            margin(&p.q_values(&adv, 1)) < margin(&q),
            "the attack lowers the margin"
        );
    }
}
