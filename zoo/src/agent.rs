//! The [`Agent`] trait: what every SERL method does under the protocol (paper Alg. 3).
use crate::error::Result;
use serl_envs::{Action, Obs};
use serl_evolutions::Dataset;
use std::collections::BTreeMap;
use std::path::Path;

/// Named scalars a method reports per phase (`kappa`, `recon/final_loss`, …). Non-finite values
/// are kept: run folders store them as the strings `NaN`, `inf`, `-inf`.
pub type Report = BTreeMap<String, f64>;

/// What the runner tells an agent at an adaptation.
#[derive(Clone, Debug)]
pub struct StageInfo {
    /// Index n of the evolution: adapting from S_n to S_{n+1}.
    pub n: usize,
    /// J_0(π_0), the return of π_0 in M_0.
    pub j0: f64,
    /// J_n(π_n), the return of the current policy in M_n (the previous stage's evaluation).
    pub j_n: f64,
    /// Seed for this adaptation's training.
    pub seed: u64,
}

/// Progress of the phase in progress: (phase name, fraction done).
pub type Progress<'a> = &'a mut dyn FnMut(&str, f64);

/// A SERL method. Online interaction is allowed only in [`pretrain`](Agent::pretrain) (in M_0);
/// [`adapt`](Agent::adapt) sees nothing but D_n. Object safe: the zoo stores `Box<dyn Agent>`.
/// Both domains: observations are vectors or images ([`Obs`]), actions continuous or discrete
/// ([`Action`]); D_n holds either kind ([`Dataset`]'s columns are f64 rows or u8 frames). The
/// runner executes continuous actions clipped to the action box (`ClipAction`), so an agent
/// returns its policy's raw output.
pub trait Agent {
    /// A JSON description of everything π_0 depends on besides env and seed; runs with equal keys
    /// share a cached π_0.
    fn pretrain_key(&self) -> String;
    /// Trains π_0 online in M_0 (`env_id`), writing training logs (e.g. `metrics.csv`) into
    /// `log_dir`; reports e.g. its training return. `log_dir` lies in the run folder and survives
    /// an interruption: an agent may keep a training checkpoint there and resume from it.
    fn pretrain(
        &mut self,
        env_id: &str,
        seed: u64,
        log_dir: &Path,
        progress: Progress,
    ) -> Result<Report>;
    /// Saves / loads π_0 alone (everything pretrained: what the run folder keeps).
    fn save_pretrained(&self, dir: &Path) -> Result<()>;
    fn load_pretrained(&mut self, dir: &Path, env_id: &str) -> Result<()>;
    /// The keys of π_0's separately cached parts (default: one part, [`pretrain_key`]). An agent
    /// whose pretraining joins a policy other methods also train to policies of its own (CUP:
    /// Lapse's π_0 and its source policies) lists one key per part, so that each part is trained
    /// once and shared; the `*_part` methods then handle part `i` of this list.
    ///
    /// [`pretrain_key`]: Agent::pretrain_key
    fn pretrain_parts(&self) -> Vec<String> {
        vec![self.pretrain_key()]
    }
    /// Trains part `part` of π_0 (default: all of it, [`pretrain`](Agent::pretrain)).
    fn pretrain_part(
        &mut self,
        part: usize,
        env_id: &str,
        seed: u64,
        log_dir: &Path,
        progress: Progress,
    ) -> Result<Report> {
        let _ = part;
        self.pretrain(env_id, seed, log_dir, progress)
    }
    /// Saves / loads part `part` of π_0 (its cache entry).
    fn save_pretrained_part(&self, part: usize, dir: &Path) -> Result<()> {
        let _ = part;
        self.save_pretrained(dir)
    }
    fn load_pretrained_part(&mut self, part: usize, dir: &Path, env_id: &str) -> Result<()> {
        let _ = part;
        self.load_pretrained(dir, env_id)
    }
    /// The deterministic action of the current policy π_n on s_n.
    fn act(&self, obs: &Obs) -> Result<Action>;
    /// Adapts to S_{n+1} from D_n alone and reports the stage's scalars.
    fn adapt(&mut self, data: &Dataset, info: &StageInfo, progress: Progress) -> Result<Report>;
    /// Component policies the runner also evaluates after an adaptation (Figure 4: `recon`,
    /// `offline`); none by default.
    fn variants(&self) -> Vec<&'static str> {
        Vec::new()
    }
    /// The action of a component policy named by [`variants`](Agent::variants).
    fn act_variant(&self, variant: &str, obs: &Obs) -> Result<Action> {
        let _ = obs;
        Err(crate::ZooError::Config(format!("no variant `{variant}`")))
    }
    /// Saves / loads the whole current policy (π_n) after a stage.
    fn save(&self, dir: &Path) -> Result<()>;
    fn load(&mut self, dir: &Path) -> Result<()>;
}

/// The vector of a vector observation, or an error naming `who` (for agents of vector tasks).
pub fn vector<'a>(obs: &'a Obs, who: &str) -> Result<&'a [f64]> {
    obs.as_vector().ok_or_else(|| {
        crate::ZooError::Config(format!(
            "{who} acts on vector observations; this task gives images"
        ))
    })
}
