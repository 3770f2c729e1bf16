//! PixelLinearMap — the sensor's response changes and gets noisy (paper Lapse, appendix B.2,
//! Table 2, Atari row: "linear mapping with noise", the fifth evolution).
//!
//! Gains g and biases b are drawn once, at construction, g ~ U[gain.0, gain.1] and
//! b ~ U[bias.0, bias.1], either one pair per pixel-and-channel ([`MapMode::PerPixel`]) or one pair
//! per patch of the layout's grid, shared by its pixels and channels ([`MapMode::PerPatch`]). Each
//! step
//!
//! s_{n+1}(i) = clamp(round(g_i · s_n(i) + b_i + ε_i), 0, 255),  ε_i ~ N(0, noise_std²),
//!
//! with fresh noise drawn from the step's generator for every value (none when noise_std = 0, and
//! then the map is deterministic). The gain range may not contain 0, so that without noise and
//! clipping the map is inverted by x = (y − b) / g ([`PixelLinearMap::invert_noiseless`]).
use super::{image_layout, patch_rect, with_history};
use crate::error::{EvoError, Result};
use crate::evolution::{Context, Evolution, image};
use crate::layout::Layout;
use rand::Rng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use serl_envs::{Image, Obs};

/// How many gain/bias pairs are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapMode {
    /// One pair per pixel and channel.
    PerPixel,
    /// One pair per patch of the layout's grid.
    PerPatch,
}

/// y = clamp(round(g·x + b + ε), 0, 255), elementwise.
pub struct PixelLinearMap {
    input: Layout,
    output: Layout,
    mode: MapMode,
    /// Gain and bias of every value of the frame (expanded from the patches in `PerPatch` mode).
    gain: Vec<f64>,
    bias: Vec<f64>,
    /// Number of drawn pairs (values, or patches).
    pairs: usize,
    gain_range: (f64, f64),
    bias_range: (f64, f64),
    noise_std: f64,
}

fn check_range(op: &'static str, what: &str, r: (f64, f64)) -> Result<()> {
    if !r.0.is_finite() || !r.1.is_finite() || r.0 > r.1 {
        return Err(EvoError::Invalid {
            op,
            message: format!(
                "the {what} range must be finite with low <= high, got ({}, {})",
                r.0, r.1
            ),
        });
    }
    Ok(())
}

fn uniform(rng: &mut StdRng, r: (f64, f64)) -> f64 {
    let u = rng.random::<f64>();
    r.0 * (1.0 - u) + r.1 * u
}

