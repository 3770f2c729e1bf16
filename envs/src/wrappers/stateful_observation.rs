//! Observation wrappers with state (`gymnasium/wrappers/stateful_observation.py`).
use super::forward_env;
use crate::core::{Action, Env, Info, Obs, PhysicsState, Step};
use crate::error::{EnvError, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Running mean and variance (`gymnasium.wrappers.utils.RunningMeanStd`: Chan et al.'s parallel
/// update, initial count ε = 1e-4, mean 0, variance 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    pub count: f64,
}

const STATS_FORMAT: &str = "serl-bench/running-mean-std/1";

#[derive(Serialize, Deserialize)]
struct StatsFile {
    format: String,
    stats: RunningMeanStd,
}

impl RunningMeanStd {
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }
    /// Update with a batch of one observation.
    pub fn update(&mut self, x: &[f64]) {
        let batch_count = 1.0;
        let tot = self.count + batch_count;
        for ((m, v), &xi) in self.mean.iter_mut().zip(self.var.iter_mut()).zip(x) {
            let delta = xi - *m;
            *m += delta * batch_count / tot;
            let m_a = *v * self.count;
            let m2 = m_a + delta * delta * self.count * batch_count / tot;
            *v = m2 / tot;
        }
        self.count = tot;
    }
    /// `(x - mean) / sqrt(var + eps)`.
    pub fn normalize(&self, x: &mut [f64], eps: f64) {
        for ((v, m), s) in x.iter_mut().zip(&self.mean).zip(&self.var) {
            *v = (*v - m) / (s + eps).sqrt();
        }
    }
    /// Writes the statistics as JSON, stamped with a format version.
    pub fn save(&self, path: &Path) -> Result<()> {
        let f = StatsFile {
            format: STATS_FORMAT.into(),
            stats: self.clone(),
        };
        let text =
            serde_json::to_string_pretty(&f).map_err(|e| EnvError::Invalid(e.to_string()))?;
        std::fs::write(path, text).map_err(|e| EnvError::BadFile {
            path: path.into(),
            message: e.to_string(),
        })
    }
    /// Reads statistics saved by [`save`](Self::save); the dimension must be `dim`.
    pub fn load(path: &Path, dim: usize) -> Result<Self> {
        let bad = |message: String| EnvError::BadFile {
            path: path.into(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let f: StatsFile = serde_json::from_str(&text)
            .map_err(|e| bad(format!("not a normalisation-statistics file: {e}")))?;
        if f.format != STATS_FORMAT {
            return Err(bad(format!(
                "format `{}`, expected `{STATS_FORMAT}`",
                f.format
            )));
        }
        let s = f.stats;
        if s.mean.len() != dim || s.var.len() != dim {
            return Err(bad(format!(
                "statistics for {} values, the observation has {dim}",
                s.mean.len()
            )));
        }
        if s.mean.iter().chain(&s.var).any(|v| !v.is_finite())
            || s.var.iter().any(|v| *v < 0.0)
            || s.count <= 0.0
        {
            return Err(bad(
                "statistics hold non-finite values, a negative variance or a non-positive count"
                    .into(),
            ));
        }
        Ok(s)
    }
}

/// Normalises vector observations to zero mean and unit variance with running statistics
/// (`gymnasium.wrappers.NormalizeObservation`, ε = 1e-8). `freeze` stops the updates, e.g. for
/// evaluation; the statistics can be saved with a policy and loaded back.
pub struct NormalizeObservation<E> {
    env: E,
    rms: RunningMeanStd,
    update: bool,
    eps: f64,
}

impl<E: Env> NormalizeObservation<E> {
    pub fn new(env: E) -> Result<Self> {
        let dim = match env.observation_space() {
            crate::Space::Box(b) => b.len(),
            crate::Space::Discrete(_) => {
                return Err(EnvError::Invalid(
                    "NormalizeObservation needs a Box observation space".into(),
                ));
            }
        };
        Ok(Self {
            env,
            rms: RunningMeanStd::new(dim),
            update: true,
            eps: 1e-8,
        })
    }
    pub fn stats(&self) -> &RunningMeanStd {
        &self.rms
    }
    /// Replaces the statistics; their dimension must match the observation.
    pub fn set_stats(&mut self, stats: RunningMeanStd) -> Result<()> {
        if stats.mean.len() != self.rms.mean.len() {
            return Err(EnvError::Invalid(format!(
                "statistics for {} values, the observation has {}",
                stats.mean.len(),
                self.rms.mean.len()
            )));
        }
        self.rms = stats;
        Ok(())
    }
    /// Stop (`true`) or resume (`false`) updating the statistics.
    pub fn freeze(&mut self, frozen: bool) {
        self.update = !frozen;
    }
    fn apply(&mut self, mut obs: Obs) -> Obs {
        if let Some(v) = obs.as_vector_mut() {
            if self.update {
                self.rms.update(v);
            }
            self.rms.normalize(v, self.eps);
        }
        obs
    }
}

impl<E: Env> Env for NormalizeObservation<E> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        let (obs, info) = self.env.reset(seed)?;
        Ok((self.apply(obs), info))
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        let mut step = self.env.step(action)?;
        step.obs = self.apply(step.obs);
        Ok(step)
    }
    fn set_physics_state(&mut self, state: &PhysicsState) -> Result<Obs> {
        let obs = self.env.set_physics_state(state)?;
        Ok(self.apply(obs))
    }
    forward_env!(spaces);
}
