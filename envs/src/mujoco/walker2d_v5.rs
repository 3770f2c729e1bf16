//! `Walker2d-v5`, exactly as `gymnasium/envs/mujoco/walker2d_v5.py` (Gymnasium 1.4.0) defines it.
//!
//! - observation: `qpos[1:]` (8) then `clip(qvel, -10, 10)` (9) — 17 float64 values;
//! - reward: `forward_reward_weight · Δx/dt + healthy_reward·is_healthy − ctrl_cost_weight · Σa²`;
//! - healthy iff `0.8 < qpos[1] < 2.0` and `-1 < qpos[2] < 1` (strict; `healthy_z_range`,
//!   `healthy_angle_range`); terminated = not healthy; reset noise `U(±0.005)` on qpos and qvel.
//! - the model is `walker2d_v5.xml` (both feet with friction 1.9; v4's right foot had 0.9).
use super::panel::PanelOptions;
use super::sim::Sim;
use super::{PlanarWeights, Task, noise_uniform_uniform, planar_reset_info, planar_reward};
use crate::core::Info;
use crate::error::Result;
use crate::kwargs::KwReader;
use rand::rngs::StdRng;

/// Walker2d-v5's constructor arguments (Gymnasium names and defaults).
#[derive(Clone, Debug)]
pub struct Walker2dV5 {
    pub forward_reward_weight: f64,
    pub ctrl_cost_weight: f64,
    pub healthy_reward: f64,
    pub terminate_when_unhealthy: bool,
    pub healthy_z_range: (f64, f64),
    pub healthy_angle_range: (f64, f64),
    pub reset_noise_scale: f64,
    pub exclude_current_positions_from_observation: bool,
}

impl Walker2dV5 {
    /// Gymnasium's `is_healthy`.
    pub fn is_healthy(&self, sim: &Sim) -> bool {
        let q = sim.qpos();
        let (z, angle) = (q[1], q[2]);
        let healthy_z = self.healthy_z_range.0 < z && z < self.healthy_z_range.1;
        let healthy_angle =
            self.healthy_angle_range.0 < angle && angle < self.healthy_angle_range.1;
        healthy_z && healthy_angle
    }
}

impl Task for Walker2dV5 {
    const ID: &'static str = "Walker2d-v5";
    const XML: &'static str = "walker2d_v5.xml";
    const FRAME_SKIP: usize = 4;

    fn from_kwargs(kw: &mut KwReader) -> Result<Self> {
        Ok(Self {
            forward_reward_weight: kw.f64("forward_reward_weight", 1.0)?,
            ctrl_cost_weight: kw.f64("ctrl_cost_weight", 1e-3)?,
            healthy_reward: kw.f64("healthy_reward", 1.0)?,
            terminate_when_unhealthy: kw.bool("terminate_when_unhealthy", true)?,
            healthy_z_range: kw.range("healthy_z_range", (0.8, 2.0))?,
            healthy_angle_range: kw.range("healthy_angle_range", (-1.0, 1.0))?,
            reset_noise_scale: kw.f64("reset_noise_scale", 5e-3)?,
            exclude_current_positions_from_observation: kw
                .bool("exclude_current_positions_from_observation", true)?,
        })
    }
    fn panel_options(&self) -> PanelOptions {
        PanelOptions {
            excluded_qpos: self.exclude_current_positions_from_observation as usize,
            qvel_clip: Some(10.0),
            cfrc_clip: None,
            cfrc_in_obs: false,
        }
    }
    fn reset_noise(&self, sim: &Sim, rng: &mut StdRng) -> (Vec<f64>, Vec<f64>) {
        noise_uniform_uniform(sim, rng, self.reset_noise_scale)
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
        let w = PlanarWeights {
            forward: self.forward_reward_weight,
            ctrl: self.ctrl_cost_weight,
            healthy: self.healthy_reward,
        };
        let healthy = self.is_healthy(sim);
        let reward = planar_reward(sim, &w, xy_velocity[0], action, healthy, info);
        (reward, !healthy && self.terminate_when_unhealthy)
    }
    fn reset_info(&self, sim: &Sim) -> Info {
        planar_reset_info(sim)
    }
}
