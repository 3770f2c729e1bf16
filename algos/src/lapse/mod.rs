//! Lapse (the paper's §3): reconstruction g_n (Eq. 1–3), the offline adaptive policy (Eq. 6–7, 41),
//! the adaptive weight κ (Eq. 9) and the recursive ensemble with pruning (Eq. 8, appendix D.3).
//! One file per component; [`adapt`] runs one stage of Alg. 3 with them.
pub mod ensemble;
pub mod kappa;
pub mod offline;
pub mod reconstruction;
pub mod seed_average;

use crate::backbones::td3_bc::{self, Td3BcConfig};
use crate::error::{AlgoError, Result};
pub use ensemble::{Blend, LapsePolicy, StagePolicy};
pub use kappa::Divergence;
use reconstruction::ReconConfig;
use seed_average::Averaged;
use serde::{Deserialize, Serialize};
use serl_evolutions::dataset::Dataset;
use std::collections::BTreeMap;

/// Everything Lapse's adaptation needs (Table 3 defaults), and the ablation switches of Figure 5/12.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LapseConfig {
    pub recon: ReconConfig,
    /// TD3+BC for π^off, Lapse's settings by default ([`offline::lapse_td3_bc`]); `alpha` is
    /// replaced by β_{n+1} at every stage. The zoo reads a run config's `[lapse]` over
    /// `LapseConfig::default()` key by key, so keys a run leaves out keep Lapse's values (the
    /// smoothing weight 0.1), not plain TD3+BC's.
    pub offline: Td3BcConfig,
    /// β_max and τ of β_{n+1} = β_max(1 − exp(−τ n)) (§3.2, with Eq. 6–7).
    pub beta_max: f32,
    pub tau_adapt: f32,
    pub divergence: Divergence,
    /// Pruning threshold on the occupancy weights (appendix D.3; 0 keeps everything).
    pub prune_threshold: f64,
    /// `--no-recon`: no reconstruction path (κ = 0, π = π^off).
    pub no_recon: bool,
    /// `--no-offline`: no offline policy (κ = 1, π = π_n ∘ g_n).
    pub no_offline: bool,
    /// `--fixed-kappa K`: κ = K at every stage instead of Eq. 9.
    pub fixed_kappa: Option<f64>,
    /// Trajectories of D_n (its last ones) held out from training g_n and π^off and used alone for
    /// κ's divergences, so that Eq. 9 compares how each candidate generalises rather than how well
    /// it fits its own training data. 0 (the default, the paper and the authors' code): both are
    /// trained on all of D_n and the divergences are computed on it. Applied only where Eq. 9 is
    /// (both candidates, no fixed κ) and when D_n has more trajectories than K and ≥ 2 rows are
    /// left to train on; `kappa/holdout_rows` reports the rows held out (0 when none).
    pub kappa_holdout: usize,
    /// Compare the executed actions, clip(·, ±max_action), in κ's divergences instead of the raw
    /// outputs (default false: raw, as the authors' code).
    pub kappa_executed: bool,
    /// How π_n combines its members' actions: `mean` (Eq. 8's linear blend, the default) or
    /// `mode` (the heaviest member alone, [`Blend::Mode`]) or `switch` (Eq. 8 with κ rounded,
    /// [`Blend::Switch`]).
    pub blend: Blend,
    /// With a hold-out (`kappa_holdout`): once κ is decided by the members trained without the
    /// held-out trajectories, train g_n and π^off_{n+1} again on all of D_n (same seeds) and let
    /// those act (an option of ours, default false: the held-out members act). Costs a second
    /// training of both per stage.
    pub kappa_refit: bool,
    /// K: trainings of g_n and of π^off_{n+1} per stage, each component acting with the average
    /// of its K copies ([`seed_average`]; 1, the default, is the paper).
    pub copies: usize,
}

impl Default for LapseConfig {
    fn default() -> Self {
        Self {
            recon: ReconConfig::default(),
            offline: offline::lapse_td3_bc(),
            beta_max: 2.5,
            tau_adapt: 0.5,
            divergence: Divergence::Kl,
            prune_threshold: 0.2,
            no_recon: false,
            no_offline: false,
            fixed_kappa: None,
            kappa_holdout: 0,
            kappa_executed: false,
            kappa_refit: false,
            blend: Blend::Mean,
            copies: 1,
        }
    }
}

