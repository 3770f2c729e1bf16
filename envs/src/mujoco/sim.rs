//! The simulator mechanics every Gymnasium MuJoCo env shares (`gymnasium/envs/mujoco/mujoco_env.py`).
use crate::core::PhysicsState;
use crate::error::{EnvError, Result};
use mujoco_rs::prelude::{MjData, MjModel};
use std::path::Path;
use std::sync::{Arc, Mutex, Once};

/// MuJoCo prints warnings to stdout and appends them to `MUJOCO_LOG.TXT` in the working directory
/// by default; that would corrupt `env trace`'s JSON lines and litter the user's folders. Route
/// them to stderr instead, each distinct message once per process.
fn route_mujoco_log() {
    static ONCE: Once = Once::new();
    static SEEN: Mutex<Vec<String>> = Mutex::new(Vec::new());
    fn handler(m: &mujoco_rs::prelude::MjLogMessage) {
        use mujoco_rs::prelude::MjtLogLevel;
        if matches!(
            m.level(),
            MjtLogLevel::mjLOG_DEBUG | MjtLogLevel::mjLOG_INFO
        ) {
            return;
        }
        let text = m.subject().to_string();
        if let Ok(mut seen) = SEEN.lock() {
            if seen.contains(&text) {
                return;
            }
            seen.push(text.clone());
        }
        let level = if m.level() == MjtLogLevel::mjLOG_ERROR {
            "error"
        } else {
            "warning"
        };
        eprintln!("MuJoCo {level}: {text}");
    }
    // SAFETY: called once, before this process loads its first model (every Sim goes through
    // `Sim::load`); `handler` is thread-safe (a Mutex) and does not call back into MuJoCo.
    ONCE.call_once(|| unsafe { mujoco_rs::prelude::set_log_handler(handler) });
}

/// A loaded model and its data, stepped as `MujocoEnv` steps it.
pub struct Sim {
    model: Arc<MjModel>,
    data: MjData<Arc<MjModel>>,
    frame_skip: usize,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
}

impl Sim {
    /// `MjModel.from_xml_path` + `MjData(model)`; a missing or unparsable file is a typed error.
    pub fn load(path: &Path, frame_skip: usize) -> Result<Self> {
        route_mujoco_log();
        if !path.is_file() {
            let hint = if path.exists() {
                "it is not a file".to_string()
            } else {
                "no such file".to_string()
            };
            return Err(EnvError::ModelMissing {
                path: path.to_path_buf(),
                hint,
            });
        }
        let model = MjModel::from_xml(path).map_err(|e| EnvError::ModelLoad {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let model = Arc::new(model);
        let data = MjData::try_new(model.clone()).map_err(|e| EnvError::ModelLoad {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let init_qpos = data.qpos().to_vec();
        let init_qvel = data.qvel().to_vec();
        Ok(Self {
            model,
            data,
            frame_skip,
            init_qpos,
            init_qvel,
        })
    }
    pub fn model(&self) -> &MjModel {
        &self.model
    }
    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }
    pub fn frame_skip(&self) -> usize {
        self.frame_skip
    }
    /// `model.opt.timestep * frame_skip`.
    pub fn dt(&self) -> f64 {
        self.model.ffi().opt.timestep * self.frame_skip as f64
    }
    /// `data.qpos` right after `MjData(model)`, i.e. `model.qpos0` (Gymnasium's `init_qpos`).
    pub fn init_qpos(&self) -> &[f64] {
        &self.init_qpos
    }
    pub fn init_qvel(&self) -> &[f64] {
        &self.init_qvel
    }
    pub fn qpos(&self) -> &[f64] {
        self.data.qpos()
    }
    pub fn qvel(&self) -> &[f64] {
        self.data.qvel()
    }
    pub fn xpos(&self) -> &[[f64; 3]] {
        self.data.xpos()
    }
    pub fn cvel(&self) -> &[[f64; 6]] {
        self.data.cvel()
    }
    pub fn cfrc_ext(&self) -> &[[f64; 6]] {
        self.data.cfrc_ext()
    }
    /// The active contacts as (geom1, geom2) pairs.
    pub fn contact_geoms(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let d = self.data.ffi();
        let n = d.ncon.max(0) as usize;
        // SAFETY: `d.contact` points to at least `ncon` initialised contacts owned by `self.data`,
        // which outlives the returned iterator (borrowed from `self`).
        let contacts = if n == 0 {
            &[][..]
        } else {
            unsafe { std::slice::from_raw_parts(d.contact, n) }
        };
        contacts
            .iter()
            .map(|c| (c.geom[0].max(0) as usize, c.geom[1].max(0) as usize))
    }
    /// `actuator_ctrlrange` as float32 values (Gymnasium's action space bounds).
    pub fn ctrl_range(&self) -> (Vec<f64>, Vec<f64>) {
        let r = self.model.actuator_ctrlrange();
        (
            r.iter().map(|b| (b[0] as f32) as f64).collect(),
            r.iter().map(|b| (b[1] as f32) as f64).collect(),
        )
    }
    /// `mj_resetData`.
    pub fn reset_data(&mut self) {
        self.data.reset();
    }
    /// Gymnasium's `set_state(qpos, qvel)`: copy, then `mj_forward`. Wrong sizes and non-finite values
    /// are refused.
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<()> {
        check_state("qpos", qpos, self.init_qpos.len())?;
        check_state("qvel", qvel, self.init_qvel.len())?;
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        Ok(())
    }
    pub fn state(&self) -> PhysicsState {
        PhysicsState {
            qpos: self.qpos().to_vec(),
            qvel: self.qvel().to_vec(),
        }
    }
    /// Gymnasium's `do_simulation`: `data.ctrl[:] = ctrl`, `mj_step` × frame_skip, then
    /// `mj_rnePostConstraint` (which fills `cfrc_ext`).
    pub fn do_simulation(&mut self, ctrl: &[f64]) {
        self.data.ctrl_mut().copy_from_slice(ctrl);
        for _ in 0..self.frame_skip {
            self.data.step();
        }
        self.data.rne_post_constraint();
    }
}

fn check_state(what: &'static str, v: &[f64], expected: usize) -> Result<()> {
    if v.len() != expected {
        return Err(EnvError::StateDim {
            what,
            expected,
            got: v.len(),
        });
    }
    if let Some((index, value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(EnvError::NonFiniteState {
            what,
            index,
            value: *value,
        });
    }
    Ok(())
}
