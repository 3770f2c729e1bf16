//! Prioritized experience replay, proportional variant (Schaul et al. 2016, "Prioritized
//! Experience Replay", §3.3 and Algorithm 1), for DQN's replay buffer:
//!
//! - transition i is drawn with probability P(i) = p_i^α / Σ_k p_k^α, where p_i = |δ_i| + ε is
//!   its last TD error's magnitude (δ = Q(s, a) − y); a new transition gets the largest p seen so
//!   far, so that each is replayed at least once soon after it is stored;
//! - a minibatch of k draws is stratified: the total mass is cut into k equal segments and one
//!   draw is made in each (the paper's §B.2.1);
//! - each draw's loss is weighted by w_i = (N · P(i))^(−β) / max_j w_j, where N is the number
//!   of stored transitions and the max runs over the minibatch; β anneals linearly from
//!   `beta_start` to 1 over the run. The paper leaves open what the max runs over; OpenAI
//!   baselines takes the whole buffer (through its smallest priority), Dopamine's Rainbow the
//!   minibatch, which we follow: one transition of near-zero TD error (p ≈ ε) anywhere in the
//!   buffer would otherwise shrink every update, by (ε / p)^(αβ) ≈ 10⁻² for p ≈ 1.
//!
//! The paper's settings for the proportional variant: α = 0.6, β_0 = 0.4. Rainbow (Hessel et al.
//! 2018) uses α = 0.5 and β_0 = 0.4 with its distributional loss. The sums are kept in a binary
//! tree (`f64`, so that rounding over 10⁵–10⁶ leaves stays far below one leaf's mass).
use serde::{Deserialize, Serialize};

/// The settings of prioritized replay (module doc).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerConfig {
    /// The priority exponent α (0: uniform replay).
    pub alpha: f64,
    /// β at the first step; it reaches 1 at the last.
    pub beta_start: f64,
    /// ε of p = |δ| + ε: no transition's probability falls to 0.
    pub eps: f64,
}

impl Default for PerConfig {
    fn default() -> Self {
        Self {
            alpha: 0.6,
            beta_start: 0.4,
            eps: 1e-6,
        }
    }
}

impl PerConfig {
    /// The settings' own checks: α, β_0 in [0, 1], ε > 0.
    pub fn check(&self) -> Result<(), String> {
        let unit = |x: f64| (0.0..=1.0).contains(&x);
        if unit(self.alpha) && unit(self.beta_start) && self.eps > 0.0 && self.eps.is_finite() {
            return Ok(());
        }
        Err(format!(
            "prioritized replay: alpha and beta_start in [0, 1], eps > 0 (got {self:?})"
        ))
    }

    /// β at `step` of `total`.
    pub fn beta_at(&self, step: usize, total: usize) -> f64 {
        let t = (step as f64 / total.max(1) as f64).min(1.0);
        self.beta_start + (1.0 - self.beta_start) * t
    }
}

/// Each slot's p^α and the largest p: what a checkpoint keeps ([`Priorities::snapshot`]).
pub type Snapshot = (Vec<f64>, f64);

/// The priorities p_i^α of a buffer's slots in a sum tree, and the largest p seen.
#[derive(Clone, Debug)]
pub struct Priorities {
    cfg: PerConfig,
    /// Leaves start at `leaves` (a power of two ≥ the capacity); node k's children are 2k, 2k + 1.
    leaves: usize,
    sum: Vec<f64>,
    max_p: f64,
}

impl Priorities {
    /// Empty priorities for `cap` slots.
    pub fn new(cfg: PerConfig, cap: usize) -> Self {
        let leaves = cap.next_power_of_two();
        Self {
            cfg,
            leaves,
            sum: vec![0.0; 2 * leaves],
            max_p: 1.0,
        }
    }

    /// Slot `i` was just written: it gets the largest priority seen.
    pub fn stored(&mut self, i: usize) {
        self.set_leaf(i, self.max_p.powf(self.cfg.alpha));
    }

    /// Slot `i`'s new TD error δ: p_i = |δ| + ε.
    pub fn update(&mut self, i: usize, delta: f32) {
        let p = delta.abs() as f64 + self.cfg.eps;
        self.max_p = self.max_p.max(p);
        self.set_leaf(i, p.powf(self.cfg.alpha));
    }

