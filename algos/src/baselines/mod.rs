//! The paper's baselines (§4.1, appendix B.3) besides Offline ([`crate::offline_baseline`]), one
//! file each, on vector observations and continuous actions:
//!
//! - [`rl_gan`]: RL-GAN (Gamrian & Goldberg 2019) as the paper runs it — a pix2pix translation
//!   S_{n+1} → S_n per stage, the non-robust π_0 reused through all of them;
//! - [`fpt`]: FPT (Shukla et al. 2023) as the paper runs it — the same translation, then the
//!   previous policy's actions on translated observations cloned into a new policy on S_{n+1};
//! - [`pad`]: PAD (Hansen et al. 2021) — PPO with an inverse-dynamics head in M_0, then the
//!   encoder alone fine-tuned on that self-supervised loss over D_n (Eq. 31).
//!
//! Both translate with Lapse's conditional GAN ([`crate::lapse::reconstruction`], itself pix2pix
//! in form) at pix2pix's own loss weights ([`pix2pix`]). Image observations and discrete actions
//! arrive with the pixel games: there the translator becomes a convolutional generator and the
//! cloned actor a classifier; the agents refuse images with a clear error until then.
pub mod fpt;
pub mod pad;
pub mod rl_gan;

use crate::error::{AlgoError, Result};
use crate::lapse::offline::rows;
use crate::lapse::reconstruction::ReconConfig;
use serl_evolutions::Dataset;

/// pix2pix's weights (Isola et al. 2017, §3.1 and §4): λ = 100 on the L1 term, Adam with learning
/// rate 2e-4. Kept from Lapse's reconstructor: the MLP generator and discriminator (64-64, the
/// authors' vector networks), batch 32, 10,000 iterations (Lapse's budget, so that every method
/// spends the same), Adam's β_1 = 0.9 (pix2pix uses 0.5; burn's default kept).
pub fn pix2pix() -> ReconConfig {
    ReconConfig {
        lambda: 100.0,
        p: 1,
        learning_rate: 2e-4,
        ..ReconConfig::default()
    }
}

/// D_n's paired observations: s_n (`old`, the stage the data was collected in) and s_{n+1}
/// (`new`) row by row.
pub struct Paired<'a> {
    pub rows: usize,
    pub old: &'a [f64],
    pub new: &'a [f64],
    pub old_dim: usize,
    pub new_dim: usize,
}

/// The paired observations of D_n, refusing an empty, ragged or image dataset.
pub fn paired(data: &Dataset) -> Result<Paired<'_>> {
    let (old, new, n) = (rows(&data.obs)?, rows(&data.obs_next_stage)?, data.len());
    if n < 2 || old.is_empty() || new.is_empty() || old.len() % n != 0 || new.len() % n != 0 {
        return Err(AlgoError::Invalid(format!(
            "D_n: {n} rows with {} old and {} new values — need ≥ 2 rows of whole observations",
            old.len(),
            new.len()
        )));
    }
    Ok(Paired {
        rows: n,
        old,
        new,
        old_dim: old.len() / n,
        new_dim: new.len() / n,
    })
}
