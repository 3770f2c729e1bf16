//! Schedules: the sequence of operators f_0, f_1, … that makes S_1, S_2, … from S_0, composed as
//! in the paper (S_{n+1} = f_n(S_n), so stage 2's rotation acts on stage 1's observation).
//!
//! Built-in schedules:
//! - `paper` — Table 2. Vector tasks: remove sensors → rotate +(30±5)° → add sensors →
//!   rotate −(30±5)° → linear map with noise. Pixel tasks: remove patches → add moving
//!   distractors → rotate (30±5)° → add patches → linear map with noise.
//! - `paper-15` — 15 stages (appendix D.6 runs 15): the five of `paper`, then five rounds of
//!   rotate ±(30±5)° (consecutive planes, since the linear map has mixed all named sensors) and a
//!   fresh linear map with noise.
//! - `official` — the authors' public code's "physics" evolution (see [`crate::vector::OfficialPhysics`]):
//!   five stages of unit scale and a fixed rotation computed from the raw state.
//!
//! A schedule file (TOML) lists operators with parameters, one `[[stage]]` each:
//! ```toml
//! name = "my-schedule"
//! [[stage]]
//! op = "remove-sensors"
//! sensors = ["qpos/foot_joint", "qvel/foot_joint"]
//! [[stage]]
//! op = "rotate"
//! angle_deg = 30.0
//! jitter_deg = 5.0
//! sign = 1.0
//! pairs = "physical"          # or "consecutive", or { explicit = [[5, 6]] }
//! [[stage]]
//! op = "linear-map"
//! noise_std = 0.01
//! ```
use crate::error::{EvoError, Result};
use crate::evolution::Evolution;
use crate::layout::Layout;
use crate::pixel::{
    Distractors, ImageRotate, MapMode, PatchMask, PatchReveal, PatchSelect, PixelLinearMap,
};
use crate::vector::{
    AddSensors, LinearMap, OfficialPhysics, PairMode, RemoveSensors, Rotate, UnitScale,
};
use rand::SeedableRng;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use serl_envs::Env;
use std::path::Path;

fn d_angle() -> f64 {
    30.0
}
fn d_jitter() -> f64 {
    5.0
}
fn d_sign() -> f64 {
    1.0
}
fn d_pairs() -> PairMode {
    PairMode::Physical
}
fn d_noise() -> f64 {
    0.01
}
fn d_cond() -> f64 {
    10.0
}
fn d_grid() -> (usize, usize) {
    (4, 4)
}
fn d_gain() -> (f64, f64) {
    (0.6, 1.2)
}
fn d_bias() -> (f64, f64) {
    (-20.0, 20.0)
}
fn d_pixel_noise() -> f64 {
    2.0
}

/// Patches named by index, or a number of them drawn at random.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PatchSpec {
    Indices(Vec<usize>),
    Count(usize),
}

/// One operator with its parameters, as written in a schedule file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "kebab-case", deny_unknown_fields)]
pub enum OpSpec {
    RemoveSensors {
        sensors: Vec<String>,
    },
    AddSensors {
        sensors: Vec<String>,
    },
    Rotate {
        #[serde(default = "d_angle")]
        angle_deg: f64,
        #[serde(default = "d_jitter")]
        jitter_deg: f64,
        #[serde(default = "d_sign")]
        sign: f64,
        #[serde(default = "d_pairs")]
        pairs: PairMode,
    },
    LinearMap {
        #[serde(default)]
        out_dim: Option<usize>,
        #[serde(default = "d_noise")]
        noise_std: f64,
        #[serde(default = "d_cond")]
        cond_max: f64,
    },
    UnitScale {
        /// `[["qvel/*", 3.281], ["qpos/rootz", 100.0]]`
        scales: Vec<(String, f64)>,
    },
    OfficialPhysics {
        stage: usize,
    },
    PatchMask {
        patches: PatchSpec,
        /// Patch grid (rows, cols); only the first pixel operator of a schedule sets it.
        #[serde(default = "d_grid")]
        grid: (usize, usize),
    },
    PatchReveal {
        patches: PatchSpec,
    },
    Distractors {
        #[serde(default = "default_count")]
        count: usize,
        #[serde(default = "default_size")]
        size: usize,
        #[serde(default = "default_speed")]
        speed: f64,
    },
    ImageRotate {
        #[serde(default = "d_angle")]
        angle_deg: f64,
        #[serde(default = "d_jitter")]
        jitter_deg: f64,
        #[serde(default = "d_sign")]
        sign: f64,
    },
    PixelLinearMap {
        #[serde(default)]
        per_patch: bool,
        #[serde(default = "d_gain")]
        gain: (f64, f64),
        #[serde(default = "d_bias")]
        bias: (f64, f64),
        #[serde(default = "d_pixel_noise")]
        noise_std: f64,
    },
}

