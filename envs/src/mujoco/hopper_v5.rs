//! `Hopper-v5`, exactly as `gymnasium/envs/mujoco/hopper_v5.py` (Gymnasium 1.4.0) defines it.
//!
//! - observation: `qpos[1:]` (5) then `clip(qvel, -10, 10)` (6) — 11 float64 values;
//! - reward: `forward_reward_weight · Δx/dt + healthy_reward·is_healthy − ctrl_cost_weight · Σa²`;
//! - healthy iff every value of `[qpos[2:], qvel]` is in `healthy_state_range` (strict),
//!   `healthy_z_range.0 < qpos[1] < healthy_z_range.1` and `healthy_angle_range` holds `qpos[2]` (strict);
//! - terminated = not healthy (when `terminate_when_unhealthy`); reset noise `U(±0.005)` on qpos and qvel.
use super::panel::PanelOptions;
use super::sim::Sim;
use super::{PlanarWeights, Task, noise_uniform_uniform, planar_reset_info, planar_reward};
use crate::core::Info;
use crate::error::Result;
use crate::kwargs::KwReader;
use rand::rngs::StdRng;

/// Hopper-v5's constructor arguments (Gymnasium names and defaults).
#[derive(Clone, Debug)]
pub struct HopperV5 {
    pub forward_reward_weight: f64,
    pub ctrl_cost_weight: f64,
    pub healthy_reward: f64,
    pub terminate_when_unhealthy: bool,
    pub healthy_state_range: (f64, f64),
    pub healthy_z_range: (f64, f64),
    pub healthy_angle_range: (f64, f64),
    pub reset_noise_scale: f64,
    pub exclude_current_positions_from_observation: bool,
}

impl HopperV5 {
    /// Gymnasium's `is_healthy`.
    pub fn is_healthy(&self, sim: &Sim) -> bool {
        let (q, v) = (sim.qpos(), sim.qvel());
        let (z, angle) = (q[1], q[2]);
        let (lo, hi) = self.healthy_state_range;
        let healthy_state = q[2..].iter().chain(v).all(|&s| lo < s && s < hi);
        let healthy_z = self.healthy_z_range.0 < z && z < self.healthy_z_range.1;
        let healthy_angle =
            self.healthy_angle_range.0 < angle && angle < self.healthy_angle_range.1;
        healthy_state && healthy_z && healthy_angle
    }
}

impl Task for HopperV5 {
    const ID: &'static str = "Hopper-v5";
    const XML: &'static str = "hopper.xml";
    const FRAME_SKIP: usize = 4;

    fn from_kwargs(kw: &mut KwReader) -> Result<Self> {
        Ok(Self {
            forward_reward_weight: kw.f64("forward_reward_weight", 1.0)?,
            ctrl_cost_weight: kw.f64("ctrl_cost_weight", 1e-3)?,
            healthy_reward: kw.f64("healthy_reward", 1.0)?,
            terminate_when_unhealthy: kw.bool("terminate_when_unhealthy", true)?,
            healthy_state_range: kw.range("healthy_state_range", (-100.0, 100.0))?,
            healthy_z_range: kw.range("healthy_z_range", (0.7, f64::INFINITY))?,
            healthy_angle_range: kw.range("healthy_angle_range", (-0.2, 0.2))?,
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
