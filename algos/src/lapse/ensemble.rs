//! The recursive ensemble (paper §3.3, Eq. 8) and its pruning (appendix D.3, Alg. 4):
//! π_{n+1}(s_{n+1}) = κ_{n+1} · π_n(g_n(s_{n+1})) + (1 − κ_{n+1}) · π^off_{n+1}(s_{n+1}), actions blended
//! linearly, recursively down to π_0. Unrolled, π_N is a weighted sum of its members — π_0 with
//! weight Π_{j≥1} κ_j and each π^off_i with weight (1 − κ_i) Π_{j>i} κ_j — each reached through the
//! chain of reconstructors g_{i} ∘ … ∘ g_{N−1}. Pruning keeps the members whose weight is at least
//! the threshold (0.2), renormalises their weights, and frees the networks nobody needs any more
//! (pruned offline policies, and reconstructors below the lowest kept member), which is what
//! Table 4's storage and inference-time figures measure.
//!
//! [`Blend::Mode`] (an option, not the paper's): act with the heaviest member alone — the mean of
//! the mixture's heaviest component, where Eq. 8's linear blend takes the mixture's mean. Two good
//! members with different gaits can blend into a bad action (docs/lapse.md).
use crate::backbones::ppo::PpoPolicy;
use crate::backbones::td3_bc::Td3BcPolicy;
use crate::error::{AlgoError, Result};
use crate::lapse::reconstruction::Reconstructor;
use crate::lapse::seed_average::{Averaged, Saved};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How the members' actions combine into π_n's deterministic action.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Blend {
    /// Σ_i w_i · a_i: Eq. 8 and the authors' code.
    #[default]
    Mean,
    /// The action of the member with the largest weight (ties: the newest).
    Mode,
    /// Eq. 8 with every κ rounded to 0 or 1 (an option of ours): from the newest stage down,
    /// follow the reconstruction path π_n ∘ g_n while κ_{n+1} ≥ ½, else act with that stage's
    /// π^off — so the newest π^off acts exactly when κ says it is the better candidate. `mode`
    /// can differ: the reconstruction path's weight κ is split over its own members, and a new
    /// π^off of weight 1 − κ < ½ can still be the heaviest single member (Walker2d s2 stage 4 of
    /// the linear-skip study: κ = 0.66, π^recon 73 % of J_0, π^off 59 %, mode executed π^off).
    /// Pruning keeps the member it acts with ([`LapsePolicy::prune`]); a chosen member missing
    /// from an older file falls back to `mode`.
    Switch,
}

impl Blend {
    /// The weights this blend acts with over members 0..=top: `w` (the live members' normalised
    /// weights, `top + 1` of them), one-hot at its largest entry, or one-hot where κ_1..κ_top
    /// (`kappas`) lead.
    pub fn apply(self, w: &[f64], kappas: &[f64]) -> Vec<f64> {
        let one_hot = |k: usize| {
            (0..w.len())
                .map(|i| if i == k { 1.0 } else { 0.0 })
                .collect()
        };
        match self {
            Blend::Mean => w.to_vec(),
            Blend::Mode => one_hot(
                (0..w.len())
                    .rev()
                    .fold(w.len() - 1, |b, i| if w[i] > w[b] { i } else { b }),
            ),
            Blend::Switch => {
                let mut i = w.len() - 1;
                while i > 0 && kappas.get(i - 1).is_some_and(|k| *k >= 0.5) {
                    i -= 1;
                }
                if w[i] > 0.0 {
                    one_hot(i)
                } else {
                    Blend::Mode.apply(w, kappas)
                }
            }
        }
    }
}

/// What one adaptation added: g_n (S_{n+1} → S_n), π^off_{n+1} on S_{n+1} and κ_{n+1}, each the
/// average of its trained copies ([`Averaged`]; one copy unless `LapseConfig::copies` > 1).
pub struct StagePolicy {
    pub recon: Option<Averaged<Reconstructor>>,
    pub offline: Option<Averaged<Td3BcPolicy>>,
    pub kappa: f64,
    /// Size of S_{n+1}.
    pub obs_dim: usize,
    /// The normalised member weights of π_n when this stage was added: π^recon_{n+1} = π_n ∘ g_n
    /// acts with them (set by [`LapsePolicy::push`]).
    pub recon_weights: Option<Vec<f64>>,
}

