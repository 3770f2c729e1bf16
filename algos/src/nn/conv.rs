//! Convolutional Q-networks on plain `f32` buffers with hand-written backpropagation, and interval
//! bound propagation (IBP) through them with its own backward pass — the network of DQN on
//! frames and of RADIAL-DQN's robust loss (Oikarinen et al. 2021, with the Nature CNN of Mnih et
//! al. 2015 as the paper-size choice: 32@8s4 → 64@4s2 → 64@3s1 → 512).
//!
//! Layout: channel-last `[H, W, C]`, as the envs' images are (stacked frames are channels), so
//! that a convolution is `im2col` (one row per output position,
//! the `k·k·C` inputs it sees) followed by the matrix product `cols · W + b`, `W` row-major
//! `[k·k·C, out]` — the layout of a fully connected layer, so both kinds of layer share one
//! forward, backward and IBP loop. Valid padding; ReLU after every layer but the last.
//!
//! IBP (Gowal et al. 2018, Eq. 6): a layer maps the box's centre μ and radius r to μ·W + b and
//! r·|W|, ReLU maps the bounds elementwise; the backward pass of the bounds (for a loss on them,
//! as RADIAL's) is ∂μ_in = ∂μ_out·Wᵀ, ∂r_in = ∂r_out·|W|ᵀ, ∂W = μᵀ·∂μ_out + sign(W) ⊙ (rᵀ·∂r_out)
//! with ∂μ_out = ∂lo + ∂hi and ∂r_out = ∂hi − ∂lo. A fixed linear map after the last layer (the
//! dueling head's Q = V + A − mean A) is folded into that layer's weights before bounding, which
//! gives tighter bounds than bounding V and A apart.
use super::dense::matmul;
use super::direct_conv;
use super::input_grad;
use crate::error::{AlgoError, Result, io};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::path::Path;

/// One convolution: output channels, kernel size and stride (square).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConvSpec {
    pub channels: usize,
    pub kernel: usize,
    pub stride: usize,
}

/// A convolution's geometry on its (channel-last) input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Geom {
    pub h: usize,
    pub w: usize,
    pub c: usize,
    pub k: usize,
    pub s: usize,
    pub oh: usize,
    pub ow: usize,
}

impl Geom {
    fn positions(&self) -> usize {
        self.oh * self.ow
    }
    fn cols(&self) -> usize {
        self.k * self.k * self.c
    }
}

/// One layer: a convolution (`geom`) or fully connected (`None`); `w` is `[inputs, out]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layer {
    pub geom: Option<Geom>,
    pub inputs: usize,
    pub out: usize,
    pub w: Vec<f32>,
    pub b: Vec<f32>,
}

/// Convolutions then fully connected layers, ReLU between them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConvNet {
    /// The observation's shape, channel-last `(H, W, C)`.
    pub input: (usize, usize, usize),
    pub layers: Vec<Layer>,
}

thread_local! {
    static DIRECT: std::cell::Cell<bool> = const { std::cell::Cell::new(true) };
    static BUILT: std::cell::Cell<Vec<f32>> = const { std::cell::Cell::new(Vec::new()) };
}

/// Whether this thread's forward passes compute the convolutions [`direct_conv`] can compute
/// that way (true, the default) or all of them as im2col and a product (false): the same bits
/// either way (a test pins it), for benchmarks and checks of that.
pub fn set_direct_convolutions(on: bool) {
    DIRECT.set(on);
}

/// What a forward pass keeps for the backward pass: each layer's input matrix and output. A
/// convolution computed by [`direct_conv`] leaves its input matrix empty (the backward pass
/// builds it when it needs it); then the network's input is kept in `input` for layer 0.
#[derive(Default, Debug, Clone)]
pub struct ConvTape {
    rows: usize,
    input: Vec<f32>,
    cols: Vec<Vec<f32>>,
    outs: Vec<Vec<f32>>,
}

impl ConvTape {
    /// The network's output, `[rows, out]`.
    pub fn output(&self) -> &[f32] {
        self.outs.last().map_or(&[], |v| v.as_slice())
    }
}

/// What an IBP pass keeps: per layer the centre and radius input matrices and the pre-ReLU bounds.
/// A learner keeps one tape and passes it to every [`ConvNet::ibp_tape_into`]: its buffers, and the
/// backward pass's scratch, are reused from call to call, as [`ConvTape`]'s are.
#[derive(Default, Debug, Clone)]
pub struct IbpTape {
    rows: usize,
    mu: Vec<Vec<f32>>,
    rad: Vec<Vec<f32>>,
    pre: Vec<(Vec<f32>, Vec<f32>)>,
    combine: Option<(Vec<f32>, usize)>,
    /// The last layer's weights with `combine` folded in (when given).
    folded: Option<Vec<f32>>,
    /// |W| of every layer (the folded one for the last), for the radius and its gradient.
    abs_w: Vec<Vec<f32>>,
    scratch: IbpScratch,
}

/// Buffers of one IBP pass that are not part of its record: the next layer's centre and radius
/// (forward), and the bounds' gradients and products of [`ConvNet::ibp_backward`].
#[derive(Default, Debug, Clone)]
struct IbpScratch {
    mu_in: Vec<f32>,
    rad_in: Vec<f32>,
    dlo: Vec<f32>,
    dhi: Vec<f32>,
    dm: Vec<f32>,
    dr: Vec<f32>,
    gw: Vec<f32>,
    gr: Vec<f32>,
    gb: Vec<f32>,
    dcols: Vec<f32>,
    dmu: Vec<f32>,
    drad: Vec<f32>,
}

/// Resizes `v` to `n` values without clearing what it held (for buffers a product overwrites).
fn sized(v: &mut Vec<f32>, n: usize) -> &mut Vec<f32> {
    v.resize(n, 0.0);
    v
}

impl IbpTape {
    /// Lower and upper bounds of the (combined) output, `[rows, q]` each.
    pub fn bounds(&self) -> (&[f32], &[f32]) {
        let (lo, hi) = self.pre.last().expect("an IBP pass");
        (lo, hi)
    }
}

