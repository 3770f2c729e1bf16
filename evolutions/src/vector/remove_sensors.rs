//! RemoveSensors — a sensor wears out or goes into maintenance (paper Table 2, f_0 for MuJoCo).
//!
//! s_{n+1} = s_n restricted to the segments not named: a deterministic projection that drops
//! whole named groups. It has no inverse; Lapse's reconstruction g_n learns to fill them in (Eq. 1–3).
use super::{names, unknown, vector_only};
use crate::error::{EvoError, Result};
use crate::evolution::{Context, Evolution, vector};
use crate::layout::{Layout, Segment};
use rand::rngs::StdRng;
use serl_envs::Obs;

pub struct RemoveSensors {
    input: Layout,
    output: Layout,
    /// (offset, dim) of each kept segment in the input.
    keep: Vec<(usize, usize)>,
    removed: Vec<String>,
}

impl RemoveSensors {
    const KIND: &'static str = "remove-sensors";

    pub fn new(input: &Layout, sensors: &[String]) -> Result<Self> {
        vector_only(Self::KIND, input)?;
        if sensors.is_empty() {
            return Err(EvoError::Invalid {
                op: Self::KIND,
                message: "name at least one sensor to remove".into(),
            });
        }
        for s in sensors {
            if input.find(s).is_none() {
                return Err(unknown(Self::KIND, s, names(input), "this stage observes"));
            }
        }
        let offsets = input.offsets();
        let mut keep = Vec::new();
        let mut out: Vec<Segment> = Vec::new();
        for (seg, off) in input.segments().iter().zip(offsets) {
            if !sensors.contains(&seg.name) {
                keep.push((off, seg.dim));
                out.push(seg.clone());
            }
        }
        if out.is_empty() {
            return Err(EvoError::Invalid {
                op: Self::KIND,
                message: "removing every sensor leaves nothing to observe".into(),
            });
        }
        Ok(Self {
            input: input.clone(),
            output: Layout::Vector(out),
            keep,
            removed: sensors.to_vec(),
        })
    }
}

impl Evolution for RemoveSensors {
    fn kind(&self) -> &'static str {
        Self::KIND
    }
    fn describe(&self) -> String {
        format!(
            "remove sensors {} ({} → {} values)",
            self.removed.join(", "),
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
    fn apply(&mut self, x: &Obs, _ctx: Context<'_>, _rng: &mut StdRng) -> Result<Obs> {
        let v = vector(Self::KIND, x, &self.input)?;
        let mut out = Vec::with_capacity(self.output.dim());
        for &(off, dim) in &self.keep {
            out.extend_from_slice(&v[off..off + dim]);
        }
        Ok(Obs::Vector(out))
    }
}