impl LapseConfig {
    pub fn validate(&self) -> Result<()> {
        if self.no_recon && self.no_offline {
            return Err(AlgoError::Invalid(
                "lapse: --no-recon and --no-offline together leave no policy".into(),
            ));
        }
        if let Some(k) = self.fixed_kappa
            && !(0.0..=1.0).contains(&k)
        {
            return Err(AlgoError::Invalid(format!(
                "lapse: fixed_kappa must be in [0, 1], got {k}"
            )));
        }
        let o = &self.offline;
        if o.batch_size == 0 || o.policy_freq == 0 || o.iterations == 0 {
            return Err(AlgoError::Invalid(
                "lapse: offline batch_size, policy_freq and iterations must be ≥ 1".into(),
            ));
        }
        if self.recon.iterations == 0 || self.recon.batch_size == 0 {
            return Err(AlgoError::Invalid(
                "lapse: recon iterations and batch_size must be ≥ 1".into(),
            ));
        }
        if !(1..=64).contains(&self.copies) {
            return Err(AlgoError::Invalid(format!(
                "lapse: copies must be in 1..=64, got {}",
                self.copies
            )));
        }
        if !(0.0..1.0).contains(&self.prune_threshold) {
            return Err(AlgoError::Invalid(format!(
                "lapse: prune_threshold must be in [0, 1), got {}",
                self.prune_threshold
            )));
        }
        Ok(())
    }
}

/// Rows of D_n's last `k` trajectories, or 0 when there is nothing to hold out (k = 0, no more
/// than k trajectories, or episode lengths that do not add up to the rows).
fn holdout_rows(data: &Dataset, k: usize) -> usize {
    let lengths = &data.episode_lengths;
    let total: u128 = lengths.iter().map(|&l| l as u128).sum();
    if k == 0 || lengths.len() <= k || total != data.len() as u128 {
        return 0;
    }
    lengths[lengths.len() - k..]
        .iter()
        .map(|&l| l as usize)
        .sum()
}

/// One stage of Lapse (Alg. 3, lines 4–8) from D_n alone: g_n, π^off_{n+1} with β_{n+1}, κ_{n+1}
/// (Eq. 9 with `j_ratio` = J_n(π_n)/J_0(π_0)), and the new ensemble member. `n` is the index of
/// the evolution (0 for the first). `seed` seeds both trainings (copy k of each, with
/// `cfg.copies` > 1, is seeded 2k further on, so copy 0 is the single-copy training). Returns the
/// stage's scalars: `kappa`, `beta`, `recon/final_loss`, `offline/critic_loss` (none when β = 0:
/// no critic is trained), `offline/bc_loss`, `offline/smoothing_loss` (means over the copies), `divergence/recon`, `divergence/offline`,
/// `kappa/holdout_rows`, `ensemble/members`, `ensemble/parameters`.
pub fn adapt(
    policy: &mut LapsePolicy,
    cfg: &LapseConfig,
    data: &Dataset,
    n: usize,
    j_ratio: f64,
    seed: u64,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<BTreeMap<String, f64>> {
    cfg.validate()?;
    policy.blend = cfg.blend;
    let mut report = BTreeMap::new();
    let split = Split::of(policy, cfg, data, n)?;
    report.insert("kappa/holdout_rows".into(), (split.rows - split.fit) as f64);
    let beta = offline::beta(n, cfg.beta_max, cfg.tau_adapt);
    report.insert("beta".into(), beta as f64);
    let stage = (data, beta, seed);
    let (recon, off) = train_members(policy, cfg, &split, stage, &mut report, progress)?;
    let kappa = stage_kappa(
        policy,
        cfg,
        data,
        &split,
        recon.as_ref(),
        off.as_ref(),
        j_ratio,
        &mut report,
    )?;
    report.insert("kappa".into(), kappa);
    let (recon, off) = if cfg.kappa_refit && split.fit < split.rows {
        // κ was decided by members that never saw the held-out rows; the ones that act see all.
        let full = Split {
            fit: split.rows,
            ..split
        };
        train_members(policy, cfg, &full, stage, &mut report, progress)?
    } else {
        (recon, off)
    };
    policy.push(StagePolicy {
        recon,
        offline: off,
        kappa,
        obs_dim: split.nd,
        recon_weights: None,
    });
    policy.prune(cfg.prune_threshold);
    report.insert("ensemble/members".into(), policy.active_members() as f64);
    report.insert(
        "ensemble/parameters".into(),
        policy.parameter_count() as f64,
    );
    Ok(report)
}

/// D_n's observation rows checked and split: rows `0..fit` train g_n and π^off, rows
/// `eval_from..rows` give κ's divergences (all of D_n without a hold-out).
#[derive(Clone, Copy)]
struct Split<'a> {
    old: &'a [f64],
    new: &'a [f64],
    rows: usize,
    od: usize,
    nd: usize,
    fit: usize,
    eval_from: usize,
}

