//! The state reconstruction model g_n : S_{n+1} → S_n of Lapse (paper §3.1, appendix C.2, Alg. 1):
//! a conditional GAN in the manner of pix2pix (Isola et al. 2017) with an L_p term, trained on
//! the paired observations (s_n, s_{n+1}) of the overlap period, so that the old policy can be
//! reused as π_{n+1}^recon = π_n ∘ g_n.
//!
//! - Eq. 1: L_GAN = E[log d_n(s_{n+1}, s_n) + log(1 − d_n(s_{n+1}, ŝ_n))], ŝ_n = g_n(s_{n+1});
//!   d_n maximises it, g_n minimises it;
//! - Eq. 2: L_Lp = E[‖s_n − ŝ_n‖_p], implemented as in the authors' code as a mean over batch and
//!   dimensions: the mean squared error for p = 2 (vector tasks) and the mean absolute error for
//!   p = 1 (the paper's choice for pixels, "less blurring");
//! - Eq. 3: L_recon = L_GAN + λ·L_Lp, λ = 10 (the paper's best value, Figure 5(b));
//! - Alg. 1: per iteration, sample a batch of pairs, take one discriminator step, then one
//!   generator step on L_recon.
//!
//! As the authors' public code: the generator is an MLP new_dim → 64 → 64 → old_dim (ReLU, linear
//! output); the discriminator an MLP on cat(s_{n+1}, s_n or ŝ_n), (new_dim + old_dim) → 64 → 64 → 1
//! with a sigmoid; the discriminator loss ½(BCE(d(real), 1) + BCE(d(fake), 0)) on the detached
//! fake, the generator loss BCE(d(fake), 1) + λ·L_Lp (the non-saturating form of Eq. 1's
//! generator side); batch 32 drawn with replacement, Adam with learning rate 3e-4 for both
//! networks, 10,000 iterations.
//!
//! Two implementation choices of ours, both stated:
//! - the discriminator outputs a logit and the binary cross-entropies are computed from it with
//!   log-sigmoid (BCE(x, 1) = −log σ(x), BCE(x, 0) = −log σ(−x)), which equals sigmoid-then-log
//!   but never takes the log of a saturated 0 or 1;
//! - inputs and targets are standardised per dimension with the training pairs' mean and
//!   standard deviation (+1e-3) inside the reconstructor, so that raw MuJoCo observations whose
//!   dimensions differ in scale by orders of magnitude train well with one learning rate. The L_p
//!   term and the discriminator therefore work in standardised units; [`Reconstructor`] takes and
//!   returns raw values (the new stage's and the old stage's own units).
//!
//! `adversarial: false` drops the discriminator and trains g_n on λ·L_Lp alone (plain
//! regression), for ablations.
use crate::error::{AlgoError, Result};
use crate::nn::{Activation, Dense, Mlp, MlpConfig, device, load_mlp, save_mlp};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::activation::log_sigmoid;
use burn::tensor::{Device, Tensor, TensorData};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The format string of `reconstructor.json`.
pub const FORMAT: &str = "serl-bench/reconstructor/1";
/// The `kind` of the generator's network checkpoint.
const GENERATOR_KIND: &str = "lapse/reconstruction_generator";
const META_FILE: &str = "reconstructor.json";
const GENERATOR_FILE: &str = "generator.mlp";

/// The reconstruction model's settings; the defaults are the authors'.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReconConfig {
    /// Training iterations T_max (one discriminator and one generator step each).
    pub iterations: usize,
    pub batch_size: usize,
    /// Adam's learning rate, for the generator and the discriminator.
    pub learning_rate: f64,
    /// λ of Eq. 3.
    pub lambda: f32,
    /// p of Eq. 2: 2 (mean squared error) or 1 (mean absolute error).
    pub p: u8,
    /// Hidden widths of the generator and of the discriminator.
    pub hidden: Vec<usize>,
    /// `false`: no discriminator, g_n trained on λ·L_Lp alone (ablation).
    pub adversarial: bool,
    /// `true` (an option of ours; the paper's and the authors' g_n is the MLP alone): g_n =
    /// a least-squares linear map plus the cGAN's MLP on what the map leaves, see
    /// [`linear_part`].
    pub linear_skip: bool,
    /// ε/rows of the linear part's ridge (standardised units, where every input has variance 1):
    /// larger values shrink the directions the training pairs barely span.
    pub linear_ridge: f64,
    /// Seeds the initial weights and the minibatches.
    pub seed: u64,
}

