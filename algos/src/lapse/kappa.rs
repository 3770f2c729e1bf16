//! The adaptive weight κ_{n+1} (paper §3.3, Eq. 9):
//! κ_{n+1} = min(J_n(π_n) / J_0(π_0), 1) · D(π^off) / (D(π^recon) + D(π^off)), with D the divergence of
//! each candidate from the behaviour π_n on D_n: the better the reconstruction path imitates the
//! policy that collected the data, relative to the offline policy, the more weight it gets, scaled
//! down when π_n already lost performance.
//!
//! D is configurable: `kl` (the paper's choice) treats each candidate's action as the mean of a
//! Gaussian with π_0's state-independent σ, so KL(π_n ‖ candidate) = Σ_j (a_j − μ_j)² / (2σ_j²);
//! `action-mse` is the authors' public code (mean squared action difference). The divergences are
//! averaged over the whole of D_n (the public code: over training batches of the last 25 % of
//! the stage's iterations), or over its last trajectories alone with `LapseConfig::kappa_holdout`.
use serde::{Deserialize, Serialize};

/// Which divergence κ compares with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Divergence {
    Kl,
    ActionMse,
}

/// Mean divergence between candidate actions `pred` and behaviour actions `target` (rows of
/// `sigma.len()` values).
pub fn divergence(kind: Divergence, pred: &[f32], target: &[f32], sigma: &[f32]) -> f64 {
    let ad = sigma.len().max(1);
    let rows = (pred.len() / ad).max(1);
    let total: f64 = pred
        .chunks(ad)
        .zip(target.chunks(ad))
        .map(|(p, t)| {
            p.iter()
                .zip(t)
                .zip(sigma)
                .map(|((p, t), s)| {
                    let d2 = ((p - t) as f64).powi(2);
                    match kind {
                        Divergence::Kl => d2 / (2.0 * (*s as f64).powi(2)),
                        Divergence::ActionMse => d2 / ad as f64,
                    }
                })
                .sum::<f64>()
        })
        .sum();
    total / rows as f64
}

/// Eq. 9. `j_ratio` = J_n(π_n)/J_0(π_0); a non-positive J_0 counts as ratio 1 (nothing to scale).
pub fn kappa(j_ratio: f64, d_recon: f64, d_off: f64) -> f64 {
    let r = if j_ratio.is_finite() {
        j_ratio.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let denom = d_recon + d_off;
    let share = if denom > 0.0 && denom.is_finite() {
        d_off / denom
    } else {
        0.5
    };
    r * share
}
