//! DQN's exploration: ε-greedy, and its temporally-extended form εz-greedy (Dabney, Ostrovski and
//! Barreto, "Temporally-Extended ε-Greedy Exploration", ICLR 2021, Algorithm 1).
//!
//! εz-greedy: when no random action is running, with probability ε draw an action ω uniformly and a
//! duration n from the zeta distribution z(n) ∝ n^(−μ), take ω now and for the next n steps; else act
//! greedily. The paper uses μ = 2 and caps n at 10,000 (here: `Zipf(10 000, μ)`). Where a random
//! walk of single actions goes nowhere — Freeway's chicken, which scores only at the far side of ten
//! lanes, drifts by zero under uniform NOOP / UP / DOWN — long runs of one action reach the reward.
//!
//! `mu = 0` is plain ε-greedy with exactly the random draws DQN made before this module (one
//! Bernoulli(ε), then one uniform action when exploring), so a plain run is unchanged bit for bit.
use rand::Rng;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, Zipf};
use serde::{Deserialize, Serialize};

use crate::error::{AlgoError, Result};

/// The cap on a random action's duration (Dabney et al. 2021, appendix: 10,000).
pub const MAX_DURATION: f64 = 10_000.0;

/// The running random action: `action` is repeated for `left` more steps. Saved in DQN's
/// checkpoint so that a resumed run continues the same run of actions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Running {
    pub action: usize,
    pub left: usize,
}

/// ε-greedy (μ = 0) or εz-greedy (μ > 0) over `actions` actions.
pub struct Explorer {
    zipf: Option<Zipf<f64>>,
    actions: usize,
    pub running: Running,
}

impl Explorer {
    /// `mu = 0`: ε-greedy; `mu > 0`: εz-greedy with durations from Zipf(10 000, μ).
    pub fn new(mu: f64, actions: usize) -> Result<Self> {
        if actions == 0 {
            return Err(AlgoError::Invalid("DQN needs at least one action".into()));
        }
        check_mu(mu)?;
        let zipf = (mu > 0.0)
            .then(|| Zipf::new(MAX_DURATION, mu))
            .transpose()
            .map_err(|e| AlgoError::Invalid(format!("DQN: ez_mu = {mu}: {e}")))?;
        Ok(Self {
            zipf,
            actions,
            running: Running::default(),
        })
    }

    /// The action at exploration rate `eps`; `greedy` is called only when the policy acts.
    pub fn act(
        &mut self,
        eps: f64,
        rng: &mut ChaCha12Rng,
        greedy: impl FnOnce() -> Result<usize>,
    ) -> Result<usize> {
        if self.running.left > 0 {
            self.running.left -= 1;
            return Ok(self.running.action);
        }
        if !rng.random_bool(eps.clamp(0.0, 1.0)) {
            return greedy();
        }
        let action = rng.random_range(0..self.actions);
        if let Some(z) = &self.zipf {
            // Algorithm 1: ω now, then ω for n more steps.
            self.running = Running {
                action,
                left: z.sample(rng) as usize,
            };
        }
        Ok(action)
    }
}

/// εz-greedy's exponent: 0 (plain ε-greedy) or a positive, finite μ.
pub fn check_mu(mu: f64) -> Result<()> {
    if mu.is_finite() && mu >= 0.0 {
        Ok(())
    } else {
        Err(AlgoError::Invalid(format!(
            "DQN: ez_mu must be 0 (ε-greedy) or a positive exponent, got {mu}"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn actions(mu: f64, eps: f64, n: usize) -> Vec<usize> {
        let mut rng = ChaCha12Rng::seed_from_u64(7);
        let mut x = Explorer::new(mu, 3).unwrap();
        (0..n)
            .map(|_| x.act(eps, &mut rng, || Ok(99)).unwrap())
            .collect()
    }

    #[test]
    fn mu_zero_draws_as_plain_epsilon_greedy() {
        let mut rng = ChaCha12Rng::seed_from_u64(7);
        let plain: Vec<usize> = (0..500)
            .map(|_| {
                if rng.random_bool(0.3) {
                    rng.random_range(0..3)
                } else {
                    99
                }
            })
            .collect();
        assert_eq!(actions(0.0, 0.3, 500), plain);
    }

    /// Runs of one random action: at ε = 1 every action is random, and under μ = 2 the mean
    /// length of a run (1 + n, n ≥ 1) is far above ε-greedy's (≈ 1.5 for three actions).
    #[test]
    fn random_actions_come_in_runs() {
        let run_lengths = |v: &[usize]| v.chunk_by(|a, b| a == b).count() as f64;
        let (plain, ez) = (actions(0.0, 1.0, 20_000), actions(2.0, 1.0, 20_000));
        let (mean_plain, mean_ez) = (20_000.0 / run_lengths(&plain), 20_000.0 / run_lengths(&ez));
        assert!(mean_plain < 1.7, "{mean_plain}");
        assert!(mean_ez > 4.0, "{mean_ez}");
        assert!(ez.iter().all(|&a| a < 3));
        // ε = 0: always greedy, whatever μ.
        assert!(actions(2.0, 0.0, 100).iter().all(|&a| a == 99));
    }

    #[test]
    fn a_bad_exponent_is_refused() {
        for mu in [-1.0, f64::NAN, f64::INFINITY] {
            assert!(Explorer::new(mu, 3).is_err(), "{mu}");
        }
    }
}
