//! LinearMap with noise — an arbitrary recalibration of the sensors (paper Table 2, f_4: "linear
//! mapping w/ noise"; the noise simulates the uncertainty of the evolution, §2 and §3.4).
//!
//! s_{n+1} = A s_n + b + ε, ε ~ N(0, σ² I) drawn at every step. A (m × d) is a seeded random
//! well-conditioned matrix: A = U Σ Vᵀ with U, V the orthonormal factors of Gaussian matrices and
//! singular values log-uniform in [1, κ_max], so its condition number is at most κ_max (the drawn
//! value is reported); b ~ N(0, 0.1²). Without noise and with m ≥ d it is inverted by
//! s = A⁺(s_{n+1} − b).
use super::vector_only;
use crate::error::{EvoError, Result};
use crate::evolution::{Context, Evolution, vector};
use crate::layout::{Layout, Segment};
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use serl_envs::Obs;

pub struct LinearMap {
    input: Layout,
    output: Layout,
    a: DMatrix<f64>,
    b: DVector<f64>,
    noise_std: f64,
    cond: f64,
    pinv: DMatrix<f64>,
}

fn gaussian(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| {
        <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng)
    })
}

impl LinearMap {
    const KIND: &'static str = "linear-map";

    /// `out_dim` None keeps the dimension; `cond_max` ≥ 1 bounds the condition number.
    pub fn new(
        input: &Layout,
        out_dim: Option<usize>,
        noise_std: f64,
        cond_max: f64,
        rng: &mut StdRng,
    ) -> Result<Self> {
        vector_only(Self::KIND, input)?;
        let d = input.dim();
        let m = out_dim.unwrap_or(d);
        if m == 0 || d == 0 {
            return Err(EvoError::Invalid {
                op: Self::KIND,
                message: "input and output must have at least one value".into(),
            });
        }
        let valid =
            noise_std.is_finite() && noise_std >= 0.0 && cond_max.is_finite() && cond_max >= 1.0;
        if !valid {
            return Err(EvoError::Invalid {
                op: Self::KIND,
                message: format!("noise_std {noise_std} must be ≥ 0 and cond_max {cond_max} ≥ 1"),
            });
        }
        let k = m.min(d);
        let u = gaussian(rng, m, k).qr().q();
        let v = gaussian(rng, d, k).qr().q();
        let (lo, hi) = (1.0f64.ln(), cond_max.ln());
        let mut sv: Vec<f64> = (0..k)
            .map(|_| (lo + (hi - lo) * rng.random::<f64>()).exp())
            .collect();
        if k >= 2 {
            // Pin the extremes so the condition number is exactly what is reported.
            sv[0] = cond_max;
            sv[1] = 1.0;
        }
        let sigma = DMatrix::from_diagonal(&DVector::from_vec(sv.clone()));
        let a = &u * sigma * v.transpose();
        let b = DVector::from_fn(m, |_, _| {
            0.1 * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng)
        });
        let cond = sv.iter().cloned().fold(f64::MIN, f64::max)
            / sv.iter().cloned().fold(f64::MAX, f64::min);
        // A = U Σ Vᵀ with orthonormal columns in U and V, so A⁺ = V Σ⁻¹ Uᵀ exactly (a numerical
        // pseudo-inverse of the product lost up to 1e-2 on some tall matrices).
        let sigma_inv =
            DMatrix::from_diagonal(&DVector::from_iterator(k, sv.iter().map(|s| 1.0 / s)));
        let pinv = &v * sigma_inv * u.transpose();
        let output = Layout::Vector(vec![Segment {
            name: "linear_map".into(),
            dim: m,
            origin: format!(
                "A·s + b + ε over all {d} values (A {m}×{d}, cond {cond:.2}, σ {noise_std})"
            ),
        }]);
        Ok(Self {
            input: input.clone(),
            output,
            a,
            b,
            noise_std,
            cond,
            pinv,
        })
    }
    /// Condition number of A.
    pub fn condition_number(&self) -> f64 {
        self.cond
    }
    pub fn matrix(&self) -> &DMatrix<f64> {
        &self.a
    }
    /// s = A⁺(y − b): the exact inverse of the noiseless map when m ≥ d.
    pub fn invert_noiseless(&self, y: &[f64]) -> Vec<f64> {
        let y = DVector::from_column_slice(y);
        (&self.pinv * (y - &self.b)).iter().copied().collect()
    }
}

impl Evolution for LinearMap {
    fn kind(&self) -> &'static str {
        Self::KIND
    }
    fn describe(&self) -> String {
        format!(
            "linear map {}→{} values, condition number {:.2}, noise σ = {}",
            self.input.dim(),
            self.output.dim(),
            self.cond,
            self.noise_std
        )
    }
    fn input(&self) -> &Layout {
        &self.input
    }
    fn output(&self) -> &Layout {
        &self.output
    }
    fn apply(&mut self, x: &Obs, _ctx: Context<'_>, rng: &mut StdRng) -> Result<Obs> {
        let v = vector(Self::KIND, x, &self.input)?;
        let (m, d) = self.a.shape();
        let mut out = Vec::with_capacity(m);
        for r in 0..m {
            let mut acc = self.b[r];
            for (c, x) in v.iter().enumerate().take(d) {
                acc += self.a[(r, c)] * x;
            }
            if self.noise_std > 0.0 {
                acc += self.noise_std
                    * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng);
            }
            out.push(acc);
        }
        Ok(Obs::Vector(out))
    }
}
