//! A layer's input gradient `∂L/∂a = ∂L/∂z · Wᵀ` (`dx[r, i] = Σ_o dz[r, o] · W[i, o]`, `W`
//! row-major `[inputs, out]`) for a few rows, without the copy of `W` the `gemm` crate makes.
//!
//! It exists for speed only, and gives gemm's bits: gemm reads `Wᵀ` through strides, so it packs
//! the whole of `W` (1,456 × 256 floats on the `--dqn-preset small` network at 56 × 32) on every
//! call, and then keeps one accumulator per output, started at zero, adding each product with one
//! fused multiply-add, `o` in order — whenever the whole of `out` fits one of its depth blocks
//! (`out` ≤ 512) and the product is not one of its small-size special cases (`out` ≤ 2, one row or
//! column, or rows · inputs ≤ 256). This kernel does the same with AVX2 FMAs over 8 rows, 8
//! inputs at a time, reading `W` in place, once. [`applies`] says when both hold; otherwise the
//! caller takes gemm. A test pins the bits against gemm.
//!
//! Measured (a throwaway timing, one thread, beside a training run on the other core, three
//! runs): 8 rows × 1,456 inputs × 256 outputs in 111, 126 and 242 µs against gemm's 377, 195 and
//! 392 µs; 4 rows in 236, 110, 112 against 178, 172, 179. It lost at 16 rows (373 against 266:
//! it reads W once per 8 rows), at 728 rows × 144 × 16 (233 against 38) and at 8 × 256 × 4 (2.5
//! against 1.1), so those keep gemm.
use super::dense::matmul;

/// Rows computed together: one AVX2 register of f32.
const ROWS: usize = 8;

/// Inputs computed together (independent accumulators to hide the FMA's latency).
const INPUTS: usize = 8;

/// Whether [`input_grad`] computes `rows × inputs` outputs over `out` with its kernel: where it
/// gives gemm's bits (module doc: 3 ≤ out ≤ 512, two rows or more, rows · inputs > 256) on this
/// CPU and was measured faster (2 to 8 rows, W of 256 inputs or more and 64 outputs or more).
pub fn applies(rows: usize, inputs: usize, out: usize) -> bool {
    (2..=ROWS).contains(&rows) && inputs >= 256 && out >= 64 && exact(rows, inputs, out)
}

/// Where the kernel gives gemm's bits (module doc) on this CPU.
fn exact(rows: usize, inputs: usize, out: usize) -> bool {
    rows >= 2 && inputs >= 2 && (3..=512).contains(&out) && rows * inputs > 256 && avx2()
}

#[cfg(target_arch = "x86_64")]
fn avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

#[cfg(not(target_arch = "x86_64"))]
fn avx2() -> bool {
    false
}

/// `dx = dz · Wᵀ` (`dz` `[rows, out]`, `w` `[inputs, out]`, `dx` `[rows, inputs]`, overwritten):
/// this module's kernel where it [`applies`], gemm otherwise.
pub fn input_grad(rows: usize, inputs: usize, out: usize, dz: &[f32], w: &[f32], dx: &mut [f32]) {
    match applies(rows, inputs, out) {
        true => by_kernel(rows, inputs, out, dz, w, dx),
        false => matmul(rows, inputs, out, dx, false, (dz, out, 1), (w, 1, out)),
    }
}

/// [`input_grad`] by this module's kernel, 8 rows at a time.
fn by_kernel(rows: usize, inputs: usize, out: usize, dz: &[f32], w: &[f32], dx: &mut [f32]) {
    assert!(
        exact(rows, inputs, out),
        "input_grad: the kernel would not give gemm's bits"
    );
    assert!(dz.len() >= rows * out && w.len() >= inputs * out && dx.len() >= rows * inputs);
    let mut dzt = vec![0f32; out * ROWS];
    for r0 in (0..rows).step_by(ROWS) {
        let n = (rows - r0).min(ROWS);
        // dz's rows r0.. transposed to [out, 8], the lanes past `n` zero (computed, not stored).
        dzt.fill(0.0);
        for r in 0..n {
            for o in 0..out {
                dzt[o * ROWS + r] = dz[(r0 + r) * out + o];
            }
        }
        // SAFETY: `exact` checked AVX2 and FMA; `block` reads w[i·out + o] for i < inputs,
        // o < out, dzt[o·8 + lane], and writes dx rows r0..r0 + n (all checked above).
        #[cfg(target_arch = "x86_64")]
        unsafe {
            block(inputs, out, &dzt, w, &mut dx[r0 * inputs..], n)
        };
    }
}

/// One block of ≤ 8 rows: `dx[r, i]` for every input `i`, [`INPUTS`] at a time.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn block(inputs: usize, out: usize, dzt: &[f32], w: &[f32], dx: &mut [f32], n: usize) {
    use std::arch::x86_64::*;
    let mut i = 0;
    while i < inputs {
        let m = (inputs - i).min(INPUTS);
        let mut acc = [_mm256_setzero_ps(); INPUTS];
        for o in 0..out {
            let d = unsafe { _mm256_loadu_ps(dzt.as_ptr().add(o * ROWS)) };
            for (j, a) in acc.iter_mut().enumerate().take(m) {
                let wv = unsafe { *w.get_unchecked((i + j) * out + o) };
                *a = _mm256_fmadd_ps(_mm256_set1_ps(wv), d, *a);
            }
        }
        let mut lanes = [0f32; ROWS];
        for (j, a) in acc.iter().enumerate().take(m) {
            unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), *a) };
            for (r, v) in lanes.iter().enumerate().take(n) {
                dx[r * inputs + i + j] = *v;
            }
        }
        i += m;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The kernel's outputs equal gemm's bit for bit on the preset's shapes (its dense layer at
    /// 56 × 32 and 42 × 42, the dueling head, the second convolution's input matrix) and on odd
    /// ones (rows and inputs that do not fill a block), whether or not [`applies`] sends them to
    /// it; it runs where it was measured faster.
    #[test]
    fn the_input_gradient_has_the_bits_of_gemm() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        let shapes = [
            (8, 1456, 256),
            (8, 1296, 256),
            (16, 1456, 256),
            (8, 256, 4),
            (728, 144, 16),
            (5, 77, 33),
            (13, 300, 512),
        ];
        for (rows, inputs, out) in shapes {
            let mut v =
                |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
            let (dz, w) = (v(rows * out), v(inputs * out));
            let mut want = vec![0f32; rows * inputs];
            matmul(
                rows,
                inputs,
                out,
                &mut want,
                false,
                (&dz, out, 1),
                (&w, 1, out),
            );
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let mut got = vec![f32::NAN; rows * inputs];
            input_grad(rows, inputs, out, &dz, &w, &mut got);
            assert_eq!(bits(&got), bits(&want), "{rows} × {inputs} × {out}");
            assert_eq!(
                exact(rows, inputs, out),
                avx2(),
                "{rows} × {inputs} × {out}"
            );
            if exact(rows, inputs, out) {
                got.fill(f32::NAN);
                by_kernel(rows, inputs, out, &dz, &w, &mut got);
                assert_eq!(
                    bits(&got),
                    bits(&want),
                    "{rows} × {inputs} × {out}, the kernel"
                );
            }
        }
        assert_eq!(applies(8, 1456, 256), avx2(), "the preset's dense layer");
        assert!(!applies(1, 1456, 256), "one row: gemm's own path");
        assert!(!applies(8, 1456, 600), "two depth blocks");
        assert!(
            !applies(16, 1456, 256) && !applies(728, 144, 16),
            "measured slower"
        );
    }
}