/// π_n: π_0 and the stages added since, with the members still alive after pruning.
pub struct LapsePolicy {
    pub pi0: PpoPolicy,
    pub stages: Vec<StagePolicy>,
    /// alive[0] = π_0, alive[i] = π^off_i.
    alive: Vec<bool>,
    sigma: Vec<f32>,
    max_action: f32,
    /// How members combine (saved with the ensemble).
    pub blend: Blend,
}

impl LapsePolicy {
    /// π_0 alone; `max_action` bounds the offline actors' outputs.
    pub fn new(pi0: PpoPolicy, max_action: f32) -> Self {
        let sigma = pi0.log_std.iter().map(|l| l.exp()).collect();
        Self {
            pi0,
            stages: Vec::new(),
            alive: vec![true],
            sigma,
            max_action,
            blend: Blend::Mean,
        }
    }
    /// π_0's action standard deviations (for the KL divergence of κ).
    pub fn sigma(&self) -> &[f32] {
        &self.sigma
    }
    pub fn max_action(&self) -> f32 {
        self.max_action
    }
    /// Size of the observation π_n acts on (S_n).
    pub fn obs_dim(&self) -> usize {
        self.stages
            .last()
            .map_or(self.pi0.obs_rms.mean.len(), |s| s.obs_dim)
    }
    pub fn push(&mut self, mut stage: StagePolicy) {
        if stage.recon_weights.is_none() {
            stage.recon_weights = Some(self.weights());
        }
        self.alive.push(stage.offline.is_some());
        self.stages.push(stage);
    }

    /// A stage's component `name` if `stage` says the file has it: its `copies` under `sd/name`,
    /// `sd/name-2`, … (see [`crate::lapse::seed_average::copy_dir`]).
    fn load_part<T: Saved>(
        sd: &Path,
        name: &str,
        stage: &serde_json::Value,
        copies: usize,
        input: usize,
        output: usize,
    ) -> Result<Option<Averaged<T>>> {
        if stage[name] != true {
            return Ok(None);
        }
        Ok(Some(Averaged::load(&sd.join(name), copies, input, output)?))
    }

    /// The occupancy weights c_i of appendix D.3 (Eq. 43) of this ensemble's κ's, whatever was
    /// pruned before (see [`occupancy_weights`]).
    pub fn occupancy(&self) -> Vec<f64> {
        let kappas: Vec<f64> = self.stages.iter().map(|s| s.kappa).collect();
        occupancy_weights(&kappas)
    }

    /// The occupancy weights of the live members (zero for pruned ones).
    pub fn raw_weights(&self) -> Vec<f64> {
        live_weights(&self.occupancy(), &self.alive)
    }

    /// Normalised weights of the live members (see [`normalised`]).
    pub fn weights(&self) -> Vec<f64> {
        normalised(&self.raw_weights())
    }

    /// Alg. 4: drop members whose occupancy weight c_i is below `threshold` (keeping at least the
    /// heaviest live one, see [`surviving`]); the live members' weights are renormalised when
    /// acting. Frees the networks nobody needs: neither a live member nor the newest stage's
    /// π^recon and π^off, which stay evaluable until the next stage (Figure 4).
    ///
    /// Under [`Blend::Switch`] the member the switch acts with is kept whatever its weight: it
    /// follows κ's rounding, not the product of κ's (three stages at κ = 0.55 leave it 0.17),
    /// and it is the only member π_{n+1} can reuse.
    pub fn prune(&mut self, threshold: f64) {
        let kappas: Vec<f64> = self.stages.iter().map(|s| s.kappa).collect();
        let c = occupancy_weights(&kappas);
        self.alive = surviving_for(self.blend, (&c, &kappas), &self.alive, threshold);
        let newest = self.alive.len() - 1;
        let recon_w = self
            .stages
            .last()
            .and_then(|s| s.recon_weights.clone())
            .unwrap_or_default();
        let needed: Vec<bool> = (0..=newest)
            .map(|i| self.alive[i] || i == newest || recon_w.get(i).is_some_and(|w| *w > 0.0))
            .collect();
        for (stage, need) in self.stages.iter_mut().zip(&needed[1..]) {
            if !need {
                stage.offline = None;
            }
        }
        // Reconstructor g_k (stored at stages[k]) maps S_{k+1} → S_k: needed iff a needed member
        // sits at index ≤ k.
        let lowest = needed.iter().position(|a| *a).unwrap_or(0);
        for (k, s) in self.stages.iter_mut().enumerate() {
            if k < lowest {
                s.recon = None;
            }
        }
    }

