//! QR-DQN's distributional target (Dabney, Rowland, Bellemare & Munos 2018, "Distributional
//! Reinforcement Learning with Quantile Regression", eq. (10) and Algorithm 1): the network gives
//! N quantiles θ_1..θ_N of the return of every action, at the midpoints τ̂_i = (2i − 1)/(2N), and
//! Q(s, a) is their mean. The target of a transition is the distribution
//! T θ_j = r + γ (1 − d) θ′_j(s′, a*) with a* = argmax_a Q(s′, a) (the online network's with
//! double DQN, the target network's otherwise), and the loss is the quantile Huber loss
//!
//! L = Σ_i (1/N) Σ_j ρ_κ^{τ̂_i}(T θ_j − θ_i),  ρ_κ^τ(u) = |τ − 1{u < 0}| · L_κ(u) / κ,
//!
//! with L_κ the Huber loss (½u² for |u| ≤ κ, κ(|u| − ½κ) beyond): summed over the quantiles and
//! averaged over the target's samples, as the paper and SB3-contrib's `quantile_huber_loss`
//! (`sum_over_quantiles=True`) do. With `n_step` returns r is the window's discounted sum and γ
//! its γⁿ, as for DQN's target. With `dueling`, every quantile has its own V and A:
//! θ_i(s, a) = V_i(s) + A_i(s, a) − mean_a A_i(s, a).
//!
//! The paper's Atari settings are N = 200 and κ = 1; N sets the output layer's width
//! (N·(1 + |A|) with dueling), so a CPU budget may want fewer.
use serde::{Deserialize, Serialize};

/// QR-DQN's settings; the defaults are the paper's Atari ones.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QuantileConfig {
    /// Quantiles per action, N (200).
    pub n: usize,
    /// The Huber loss's threshold κ (1).
    pub kappa: f32,
}

impl Default for QuantileConfig {
    fn default() -> Self {
        Self { n: 200, kappa: 1.0 }
    }
}

impl QuantileConfig {
    /// The settings' checks: 1 ≤ N ≤ 10,000 and κ > 0, finite.
    pub fn check(&self) -> Result<(), String> {
        if (1..=10_000).contains(&self.n) && self.kappa.is_finite() && self.kappa > 0.0 {
            Ok(())
        } else {
            Err(format!(
                "QR-DQN: n in 1..=10000 and kappa > 0, finite (got {self:?})"
            ))
        }
    }

    /// The quantile midpoints τ̂_i = (2i − 1)/(2N), i = 1..N.
    pub fn midpoints(&self) -> Vec<f32> {
        self.midpoint_iter().collect()
    }

    /// [`Self::midpoints`] without the allocation (the loss runs once per minibatch row).
    fn midpoint_iter(&self) -> impl Iterator<Item = f32> {
        let n = self.n;
        (0..n).map(move |i| (2 * i + 1) as f32 / (2 * n) as f32)
    }

    /// The quantile Huber loss L of one transition's quantiles `theta` (θ_i of the action taken,
    /// N of them) against the target's samples `target` (T θ_j; N of them in QR-DQN, averaged
    /// over whatever their number); writes ∂L/∂θ_i into `grad`.
    pub fn loss_and_grad(&self, theta: &[f32], target: &[f32], grad: &mut [f32]) -> f32 {
        let (n, k) = (self.n, self.kappa);
        assert!(theta.len() == n && grad.len() == n && !target.is_empty());
        let m = target.len() as f32;
        let mut loss = 0f32;
        for ((&th, tau), g) in theta.iter().zip(self.midpoint_iter()).zip(grad.iter_mut()) {
            let (mut li, mut gi) = (0f32, 0f32);
            for &y in target {
                let u = y - th;
                let w = (tau - if u < 0.0 { 1.0 } else { 0.0 }).abs();
                let huber = if u.abs() <= k {
                    0.5 * u * u
                } else {
                    k * (u.abs() - 0.5 * k)
                };
                li += w * huber / k;
                // ∂ρ/∂θ = −w · L_κ′(u) / κ, L_κ′(u) = clip(u, −κ, κ).
                gi -= w * u.clamp(-k, k) / k;
            }
            loss += li / m;
            *g = gi / m;
        }
        loss
    }
}

/// Q(s, ·) = the mean of the quantiles, from per-quantile rows `z` (`[rows, n, a]`) to `[rows, a]`.
pub fn means(z: &[f32], n: usize, a: usize) -> Vec<f32> {
    z.chunks_exact(n * a)
        .flat_map(|row| (0..a).map(move |b| (0..n).map(|j| row[j * a + b]).sum::<f32>() / n as f32))
        .collect()
}

