//! AddSensors — a new sensor is deployed (paper Table 2, f_2 for MuJoCo; Figure 4: "a new sensor
//! is added to the forward shin").
//!
//! s_{n+1} = [s_n, z], where z are sensor-panel groups not observed in S_n, read from the true
//! simulator state at every step — so they carry real information an adaptive policy can use.
use super::{names, unknown, vector_only};
use crate::error::{EvoError, Result};
use crate::evolution::{Context, Evolution, vector};
use crate::layout::{Layout, Segment};
use rand::rngs::StdRng;
use serl_envs::{Obs, SensorGroup};

pub struct AddSensors {
    input: Layout,
    output: Layout,
    /// Panel indices of the added groups.
    groups: Vec<usize>,
    added: Vec<String>,
}

impl AddSensors {
    const KIND: &'static str = "add-sensors";

    /// `panel` is the task's sensor panel (`Env::sensor_panel`).
    pub fn new(input: &Layout, panel: &[SensorGroup], sensors: &[String]) -> Result<Self> {
        vector_only(Self::KIND, input)?;
        if sensors.is_empty() {
            return Err(EvoError::Invalid {
                op: Self::KIND,
                message: "name at least one sensor to add".into(),
            });
        }
        let mut segs = input.segments().to_vec();
        let mut groups = Vec::new();
        for s in sensors {
            let Some(i) = panel.iter().position(|g| &g.name == s) else {
                return Err(unknown(
                    Self::KIND,
                    s,
                    panel.iter().map(|g| g.name.clone()).collect(),
                    "the task's sensor panel has",
                ));
            };
            if input.find(s).is_some() || groups.contains(&i) {
                return Err(EvoError::Invalid {
                    op: Self::KIND,
                    message: format!(
                        "sensor `{s}` is already observed at this stage: {}",
                        names(input).join(", ")
                    ),
                });
            }
            groups.push(i);
            segs.push(Segment {
                name: s.clone(),
                dim: panel[i].dim,
                origin: format!("new sensor: {}", panel[i].source),
            });
        }
        Ok(Self {
            input: input.clone(),
            output: Layout::Vector(segs),
            groups,
            added: sensors.to_vec(),
        })
    }
}

impl Evolution for AddSensors {
    fn kind(&self) -> &'static str {
        Self::KIND
    }
    fn describe(&self) -> String {
        format!(
            "add sensors {} ({} → {} values)",
            self.added.join(", "),
            self.input.dim(),
            self.output.dim()
        )
    }
    fn input(&self) -> &Layout {
        &self.input
    }
    fn output(&self) -> &Layout {
        &self.output
    }
    fn apply(&mut self, x: &Obs, ctx: Context<'_>, _rng: &mut StdRng) -> Result<Obs> {
        let v = vector(Self::KIND, x, &self.input)?;
        let mut out = Vec::with_capacity(self.output.dim());
        out.extend_from_slice(v);
        ctx.env.read_sensors(&self.groups, &mut out)?;
        Ok(Obs::Vector(out))
    }
}
