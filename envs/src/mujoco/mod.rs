//! MuJoCo locomotion tasks at Gymnasium 1.4.0 v5 parity, on mujoco-rs 7.0.0 (MuJoCo 3.17.0).
//!
//! One file per task and version, as in Gymnasium (`hopper_v5.rs` mirrors
//! `gymnasium/envs/mujoco/hopper_v5.py`). The mechanics they share — `MujocoEnv.do_simulation`,
//! `set_state`, `reset` — live in [`sim`]; the sensor panel in [`panel`].
pub mod ant_v5;
pub mod half_cheetah_v5;
pub mod hopper_v5;
pub mod panel;
pub mod sim;
pub mod walker2d_v5;

use crate::core::{Action, Env, Info, Obs, PhysicsState, SensorGroup, Step};
use crate::error::{EnvError, Result};
use crate::kwargs::KwReader;
use crate::spaces::{BoxSpace, DType, Space};
use panel::{Panel, PanelOptions};
use rand::SeedableRng;
use rand::rngs::StdRng;
use sim::Sim;
use std::path::PathBuf;

/// The folder holding the MuJoCo model files: `$SERL_MUJOCO_ASSETS`, else the folder provisioned at
/// build time (`target/mujoco-3.17.0/assets`).
pub fn assets_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("SERL_MUJOCO_ASSETS") {
        return PathBuf::from(dir);
    }
    match option_env!("SERL_MUJOCO_HOME") {
        Some(home) => PathBuf::from(home).join("assets"),
        None => PathBuf::from("target/mujoco-3.17.0/assets"),
    }
}

/// Resolves an `xml_file` keyword as Gymnasium's `expand_model_path` does: an absolute path (or one
/// starting with `.`) is taken as is, a bare name is looked up in [`assets_dir`].
pub fn model_path(xml_file: &str) -> PathBuf {
    let p = PathBuf::from(xml_file);
    if p.is_absolute() || xml_file.starts_with('.') {
        p
    } else {
        assets_dir().join(p)
    }
}

/// What a task defines on top of the shared MuJoCo mechanics (one implementation per file).
pub trait Task: Send + Sized + 'static {
    /// Registered id, e.g. `Hopper-v5`.
    const ID: &'static str;
    /// Gymnasium's default `xml_file` and `frame_skip`.
    const XML: &'static str;
    const FRAME_SKIP: usize;
    /// Reads the task's own keywords (Gymnasium's constructor arguments).
    fn from_kwargs(kw: &mut KwReader) -> Result<Self>;
    /// Options for the sensor panel and which of its groups form the default observation.
    fn panel_options(&self) -> PanelOptions;
    /// Draws the reset state around `init_qpos`/`init_qvel` (Gymnasium's `reset_model`).
    fn reset_noise(&self, sim: &Sim, rng: &mut StdRng) -> (Vec<f64>, Vec<f64>);
    /// The coordinate whose finite difference is the forward velocity, read before and after.
    fn xy_position(&self, sim: &Sim) -> [f64; 2];
    /// Reward and termination after `do_simulation`, given the xy velocity and the float32 action.
    fn reward(
        &self,
        sim: &Sim,
        xy_velocity: [f64; 2],
        action: &[f32],
        info: &mut Info,
    ) -> (f64, bool);
    /// Info at reset (Gymnasium's `_get_reset_info`).
    fn reset_info(&self, sim: &Sim) -> Info;
    /// Checks keyword values that depend on the loaded model.
    fn validate(&self, sim: &Sim) -> Result<()> {
        let _ = sim;
        Ok(())
    }
}

/// A MuJoCo task with Gymnasium's `MujocoEnv` mechanics. Use [`crate::make`] to get it wrapped in
/// `TimeLimit` as `gym.make` does.
pub struct MujocoEnv<T: Task> {
    task: T,
    sim: Sim,
    panel: Panel,
    obs_space: Space,
    act_space: Space,
    rng: StdRng,
    /// None before the first reset; Some(true) after a terminating step.
    needs_reset: Option<bool>,
    ctrl: Vec<f64>,
}