impl Default for ReconConfig {
    fn default() -> Self {
        Self {
            iterations: 10_000,
            batch_size: 32,
            learning_rate: 3e-4,
            lambda: 10.0,
            p: 2,
            hidden: vec![64, 64],
            adversarial: true,
            linear_skip: false,
            linear_ridge: 1e-3,
            seed: 0,
        }
    }
}

/// Losses of one logged row: means over the iterations since the previous row.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ReconLogRow {
    pub iteration: usize,
    /// ½(BCE(d(real), 1) + BCE(d(fake), 0)); 0 without the discriminator.
    #[serde(rename = "losses/d_loss")]
    pub d_loss: f32,
    /// The generator's objective, BCE(d(fake), 1) + λ·L_Lp (λ·L_Lp alone without the discriminator).
    #[serde(rename = "losses/g_loss")]
    pub g_loss: f32,
    /// L_Lp (Eq. 2) in standardised units of the old stage.
    #[serde(rename = "losses/recon_loss")]
    pub recon_loss: f32,
}

/// A trained g_n: the generator with the standardisation statistics of its training pairs.
#[derive(Debug)]
pub struct Reconstructor {
    pub generator: Mlp,
    pub generator_config: MlpConfig,
    /// Per-dimension mean and standard deviation (+1e-3) of s_{n+1} (inputs) and s_n (targets).
    pub in_mean: Vec<f32>,
    pub in_std: Vec<f32>,
    pub out_mean: Vec<f32>,
    pub out_std: Vec<f32>,
    /// The settings it was trained with.
    pub config: ReconConfig,
    /// With `linear_skip`: W, `new_dim × old_dim` row-major, in standardised units — the
    /// generator's output is added to x·W.
    pub linear: Option<Vec<f32>>,
    /// `generator` on plain buffers, for reconstructing.
    fast: Dense,
}

/// What `reconstructor.json` holds.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Meta {
    format: String,
    new_dim: usize,
    old_dim: usize,
    generator: MlpConfig,
    config: ReconConfig,
    in_mean: Vec<f32>,
    in_std: Vec<f32>,
    out_mean: Vec<f32>,
    out_std: Vec<f32>,
    /// Absent in files written before the option (no linear part).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    linear: Option<Vec<f32>>,
}

impl Reconstructor {
    /// Size of s_{n+1}, the input.
    pub fn new_dim(&self) -> usize {
        self.in_mean.len()
    }
    /// Size of s_n, the output.
    pub fn old_dim(&self) -> usize {
        self.out_mean.len()
    }
    /// Number of scalars in the generator (what deployment stores and runs).
    pub fn parameter_count(&self) -> usize {
        self.generator.num_params() + self.linear.as_ref().map_or(0, |w| w.len())
    }

    /// ŝ_n = g_n(s_{n+1}) for one raw observation of the new stage, in the old stage's raw units.
    /// Errs when `s_new` is not `new_dim` long; non-finite inputs give non-finite outputs.
    pub fn reconstruct(&self, s_new: &[f64]) -> Result<Vec<f64>> {
        if s_new.len() != self.new_dim() {
            return Err(AlgoError::Invalid(format!(
                "the reconstructor takes {} values of the new stage, got {}",
                self.new_dim(),
                s_new.len()
            )));
        }
        self.reconstruct_batch(s_new)
    }

    /// [`reconstruct`](Self::reconstruct) for `rows.len() / new_dim` observations laid out row
    /// after row; returns as many rows of `old_dim` values.
    pub fn reconstruct_batch(&self, rows: &[f64]) -> Result<Vec<f64>> {
        let n = self.whole_rows(rows)?;
        if n == 0 {
            return Ok(Vec::new());
        }
        let x = standardise(rows, self.new_dim(), &self.in_mean, &self.in_std);
        let mut y = self.fast.forward(&x, n);
        if let Some(w) = &self.linear {
            add_linear(&x, w, self.new_dim(), self.old_dim(), &mut y);
        }
        Ok(self.unstandardise(&y))
    }