    /// Members alive.
    pub fn active_members(&self) -> usize {
        self.alive.iter().filter(|a| **a).count()
    }

    /// Parameters the ensemble needs: live members and the reconstructors below them down to the
    /// lowest live member (what is stored once the newest stage's spare networks are freed).
    pub fn parameter_count(&self) -> usize {
        let lowest = self.alive.iter().position(|a| *a).unwrap_or(0);
        let pi0 = if self.alive[0] {
            self.pi0
                .actor
                .weights()
                .iter()
                .map(|(w, b)| w.len() + b.len())
                .sum::<usize>()
        } else {
            0
        };
        pi0 + self
            .stages
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let off = if self.alive[k + 1] {
                    s.offline.as_ref().map_or(0, |p| p.parameter_count())
                } else {
                    0
                };
                let rec = if k >= lowest {
                    s.recon.as_ref().map_or(0, |g| g.parameter_count())
                } else {
                    0
                };
                off + rec
            })
            .sum::<usize>()
    }

    /// The deterministic action of π_n on s_n (Eq. 8).
    pub fn act(&self, obs: &[f64]) -> Result<Vec<f32>> {
        self.act_from(self.stages.len(), obs, &self.weights())
    }

    /// π^recon_{n} = π_{n−1} ∘ g_{n−1}: the reconstruction path of the newest stage alone.
    pub fn act_recon(&self, obs: &[f64]) -> Result<Vec<f32>> {
        let n = self.stages.len();
        let g = self
            .stages
            .last()
            .and_then(|s| s.recon.as_ref())
            .ok_or_else(|| AlgoError::Invalid("no reconstruction at the newest stage".into()))?;
        let back = g.reconstruct(obs)?;
        // π_{n−1} with the weights it had when stage n was added.
        let w = match &self.stages[n - 1].recon_weights {
            Some(w) => w.clone(),
            None => {
                // A file from before recon_weights were stored: π_n's live members.
                let mut w = self.weights();
                w[n] = 0.0;
                let t: f64 = w.iter().sum();
                if t <= 0.0 {
                    return Err(AlgoError::Invalid(
                        "π_n's members were pruned and this file does not keep π^recon's weights"
                            .into(),
                    ));
                }
                w.iter_mut().for_each(|x| *x /= t);
                w
            }
        };
        self.act_from(n - 1, &back, &w)
    }

    /// π^off_n: the newest offline policy alone.
    pub fn act_offline(&self, obs: &[f64]) -> Result<Vec<f32>> {
        self.stages
            .last()
            .and_then(|s| s.offline.as_ref())
            .map(|p| p.act(obs))
            .ok_or_else(|| AlgoError::Invalid("no offline policy at the newest stage".into()))
    }

    /// Σ_i w_i · member_i(g_i ∘ … ∘ g_{top−1}(s_top)) over members 0..=top, with `w` as
    /// [`Blend::apply`] makes it.
    fn act_from(&self, top: usize, obs: &[f64], w: &[f64]) -> Result<Vec<f32>> {
        // Only the switch reads the κ's (no allocation per action otherwise).
        let kappas: Vec<f64> = match self.blend {
            Blend::Switch => self.stages[..top].iter().map(|s| s.kappa).collect(),
            Blend::Mean | Blend::Mode => Vec::new(),
        };
        let w = &self.blend.apply(w, &kappas)[..];
        let ad = self.sigma.len();
        let mut out = vec![0f32; ad];
        let mut s = obs.to_vec();
        for i in (0..=top).rev() {
            if w[i] > 0.0 {
                // π_0's member is its raw mean, as in the authors' code: the blend mixes the
                // members' outputs and the env boundary clips the result (`ClipAction`).
                let a = if i == 0 {
                    self.pi0.mean(&s)
                } else {
                    self.stages[i - 1]
                        .offline
                        .as_ref()
                        .ok_or_else(|| AlgoError::Invalid(format!("member {i} was freed")))?
                        .act(&s)
                };
                out.iter_mut()
                    .zip(a)
                    .for_each(|(o, x)| *o += (w[i] as f32) * x);
            }
            if i > 0 && w[..i].iter().any(|x| *x > 0.0) {
                let g = self.stages[i - 1].recon.as_ref().ok_or_else(|| {
                    AlgoError::Invalid(format!("reconstructor g_{} was freed", i - 1))
                })?;
                s = g.reconstruct(&s)?;
            }
        }
        Ok(out)
    }

    /// Writes `pi0/`, `stage-K/{recon,offline}/` and `ensemble.json` into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let err = |e: std::io::Error| AlgoError::Checkpoint {
            path: dir.display().to_string(),
            message: e.to_string(),
        };
        std::fs::create_dir_all(dir).map_err(err)?;
        self.pi0.save(&dir.join("pi0"))?;
        let mut stages = Vec::new();
        for (k, s) in self.stages.iter().enumerate() {
            let sd = dir.join(format!("stage-{}", k + 1));
            if let Some(g) = &s.recon {
                g.save(&sd.join("recon"))?;
            }
            if let Some(p) = &s.offline {
                p.save(&sd.join("offline"))?;
            }
            stages.push(serde_json::json!({
                "kappa": s.kappa, "obs_dim": s.obs_dim, "recon_weights": s.recon_weights,
                "recon": s.recon.is_some(), "offline": s.offline.is_some(),
                "recon_copies": s.recon.as_ref().map_or(1, |g| g.copies()),
                "offline_copies": s.offline.as_ref().map_or(1, |p| p.copies()),
            }));
        }
        let meta = serde_json::json!({
            "format": FORMAT, "stages": stages, "alive": self.alive, "max_action": self.max_action,
            "obs_dim0": self.pi0.obs_rms.mean.len(), "act_dim": self.sigma.len(),
            "blend": self.blend,
        });
        std::fs::write(
            dir.join("ensemble.json"),
            serde_json::to_string_pretty(&meta).expect("json"),
        )
        .map_err(err)
    }

    /// Reads an ensemble written by [`save`](Self::save).
    pub fn load(dir: &Path) -> Result<LapsePolicy> {
        let file = dir.join("ensemble.json");
        let bad = |m: String| AlgoError::Checkpoint {
            path: file.display().to_string(),
            message: m,
        };
        let text = std::fs::read_to_string(&file).map_err(|e| bad(format!("cannot read: {e}")))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("corrupt: {e}")))?;
        if v["format"] != FORMAT {
            return Err(bad(format!("format {}, expected {FORMAT}", v["format"])));
        }
        let num = |x: &serde_json::Value, what: &str| {
            x.as_u64()
                .map(|u| u as usize)
                .ok_or_else(|| bad(format!("missing {what}")))
        };
        let (od0, ad) = (
            num(&v["obs_dim0"], "obs_dim0")?,
            num(&v["act_dim"], "act_dim")?,
        );
        let pi0 = PpoPolicy::load(&dir.join("pi0"), od0, ad)?;
        let max_action = v["max_action"]
            .as_f64()
            .ok_or_else(|| bad("missing max_action".into()))? as f32;
        let mut p = LapsePolicy::new(pi0, max_action);
        // Files written before the option existed blended linearly.
        if !v["blend"].is_null() {
            p.blend = serde_json::from_value(v["blend"].clone())
                .map_err(|e| bad(format!("blend: {e}")))?;
        }
        let mut prev = od0;
        for (k, s) in v["stages"]
            .as_array()
            .ok_or_else(|| bad("missing stages".into()))?
            .iter()
            .enumerate()
        {
            let sd = dir.join(format!("stage-{}", k + 1));
            let od = num(&s["obs_dim"], "obs_dim")?;
            let kappa = s["kappa"]
                .as_f64()
                .filter(|k| (0.0..=1.0).contains(k))
                .ok_or_else(|| bad(format!("stage {}: κ missing or outside [0, 1]", k + 1)))?;
            // Files written before seed averaging hold one copy of each.
            let copies = |key: &str| {
                s[key].as_u64().map_or(Ok(1), |c| match c {
                    1..=64 => Ok(c as usize),
                    _ => Err(bad(format!("stage {}: {key} = {c}", k + 1))),
                })
            };
            let recon = Self::load_part(&sd, "recon", s, copies("recon_copies")?, od, prev)?;
            let offline = Self::load_part(&sd, "offline", s, copies("offline_copies")?, od, ad)?;
            let recon_weights: Option<Vec<f64>> =
                serde_json::from_value(s["recon_weights"].clone()).unwrap_or(None);
            if recon_weights.as_ref().is_some_and(|w| w.len() != k + 1) {
                return Err(bad(format!(
                    "stage {}: recon_weights of the wrong length",
                    k + 1
                )));
            }
            p.stages.push(StagePolicy {
                recon,
                offline,
                kappa,
                obs_dim: od,
                recon_weights,
            });
            prev = od;
        }
        let alive: Vec<bool> =
            serde_json::from_value(v["alive"].clone()).map_err(|e| bad(e.to_string()))?;
        if alive.len() != p.stages.len() + 1 {
            return Err(bad("alive flags do not match the stages".into()));
        }
        // Every live member's networks must be there.
        let lowest = alive.iter().position(|a| *a).unwrap_or(0);
        for (i, a) in alive.iter().enumerate().skip(1) {
            if *a && p.stages[i - 1].offline.is_none() {
                return Err(bad(format!(
                    "member {i} is live but stage-{i}/offline is missing"
                )));
            }
        }
        for k in lowest..p.stages.len() {
            if p.stages[k].recon.is_none() && alive[..=k].iter().any(|a| *a) {
                return Err(bad(format!("stage-{}/recon is needed but missing", k + 1)));
            }
        }
        p.alive = alive;
        Ok(p)
    }
}

