//! Spaces as in Gymnasium (`gymnasium.spaces.Box`, `gymnasium.spaces.Discrete`), with `contains` and a
//! seeded `sample`.
use rand::Rng;
use rand_distr::{Distribution, Exp1, StandardNormal};
use serde::{Deserialize, Serialize};

/// Element type of a [`BoxSpace`] (Gymnasium's `dtype`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DType {
    F32,
    F64,
    U8,
}

/// `Box(low, high, shape, dtype)`: a product of intervals; bounds may be infinite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoxSpace {
    pub low: Vec<f64>,
    pub high: Vec<f64>,
    pub shape: Vec<usize>,
    pub dtype: DType,
}

impl BoxSpace {
    /// A box with per-element bounds; `low` and `high` must have `shape.iter().product()` elements.
    pub fn new(low: Vec<f64>, high: Vec<f64>, shape: Vec<usize>, dtype: DType) -> Self {
        let n: usize = shape.iter().product();
        assert!(
            low.len() == n && high.len() == n,
            "BoxSpace bounds must match the shape"
        );
        Self {
            low,
            high,
            shape,
            dtype,
        }
    }
    /// An unbounded float64 vector box of `n` elements (Gymnasium's MuJoCo observation space).
    pub fn unbounded(n: usize) -> Self {
        Self::new(
            vec![f64::NEG_INFINITY; n],
            vec![f64::INFINITY; n],
            vec![n],
            DType::F64,
        )
    }
    /// Same bounds for every element.
    pub fn uniform(low: f64, high: f64, shape: Vec<usize>, dtype: DType) -> Self {
        let n = shape.iter().product();
        Self::new(vec![low; n], vec![high; n], shape, dtype)
    }
    pub fn len(&self) -> usize {
        self.low.len()
    }
    pub fn is_empty(&self) -> bool {
        self.low.is_empty()
    }
    /// Clips an f32 action into `[low, high]` in place, element by element, as
    /// `gymnasium.wrappers.ClipAction` (`np.clip`) does; NaN stays NaN (the env rejects it). Extra
    /// or missing elements are left alone (the env reports the wrong size).
    pub fn clip_f32(&self, a: &mut [f32]) {
        for (x, (l, h)) in a.iter_mut().zip(self.low.iter().zip(&self.high)) {
            if !x.is_nan() {
                *x = x.clamp(*l as f32, *h as f32);
            }
        }
    }
    /// True when `x` has the right length and every element lies in `[low, high]`.
    pub fn contains(&self, x: &[f64]) -> bool {
        x.len() == self.len()
            && x.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(v, (l, h))| *v >= *l && *v <= *h)
    }
    /// Gymnasium's sampling rule: uniform on bounded dims, shifted exponential on half-bounded dims,
    /// standard normal on unbounded dims; integer dtypes are floored. float32 boxes are rounded to f32.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        self.low
            .iter()
            .zip(&self.high)
            .map(|(&l, &h)| {
                let v = match (l.is_finite(), h.is_finite()) {
                    (true, true) => {
                        if self.dtype == DType::U8 {
                            rng.random_range(l as i64..=h as i64) as f64
                        } else {
                            l + (h - l) * rng.random::<f64>()
                        }
                    }
                    (true, false) => l + <Exp1 as Distribution<f64>>::sample(&Exp1, rng),
                    (false, true) => h - <Exp1 as Distribution<f64>>::sample(&Exp1, rng),
                    (false, false) => {
                        <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng)
                    }
                };
                match self.dtype {
                    DType::F32 => (v as f32) as f64,
                    DType::F64 => v,
                    DType::U8 => v.floor(),
                }
            })
            .collect()
    }
}

/// `Discrete(n)`: the integers `0..n`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Discrete {
    pub n: usize,
}

impl Discrete {
    pub fn contains(&self, a: usize) -> bool {
        a < self.n
    }
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> usize {
        rng.random_range(0..self.n)
    }
}

/// Either kind of space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type")]
pub enum Space {
    Box(BoxSpace),
    Discrete(Discrete),
}

impl Space {
    /// Number of scalars an element of the space has (1 for Discrete).
    pub fn flat_dim(&self) -> usize {
        match self {
            Space::Box(b) => b.len(),
            Space::Discrete(_) => 1,
        }
    }
    pub fn as_box(&self) -> Option<&BoxSpace> {
        match self {
            Space::Box(b) => Some(b),
            Space::Discrete(_) => None,
        }
    }
    /// A seeded random element, as an [`crate::Action`].
    pub fn sample_action<R: Rng + ?Sized>(&self, rng: &mut R) -> crate::Action {
        match self {
            Space::Box(b) => {
                crate::Action::Continuous(b.sample(rng).into_iter().map(|v| v as f32).collect())
            }
            Space::Discrete(d) => crate::Action::Discrete(d.sample(rng)),
        }
    }
}

impl std::fmt::Display for Space {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Space::Box(b) => {
                let uniform = |v: &[f64]| v.windows(2).all(|w| w[0] == w[1]) && !v.is_empty();
                let show = |v: &[f64]| {
                    if uniform(v) {
                        format!("{}", v[0])
                    } else {
                        format!("{v:?}")
                    }
                };
                write!(
                    f,
                    "Box({}, {}, {:?}, {:?})",
                    show(&b.low),
                    show(&b.high),
                    b.shape,
                    b.dtype
                )
            }
            Space::Discrete(d) => write!(f, "Discrete({})", d.n),
        }
    }
}
