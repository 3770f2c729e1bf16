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
//! actions). Replaying 1M Hopper steps costs ≈ 20 s of physics against the minutes of training
//! it saves.
use super::ppo::{ActorCritic, PpoLogRow};
use crate::error::{AlgoError, Result};
use burn::module::{Param, ParamId};
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};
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
        let bytes: Vec<u8> = (0..self.seed.len() / 2)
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

/// `state.json`.
#[derive(Serialize, Deserialize)]
pub(crate) struct Saved {
    pub format: String,
    pub fingerprint: serde_json::Value,
    /// Iterations completed.
    pub iteration: usize,
    pub global_step: usize,
    pub rng: RngState,
    pub wocar_rng: Option<RngState>,
    pub log_std: Vec<f32>,
    pub log: Vec<PpoLogRow>,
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
    std::fs::write(tmp.join("state.json"), json).map_err(io(&tmp))?;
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

/// Removes the checkpoint (after the run has finished and saved its results).
pub fn remove(ck: &TrainCheckpoint) -> Result<()> {
    if ck.dir.exists() {
        std::fs::remove_dir_all(&ck.dir).map_err(|e| ck_err(&ck.dir, e.to_string()))?;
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