/// The occupancy weights c_i of appendix D.3 (Eq. 43) of an ensemble built with κ_1..κ_N
/// (`kappas[i − 1]` = κ_i): π_0's c_0 = Π_{j≥1} κ_j and π^off_i's c_i = (1 − κ_i) Π_{j>i} κ_j.
/// They sum to 1.
pub fn occupancy_weights(kappas: &[f64]) -> Vec<f64> {
    let n = kappas.len();
    let mut w = vec![0.0; n + 1];
    let mut tail = 1.0; // Π_{j>i} κ_j
    for i in (0..=n).rev() {
        w[i] = if i == 0 {
            tail
        } else {
            (1.0 - kappas[i - 1]) * tail
        };
        if i > 0 {
            tail *= kappas[i - 1];
        }
    }
    w
}

/// The weights `c` of the live members, zero for the pruned ones.
pub fn live_weights(c: &[f64], alive: &[bool]) -> Vec<f64> {
    c.iter()
        .zip(alive)
        .map(|(w, a)| if *a { *w } else { 0.0 })
        .collect()
}

/// `w` divided by its sum (unchanged when the sum is not positive).
pub fn normalised(w: &[f64]) -> Vec<f64> {
    let total: f64 = w.iter().sum();
    if total > 0.0 {
        w.iter().map(|x| x / total).collect()
    } else {
        w.to_vec()
    }
}

