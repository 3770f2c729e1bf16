//! The sensor panel of a MuJoCo task: every named group of features the task can observe.
//!
//! Groups, in panel order (see `docs/sensor-panels.md` for each task's list):
//! - `qpos/<joint>`: joint positions (`data.qpos`); a free joint gives `<j>_x`, `<j>_y`, `<j>_z`, `<j>_quat`;
//! - `qvel/<joint>`: joint velocities (`data.qvel`), clipped as the task's observation clips them;
//!   a free joint gives `<j>_vx`, `<j>_vy`, `<j>_vz`, `<j>_wx`, `<j>_wy`, `<j>_wz`;
//! - `xpos/<body>`: Cartesian body position (`data.xpos`, 3), world frame: on a robot that walks,
//!   its x (and y) grow with the distance covered;
//! - `xrel/<body>`: the body's position relative to the root body of its tree (`data.xpos[b] −
//!   data.xpos[body_rootid[b]]`, world axes, 3) — a marker on a limb measured from the torso, bounded
//!   and stationary however far the robot goes; for every body but the roots;
//! - `cvel/<body>`: com-based body velocity, rotational then linear (`data.cvel`, 6);
//! - `cfrc_ext/<body>`: com-based external (contact) force on the body (`data.cfrc_ext`, 6), clipped
//!   to the task's contact-force range where it has one (Ant);
//! - `contact/<geom>`: 1 when the geom touches anything, else 0 (from `data.contact`).
//!
//! The task's default observation is a selection of these groups, read in the order Gymnasium
//! concatenates them, so reading the panel and reading the observation cannot disagree.
use super::sim::Sim;
use crate::core::{SensorGroup, sensor_index};
use crate::error::{EnvError, Result};
use mujoco_rs::prelude::{MjtJoint, MjtObjBase};

/// How a task observes: which leading qpos scalars it skips, and how it clips.
#[derive(Clone, Debug)]
pub struct PanelOptions {
    /// Leading `qpos` scalars left out of the observation (1 = x, 2 = x and y, 0 = none).
    pub excluded_qpos: usize,
    /// Velocities clipped to ±this (Hopper, Walker2d: 10).
    pub qvel_clip: Option<f64>,
    /// `cfrc_ext` clipped to this range (Ant: `contact_force_range`).
    pub cfrc_clip: Option<(f64, f64)>,
    /// Append `cfrc_ext` of bodies 1.. to the observation (Ant).
    pub cfrc_in_obs: bool,
}

#[derive(Clone, Debug)]
enum Source {
    Qpos {
        adr: usize,
        len: usize,
    },
    Qvel {
        adr: usize,
        len: usize,
        clip: Option<f64>,
    },
    Xpos {
        body: usize,
    },
    Xrel {
        body: usize,
        root: usize,
    },
    Cvel {
        body: usize,
    },
    CfrcExt {
        body: usize,
        clip: Option<(f64, f64)>,
    },
    Contact {
        geom: usize,
    },
}

/// The groups of one task and the selection that forms its default observation.
pub struct Panel {
    groups: Vec<SensorGroup>,
    sources: Vec<Source>,
    obs: Vec<usize>,
    obs_dim: usize,
}

