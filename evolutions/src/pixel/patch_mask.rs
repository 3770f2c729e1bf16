//! PatchMask and PatchReveal — pixel sensors (patches of the frame) are removed and added (paper
//! Lapse, appendix B.2, Table 2, Atari row: "remove sensors (patches)" is the first evolution,
//! "add sensors (patches)" the fourth).
//!
//! The frame is divided into the `rows × cols` patch grid of its [`ImageLayout`]; patch `p` covers
//! the half-open rectangle [`ImageLayout::patch_rect`].
//!
//! - [`PatchMask`] hides a set `P` of visible patches: s_{n+1}(y, x, c) = 0 if (y, x) lies in a
//!   patch hidden in the output layout (the patches hidden earlier and `P`), else s_n(y, x, c).
//!   Like `RemoveSensors` it has no inverse.
//! - [`PatchReveal`] shows again a set `R` of hidden patches: s_{n+1}(y, x, c) = raw(y, x, c) if
//!   (y, x) lies in a patch of `R`, else s_n(y, x, c), where `raw` is the untouched stage-0 frame
//!   of the same step ([`Context::raw`]). A revealed patch therefore shows the raw, untransformed
//!   content of that region of the screen — a new camera looking at it — not the region as the
//!   earlier evolutions (rotation, distractors) would have made it.
use super::{image_layout, patch_rect, with_history};
use crate::error::{EvoError, Result};
use crate::evolution::{Context, Evolution, image};
use crate::layout::{ImageLayout, Layout};
use rand::rngs::StdRng;
use serl_envs::{Image, Obs};

/// Which patches an operator acts on.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PatchSelect {
    /// These patches (row-major indices into the grid).
    Indices(Vec<usize>),
    /// That many patches, drawn uniformly without replacement by the seeded generator among the
    /// eligible ones (visible ones for [`PatchMask`], hidden ones for [`PatchReveal`]).
    Count(usize),
}

/// Resolves `select` into sorted, distinct patch indices, all of which satisfy `eligible`.
fn choose(
    op: &'static str,
    l: &ImageLayout,
    select: PatchSelect,
    eligible: impl Fn(usize) -> bool,
    state: &str,
    rng: &mut StdRng,
) -> Result<Vec<usize>> {
    let n = l.hidden.len();
    let pool: Vec<usize> = (0..n).filter(|&p| eligible(p)).collect();
    let invalid = |message: String| EvoError::Invalid { op, message };
    let mut chosen = match select {
        PatchSelect::Indices(idx) => {
            for &p in &idx {
                if p >= n {
                    return Err(invalid(format!(
                        "patch {p} is out of range: the {}x{} grid has patches 0..{n}",
                        l.grid.0, l.grid.1
                    )));
                }
                if !eligible(p) {
                    return Err(invalid(format!("patch {p} is not {state}")));
                }
            }
            idx
        }
        PatchSelect::Count(k) => {
            if k > pool.len() {
                return Err(invalid(format!(
                    "cannot choose {k} patches: only {} of {n} are {state}",
                    pool.len()
                )));
            }
            rand::seq::index::sample(rng, pool.len(), k)
                .into_iter()
                .map(|i| pool[i])
                .collect()
        }
    };
    chosen.sort_unstable();
    chosen.dedup();
    if chosen.is_empty() {
        return Err(invalid(if pool.is_empty() {
            format!("no patch is {state}")
        } else {
            "select at least one patch".into()
        }));
    }
    Ok(chosen)
}