    /// Rows through a linear map `w` alone (`new_dim × old_dim`, row-major, in this g's
    /// standardised units: `self.linear`, or [`fit_linear`](Self::fit_linear)'s) — g with the
    /// generator's output set to zero.
    pub fn reconstruct_linear(&self, w: &[f32], rows: &[f64]) -> Result<Vec<f64>> {
        let (nd, od) = (self.new_dim(), self.old_dim());
        if w.len() != nd * od {
            return Err(AlgoError::Invalid(format!(
                "a linear map of {} values is not {nd} × {od}",
                w.len()
            )));
        }
        let n = self.whole_rows(rows)?;
        let x = standardise(rows, nd, &self.in_mean, &self.in_std);
        let mut y = vec![0f32; n * od];
        add_linear(&x, w, nd, od, &mut y);
        Ok(self.unstandardise(&y))
    }

    /// W fitted to raw pairs (rows of s_{n+1} in `new_obs`, of s_n in `old_obs`) in this g's
    /// standardisation, by the fit `linear_skip` makes ([`linear_part`]) with another `ridge`.
    pub fn fit_linear(&self, new_obs: &[f64], old_obs: &[f64], ridge: f64) -> Vec<f32> {
        let (nd, od) = (self.new_dim(), self.old_dim());
        let x = standardise(new_obs, nd, &self.in_mean, &self.in_std);
        let y = standardise(old_obs, od, &self.out_mean, &self.out_std);
        linear_part(&x, &y, nd, od, ridge)
    }

    /// The number of rows in `rows`, or an error when they are not whole rows of `new_dim`.
    fn whole_rows(&self, rows: &[f64]) -> Result<usize> {
        let nd = self.new_dim();
        if !rows.len().is_multiple_of(nd) {
            return Err(AlgoError::Invalid(format!(
                "{} values are not whole rows of the new stage's {nd}",
                rows.len()
            )));
        }
        Ok(rows.len() / nd)
    }

    /// Standardised outputs back to the old stage's raw units.
    fn unstandardise(&self, y: &[f32]) -> Vec<f64> {
        y.chunks(self.old_dim())
            .flat_map(|r| {
                r.iter()
                    .zip(self.out_mean.iter().zip(&self.out_std))
                    .map(|(v, (m, s))| *v as f64 * *s as f64 + *m as f64)
            })
            .collect()
    }

    /// Writes `generator.mlp` (versioned network checkpoint) and `reconstructor.json` (format,
    /// sizes, settings, standardisation statistics) into `dir`, creating it if needed.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let err = |e: std::io::Error| AlgoError::Checkpoint {
            path: dir.display().to_string(),
            message: e.to_string(),
        };
        std::fs::create_dir_all(dir).map_err(err)?;
        save_mlp(
            &dir.join(GENERATOR_FILE),
            GENERATOR_KIND,
            &self.generator_config,
            &self.generator,
        )?;
        let meta = Meta {
            format: FORMAT.into(),
            new_dim: self.new_dim(),
            old_dim: self.old_dim(),
            generator: self.generator_config.clone(),
            config: self.config.clone(),
            in_mean: self.in_mean.clone(),
            in_std: self.in_std.clone(),
            out_mean: self.out_mean.clone(),
            out_std: self.out_std.clone(),
            linear: self.linear.clone(),
        };
        std::fs::write(
            dir.join(META_FILE),
            serde_json::to_string_pretty(&meta).expect("json"),
        )
        .map_err(err)
    }

    /// Reads a reconstructor saved by [`save`](Self::save), refusing one of another format or one
    /// that does not map `new_dim` values to `old_dim` values.
    pub fn load(dir: &Path, new_dim: usize, old_dim: usize) -> Result<Reconstructor> {
        let path = dir.join(META_FILE);
        let bad = |m: String| AlgoError::Checkpoint {
            path: path.display().to_string(),
            message: m,
        };
        let text = std::fs::read_to_string(&path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("corrupt: {e}")))?;
        if v["format"] != FORMAT {
            return Err(bad(format!("format {}, expected {FORMAT}", v["format"])));
        }
        let meta: Meta = serde_json::from_value(v).map_err(|e| bad(format!("corrupt: {e}")))?;
        if (meta.new_dim, meta.old_dim) != (new_dim, old_dim) {
            return Err(bad(format!(
                "reconstructs {} old-stage values from {} new-stage values, this run needs {old_dim} from {new_dim}",
                meta.old_dim, meta.new_dim
            )));
        }
        let sizes = &meta.generator.sizes;
        if sizes.first() != Some(&new_dim) || sizes.last() != Some(&old_dim) {
            return Err(bad(format!(
                "the generator's sizes {sizes:?} disagree with {new_dim} → {old_dim}"
            )));
        }
        let stats_ok = |m: &[f32], s: &[f32], d: usize| {
            m.len() == d
                && s.len() == d
                && m.iter().all(|v| v.is_finite())
                && s.iter().all(|v| v.is_finite() && *v > 0.0)
        };
        if !stats_ok(&meta.in_mean, &meta.in_std, new_dim)
            || !stats_ok(&meta.out_mean, &meta.out_std, old_dim)
        {
            return Err(bad(
                "standardisation statistics of the wrong size, non-finite or with a non-positive std"
                    .into(),
            ));
        }
        if meta
            .linear
            .as_ref()
            .is_some_and(|w| w.len() != new_dim * old_dim || w.iter().any(|v| !v.is_finite()))
        {
            return Err(bad(format!(
                "the linear part is not {new_dim} × {old_dim} finite values"
            )));
        }
        let device = device();
        let generator = load_mlp(
            &dir.join(GENERATOR_FILE),
            GENERATOR_KIND,
            &meta.generator,
            &device,
        )?;
        Ok(Reconstructor {
            fast: Dense::from_mlp(&generator),
            generator,
            generator_config: meta.generator,
            in_mean: meta.in_mean,
            in_std: meta.in_std,
            out_mean: meta.out_mean,
            out_std: meta.out_std,
            config: meta.config,
            linear: meta.linear,
        })
    }
}

