//! What the examples that read a finished Lapse seed folder (`RUN/seed-S`: `policy-stage-K/`,
//! `data-K.npz`) share: the vector of an observation, stage K's policies and data, M_K rebuilt from
//! a dataset's metadata, and the command line. Included with `#[path = "seed_folder/mod.rs"] mod seed_folder;`.
use anyhow::Context;
use serl_bench::algos::lapse::LapsePolicy;
use serl_bench::algos::lapse::reconstruction::Reconstructor;
use serl_bench::algos::lapse::seed_average::Averaged;
use serl_bench::envs::wrappers::ClipAction;
use serl_bench::envs::{Env, Obs};
use serl_bench::evolutions::StagedEnv;
use serl_bench::evolutions::dataset::{Dataset, Meta};
use serl_bench::evolutions::schedule::Schedule;
use std::path::{Path, PathBuf};

pub fn vector(o: &Obs) -> anyhow::Result<Vec<f64>> {
    o.as_vector()
        .map(<[f64]>::to_vec)
        .context("vector observations only")
}

/// π_{K−1}: the policy saved after stage K − 1, or π_0 alone for K = 1.
pub fn previous(seed_dir: &Path, k: usize) -> anyhow::Result<LapsePolicy> {
    if k == 1 {
        let p = LapsePolicy::load(&seed_dir.join("policy-stage-1"))?;
        let m = p.max_action();
        return Ok(LapsePolicy::new(p.pi0, m));
    }
    Ok(LapsePolicy::load(
        &seed_dir.join(format!("policy-stage-{}", k - 1)),
    )?)
}

/// M_K of the run that wrote `meta` (its env, schedule and schedule seed), actions clipped.
pub fn staged_env(meta: &Meta, k: usize) -> anyhow::Result<StagedEnv> {
    let env = serl_bench::envs::make(&meta.env)?;
    let chain =
        Schedule::named(&meta.schedule, env.as_ref())?.build(env.as_ref(), meta.schedule_seed)?;
    let env: Box<dyn Env> = Box::new(ClipAction::new(env));
    Ok(StagedEnv::new(env, chain, k, meta.schedule_seed)?)
}

/// The first two arguments, `RUN/seed-S [EPISODES]` (default 5 episodes); `usage` is printed
/// without them. The remaining arguments are left in `args`.
pub fn seed_dir_and_episodes(
    args: &mut impl Iterator<Item = String>,
    usage: &str,
) -> anyhow::Result<(PathBuf, usize)> {
    let dir = args.next().with_context(|| format!("usage: {usage}"))?;
    let episodes = args
        .next()
        .map_or(Ok(5), |e| e.parse())
        .context("EPISODES")?;
    Ok((PathBuf::from(dir), episodes))
}

/// Stage K of a seed folder: π_K, π_{K−1} and D_{K−1}, the data g_{K−1} was trained on.
pub struct Stage {
    pub pi_k: LapsePolicy,
    pub prev: LapsePolicy,
    pub data: Dataset,
}

impl Stage {
    pub fn load(seed_dir: &Path, k: usize) -> anyhow::Result<Stage> {
        Ok(Stage {
            pi_k: LapsePolicy::load(&seed_dir.join(format!("policy-stage-{k}")))?,
            prev: previous(seed_dir, k)?,
            data: Dataset::load(&seed_dir.join(format!("data-{}.npz", k - 1)))?,
        })
    }

    /// D_{K−1}'s paired observations, row after row: (s_{K−1}, s_K).
    pub fn pairs(&self) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
        let rows = |c| -> anyhow::Result<Vec<f64>> {
            Ok(serl_bench::algos::lapse::offline::rows(c)?.to_vec())
        };
        Ok((rows(&self.data.obs)?, rows(&self.data.obs_next_stage)?))
    }

    /// g_{K−1}, the reconstruction π_K applies first.
    pub fn g(&self) -> anyhow::Result<&Averaged<Reconstructor>> {
        let k = self.data.meta.stage + 1;
        self.pi_k.stages[k - 1]
            .recon
            .as_ref()
            .context("g_{K−1} was not kept")
    }
}
