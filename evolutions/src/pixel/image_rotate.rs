//! ImageRotate — the camera is turned (paper Lapse, appendix B.2, Table 2, Atari row: "rotate
//! (30±5)°", the third evolution).
//!
//! The angle θ = sign · (angle + u), u ~ U(−jitter, +jitter), is drawn once, at construction. Each
//! step rotates the frame by θ about its centre c = (W/2, H/2), exactly as imageproc's
//! `rotate_about_center` with `Interpolation::Bilinear` and a 0 default: with R_θ the rotation by θ
//! in image coordinates (x right, y down, so a positive θ turns the picture clockwise on screen),
//!
//! s_{n+1}(p) = bilinear(s_n, c + R_θ⁻¹ (p − c)),
//!
//! and pixels whose bilinear footprint is not entirely inside the frame are 0. Every channel is
//! rotated the same way, independently.
//!
//! The angle is fixed, so the pre-image of every output pixel (computed with imageproc's own
//! `Projection`, as `warp` does) and its bilinear weights are tabulated at construction; a step is
//! then a gather of four taps per value. (Calling `rotate_about_center` every step took ≈ 100 µs
//! on 84×84×1 in `benches/pixel_ops.rs` — a `floor` library call per pixel, plus the `u8`↔`f32`
//! copies — the table ≈ 21 µs.) The blends are imageproc's, in `f32`, and the result is rounded
//! to the nearest grey level: imageproc's `u8` path truncates after each of its three blends,
//! which darkens the frame by about one grey level per rotation. A unit test checks the table
//! against imageproc's `f32` rotation, value for value. The corners of the frame are lost, so the
//! map is only approximately inverted by a rotation of −θ, on the central disc.
use super::{image_layout, with_history};
use crate::error::{EvoError, Result};
use crate::evolution::{Context, Evolution, image};
use crate::layout::Layout;
use imageproc::geometric_transformations::Projection;
use rand::Rng;
use rand::rngs::StdRng;
use serl_envs::{Image, Obs};

/// Where one output pixel reads from: the top-left pixel of its 2×2 footprint and the weights of
/// the right column and bottom row.
#[derive(Clone, Copy, Debug)]
struct Tap {
    /// Pixel index (y·W + x) of the top-left source pixel; `u32::MAX` when the footprint leaves
    /// the frame (the output value is 0).
    src: u32,
    right: f32,
    bottom: f32,
}

const OUTSIDE: u32 = u32::MAX;

/// Rotates the frame about its centre by a fixed, drawn angle.
pub struct ImageRotate {
    input: Layout,
    output: Layout,
    /// θ in degrees.
    angle_deg: f64,
    width: usize,
    channels: usize,
    /// One tap per output pixel, row-major.
    taps: Vec<Tap>,
}

/// The bilinear taps of a `w × h` frame rotated by `theta` radians about (w/2, h/2), as imageproc's
/// `rotate_about_center` / `warp` compute them.
fn taps(w: usize, h: usize, theta: f32) -> Vec<Tap> {
    let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
    let forward =
        Projection::translate(cx, cy) * Projection::rotate(theta) * Projection::translate(-cx, -cy);
    let inverse = forward.invert();
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let (px, py) = inverse * (x as f32, y as f32);
            let (left, top) = (px.floor(), py.floor());
            // Positive checks, so that NaN coordinates are rejected too (as imageproc does).
            let inside = left >= 0.0 && left + 1.0 < w as f32 && top >= 0.0 && top + 1.0 < h as f32;
            out.push(if inside {
                Tap {
                    src: (top as usize * w + left as usize) as u32,
                    right: px - left,
                    bottom: py - top,
                }
            } else {
                Tap {
                    src: OUTSIDE,
                    right: 0.0,
                    bottom: 0.0,
                }
            });
        }
    }
    out
}

impl ImageRotate {
    const KIND: &'static str = "image-rotate";

    /// θ = sign · (angle_deg + U(−jitter_deg, +jitter_deg)), drawn from `rng` now (`sign` is usually ±1).
    pub fn new(
        input: &Layout,
        angle_deg: f64,
        jitter_deg: f64,
        sign: f64,
        rng: &mut StdRng,
    ) -> Result<Self> {
        let l = image_layout(Self::KIND, input)?;
        let invalid = |message: String| EvoError::Invalid {
            op: Self::KIND,
            message,
        };
        if !angle_deg.is_finite() {
            return Err(invalid(format!(
                "the angle must be finite, got {angle_deg}"
            )));
        }
        if !jitter_deg.is_finite() || jitter_deg < 0.0 {
            return Err(invalid(format!(
                "the jitter must be finite and non-negative, got {jitter_deg}"
            )));
        }
        if !sign.is_finite() {
            return Err(invalid(format!("the sign must be finite, got {sign}")));
        }
        if l.height.saturating_mul(l.width) >= OUTSIDE as usize {
            return Err(invalid(format!(
                "the {}x{} frame is too large to rotate",
                l.height, l.width
            )));
        }
        let u = (2.0 * rng.random::<f64>() - 1.0) * jitter_deg;
        let theta = sign * (angle_deg + u);
        if !theta.is_finite() {
            return Err(invalid(format!(
                "the angle {sign} · ({angle_deg} + {u}) overflows"
            )));
        }
        let line =
            format!("image-rotate: {theta:+.2}° about the centre, bilinear, corners filled with 0");
        Ok(Self {
            input: input.clone(),
            output: with_history(l, line),
            angle_deg: theta,
            width: l.width,
            channels: l.channels,
            taps: taps(l.width, l.height, theta.to_radians() as f32),
        })
    }

