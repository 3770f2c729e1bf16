//! The paper's baselines (§4.1, appendix B.3) besides Offline ([`crate::offline_baseline`]), one
//! file each, on vector observations and continuous actions:
//!
//! - [`rl_gan`]: RL-GAN (Gamrian & Goldberg 2019) as the paper runs it — a pix2pix translation
//!   S_{n+1} → S_n per stage, the non-robust π_0 reused through all of them;
//! - [`fpt`]: FPT (Shukla et al. 2023) as the paper runs it — the same translation, then the
//!   previous policy's actions on translated observations cloned into a new policy on S_{n+1};
//! - [`lusr`]: LUSR (Xing et al. 2021) — a cycle-consistent VAE over both stages' observations and
//!   TD3+BC on its domain-general content codes;
//! - [`cup`]: CUP (Zhang et al. 2022) — source policies from randomised domains of M_0 and the
//!   adapted policies guide an offline TD3+BC target through the critic's one-step improvement;
//! - [`pad`]: PAD (Hansen et al. 2021) — PPO with an inverse-dynamics head in M_0, then the
//!   encoder alone fine-tuned on that self-supervised loss over D_n (Eq. 31).
//!
//! Both translate with Lapse's conditional GAN ([`crate::lapse::reconstruction`], itself pix2pix
//! in form) at pix2pix's own loss weights ([`pix2pix`]). Image observations and discrete actions
//! arrive with the pixel games: there the translator becomes a convolutional generator and the
//! cloned actor a classifier; the agents refuse images with a clear error until then.
pub mod cup;
pub mod fpt;
pub mod lusr;
pub mod pad;
pub mod rl_gan;

use crate::error::{AlgoError, Result};
use crate::lapse::offline::rows;
use crate::lapse::reconstruction::{self, ReconConfig, Reconstructor};
use serl_evolutions::Dataset;
use std::collections::BTreeMap;
use std::path::Path;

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

/// A policy folder's metadata file read by [`read_meta`]: its JSON and typed getters whose errors
/// name the file.
pub struct Meta {
    pub v: serde_json::Value,
    path: std::path::PathBuf,
}

impl Meta {
    /// A checkpoint error about this file.
    pub fn error(&self, message: String) -> AlgoError {
        meta_error(&self.path, message)
    }
    /// The non-negative integer `key`.
    pub fn usize(&self, key: &str) -> Result<usize> {
        self.v[key]
            .as_u64()
            .map(|x| x as usize)
            .ok_or_else(|| self.missing(key))
    }
    /// The number `key`.
    pub fn f32(&self, key: &str) -> Result<f32> {
        self.v[key]
            .as_f64()
            .map(|x| x as f32)
            .ok_or_else(|| self.missing(key))
    }
    /// A number this build writes is absent: the file comes from an older build (or was edited).
    fn missing(&self, key: &str) -> AlgoError {
        self.error(format!(
            "no number `{key}`: written by an older version of serl-bench (or edited); rerun it into \
             a new folder, or delete the run folder"
        ))
    }
    /// The field `key` deserialised.
    pub fn field<T: serde::de::DeserializeOwned>(&self, key: &str) -> Result<T> {
        serde_json::from_value(self.v[key].clone()).map_err(|e| self.error(format!("{key}: {e}")))
    }
}

/// A policy folder's metadata file `dir/file`, refused unless its `format` is `format`. Errors
/// name the file.
pub fn read_meta(dir: &Path, file: &str, format: &str) -> Result<Meta> {
    let path = dir.join(file);
    let bad = |m: String| meta_error(&path, m);
    let text = std::fs::read_to_string(&path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("corrupt: {e}")))?;
    if v["format"] != format {
        return Err(bad(format!("format {}, expected {format}", v["format"])));
    }
    Ok(Meta { v, path })
}

/// A checkpoint error about `path`.
pub fn meta_error(path: &Path, message: String) -> AlgoError {
    AlgoError::Checkpoint {
        path: path.display().to_string(),
        message,
    }
}

/// Writes `meta` (a JSON object, `format` added) as `dir/file`.
pub fn write_meta(dir: &Path, file: &str, format: &str, mut meta: serde_json::Value) -> Result<()> {
    meta["format"] = format.into();
    std::fs::create_dir_all(dir)
        .map_err(crate::error::io(format!("creating {}", dir.display())))?;
    std::fs::write(dir.join(file), meta.to_string()).map_err(crate::error::io(format!(
        "writing {}",
        dir.join(file).display()
    )))
}

/// One stage's translation g_n : S_{n+1} → S_n, pix2pix on D_n's pairs with `cfg` seeded by
/// `seed`, after checking that D_n was collected on the `obs_dim` values the policy acts on.
/// `progress` hears ("translation", fraction). Returns the pairs, g_n and a report holding
/// `translation/final_loss` (the last logged L1 term, standardised units).
pub fn translate_stage<'a>(
    data: &'a Dataset,
    obs_dim: usize,
    cfg: &ReconConfig,
    seed: u64,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<(Paired<'a>, Reconstructor, BTreeMap<String, f64>)> {
    let p = paired(data)?;
    if p.old_dim != obs_dim {
        return Err(AlgoError::Invalid(format!(
            "D_n was collected on {} observations, the policy acts on {obs_dim}",
            p.old_dim
        )));
    }
    let rc = ReconConfig {
        seed,
        ..cfg.clone()
    };
    let (total, every) = (rc.iterations.max(1) as f64, (rc.iterations / 20).max(1));
    let (g, log) =
        reconstruction::train(p.new, p.old, p.new_dim, p.old_dim, &rc, every, &mut |r| {
            progress("translation", r.iteration as f64 / total)
        })?;
    let mut report = BTreeMap::new();
    if let Some(l) = log.last() {
        report.insert("translation/final_loss".into(), l.recon_loss as f64);
    }
    Ok((p, g, report))
}
