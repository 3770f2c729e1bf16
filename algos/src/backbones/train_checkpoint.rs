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
//! - `actor.mlp`, `critic.mlp`, `model.adam` (Adam's moments, [`crate::nn::optim_state`]);
//! - Wocar-PPO only: `wocar_q.mlp`, `wocar_q_target.mlp`, `wocar_q.adam`.
//!
//! The environment's state — physics, the reset generator, the episode statistics, the reward
//! normaliser and the observation statistics — is not serialised: `dir/actions.f32` holds every
//! action taken (little-endian f32, appended after each iteration), and a resume replays them from
//! the seeded reset, which rebuilds all of it exactly (MuJoCo is deterministic for the same
//! actions). Replay runs at env speed — Hopper ≈ 20k steps/s, HalfCheetah ≈ 46k (docs/performance.md)
//! — so resuming near the end of a 1M-step run costs well under a minute against the minutes of
//! training it saves.
//!
//! A trainer takes part by implementing [`Checkpointable`] (what of it is saved and how it is
//! restored); this file knows the folder layout, the atomic save, the action record and the
//! refusal of another run's checkpoint, and nothing of PPO itself.
use crate::error::{AlgoError, Result};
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

/// Version 2: the networks learn on [`crate::nn::dense`] and Adam's state is `model.adam`
/// ([`crate::nn::optim_state::save_adam`]); a version-1 checkpoint (burn's `model.optim`) is refused.
pub(crate) const FORMAT: &str = "serl-bench/ppo-train-checkpoint/2";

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
pub struct Saved {
    format: String,
    fingerprint: serde_json::Value,
    /// Iterations completed.
    pub iteration: usize,
    pub global_step: usize,
    /// The trainer's own random stream.
    pub rng: RngState,
    /// The random stream of the trainer's extension, if it has one (Wocar-PPO's; the field keeps
    /// the name it had when Wocar-PPO was the only extension, so older checkpoints still load).
    #[serde(rename = "wocar_rng")]
    pub extension_rng: Option<RngState>,
    log_std: Vec<u32>,
    /// The log rows so far, each as the bits of its cells (the trainer's row type converts).
    log: Vec<Vec<Option<u64>>>,
    /// The observation statistics (mean, var, count) after `global_step` steps: checked after the
    /// replay, so that a replay that does not rebuild the env (another build's physics, a
    /// damaged action file) is an error, not a silently different run.
    obs_rms: Vec<u64>,
}

/// What a trainer records in [`Saved`], gathered by [`Checkpointable::state`].
pub struct SavedParts<'a> {
    pub fingerprint: serde_json::Value,
    pub iteration: usize,
    pub global_step: usize,
    pub rng: RngState,
    pub extension_rng: Option<RngState>,
    pub log_std: &'a [f32],
    /// The log rows, each as the bits of its cells.
    pub log: Vec<Vec<Option<u64>>>,
    pub obs_rms: &'a RunningMeanStd,
}

