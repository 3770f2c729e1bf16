//! Training checkpoints of PPO and Wocar-PPO, for runs that resume **bit-exactly** where they
//! were interrupted: a resumed run takes the same updates and ends with the same policy as one
//! that was never stopped (tests/train_resume.rs).
//!
//! Every `every` iterations (one iteration = one rollout of T steps and its updates) the loop
//! writes into `dir/state/`, atomically (written as `state.partial/`, then renamed):
//!
//! - `state.json`: format version, the fingerprint of the run (env id, env kwargs, PPO and Wocar
//!   configs) — a checkpoint of another run is refused, never reused —, the iteration, the global
//!   step, the log rows so far, the log-std, and the positions of the random streams (ChaCha12:
//!   seed, stream, word position — the generator `StdRng` wraps, so the numbers are those of an
//!   uninterrupted run);
//! - `actor.mlp`, `critic.mlp`, `model.optim` (Adam's moments, [`crate::nn::optim_state`]);
//! - Wocar-PPO only: `wocar_q.mlp`, `wocar_q_target.mlp`, `wocar_q.optim`.
//!
//! The environment's state — physics, the reset generator, the episode statistics, the reward
//! normaliser and the observation statistics — is not serialised: `dir/actions.f32` holds every
//! action taken (little-endian f32, appended after each iteration), and a resume replays them from
//! the seeded reset, which rebuilds all of it exactly (MuJoCo is deterministic for the same
//! actions). Replay runs at env speed — Hopper ≈ 20k steps/s, HalfCheetah ≈ 46k (docs/performance.md)
//! — so resuming near the end of a 1M-step run costs well under a minute against the minutes of
//! training it saves.
use super::ppo::{ActorCritic, PpoLogRow};
use crate::error::{AlgoError, Result};
use burn::module::{Param, ParamId};
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};
use serl_envs::wrappers::RunningMeanStd;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Where and how often a training run checkpoints itself.
#[derive(Clone, Debug)]
pub struct TrainCheckpoint {
    /// Folder of the checkpoint (created if missing); a checkpoint found there is resumed.
    pub dir: PathBuf,
    /// Iterations between checkpoints (≥ 1).
    pub every: usize,
}

impl TrainCheckpoint {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            every: 10,
        }
    }
    /// Whether a completed checkpoint is present (a run would resume from it).
    pub fn exists(&self) -> bool {
        state_dir(&self.dir).is_some()
    }
}

pub(crate) const FORMAT: &str = "serl-bench/ppo-train-checkpoint/1";

/// The position of a ChaCha12 stream.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RngState {
    seed: String,
    stream: u64,
    word_pos: String,
}

impl RngState {
    pub fn of(rng: &ChaCha12Rng) -> Self {
        Self {
            seed: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }
    pub fn restore(&self) -> std::result::Result<ChaCha12Rng, String> {
        use rand::SeedableRng;
        if self.seed.len() != 64 {
            return Err("bad random seed length".into());
        }
        let bytes: Vec<u8> = (0..32)
            .map(|i| u8::from_str_radix(self.seed.get(2 * i..2 * i + 2).unwrap_or("zz"), 16))
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| "bad random seed".to_string())?;
        let seed: [u8; 32] = bytes
            .try_into()
            .map_err(|_| "bad random seed length".to_string())?;
        let mut r = ChaCha12Rng::from_seed(seed);
        r.set_stream(self.stream);
        r.set_word_pos(
            self.word_pos
                .parse()
                .map_err(|_| "bad random position".to_string())?,
        );
        Ok(r)
    }
}

/// `state.json`. Floats are stored as their bits (JSON has no NaN or ∞, and a diverged run must
/// still be resumable to be inspected).
#[derive(Serialize, Deserialize)]
pub(crate) struct Saved {
    pub format: String,
    pub fingerprint: serde_json::Value,
    /// Iterations completed.
    pub iteration: usize,
    pub global_step: usize,
    pub rng: RngState,
    pub wocar_rng: Option<RngState>,
    log_std: Vec<u32>,
    log: Vec<Vec<Option<u64>>>,
    /// The observation statistics (mean, var, count) after `global_step` steps: checked after the
    /// replay, so that a replay that does not rebuild the env (another build's physics, a
    /// damaged action file) is an error, not a silently different run.
    obs_rms: Vec<u64>,
}

