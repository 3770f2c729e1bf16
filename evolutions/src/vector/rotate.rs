//! Rotate — the view (or a sensor's mounting) turns by an angle (paper Table 2, f_1: rotate
//! (30 ± 5)°, f_3: rotate −(30 ± 5)° for MuJoCo).
//!
//! For each chosen plane (i, j) of the observation,
//!   s'_i = cos θ · s_i − sin θ · s_j,   s'_j = sin θ · s_i + cos θ · s_j,
//! with θ = sign · (angle + U(−jitter, +jitter)) drawn once per stage. Norm-preserving and
//! invertible (rotate by −θ). Planes:
//! - `physical` (default): pairs of velocity/position sensors that span a physical plane —
//!   1-dim segments `…_x`/`…_y`, `…_vx`/`…_vy`, `…_wx`/`…_wy` (3-D robots, e.g. Ant's
//!   `qvel/root_vx`, `qvel/root_vy`) or, when a task has no such pair, `…x`/`…z` (planar robots'
//!   slide joints, e.g. `qvel/rootx`, `qvel/rootz`; their `rooty` is the pitch hinge); and inside
//!   multi-dim body segments (`xpos/*`, `cvel/*`, `cfrc_ext/*`) the same plane of each 3-vector.
//!   On the default observations this gives the planes the authors' public code rotates
//!   (Hopper dims 5–6, HalfCheetah/Walker2d 8–9, Ant 13–14 and 16–17).
//! - `consecutive`: every consecutive pair (0,1), (2,3), … (an odd last value stays);
//! - explicit value indices.
use super::vector_only;
use crate::error::{EvoError, Result};
use crate::evolution::{Context, Evolution, vector};
use crate::layout::Layout;
use rand::Rng;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use serl_envs::Obs;

/// Which planes to rotate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PairMode {
    Physical,
    Consecutive,
    Explicit(Vec<[usize; 2]>),
}

pub struct Rotate {
    input: Layout,
    output: Layout,
    pairs: Vec<[usize; 2]>,
    theta: f64,
    cos: f64,
    sin: f64,
}

fn stem_pairs(input: &Layout, a: &str, b: &str) -> Vec<[usize; 2]> {
    let segs = input.segments();
    let offs = input.offsets();
    let mut out = Vec::new();
    for (i, s) in segs.iter().enumerate() {
        if s.dim != 1 {
            continue;
        }
        if let Some(stem) = s.name.strip_suffix(a) {
            let partner = format!("{stem}{b}");
            if let Some(j) = segs.iter().position(|t| t.dim == 1 && t.name == partner) {
                out.push([offs[i], offs[j]]);
            }
        }
    }
    out
}

/// The `physical` planes of a layout (see the module docs).
pub fn physical_pairs(input: &Layout) -> Vec<[usize; 2]> {
    // 3-D robots name their free-joint coordinates `…_x`/`…_y`, `…_vx`/`…_vy`, `…_wx`/`…_wy`;
    // planar ones have slide joints `…x`/`…z` (their `…y` is the pitch hinge, not a coordinate).
    let mut pairs: Vec<[usize; 2]> = [("_vx", "_vy"), ("_wx", "_wy"), ("_x", "_y")]
        .iter()
        .flat_map(|(a, b)| stem_pairs(input, a, b))
        .collect();
    let three_d = !pairs.is_empty();
    if !three_d {
        pairs = stem_pairs(input, "x", "z");
    }
    let plane = if three_d { [0, 1] } else { [0, 2] };
    for (s, off) in input.segments().iter().zip(input.offsets()) {
        let kind = s.name.split('/').next().unwrap_or("");
        match (kind, s.dim) {
            ("xpos" | "xrel", 3) => pairs.push([off + plane[0], off + plane[1]]),
            ("cvel" | "cfrc_ext", 6) => {
                pairs.push([off + plane[0], off + plane[1]]);
                pairs.push([off + 3 + plane[0], off + 3 + plane[1]]);
            }
            _ => {}
        }
    }
    pairs
}