fn stats(v: &[f64]) -> (f64, f64, f64) {
    let (mut lo, mut hi, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    for &x in v {
        lo = lo.min(x);
        hi = hi.max(x);
        sum += x;
    }
    (lo, sum / v.len().max(1) as f64, hi)
}

impl PixelLinearMap {
    const KIND: &'static str = "pixel-linear-map";

    /// Draws the gains and biases from `rng`; `noise_std` is the per-step noise's standard deviation.
    pub fn new(
        input: &Layout,
        mode: MapMode,
        gain: (f64, f64),
        bias: (f64, f64),
        noise_std: f64,
        rng: &mut StdRng,
    ) -> Result<Self> {
        let l = image_layout(Self::KIND, input)?;
        check_range(Self::KIND, "gain", gain)?;
        check_range(Self::KIND, "bias", bias)?;
        if gain.0 <= 0.0 && gain.1 >= 0.0 {
            return Err(EvoError::Invalid {
                op: Self::KIND,
                message: format!(
                    "the gain range ({}, {}) contains 0: a zero gain erases the pixel and the map is not invertible",
                    gain.0, gain.1
                ),
            });
        }
        if !noise_std.is_finite() || noise_std < 0.0 {
            return Err(EvoError::Invalid {
                op: Self::KIND,
                message: format!("noise_std must be finite and non-negative, got {noise_std}"),
            });
        }
        let n = l.len();
        let (g, b, pairs) = match mode {
            MapMode::PerPixel => {
                let mut g = Vec::with_capacity(n);
                let mut b = Vec::with_capacity(n);
                for _ in 0..n {
                    g.push(uniform(rng, gain));
                    b.push(uniform(rng, bias));
                }
                (g, b, n)
            }
            MapMode::PerPatch => {
                let (mut g, mut b) = (vec![0.0; n], vec![0.0; n]);
                let c = l.channels;
                let patches = l.hidden.len();
                for p in 0..patches {
                    let (gp, bp) = (uniform(rng, gain), uniform(rng, bias));
                    let (y0, y1, x0, x1) = patch_rect(l, p);
                    for y in y0..y1 {
                        let (s, e) = ((y * l.width + x0) * c, (y * l.width + x1) * c);
                        g[s..e].fill(gp);
                        b[s..e].fill(bp);
                    }
                }
                (g, b, patches)
            }
        };
        let line = format!(
            "pixel-linear-map: {} y = g·x + b + N(0, {noise_std}²), g ~ U({}, {}), b ~ U({}, {})",
            match mode {
                MapMode::PerPixel => "per pixel",
                MapMode::PerPatch => "per patch",
            },
            gain.0,
            gain.1,
            bias.0,
            bias.1
        );
        Ok(Self {
            input: input.clone(),
            output: with_history(l, line),
            mode,
            gain: g,
            bias: b,
            pairs,
            gain_range: gain,
            bias_range: bias,
            noise_std,
        })
    }

    /// x ≈ (y − b) / g for every value of `y` (values past the frame's length are ignored). Exact up
    /// to the rounding (±0.5 / |g|) when no noise was added and no value was clipped.
    pub fn invert_noiseless(&self, y: &[u8]) -> Vec<f64> {
        y.iter()
            .zip(self.gain.iter().zip(&self.bias))
            .map(|(&y, (&g, &b))| (f64::from(y) - b) / g)
            .collect()
    }

    /// The gain and bias applied to every value of the frame.
    pub fn gains_biases(&self) -> (&[f64], &[f64]) {
        (&self.gain, &self.bias)
    }
}

impl Evolution for PixelLinearMap {
    fn kind(&self) -> &'static str {
        Self::KIND
    }
    fn describe(&self) -> String {
        let (g0, gm, g1) = stats(&self.gain);
        let (b0, bm, b1) = stats(&self.bias);
        format!(
            "y = g·x + b + N(0, {}²), {} {} pairs: g in [{g0:.3}, {g1:.3}] (mean {gm:.3}) from U({}, {}), b in [{b0:.2}, {b1:.2}] (mean {bm:.2}) from U({}, {})",
            self.noise_std,
            self.pairs,
            match self.mode {
                MapMode::PerPixel => "per-pixel",
                MapMode::PerPatch => "per-patch",
            },
            self.gain_range.0,
            self.gain_range.1,
            self.bias_range.0,
            self.bias_range.1
        )
    }
    fn input(&self) -> &Layout {
        &self.input
    }
    fn output(&self) -> &Layout {
        &self.output
    }
    fn apply(&mut self, x: &Obs, _ctx: Context<'_>, rng: &mut StdRng) -> Result<Obs> {
        let img = image(Self::KIND, x, &self.input)?;
        // round(v) clamped to [0, 255]; `+ 0.5` and truncation instead of `f64::round`, which is a
        // library call on baseline x86-64 (a NaN would give 0).
        let map = |v: f64| (v.clamp(0.0, 255.0) + 0.5) as u8;
        let values = img.data.iter().zip(self.gain.iter().zip(&self.bias));
        let data: Vec<u8> = if self.noise_std == 0.0 {
            values
                .map(|(&x, (&g, &b))| map(g * f64::from(x) + b))
                .collect()
        } else {
            let s = self.noise_std;
            values
                .map(|(&x, (&g, &b))| {
                    let e: f64 = StandardNormal.sample(rng);
                    map(g * f64::from(x) + b + s * e)
                })
                .collect()
        };
        Ok(Obs::Image(Image { data, ..*img }))
    }
}
