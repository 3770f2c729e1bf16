//! Training checkpoints of DQN (and RADIAL-DQN), for runs that resume **bit-exactly**: a resumed
//! run takes the same updates and ends with the same Q-network and log as one that was never
//! stopped (the unit test in [`super::dqn`]).
//!
//! The layout, atomic save and action record are [`super::train_checkpoint`]'s, shared with
//! PPO. Every `every` agent steps the trainer writes into `dir/state/`:
//!
//! - `state.json` ([`DqnSaved`]): format, the run's fingerprint (a checkpoint of another run is
//!   refused), the steps done, the position of the random stream (ε-greedy draws and minibatch
//!   sampling), the last loss, the log rows so far, and — to check the replay — the running
//!   episode's return and a hash of the current observation;
//! - `q/` and `target/` (the online and target networks, [`ConvNet::save`]), `q.adam` (Adam's
//!   moments);
//! - under prioritized replay, `replay.priorities`: the largest priority seen, then each slot's
//!   p^α, as little-endian `f64` ([`super::prioritized_replay::Priorities::snapshot`]).
//!
//! The replay buffer (up to hundreds of MB of frames) is not written: `dir/actions.f32` holds
//! every action taken, and a resume replays them from the seeded reset through the same
//! step-and-store code as training, which rebuilds the environment (sticky-action draws, lives,
//! no-op resets included) and the buffer exactly. A replay that ends on another observation or
//! return than the checkpoint saw (another build of a game, a damaged record) is an error.
use super::ez_greedy::Running;
use super::prioritized_replay::Snapshot;
use super::train_checkpoint::{self, RngState, TrainCheckpoint};
use crate::error::{AlgoError, Result};
use crate::nn::conv::ConvNet;
use crate::nn::dense::Adam;
use crate::nn::optim_state::{load_adam, save_adam};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Version 1 of DQN's `state.json`.
pub const DQN_FORMAT: &str = "serl-bench/dqn-train-checkpoint/1";

/// One log row as bits: (step, ε, loss, the episode's return if one ended).
pub type RowBits = (usize, u64, u32, Option<u64>);

/// DQN's `state.json` (module doc). Floats are stored as their bits.
#[derive(Serialize, Deserialize)]
pub struct DqnSaved {
    format: String,
    fingerprint: serde_json::Value,
    /// Agent steps done.
    pub steps: usize,
    pub rng: RngState,
    pub loss: u32,
    /// The log rows so far.
    pub log: Vec<RowBits>,
    /// The running episode's return after `steps` steps (checks the replay).
    pub episode_return: u64,
    /// FNV-1a of the current observation's bytes after `steps` steps (checks the replay).
    pub obs_hash: u64,
    /// εz-greedy's running random action (none in checkpoints written before it existed).
    #[serde(default)]
    pub explore: Running,
}

impl DqnSaved {
    /// The state of a run with `fingerprint` after `steps` steps.
    pub fn new(
        fingerprint: serde_json::Value,
        steps: usize,
        rng: RngState,
        (loss, episode_return, obs_hash): (f32, f64, u64),
        log: Vec<RowBits>,
        explore: Running,
    ) -> Self {
        Self {
            format: DQN_FORMAT.into(),
            fingerprint,
            steps,
            rng,
            loss: loss.to_bits(),
            log,
            episode_return: episode_return.to_bits(),
            obs_hash,
            explore,
        }
    }
}

/// FNV-1a, 64 bits: the replay check's hash of an observation.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

const PRIORITIES: &str = "replay.priorities";