/// Alg. 4's rule: the members still alive after pruning at `threshold` with occupancy weights
/// `c` — a live member stays unless c_i < threshold or c_i ≤ 0, except the heaviest live member,
/// which always stays (so the ensemble never empties); pruned members stay pruned. `c` and
/// `alive` hold one entry per member (the result is as long as the shorter).
pub fn surviving(c: &[f64], alive: &[bool], threshold: f64) -> Vec<bool> {
    let best = (0..c.len().min(alive.len()))
        .filter(|&i| alive[i])
        .max_by(|&a, &b| c[a].total_cmp(&c[b]));
    c.iter()
        .zip(alive)
        .enumerate()
        .map(|(i, (ci, a))| *a && !((*ci < threshold || *ci <= 0.0) && Some(i) != best))
        .collect()
}

/// [`surviving`] for an ensemble acting with `blend`: under [`Blend::Switch`] the member the switch
/// acts with (over the live members' weights, κ's `kappas`) survives whatever its c_i.
pub fn surviving_for(
    blend: Blend,
    (c, kappas): (&[f64], &[f64]),
    alive: &[bool],
    threshold: f64,
) -> Vec<bool> {
    let mut keep = surviving(c, alive, threshold);
    if blend == Blend::Switch {
        let w = Blend::Switch.apply(&normalised(&live_weights(c, alive)), kappas);
        if let Some(i) = w.iter().position(|x| *x > 0.0) {
            keep[i] = true;
        }
    }
    keep
}

const FORMAT: &str = "serl-bench/lapse-ensemble/1";
