//! Fully connected networks on plain `f32` buffers with hand-written backpropagation: the hot
//! loops' engine (TD3+BC, acting with batch 1), where burn's autodiff graph, its per-operation
//! allocations and copies cost more than the arithmetic (docs/performance.md: the matrix products
//! were 40 % of a TD3+BC iteration on burn-flex). The products themselves are the `gemm` crate's,
//! the kernels burn-flex calls, with its AVX-512 kernels enabled (`x86-v4`, chosen at run time).
//!
//! A [`Dense`] has the layout of an [`Mlp`] (weights `[in, out]` row-major, biases `[out]`,
//! Linear → activation → … → Linear) and converts both ways, so saved networks, checkpoints and
//! every burn-side user are unchanged. Backpropagation per layer, z = a·W + b, h = σ(z):
//! ∂L/∂W = aᵀ·∂L/∂z, ∂L/∂b = Σ_rows ∂L/∂z, ∂L/∂a = ∂L/∂z·Wᵀ, ∂L/∂z = ∂L/∂h ⊙ σ′ with
//! σ′ = 1[h > 0] (ReLU) or 1 − h² (tanh) — the same products burn's autodiff forms.
//! tests/dense_engine.rs checks outputs and gradients against burn's autodiff on the same weights.
use super::mlp::{Activation, Mlp};
use burn::tensor::Device;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A network's parameters (or gradients of the same shapes), per layer.
#[derive(Clone, Debug, PartialEq)]
pub struct Dense {
    /// Layer widths, input first.
    pub sizes: Vec<usize>,
    pub activation: Activation,
    /// Per layer, row-major `[in, out]`.
    pub w: Vec<Vec<f32>>,
    /// Per layer, `[out]`.
    pub b: Vec<Vec<f32>>,
}

/// What a forward pass keeps for the backward pass: the input of every layer (the network's input
/// first, then the hidden activations) and the output.
#[derive(Clone, Debug, Default)]
pub struct Tape {
    rows: usize,
    inputs: Vec<Vec<f32>>,
    output: Vec<f32>,
}

impl Tape {
    /// The network's output of the recorded pass, row-major `[rows, out]`.
    pub fn output(&self) -> &[f32] {
        &self.output
    }
    pub fn rows(&self) -> usize {
        self.rows
    }
}

/// Threads a matrix product may use ([`set_threads`]).
static THREADS: AtomicUsize = AtomicUsize::new(1);

/// Lets every product of `nn` use up to `n` threads (as `torch.set_num_threads`; 1, the default,
/// keeps each process on one core, which a sweep of N jobs on N cores wants). The numbers do not
/// depend on it: gemm splits a product's rows and columns among threads, never its sums (each
/// output is reduced over k in the same order), and a test pins that bit for bit.
pub fn set_threads(n: usize) {
    THREADS.store(n.max(1), Ordering::Relaxed);
}

/// The threads a product may use.
pub fn threads() -> usize {
    THREADS.load(Ordering::Relaxed)
}

/// `dst = [dst +] A·B` for row-major `A` `[m, k]` and `B` `[k, n]` given by (data, row stride,
/// column stride), so that transposes are strides; `dst` is row-major `[m, n]`. Up to
/// [`threads`] threads (gemm keeps small products on one).
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    accumulate: bool,
    (a, a_rs, a_cs): (&[f32], usize, usize),
    (b, b_rs, b_cs): (&[f32], usize, usize),
) {
    assert!(dst.len() >= m * n, "matmul: destination too small");
    assert!(m == 0 || k == 0 || a.len() > (m - 1) * a_rs + (k - 1) * a_cs);
    assert!(n == 0 || k == 0 || b.len() > (k - 1) * b_rs + (n - 1) * b_cs);
    // SAFETY: the asserts above keep every index gemm reads or writes inside the slices.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs as isize,
            a_rs as isize,
            b.as_ptr(),
            b_cs as isize,
            b_rs as isize,
            if accumulate { 1.0 } else { 0.0 },
            1.0,
            false,
            false,
            false,
            match threads() {
                1 => gemm::Parallelism::None,
                n => gemm::Parallelism::Rayon(n),
            },
        );
    }
}