fn default_count() -> usize {
    3
}
fn default_size() -> usize {
    8
}
fn default_speed() -> f64 {
    2.0
}

/// Every operator kind with a one-line description (`serl-bench list evolutions`).
pub const OPERATORS: &[(&str, &str)] = &[
    (
        "remove-sensors",
        "drop named sensor groups (a sensor wears out); vector",
    ),
    (
        "add-sensors",
        "append sensor-panel groups read from the true state (a new sensor); vector",
    ),
    (
        "rotate",
        "rotate physical (or consecutive) planes by ±(30±5)°, drawn once per stage; vector",
    ),
    (
        "linear-map",
        "s' = A s + b + ε with a seeded well-conditioned A and per-step Gaussian noise; vector",
    ),
    (
        "unit-scale",
        "per-group scale factors (unit changes); vector",
    ),
    (
        "official-physics",
        "the public code's stage k: raw observation × c_k with a fixed rotation; vector",
    ),
    (
        "patch-mask",
        "hide patches of a grid over the frame (pixel sensors wear out); pixels",
    ),
    (
        "patch-reveal",
        "show hidden patches again, from the true frame (new pixel sensors); pixels",
    ),
    (
        "distractors",
        "moving squares drawn over the frame, seeded trajectories; pixels",
    ),
    (
        "image-rotate",
        "rotate the frame by ±(30±5)° with bilinear interpolation; pixels",
    ),
    (
        "pixel-linear-map",
        "y = clip(g x + b + ε) per pixel or per patch, per-step noise; pixels",
    ),
];

/// The built-in schedules with a one-line description.
pub const SCHEDULES: &[(&str, &str)] = &[
    (
        "paper",
        "Table 2: remove → rotate +(30±5)° → add → rotate −(30±5)° → linear map w/ noise (pixels: remove patches → distractors → rotate → add patches → linear map)",
    ),
    (
        "paper-world",
        "paper, with the added limb sensor's position in the world frame (xpos: grows with the distance run; the schedule before 2026-12-16)",
    ),
    (
        "paper-15",
        "15 stages: paper, then 5 × (rotate ±(30±5)° on consecutive planes → linear map w/ noise)",
    ),
    (
        "official",
        "the authors' public code: stage k scales the raw observation by 3.281…15.281 and rotates one plane by 0/30/30/60/60°",
    ),
];

/// A named list of operators.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    pub name: String,
    #[serde(rename = "stage")]
    pub stages: Vec<OpSpec>,
}

/// The sensors the `paper` schedule removes and adds, per task. HalfCheetah follows Figure 4 (the
/// backward shin's sensor wears out; a new one goes on the forward shin); the others replace one
/// joint's encoder by a body sensor (position and com velocity) elsewhere on the leg.
///
/// The added position is `xrel/<body>`, the limb's position measured from the torso: bounded and
/// stationary, what a marker or an IMU-based estimate on a real robot gives. With `world` it is
/// `xpos/<body>` (the `paper-world` schedule), the world-frame position, whose x grows with the
/// distance run (≈ 16 m in a good Hopper episode) — a value outside anything D_n covers at the next
/// stage, and the reason Gymnasium leaves x out of the observations.
pub fn paper_sensors(task: &str, world: bool) -> Option<(Vec<String>, Vec<String>)> {
    let (remove, add) = paper_sensors_world(task)?;
    let add = add
        .iter()
        .map(|a| match (world, a.strip_prefix("xpos/")) {
            (false, Some(body)) => format!("xrel/{body}"),
            _ => a.to_string(),
        })
        .collect();
    Some((strings(&remove), add))
}