impl ConvNet {
    /// A network on `[H, W, C]` inputs: `convs`, then fully connected `hidden` widths, then
    /// `outputs`; PyTorch's default initialisation (weights and biases U(±1/√fan_in)).
    pub fn new(
        input: (usize, usize, usize),
        convs: &[ConvSpec],
        hidden: &[usize],
        outputs: usize,
        seed: u64,
    ) -> Result<ConvNet> {
        let mut rng = StdRng::seed_from_u64(seed);
        let (mut h, mut w, c) = input;
        let mut ch = c;
        let mut layers = Vec::new();
        for (i, s) in convs.iter().enumerate() {
            if s.kernel == 0 || s.stride == 0 || s.channels == 0 || s.kernel > h || s.kernel > w {
                return Err(AlgoError::Invalid(format!(
                    "conv layer {i} ({}@{}s{}) does not fit its {h}×{w}×{ch} input",
                    s.channels, s.kernel, s.stride
                )));
            }
            let (oh, ow) = ((h - s.kernel) / s.stride + 1, (w - s.kernel) / s.stride + 1);
            let g = Geom {
                h,
                w,
                c: ch,
                k: s.kernel,
                s: s.stride,
                oh,
                ow,
            };
            layers.push(Layer::init(Some(g), g.cols(), s.channels, &mut rng));
            (h, w, ch) = (oh, ow, s.channels);
        }
        let mut width = h * w * ch;
        for &n in hidden.iter().chain(std::iter::once(&outputs)) {
            if n == 0 {
                return Err(AlgoError::Invalid("a layer of width 0".into()));
            }
            layers.push(Layer::init(None, width, n, &mut rng));
            width = n;
        }
        Ok(ConvNet { input, layers })
    }

    pub fn input_size(&self) -> usize {
        self.input.0 * self.input.1 * self.input.2
    }

    pub fn output_size(&self) -> usize {
        self.layers.last().map_or(0, |l| l.out)
    }

    /// How many of the input's last rows and last columns no output depends on: a convolution
    /// whose stride does not step evenly from its first window to the end of its input
    /// ((n − k) mod s ≠ 0) never reads its last rows or columns, and what it skips hides the
    /// input pixels under them. 72 × 26 frames under 16@4s2 → 16@3s2 lose their last 2 columns
    /// this way (the Pong paddle's, on a crop to columns 16–143); 56 × 32 loses none.
    pub fn unseen_input(&self) -> (usize, usize) {
        let geoms: Vec<Geom> = self.layers.iter().filter_map(|l| l.geom).collect();
        let Some(last) = geoms.last() else {
            return (0, 0);
        };
        // The last index each layer's outputs read, walked back from the last layer's last output.
        let (mut r, mut c) = (last.oh - 1, last.ow - 1);
        for g in geoms.iter().rev() {
            (r, c) = (r * g.s + g.k - 1, c * g.s + g.k - 1);
        }
        (self.input.0 - 1 - r, self.input.1 - 1 - c)
    }

    /// Gradients of the same shapes, all zero.
    pub fn zeros_like(&self) -> ConvNet {
        let mut z = self.clone();
        z.params_mut()
            .for_each(|p| p.iter_mut().for_each(|v| *v = 0.0));
        z
    }

    pub fn params(&self) -> impl Iterator<Item = &Vec<f32>> {
        self.layers.iter().flat_map(|l| [&l.w, &l.b])
    }

    pub fn params_mut(&mut self) -> impl Iterator<Item = &mut Vec<f32>> {
        self.layers.iter_mut().flat_map(|l| [&mut l.w, &mut l.b])
    }

    fn check_input(&self, x: &[f32], rows: usize) {
        assert_eq!(x.len(), rows * self.input_size(), "ConvNet: input size");
    }

    /// Forward pass on `rows` inputs (`[rows, H·W·C]`), recording into `tape`.
    pub fn forward_tape(&self, x: &[f32], rows: usize, tape: &mut ConvTape) {
        self.check_input(x, rows);
        self.forward_from(Some(x), rows, tape);
    }

    /// The forward pass of `tape`'s last input again, through this network: the first layer's
    /// input matrix (a convolution's im2col) is reused from the tape instead of rebuilt. The
    /// tape must come from a network of this one's shape (double DQN's online pass on s′ after
    /// the target network's: docs/performance.md). The outputs equal [`ConvNet::forward_tape`]'s
    /// on the same input bit for bit (a test pins it).
    pub fn forward_tape_again(&self, tape: &mut ConvTape) {
        // What the first layer reads again: the input (a direct convolution) or its matrix.
        let (kept, first) = match self.layers.first() {
            Some(l) if l.direct(tape.rows) => (tape.input.len(), tape.rows * self.input_size()),
            Some(l) => (
                tape.cols.first().map_or(0, Vec::len),
                l.rows(tape.rows) * l.inputs,
            ),
            None => (0, 0),
        };
        assert!(
            tape.cols.len() == self.layers.len() && kept == first,
            "ConvNet::forward_tape_again: a tape of another network's shape"
        );
        self.forward_from(None, tape.rows, tape);
    }