impl Dense {
    /// The same network as `mlp` (its weights copied).
    pub fn from_mlp(mlp: &Mlp) -> Dense {
        let (w, b) = mlp.weights().into_iter().unzip();
        Dense {
            sizes: mlp.sizes(),
            activation: mlp.activation(),
            w,
            b,
        }
    }
    /// This network as a burn [`Mlp`] on `device`.
    pub fn to_mlp(&self, device: &Device) -> Mlp {
        let layers: Vec<(Vec<f32>, Vec<f32>)> =
            self.w.iter().cloned().zip(self.b.iter().cloned()).collect();
        Mlp::from_weights(&self.sizes, self.activation, layers, device)
    }
    /// Zeros of this network's shapes (a gradient accumulator).
    pub fn zeros_like(&self) -> Dense {
        Dense {
            sizes: self.sizes.clone(),
            activation: self.activation,
            w: self.w.iter().map(|w| vec![0.0; w.len()]).collect(),
            b: self.b.iter().map(|b| vec![0.0; b.len()]).collect(),
        }
    }
    pub fn input_size(&self) -> usize {
        self.sizes[0]
    }
    pub fn output_size(&self) -> usize {
        *self.sizes.last().expect("sizes")
    }
    /// Every parameter, layer by layer (weights then bias).
    pub fn params_mut(&mut self) -> impl Iterator<Item = &mut Vec<f32>> {
        self.w
            .iter_mut()
            .zip(self.b.iter_mut())
            .flat_map(|(w, b)| [w, b])
    }
    pub fn params(&self) -> impl Iterator<Item = &Vec<f32>> {
        self.w.iter().zip(self.b.iter()).flat_map(|(w, b)| [w, b])
    }

    /// Forward pass on `rows` inputs (row-major `[rows, in]`), recording into `tape`.
    pub fn forward_tape(&self, x: &[f32], rows: usize, tape: &mut Tape) {
        assert_eq!(x.len(), rows * self.input_size(), "Dense: input size");
        let n = self.w.len();
        tape.rows = rows;
        tape.inputs.resize_with(n, Vec::new);
        tape.inputs[0].clear();
        tape.inputs[0].extend_from_slice(x);
        for k in 0..n {
            let (i, o) = (self.sizes[k], self.sizes[k + 1]);
            let mut z = std::mem::take(if k + 1 < n {
                &mut tape.inputs[k + 1]
            } else {
                &mut tape.output
            });
            z.resize(rows * o, 0.0);
            matmul(
                rows,
                o,
                i,
                &mut z,
                false,
                (&tape.inputs[k], i, 1),
                (&self.w[k], o, 1),
            );
            let hidden = k + 1 < n;
            for row in z.chunks_exact_mut(o) {
                for (v, b) in row.iter_mut().zip(&self.b[k]) {
                    *v += b;
                    if hidden {
                        *v = self.activation.apply(*v);
                    }
                }
            }
            if hidden {
                tape.inputs[k + 1] = z;
            } else {
                tape.output = z;
            }
        }
    }

    /// Backward pass of the pass recorded in `tape`, given ∂L/∂y (`[rows, out]`): adds the
    /// parameter gradients into `grads` when given, and returns ∂L/∂x (`[rows, in]`) when
    /// `input_grad` is set (a network used only to pass gradients on, such as the critic in an
    /// actor loss, needs no parameter gradients).
    pub fn backward(
        &self,
        tape: &Tape,
        dy: &[f32],
        mut grads: Option<&mut Dense>,
        input_grad: bool,
    ) -> Option<Vec<f32>> {
        let (rows, n) = (tape.rows, self.w.len());
        assert_eq!(
            dy.len(),
            rows * self.output_size(),
            "Dense: output gradient size"
        );
        let mut dz = dy.to_vec();
        for k in (0..n).rev() {
            let (i, o) = (self.sizes[k], self.sizes[k + 1]);
            let a = &tape.inputs[k];
            if let Some(g) = grads.as_deref_mut() {
                matmul(i, o, rows, &mut g.w[k], true, (a, 1, i), (&dz, o, 1));
                for row in dz.chunks_exact(o) {
                    g.b[k].iter_mut().zip(row).for_each(|(gb, d)| *gb += d);
                }
            }
            if k == 0 && !input_grad {
                return None;
            }
            let mut da = vec![0f32; rows * i];
            matmul(rows, i, o, &mut da, false, (&dz, o, 1), (&self.w[k], 1, o));
            if k > 0 {
                da.iter_mut()
                    .zip(a)
                    .for_each(|(d, h)| *d *= self.activation.derivative_at_output(*h));
            }
            dz = da;
        }
        Some(dz)
    }