impl<T: Task> MujocoEnv<T> {
    /// Builds the task from keyword overrides (`xml_file`, `frame_skip` and the task's own).
    pub fn from_kwargs(kw: &mut KwReader) -> Result<Self> {
        let xml = kw.text("xml_file", T::XML)?;
        let frame_skip = kw.usize("frame_skip", T::FRAME_SKIP)?;
        if frame_skip == 0 {
            return Err(EnvError::InvalidKeyword {
                env: T::ID.into(),
                key: "frame_skip".into(),
                reason: "must be at least 1".into(),
            });
        }
        let task = T::from_kwargs(kw)?;
        let sim = Sim::load(&model_path(&xml), frame_skip)?;
        task.validate(&sim)?;
        let panel = Panel::build(&sim, &task.panel_options());
        let obs_space = Space::Box(BoxSpace::unbounded(panel.obs_dim()));
        let (low, high) = sim.ctrl_range();
        let nu = low.len();
        let act_space = Space::Box(BoxSpace::new(low, high, vec![nu], DType::F32));
        Ok(Self {
            task,
            sim,
            panel,
            obs_space,
            act_space,
            rng: StdRng::from_os_rng(),
            needs_reset: None,
            ctrl: vec![0.0; nu],
        })
    }
    pub fn task(&self) -> &T {
        &self.task
    }
    pub fn sim(&self) -> &Sim {
        &self.sim
    }
    /// `dt = timestep × frame_skip`.
    pub fn dt(&self) -> f64 {
        self.sim.dt()
    }
    fn obs(&self) -> Obs {
        let mut v = Vec::with_capacity(self.panel.obs_dim());
        self.panel.read_obs(&self.sim, &mut v);
        Obs::Vector(v)
    }
}

impl<T: Task> Env for MujocoEnv<T> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        if let Some(seed) = seed {
            self.rng = StdRng::seed_from_u64(seed);
        }
        self.sim.reset_data();
        let (qpos, qvel) = self.task.reset_noise(&self.sim, &mut self.rng);
        self.sim.set_state(&qpos, &qvel)?;
        self.needs_reset = Some(false);
        Ok((self.obs(), self.task.reset_info(&self.sim)))
    }

    fn step(&mut self, action: &Action) -> Result<Step> {
        match self.needs_reset {
            None => return Err(EnvError::StepBeforeReset),
            Some(true) => return Err(EnvError::StepAfterDone),
            Some(false) => {}
        }
        action.validate(&self.act_space)?;
        let Action::Continuous(a) = action else {
            unreachable!("validated as continuous")
        };
        for (c, &x) in self.ctrl.iter_mut().zip(a) {
            *c = x as f64;
        }
        let before = self.task.xy_position(&self.sim);
        self.sim.do_simulation(&self.ctrl);
        let after = self.task.xy_position(&self.sim);
        let dt = self.sim.dt();
        let xy_velocity = [(after[0] - before[0]) / dt, (after[1] - before[1]) / dt];
        let mut info = Info {
            entries: Vec::with_capacity(10),
        };
        let (reward, terminated) = self.task.reward(&self.sim, xy_velocity, a, &mut info);
        if terminated {
            self.needs_reset = Some(true);
        }
        Ok(Step {
            obs: self.obs(),
            reward,
            terminated,
            truncated: false,
            info,
        })
    }

    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn id(&self) -> &str {
        T::ID
    }
    fn sensor_panel(&self) -> &[SensorGroup] {
        self.panel.groups()
    }
    fn read_sensors(&self, groups: &[usize], out: &mut Vec<f64>) -> Result<()> {
        self.panel.read(&self.sim, groups, out)
    }
    fn set_physics_state(&mut self, state: &PhysicsState) -> Result<Obs> {
        self.sim.set_state(&state.qpos, &state.qvel)?;
        if self.needs_reset.is_none() {
            self.needs_reset = Some(false);
        }
        Ok(self.obs())
    }
    fn physics_state(&self) -> Result<PhysicsState> {
        Ok(PhysicsState {
            qpos: self.sim.qpos().to_vec(),
            qvel: self.sim.qvel().to_vec(),
        })
    }
}

/// Gymnasium's `healthy_reward` property: `is_healthy * healthy_reward`.
pub(crate) fn healthy_reward(is_healthy: bool, weight: f64) -> f64 {
    if is_healthy { weight } else { 0.0 }
}

/// Gymnasium's `control_cost`: `ctrl_cost_weight * np.sum(np.square(action))` on a float32 action.
/// NumPy ≥ 2 keeps this in float32 (the Python float weight is cast to float32) and sums pairwise.
pub(crate) fn control_cost(weight: f64, action: &[f32]) -> f64 {
    let sq: Vec<f32> = action.iter().map(|a| a * a).collect();
    ((weight as f32) * numpy_sum_f32(&sq)) as f64
}