    /// [`ConvNet::forward_tape`] on `x`, or (None) on the input matrix already in `tape.cols[0]`
    /// (or the input in `tape.input` when layer 0 is a [`direct_conv`]).
    fn forward_from(&self, x: Option<&[f32]>, rows: usize, tape: &mut ConvTape) {
        let n = self.layers.len();
        tape.rows = rows;
        tape.cols.resize_with(n, Vec::new);
        tape.outs.resize_with(n, Vec::new);
        // The tape's buffers are reused from call to call (a learner's tape sees one batch size):
        // resizing an allocated buffer neither allocates nor clears it.
        for (k, l) in self.layers.iter().enumerate() {
            let (done, rest) = tape.outs.split_at_mut(k);
            let r = l.rows(rows);
            let z = &mut rest[0];
            z.resize(r * l.out, 0.0);
            if let (Some(g), true) = (l.geom, l.direct(rows)) {
                tape.cols[k].clear();
                let input: &[f32] = match (k, x) {
                    (0, Some(x)) => {
                        tape.input.clear();
                        tape.input.extend_from_slice(x);
                        x
                    }
                    (0, None) => &tape.input,
                    _ => &done[k - 1],
                };
                direct_conv::forward(&g, input, &l.w, &l.b, rows, z);
                if k + 1 < n {
                    z.iter_mut().for_each(|v| *v = v.max(0.0));
                }
                continue;
            }
            let cols: &[f32] = match (l.geom, k, x) {
                (_, 0, None) => &tape.cols[0],
                (Some(_), 0, Some(x)) => {
                    l.columns_into(x, rows, &mut tape.cols[0]);
                    &tape.cols[0]
                }
                (Some(_), _, _) => {
                    l.columns_into(&done[k - 1], rows, &mut tape.cols[k]);
                    &tape.cols[k]
                }
                // A fully connected layer's input matrix is its input: the backward pass reads it
                // from the previous output (or the network's input, kept for layer 0).
                (None, 0, Some(x)) => {
                    tape.cols[0].clear();
                    tape.cols[0].extend_from_slice(x);
                    &tape.cols[0]
                }
                (None, _, _) => &done[k - 1],
            };
            l.affine(cols, r, &l.w, Some(&l.b), z);
            if k + 1 < n {
                z.iter_mut().for_each(|v| *v = v.max(0.0));
            }
        }
    }

