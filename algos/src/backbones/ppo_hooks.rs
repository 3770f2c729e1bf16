//! The hook points of PPO's loop ([`super::ppo`]): what an extension of PPO may add without the
//! loop knowing it — the shape of Stable-Baselines3's `OnPolicyAlgorithm` and Tianshou's PPO on
//! A2C, where the base algorithm never imports its extensions. Wocar-PPO
//! ([`super::wocar_ppo`]) is one; plain PPO is [`PlainPpo`], every hook a no-op.
//!
//! Per iteration the loop calls, in this order:
//!
//! 1. [`on_rollout`](PpoHooks::on_rollout) once after the rollout and GAE, before any update
//!    (per-rollout work: Wocar's worst-case Q update and adversarial states);
//! 2. per minibatch, [`shape_advantages`](PpoHooks::shape_advantages) on the standardised
//!    advantages Â of the clipped surrogate (Wocar's + κ_wst · norm(Q̲));
//! 3. per minibatch, [`extra_loss`](PpoHooks::extra_loss), a term added to PPO's loss
//!    L_clip − c_ent · H + c_v · L_V (Wocar's κ_reg · regulariser): the hook adds the term's
//!    gradient in the actor's parameters itself (the loop runs on [`crate::nn::dense`], whose
//!    networks backpropagate by hand) and returns its value;
//! 4. [`log`](PpoHooks::log), the extension's columns of the iteration's log row.
//!
//! An extension with state of its own saves and restores it with the loop's training
//! checkpoints ([`super::train_checkpoint`]) through the last three methods.
use super::ppo_log::PpoLogRow;
use super::train_checkpoint::RngState;
use crate::error::Result;
use crate::nn::Dense;
use std::path::Path;

/// One rollout as the loop collected it (T steps; rows of PPO's normalised observations).
pub struct Rollout<'a> {
    pub obs: &'a [f32],
    pub actions: &'a [f32],
    /// PPO's normalised, clipped rewards.
    pub rewards: &'a [f32],
    /// s′ of every step (the terminal observation where an episode ended).
    pub next_obs: &'a [f32],
    /// 1 where s′ is terminal (a time-limit end is not).
    pub terminated: &'a [f32],
    /// The policy mean network the rollout was taken with and its log-std.
    pub actor: &'a Dense,
    pub log_std: &'a [f32],
    /// This iteration (0-based) of `iterations`.
    pub iteration: usize,
    pub iterations: usize,
    /// PPO's γ, epochs and minibatches per epoch.
    pub gamma: f32,
    pub update_epochs: usize,
    pub num_minibatches: usize,
}

/// One minibatch of the update: its rollout rows, their observations (rows × obs_dim) and, in
/// [`PpoHooks::extra_loss`], the current actor's mean at them (rows × act_dim; empty before).
pub struct Minibatch<'a> {
    pub rows: &'a [usize],
    pub obs: &'a [f32],
    pub mean: &'a [f32],
}

/// What an extension adds to PPO's loop (module docs). Every method has a no-op default.
pub trait PpoHooks {
    /// The extension's settings, part of a training checkpoint's fingerprint (`null` for none).
    fn fingerprint(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
    /// Per-rollout work, once the rollout and its advantages are known, before the updates.
    fn on_rollout(&mut self, _rollout: &Rollout) {}
    /// Reshapes a minibatch's standardised advantages in place.
    fn shape_advantages(&self, _mb: &Minibatch, _adv: &mut [f32]) {}
    /// A term added to a minibatch's loss: adds its gradient in the parameters of `actor` (the
    /// trained policy mean) into `actor_grads` and returns its value.
    fn extra_loss(
        &mut self,
        _actor: &Dense,
        _mb: &Minibatch,
        _actor_grads: &mut Dense,
    ) -> Option<f32> {
        None
    }
    /// Fills the extension's columns of the iteration's row (`minibatches`: updates taken).
    fn log(&self, _row: &mut PpoLogRow, _minibatches: f32) {}
    /// The position of the extension's random stream, saved in a checkpoint's `state.json`.
    fn rng_state(&self) -> Option<RngState> {
        None
    }
    /// Writes the extension's networks and optimiser states into a checkpoint folder.
    fn write_files(&self, _dir: &Path) -> Result<()> {
        Ok(())
    }
    /// Restores what [`write_files`](Self::write_files) and [`rng_state`](Self::rng_state) saved.
    fn restore(&mut self, _dir: &Path, _rng: Option<&RngState>) -> Result<()> {
        Ok(())
    }
}

/// Plain PPO: no extension.
pub struct PlainPpo;

impl PpoHooks for PlainPpo {}