/// The gradient through [`means`]: ∂L/∂Q (`[rows, a]`) to ∂L/∂z (`[rows, n, a]`), each quantile
/// getting 1/n of its action's.
pub fn spread(dq: &[f32], n: usize, a: usize) -> Vec<f32> {
    dq.chunks_exact(a)
        .flat_map(|row| (0..n).flat_map(move |_| row.iter().map(move |d| d / n as f32)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(n: usize, kappa: f32) -> QuantileConfig {
        QuantileConfig { n, kappa }
    }

    #[test]
    fn midpoints_are_the_paper_s() {
        assert_eq!(cfg(4, 1.0).midpoints(), vec![0.125, 0.375, 0.625, 0.875]);
    }

    /// One quantile against one target: the asymmetric Huber loss by hand, on both sides and
    /// in both of the Huber loss's pieces.
    #[test]
    fn one_quantile_loss_by_hand() {
        let c = cfg(1, 1.0); // τ̂ = 0.5
        let mut g = [0f32];
        // u = 0.5 (inside κ): 0.5 · ½ · 0.25.
        assert!((c.loss_and_grad(&[1.0], &[1.5], &mut g) - 0.0625).abs() < 1e-7);
        assert!((g[0] + 0.25).abs() < 1e-7);
        // u = −3 (beyond κ): 0.5 · (3 − 0.5), gradient +0.5.
        assert!((c.loss_and_grad(&[1.0], &[-2.0], &mut g) - 1.25).abs() < 1e-6);
        assert!((g[0] - 0.5).abs() < 1e-7);
        // κ = 2, u = 1: w ½u²/κ = 0.5 · 0.5 / 2.
        let mut g2 = [0f32];
        assert!((cfg(1, 2.0).loss_and_grad(&[0.0], &[1.0], &mut g2) - 0.125).abs() < 1e-7);
    }

    /// The gradient equals the loss's finite differences.
    #[test]
    fn gradient_matches_finite_differences() {
        let c = cfg(5, 1.0);
        let theta = [0.3f32, -1.2, 2.5, 0.0, 0.9];
        let target = [1.0f32, -0.4, 3.1, 0.2, -2.2];
        let mut g = [0f32; 5];
        c.loss_and_grad(&theta, &target, &mut g);
        let mut scratch = [0f32; 5];
        for i in 0..5 {
            let h = 1e-3;
            let (mut up, mut down) = (theta, theta);
            up[i] += h;
            down[i] -= h;
            let fd = (c.loss_and_grad(&up, &target, &mut scratch)
                - c.loss_and_grad(&down, &target, &mut scratch))
                / (2.0 * h);
            assert!((fd - g[i]).abs() < 2e-3, "quantile {i}: {fd} vs {}", g[i]);
        }
    }

    /// Descending the loss moves the quantiles onto the target sample's quantiles: with targets
    /// 0..9 (each 1/10 of the mass) and N = 5, θ_i ends between the samples around τ̂_i.
    #[test]
    fn descent_finds_the_quantiles() {
        let c = cfg(5, 0.01);
        let target: Vec<f32> = (0..10).map(|v| v as f32).collect();
        let mut theta = [0f32; 5];
        let mut g = [0f32; 5];
        for _ in 0..20_000 {
            c.loss_and_grad(&theta, &target, &mut g);
            theta.iter_mut().zip(&g).for_each(|(t, d)| *t -= 0.05 * d);
        }
        // τ̂ = 0.1, 0.3, 0.5, 0.7, 0.9 of the samples 0..9: 1, 3, 5, 7, 9 (to within a step).
        for (t, want) in theta.iter().zip([1.0f32, 3.0, 5.0, 7.0, 9.0]) {
            assert!((t - want).abs() <= 1.05, "{theta:?}");
        }
        assert!(theta.windows(2).all(|w| w[0] < w[1]), "{theta:?}");
    }

    #[test]
    fn means_and_spread_are_transposes() {
        // 2 rows, 3 quantiles, 2 actions.
        let z: Vec<f32> = (0..12).map(|v| v as f32).collect();
        assert_eq!(means(&z, 3, 2), vec![2.0, 3.0, 8.0, 9.0]);
        let dq = [1.0f32, -2.0, 0.5, 4.0];
        let dz = spread(&dq, 3, 2);
        let lhs: f32 = dz.iter().zip(&z).map(|(a, b)| a * b).sum();
        let rhs: f32 = dq.iter().zip(means(&z, 3, 2)).map(|(a, b)| a * b).sum();
        assert!((lhs - rhs).abs() < 1e-5);
    }

    #[test]
    fn bad_settings_are_refused() {
        for bad in [cfg(0, 1.0), cfg(10_001, 1.0), cfg(8, 0.0), cfg(8, f32::NAN)] {
            assert!(bad.check().is_err(), "{bad:?}");
        }
        assert!(QuantileConfig::default().check().is_ok());
    }
}
