//! A convolution's forward pass straight from its channel-last input, without building the
//! im2col matrix: `z[p, o] = Σ_j x[window(p)]_j · W[j, o]` over the `k·k·C` inputs `j` of output
//! position `p`'s window, in im2col's order (kernel row, then column, then channel).
//!
//! It exists for speed only, and gives the same bits as im2col followed by the `gemm` crate's
//! product ([`super::conv`]'s other path): gemm's microkernels keep one accumulator per output,
//! start it at zero and add each product with one fused multiply-add, k in order, when the whole
//! of k fits one of its depth blocks (k ≤ 512) and the product is not one of its small-size
//! special cases (k ≤ 2, a row or column of one, or m·n ≤ 256). This kernel does the same, with
//! AVX-512 fused multiply-adds over 16 output channels, 8 positions at a time so that each weight
//! row loaded serves 8 of them. [`applies`] says when both hold; otherwise the caller takes
//! the im2col path. The tests in [`super::conv`] pin the bits against that path.
//!
//! Measured on the `--dqn-preset small` Pong network (8 samples, this machine, beside two
//! training runs): the 56 × 32 × 4 frame's first convolution (16@4s2) in 70 µs against 157–225 µs
//! for im2col and gemm, the second (16@3s2 on 27 × 15 × 16) in 33–37 µs against 58–77 µs; on
//! the Nature CNN's 32@8s4 it was slower than gemm (606 µs against 528 µs), which is why it is
//! kept to 16 output channels.
use super::conv::Geom;

/// Output channels the kernel computes (one AVX-512 register of f32).
const LANES: usize = 16;

/// Output positions computed together, each weight row loaded once for all of them.
const POSITIONS: usize = 8;

/// Whether [`forward`] runs for a layer of geometry `g` with `out` channels on `batch`
/// samples and gives im2col and gemm's bits (module doc): 16 channels, 3 ≤ k·k·C ≤ 512, more
/// than 16 rows in the product, and AVX-512 with FMA on this CPU.
pub fn applies(g: &Geom, out: usize, batch: usize) -> bool {
    let kk = g.k * g.k * g.c;
    out == LANES && (3..=512).contains(&kk) && batch * g.oh * g.ow > LANES && avx512()
}

#[cfg(target_arch = "x86_64")]
pub(crate) fn avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("fma")
}

#[cfg(not(target_arch = "x86_64"))]
pub(crate) fn avx512() -> bool {
    false
}

/// `z = conv(x) + b` for `batch` samples (`x` `[batch, H·W·C]`, `w` `[k·k·C, 16]`, `z`
/// `[batch·positions, 16]`). Panics unless [`applies`].
pub fn forward(g: &Geom, x: &[f32], w: &[f32], b: &[f32], batch: usize, z: &mut [f32]) {
    assert!(
        applies(g, LANES, batch),
        "direct_conv::forward: not applicable"
    );
    let (per, np) = (g.h * g.w * g.c, g.oh * g.ow);
    assert!(x.len() >= batch * per && z.len() >= batch * np * LANES);
    assert!(w.len() == g.k * g.k * g.c * LANES && b.len() == LANES);
    for (xs, zs) in x
        .chunks_exact(per)
        .zip(z.chunks_exact_mut(np * LANES))
        .take(batch)
    {
        // SAFETY: `applies` checked AVX-512F and FMA; the asserts above and `sample`'s bounds
        // (windows inside an [H, W, C] sample, rows inside z) keep every access in the slices.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            sample(g, xs, w, zs)
        };
    }
    for row in z[..batch * np * LANES].chunks_exact_mut(LANES) {
        row.iter_mut().zip(b).for_each(|(v, bj)| *v += bj);
    }
}

/// One sample's output positions, [`POSITIONS`] at a time (the last group repeats its last
/// position to fill the registers and stores only its own).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
unsafe fn sample(g: &Geom, x: &[f32], w: &[f32], z: &mut [f32]) {
    use std::arch::x86_64::*;
    let (kc, np, row) = (g.k * g.c, g.oh * g.ow, g.w * g.c);
    assert!(((g.oh - 1) * g.s + g.k - 1) * row + ((g.ow - 1) * g.s + g.k) * g.c <= x.len());
    let mut p = 0;
    while p < np {
        let q = (np - p).min(POSITIONS);
        let start = |i: usize| {
            let pp = p + i.min(q - 1);
            ((pp / g.ow) * g.s * g.w + (pp % g.ow) * g.s) * g.c
        };
        let starts: [usize; POSITIONS] = std::array::from_fn(start);
        let mut acc = [_mm512_setzero_ps(); POSITIONS];
        for ky in 0..g.k {
            let wrow = unsafe { w.as_ptr().add(ky * kc * LANES) };
            for j in 0..kc {
                let wv = unsafe { _mm512_loadu_ps(wrow.add(j * LANES)) };
                for (a, s) in acc.iter_mut().zip(&starts) {
                    let xv = unsafe { *x.get_unchecked(s + ky * row + j) };
                    *a = _mm512_fmadd_ps(_mm512_set1_ps(xv), wv, *a);
                }
            }
        }
        for (i, a) in acc.iter().take(q).enumerate() {
            unsafe { _mm512_storeu_ps(z.as_mut_ptr().add((p + i) * LANES), *a) };
        }
        p += q;
    }
}