    /// The output of `rows` inputs (a tape of its own; [`ConvNet::forward_tape`] reuses one).
    pub fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut tape = ConvTape::default();
        self.forward_tape(x, rows, &mut tape);
        tape.outs.pop().unwrap_or_default()
    }

    /// Backward pass of the pass in `tape`, given ∂L/∂y: adds the parameter gradients into
    /// `grads` when given, and returns ∂L/∂x (`[rows, H·W·C]`) when `input_grad` is set (an
    /// attack on the input needs no parameter gradients).
    pub fn backward(
        &self,
        tape: &ConvTape,
        dy: &[f32],
        mut grads: Option<&mut ConvNet>,
        input_grad: bool,
    ) -> Option<Vec<f32>> {
        let rows = tape.rows;
        assert_eq!(dy.len(), rows * self.output_size(), "ConvNet: dy size");
        let mut dz = dy.to_vec();
        // This thread's buffer for the input matrices the direct passes left (reused: a fresh
        // one is new pages to fault in on every call).
        let mut built = BUILT.take();
        for k in (0..self.layers.len()).rev() {
            let l = &self.layers[k];
            let r = l.rows(rows);
            if let Some(g) = grads.as_deref_mut() {
                let g = &mut g.layers[k];
                let input = match (l.geom, k) {
                    (None, k) if k > 0 => &tape.outs[k - 1][..],
                    // A direct convolution's pass left its input matrix to be built here.
                    (Some(_), k) if tape.cols[k].is_empty() => {
                        let x = if k == 0 {
                            &tape.input
                        } else {
                            &tape.outs[k - 1]
                        };
                        l.columns_into(x, rows, &mut built);
                        &built[..]
                    }
                    _ => &tape.cols[k][..],
                };
                let cols = (input, 1, l.inputs);
                matmul(l.inputs, l.out, r, &mut g.w, true, cols, (&dz, l.out, 1));
                col_sums(&dz, l.out, &mut g.b);
            }
            if k == 0 && !input_grad {
                BUILT.set(built);
                return None;
            }
            let mut dx = l.input_grad(&dz, r, (&l.w, l.out), rows);
            if k > 0 {
                let mask = &tape.outs[k - 1];
                dx.iter_mut()
                    .zip(mask)
                    .for_each(|(d, h)| *d *= relu_slope(*h));
            }
            dz = dx;
        }
        BUILT.set(built);
        Some(dz)
    }

    /// IBP bounds of the output over the boxes `[lo, hi]` (`[rows, H·W·C]` each),
    /// with `combine` (`[out, q]`, row-major) folded into the last layer when given (a tape of its
    /// own; [`ConvNet::ibp_tape_into`] reuses one).
    pub fn ibp_tape(
        &self,
        lo: &[f32],
        hi: &[f32],
        rows: usize,
        combine: Option<(&[f32], usize)>,
    ) -> IbpTape {
        let mut tape = IbpTape::default();
        self.ibp_tape_into(lo, hi, rows, combine, &mut tape);
        tape
    }

    /// [`ConvNet::ibp_tape`] into `tape`, reusing its buffers. Per layer, with centre μ and radius
    /// r of the input box: μ' = μW + b, r' = r|W|, bounds μ' ∓ r'; then ReLU on both bounds.
    pub fn ibp_tape_into(
        &self,
        lo: &[f32],
        hi: &[f32],
        rows: usize,
        combine: Option<(&[f32], usize)>,
        tape: &mut IbpTape,
    ) {
        let n = self.layers.len();
        self.check_input(lo, rows);
        self.check_input(hi, rows);
        tape.rows = rows;
        tape.combine = combine.map(|(c, q)| (c.to_vec(), q));
        tape.folded = None;
        tape.mu.resize_with(n, Vec::new);
        tape.rad.resize_with(n, Vec::new);
        tape.pre.resize_with(n, Default::default);
        tape.abs_w.resize_with(n, Vec::new);
        let sc = &mut tape.scratch;
        centre_radius(lo, hi, &mut sc.mu_in, &mut sc.rad_in);
        for (k, layer) in self.layers.iter().enumerate() {
            let (w, b, out) = match (&tape.combine, k + 1 == n) {
                (Some((c, q)), true) => (
                    Cow::Owned(fold(&layer.w, layer.inputs, layer.out, c, *q)),
                    Cow::Owned(fold(&layer.b, 1, layer.out, c, *q)),
                    *q,
                ),
                _ => (
                    Cow::Borrowed(&layer.w[..]),
                    Cow::Borrowed(&layer.b[..]),
                    layer.out,
                ),
            };
            let sc = &mut tape.scratch;
            if layer.geom.is_some() {
                layer.columns_into(&sc.mu_in, rows, &mut tape.mu[k]);
                layer.columns_into(&sc.rad_in, rows, &mut tape.rad[k]);
            } else {
                // A fully connected layer's input matrix is its input: keep it without a copy.
                std::mem::swap(&mut tape.mu[k], &mut sc.mu_in);
                std::mem::swap(&mut tape.rad[k], &mut sc.rad_in);
            }
            let aw = &mut tape.abs_w[k];
            aw.clear();
            aw.extend(w.iter().map(|v| v.abs()));
            let r = layer.rows(rows);
            let (zl, zh) = &mut tape.pre[k];
            let (zm, zr) = (sized(zl, r * out), sized(zh, r * out));
            affine_with(&tape.mu[k], r, layer.inputs, out, &w, Some(&b), zm);
            affine_with(&tape.rad[k], r, layer.inputs, out, aw, None, zr);
            // (μ', r') → (lo, hi) in place.
            for (m, d) in zm.iter_mut().zip(zr.iter_mut()) {
                (*m, *d) = (*m - *d, *m + *d);
            }
            if k + 1 < n {
                let sc = &mut tape.scratch;
                relu_centre_radius(zm, zr, &mut sc.mu_in, &mut sc.rad_in);
            }
            if let Cow::Owned(w) = w {
                tape.folded = Some(w);
            }
        }
    }

    /// Adds into `grads` the parameter gradients of a loss on the bounds of `tape`, given
    /// ∂L/∂lo and ∂L/∂hi of its output (the tape's scratch buffers are reused).
    pub fn ibp_backward(&self, tape: &mut IbpTape, dlo: &[f32], dhi: &[f32], grads: &mut ConvNet) {
        let (rows, n) = (tape.rows, self.layers.len());
        let mut sc = std::mem::take(&mut tape.scratch);
        sc.dlo.clear();
        sc.dlo.extend_from_slice(dlo);
        sc.dhi.clear();
        sc.dhi.extend_from_slice(dhi);
        for k in (0..n).rev() {
            let l = &self.layers[k];
            if k + 1 < n {
                let (plo, phi) = &tape.pre[k];
                sc.dlo
                    .iter_mut()
                    .zip(plo)
                    .for_each(|(d, v)| *d *= relu_slope(*v));
                sc.dhi
                    .iter_mut()
                    .zip(phi)
                    .for_each(|(d, v)| *d *= relu_slope(*v));
            }
            sc.dm.clear();
            sc.dm.extend(sc.dlo.iter().zip(&sc.dhi).map(|(a, b)| a + b));
            sc.dr.clear();
            sc.dr.extend(sc.dlo.iter().zip(&sc.dhi).map(|(a, b)| b - a));
            let (w, out) = match (&tape.folded, &tape.combine, k + 1 == n) {
                (Some(f), Some((_, q)), true) => (&f[..], *q),
                _ => (&l.w[..], l.out),
            };
            let r = l.rows(rows);
            let (mu, rad) = (
                (&tape.mu[k][..], 1, l.inputs),
                (&tape.rad[k][..], 1, l.inputs),
            );
            let gw = sized(&mut sc.gw, l.inputs * out);
            matmul(l.inputs, out, r, gw, false, mu, (&sc.dm, out, 1));
            let gr = sized(&mut sc.gr, l.inputs * out);
            matmul(l.inputs, out, r, gr, false, rad, (&sc.dr, out, 1));
            gw.iter_mut()
                .zip(gr.iter())
                .zip(w.iter())
                .for_each(|((g, d), wv)| *g += d * wv.signum() * (*wv != 0.0) as u8 as f32);
            sc.gb.clear();
            sc.gb.resize(out, 0.0);
            col_sums(&sc.dm, out, &mut sc.gb);
            let g = &mut grads.layers[k];
            match (&tape.combine, k + 1 == n) {
                (Some((c, q)), true) => {
                    unfold_add(&sc.gw, l.inputs, l.out, c, *q, &mut g.w);
                    unfold_add(&sc.gb, 1, l.out, c, *q, &mut g.b);
                }
                _ => {
                    g.w.iter_mut().zip(&sc.gw).for_each(|(a, b)| *a += b);
                    g.b.iter_mut().zip(&sc.gb).for_each(|(a, b)| *a += b);
                }
            }
            if k == 0 {
                break;
            }
            l.input_grad_into(&sc.dm, r, (w, out), rows, (&mut sc.dcols, &mut sc.dmu));
            let aw = (&tape.abs_w[k][..], out);
            l.input_grad_into(&sc.dr, r, aw, rows, (&mut sc.dcols, &mut sc.drad));
            sc.dlo.clear();
            sc.dlo
                .extend(sc.dmu.iter().zip(&sc.drad).map(|(m, d)| 0.5 * (m - d)));
            sc.dhi.clear();
            sc.dhi
                .extend(sc.dmu.iter().zip(&sc.drad).map(|(m, d)| 0.5 * (m + d)));
        }
        tape.scratch = sc;
    }
}

/// The centre and radius of the box `[lo, hi]`.
fn centre_radius(lo: &[f32], hi: &[f32], mu: &mut Vec<f32>, rad: &mut Vec<f32>) {
    mu.clear();
    mu.extend(lo.iter().zip(hi).map(|(a, b)| 0.5 * (a + b)));
    rad.clear();
    rad.extend(lo.iter().zip(hi).map(|(a, b)| 0.5 * (b - a)));
}

/// [`centre_radius`] of the box `[relu(lo), relu(hi)]`.
fn relu_centre_radius(lo: &[f32], hi: &[f32], mu: &mut Vec<f32>, rad: &mut Vec<f32>) {
    mu.clear();
    mu.extend(
        lo.iter()
            .zip(hi)
            .map(|(a, b)| 0.5 * (a.max(0.0) + b.max(0.0))),
    );
    rad.clear();
    rad.extend(
        lo.iter()
            .zip(hi)
            .map(|(a, b)| 0.5 * (b.max(0.0) - a.max(0.0))),
    );
}