impl Saved {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        fingerprint: serde_json::Value,
        iteration: usize,
        global_step: usize,
        rng: RngState,
        wocar_rng: Option<RngState>,
        log_std: &[f32],
        log: &[PpoLogRow],
        obs_rms: &RunningMeanStd,
    ) -> Self {
        Self {
            format: FORMAT.into(),
            fingerprint,
            iteration,
            global_step,
            rng,
            wocar_rng,
            log_std: log_std.iter().map(|v| v.to_bits()).collect(),
            log: log.iter().map(row_bits).collect(),
            obs_rms: rms_bits(obs_rms),
        }
    }
    pub fn log_std(&self) -> Vec<f32> {
        self.log_std.iter().map(|b| f32::from_bits(*b)).collect()
    }
    pub fn log(&self) -> Option<Vec<PpoLogRow>> {
        self.log.iter().map(|r| row_from_bits(r)).collect()
    }
    /// Whether `rms` (after the replay) is the state the checkpoint saw.
    pub fn replay_matches(&self, rms: &RunningMeanStd) -> bool {
        self.obs_rms == rms_bits(rms)
    }
}

fn rms_bits(r: &RunningMeanStd) -> Vec<u64> {
    r.mean
        .iter()
        .chain(&r.var)
        .chain(std::iter::once(&r.count))
        .map(|v| v.to_bits())
        .collect()
}

fn row_bits(r: &PpoLogRow) -> Vec<Option<u64>> {
    let f = |x: f64| Some(x.to_bits());
    let g = |x: f32| Some(f64::from(x).to_bits());
    let o = |x: Option<f32>| x.map(|v| f64::from(v).to_bits());
    vec![
        Some(r.global_step as u64),
        r.episodic_return.map(f64::to_bits),
        r.episodic_length.map(f64::to_bits),
        f(r.learning_rate),
        f(r.sps),
        g(r.value_loss),
        g(r.policy_loss),
        g(r.entropy),
        g(r.approx_kl),
        g(r.clipfrac),
        o(r.worst_q_loss),
        o(r.robust_reg),
        o(r.eps),
        o(r.kappa_wst),
    ]
}

fn row_from_bits(v: &[Option<u64>]) -> Option<PpoLogRow> {
    if v.len() != 14 {
        return None;
    }
    let f = |i: usize| v[i].map(f64::from_bits);
    let g = |i: usize| v[i].map(|b| f64::from_bits(b) as f32);
    Some(PpoLogRow {
        global_step: v[0]? as usize,
        episodic_return: f(1),
        episodic_length: f(2),
        learning_rate: f(3)?,
        sps: f(4)?,
        value_loss: g(5)?,
        policy_loss: g(6)?,
        entropy: g(7)?,
        approx_kl: g(8)?,
        clipfrac: g(9)?,
        worst_q_loss: g(10),
        robust_reg: g(11),
        eps: g(12),
        kappa_wst: g(13),
    })
}

fn ck_err(path: &Path, message: impl Into<String>) -> AlgoError {
    AlgoError::Checkpoint {
        path: path.display().to_string(),
        message: message.into(),
    }
}

/// The folder of the last complete checkpoint: `state/`, or `state.old/` when a save was cut
/// between its two renames.
fn state_dir(dir: &Path) -> Option<PathBuf> {
    ["state", "state.old"]
        .iter()
        .map(|n| dir.join(n))
        .find(|d| d.join("state.json").is_file())
}

