//! OfficialPhysics — the only MuJoCo evolution of the authors' public code ("physics"): at stage k
//! (1..=5) every value of the *raw* (stage-0) observation is multiplied by c_k ∈ {3.281, 6.281,
//! 9.281, 12.281, 15.281} (unit changes) and one fixed plane is rotated by θ_k ∈ {0°, 30°, 30°,
//! 60°, 60°}: Hopper values (5, 6), HalfCheetah and Walker2d (8, 9), Ant (13, 14) and (16, 17).
//!
//! Unlike the paper's schedule, these stages are computed from the raw state, not composed
//! (s_k = c_k R(θ_k) s_0 whatever S_{k−1} was); no value is removed or added. This operator
//! therefore reads `Context::raw` and ignores its input beyond checking its size.
use crate::error::{EvoError, Result};
use crate::evolution::{Context, Evolution, vector};
use crate::layout::Layout;
use rand::rngs::StdRng;
use serl_envs::Obs;

pub const SCALES: [f64; 5] = [3.281, 6.281, 9.281, 12.281, 15.281];
pub const ANGLES_DEG: [f64; 5] = [0.0, 30.0, 30.0, 60.0, 60.0];

/// The planes the public code rotates, by task id.
pub fn planes(task: &str) -> Option<&'static [[usize; 2]]> {
    match task {
        "Hopper-v5" => Some(&[[5, 6]]),
        "HalfCheetah-v5" | "Walker2d-v5" => Some(&[[8, 9]]),
        "Ant-v5" => Some(&[[13, 14], [16, 17]]),
        _ => None,
    }
}

pub struct OfficialPhysics {
    input: Layout,
    raw: Layout,
    output: Layout,
    stage: usize,
    scale: f64,
    cos: f64,
    sin: f64,
    planes: Vec<[usize; 2]>,
}

impl OfficialPhysics {
    const KIND: &'static str = "official-physics";

    /// `raw` is the stage-0 layout, `input` the layout of the stage before, `stage` in 1..=5.
    pub fn new(input: &Layout, raw: &Layout, task: &str, stage: usize) -> Result<Self> {
        if !(1..=5).contains(&stage) {
            return Err(EvoError::Invalid {
                op: Self::KIND,
                message: format!("stage {stage}: the public code defines stages 1..=5"),
            });
        }
        let planes = planes(task).ok_or_else(|| EvoError::Invalid {
            op: Self::KIND,
            message: format!("the public code defines this evolution for Hopper-v5, HalfCheetah-v5, Walker2d-v5 and Ant-v5, not {task}"),
        })?;
        let (scale, theta) = (SCALES[stage - 1], ANGLES_DEG[stage - 1].to_radians());
        let mut segs = raw.segments().to_vec();
        for s in &mut segs {
            s.origin = format!("{} ∘ ×{scale} (public code, stage {stage})", s.origin);
        }
        Ok(Self {
            input: input.clone(),
            raw: raw.clone(),
            output: Layout::Vector(segs),
            stage,
            scale,
            cos: theta.cos(),
            sin: theta.sin(),
            planes: planes.to_vec(),
        })
    }
}

impl Evolution for OfficialPhysics {
    fn kind(&self) -> &'static str {
        Self::KIND
    }
    fn describe(&self) -> String {
        format!(
            "public code's physics stage {}: raw observation ×{}, planes {:?} rotated {}°",
            self.stage,
            self.scale,
            self.planes,
            ANGLES_DEG[self.stage - 1]
        )
    }
    fn input(&self) -> &Layout {
        &self.input
    }
    fn output(&self) -> &Layout {
        &self.output
    }
    fn apply(&mut self, x: &Obs, ctx: Context<'_>, _rng: &mut StdRng) -> Result<Obs> {
        vector(Self::KIND, x, &self.input)?;
        let raw = vector(Self::KIND, ctx.raw, &self.raw)?;
        let mut out: Vec<f64> = raw.iter().map(|v| v * self.scale).collect();
        for &[i, j] in &self.planes {
            let (a, b) = (out[i], out[j]);
            out[i] = self.cos * a - self.sin * b;
            out[j] = self.sin * a + self.cos * b;
        }
        Ok(Obs::Vector(out))
    }
}