    /// The drawn angle θ, in degrees.
    pub fn angle_deg(&self) -> f64 {
        self.angle_deg
    }
}

impl Evolution for ImageRotate {
    fn kind(&self) -> &'static str {
        Self::KIND
    }
    fn describe(&self) -> String {
        format!(
            "rotate the frame by {:+.2}° about its centre (bilinear, uncovered pixels 0)",
            self.angle_deg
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
        let mut data = vec![0u8; img.data.len()];
        match self.channels {
            1 => gather::<1>(&img.data, &mut data, &self.taps, self.width),
            3 => gather::<3>(&img.data, &mut data, &self.taps, self.width),
            c => gather_dyn(&img.data, &mut data, &self.taps, self.width, c),
        }
        Ok(Obs::Image(Image { data, ..*img }))
    }
}

/// The blends of imageproc's `blend_bilinear`, in the same order, rounded to nearest: `v` is in
/// [0, 255], so adding 0.5 and truncating rounds (and a NaN would give 0).
#[inline(always)]
fn blend(tl: u8, tr: u8, bl: u8, br: u8, r: f32, b: f32) -> u8 {
    let t = (1.0 - r) * f32::from(tl) + r * f32::from(tr);
    let u = (1.0 - r) * f32::from(bl) + r * f32::from(br);
    ((1.0 - b) * t + b * u + 0.5) as u8
}

/// Applies `taps` to a `C`-channel frame `src` of width `w`, writing `dst` (uncovered pixels stay 0).
fn gather<const C: usize>(src: &[u8], dst: &mut [u8], taps: &[Tap], w: usize) {
    let row = w * C;
    for (out, t) in dst.chunks_exact_mut(C).zip(taps) {
        if t.src == OUTSIDE {
            continue;
        }
        let i = t.src as usize * C;
        let (top, bottom) = (&src[i..i + 2 * C], &src[i + row..i + row + 2 * C]);
        for ch in 0..C {
            out[ch] = blend(
                top[ch],
                top[C + ch],
                bottom[ch],
                bottom[C + ch],
                t.right,
                t.bottom,
            );
        }
    }
}

/// [`gather`] for any channel count.
fn gather_dyn(src: &[u8], dst: &mut [u8], taps: &[Tap], w: usize, c: usize) {
    let row = w * c;
    for (out, t) in dst.chunks_exact_mut(c).zip(taps) {
        if t.src == OUTSIDE {
            continue;
        }
        let i = t.src as usize * c;
        let (top, bottom) = (&src[i..i + 2 * c], &src[i + row..i + row + 2 * c]);
        for (ch, o) in out.iter_mut().enumerate() {
            *o = blend(
                top[ch],
                top[c + ch],
                bottom[ch],
                bottom[c + ch],
                t.right,
                t.bottom,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::ImageLayout;
    use image::{ImageBuffer, Luma, Pixel, Rgb};
    use imageproc::geometric_transformations::{Interpolation, rotate_about_center};
    use rand::SeedableRng;

    /// imageproc's rotation of an `f32` copy of `data`, rounded to nearest.
    fn reference<P: Pixel<Subpixel = f32> + Send + Sync>(
        w: u32,
        h: u32,
        data: &[u8],
        theta: f32,
        zero: P,
    ) -> Vec<u8> {
        let src: ImageBuffer<P, Vec<f32>> =
            ImageBuffer::from_raw(w, h, data.iter().map(|&v| f32::from(v)).collect()).unwrap();
        rotate_about_center(&src, theta, Interpolation::Bilinear, zero)
            .into_raw()
            .into_iter()
            .map(|v| (v + 0.5) as u8)
            .collect()
    }

    #[test]
    fn table_matches_imageproc() {
        let env = serl_envs::make("hopper").unwrap();
        for (h, w, c) in [(84, 84, 1), (84, 84, 3), (37, 52, 1), (52, 37, 3)] {
            let layout = Layout::Image(ImageLayout::new(h, w, c, (2, 2)));
            let data: Vec<u8> = (0..h * w * c)
                .map(|i| ((i * 37 + i / 7) % 256) as u8)
                .collect();
            let x = Obs::Image(Image {
                height: h,
                width: w,
                channels: c,
                data: data.clone(),
            });
            for seed in 0..4 {
                let rng = &mut StdRng::seed_from_u64(seed);
                let sign = if seed % 2 == 0 { 1.0 } else { -1.0 };
                let mut op = ImageRotate::new(&layout, 30.0, 5.0, sign, rng).unwrap();
                let theta = op.angle_deg().to_radians() as f32;
                let got = op
                    .apply(
                        &x,
                        Context {
                            env: env.as_ref(),
                            raw: &x,
                        },
                        rng,
                    )
                    .unwrap();
                let want = match c {
                    1 => reference(w as u32, h as u32, &data, theta, Luma([0.0f32])),
                    _ => reference(w as u32, h as u32, &data, theta, Rgb([0.0f32; 3])),
                };
                assert_eq!(
                    got.as_image().unwrap().data,
                    want,
                    "{h}x{w}x{c}, seed {seed}"
                );
            }
        }
    }
}
