//! `serl-bench data …`: collect D_n (paper §2, Alg. 3) and inspect saved datasets.
use super::env_cmd::{EnvArgs, staged};
use anyhow::{Result, bail};
use clap::{Args, Subcommand};
use rand::SeedableRng;
use rand::rngs::StdRng;
use serl_envs::{Env, make_with, parse_kwargs};
use serl_evolutions::Dataset;
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum DataCommand {
    /// Collect D_n = {(s_n, s_{n+1}, a, r, s'_n, s'_{n+1}, terminated, truncated)} with a policy acting
    /// on stage n, and save it as .npz (np.load reads it; the layouts are in `meta_json`).
    Collect(CollectArgs),
    /// Summarise a saved dataset.
    Info {
        /// A .npz file written by `data collect`.
        file: PathBuf,
    },
}

#[derive(Args, Debug)]
pub struct CollectArgs {
    #[command(flatten)]
    pub env: EnvArgs,
    /// Schedule: paper, paper-15, official, or a TOML file.
    #[arg(long, default_value = "paper")]
    pub schedule: String,
    /// Stage n the policy acts in; the pairs hold s_n and s_{n+1}.
    #[arg(long, default_value_t = 0)]
    pub stage: usize,
    /// Number of episodes (the paper uses 10 for vector tasks, 15 for pixel games).
    #[arg(long, default_value_t = 10)]
    pub trajectories: usize,
    /// `random` (uniform actions from the action space). Saved policies come with `serl-bench train`.
    #[arg(long, default_value = "random")]
    pub policy: String,
    /// Seed of the schedule's parameters, the resets (seed, seed+1, ...) and the random policy.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output .npz file.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(cmd: DataCommand) -> Result<()> {
    match cmd {
        DataCommand::Collect(a) => collect(&a),
        DataCommand::Info { file } => {
            let d = Dataset::load(&file)?;
            println!(
                "{}: {} transitions, {} episodes (mean return {:.2})",
                file.display(),
                d.len(),
                d.episode_returns.len(),
                d.mean_return()
            );
            println!(
                "env {}, schedule `{}` (seed {}), stage {} → {}",
                d.meta.env,
                d.meta.schedule,
                d.meta.schedule_seed,
                d.meta.stage,
                d.meta.stage + 1
            );
            print!("s_n: {}", d.meta.layout);
            print!("s_n+1: {}", d.meta.next_layout);
            Ok(())
        }
    }
}

fn collect(a: &CollectArgs) -> Result<()> {
    if a.policy != "random" {
        bail!(
            "policy `{}`: only `random` is available so far; loading a saved policy comes with `serl-bench train` (the backbones issue)",
            a.policy
        );
    }
    // Executed as the protocol executes actions: clipped to the box by `ClipAction`.
    let env = make_with(&a.env.env, &parse_kwargs(&a.env.set)?)?;
    let env: Box<dyn serl_envs::Env> = Box::new(serl_envs::wrappers::ClipAction::new(env));
    let mut env = staged(env, &a.schedule, a.stage, a.seed)?;
    let space = env.action_space().clone();
    let mut rng = StdRng::seed_from_u64(a.seed ^ 0x5EED);
    let t0 = std::time::Instant::now();
    let d = Dataset::collect(&mut env, a.trajectories, a.seed, &mut |_| {
        space.sample_action(&mut rng)
    })?;
    d.save(&a.out)?;
    println!(
        "wrote {}: {} transitions from {} episodes (mean return {:.2}), stage {} ({} values) → {} ({} values), in {:.2} s",
        a.out.display(),
        d.len(),
        d.episode_returns.len(),
        d.mean_return(),
        a.stage,
        d.meta.layout.dim(),
        a.stage + 1,
        d.meta.next_layout.dim(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