/// The saved network's format stamp (`net.json`; weights in `weights.bin`, f32 little-endian,
/// each layer's `w` then `b`).
pub const CONVNET_FORMAT: &str = "serl-bench/convnet/1";

impl ConvNet {
    /// Writes `dir/net.json` (shapes and `meta`) and `dir/weights.bin`.
    pub fn save(&self, dir: &Path, meta: serde_json::Value) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(io(format!("creating {}", dir.display())))?;
        let shapes: Vec<serde_json::Value> = self
            .layers
            .iter()
            .map(|l| serde_json::json!({"geom": l.geom, "inputs": l.inputs, "out": l.out}))
            .collect();
        let head = serde_json::json!({"format": CONVNET_FORMAT, "input": self.input,
            "layers": shapes, "meta": meta});
        let text = serde_json::to_string_pretty(&head).expect("json");
        std::fs::write(dir.join("net.json"), text).map_err(io("writing net.json"))?;
        let bytes: Vec<u8> = self
            .params()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        std::fs::write(dir.join("weights.bin"), bytes).map_err(io("writing weights.bin"))
    }

    /// Reads a network [`ConvNet::save`] wrote, with its `meta`.
    pub fn load(dir: &Path) -> Result<(ConvNet, serde_json::Value)> {
        let bad = |m: String| AlgoError::Checkpoint {
            path: dir.display().to_string(),
            message: m,
        };
        let text = std::fs::read_to_string(dir.join("net.json"))
            .map_err(io(format!("reading {}/net.json", dir.display())))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("net.json: {e}")))?;
        if v["format"] != CONVNET_FORMAT {
            return Err(bad(format!(
                "format {} is not {CONVNET_FORMAT}",
                v["format"]
            )));
        }
        let input = serde_json::from_value(v["input"].clone()).map_err(|e| bad(e.to_string()))?;
        let shapes: Vec<Layer> = v["layers"]
            .as_array()
            .ok_or_else(|| bad("net.json has no layers".into()))?
            .iter()
            .map(|l| {
                let (inputs, out) = (l["inputs"].as_u64(), l["out"].as_u64());
                let (Some(inputs), Some(out)) = (inputs, out) else {
                    return Err(bad("a layer without sizes".into()));
                };
                Ok(Layer {
                    geom: serde_json::from_value(l["geom"].clone())
                        .map_err(|e| bad(e.to_string()))?,
                    inputs: inputs as usize,
                    out: out as usize,
                    w: vec![0.0; (inputs * out) as usize],
                    b: vec![0.0; out as usize],
                })
            })
            .collect::<Result<_>>()?;
        let mut net = ConvNet {
            input,
            layers: shapes,
        };
        let bytes = std::fs::read(dir.join("weights.bin"))
            .map_err(io(format!("reading {}/weights.bin", dir.display())))?;
        let want: usize = net.params().map(|p| p.len() * 4).sum();
        if bytes.len() != want {
            return Err(bad(format!(
                "weights.bin has {} bytes, the shapes need {want}",
                bytes.len()
            )));
        }
        let mut it = bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
        for p in net.params_mut() {
            p.iter_mut().for_each(|v| *v = it.next().unwrap_or(0.0));
        }
        Ok((net, v["meta"].clone()))
    }
}

impl Layer {
    fn init(geom: Option<Geom>, inputs: usize, out: usize, rng: &mut StdRng) -> Layer {
        let bound = 1.0 / (inputs as f32).sqrt();
        let mut u =
            |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-bound..bound)).collect() };
        Layer {
            geom,
            inputs,
            out,
            w: u(inputs * out),
            b: u(out),
        }
    }

    /// Whether this layer's forward pass on `batch` samples is a [`direct_conv`] (same bits as
    /// im2col and the product, no input matrix).
    fn direct(&self, batch: usize) -> bool {
        DIRECT.get()
            && self
                .geom
                .is_some_and(|g| direct_conv::applies(&g, self.out, batch))
    }

    /// Rows of this layer's input matrix for `batch` samples.
    fn rows(&self, batch: usize) -> usize {
        self.geom.map_or(batch, |g| batch * g.positions())
    }

    /// The input matrix `[rows, inputs]` into `cols`, reusing its buffer: im2col of each sample,
    /// or the input itself.
    fn columns_into(&self, x: &[f32], batch: usize, cols: &mut Vec<f32>) {
        let Some(g) = self.geom else {
            cols.clear();
            cols.extend_from_slice(x);
            return;
        };
        let per = g.h * g.w * g.c;
        cols.resize(batch * g.positions() * g.cols(), 0.0);
        for (src, dst) in x
            .chunks_exact(per)
            .zip(cols.chunks_exact_mut(g.positions() * g.cols()))
        {
            im2col(&g, src, dst);
        }
    }

    /// z = cols · w + b.
    fn affine(&self, cols: &[f32], rows: usize, w: &[f32], b: Option<&[f32]>, z: &mut [f32]) {
        affine_with(cols, rows, self.inputs, self.out, w, b, z)
    }

    /// [`Layer::input_grad`] into `dx`, with `dcols` as its column buffer (both reused).
    fn input_grad_into(
        &self,
        dz: &[f32],
        rows: usize,
        (w, out): (&[f32], usize),
        batch: usize,
        (dcols, dx): (&mut Vec<f32>, &mut Vec<f32>),
    ) {
        let Some(g) = self.geom else {
            let d = sized(dx, rows * self.inputs);
            input_grad::input_grad(rows, self.inputs, out, dz, w, d);
            return;
        };
        let d = sized(dcols, rows * self.inputs);
        input_grad::input_grad(rows, self.inputs, out, dz, w, d);
        let per = g.h * g.w * g.c;
        dx.clear();
        dx.resize(batch * per, 0.0);
        for (src, dst) in dcols
            .chunks_exact(g.positions() * g.cols())
            .zip(dx.chunks_exact_mut(per))
        {
            col2im_add(&g, src, dst);
        }
    }

    /// ∂L/∂input (sample layout) from ∂L/∂z, through the weights `w` (`[inputs, out]`).
    fn input_grad(&self, dz: &[f32], rows: usize, w: (&[f32], usize), batch: usize) -> Vec<f32> {
        let (mut dcols, mut dx) = (Vec::new(), Vec::new());
        self.input_grad_into(dz, rows, w, batch, (&mut dcols, &mut dx));
        dx
    }
}

