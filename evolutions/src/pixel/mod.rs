//! Operators on image observations: the pixel analogue of the sensor evolutions (paper Table 2,
//! Atari row; appendix B.2). The Atari schedule of Lapse is
//!
//! remove sensors (patches) → add moving objects → rotate (30±5)° → add sensors (patches) →
//! linear mapping with noise,
//!
//! which these operators implement as [`PatchMask`], [`Distractors`], [`ImageRotate`],
//! [`PatchReveal`] and [`PixelLinearMap`]. A frame is divided into the patch grid of its
//! [`ImageLayout`]; the patches are the pixel "sensors" that can be removed (blacked out) and added
//! back (shown again, from the true frame).
//!
//! Every operator draws its parameters once, from the seeded generator it is built with, and maps
//! `H × W × C` `u8` frames to frames of the same size.
pub mod distractors;
pub mod image_rotate;
pub mod patch_mask;
pub mod pixel_linear_map;

pub use distractors::Distractors;
pub use image_rotate::ImageRotate;
pub use patch_mask::{PatchMask, PatchReveal, PatchSelect};
pub use pixel_linear_map::{MapMode, PixelLinearMap};

use crate::error::{EvoError, Result};
use crate::layout::{ImageLayout, Layout};

/// The image layout inside `input`, checked to be usable by the pixel operators: a non-empty frame,
/// a non-zero patch grid no finer than the frame, and one `hidden` flag per patch.
pub(crate) fn image_layout<'a>(op: &'static str, input: &'a Layout) -> Result<&'a ImageLayout> {
    let l = match input {
        Layout::Image(l) => l,
        Layout::Vector(_) => {
            return Err(EvoError::ObsKind {
                op,
                expected: "image",
                got: "vector",
            });
        }
    };
    let invalid = |message: String| EvoError::Invalid { op, message };
    if l.height == 0 || l.width == 0 || l.channels == 0 {
        return Err(invalid(format!(
            "the frame is empty ({}x{}x{})",
            l.height, l.width, l.channels
        )));
    }
    if u32::try_from(l.height).is_err() || u32::try_from(l.width).is_err() {
        return Err(invalid(format!(
            "the frame is too large ({}x{})",
            l.height, l.width
        )));
    }
    let (rows, cols) = l.grid;
    if rows == 0 || cols == 0 {
        return Err(invalid(format!(
            "the patch grid {rows}x{cols} has no patches"
        )));
    }
    if rows > l.height || cols > l.width {
        return Err(invalid(format!(
            "the patch grid {rows}x{cols} is finer than the {}x{} frame",
            l.height, l.width
        )));
    }
    if l.hidden.len() != rows * cols {
        return Err(invalid(format!(
            "the layout has {} hidden flags for a {rows}x{cols} grid ({} patches)",
            l.hidden.len(),
            rows * cols
        )));
    }
    Ok(l)
}

/// Pixel rectangle `(y0, y1, x0, x1)` of patch `p`, clamped so that it is never inverted (with a
/// rounded-up patch size the last rows or columns of patches can be empty).
pub(crate) fn patch_rect(l: &ImageLayout, p: usize) -> (usize, usize, usize, usize) {
    let (y0, y1, x0, x1) = l.patch_rect(p);
    (y0.min(y1), y1, x0.min(x1), x1)
}

/// `layout` with one more history line.
pub(crate) fn with_history(layout: &ImageLayout, line: String) -> Layout {
    let mut out = layout.clone();
    out.history.push(line);
    Layout::Image(out)
}
