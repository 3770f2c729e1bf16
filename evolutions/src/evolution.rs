//! The `Evolution` trait: one operator f_n : S_n → Δ(S_{n+1}) (paper §2, Definition 2.1).
use crate::error::{EvoError, Result};
use crate::layout::Layout;
use rand::rngs::StdRng;
use serl_envs::{Env, Obs};

/// What an operator may read besides its input: the simulator underneath (for sensors that are
/// added, read from the true state) and the stage-0 observation of the same step (for pixel
/// patches that are revealed).
#[derive(Clone, Copy)]
pub struct Context<'a> {
    pub env: &'a dyn Env,
    pub raw: &'a Obs,
}

/// One state-evolution operator. It is built for a given input layout (its parameters — angles,
/// matrices, which patches — are drawn once, from a seeded generator, when it is built) and maps
/// observations of that layout to observations of its output layout.
pub trait Evolution: Send {
    /// Operator kind, e.g. `remove-sensors`.
    fn kind(&self) -> &'static str;
    /// One line with the drawn parameters (angle, condition number, which sensors...).
    fn describe(&self) -> String;
    fn input(&self) -> &Layout;
    fn output(&self) -> &Layout;
    /// Maps `x` (in the input layout) to the output layout; `rng` draws per-step noise.
    fn apply(&mut self, x: &Obs, ctx: Context<'_>, rng: &mut StdRng) -> Result<Obs>;
    /// Called at every episode start (operators with per-episode state, e.g. moving distractors).
    fn reset(&mut self, rng: &mut StdRng) {
        let _ = rng;
    }
}

/// The vector inside `x`, checked against `layout`.
pub fn vector<'a>(op: &'static str, x: &'a Obs, layout: &Layout) -> Result<&'a [f64]> {
    match x {
        Obs::Vector(v) if v.len() == layout.dim() => Ok(v),
        Obs::Vector(v) => Err(EvoError::InputDim {
            op,
            expected: layout.dim(),
            got: v.len(),
        }),
        Obs::Image(_) => Err(EvoError::ObsKind {
            op,
            expected: "vector",
            got: "image",
        }),
    }
}

/// The image inside `x`, checked against `layout`.
pub fn image<'a>(op: &'static str, x: &'a Obs, layout: &Layout) -> Result<&'a serl_envs::Image> {
    match (x, layout) {
        (Obs::Image(img), Layout::Image(l)) => {
            if img.height != l.height
                || img.width != l.width
                || img.channels != l.channels
                || img.data.len() != l.len()
            {
                return Err(EvoError::InputDim {
                    op,
                    expected: l.len(),
                    got: img.data.len(),
                });
            }
            Ok(img)
        }
        (Obs::Image(_), Layout::Vector(_)) => Err(EvoError::ObsKind {
            op,
            expected: "vector",
            got: "image",
        }),
        (Obs::Vector(_), _) => Err(EvoError::ObsKind {
            op,
            expected: "image",
            got: "vector",
        }),
    }
}