macro_rules! numpy_pairwise_sum {
    ($name:ident, $t:ty) => {
        /// `np.sum` of a contiguous array: NumPy's pairwise summation (`@TYPE@_pairwise_sum`),
        /// reproduced operation for operation so that sums agree to the last bit.
        pub(crate) fn $name(a: &[$t]) -> $t {
            let n = a.len();
            if n < 8 {
                let mut res: $t = 0.0;
                for &x in a {
                    res += x;
                }
                res
            } else if n <= 128 {
                let mut r = [0.0 as $t; 8];
                r.copy_from_slice(&a[..8]);
                let mut i = 8;
                while i < n - (n % 8) {
                    for j in 0..8 {
                        r[j] += a[i + j];
                    }
                    i += 8;
                }
                let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
                while i < n {
                    res += a[i];
                    i += 1;
                }
                res
            } else {
                let mut n2 = n / 2;
                n2 -= n2 % 8;
                $name(&a[..n2]) + $name(&a[n2..])
            }
        }
    };
}
numpy_pairwise_sum!(numpy_sum_f32, f32);
numpy_pairwise_sum!(numpy_sum_f64, f64);

/// Uniform noise `U(-s, s)` per element, as `np_random.uniform(low=-s, high=s, size=n)` draws it
/// (`low + (high - low) * U[0, 1)`); the generator differs from NumPy's PCG64, the distribution does not.
pub(crate) fn uniform_noise(rng: &mut StdRng, s: f64, n: usize) -> Vec<f64> {
    use rand::Rng;
    (0..n)
        .map(|_| -s + (s - -s) * rng.random::<f64>())
        .collect()
}

/// `s * np_random.standard_normal(n)`.
pub(crate) fn normal_noise(rng: &mut StdRng, s: f64, n: usize) -> Vec<f64> {
    use rand_distr::{Distribution, StandardNormal};
    (0..n)
        .map(|_| s * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng))
        .collect()
}

fn add(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x + y).collect()
}

/// Gymnasium's `reset_model` for Hopper and Walker2d: `init + U(±s)` on qpos, then on qvel.
pub(crate) fn noise_uniform_uniform(sim: &Sim, rng: &mut StdRng, s: f64) -> (Vec<f64>, Vec<f64>) {
    let qpos = add(
        sim.init_qpos(),
        &uniform_noise(rng, s, sim.init_qpos().len()),
    );
    let qvel = add(
        sim.init_qvel(),
        &uniform_noise(rng, s, sim.init_qvel().len()),
    );
    (qpos, qvel)
}

/// Gymnasium's `reset_model` for HalfCheetah and Ant: `init + U(±s)` on qpos, `init + s·N(0, 1)` on qvel.
pub(crate) fn noise_uniform_normal(sim: &Sim, rng: &mut StdRng, s: f64) -> (Vec<f64>, Vec<f64>) {
    let qpos = add(
        sim.init_qpos(),
        &uniform_noise(rng, s, sim.init_qpos().len()),
    );
    let qvel = add(
        sim.init_qvel(),
        &normal_noise(rng, s, sim.init_qvel().len()),
    );
    (qpos, qvel)
}

/// The weights of Hopper-v5's and Walker2d-v5's `_get_rew`.
pub(crate) struct PlanarWeights {
    pub forward: f64,
    pub ctrl: f64,
    pub healthy: f64,
}

/// `_get_rew` and `step` info of Hopper-v5 and Walker2d-v5, which differ only in `is_healthy`:
/// `reward = (forward_reward + healthy_reward) - ctrl_cost`, in that order of operations.
pub(crate) fn planar_reward(
    sim: &Sim,
    w: &PlanarWeights,
    x_velocity: f64,
    action: &[f32],
    healthy: bool,
    info: &mut Info,
) -> f64 {
    let forward_reward = w.forward * x_velocity;
    let survive = healthy_reward(healthy, w.healthy);
    let rewards = forward_reward + survive;
    let ctrl_cost = control_cost(w.ctrl, action);
    let q = sim.qpos();
    info.insert("x_position", q[0]);
    info.insert("z_distance_from_origin", q[1] - sim.init_qpos()[1]);
    info.insert("x_velocity", x_velocity);
    info.insert("reward_forward", forward_reward);
    info.insert("reward_ctrl", -ctrl_cost);
    info.insert("reward_survive", survive);
    rewards - ctrl_cost
}

/// `_get_reset_info` of Hopper-v5 and Walker2d-v5.
pub(crate) fn planar_reset_info(sim: &Sim) -> Info {
    Info::default()
        .with("x_position", sim.qpos()[0])
        .with("z_distance_from_origin", sim.qpos()[1] - sim.init_qpos()[1])
}
