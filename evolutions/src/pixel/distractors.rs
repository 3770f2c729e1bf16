//! Distractors — moving objects appear in the scene (paper Lapse, appendix B.2, Table 2, Atari
//! row: "add moving objects", the second evolution).
//!
//! `count` filled squares of side `size` pixels move over the frame. Object `k` has an intensity
//! `v_k ~ U{128, …, 255}` (drawn once, at construction, written to every channel), and a top-left
//! position `p_k ∈ [0, W − size] × [0, H − size]` and velocity `u_k = speed · (cos φ_k, sin φ_k)`,
//! `φ_k ~ U[0, 2π)`, drawn at every episode start ([`Evolution::reset`]). Each step moves every
//! object, `p_k ← fold(p_k + u_k)`, where `fold` reflects the position off the frame edges (and
//! flips the velocity component that hit an edge), then
//!
//! s_{n+1}(y, x, c) = v_k if (y, x) lies in the square of the last object k covering it, else s_n(y, x, c),
//!
//! with the square's top-left corner at `round(p_k)`. Objects are always entirely inside the frame.
use super::{image_layout, with_history};
use crate::error::{EvoError, Result};
use crate::evolution::{Context, Evolution, image};
use crate::layout::Layout;
use rand::Rng;
use rand::rngs::StdRng;
use serl_envs::{Image, Obs};

/// One moving square: top-left corner (x, y) in pixels, velocity (vx, vy) in pixels per step.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Object {
    x: f64,
    y: f64,
    vx: f64,
    vy: f64,
    intensity: u8,
}

/// Moving filled squares drawn over the frame.
pub struct Distractors {
    input: Layout,
    output: Layout,
    objects: Vec<Object>,
    size: usize,
    speed: f64,
    height: usize,
    width: usize,
    channels: usize,
}

/// Moves `p` by `v` inside `[0, max]`, reflecting off both ends; returns the new position and velocity.
fn fold(p: f64, v: f64, max: f64) -> (f64, f64) {
    if max <= 0.0 {
        return (0.0, v);
    }
    let q = p + v;
    // The unfolded coordinate crosses an edge every `max` pixels; each crossing flips the direction.
    let k = (q / max).floor();
    let m = q - k * max;
    let (pos, vel) = if k.rem_euclid(2.0) == 0.0 {
        (m, v)
    } else {
        (max - m, -v)
    };
    (pos.clamp(0.0, max), vel)
}

impl Distractors {
    const KIND: &'static str = "distractors";

    /// `count` squares of side `size` moving at `speed` pixels per step; intensities are drawn
    /// here, positions and velocities here and at every [`Evolution::reset`].
    pub fn new(
        input: &Layout,
        count: usize,
        size: usize,
        speed: f64,
        rng: &mut StdRng,
    ) -> Result<Self> {
        let l = image_layout(Self::KIND, input)?;
        let invalid = |message: String| EvoError::Invalid {
            op: Self::KIND,
            message,
        };
        if count == 0 {
            return Err(invalid("add at least one object".into()));
        }
        if size == 0 || size > l.height.min(l.width) {
            return Err(invalid(format!(
                "object size {size} must be between 1 and {} (the {}x{} frame's smaller side)",
                l.height.min(l.width),
                l.height,
                l.width
            )));
        }
        if !speed.is_finite() || speed < 0.0 {
            return Err(invalid(format!(
                "speed must be finite and non-negative, got {speed}"
            )));
        }
        let objects = (0..count)
            .map(|_| Object {
                x: 0.0,
                y: 0.0,
                vx: 0.0,
                vy: 0.0,
                intensity: rng.random_range(128..=255),
            })
            .collect();
        let line = format!("distractors: {count} moving {size}x{size} squares at {speed} px/step");
        let mut op = Self {
            input: input.clone(),
            output: with_history(l, line),
            objects,
            size,
            speed,
            height: l.height,
            width: l.width,
            channels: l.channels,
        };
        op.reset(rng);
        Ok(op)
    }

    /// Top-left corners (x, y), in pixels, where the objects were drawn by the last `apply` (before
    /// the first `apply` after a reset: where they start).
    pub fn positions(&self) -> Vec<(usize, usize)> {
        self.objects.iter().map(|o| self.corner(o)).collect()
    }

    /// Side of each square, in pixels.
    pub fn size(&self) -> usize {
        self.size
    }

    fn corner(&self, o: &Object) -> (usize, usize) {
        let (mx, my) = (self.width - self.size, self.height - self.size);
        (
            (o.x.round().max(0.0) as usize).min(mx),
            (o.y.round().max(0.0) as usize).min(my),
        )
    }
}

impl Evolution for Distractors {
    fn kind(&self) -> &'static str {
        Self::KIND
    }
    fn describe(&self) -> String {
        let v: Vec<String> = self
            .objects
            .iter()
            .map(|o| o.intensity.to_string())
            .collect();
        format!(
            "add {} moving {}x{} squares at {} px/step, intensities [{}]",
            self.objects.len(),
            self.size,
            self.size,
            self.speed,
            v.join(", ")
        )
    }
    fn input(&self) -> &Layout {
        &self.input
    }
    fn output(&self) -> &Layout {
        &self.output
    }
    fn apply(&mut self, x: &Obs, _ctx: Context<'_>, _rng: &mut StdRng) -> Result<Obs> {
        let img = image(Self::KIND, x, &self.input)?;
        let (mx, my) = (
            (self.width - self.size) as f64,
            (self.height - self.size) as f64,
        );
        for o in &mut self.objects {
            (o.x, o.vx) = fold(o.x, o.vx, mx);
            (o.y, o.vy) = fold(o.y, o.vy, my);
        }
        let mut data = img.data.clone();
        let (c, s) = (self.channels, self.size);
        for o in &self.objects {
            let (x0, y0) = self.corner(o);
            for y in y0..y0 + s {
                let a = (y * self.width + x0) * c;
                data[a..a + s * c].fill(o.intensity);
            }
        }
        Ok(Obs::Image(Image { data, ..*img }))
    }
    fn reset(&mut self, rng: &mut StdRng) {
        let (mx, my) = (
            (self.width - self.size) as f64,
            (self.height - self.size) as f64,
        );
        for o in &mut self.objects {
            o.x = rng.random::<f64>() * mx;
            o.y = rng.random::<f64>() * my;
            let phi = rng.random::<f64>() * std::f64::consts::TAU;
            o.vx = self.speed * phi.cos();
            o.vy = self.speed * phi.sin();
        }
    }
}