fn list(p: &[usize]) -> String {
    p.iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Copies rectangle `r` of `src` into `dst` (both `width × channels` row-major).
fn copy_rect(
    dst: &mut [u8],
    src: &[u8],
    width: usize,
    channels: usize,
    r: (usize, usize, usize, usize),
) {
    let (y0, y1, x0, x1) = r;
    for y in y0..y1 {
        let (a, b) = ((y * width + x0) * channels, (y * width + x1) * channels);
        dst[a..b].copy_from_slice(&src[a..b]);
    }
}

/// Blacks out patches of the frame ("remove sensors (patches)").
pub struct PatchMask {
    input: Layout,
    output: Layout,
    /// The patches this operator hides.
    masked: Vec<usize>,
    /// Rectangles of every patch hidden in the output layout.
    rects: Vec<(usize, usize, usize, usize)>,
    width: usize,
    channels: usize,
}

impl PatchMask {
    const KIND: &'static str = "patch-mask";

    /// Hides the selected patches; only currently visible patches are eligible.
    pub fn new(input: &Layout, select: PatchSelect, rng: &mut StdRng) -> Result<Self> {
        let l = image_layout(Self::KIND, input)?;
        let masked = choose(Self::KIND, l, select, |p| !l.hidden[p], "visible", rng)?;
        let mut out = l.clone();
        for &p in &masked {
            out.hidden[p] = true;
        }
        let rects = (0..out.hidden.len())
            .filter(|&p| out.hidden[p])
            .map(|p| patch_rect(&out, p))
            .collect();
        let line = format!(
            "patch-mask: hide patches [{}] of the {}x{} grid",
            list(&masked),
            l.grid.0,
            l.grid.1
        );
        Ok(Self {
            input: input.clone(),
            output: with_history(&out, line),
            masked,
            rects,
            width: l.width,
            channels: l.channels,
        })
    }

    /// The patches this operator hides (sorted).
    pub fn masked(&self) -> &[usize] {
        &self.masked
    }
}

impl Evolution for PatchMask {
    fn kind(&self) -> &'static str {
        Self::KIND
    }
    fn describe(&self) -> String {
        let hidden = self.rects.len();
        let total = match &self.output {
            Layout::Image(l) => l.hidden.len(),
            Layout::Vector(_) => 0,
        };
        format!(
            "hide patches [{}] ({hidden} of {total} now hidden)",
            list(&self.masked)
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
        let mut data = img.data.clone();
        let c = self.channels;
        for &(y0, y1, x0, x1) in &self.rects {
            for y in y0..y1 {
                data[(y * self.width + x0) * c..(y * self.width + x1) * c].fill(0);
            }
        }
        Ok(Obs::Image(Image { data, ..*img }))
    }
}

/// Shows hidden patches again, from the true frame ("add sensors (patches)").
pub struct PatchReveal {
    input: Layout,
    output: Layout,
    revealed: Vec<usize>,
    rects: Vec<(usize, usize, usize, usize)>,
    width: usize,
    channels: usize,
}

impl PatchReveal {
    const KIND: &'static str = "patch-reveal";

    /// Reveals the selected patches; only currently hidden patches are eligible (an error if none is).
    pub fn new(input: &Layout, select: PatchSelect, rng: &mut StdRng) -> Result<Self> {
        let l = image_layout(Self::KIND, input)?;
        let revealed = choose(Self::KIND, l, select, |p| l.hidden[p], "hidden", rng)?;
        let mut out = l.clone();
        for &p in &revealed {
            out.hidden[p] = false;
        }
        let rects = revealed.iter().map(|&p| patch_rect(l, p)).collect();
        let line = format!(
            "patch-reveal: show patches [{}] of the {}x{} grid from the raw frame",
            list(&revealed),
            l.grid.0,
            l.grid.1
        );
        Ok(Self {
            input: input.clone(),
            output: with_history(&out, line),
            revealed,
            rects,
            width: l.width,
            channels: l.channels,
        })
    }

    /// The patches this operator shows again (sorted).
    pub fn revealed(&self) -> &[usize] {
        &self.revealed
    }
}

impl Evolution for PatchReveal {
    fn kind(&self) -> &'static str {
        Self::KIND
    }
    fn describe(&self) -> String {
        format!(
            "show patches [{}] again, with the raw frame's content",
            list(&self.revealed)
        )
    }
    fn input(&self) -> &Layout {
        &self.input
    }
    fn output(&self) -> &Layout {
        &self.output
    }
    fn apply(&mut self, x: &Obs, ctx: Context<'_>, _rng: &mut StdRng) -> Result<Obs> {
        let img = image(Self::KIND, x, &self.input)?;
        let raw = match ctx.raw {
            Obs::Image(r)
                if r.height == img.height
                    && r.width == img.width
                    && r.channels == img.channels
                    && r.data.len() == img.data.len() =>
            {
                r
            }
            Obs::Image(r) => {
                return Err(EvoError::Invalid {
                    op: Self::KIND,
                    message: format!(
                        "the raw frame is {}x{}x{} ({} values), the input {}x{}x{}",
                        r.height,
                        r.width,
                        r.channels,
                        r.data.len(),
                        img.height,
                        img.width,
                        img.channels
                    ),
                });
            }
            Obs::Vector(_) => {
                return Err(EvoError::ObsKind {
                    op: Self::KIND,
                    expected: "image",
                    got: "vector",
                });
            }
        };
        let mut data = img.data.clone();
        for &r in &self.rects {
            copy_rect(&mut data, &raw.data, self.width, self.channels, r);
        }
        Ok(Obs::Image(Image { data, ..*img }))
    }
}