impl Saved {
    pub fn new(p: SavedParts) -> Self {
        Self {
            format: FORMAT.into(),
            fingerprint: p.fingerprint,
            iteration: p.iteration,
            global_step: p.global_step,
            rng: p.rng,
            extension_rng: p.extension_rng,
            log_std: p.log_std.iter().map(|v| v.to_bits()).collect(),
            log: p.log,
            obs_rms: rms_bits(p.obs_rms),
        }
    }
    pub fn log_std(&self) -> Vec<f32> {
        self.log_std.iter().map(|b| f32::from_bits(*b)).collect()
    }
    /// The log rows as the bits of their cells.
    pub fn log_bits(&self) -> &[Vec<Option<u64>>] {
        &self.log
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

/// A trainer that checkpoints itself: what of its state goes into `state.json` and the files
/// beside it, and how it is put back. PPO's loop implements it ([`super::ppo`]), carrying its
/// extension's state (Wocar-PPO's Q̲) along.
pub trait Checkpointable {
    /// The fingerprint of the run (env, env kwargs, configs): a checkpoint with another is refused.
    fn fingerprint(&self) -> serde_json::Value;
    /// The part of the state recorded in `state.json`.
    fn state(&self) -> Result<Saved>;
    /// Writes the networks and optimiser states into the fresh folder `dir`.
    fn write_files(&self, dir: &Path) -> Result<()>;
    /// Puts back the state of the checkpoint in folder `dir` (its `state.json` read as `saved`),
    /// rebuilding the environment from the action record of `ck`.
    fn restore(&mut self, ck: &TrainCheckpoint, dir: &Path, saved: Saved) -> Result<()>;
}

/// Saves `trainer` into `ck.dir` ([`save`]).
pub fn save_trainer(ck: &TrainCheckpoint, trainer: &impl Checkpointable) -> Result<()> {
    let saved = trainer.state()?;
    save(ck, &saved, &|dir| trainer.write_files(dir))
}

/// Restores `trainer` from the checkpoint in `ck.dir`, if there is one of this run (`true`);
/// with none, removes what a fresh run must not find (stale actions of an unfinished first
/// iteration) and returns `false`.
pub fn resume_trainer(ck: &TrainCheckpoint, trainer: &mut impl Checkpointable) -> Result<bool> {
    match load(ck, &trainer.fingerprint())? {
        Some((dir, saved)) => {
            trainer.restore(ck, &dir, saved)?;
            Ok(true)
        }
        None => {
            remove(ck)?;
            Ok(false)
        }
    }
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
fn save(
    ck: &TrainCheckpoint,
    saved: &Saved,
    write_files: &dyn Fn(&Path) -> Result<()>,
) -> Result<()> {
    save_state(ck, saved, write_files)
}

/// Writes the checkpoint of any trainer: `state` (serialised as `state.json`; it must carry the
/// `format` and `fingerprint` fields [`load_state`] checks) and the files `write_files` puts into
/// the fresh folder it is given; the previous checkpoint is replaced by two renames.
pub fn save_state<T: Serialize>(
    ck: &TrainCheckpoint,
    state: &T,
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
    let json = serde_json::to_vec(state).expect("checkpoint state serialises");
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

/// The last checkpoint's `state.json` as it is, unchecked (to tell a user where a run resumes;
/// [`load_state`] checks it before anything is restored). None without a readable one.
pub fn peek(ck: &TrainCheckpoint) -> Option<serde_json::Value> {
    let text = std::fs::read(state_dir(&ck.dir)?.join("state.json")).ok()?;
    serde_json::from_slice(&text).ok()
}

/// Reads the last checkpoint in `ck.dir`, if any, refusing one of another run or format.
/// Returns the folder holding its network files with the state.
fn load(ck: &TrainCheckpoint, fingerprint: &serde_json::Value) -> Result<Option<(PathBuf, Saved)>> {
    load_state(ck, FORMAT, fingerprint)
}

/// Reads the last checkpoint in `ck.dir` written by [`save_state`], if any: its `format` must be
/// `format` and its `fingerprint` equal `fingerprint` (a checkpoint of another run is refused,
/// never reused). Returns the folder holding its files with the state.
pub fn load_state<T: serde::de::DeserializeOwned>(
    ck: &TrainCheckpoint,
    format: &str,
    fingerprint: &serde_json::Value,
) -> Result<Option<(PathBuf, T)>> {
    let Some(dir) = state_dir(&ck.dir) else {
        return Ok(None);
    };
    let path = dir.join("state.json");
    let text = std::fs::read(&path).map_err(|e| ck_err(&path, format!("cannot read: {e}")))?;
    let corrupt = |e: serde_json::Error| ck_err(&path, format!("corrupt training checkpoint: {e}"));
    let value: serde_json::Value = serde_json::from_slice(&text).map_err(corrupt)?;
    if value["format"] != format {
        return Err(ck_err(
            &path,
            format!("format {}, this build reads {format}", value["format"]),
        ));
    }
    if &value["fingerprint"] != fingerprint {
        return Err(ck_err(
            &path,
            format!(
                "made by another run (env or config differ): it has {}, this run is {}; \
                 use another folder or delete this one",
                value["fingerprint"], fingerprint
            ),
        ));
    }
    let saved = serde_json::from_value(value).map_err(corrupt)?;
    Ok(Some((dir, saved)))
}

fn actions_path(ck: &TrainCheckpoint) -> PathBuf {
    ck.dir.join("actions.f32")
}

/// Appends one iteration's actions to `actions.f32` (flushed before the checkpoint that counts
/// them is written).
pub fn append_actions(ck: &TrainCheckpoint, actions: &[f32]) -> Result<()> {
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
pub fn read_actions(ck: &TrainCheckpoint, n: usize) -> Result<Vec<f32>> {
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

#[cfg(test)]
mod tests {
    use super::*;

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