    /// Forward pass without a tape (acting, targets). Batch 1 runs plain loops: at these sizes a
    /// library call costs more than the arithmetic.
    pub fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        if rows == 1 {
            return self.forward_one(x);
        }
        let mut tape = Tape::default();
        self.forward_tape(x, rows, &mut tape);
        tape.output
    }

    /// One input, by plain loops over the `[in, out]` rows of each layer.
    pub fn forward_one(&self, x: &[f32]) -> Vec<f32> {
        assert_eq!(x.len(), self.input_size(), "Dense: input size");
        let n = self.w.len();
        let mut h = x.to_vec();
        for k in 0..n {
            let mut z = self.b[k].clone();
            layer_one(&h, &self.w[k], &mut z);
            if k + 1 < n {
                z.iter_mut().for_each(|v| *v = self.activation.apply(*v));
            }
            h = z;
        }
        h
    }

    /// Polyak averaging: self ← τ·source + (1 − τ)·self, parameter by parameter (as
    /// [`Mlp::polyak_from`]).
    pub fn polyak_from(&mut self, source: &Dense, tau: f32) {
        for (t, s) in self.params_mut().zip(source.params()) {
            t.iter_mut()
                .zip(s)
                .for_each(|(t, s)| *t = *t * (1.0 - tau) + s * tau);
        }
    }
}

/// z += Σ_i x_i · W[i, :] for row-major `w` `[x.len(), z.len()]`. The same loop compiled for
/// AVX-512 or AVX2 when the CPU has them (chosen at run time; the default x86-64 target has SSE2
/// only, 4 lanes): a 256-256 layer is ≈ 65k multiply-adds. Rust never fuses a multiply and an add,
/// so every variant rounds alike and gives the same bits.
fn layer_one(x: &[f32], w: &[f32], z: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports the features the function is compiled for.
            return unsafe { layer_one_avx512(x, w, z) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: as above.
            return unsafe { layer_one_avx2(x, w, z) };
        }
    }
    layer_one_plain(x, w, z)
}

/// Outputs in blocks of [`BLOCK`] held in registers while the input rows stream past, four rows
/// at a time: z_j += (x_i W_ij + x_{i+1} W_{i+1,j}) + (x_{i+2} W_{i+2,j} + x_{i+3} W_{i+3,j}), so the
/// chain of additions into each output — what bounds a 256-256 layer — is a quarter as long.
/// Outputs past the last full block (and input rows past the last four) add one row at a time.
/// Every variant below compiles this same code, and Rust never fuses a multiply with an add, so
/// all give the same bits.
const BLOCK: usize = 64;