fn affine_with(
    cols: &[f32],
    rows: usize,
    k: usize,
    out: usize,
    w: &[f32],
    b: Option<&[f32]>,
    z: &mut [f32],
) {
    matmul(rows, out, k, z, false, (cols, k, 1), (w, out, 1));
    if let Some(b) = b {
        for row in z.chunks_exact_mut(out) {
            row.iter_mut().zip(b).for_each(|(v, bj)| *v += bj);
        }
    }
}

/// ReLU's slope at a value (its output, or its pre-activation): 1 where positive.
fn relu_slope(v: f32) -> f32 {
    if v > 0.0 { 1.0 } else { 0.0 }
}

fn col_sums(dz: &[f32], out: usize, acc: &mut [f32]) {
    for row in dz.chunks_exact(out) {
        acc.iter_mut().zip(row).for_each(|(a, d)| *a += d);
    }
}

/// `m[rows, out] · c[out, q]`.
fn fold(m: &[f32], rows: usize, out: usize, c: &[f32], q: usize) -> Vec<f32> {
    let mut r = vec![0f32; rows * q];
    matmul(rows, q, out, &mut r, false, (m, out, 1), (c, q, 1));
    r
}

/// acc[rows, out] += g[rows, q] · cᵀ (the gradient through [`fold`]).
fn unfold_add(g: &[f32], rows: usize, out: usize, c: &[f32], q: usize, acc: &mut [f32]) {
    matmul(rows, out, q, acc, true, (g, q, 1), (c, 1, q));
}

/// One sample's `[H, W, C]` as `[positions, k·k·C]`: row (oy, ox) holds rows oy·s.. of the
/// kernel window, each `k·C` contiguous values.
fn im2col(g: &Geom, x: &[f32], cols: &mut [f32]) {
    let (kc, kk) = (g.k * g.c, g.cols());
    for oy in 0..g.oh {
        for ox in 0..g.ow {
            let p = oy * g.ow + ox;
            for ky in 0..g.k {
                let src = ((oy * g.s + ky) * g.w + ox * g.s) * g.c;
                cols[p * kk + ky * kc..p * kk + (ky + 1) * kc].copy_from_slice(&x[src..src + kc]);
            }
        }
    }
}