fn t2(v: Vec<f32>, r: usize, c: usize, d: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [r, c]), d)
}

/// Per-dimension mean and standard deviation + 1e-3 of `rows` (`d` values each), in f64.
pub(crate) fn stats(rows: &[f64], d: usize) -> (Vec<f32>, Vec<f32>) {
    let n = (rows.len() / d) as f64;
    let mut mean = vec![0f64; d];
    for r in rows.chunks(d) {
        mean.iter_mut().zip(r).for_each(|(m, v)| *m += v / n);
    }
    let mut var = vec![0f64; d];
    for r in rows.chunks(d) {
        var.iter_mut()
            .zip(r.iter().zip(&mean))
            .for_each(|(s, (v, m))| *s += (v - m).powi(2) / n);
    }
    (
        mean.iter().map(|m| *m as f32).collect(),
        var.iter().map(|v| (v.sqrt() + 1e-3) as f32).collect(),
    )
}

fn standardise(rows: &[f64], d: usize, mean: &[f32], std: &[f32]) -> Vec<f32> {
    rows.chunks(d)
        .flat_map(|r| {
            r.iter()
                .zip(mean.iter().zip(std))
                .map(|(v, (m, s))| ((v - *m as f64) / *s as f64) as f32)
        })
        .collect()
}

fn check(cfg: &ReconConfig) -> Result<()> {
    let bad = |m: &str| Err(AlgoError::Invalid(format!("reconstruction config: {m}")));
    if cfg.batch_size == 0 {
        return bad("batch_size must be at least 1");
    }
    if !(cfg.learning_rate.is_finite() && cfg.learning_rate > 0.0) {
        return bad("learning_rate must be positive and finite");
    }
    if !(cfg.lambda.is_finite() && cfg.lambda >= 0.0) {
        return bad("lambda must be non-negative and finite");
    }
    if !(cfg.linear_ridge.is_finite() && cfg.linear_ridge > 0.0) {
        return bad("linear_ridge must be positive and finite");
    }
    if cfg.p != 1 && cfg.p != 2 {
        return bad("p must be 1 (mean absolute error) or 2 (mean squared error)");
    }
    if cfg.hidden.contains(&0) {
        return bad("hidden widths must be positive");
    }
    if !cfg.adversarial && cfg.lambda == 0.0 {
        return bad("without the discriminator, lambda = 0 leaves nothing to train");
    }
    Ok(())
}