/// Writes a checkpoint: `write_files` fills the fresh folder it is given, then it replaces the
/// previous checkpoint by two renames.
pub(crate) fn save(
    ck: &TrainCheckpoint,
    saved: &Saved,
    write_files: &dyn Fn(&Path) -> Result<()>,
) -> Result<()> {
    fn io(p: &Path) -> impl Fn(std::io::Error) -> AlgoError + '_ {
        move |e| ck_err(p, e.to_string())
    }
    let tmp = ck.dir.join("state.partial");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    write_files(&tmp)?;
    let json = serde_json::to_vec(saved).expect("checkpoint state serialises");
    {
        let mut f = std::fs::File::create(tmp.join("state.json")).map_err(io(&tmp))?;
        f.write_all(&json).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
    }
    let (cur, old) = (ck.dir.join("state"), ck.dir.join("state.old"));
    if cur.exists() {
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(io(&old))?;
        }
        std::fs::rename(&cur, &old).map_err(io(&cur))?;
    }
    std::fs::rename(&tmp, &cur).map_err(io(&cur))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(io(&old))?;
    }
    Ok(())
}

/// Reads the last checkpoint in `ck.dir`, if any, refusing one of another run or format.
/// Returns the folder holding its network files with the state.
pub(crate) fn load(
    ck: &TrainCheckpoint,
    fingerprint: &serde_json::Value,
) -> Result<Option<(PathBuf, Saved)>> {
    let Some(dir) = state_dir(&ck.dir) else {
        return Ok(None);
    };
    let path = dir.join("state.json");
    let text = std::fs::read(&path).map_err(|e| ck_err(&path, format!("cannot read: {e}")))?;
    let saved: Saved = serde_json::from_slice(&text)
        .map_err(|e| ck_err(&path, format!("corrupt training checkpoint: {e}")))?;
    if saved.format != FORMAT {
        return Err(ck_err(
            &path,
            format!("format {}, this build reads {FORMAT}", saved.format),
        ));
    }
    if &saved.fingerprint != fingerprint {
        return Err(ck_err(
            &path,
            format!(
                "made by another run (env or config differ): it has {}, this run is {}; \
                 use another folder or delete this one",
                saved.fingerprint, fingerprint
            ),
        ));
    }
    Ok(Some((dir, saved)))
}

fn actions_path(ck: &TrainCheckpoint) -> PathBuf {
    ck.dir.join("actions.f32")
}

/// Appends one iteration's actions to `actions.f32` (flushed before the checkpoint that counts
/// them is written).
pub(crate) fn append_actions(ck: &TrainCheckpoint, actions: &[f32]) -> Result<()> {
    let p = actions_path(ck);
    let io = |e: std::io::Error| ck_err(&p, e.to_string());
    std::fs::create_dir_all(&ck.dir).map_err(io)?;
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&p)
        .map_err(io)?;
    let bytes: Vec<u8> = actions.iter().flat_map(|a| a.to_le_bytes()).collect();
    f.write_all(&bytes).map_err(io)?;
    f.sync_data().map_err(io)
}

/// The first `n` actions of `actions.f32`; later ones (appended after the last checkpoint) are
/// cut off the file so that appending continues from the checkpoint.
pub(crate) fn read_actions(ck: &TrainCheckpoint, n: usize) -> Result<Vec<f32>> {
    let p = actions_path(ck);
    let bytes = std::fs::read(&p).map_err(|e| ck_err(&p, format!("cannot read: {e}")))?;
    if bytes.len() < 4 * n {
        return Err(ck_err(
            &p,
            format!(
                "holds {} actions, the checkpoint needs {n} (truncated file)",
                bytes.len() / 4
            ),
        ));
    }
    if bytes.len() > 4 * n {
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(&p)
            .map_err(|e| ck_err(&p, e.to_string()))?;
        f.set_len(4 * n as u64)
            .map_err(|e| ck_err(&p, e.to_string()))?;
    }
    let v: Vec<f32> = bytes[..4 * n]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    if let Some(i) = v.iter().position(|a| !a.is_finite()) {
        return Err(ck_err(
            &p,
            format!("action {i} is not finite (corrupt file)"),
        ));
    }
    Ok(v)
}