impl<'a> Split<'a> {
    fn of(policy: &LapsePolicy, cfg: &LapseConfig, data: &'a Dataset, n: usize) -> Result<Self> {
        let old = offline::rows(&data.obs)?;
        let new = offline::rows(&data.obs_next_stage)?;
        let rows = data.len();
        if rows < 2
            || old.len() % rows != 0
            || new.len() % rows != 0
            || old.is_empty()
            || new.is_empty()
        {
            return Err(AlgoError::Invalid(format!(
                "D_{n}: {rows} rows with {} old and {} new values — need ≥ 2 rows and whole, non-empty observations",
                old.len(),
                new.len()
            )));
        }
        let (od, nd) = (old.len() / rows, new.len() / rows);
        if od != policy.obs_dim() {
            return Err(AlgoError::Invalid(format!(
                "D_{n} was collected on {od} observations, the policy acts on {}",
                policy.obs_dim()
            )));
        }
        let ad = data.meta.action_dim;
        if data.actions.len() != rows * ad {
            return Err(AlgoError::Invalid(format!(
                "D_{n}: {} action values for {rows} rows of {ad}",
                data.actions.len()
            )));
        }
        // Only where Eq. 9 is used (both candidates, no fixed κ): elsewhere the rows would be lost.
        let eq9 = !cfg.no_recon && !cfg.no_offline && cfg.fixed_kappa.is_none();
        let held = if eq9 {
            holdout_rows(data, cfg.kappa_holdout)
        } else {
            0
        };
        let fit = if held > 0 && rows - held >= 2 {
            rows - held
        } else {
            rows
        };
        let eval_from = if fit < rows { fit } else { 0 };
        Ok(Self {
            old,
            new,
            rows,
            od,
            nd,
            fit,
            eval_from,
        })
    }
}