#[inline(always)]
fn layer_one_plain(x: &[f32], w: &[f32], z: &mut [f32]) {
    let o = z.len();
    let quads = x.len() / 4 * 4;
    let full_blocks = o / BLOCK * BLOCK;
    for j0 in (0..full_blocks).step_by(BLOCK) {
        let row = |i: usize| -> &[f32; BLOCK] {
            w[i * o + j0..i * o + j0 + BLOCK]
                .try_into()
                .expect("a full block")
        };
        let mut acc: [f32; BLOCK] = z[j0..j0 + BLOCK].try_into().expect("a full block");
        for i in (0..quads).step_by(4) {
            let (r0, r1, r2, r3) = (row(i), row(i + 1), row(i + 2), row(i + 3));
            let (x0, x1, x2, x3) = (x[i], x[i + 1], x[i + 2], x[i + 3]);
            for t in 0..BLOCK {
                acc[t] += (x0 * r0[t] + x1 * r1[t]) + (x2 * r2[t] + x3 * r3[t]);
            }
        }
        for (i, xi) in x.iter().enumerate().skip(quads) {
            acc.iter_mut()
                .zip(row(i))
                .for_each(|(a, wij)| *a += xi * wij);
        }
        z[j0..j0 + BLOCK].copy_from_slice(&acc);
    }
    if full_blocks < o {
        for (xi, wrow) in x.iter().zip(w.chunks_exact(o)) {
            let tail = z[full_blocks..].iter_mut().zip(&wrow[full_blocks..]);
            tail.for_each(|(zj, wij)| *zj += xi * wij);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn layer_one_avx512(x: &[f32], w: &[f32], z: &mut [f32]) {
    layer_one_plain(x, w, z)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn layer_one_avx2(x: &[f32], w: &[f32], z: &mut [f32]) {
    layer_one_plain(x, w, z)
}

impl Activation {
    /// σ(z). Tanh is 1 − 2/(e^{2z} + 1), the form of burn-side networks ([`super::mlp::tanh`]):
    /// the C library's `tanhf` costs ≈ 20 ns, 2.6 µs of a 64-64 policy's 3 µs; this ≈ 5 ns. It
    /// saturates to ±1 exactly and differs from `tanhf` by ≤ 1.8e-7.
    pub fn apply(self, z: f32) -> f32 {
        match self {
            Activation::Relu => z.max(0.0),
            Activation::Tanh => 1.0 - 2.0 / ((2.0 * z).exp() + 1.0),
        }
    }
    /// σ′ expressed through the output h = σ(z).
    pub fn derivative_at_output(self, h: f32) -> f32 {
        match self {
            Activation::Relu => {
                if h > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            Activation::Tanh => 1.0 - h * h,
        }
    }
}

/// burn's Adam ε, the default of every [`Adam`] here.
pub const ADAM_EPSILON: f32 = 1e-5;

/// Adam (Kingma & Ba 2015) in burn's form, so that moving a loop off burn keeps its optimiser:
/// m ← β₁m + (1 − β₁)g, v ← β₂v + (1 − β₂)g², θ ← θ − lr · m·c / (√v + ε·√(1 − β₂ᵗ)) with
/// c = √(1 − β₂ᵗ) / (1 − β₁ᵗ); burn's defaults β₁ = 0.9, β₂ = 0.999, ε = [`ADAM_EPSILON`]
/// (PyTorch's ε is 1e-8; burn's is kept, as the burn-side loops used it).
#[derive(Clone, Debug)]
pub struct Adam {
    pub beta_1: f32,
    pub beta_2: f32,
    pub epsilon: f32,
    pub(crate) time: i32,
    /// First and second moments, one buffer per parameter tensor, in the order stepped.
    pub(crate) m: Vec<Vec<f32>>,
    pub(crate) v: Vec<Vec<f32>>,
}

impl Adam {
    /// An optimiser for `net`'s parameters with burn's defaults.
    pub fn new(net: &Dense) -> Adam {
        Adam::for_params(net.params())
    }
    /// An optimiser for any list of parameter tensors (several networks stepped as one, say),
    /// with burn's defaults. Adam is elementwise, so this is one optimiser over all of them.
    pub fn for_params<'a>(params: impl Iterator<Item = &'a Vec<f32>>) -> Adam {
        let m: Vec<Vec<f32>> = params.map(|p| vec![0.0; p.len()]).collect();
        Adam {
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: ADAM_EPSILON,
            time: 0,
            v: m.clone(),
            m,
        }
    }
    /// The length of every parameter tensor this optimiser steps.
    pub fn lengths(&self) -> Vec<usize> {
        self.m.iter().map(Vec::len).collect()
    }
    /// One step of `net` along `grads` with learning rate `lr`.
    pub fn step(&mut self, lr: f64, net: &mut Dense, grads: &Dense) {
        self.step_params(lr, net.params_mut(), grads.params());
    }
    /// One step of the parameter tensors `params` along `grads` (same order and lengths as at
    /// construction).
    pub fn step_params<'a>(
        &mut self,
        lr: f64,
        params: impl Iterator<Item = &'a mut Vec<f32>>,
        grads: impl Iterator<Item = &'a Vec<f32>>,
    ) {
        let step = self.next_step(lr);
        let moments = self.m.iter_mut().zip(self.v.iter_mut());
        for ((p, g), (m, v)) in params.zip(grads).zip(moments) {
            step.apply(p, g, m, v);
        }
    }
    /// Counts one more step and returns its constants, for a caller that applies it to slices of
    /// the tensors itself (on several threads, say) with [`AdamStep::apply`].
    pub fn next_step(&mut self, lr: f64) -> AdamStep {
        self.time += 1;
        let (b1, b2) = (self.beta_1, self.beta_2);
        let bc2_sqrt = (1.0 - b2.powi(self.time)).sqrt();
        AdamStep {
            b1,
            b2,
            c: bc2_sqrt / (1.0 - b1.powi(self.time)),
            eps: self.epsilon * bc2_sqrt,
            lr: lr as f32,
        }
    }
    /// The first and second moments of each parameter tensor, in the order stepped.
    pub fn moments_mut(&mut self) -> impl Iterator<Item = (&mut Vec<f32>, &mut Vec<f32>)> {
        self.m.iter_mut().zip(self.v.iter_mut())
    }
}

/// One Adam step's constants, the bias corrections folded in (Kingma & Ba 2015, Algorithm 1 with
/// ε scaled by √(1 − β₂ᵗ), as PyTorch and burn do): θ ← θ − lr · c · m / (√v + ε′).
#[derive(Clone, Copy, Debug)]
pub struct AdamStep {
    b1: f32,
    b2: f32,
    c: f32,
    eps: f32,
    lr: f32,
}

impl AdamStep {
    /// The step on (a slice of) one tensor: parameters `p`, gradient `g`, moments `m` and `v`, all
    /// of one length. Elementwise, so slices of a tensor may be stepped apart, in any order.
    pub fn apply(&self, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        self.apply_inline(p, g, m, v)
    }
    /// [`AdamStep::apply`], inlined into its caller, so that a caller compiled for more vector
    /// lanes (`#[target_feature]`) steps with them.
    #[inline(always)]
    pub fn apply_inline(&self, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        assert!(
            p.len() == m.len() && g.len() == m.len() && v.len() == m.len(),
            "Adam: parameter sizes"
        );
        let AdamStep { b1, b2, c, eps, lr } = *self;
        for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            *m = *m * b1 + g * (1.0 - b1);
            *v = *v * b2 + g * g * (1.0 - b2);
            *p -= (*m * c / (v.sqrt() + eps)) * lr;
        }
    }
}

/// Scales gradients so that their joint L2 norm is at most `max_norm` — PyTorch's
/// `clip_grad_norm_` as CleanRL calls it: ‖g‖ over every tensor together, and g ← g · max_norm /
/// (‖g‖ + 1e-6) when that factor is below 1. Returns the norm before clipping.
pub fn clip_grad_norm<'a>(grads: impl Iterator<Item = &'a mut Vec<f32>>, max_norm: f32) -> f32 {
    let grads: Vec<&mut Vec<f32>> = grads.collect();
    let total = grads
        .iter()
        .map(|g| g.iter().map(|x| x * x).sum::<f32>())
        .sum::<f32>()
        .sqrt();
    let coef = max_norm / (total + 1e-6);
    if coef < 1.0 {
        grads
            .into_iter()
            .for_each(|g| g.iter_mut().for_each(|x| *x *= coef));
    }
    total
}

/// Sets every value of `grads` to zero (before the next accumulation).
pub fn zero(grads: &mut Dense) {
    grads.params_mut().for_each(|p| p.fill(0.0));
}

/// While alive, this thread flushes subnormal floats to zero (x86 MXCSR FTZ and DAZ bits); the
/// previous mode comes back on drop, so code after the loop (MuJoCo stepping, say) is untouched.
/// Training loops hold one: gradients and Adam moments drift into the subnormal range, where each
/// operation costs ≈ 100 cycles — TD3+BC's iterations ran 2.4× slower by the end of a stage without
/// it (docs/performance.md). Values below 1.2e-38 become 0: no learning result can depend on them,
/// and the loop stays deterministic. A no-op on other architectures.
pub struct FlushSubnormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

impl FlushSubnormals {
    pub fn new() -> FlushSubnormals {
        #[cfg(target_arch = "x86_64")]
        #[allow(deprecated)]
        // SAFETY: only this thread's SSE rounding of subnormal results changes; restored on drop.
        unsafe {
            use std::arch::x86_64::{_mm_getcsr, _mm_setcsr};
            let saved = _mm_getcsr();
            _mm_setcsr(saved | 0x8040);
            FlushSubnormals { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        FlushSubnormals {}
    }
}

impl Default for FlushSubnormals {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for FlushSubnormals {
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        #[allow(deprecated)]
        // SAFETY: restores the mode saved by `new` on this thread.
        unsafe {
            std::arch::x86_64::_mm_setcsr(self.saved);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Products big enough for gemm to split among threads give the same bits on 1 and 2 threads
    /// (plain, transposed and accumulating, as the conv and dense passes call them).
    #[test]
    fn a_product_on_two_threads_equals_one_bit_for_bit() {
        let mut seed = 7u64;
        let mut data = |n: usize| -> Vec<f32> {
            (0..n)
                .map(|_| {
                    seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    (seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5
                })
                .collect()
        };
        for &(m, n, k) in &[
            (12_800, 16, 64),
            (64, 16, 12_800),
            (32, 256, 2_592),
            (300, 300, 300),
        ] {
            let (a, b, init) = (data(m * k), data(k * n), data(m * n));
            let run = |threads: usize, accumulate: bool, transposed: bool| {
                set_threads(threads);
                let mut dst = init.clone();
                let a_strides = if transposed { (1, m) } else { (k, 1) };
                matmul(
                    m,
                    n,
                    k,
                    &mut dst,
                    accumulate,
                    (&a, a_strides.0, a_strides.1),
                    (&b, n, 1),
                );
                set_threads(1);
                dst
            };
            for (acc, tr) in [(false, false), (true, false), (false, true)] {
                let one: Vec<u32> = run(1, acc, tr).iter().map(|v| v.to_bits()).collect();
                let two: Vec<u32> = run(2, acc, tr).iter().map(|v| v.to_bits()).collect();
                assert!(
                    one == two,
                    "{m}×{k}·{k}×{n} (accumulate {acc}, transposed {tr})"
                );
            }
        }
    }
}