/// The transpose of [`im2col`]: adds each column entry back onto the input value it came from.
fn col2im_add(g: &Geom, cols: &[f32], dx: &mut [f32]) {
    let (kc, kk) = (g.k * g.c, g.cols());
    for oy in 0..g.oh {
        for ox in 0..g.ow {
            let p = oy * g.ow + ox;
            for ky in 0..g.k {
                let dst = ((oy * g.s + ky) * g.w + ox * g.s) * g.c;
                let src = &cols[p * kk + ky * kc..p * kk + (ky + 1) * kc];
                dx[dst..dst + kc]
                    .iter_mut()
                    .zip(src)
                    .for_each(|(d, s)| *d += s);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `--dqn-preset small`'s network (16@4s2 → 16@3s2 → 256 → 4) on `input` frames.
    fn preset_net(input: (usize, usize, usize)) -> ConvNet {
        let conv = |kernel| ConvSpec {
            channels: 16,
            kernel,
            stride: 2,
        };
        ConvNet::new(input, &[conv(4), conv(3)], &[256], 4, 3).unwrap()
    }

    /// [`ConvNet::unseen_input`] names exactly the columns and rows whose pixels move no output:
    /// changing one there leaves Q unchanged, changing the last pixel before them does not.
    #[test]
    fn the_unseen_rows_and_columns_are_those_no_output_reads() {
        let cases = [
            ((56, 32, 1), (0, 0)),
            ((72, 26, 1), (0, 2)),
            ((64, 28, 1), (0, 0)),
            ((42, 42, 1), (2, 2)),
        ];
        for (frame, want) in cases {
            let net = preset_net(frame);
            assert_eq!(net.unseen_input(), want, "{frame:?}");
            let (h, w, _) = frame;
            let x = vec![0.5f32; h * w];
            let q0 = net.forward(&x, 1);
            let moves = |r: usize, c: usize| {
                let mut y = x.clone();
                y[r * w + c] = 1.0;
                net.forward(&y, 1) != q0
            };
            let (rows, cols) = want;
            assert!(moves(h / 2, w - 1 - cols) && moves(h - 1 - rows, w / 2));
            (w - cols..w).for_each(|c| assert!(!moves(h / 2, c), "column {c} of {frame:?}"));
            (h - rows..h).for_each(|r| assert!(!moves(r, w / 2), "row {r} of {frame:?}"));
        }
    }

    /// The preset's convolutions computed by [`direct_conv`] (where it applies on this CPU)
    /// give the bits of im2col and gemm: every output of the forward pass, of a second pass on
    /// its tape, and every gradient of the backward pass (whose input matrices the direct pass
    /// left to build), on the 56 × 32 and 42 × 42 frames, for 8 samples and for 1 (acting).
    #[test]
    fn a_direct_convolution_gives_the_bits_of_im2col_and_the_product() {
        for frame in [(56, 32, 4), (42, 42, 4)] {
            for rows in [8, 1] {
                let n = preset_net(frame);
                let mut other = n.clone();
                other.params_mut().flatten().for_each(|v| *v *= 0.75);
                let x = input(rows * n.input_size(), 5);
                let dy = input(rows * n.output_size(), 6);
                let pass = |direct: bool| {
                    set_direct_convolutions(direct);
                    let (mut tape, mut grads) = (ConvTape::default(), n.zeros_like());
                    other.forward_tape(&x, rows, &mut tape);
                    n.forward_tape_again(&mut tape);
                    let again = tape.outs.clone();
                    n.forward_tape(&x, rows, &mut tape);
                    n.backward(&tape, &dy, Some(&mut grads), false);
                    set_direct_convolutions(true);
                    (again, tape.outs, grads)
                };
                let bits = |v: &[Vec<f32>]| -> Vec<Vec<u32>> {
                    v.iter()
                        .map(|l| l.iter().map(|x| x.to_bits()).collect())
                        .collect()
                };
                let ((a1, o1, g1), (a2, o2, g2)) = (pass(true), pass(false));
                assert_eq!((bits(&a1), bits(&o1)), (bits(&a2), bits(&o2)), "{frame:?}");
                let grads = |g: &ConvNet| bits(&g.params().cloned().collect::<Vec<_>>());
                assert_eq!(grads(&g1), grads(&g2), "{frame:?}, {rows} rows");
                let direct = n.layers[0].direct(rows);
                assert_eq!(direct, direct_conv::avx512(), "it runs where AVX-512 is");
            }
        }
        let tiny = preset_net((12, 12, 4));
        assert!(
            !tiny.layers[1].direct(1),
            "2 × 2 positions: gemm's small-size path"
        );
    }

    fn net() -> ConvNet {
        let convs = [
            ConvSpec {
                channels: 3,
                kernel: 3,
                stride: 2,
            },
            ConvSpec {
                channels: 4,
                kernel: 2,
                stride: 1,
            },
        ];
        ConvNet::new((9, 8, 2), &convs, &[5], 3, 7).unwrap()
    }

    fn input(n: usize, seed: u64) -> Vec<f32> {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..n).map(|_| rng.random_range(0.0..1.0)).collect()
    }

    /// A direct convolution of one `[H, W, C]` sample, for comparison.
    fn direct(x: &[f32], (_, w, c): (usize, usize, usize), l: &Layer) -> Vec<f32> {
        let g = l.geom.unwrap();
        let mut out = vec![0f32; g.positions() * l.out];
        for oy in 0..g.oh {
            for ox in 0..g.ow {
                for o in 0..l.out {
                    let mut s = l.b[o];
                    for ky in 0..g.k {
                        for kx in 0..g.k {
                            for ch in 0..c {
                                let v = x[((oy * g.s + ky) * w + ox * g.s + kx) * c + ch];
                                s += v * l.w[((ky * g.k + kx) * c + ch) * l.out + o];
                            }
                        }
                    }
                    out[(oy * g.ow + ox) * l.out + o] = s.max(0.0);
                }
            }
        }
        out
    }

    #[test]
    fn the_first_convolution_is_a_direct_convolution() {
        let n = net();
        let x = input(n.input_size(), 1);
        let mut tape = ConvTape::default();
        n.forward_tape(&x, 1, &mut tape);
        let want = direct(&x, n.input, &n.layers[0]);
        for (a, b) in tape.outs[0].iter().zip(&want) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        assert_eq!(n.layers[1].geom.unwrap().oh, 3, "9 → 4 → 3 rows");
        assert_eq!(n.output_size(), 3);
    }

    /// Double DQN's second pass on s′ (another network of the same shape, on the tape the first
    /// left) gives the tape of a fresh pass, bit for bit; a tape of another shape is refused.
    #[test]
    fn a_pass_again_on_the_tape_equals_a_fresh_pass() {
        let x = input(3 * net().input_size(), 2);
        let dense = |seed| ConvNet::new((9, 8, 2), &[], &[5], 3, seed).unwrap();
        let mut other = net();
        other
            .params_mut()
            .flatten()
            .for_each(|v| *v = 0.5 * *v - 0.01);
        for (first, second) in [(net(), other), (dense(1), dense(2))] {
            let (mut again, mut fresh) = (ConvTape::default(), ConvTape::default());
            first.forward_tape(&x, 3, &mut again);
            second.forward_tape_again(&mut again);
            second.forward_tape(&x, 3, &mut fresh);
            assert_eq!((again.outs, again.cols), (fresh.outs, fresh.cols));
        }
        let mut tape = ConvTape::default();
        net().forward_tape(&x, 3, &mut tape);
        let refused = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            dense(1).forward_tape_again(&mut tape)
        }));
        assert!(
            refused.is_err(),
            "a convolutional network's tape, a dense network"
        );
    }

    /// L = Σ c ⊙ y for fixed c; its gradient by finite differences in f64 over a few parameters.
    #[test]
    fn backward_matches_finite_differences() {
        let mut n = net();
        let rows = 2;
        let x = input(rows * n.input_size(), 2);
        let c = input(rows * n.output_size(), 3);
        let loss = |n: &ConvNet| -> f64 {
            n.forward(&x, rows)
                .iter()
                .zip(&c)
                .map(|(y, c)| (*y as f64) * (*c as f64))
                .sum()
        };
        let mut tape = ConvTape::default();
        n.forward_tape(&x, rows, &mut tape);
        let mut g = n.zeros_like();
        n.backward(&tape, &c, Some(&mut g), false);
        check_grads(&mut n, &g, &loss);
    }

    fn check_grads(n: &mut ConvNet, g: &ConvNet, loss: &dyn Fn(&ConvNet) -> f64) {
        let h = 1e-2f32;
        for layer in 0..n.layers.len() {
            for idx in [0usize, 5, 11] {
                let i = idx % n.layers[layer].w.len();
                let keep = n.layers[layer].w[i];
                n.layers[layer].w[i] = keep + h;
                let up = loss(n);
                n.layers[layer].w[i] = keep - h;
                let down = loss(n);
                n.layers[layer].w[i] = keep;
                let fd = (up - down) / (2.0 * h as f64);
                let an = g.layers[layer].w[i] as f64;
                assert!(
                    (fd - an).abs() < 2e-2 * (1.0 + an.abs()),
                    "layer {layer} w[{i}]: {fd} vs {an}"
                );
            }
        }
    }

    fn dueling(q: usize) -> Vec<f32> {
        // [1 + q, q]: Q_a = V + A_a − mean(A).
        let mut c = vec![0f32; (1 + q) * q];
        for a in 0..q {
            c[a] = 1.0;
            for b in 0..q {
                c[(1 + b) * q + a] = if a == b { 1.0 } else { 0.0 } - 1.0 / q as f32;
            }
        }
        c
    }

    #[test]
    fn sampled_inputs_never_leave_the_bounds() {
        let n = net();
        let x = input(n.input_size(), 4);
        let eps = 0.05f32;
        let lo: Vec<f32> = x.iter().map(|v| v - eps).collect();
        let hi: Vec<f32> = x.iter().map(|v| v + eps).collect();
        let c = dueling(2);
        for combine in [None, Some((c.as_slice(), 2))] {
            let tape = n.ibp_tape(&lo, &hi, 1, combine);
            let (bl, bh) = tape.bounds();
            let mut rng = StdRng::seed_from_u64(5);
            for _ in 0..300 {
                let s: Vec<f32> = x.iter().map(|v| v + rng.random_range(-eps..=eps)).collect();
                let y = n.forward(&s, 1);
                let y = match combine {
                    Some((c, q)) => fold(&y, 1, 3, c, q),
                    None => y,
                };
                for ((v, l), h) in y.iter().zip(bl).zip(bh) {
                    assert!(*v >= l - 1e-4 && *v <= h + 1e-4, "{v} outside [{l}, {h}]");
                }
            }
        }
        // A box of radius 0 bounds the output itself.
        let tape = n.ibp_tape(&x, &x, 1, None);
        let y = n.forward(&x, 1);
        for ((v, l), h) in y.iter().zip(tape.bounds().0).zip(tape.bounds().1) {
            assert!((v - l).abs() < 1e-5 && (v - h).abs() < 1e-5);
        }
    }

    /// One tape reused over passes of other batch sizes gives, bit for bit, the bounds and
    /// gradients of a fresh tape (the buffers it keeps are overwritten or cleared, never read).
    #[test]
    fn a_reused_ibp_tape_equals_a_fresh_one() {
        let n = ConvNet::new(
            (12, 12, 2),
            &[ConvSpec {
                channels: 4,
                kernel: 4,
                stride: 2,
            }],
            &[16],
            5,
            3,
        )
        .unwrap();
        let c = input(5 * 4, 3);
        let pass = |rows: usize, t: &mut IbpTape| {
            let x = input(rows * n.input_size(), rows as u64);
            let lo: Vec<f32> = x.iter().map(|v| v - 0.02).collect();
            let hi: Vec<f32> = x.iter().map(|v| v + 0.03).collect();
            n.ibp_tape_into(&lo, &hi, rows, Some((&c, 4)), t);
            let (bl, bh) = (t.bounds().0.to_vec(), t.bounds().1.to_vec());
            let (dl, dh) = (input(bl.len(), 11), input(bh.len(), 12));
            let mut g = n.zeros_like();
            n.ibp_backward(t, &dl, &dh, &mut g);
            (bl, bh, g)
        };
        let mut reused = IbpTape::default();
        for rows in [3, 1, 3, 2] {
            assert_eq!(
                pass(rows, &mut reused),
                pass(rows, &mut IbpTape::default()),
                "{rows}"
            );
        }
    }

    #[test]
    fn ibp_backward_matches_finite_differences() {
        let mut n = ConvNet::new(
            (6, 6, 1),
            &[ConvSpec {
                channels: 2,
                kernel: 3,
                stride: 1,
            }],
            &[4],
            3,
            9,
        )
        .unwrap();
        let rows = 2;
        let x = input(rows * n.input_size(), 6);
        let lo: Vec<f32> = x.iter().map(|v| v - 0.1).collect();
        let hi: Vec<f32> = x.iter().map(|v| v + 0.1).collect();
        let c = dueling(2);
        let (cl, ch) = (input(rows * 2, 7), input(rows * 2, 8));
        let loss = |n: &ConvNet| -> f64 {
            let t = n.ibp_tape(&lo, &hi, rows, Some((&c, 2)));
            let (bl, bh) = t.bounds();
            let a: f64 = bl
                .iter()
                .zip(&cl)
                .map(|(b, w)| (*b as f64) * (*w as f64))
                .sum();
            a + bh
                .iter()
                .zip(&ch)
                .map(|(b, w)| (*b as f64) * (*w as f64))
                .sum::<f64>()
        };
        let mut t = n.ibp_tape(&lo, &hi, rows, Some((&c, 2)));
        let mut g = n.zeros_like();
        n.ibp_backward(&mut t, &cl, &ch, &mut g);
        check_grads(&mut n, &g, &loss);
    }

    #[test]
    fn a_saved_network_loads_equal_and_a_truncated_one_is_refused() {
        let n = net();
        let dir = std::env::temp_dir().join(format!("serl-convnet-{}", std::process::id()));
        n.save(&dir, serde_json::json!({"actions": 3})).unwrap();
        let (m, meta) = ConvNet::load(&dir).unwrap();
        assert_eq!(m, n);
        assert_eq!(meta["actions"], 3);
        let w = std::fs::read(dir.join("weights.bin")).unwrap();
        std::fs::write(dir.join("weights.bin"), &w[..w.len() - 4]).unwrap();
        let e = ConvNet::load(&dir).unwrap_err().to_string();
        assert!(e.contains("weights.bin has"), "{e}");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_kernel_larger_than_its_input_is_refused() {
        let e = ConvNet::new(
            (4, 4, 1),
            &[ConvSpec {
                channels: 2,
                kernel: 5,
                stride: 1,
            }],
            &[],
            2,
            0,
        );
        assert!(e.unwrap_err().to_string().contains("does not fit"));
    }
}
