//! `HalfCheetah-v5`, exactly as `gymnasium/envs/mujoco/half_cheetah_v5.py` (Gymnasium 1.4.0) defines it.
//!
//! - observation: `qpos[1:]` (8) then `qvel` (9, not clipped) — 17 float64 values;
//! - reward: `forward_reward_weight · Δx/dt − ctrl_cost_weight · Σa²` (ctrl cost weight 0.1);
//! - never terminates; reset noise `U(±0.1)` on qpos, `0.1·N(0, 1)` on qvel.
use super::panel::PanelOptions;
use super::sim::Sim;
use super::{Task, control_cost, noise_uniform_normal};
use crate::core::Info;
use crate::error::Result;
use crate::kwargs::KwReader;
use rand::rngs::StdRng;

/// HalfCheetah-v5's constructor arguments (Gymnasium names and defaults).
#[derive(Clone, Debug)]
pub struct HalfCheetahV5 {
    pub forward_reward_weight: f64,
    pub ctrl_cost_weight: f64,
    pub reset_noise_scale: f64,
    pub exclude_current_positions_from_observation: bool,
}

impl Task for HalfCheetahV5 {
    const ID: &'static str = "HalfCheetah-v5";
    const XML: &'static str = "half_cheetah.xml";
    const FRAME_SKIP: usize = 5;

    fn from_kwargs(kw: &mut KwReader) -> Result<Self> {
        Ok(Self {
            forward_reward_weight: kw.f64("forward_reward_weight", 1.0)?,
            ctrl_cost_weight: kw.f64("ctrl_cost_weight", 0.1)?,
            reset_noise_scale: kw.f64("reset_noise_scale", 0.1)?,
            exclude_current_positions_from_observation: kw
                .bool("exclude_current_positions_from_observation", true)?,
        })
    }
    fn panel_options(&self) -> PanelOptions {
        PanelOptions {
            excluded_qpos: self.exclude_current_positions_from_observation as usize,
            qvel_clip: None,
            cfrc_clip: None,
            cfrc_in_obs: false,
        }
    }
    fn reset_noise(&self, sim: &Sim, rng: &mut StdRng) -> (Vec<f64>, Vec<f64>) {
        noise_uniform_normal(sim, rng, self.reset_noise_scale)
    }
    fn xy_position(&self, sim: &Sim) -> [f64; 2] {
        [sim.qpos()[0], 0.0]
    }
    fn reward(
        &self,
        sim: &Sim,
        xy_velocity: [f64; 2],
        action: &[f32],
        info: &mut Info,
    ) -> (f64, bool) {
        let x_velocity = xy_velocity[0];
        let forward_reward = self.forward_reward_weight * x_velocity;
        let ctrl_cost = control_cost(self.ctrl_cost_weight, action);
        let reward = forward_reward - ctrl_cost;
        info.insert("x_position", sim.qpos()[0]);
        info.insert("x_velocity", x_velocity);
        info.insert("reward_forward", forward_reward);
        info.insert("reward_ctrl", -ctrl_cost);
        (reward, false)
    }
    fn reset_info(&self, sim: &Sim) -> Info {
        Info::default().with("x_position", sim.qpos()[0])
    }
}
