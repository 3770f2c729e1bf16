//! ImageRotate — the camera is turned (paper Lapse, appendix B.2, Table 2, Atari row: "rotate
//! (30±5)°", the third evolution).
//!
//! The angle θ = sign · (angle + u), u ~ U(−jitter, +jitter), is drawn once, at construction. Each
//! step rotates the frame by θ about its centre c = (W/2, H/2) (imageproc's
//! `rotate_about_center`): with R_θ the rotation by θ in image coordinates (x right, y down, so a
//! positive θ turns the picture clockwise on screen),
//!
//! s_{n+1}(p) = bilinear(s_n, c + R_θ⁻¹ (p − c)),
//!
//! and pixels whose pre-image falls outside the frame are 0. Every channel is rotated the same way
//! (1-channel frames as `GrayImage`, 3-channel ones as `RgbImage`, others channel by channel). The
//! corners of the frame are lost, so the map is only approximately inverted by a rotation of −θ,
//! on the central disc.
use super::{image_layout, with_history};
use crate::error::{EvoError, Result};
use crate::evolution::{Context, Evolution, image};
use crate::layout::Layout;
use image::{GrayImage, Luma, Rgb, RgbImage};
use imageproc::geometric_transformations::{Interpolation, rotate_about_center};
use rand::Rng;
use rand::rngs::StdRng;
use serl_envs::{Image, Obs};

/// Rotates the frame about its centre by a fixed, drawn angle.
pub struct ImageRotate {
    input: Layout,
    output: Layout,
    /// θ in degrees.
    angle_deg: f64,
    height: usize,
    width: usize,
    channels: usize,
    /// One channel's plane, for frames that are neither grey nor RGB.
    plane: Vec<u8>,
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
        let u = (2.0 * rng.random::<f64>() - 1.0) * jitter_deg;
        let theta = sign * (angle_deg + u);
        let line =
            format!("image-rotate: {theta:+.2}° about the centre, bilinear, corners filled with 0");
        Ok(Self {
            input: input.clone(),
            output: with_history(l, line),
            angle_deg: theta,
            height: l.height,
            width: l.width,
            channels: l.channels,
            plane: Vec::new(),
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
        // The layout was checked to fit u32 when the operator was built.
        let (w, h) = (self.width as u32, self.height as u32);
        let theta = self.angle_deg.to_radians() as f32;
        let bad = || EvoError::Invalid {
            op: Self::KIND,
            message: "frame buffer of the wrong size".into(),
        };
        let data = match self.channels {
            1 => {
                let src = GrayImage::from_raw(w, h, img.data.clone()).ok_or_else(bad)?;
                rotate_about_center(&src, theta, Interpolation::Bilinear, Luma([0])).into_raw()
            }
            3 => {
                let src = RgbImage::from_raw(w, h, img.data.clone()).ok_or_else(bad)?;
                rotate_about_center(&src, theta, Interpolation::Bilinear, Rgb([0, 0, 0])).into_raw()
            }
            c => {
                let n = self.width * self.height;
                let mut out = vec![0u8; img.data.len()];
                for ch in 0..c {
                    self.plane.clear();
                    self.plane.extend(img.data.iter().skip(ch).step_by(c));
                    let src = GrayImage::from_raw(w, h, std::mem::take(&mut self.plane))
                        .ok_or_else(bad)?;
                    let rot = rotate_about_center(&src, theta, Interpolation::Bilinear, Luma([0]));
                    for (i, &v) in rot.as_raw().iter().enumerate().take(n) {
                        out[i * c + ch] = v;
                    }
                    self.plane = src.into_raw();
                }
                out
            }
        };
        Ok(Obs::Image(Image { data, ..*img }))
    }
}
