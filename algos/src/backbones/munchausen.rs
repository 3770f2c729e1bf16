//! Munchausen DQN's target (Vieillard, Pietquin & Geist 2020, "Munchausen Reinforcement
//! Learning", eq. (2) and Algorithm 1 of its appendix): with the target network's Q′ and its
//! softmax policy π′ = softmax(Q′/τ),
//!
//! y = r + α·clip(τ ln π′(a|s), l₀, 0) + γ (1 − d) Σ_{a′} π′(a′|s′) (Q′(s′, a′) − τ ln π′(a′|s′)).
//!
//! The bonus α τ ln π′(a|s) is the log-policy of the action taken, so actions the current policy
//! already prefers are reinforced; the paper shows it is an implicit KL regularisation between
//! successive policies and that it widens the action gap. The second term is the entropy-soft
//! value of s′ (soft DQN). With `n_step` returns the bonus is that of the window's first action and
//! the soft value that of its last state: y = Σ_{k<n} γ^k r_{t+k} + α·clip(τ ln π′(a_t|s_t), l₀, 0) +
//! γ^n (1 − d) V′_τ(s_{t+n}). The paper's M-DQN is one-step; this n-step form is our choice, to
//! keep the preset's 3-step returns.
use serde::{Deserialize, Serialize};

/// Munchausen's settings; the defaults are the paper's Atari ones (its Table 2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MunchausenConfig {
    /// The softmax temperature τ of the target policy (0.03).
    pub tau: f32,
    /// The bonus's scale α (0.9).
    pub alpha: f32,
    /// The bonus's lower clip l₀ on τ ln π′ (−1).
    pub clip: f32,
}

impl Default for MunchausenConfig {
    fn default() -> Self {
        Self {
            tau: 0.03,
            alpha: 0.9,
            clip: -1.0,
        }
    }
}

impl MunchausenConfig {
    /// The settings' checks: τ > 0, α ≥ 0, l₀ < 0, all finite.
    pub fn check(&self) -> Result<(), String> {
        let ok = self.tau.is_finite()
            && self.tau > 0.0
            && self.alpha.is_finite()
            && self.alpha >= 0.0
            && self.clip.is_finite()
            && self.clip < 0.0;
        if ok {
            Ok(())
        } else {
            Err(format!(
                "Munchausen DQN: tau > 0, alpha ≥ 0 and clip < 0, all finite (got {self:?})"
            ))
        }
    }

    /// τ ln π′(·|s) for one state's Q′ row: (Q′ − max Q′) − τ ln Σ exp((Q′ − max Q′)/τ), the
    /// log-sum-exp taken around the maximum so that no exponential overflows.
    pub fn tau_log_policy(&self, q: &[f32]) -> Vec<f32> {
        let max = q.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let lse: f32 = q.iter().map(|&v| ((v - max) / self.tau).exp()).sum();
        let log_lse = self.tau * lse.ln();
        // (Q′ − max) first: exact for nearby values, so large Q′ keep their small differences.
        q.iter().map(|&v| (v - max) - log_lse).collect()
    }

    /// The bonus α·clip(τ ln π′(a|s), l₀, 0) of action `a` in the state whose Q′ row is `q`.
    pub fn bonus(&self, q: &[f32], a: usize) -> f32 {
        self.alpha * self.tau_log_policy(q)[a].clamp(self.clip, 0.0)
    }

    /// The soft value Σ_a π′(a|s) (Q′(s, a) − τ ln π′(a|s)) of the state whose Q′ row is `q`.
    pub fn soft_value(&self, q: &[f32]) -> f32 {
        let log_pi = self.tau_log_policy(q);
        q.iter()
            .zip(&log_pi)
            .map(|(&v, &l)| (l / self.tau).exp() * (v - l))
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// π′ is a distribution, its log never positive; large Q′ values do not overflow.
    #[test]
    fn the_log_policy_is_a_normalised_log_distribution() {
        let m = MunchausenConfig::default();
        for q in [vec![0.1, 0.5, -0.2], vec![1e4, 1e4 - 0.01, -1e4]] {
            let l = m.tau_log_policy(&q);
            let total: f32 = l.iter().map(|&v| (v / m.tau).exp()).sum();
            assert!((total - 1.0).abs() < 1e-5, "{q:?}: Σπ = {total}");
            assert!(l.iter().all(|&v| v <= 0.0 && v.is_finite()), "{l:?}");
        }
    }

    /// The soft value is max Q′ plus τ times the policy's entropy: between max Q′ and
    /// max Q′ + τ ln |A|, equal to max + τ ln |A| for equal values; the bonus of the greedy
    /// action of a clear-cut row is ≈ 0 and that of a far worse action is α·l₀.
    #[test]
    fn soft_value_and_bonus_on_hand_made_rows() {
        let m = MunchausenConfig::default();
        let flat = m.soft_value(&[0.5, 0.5, 0.5]);
        assert!((flat - (0.5 + m.tau * 3f32.ln())).abs() < 1e-6, "{flat}");
        let q = [0.2, 0.9, 0.85];
        let v = m.soft_value(&q);
        assert!(v > 0.9 && v < 0.9 + m.tau * 3f32.ln(), "{v}");
        let clear = [0.0, 1.0, 0.0];
        assert!(m.bonus(&clear, 1).abs() < 1e-6);
        assert_eq!(m.bonus(&clear, 0), m.alpha * m.clip);
        let mid = m.bonus(&q, 2);
        let expect = m.alpha * m.tau_log_policy(&q)[2];
        assert!(
            mid < 0.0 && mid > m.alpha * m.clip && mid == expect,
            "{mid}"
        );
    }

    #[test]
    fn bad_settings_are_refused() {
        let bad = [
            MunchausenConfig {
                tau: 0.0,
                ..Default::default()
            },
            MunchausenConfig {
                alpha: -0.1,
                ..Default::default()
            },
            MunchausenConfig {
                clip: 0.0,
                ..Default::default()
            },
            MunchausenConfig {
                tau: f32::NAN,
                ..Default::default()
            },
        ];
        for m in bad {
            assert!(m.check().is_err(), "{m:?}");
        }
        assert!(MunchausenConfig::default().check().is_ok());
    }
}