fn paper_sensors_world(task: &str) -> Option<(Vec<&'static str>, Vec<&'static str>)> {
    Some(match task {
        "Hopper-v5" => (
            vec!["qpos/foot_joint", "qvel/foot_joint"],
            vec!["xpos/foot", "cvel/foot"],
        ),
        "HalfCheetah-v5" => (
            vec!["qpos/bshin", "qvel/bshin"],
            vec!["xpos/fshin", "cvel/fshin"],
        ),
        "Walker2d-v5" => (
            vec!["qpos/leg_left_joint", "qvel/leg_left_joint"],
            vec!["xpos/leg_left", "cvel/leg_left"],
        ),
        "Ant-v5" => (
            vec!["qpos/hip_4", "qvel/hip_4"],
            vec!["xpos/aux_4", "cvel/aux_4"],
        ),
        _ => return None,
    })
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn rotate(sign: f64, pairs: PairMode) -> OpSpec {
    OpSpec::Rotate {
        angle_deg: 30.0,
        jitter_deg: 5.0,
        sign,
        pairs,
    }
}

fn linear() -> OpSpec {
    OpSpec::LinearMap {
        out_dim: None,
        noise_std: d_noise(),
        cond_max: d_cond(),
    }
}

impl Schedule {
    /// A built-in schedule for `env`, or a TOML file when `name` is a path to one.
    pub fn named(name: &str, env: &dyn Env) -> Result<Schedule> {
        let pixel = matches!(Layout::of_env(env), Layout::Image(_));
        let task = env.id();
        let need = |kind: &str| EvoError::Invalid {
            op: "schedule",
            message: format!(
                "the `{kind}` schedule has no sensor choice for {task}; write a schedule file (see `serl-bench list evolutions`)"
            ),
        };
        match name {
            "paper" | "paper-15" if pixel => {
                let mut s = vec![
                    OpSpec::PatchMask {
                        patches: PatchSpec::Count(4),
                        grid: d_grid(),
                    },
                    OpSpec::Distractors {
                        count: default_count(),
                        size: default_size(),
                        speed: default_speed(),
                    },
                    OpSpec::ImageRotate {
                        angle_deg: 30.0,
                        jitter_deg: 5.0,
                        sign: 1.0,
                    },
                    OpSpec::PatchReveal {
                        patches: PatchSpec::Count(2),
                    },
                    OpSpec::PixelLinearMap {
                        per_patch: false,
                        gain: d_gain(),
                        bias: d_bias(),
                        noise_std: d_pixel_noise(),
                    },
                ];
                if name == "paper-15" {
                    for k in 0..5 {
                        s.push(OpSpec::ImageRotate {
                            angle_deg: 30.0,
                            jitter_deg: 5.0,
                            sign: if k % 2 == 0 { -1.0 } else { 1.0 },
                        });
                        s.push(OpSpec::PixelLinearMap {
                            per_patch: true,
                            gain: (0.9, 1.1),
                            bias: (-5.0, 5.0),
                            noise_std: 1.0,
                        });
                    }
                }
                Ok(Schedule {
                    name: name.into(),
                    stages: s,
                })
            }
            "paper" | "paper-world" | "paper-15" => {
                let world = name == "paper-world";
                let (remove, add) = paper_sensors(task, world).ok_or_else(|| need(name))?;
                let mut s = vec![
                    OpSpec::RemoveSensors { sensors: remove },
                    rotate(1.0, PairMode::Physical),
                    OpSpec::AddSensors { sensors: add },
                    rotate(-1.0, PairMode::Physical),
                    linear(),
                ];
                if name == "paper-15" {
                    for k in 0..5 {
                        s.push(rotate(
                            if k % 2 == 0 { 1.0 } else { -1.0 },
                            PairMode::Consecutive,
                        ));
                        s.push(linear());
                    }
                }
                Ok(Schedule {
                    name: name.into(),
                    stages: s,
                })
            }
            "official" => {
                if crate::vector::official::planes(task).is_none() {
                    return Err(need(name));
                }
                Ok(Schedule {
                    name: name.into(),
                    stages: (1..=5)
                        .map(|stage| OpSpec::OfficialPhysics { stage })
                        .collect(),
                })
            }
            _ if name.ends_with(".toml") || Path::new(name).is_file() => {
                Schedule::from_file(Path::new(name))
            }
            _ => Err(EvoError::UnknownSchedule {
                name: name.into(),
                suggestion: serl_envs::error::closest(name, SCHEDULES.iter().map(|(n, _)| *n)),
                known: SCHEDULES.iter().map(|(n, _)| n.to_string()).collect(),
            }),
        }
    }

    /// Reads a TOML schedule file.
    pub fn from_file(path: &Path) -> Result<Schedule> {
        let text = std::fs::read_to_string(path).map_err(|e| EvoError::ScheduleFile {
            path: path.display().to_string(),
            message: format!("cannot read: {e}"),
        })?;
        Schedule::from_toml(&text).map_err(|e| match e {
            EvoError::ScheduleFile { message, .. } => EvoError::ScheduleFile {
                path: path.display().to_string(),
                message,
            },
            e => e,
        })
    }

    /// Parses a TOML schedule.
    pub fn from_toml(text: &str) -> Result<Schedule> {
        let s: Schedule = toml::from_str(text).map_err(|e| EvoError::ScheduleFile {
            path: "<text>".into(),
            message: e.to_string(),
        })?;
        if s.stages.is_empty() {
            return Err(EvoError::ScheduleFile {
                path: "<text>".into(),
                message: "a schedule needs at least one [[stage]]".into(),
            });
        }
        Ok(s)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a schedule serialises to TOML")
    }

    /// Builds the operators for `env`, drawing each stage's parameters from a generator seeded by
    /// (`seed`, stage index), so a stage does not change when a later one is edited.
    pub fn build(&self, env: &dyn Env, seed: u64) -> Result<Chain> {
        let raw = Layout::of_env(env);
        let mut layouts = vec![raw.clone()];
        let mut ops: Vec<Box<dyn Evolution>> = Vec::new();
        for (k, spec) in self.stages.iter().enumerate() {
            let mut rng =
                StdRng::seed_from_u64(seed ^ (0x9E37_79B9_7F4A_7C15u64.wrapping_mul(k as u64 + 1)));
            let input = layouts.last().expect("stage 0 layout").clone();
            let op = build_op(spec, &input, &raw, env, &mut rng).map_err(|e| match e {
                EvoError::Invalid { op, message } => EvoError::Invalid {
                    op,
                    message: format!("stage {} of `{}`: {message}", k + 1, self.name),
                },
                e => e,
            })?;
            layouts.push(op.output().clone());
            ops.push(op);
        }
        Ok(Chain {
            name: self.name.clone(),
            layouts,
            ops,
            seed,
        })
    }
}

fn patches(spec: &PatchSpec) -> PatchSelect {
    match spec {
        PatchSpec::Indices(v) => PatchSelect::Indices(v.clone()),
        PatchSpec::Count(n) => PatchSelect::Count(*n),
    }
}

fn build_op(
    spec: &OpSpec,
    input: &Layout,
    raw: &Layout,
    env: &dyn Env,
    rng: &mut StdRng,
) -> Result<Box<dyn Evolution>> {
    Ok(match spec {
        OpSpec::RemoveSensors { sensors } => Box::new(RemoveSensors::new(input, sensors)?),
        OpSpec::AddSensors { sensors } => {
            Box::new(AddSensors::new(input, env.sensor_panel(), sensors)?)
        }
        OpSpec::Rotate {
            angle_deg,
            jitter_deg,
            sign,
            pairs,
        } => Box::new(Rotate::new(
            input,
            *angle_deg,
            *jitter_deg,
            *sign,
            pairs,
            rng,
        )?),
        OpSpec::LinearMap {
            out_dim,
            noise_std,
            cond_max,
        } => Box::new(LinearMap::new(input, *out_dim, *noise_std, *cond_max, rng)?),
        OpSpec::UnitScale { scales } => Box::new(UnitScale::new(input, scales)?),
        OpSpec::OfficialPhysics { stage } => {
            Box::new(OfficialPhysics::new(input, raw, env.id(), *stage)?)
        }
        OpSpec::PatchMask { patches: p, grid } => {
            let input = match input {
                Layout::Image(l) if l.history.is_empty() && l.grid != *grid => {
                    let mut l = l.clone();
                    l.grid = *grid;
                    l.hidden = vec![false; grid.0 * grid.1];
                    Layout::Image(l)
                }
                other => other.clone(),
            };
            Box::new(PatchMask::new(&input, patches(p), rng)?)
        }
        OpSpec::PatchReveal { patches: p } => Box::new(PatchReveal::new(input, patches(p), rng)?),
        OpSpec::Distractors { count, size, speed } => {
            Box::new(Distractors::new(input, *count, *size, *speed, rng)?)
        }
        OpSpec::ImageRotate {
            angle_deg,
            jitter_deg,
            sign,
        } => Box::new(ImageRotate::new(
            input,
            *angle_deg,
            *jitter_deg,
            *sign,
            rng,
        )?),
        OpSpec::PixelLinearMap {
            per_patch,
            gain,
            bias,
            noise_std,
        } => {
            let mode = if *per_patch {
                MapMode::PerPatch
            } else {
                MapMode::PerPixel
            };
            Box::new(PixelLinearMap::new(
                input, mode, *gain, *bias, *noise_std, rng,
            )?)
        }
    })
}

/// A built schedule: the layouts of S_0..S_N and the operators f_0..f_{N−1}.
pub struct Chain {
    pub name: String,
    pub layouts: Vec<Layout>,
    pub ops: Vec<Box<dyn Evolution>>,
    pub seed: u64,
}

impl Chain {
    /// Number of evolutions N (stages are 0..=N).
    pub fn len(&self) -> usize {
        self.ops.len()
    }
    pub fn is_empty(&self) -> bool {
        self.ops.is_empty()
    }
    /// The layout of S_n.
    pub fn layout(&self, stage: usize) -> Result<&Layout> {
        self.layouts.get(stage).ok_or(EvoError::NoSuchStage {
            stage,
            last: self.ops.len(),
        })
    }
}