    fn set_leaf(&mut self, i: usize, v: f64) {
        let mut k = self.leaves + i;
        self.sum[k] = v;
        while k > 1 {
            k /= 2;
            self.sum[k] = self.sum[2 * k] + self.sum[2 * k + 1];
        }
    }

    /// Σ p^α over the stored slots.
    pub fn total(&self) -> f64 {
        self.sum[1]
    }

    /// The slot whose prefix-sum interval holds `mass` (in [0, total)), never one of mass 0.
    pub fn find(&self, mass: f64) -> usize {
        let (mut k, mut m) = (1, mass);
        while k < self.leaves {
            let left = self.sum[2 * k];
            // Rounding can leave m ≥ the left sum at an exact boundary: go right only where
            // the right child holds mass.
            if m < left || self.sum[2 * k + 1] <= 0.0 {
                k *= 2;
            } else {
                m -= left;
                k = 2 * k + 1;
            }
        }
        k - self.leaves
    }

    /// The importance weight (N · P(i))^(−β) of slot `i` among `n` stored slots, before the
    /// minibatch's normalisation (module doc).
    pub fn weight(&self, i: usize, n: usize, beta: f64) -> f64 {
        (n as f64 * self.sum[self.leaves + i] / self.total()).powf(-beta)
    }

    /// p^α of every slot (`cap` values, 0 where none is stored) and the largest p: what a
    /// checkpoint keeps.
    pub fn snapshot(&self, cap: usize) -> Snapshot {
        (
            self.sum[self.leaves..self.leaves + cap].to_vec(),
            self.max_p,
        )
    }

    /// Puts back a [`Priorities::snapshot`]; slots of mass 0 stay unstored.
    pub fn restore(&mut self, leaves: &[f64], max_p: f64) {
        for (i, &v) in leaves.iter().enumerate() {
            if v > 0.0 {
                self.set_leaf(i, v);
            }
        }
        self.max_p = max_p;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn draws_follow_the_priorities() {
        let cfg = PerConfig {
            alpha: 1.0,
            ..PerConfig::default()
        };
        let mut p = Priorities::new(cfg, 5);
        for (i, d) in [1.0f32, 0.0, 3.0, 6.0].iter().enumerate() {
            p.stored(i);
            p.update(i, *d);
        }
        assert!((p.total() - (10.0 + 4e-6)).abs() < 1e-9);
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let mut counts = [0usize; 5];
        let n = 100_000;
        for _ in 0..n {
            counts[p.find(rng.random::<f64>() * p.total())] += 1;
        }
        // Slot 1 (p = ε) and slot 4 (never stored) are (almost) never drawn.
        assert!(counts[1] < 5 && counts[4] == 0, "{counts:?}");
        for (i, want) in [(0, 0.1), (2, 0.3), (3, 0.6)] {
            let got = counts[i] as f64 / n as f64;
            assert!((got - want).abs() < 0.01, "slot {i}: {got} against {want}");
        }
        // (N · P(i))^(−β): the most likely slot has the smallest weight.
        let total = 10.0 + 4e-6;
        let w3 = p.weight(3, 4, 1.0);
        assert!((w3 - total / (4.0 * (6.0 + 1e-6))).abs() < 1e-12, "{w3}");
        assert!((p.weight(0, 4, 0.5) - (total / (4.0 * (1.0 + 1e-6))).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn a_new_slot_gets_the_largest_priority_and_a_snapshot_restores() {
        let mut p = Priorities::new(PerConfig::default(), 3);
        p.stored(0);
        p.update(0, 4.0);
        p.stored(1);
        let (leaves, max_p) = p.snapshot(3);
        assert_eq!(leaves[0], leaves[1]);
        assert_eq!(leaves[2], 0.0);
        assert!((max_p - (4.0 + 1e-6)).abs() < 1e-12);
        let mut q = Priorities::new(PerConfig::default(), 3);
        q.restore(&leaves, max_p);
        assert_eq!(q.total(), p.total());
        assert_eq!(q.snapshot(3), (leaves, max_p));
        assert!(PerConfig::default().check().is_ok());
        let bad = PerConfig {
            alpha: 1.5,
            ..PerConfig::default()
        };
        assert!(bad.check().unwrap_err().contains("alpha"));
        assert!((PerConfig::default().beta_at(50, 100) - 0.7).abs() < 1e-12);
    }
}