/// The stage's two candidates trained on `split`'s fit rows (none where an ablation drops one):
/// g_n and π^off_{n+1} with α = β_{n+1}, from D_n, β and the stage's seed in `stage`.
fn train_members(
    policy: &LapsePolicy,
    cfg: &LapseConfig,
    split: &Split,
    (data, beta, seed): (&Dataset, f32, u64),
    report: &mut BTreeMap<String, f64>,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<Members> {
    let recon = if cfg.no_recon {
        None
    } else {
        Some(train_recon(cfg, split, seed, report, progress)?)
    };
    let off = if cfg.no_offline {
        None
    } else {
        let t = offline::transitions(data, true)?.truncate(split.fit);
        Some(train_offline(
            cfg, policy, &t, beta, seed, report, progress,
        )?)
    };
    Ok((recon, off))
}

/// A stage's g_n and π^off_{n+1}, each the average of its copies.
type Members = (
    Option<Averaged<reconstruction::Reconstructor>>,
    Option<Averaged<td3_bc::Td3BcPolicy>>,
);

/// g_n: s_{n+1} → s_n (Eq. 1–3), `cfg.copies` trainings averaged.
fn train_recon(
    cfg: &LapseConfig,
    split: &Split,
    seed: u64,
    report: &mut BTreeMap<String, f64>,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<Averaged<reconstruction::Reconstructor>> {
    let (od, nd, fit) = (split.od, split.nd, split.fit);
    let (old_fit, new_fit) = (&split.old[..fit * od], &split.new[..fit * nd]);
    let mut copies = Vec::with_capacity(cfg.copies);
    let mut loss = 0.0;
    for k in 0..cfg.copies {
        let rc = ReconConfig {
            seed: seed.wrapping_add(2 * k as u64),
            ..cfg.recon.clone()
        };
        let total = (rc.iterations.max(1) * cfg.copies) as f64;
        let done = (k * rc.iterations) as f64;
        let every = (rc.iterations / 20).max(1);
        let (g, log) = reconstruction::train(new_fit, old_fit, nd, od, &rc, every, &mut |r| {
            progress("reconstruction", (done + r.iteration as f64) / total)
        })?;
        loss += log.last().map_or(0.0, |l| l.recon_loss as f64) / cfg.copies as f64;
        copies.push(g);
    }
    report.insert("recon/final_loss".into(), loss);
    Averaged::new(copies)
}

/// π^off_{n+1} (Eq. 6–7, 41) with α = β_{n+1}, `cfg.copies` trainings averaged.
fn train_offline(
    cfg: &LapseConfig,
    policy: &LapsePolicy,
    t: &td3_bc::Transitions,
    beta: f32,
    seed: u64,
    report: &mut BTreeMap<String, f64>,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<Averaged<td3_bc::Td3BcPolicy>> {
    let mut copies = Vec::with_capacity(cfg.copies);
    let k_f = cfg.copies as f64;
    let mut means: BTreeMap<&str, f64> = BTreeMap::new();
    for k in 0..cfg.copies {
        let tc = Td3BcConfig {
            alpha: beta,
            seed: seed.wrapping_add(1 + 2 * k as u64),
            ..cfg.offline.clone()
        };
        let total = (tc.iterations.max(1) * cfg.copies) as f64;
        let done = (k * tc.iterations) as f64;
        let every = (tc.iterations / 20).max(1);
        let (p, log) = td3_bc::train(t, policy.max_action(), &tc, every, &mut |r| {
            progress("offline", (done + r.iteration as f64) / total)
        })?;
        for (key, v) in log.last().map(|l| l.report()).unwrap_or_default() {
            *means.entry(key).or_insert(0.0) += v / k_f;
        }
        copies.push(p);
    }
    // Inserted, not added: a refit (`kappa_refit`) reports its own members' losses.
    for (key, v) in means {
        report.insert(key.into(), v);
    }
    Averaged::new(copies)
}

/// κ_{n+1} (Eq. 9) from the divergences of both candidates from D_n's behaviour actions (on the
/// held-out rows, and clipped to the executed actions, as `cfg` says); 0 without π^recon, 1
/// without π^off, `cfg.fixed_kappa` when set.
#[allow(clippy::too_many_arguments)]
fn stage_kappa(
    policy: &LapsePolicy,
    cfg: &LapseConfig,
    data: &Dataset,
    split: &Split,
    recon: Option<&Averaged<reconstruction::Reconstructor>>,
    off: Option<&Averaged<td3_bc::Td3BcPolicy>>,
    j_ratio: f64,
    report: &mut BTreeMap<String, f64>,
) -> Result<f64> {
    let (g, p) = match (recon, off) {
        (None, _) => return Ok(0.0),
        (_, None) => return Ok(1.0),
        (Some(g), Some(p)) => (g, p),
    };
    let ad = data.meta.action_dim;
    let new_eval = &split.new[split.eval_from * split.nd..];
    let mut pred_recon = Vec::with_capacity(new_eval.len() / split.nd * ad);
    for r in g.reconstruct_batch(new_eval)?.chunks(split.od) {
        pred_recon.extend(policy.act(r)?);
    }
    let mut pred_off: Vec<f32> = new_eval.chunks(split.nd).flat_map(|r| p.act(r)).collect();
    let mut behaviour = data.actions[split.eval_from * ad..].to_vec();
    if cfg.kappa_executed {
        let m = policy.max_action();
        for v in pred_recon
            .iter_mut()
            .chain(pred_off.iter_mut())
            .chain(behaviour.iter_mut())
        {
            *v = v.clamp(-m, m);
        }
    }
    let sigma = policy.sigma();
    let d_r = kappa::divergence(cfg.divergence, &pred_recon, &behaviour, sigma);
    let d_o = kappa::divergence(cfg.divergence, &pred_off, &behaviour, sigma);
    report.insert("divergence/recon".into(), d_r);
    report.insert("divergence/offline".into(), d_o);
    Ok(cfg
        .fixed_kappa
        .unwrap_or_else(|| kappa::kappa(j_ratio, d_r, d_o)))
}