impl Panel {
    pub fn build(sim: &Sim, opt: &PanelOptions) -> Panel {
        let m = sim.model();
        let name = |t: MjtObjBase, i: usize| {
            m.id_to_name(t, i)
                .map(str::to_string)
                .unwrap_or_else(|| format!("{i}"))
        };
        let mut groups: Vec<(String, String, Source)> = Vec::new();
        let (types, qadr, vadr) = (m.jnt_type(), m.jnt_qposadr(), m.jnt_dofadr());
        let vclip = |s: String| match opt.qvel_clip {
            Some(c) => format!("{s}, clipped to ±{c}"),
            None => s,
        };
        for j in 0..types.len() {
            let n = name(MjtObjBase::mjOBJ_JOINT, j);
            let (q, v) = (qadr[j] as usize, vadr[j] as usize);
            let qpos = |suffix: &str, adr: usize, len: usize| {
                let r = if len == 1 {
                    format!("data.qpos[{adr}]")
                } else {
                    format!("data.qpos[{adr}:{}]", adr + len)
                };
                (format!("qpos/{n}{suffix}"), r, Source::Qpos { adr, len })
            };
            let qvel = |suffix: &str, adr: usize, len: usize| {
                let r = if len == 1 {
                    format!("data.qvel[{adr}]")
                } else {
                    format!("data.qvel[{adr}:{}]", adr + len)
                };
                (
                    format!("qvel/{n}{suffix}"),
                    vclip(r),
                    Source::Qvel {
                        adr,
                        len,
                        clip: opt.qvel_clip,
                    },
                )
            };
            match types[j] {
                MjtJoint::mjJNT_FREE => {
                    for (i, s) in ["_x", "_y", "_z"].iter().enumerate() {
                        groups.push(qpos(s, q + i, 1));
                    }
                    groups.push(qpos("_quat", q + 3, 4));
                    for (i, s) in ["_vx", "_vy", "_vz", "_wx", "_wy", "_wz"]
                        .iter()
                        .enumerate()
                    {
                        groups.push(qvel(s, v + i, 1));
                    }
                }
                MjtJoint::mjJNT_BALL => {
                    groups.push(qpos("_quat", q, 4));
                    groups.push(qvel("_w", v, 3));
                }
                _ => {
                    groups.push(qpos("", q, 1));
                    groups.push(qvel("", v, 1));
                }
            }
        }
        // qpos groups first, then qvel groups (Gymnasium's concatenation order).
        groups.sort_by_key(|g| matches!(g.2, Source::Qvel { .. }));
        let nbody = m.ffi().nbody as usize;
        for b in 1..nbody {
            let n = name(MjtObjBase::mjOBJ_BODY, b);
            groups.push((
                format!("xpos/{n}"),
                format!("data.xpos[{b}]"),
                Source::Xpos { body: b },
            ));
            let root = m.body_rootid()[b] as usize;
            if root != b {
                let r = name(MjtObjBase::mjOBJ_BODY, root);
                groups.push((
                    format!("xrel/{n}"),
                    format!("data.xpos[{b}] − data.xpos[{root}] ({r})"),
                    Source::Xrel { body: b, root },
                ));
            }
            groups.push((
                format!("cvel/{n}"),
                format!("data.cvel[{b}] (rot, lin)"),
                Source::Cvel { body: b },
            ));
            let src = match opt.cfrc_clip {
                Some((lo, hi)) => format!("data.cfrc_ext[{b}], clipped to [{lo}, {hi}]"),
                None => format!("data.cfrc_ext[{b}]"),
            };
            groups.push((
                format!("cfrc_ext/{n}"),
                src,
                Source::CfrcExt {
                    body: b,
                    clip: opt.cfrc_clip,
                },
            ));
        }
        let geom_body = m.geom_bodyid();
        for (g, &body) in geom_body.iter().enumerate() {
            if body > 0 {
                let n = name(MjtObjBase::mjOBJ_GEOM, g);
                groups.push((
                    format!("contact/{n}"),
                    format!("1 if geom {g} is in data.contact, else 0"),
                    Source::Contact { geom: g },
                ));
            }
        }

        let dim = |s: &Source| match s {
            Source::Qpos { len, .. } | Source::Qvel { len, .. } => *len,
            Source::Xpos { .. } | Source::Xrel { .. } => 3,
            Source::Cvel { .. } | Source::CfrcExt { .. } => 6,
            Source::Contact { .. } => 1,
        };
        let mut obs = Vec::new();
        for (i, (_, _, s)) in groups.iter().enumerate() {
            let take = match s {
                Source::Qpos { adr, .. } => *adr >= opt.excluded_qpos,
                Source::Qvel { .. } => true,
                Source::CfrcExt { .. } => opt.cfrc_in_obs,
                _ => false,
            };
            if take {
                obs.push(i);
            }
        }
        let mut offsets = vec![None; groups.len()];
        let mut off = 0;
        for &i in &obs {
            offsets[i] = Some(off);
            off += dim(&groups[i].2);
        }
        let (mut out_groups, mut sources) = (Vec::new(), Vec::new());
        for (i, (n, src, s)) in groups.into_iter().enumerate() {
            out_groups.push(SensorGroup {
                name: n,
                dim: dim(&s),
                source: src,
                obs_offset: offsets[i],
            });
            sources.push(s);
        }
        Panel {
            groups: out_groups,
            sources,
            obs,
            obs_dim: off,
        }
    }

    pub fn groups(&self) -> &[SensorGroup] {
        &self.groups
    }
    /// Indices of the groups that form the default observation, in order.
    pub fn obs_groups(&self) -> &[usize] {
        &self.obs
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    /// Index of a group by name.
    pub fn index(&self, name: &str) -> Result<usize> {
        sensor_index(&self.groups, name)
    }

    fn read_one(&self, sim: &Sim, i: usize, out: &mut Vec<f64>) {
        match self.sources[i] {
            Source::Qpos { adr, len } => out.extend_from_slice(&sim.qpos()[adr..adr + len]),
            Source::Qvel { adr, len, clip } => {
                let v = &sim.qvel()[adr..adr + len];
                match clip {
                    Some(c) => out.extend(v.iter().map(|x| x.clamp(-c, c))),
                    None => out.extend_from_slice(v),
                }
            }
            Source::Xpos { body } => out.extend_from_slice(&sim.xpos()[body]),
            Source::Xrel { body, root } => {
                let (p, r) = (sim.xpos()[body], sim.xpos()[root]);
                out.extend((0..3).map(|i| p[i] - r[i]));
            }
            Source::Cvel { body } => out.extend_from_slice(&sim.cvel()[body]),
            Source::CfrcExt { body, clip } => {
                let f = &sim.cfrc_ext()[body];
                match clip {
                    Some((lo, hi)) => out.extend(f.iter().map(|x| x.clamp(lo, hi))),
                    None => out.extend_from_slice(f),
                }
            }
            Source::Contact { geom } => out.push(
                if sim.contact_geoms().any(|(a, b)| a == geom || b == geom) {
                    1.0
                } else {
                    0.0
                },
            ),
        }
    }

    /// Appends the task's default observation.
    pub fn read_obs(&self, sim: &Sim, out: &mut Vec<f64>) {
        for &i in &self.obs {
            self.read_one(sim, i, out);
        }
    }

    /// Appends the values of `groups`; an index outside the panel is a typed error.
    pub fn read(&self, sim: &Sim, groups: &[usize], out: &mut Vec<f64>) -> Result<()> {
        if let Some(&bad) = groups.iter().find(|&&i| i >= self.groups.len()) {
            return Err(EnvError::Invalid(format!(
                "sensor group index {bad} is out of range: the panel has {} groups",
                self.groups.len()
            )));
        }
        for &i in groups {
            self.read_one(sim, i, out);
        }
        Ok(())
    }
}
