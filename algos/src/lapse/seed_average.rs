//! Seed averaging of one stage's components (an option of ours, not the paper's):
//! `LapseConfig::copies` = K trains g_n and π^off_{n+1} K times each on the same D_n from K seeds
//! and acts with their averages,
//!
//! ĝ_n(s) = (1/K) Σ_k g_n^k(s)   and   π̂^off(s) = (1/K) Σ_k π^off,k(s),
//!
//! so that κ (Eq. 9) and the ensemble (Eq. 8) see the average of K trainings instead of one draw.
//! Why: on the same π_0 and D_n, one training of g_n returned 99 % of J_0 closed-loop and another
//! 54 % (Hopper seed 2, stage 1; docs/results/lapse/studies/insample-kappa) — a member's return
//! swings from one training to the next by more than κ can tell apart. Averaging independently
//! trained networks (a seed ensemble) lowers that variance at K times the training cost and
//! K times the storage. K = 1 (the default) is the paper: one network per component, bit-identical
//! to training without this option.
use crate::backbones::td3_bc::Td3BcPolicy;
use crate::error::{AlgoError, Result};
use crate::lapse::reconstruction::Reconstructor;
use std::path::{Path, PathBuf};

/// K trainings of one component, acting with their average. Never empty.
pub struct Averaged<T> {
    members: Vec<T>,
}

impl<T> Averaged<T> {
    /// Errs on an empty list (an average of nothing).
    pub fn new(members: Vec<T>) -> Result<Self> {
        if members.is_empty() {
            return Err(AlgoError::Invalid(
                "an averaged component needs at least one trained copy".into(),
            ));
        }
        Ok(Self { members })
    }
    /// The K trained copies.
    pub fn members(&self) -> &[T] {
        &self.members
    }
    /// K.
    pub fn copies(&self) -> usize {
        self.members.len()
    }
    /// The copies' outputs `f(copy)` averaged element by element; one copy's output unchanged.
    fn average<V: Copy + Into<f64>>(&self, f: impl Fn(&T) -> Result<Vec<V>>) -> Result<Vec<f64>> {
        if let [only] = &self.members[..] {
            return Ok(f(only)?.into_iter().map(Into::into).collect());
        }
        let outs = self.members.iter().map(f).collect::<Result<Vec<_>>>()?;
        Ok(mean_rows(&outs))
    }
}

/// Where copy `k` (0-based) lives: `dir` itself for the first (the layout of K = 1), then
/// `dir-2`, `dir-3`, … beside it.
pub fn copy_dir(dir: &Path, k: usize) -> PathBuf {
    if k == 0 {
        return dir.to_path_buf();
    }
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    dir.with_file_name(format!("{name}-{}", k + 1))
}

fn mean_rows<V: Copy + Into<f64>>(outs: &[Vec<V>]) -> Vec<f64> {
    let k = outs.len() as f64;
    let mut acc = vec![0f64; outs[0].len()];
    for o in outs {
        acc.iter_mut()
            .zip(o)
            .for_each(|(a, v)| *a += (*v).into() / k);
    }
    acc
}

impl Averaged<Reconstructor> {
    /// ĝ_n for `rows.len() / new_dim` rows (see [`Reconstructor::reconstruct_batch`]).
    pub fn reconstruct_batch(&self, rows: &[f64]) -> Result<Vec<f64>> {
        self.average(|g| g.reconstruct_batch(rows))
    }
    /// ĝ_n for one observation (see [`Reconstructor::reconstruct`]).
    pub fn reconstruct(&self, s_new: &[f64]) -> Result<Vec<f64>> {
        self.average(|g| g.reconstruct(s_new))
    }
    pub fn parameter_count(&self) -> usize {
        self.members.iter().map(|g| g.parameter_count()).sum()
    }
}

impl Averaged<Td3BcPolicy> {
    /// π̂^off(s): the copies' actions averaged.
    pub fn act(&self, obs: &[f64]) -> Vec<f32> {
        if let [only] = &self.members[..] {
            return only.act(obs);
        }
        let outs: Vec<Vec<f32>> = self.members.iter().map(|p| p.act(obs)).collect();
        mean_rows(&outs).into_iter().map(|v| v as f32).collect()
    }
    pub fn parameter_count(&self) -> usize {
        self.members.iter().map(|p| p.parameter_count()).sum()
    }
}

/// A component that is saved into a folder and loaded from it for given input/output sizes.
pub trait Saved: Sized {
    fn save_to(&self, dir: &Path) -> Result<()>;
    fn load_from(dir: &Path, input: usize, output: usize) -> Result<Self>;
}

impl Saved for Reconstructor {
    fn save_to(&self, dir: &Path) -> Result<()> {
        self.save(dir)
    }
    /// `input` = new_dim, `output` = old_dim.
    fn load_from(dir: &Path, input: usize, output: usize) -> Result<Self> {
        Reconstructor::load(dir, input, output)
    }
}

impl Saved for Td3BcPolicy {
    fn save_to(&self, dir: &Path) -> Result<()> {
        self.save(dir)
    }
    /// `input` = obs_dim, `output` = act_dim.
    fn load_from(dir: &Path, input: usize, output: usize) -> Result<Self> {
        Td3BcPolicy::load(dir, input, output)
    }
}

impl<T: Saved> Averaged<T> {
    /// Copy k into [`copy_dir`]`(dir, k)`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        for (k, m) in self.members.iter().enumerate() {
            m.save_to(&copy_dir(dir, k))?;
        }
        Ok(())
    }
    /// `copies` copies written by [`save`](Self::save), each mapping `input` to `output` values.
    pub fn load(dir: &Path, copies: usize, input: usize, output: usize) -> Result<Self> {
        Self::new(
            (0..copies)
                .map(|k| T::load_from(&copy_dir(dir, k), input, output))
                .collect::<Result<Vec<_>>>()?,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn copies_live_beside_the_first() {
        let d = Path::new("/x/stage-2/recon");
        assert_eq!(copy_dir(d, 0), PathBuf::from("/x/stage-2/recon"));
        assert_eq!(copy_dir(d, 2), PathBuf::from("/x/stage-2/recon-3"));
    }

    #[test]
    fn the_average_is_the_mean_of_the_copies() {
        let m = mean_rows(&[vec![1.0f32, -2.0], vec![3.0, 4.0]]);
        assert_eq!(m, vec![2.0, 1.0]);
        assert!(Averaged::<u8>::new(vec![]).is_err());
    }
}
