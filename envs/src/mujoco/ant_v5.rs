//! `Ant-v5`, exactly as `gymnasium/envs/mujoco/ant_v5.py` (Gymnasium 1.4.0) defines it.
//!
//! - observation: `qpos[2:]` (13: z, quaternion w x y z, 8 hinges), `qvel` (14), then
//!   `clip(cfrc_ext[1:], -1, 1)` flattened (13 bodies × 6 = 78) — 105 float64 values;
//! - reward: `forward_reward_weight · Δx/dt + healthy_reward·is_healthy − ctrl_cost_weight · Σa²
//!   − contact_cost_weight · Σ clip(cfrc_ext, -1, 1)²` (all 14 bodies), where x is
//!   `data.body(main_body).xpos[0]` (computed inside `mj_step`, so it lags `qpos` by one substep);
//! - healthy iff `qpos` and `qvel` are finite and `0.2 ≤ qpos[2] ≤ 1.0` (closed interval);
//! - reset noise `U(±0.1)` on all 15 qpos values (quaternion included, not renormalised), `0.1·N(0,1)` on qvel.
use super::panel::PanelOptions;
use super::sim::Sim;
use super::{Task, control_cost, healthy_reward, noise_uniform_normal, numpy_sum_f64};
use crate::core::Info;
use crate::error::{EnvError, Result};
use crate::kwargs::KwReader;
use rand::rngs::StdRng;

/// Ant-v5's constructor arguments (Gymnasium names and defaults). `main_body` takes a body index.
#[derive(Clone, Debug)]
pub struct AntV5 {
    pub forward_reward_weight: f64,
    pub ctrl_cost_weight: f64,
    pub contact_cost_weight: f64,
    pub healthy_reward: f64,
    pub main_body: usize,
    pub terminate_when_unhealthy: bool,
    pub healthy_z_range: (f64, f64),
    pub contact_force_range: (f64, f64),
    pub reset_noise_scale: f64,
    pub exclude_current_positions_from_observation: bool,
    pub include_cfrc_ext_in_observation: bool,
}

impl AntV5 {
    /// Gymnasium's `is_healthy`.
    pub fn is_healthy(&self, sim: &Sim) -> bool {
        let (q, v) = (sim.qpos(), sim.qvel());
        let finite = q.iter().chain(v).all(|x| x.is_finite());
        finite && self.healthy_z_range.0 <= q[2] && q[2] <= self.healthy_z_range.1
    }
    /// Gymnasium's `contact_cost`: the weight times NumPy's pairwise sum of the squared clipped forces.
    pub fn contact_cost(&self, sim: &Sim) -> f64 {
        let (lo, hi) = self.contact_force_range;
        let sq: Vec<f64> = sim
            .cfrc_ext()
            .iter()
            .flatten()
            .map(|f| {
                let c = f.clamp(lo, hi);
                c * c
            })
            .collect();
        self.contact_cost_weight * numpy_sum_f64(&sq)
    }
}

impl Task for AntV5 {
    const ID: &'static str = "Ant-v5";
    const XML: &'static str = "ant.xml";
    const FRAME_SKIP: usize = 5;

    fn from_kwargs(kw: &mut KwReader) -> Result<Self> {
        let main_body = kw.usize("main_body", 1)?;
        if main_body == 0 {
            return Err(EnvError::InvalidKeyword {
                env: Self::ID.into(),
                key: "main_body".into(),
                reason: "body 0 is the world".into(),
            });
        }
        Ok(Self {
            forward_reward_weight: kw.f64("forward_reward_weight", 1.0)?,
            ctrl_cost_weight: kw.f64("ctrl_cost_weight", 0.5)?,
            contact_cost_weight: kw.f64("contact_cost_weight", 5e-4)?,
            healthy_reward: kw.f64("healthy_reward", 1.0)?,
            main_body,
            terminate_when_unhealthy: kw.bool("terminate_when_unhealthy", true)?,
            healthy_z_range: kw.range("healthy_z_range", (0.2, 1.0))?,
            contact_force_range: kw.range("contact_force_range", (-1.0, 1.0))?,
            reset_noise_scale: kw.f64("reset_noise_scale", 0.1)?,
            exclude_current_positions_from_observation: kw
                .bool("exclude_current_positions_from_observation", true)?,
            include_cfrc_ext_in_observation: kw.bool("include_cfrc_ext_in_observation", true)?,
        })
    }
    fn panel_options(&self) -> PanelOptions {
        PanelOptions {
            excluded_qpos: 2 * self.exclude_current_positions_from_observation as usize,
            qvel_clip: None,
            cfrc_clip: Some(self.contact_force_range),
            cfrc_in_obs: self.include_cfrc_ext_in_observation,
        }
    }
    fn reset_noise(&self, sim: &Sim, rng: &mut StdRng) -> (Vec<f64>, Vec<f64>) {
        noise_uniform_normal(sim, rng, self.reset_noise_scale)
    }
    fn xy_position(&self, sim: &Sim) -> [f64; 2] {
        let p = sim.xpos()[self.main_body];
        [p[0], p[1]]
    }
    fn reward(
        &self,
        sim: &Sim,
        xy_velocity: [f64; 2],
        action: &[f32],
        info: &mut Info,
    ) -> (f64, bool) {
        let [x_velocity, y_velocity] = xy_velocity;
        let forward_reward = x_velocity * self.forward_reward_weight;
        let healthy = self.is_healthy(sim);
        let survive = healthy_reward(healthy, self.healthy_reward);
        let rewards = forward_reward + survive;
        let ctrl_cost = control_cost(self.ctrl_cost_weight, action);
        let contact_cost = self.contact_cost(sim);
        let costs = ctrl_cost + contact_cost;
        let reward = rewards - costs;
        let q = sim.qpos();
        info.insert("x_position", q[0]);
        info.insert("y_position", q[1]);
        info.insert("distance_from_origin", q[0].hypot(q[1]));
        info.insert("x_velocity", x_velocity);
        info.insert("y_velocity", y_velocity);
        info.insert("reward_forward", forward_reward);
        info.insert("reward_ctrl", -ctrl_cost);
        info.insert("reward_contact", -contact_cost);
        info.insert("reward_survive", survive);
        (reward, !healthy && self.terminate_when_unhealthy)
    }
    fn validate(&self, sim: &Sim) -> Result<()> {
        let nbody = sim.xpos().len();
        if self.main_body >= nbody {
            let reason = format!(
                "body {} does not exist: the model has bodies 0..{}",
                self.main_body,
                nbody - 1
            );
            return Err(EnvError::InvalidKeyword {
                env: Self::ID.into(),
                key: "main_body".into(),
                reason,
            });
        }
        Ok(())
    }
    fn reset_info(&self, sim: &Sim) -> Info {
        let q = sim.qpos();
        Info::default()
            .with("x_position", q[0])
            .with("y_position", q[1])
            .with("distance_from_origin", q[0].hypot(q[1]))
    }
}