impl Rotate {
    const KIND: &'static str = "rotate";

    /// θ = sign · (angle_deg + U(−jitter_deg, jitter_deg)), drawn from `rng` now.
    pub fn new(
        input: &Layout,
        angle_deg: f64,
        jitter_deg: f64,
        sign: f64,
        pairs: &PairMode,
        rng: &mut StdRng,
    ) -> Result<Self> {
        if !(angle_deg.is_finite() && jitter_deg.is_finite() && jitter_deg >= 0.0)
            || (sign != 1.0 && sign != -1.0)
        {
            return Err(EvoError::Invalid {
                op: Self::KIND,
                message: "angle and jitter must be finite (jitter ≥ 0) and sign ±1".into(),
            });
        }
        let jitter = if jitter_deg > 0.0 {
            rng.random_range(-jitter_deg..=jitter_deg)
        } else {
            0.0
        };
        Self::with_angle(input, sign * (angle_deg + jitter), pairs)
    }

    /// A rotation by exactly `theta_deg`.
    pub fn with_angle(input: &Layout, theta_deg: f64, pairs: &PairMode) -> Result<Self> {
        vector_only(Self::KIND, input)?;
        let d = input.dim();
        let pairs = match pairs {
            PairMode::Physical => physical_pairs(input),
            PairMode::Consecutive => (0..d / 2).map(|k| [2 * k, 2 * k + 1]).collect(),
            PairMode::Explicit(p) => p.clone(),
        };
        if pairs.is_empty() {
            return Err(EvoError::Invalid {
                op: Self::KIND,
                message: "this layout has no physically paired planes (…x/…y or …x/…z sensors); use pairs = \"consecutive\" or explicit pairs".into(),
            });
        }
        let mut used = vec![false; d];
        for &[i, j] in &pairs {
            if i >= d || j >= d || i == j || used[i] || used[j] {
                return Err(EvoError::Invalid {
                    op: Self::KIND,
                    message: format!(
                        "plane ({i}, {j}) is out of range, degenerate or overlaps another ({d} values)"
                    ),
                });
            }
            used[i] = true;
            used[j] = true;
        }
        let mut segs = input.segments().to_vec();
        let offs = input.offsets();
        let seg_of = |k: usize| offs.iter().rposition(|&o| o <= k).unwrap_or(0);
        for &[i, j] in &pairs {
            for k in [i, j] {
                let s = seg_of(k);
                let note = format!(" ∘ rotate({theta_deg:+.2}°)");
                if !segs[s].origin.ends_with(&note) {
                    segs[s].origin.push_str(&note);
                }
            }
        }
        let theta = theta_deg.to_radians();
        Ok(Self {
            input: input.clone(),
            output: Layout::Vector(segs),
            pairs,
            theta,
            cos: theta.cos(),
            sin: theta.sin(),
        })
    }
    pub fn angle_deg(&self) -> f64 {
        self.theta.to_degrees()
    }
    pub fn pairs(&self) -> &[[usize; 2]] {
        &self.pairs
    }
    /// The inverse map: the same planes rotated by −θ.
    pub fn inverse(&self) -> Rotate {
        Rotate::with_angle(
            &self.output,
            -self.angle_deg(),
            &PairMode::Explicit(self.pairs.clone()),
        )
        .expect("the inverse of a valid rotation is valid")
    }
}

impl Evolution for Rotate {
    fn kind(&self) -> &'static str {
        Self::KIND
    }
    fn describe(&self) -> String {
        let planes: Vec<String> = self
            .pairs
            .iter()
            .map(|[i, j]| format!("({i},{j})"))
            .collect();
        format!(
            "rotate by {:+.2}° in planes {}",
            self.angle_deg(),
            planes.join(" ")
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
        let mut out = v.to_vec();
        for &[i, j] in &self.pairs {
            let (a, b) = (v[i], v[j]);
            out[i] = self.cos * a - self.sin * b;
            out[j] = self.sin * a + self.cos * b;
        }
        Ok(Obs::Vector(out))
    }
}