/// Appends the actions since the last checkpoint to the record, then writes the checkpoint
/// (with the replay's priorities under prioritized replay).
pub fn save(
    ck: &TrainCheckpoint,
    state: &DqnSaved,
    (q, target, adam): (&ConvNet, &ConvNet, &Adam),
    new_actions: &[usize],
    priorities: Option<&Snapshot>,
) -> Result<()> {
    let record: Vec<f32> = new_actions.iter().map(|&a| a as f32).collect();
    train_checkpoint::append_actions(ck, &record)?;
    train_checkpoint::save_state(ck, state, &|dir: &Path| {
        q.save(&dir.join("q"), serde_json::json!({}))?;
        target.save(&dir.join("target"), serde_json::json!({}))?;
        if let Some((leaves, max_p)) = priorities {
            let bytes: Vec<u8> = std::iter::once(max_p)
                .chain(leaves)
                .flat_map(|v| v.to_le_bytes())
                .collect();
            let path = dir.join(PRIORITIES);
            std::fs::write(&path, bytes).map_err(|e| bad(&path, e.to_string()))?;
        }
        save_adam(&dir.join("q.adam"), "dqn", adam)
    })
}

/// The priorities a checkpoint kept for `cap` slots, if it kept any.
fn read_priorities(dir: &Path, cap: usize) -> Result<Option<Snapshot>> {
    let path = dir.join(PRIORITIES);
    let Ok(bytes) = std::fs::read(&path) else {
        return Ok(None);
    };
    if bytes.len() != 8 * (cap + 1) {
        return Err(bad(
            &path,
            format!("{} bytes, not {} slots' priorities", bytes.len(), cap),
        ));
    }
    let v: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    Ok(Some((v[1..].to_vec(), v[0])))
}

/// What a resume puts back: the state, the two networks, Adam, and the recorded actions.
pub struct Restored {
    pub state: DqnSaved,
    pub q: ConvNet,
    pub target: ConvNet,
    pub adam: Adam,
    pub actions: Vec<usize>,
    /// The replay's priorities, if the run kept them ([`save`]).
    pub priorities: Option<Snapshot>,
}

/// Reads the checkpoint of the run `fingerprint` in `ck.dir`, if there is one; `fresh` is the
/// freshly built network, whose shapes the saved ones must have, and `cap` the replay's slots.
/// With none, removes what a fresh run must not find (actions recorded after no checkpoint).
pub fn load(
    ck: &TrainCheckpoint,
    fingerprint: &serde_json::Value,
    fresh: &ConvNet,
    (actions, cap): (usize, usize),
) -> Result<Option<Restored>> {
    let Some((dir, state)) = train_checkpoint::load_state::<DqnSaved>(ck, DQN_FORMAT, fingerprint)?
    else {
        train_checkpoint::remove(ck)?;
        return Ok(None);
    };
    let lengths: Vec<usize> = fresh.params().map(Vec::len).collect();
    let net = |name: &str| -> Result<ConvNet> {
        let (net, _) = ConvNet::load(&dir.join(name))?;
        if net.params().map(Vec::len).collect::<Vec<_>>() != lengths {
            return Err(bad(
                &dir,
                format!("{name}/ has other shapes than this run's network"),
            ));
        }
        Ok(net)
    };
    let (q, target) = (net("q")?, net("target")?);
    let adam = load_adam(&dir.join("q.adam"), "dqn", &lengths)?;
    let record = train_checkpoint::read_actions(ck, state.steps)?;
    let actions = record
        .iter()
        .map(|&a| {
            (a >= 0.0 && a.fract() == 0.0 && (a as usize) < actions)
                .then_some(a as usize)
                .ok_or_else(|| bad(&dir, format!("recorded action {a} is not one of {actions}")))
        })
        .collect::<Result<_>>()?;
    let priorities = read_priorities(&dir, cap)?;
    Ok(Some(Restored {
        state,
        q,
        target,
        adam,
        actions,
        priorities,
    }))
}

/// The error of a replay that did not rebuild the checkpoint's environment.
pub fn replay_mismatch(ck: &TrainCheckpoint) -> AlgoError {
    bad(
        &ck.dir,
        "replaying the recorded actions did not rebuild the environment the checkpoint saw \
         (another build of the game or wrappers, or a damaged action record); delete the folder \
         to start again"
            .into(),
    )
}

fn bad(path: &Path, message: String) -> AlgoError {
    AlgoError::Checkpoint {
        path: path.display().to_string(),
        message,
    }
}