/// Removes the checkpoint (after the run has finished and saved its results). Renamed aside
/// first, so that a kill during the deletion never leaves a half-deleted checkpoint that a rerun
/// would try to resume.
pub fn remove(ck: &TrainCheckpoint) -> Result<()> {
    if ck.dir.exists() {
        let name = ck
            .dir
            .file_name()
            .map_or_else(|| "checkpoint".into(), |n| n.to_string_lossy().into_owned());
        let aside = ck
            .dir
            .with_file_name(format!(".{name}.removing-{}", std::process::id()));
        std::fs::rename(&ck.dir, &aside).map_err(|e| ck_err(&ck.dir, e.to_string()))?;
        std::fs::remove_dir_all(&aside).map_err(|e| ck_err(&aside, e.to_string()))?;
    }
    Ok(())
}

impl ActorCritic {
    /// Parameter ids in the order of [`with_param_ids`](Self::with_param_ids): actor, critic,
    /// log-std.
    pub fn param_ids(&self) -> Vec<u64> {
        let mut v = self.actor.param_ids();
        v.extend(self.critic.param_ids());
        v.push(self.log_std.id.val());
        v
    }
    /// The same model with the parameter ids of a saved optimiser state.
    pub fn with_param_ids(self, ids: &[u64]) -> Result<ActorCritic> {
        let (na, nc) = (self.actor.param_ids().len(), self.critic.param_ids().len());
        if ids.len() != na + nc + 1 {
            return Err(AlgoError::Invalid(format!(
                "{} parameter ids for an actor-critic with {} parameters",
                ids.len(),
                na + nc + 1
            )));
        }
        let log_std = self.log_std.val();
        Ok(ActorCritic {
            actor: self.actor.with_param_ids(&ids[..na])?,
            critic: self.critic.with_param_ids(&ids[na..na + nc])?,
            log_std: Param::initialized(ParamId::from(ids[na + nc]), log_std),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_rows_with_non_finite_values_round_trip() {
        let row = PpoLogRow {
            global_step: 4096,
            episodic_return: Some(f64::NAN),
            episodic_length: None,
            learning_rate: 3e-4,
            sps: f64::INFINITY,
            value_loss: f32::NAN,
            policy_loss: -0.25,
            entropy: f32::NEG_INFINITY,
            approx_kl: 1e-3,
            clipfrac: 0.1,
            worst_q_loss: Some(f32::NAN),
            robust_reg: None,
            eps: Some(0.075),
            kappa_wst: Some(0.1),
        };
        let json = serde_json::to_string(&row_bits(&row)).unwrap();
        let back =
            row_from_bits(&serde_json::from_str::<Vec<Option<u64>>>(&json).unwrap()).unwrap();
        assert_eq!(format!("{row:?}"), format!("{back:?}"));
        assert!(row_from_bits(&[Some(1)]).is_none());
    }

    #[test]
    fn random_streams_resume_where_they_stopped() {
        use rand::{Rng, SeedableRng};
        let mut a = ChaCha12Rng::seed_from_u64(9);
        let _: Vec<u32> = (0..37).map(|_| a.random()).collect();
        let saved = serde_json::to_string(&RngState::of(&a)).unwrap();
        let mut b = serde_json::from_str::<RngState>(&saved)
            .unwrap()
            .restore()
            .unwrap();
        let x: Vec<u64> = (0..50).map(|_| a.random()).collect();
        let y: Vec<u64> = (0..50).map(|_| b.random()).collect();
        assert_eq!(x, y);
        // The same stream as rand's StdRng for the same seed.
        let mut s = rand::rngs::StdRng::seed_from_u64(9);
        let mut c = ChaCha12Rng::seed_from_u64(9);
        assert_eq!(s.random::<u64>(), c.random::<u64>());
        let bad = RngState {
            seed: "ab".into(),
            stream: 0,
            word_pos: "0".into(),
        };
        assert!(bad.restore().is_err());
    }
}