/// Trains g_n on paired rows: `new_obs` holds s_{n+1} (`new_dim` values per row), `old_obs` the
/// matching s_n (`old_dim` values per row), in raw units. `on_log` sees a row every `log_every`
/// iterations (never when 0); the rows are returned too.
pub fn train(
    new_obs: &[f64],
    old_obs: &[f64],
    new_dim: usize,
    old_dim: usize,
    cfg: &ReconConfig,
    log_every: usize,
    on_log: &mut dyn FnMut(&ReconLogRow),
) -> Result<(Reconstructor, Vec<ReconLogRow>)> {
    if new_dim == 0 || old_dim == 0 {
        return Err(AlgoError::Invalid(format!(
            "reconstruction needs observations of at least one value (new_dim {new_dim}, old_dim {old_dim})"
        )));
    }
    if !new_obs.len().is_multiple_of(new_dim) || !old_obs.len().is_multiple_of(old_dim) {
        return Err(AlgoError::Invalid(format!(
            "reconstruction: {} new-stage values are not rows of {new_dim}, or {} old-stage values not rows of {old_dim}",
            new_obs.len(),
            old_obs.len()
        )));
    }
    let n = new_obs.len() / new_dim;
    if old_obs.len() / old_dim != n {
        return Err(AlgoError::Invalid(format!(
            "reconstruction needs paired rows: {n} new-stage rows but {} old-stage rows",
            old_obs.len() / old_dim
        )));
    }
    if n < 2 {
        return Err(AlgoError::Invalid(format!(
            "reconstruction needs at least 2 paired rows (got {n})"
        )));
    }
    if new_obs.iter().chain(old_obs).any(|v| !v.is_finite()) {
        return Err(AlgoError::Invalid(
            "the paired observations hold NaN or infinite values".into(),
        ));
    }
    check(cfg)?;

    let (in_mean, in_std) = stats(new_obs, new_dim);
    let (out_mean, out_std) = stats(old_obs, old_dim);
    let x_all = standardise(new_obs, new_dim, &in_mean, &in_std);
    let mut y_all = standardise(old_obs, old_dim, &out_mean, &out_std);
    // With the linear skip the cGAN learns what x·W leaves: (x, y) ↦ (x, y − x·W) is a bijection,
    // so a conditional GAN on the residual is the same problem as on y.
    let linear = cfg
        .linear_skip
        .then(|| linear_part(&x_all, &y_all, new_dim, old_dim, cfg.linear_ridge));
    if let Some(w) = &linear {
        let mut fit = vec![0f32; y_all.len()];
        add_linear(&x_all, w, new_dim, old_dim, &mut fit);
        y_all.iter_mut().zip(&fit).for_each(|(y, l)| *y -= l);
    }

    let dev = device().autodiff();
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let sizes = |i: usize, o: usize| {
        std::iter::once(i)
            .chain(cfg.hidden.iter().copied())
            .chain(std::iter::once(o))
            .collect::<Vec<_>>()
    };
    let g_cfg = MlpConfig::new(sizes(new_dim, old_dim), Activation::Relu);
    let d_cfg = MlpConfig::new(sizes(new_dim + old_dim, 1), Activation::Relu);
    // The discriminator is drawn even when unused, so that with and without it (the ablation)
    // the generator starts from the same weights and sees the same minibatches.
    let mut generator = g_cfg.init(&dev, &mut rng);
    let d_init = d_cfg.init(&dev, &mut rng);
    let mut disc = cfg.adversarial.then_some(d_init);
    let mut g_opt = AdamConfig::new().init();
    let mut d_opt = AdamConfig::new().init();
    let b = cfg.batch_size;
    let lambda = cfg.lambda;
    let mut log = Vec::new();
    let mut sums = [0f64; 3];
    let mut since = 0usize;
    for it in 1..=cfg.iterations {
        let idx: Vec<usize> = (0..b).map(|_| rng.random_range(0..n)).collect();
        let gather = |src: &[f32], w: usize| -> Vec<f32> {
            idx.iter()
                .flat_map(|&i| src[i * w..(i + 1) * w].iter().copied())
                .collect()
        };
        let s_new = t2(gather(&x_all, new_dim), b, new_dim, &dev);
        let s_old = t2(gather(&y_all, old_dim), b, old_dim, &dev);
        // ŝ_n = g_n(s_{n+1}); the generator does not change during the discriminator step, so
        // the same forward pass serves both steps.
        let fake = generator.forward(s_new.clone());
        let mut d_val = 0f32;
        let mut g_adv = None;
        if let Some(d) = disc.take() {
            // Discriminator step: real and (detached) fake pairs in one forward pass.
            let pairs = Tensor::cat(
                vec![
                    Tensor::cat(vec![s_new.clone(), s_old.clone()], 1),
                    Tensor::cat(vec![s_new.clone(), fake.clone().detach()], 1),
                ],
                0,
            );
            let logits = d.forward(pairs);
            let real = logits.clone().narrow(0, 0, b);
            let fake_logit = logits.narrow(0, b, b);
            // ½(BCE(d(real), 1) + BCE(d(fake), 0)) = −½(mean log σ(real) + mean log σ(−fake)).
            let d_loss = (log_sigmoid(real).mean() + log_sigmoid(-fake_logit).mean()) * (-0.5);
            d_val = d_loss.clone().into_scalar::<f32>();
            let grads = GradientsParams::from_grads(d_loss.backward(), &d);
            let d = d_opt.step(cfg.learning_rate, d, grads);
            // The generator's adversarial term, BCE(d(s_{n+1}, ŝ_n), 1), under the updated d.
            let logit = d.forward(Tensor::cat(vec![s_new, fake.clone()], 1));
            g_adv = Some(-log_sigmoid(logit).mean());
            disc = Some(d);
        }
        let diff = fake - s_old;
        let lp = if cfg.p == 1 {
            diff.abs().mean()
        } else {
            diff.powi_scalar(2).mean()
        };
        let lp_val = lp.clone().into_scalar::<f32>();
        let g_loss = match g_adv {
            Some(adv) => adv + lp * lambda,
            None => lp * lambda,
        };
        let g_val = g_loss.clone().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(g_loss.backward(), &generator);
        generator = g_opt.step(cfg.learning_rate, generator, grads);

        sums[0] += d_val as f64;
        sums[1] += g_val as f64;
        sums[2] += lp_val as f64;
        since += 1;
        if log_every > 0 && it % log_every == 0 {
            let k = since as f64;
            let row = ReconLogRow {
                iteration: it,
                d_loss: (sums[0] / k) as f32,
                g_loss: (sums[1] / k) as f32,
                recon_loss: (sums[2] / k) as f32,
            };
            on_log(&row);
            log.push(row);
            sums = [0.0; 3];
            since = 0;
        }
    }
    let generator = generator.valid();
    Ok((
        Reconstructor {
            fast: Dense::from_mlp(&generator),
            generator,
            generator_config: g_cfg,
            in_mean,
            in_std,
            out_mean,
            out_std,
            config: cfg.clone(),
            linear,
        },
        log,
    ))
}

