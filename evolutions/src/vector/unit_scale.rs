//! UnitScale — sensors report in new units (a unit change; paper §4.1 "replacement of physical units").
//!
//! s_{n+1}\[k\] = c_g · s_n\[k\] for every value k of a segment g with a factor c_g (1 elsewhere).
//! Invertible for non-zero factors. With a fixed rotation it is the authors' public code's
//! "physics" evolution (see [`super::OfficialPhysics`]).
use super::{names, unknown, vector_only};
use crate::error::{EvoError, Result};
use crate::evolution::{Context, Evolution, vector};
use crate::layout::Layout;
use rand::rngs::StdRng;
use serl_envs::Obs;

pub struct UnitScale {
    input: Layout,
    output: Layout,
    /// Per value of the input.
    factors: Vec<f64>,
    summary: String,
}

impl UnitScale {
    const KIND: &'static str = "unit-scale";

    /// `scales`: (segment name, factor) pairs; a name ending in `*` matches every segment with that
    /// prefix (`qvel/*`), and `*` alone matches all.
    pub fn new(input: &Layout, scales: &[(String, f64)]) -> Result<Self> {
        vector_only(Self::KIND, input)?;
        if scales.is_empty() {
            return Err(EvoError::Invalid {
                op: Self::KIND,
                message: "give at least one (sensor, factor) pair".into(),
            });
        }
        let mut per_seg = vec![1.0; input.segments().len()];
        for (pat, f) in scales {
            if !f.is_finite() || *f == 0.0 {
                return Err(EvoError::Invalid {
                    op: Self::KIND,
                    message: format!("factor {f} for `{pat}` must be finite and non-zero"),
                });
            }
            let matches: Vec<usize> = input
                .segments()
                .iter()
                .enumerate()
                .filter(|(_, s)| match pat.strip_suffix('*') {
                    Some(prefix) => s.name.starts_with(prefix),
                    None => &s.name == pat,
                })
                .map(|(i, _)| i)
                .collect();
            if matches.is_empty() {
                return Err(unknown(
                    Self::KIND,
                    pat,
                    names(input),
                    "this stage observes",
                ));
            }
            for i in matches {
                per_seg[i] *= f;
            }
        }
        let mut factors = Vec::with_capacity(input.dim());
        let mut segs = input.segments().to_vec();
        for (s, f) in segs.iter_mut().zip(&per_seg) {
            factors.extend(std::iter::repeat_n(*f, s.dim));
            if *f != 1.0 {
                s.origin = format!("{} ∘ ×{f}", s.origin);
            }
        }
        let summary = scales
            .iter()
            .map(|(p, f)| format!("{p} ×{f}"))
            .collect::<Vec<_>>()
            .join(", ");
        Ok(Self {
            input: input.clone(),
            output: Layout::Vector(segs),
            factors,
            summary,
        })
    }
    /// The per-value factors.
    pub fn factors(&self) -> &[f64] {
        &self.factors
    }
}

impl Evolution for UnitScale {
    fn kind(&self) -> &'static str {
        Self::KIND
    }
    fn describe(&self) -> String {
        format!("unit change: {}", self.summary)
    }
    fn input(&self) -> &Layout {
        &self.input
    }
    fn output(&self) -> &Layout {
        &self.output
    }
    fn apply(&mut self, x: &Obs, _ctx: Context<'_>, _rng: &mut StdRng) -> Result<Obs> {
        let v = vector(Self::KIND, x, &self.input)?;
        Ok(Obs::Vector(
            v.iter().zip(&self.factors).map(|(a, f)| a * f).collect(),
        ))
    }
}
