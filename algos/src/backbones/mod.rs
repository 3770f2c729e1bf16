//! Learning backbones, one file each, readable top to bottom (CleanRL's style).
//!
//! - [`ppo`]: PPO for continuous actions (Schulman et al. 2017), CleanRL/Wocar settings: the loop,
//!   generic over its hooks;
//! - [`ppo_hooks`]: the loop's hook points ([`ppo_hooks::PpoHooks`]: per-rollout work, advantage
//!   shaping, extra loss terms, log columns, the extension's checkpointed state) and plain PPO's
//!   no-op [`ppo_hooks::PlainPpo`];
//! - [`wocar_ppo`]: Wocar-PPO (Liang et al. 2022), worst-case-aware robust PPO — Lapse's π_0 —
//!   as an implementation of those hooks;
//! - [`ppo_log`]: PPO's per-iteration log row (`metrics.csv`, checkpoints);
//! - [`ppo_loss`]: PPO's minibatch loss and its hand-written gradient (plain buffers);
//! - [`td3_bc`]: TD3+BC for offline learning (Fujimoto & Gu 2021);
//! - [`dqn`]: DQN (dueling, double) on frames with RADIAL-DQN's robust loss as a setting;
//! - [`prioritized_replay`]: prioritized replay's sum tree and importance weights (DQN's `per`);
//! - [`munchausen`]: Munchausen DQN's target (DQN's `munchausen`);
//! - [`quantile_regression`]: QR-DQN's quantile Huber loss (DQN's `quantiles`);
//! - [`dqn_checkpoint`]: DQN's bit-exact resume (its state file, networks and the replay of its
//!   recorded actions), on `train_checkpoint`'s layout;
//! - [`pixel_attack`]: the PGD attack on a Q-network's greedy action and the attacked return;
//! - [`behaviour_cloning`]: a deterministic tanh actor fitted to target actions (FPT's cloning);
//! - [`train_checkpoint`]: bit-exact resume of interrupted runs: the folder layout, atomic saves and
//!   the action record, and the [`train_checkpoint::Checkpointable`] trait a trainer implements
//!   (PPO's loop does).
//!
//! The imports run one way (SB3's `OnPolicyAlgorithm` and Tianshou's PPO-on-A2C shape: the base
//! never imports its extension): `train_checkpoint`, `ppo_log` and `ppo_loss` import no backbone;
//! `ppo_hooks` imports the first two; `ppo` imports `ppo_hooks`, `ppo_log`, `ppo_loss` and
//! `train_checkpoint`;
//! `wocar_ppo` imports `ppo`, `ppo_hooks` and `train_checkpoint`. π_0 training over these backbones (metrics file,
//! checkpoint folder, backbone choice) is [`crate::pi0`].
pub mod behaviour_cloning;
pub mod dqn;
pub mod dqn_checkpoint;
pub mod ez_greedy;
pub mod munchausen;
pub mod pixel_attack;
pub mod ppo;
pub mod ppo_hooks;
pub mod ppo_log;
pub mod ppo_loss;
pub mod prioritized_replay;
pub mod quantile_regression;
pub mod td3_bc;
pub mod train_checkpoint;
pub mod wocar_ppo;

use crate::error::{AlgoError, Result};
use serl_envs::wrappers::ClipAction;
use serl_envs::{Action, Env};

/// The rows `rows` of a row-major buffer of `width` values per row, concatenated (a minibatch).
pub fn gather_rows(src: &[f32], width: usize, rows: &[usize]) -> Vec<f32> {
    rows.iter()
        .flat_map(|&i| src[i * width..(i + 1) * width].iter().copied())
        .collect()
}

/// Undiscounted returns of `episodes` episodes (reset seeds `seed`, `seed + 1`, …) with actions
/// from `act` on the raw vector observation, executed under `ClipAction` — the wrapper CleanRL
/// trains and evaluates PPO under (a Gaussian policy's mean may leave the box; MuJoCo clamps the
/// control anyway, but the env's control cost is computed on the action it is given, so an
/// unclipped mean would be charged for force it never applies). The same wrapper clips the
/// protocol's evaluation and data collection.
pub fn evaluate_with(
    env: &mut dyn Env,
    episodes: usize,
    seed: u64,
    act: &mut dyn FnMut(&[f64]) -> Vec<f32>,
) -> Result<Vec<f64>> {
    let mut env = ClipAction::new(env);
    let mut out = Vec::with_capacity(episodes);
    for ep in 0..episodes {
        let (mut obs, _) = env.reset(Some(seed + ep as u64))?;
        let mut total = 0.0;
        loop {
            let v = obs.as_vector().ok_or_else(|| {
                AlgoError::Invalid("this algorithm needs vector observations".into())
            })?;
            let s = env.step(&Action::Continuous(act(v)))?;
            total += s.reward;
            if s.done() {
                break;
            }
            obs = s.obs;
        }
        out.push(total);
    }
    Ok(out)
}