/// The linear part of g_n with `linear_skip`: W = argmin ‖Y − XW‖² + ε‖W‖², ε = `ridge` · rows, on
/// the standardised training pairs (rows of X: s_{n+1}, of Y: s_n; both centred, so no
/// intercept), by a Cholesky solve of (XᵀX + εI) W = XᵀY (nalgebra). Most of the paper's
/// evolutions are linear in s_n — rotations, the linear map, added sensors (W ignores them) —
/// which W inverts exactly, where the MLP alone approximates even the identity with an error that
/// the policy then sees; a removed sensor is predicted by its best linear estimate and the cGAN
/// adds what is nonlinear.
pub fn linear_part(x: &[f32], y: &[f32], nd: usize, od: usize, ridge: f64) -> Vec<f32> {
    let n = x.len() / nd;
    let xm = nalgebra::DMatrix::from_row_iterator(n, nd, x.iter().map(|v| *v as f64));
    let ym = nalgebra::DMatrix::from_row_iterator(n, od, y.iter().map(|v| *v as f64));
    let mut a = xm.transpose() * &xm;
    for i in 0..nd {
        a[(i, i)] += ridge * n as f64;
    }
    let rhs = xm.transpose() * ym;
    let w = match a.clone().cholesky() {
        Some(c) => c.solve(&rhs),
        None => nalgebra::DMatrix::zeros(nd, od),
    };
    (0..nd)
        .flat_map(|i| (0..od).map(move |j| (i, j)))
        .map(|(i, j)| w[(i, j)] as f32)
        .collect()
}

/// out += x·W for rows of `x` (`nd` values) and `w` (`nd × od`, row-major).
fn add_linear(x: &[f32], w: &[f32], nd: usize, od: usize, out: &mut [f32]) {
    for (xr, yr) in x.chunks_exact(nd).zip(out.chunks_exact_mut(od)) {
        for (i, xi) in xr.iter().enumerate() {
            let wr = &w[i * od..(i + 1) * od];
            yr.iter_mut().zip(wr).for_each(|(y, wij)| *y += xi * wij);
        }
    }
}
