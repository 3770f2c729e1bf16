//! `serl-bench train` and `serl-bench eval`: online training of a backbone in M_0 and evaluation of
//! a saved policy.
use super::env_cmd::EnvArgs;
use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serl_algos::backbones::ppo::{self, PpoLogRow, PpoPolicy};
use serl_algos::backbones::train_checkpoint;
use serl_algos::backbones::wocar_ppo::{self, WocarConfig};
use serl_algos::pi0::{Pi0Backbone, Pi0Run};
use serl_envs::{Env, make_with, parse_kwargs};
use std::path::PathBuf;
use std::time::Instant;

const ALGOS: &[&str] = &["ppo", "wocar-ppo", "dqn", "radial-dqn"];

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Backbone to train: ppo or wocar-ppo (robust PPO with the task's Wocar settings) on the
    /// MuJoCo tasks, dqn or radial-dqn (DQN with RADIAL's IBP loss) on the arcade games.
    #[arg(long)]
    pub algo: String,
    #[command(flatten)]
    pub env: EnvArgs,
    /// Total env steps.
    #[arg(long, default_value_t = 1_000_000)]
    pub steps: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run folder: metrics.csv, config.json, policy/, summary.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Episodes of the final deterministic evaluation (and of each `--eval-every` one).
    #[arg(long, default_value_t = 10)]
    pub eval_episodes: usize,
    /// DQN: evaluate the greedy policy every N agent steps as well (SB3's EvalCallback):
    /// `OUT/evaluations.csv` (step, seconds since start, returns) and the best in `OUT/policy-best/`.
    #[arg(long, value_name = "N")]
    pub eval_every: Option<usize>,
    /// DQN: save the online Q-network every N agent steps in `OUT/snapshots/STEP/` as well (SB3's
    /// CheckpointCallback), a policy folder each, for `eval` or `serl-bench average`.
    #[arg(long, value_name = "N")]
    pub keep_every: Option<usize>,
    /// DQN: the side of the square grey frame the agent sees (AtariPreprocessing's screen_size),
    /// its height with --screen-width [default: 42; `--dqn-preset small` on Pong: 56 rows × 32
    /// columns when neither --screen nor --screen-width is given].
    #[arg(long)]
    pub screen: Option<usize>,
    /// DQN: the frame's width when it is not square: --screen rows × this many columns
    /// (Gymnasium's screen_size=(width, height)); --screen if unset.
    #[arg(long)]
    pub screen_width: Option<usize>,
    /// DQN: frames stacked into one observation.
    #[arg(long, default_value_t = super::train_dqn::DEFAULT_STACK)]
    pub stack: usize,
    /// DQN: the rectangle of the 210 × 160 game frame kept before the resize, TOP,LEFT,HEIGHT,WIDTH
    /// in pixels (e.g. Pong's court without the scores: 34,0,160,160); the whole frame if unset.
    #[arg(long)]
    pub crop: Option<String>,
    /// DQN: keep only some of the game's actions (`RestrictActions`): N, the first N (RADIAL-DQN
    /// keeps Pong's first 4: NOOP, FIRE, RIGHT, LEFT), or a list of indices, e.g. 0,2,3 (Pong's
    /// NOOP, RIGHT, LEFT); all of them if unset.
    #[arg(long)]
    pub actions: Option<String>,
    /// DQN: `radial` takes RADIAL-DQN's observation and actions (one 84×84 frame, no stack; the
    /// first 4 actions of Pong, 6 of Bank Heist and Road Runner), overriding --screen/--screen-width/--stack;
    /// `small` the best measured Pong learner (a smaller network at one update per step on two
    /// threads, a 50k buffer, 3-step returns, prioritized replay, on Pong the court alone and no
    /// FIRE twins: --crop 34,0,160,160 --actions 0,2,3; docs/games/README.md).
    #[arg(long)]
    pub dqn_preset: Option<String>,
    /// DQN: a setting of DqnConfig, e.g. --dqn n_step=3 --dqn learning_rate=2.5e-4
    /// --dqn 'conv=[{"channels":16,"kernel":4,"stride":2}]' --dqn 'per={}' (prioritized replay at
    /// α = 0.6, β_0 = 0.4) (repeatable; values in JSON).
    #[arg(long = "dqn", value_name = "KEY=VALUE")]
    pub dqn_sets: Vec<String>,
    /// Iterations (rollouts of 2,048 steps; DQN: 2,048 agent steps each) between training
    /// checkpoints in `OUT/checkpoint/`; a run started again with the same `--out` resumes from
    /// the last one bit-exactly.
    #[arg(long, default_value_t = 10)]
    pub checkpoint_every: usize,
    /// Threads each matrix product may use (the network's; 1 keeps the run on one core). The
    /// numbers do not depend on it.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// A policy folder written by `serl-bench train` (its `policy/` subfolder, or the run folder).
    /// A DQN run still training or stopped plays its last checkpoint's Q-network (the output's
    /// `checkpoint_step` says which).
    #[arg(long, required_unless_present = "random")]
    pub policy: Option<PathBuf>,
    /// Uniformly random actions instead of a policy, on an arcade game through the default DQN
    /// pipeline (42×42 grey, 4 frames, frame skip 4, no-op reset; rewards unclipped): the floor
    /// trained scores are read against.
    #[arg(long, conflicts_with = "policy")]
    pub random: bool,
    #[command(flatten)]
    pub env: EnvArgs,
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    /// Radius of the worst-case observation attack of the robustness measurement (normalised
    /// observations; default: the task's Wocar-PPO ε; for a Q-network on frames, pixel units / 255,
    /// default 3/255, a 10-step PGD attack). 0 skips it.
    #[arg(long)]
    pub attack_eps: Option<f32>,
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
    (
        m,
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt(),
    )
}

pub fn train(a: &TrainArgs) -> Result<()> {
    if a.threads == 0 {
        bail!("--threads must be ≥ 1");
    }
    serl_algos::nn::dense::set_threads(a.threads);
    if a.algo == "dqn" || a.algo == "radial-dqn" {
        return super::train_dqn::train(a);
    }
    if !a.dqn_sets.is_empty() {
        bail!("--dqn sets DQN's options: it needs --algo dqn or radial-dqn");
    }
    if a.eval_every.is_some() {
        bail!("--eval-every evaluates DQN runs: it needs --algo dqn or radial-dqn");
    }
    if a.keep_every.is_some() {
        bail!("--keep-every keeps DQN networks: it needs --algo dqn or radial-dqn");
    }
    let Some(backbone) = Pi0Backbone::parse(&a.algo) else {
        let hint = serl_envs::error::closest(&a.algo, ALGOS.iter().copied())
            .map(|s| format!(" (did you mean `{s}`?)"))
            .unwrap_or_default();
        bail!(
            "unknown or not yet available algorithm `{}`{hint}; available: {}",
            a.algo,
            ALGOS.join(", ")
        );
    };
    let kw = parse_kwargs(&a.env.set)?;
    let spec = serl_envs::spec(&a.env.env)?;
    // Wocar's per-task settings; plain PPO uses their PPO part with the same ε for the robustness
    // measurement, so the two are compared at the same attack radius.
    let mut wocar = WocarConfig::for_env(spec.id);
    wocar.ppo.total_steps = a.steps;
    wocar.ppo.seed = a.seed;
    let robust = backbone == Pi0Backbone::WocarPpo;
    let cfg = &wocar.ppo;
    if a.out.join("summary.json").is_file() {
        bail!(
            "{} holds a finished run (summary.json); choose another --out or delete it",
            a.out.display()
        );
    }
    if a.checkpoint_every == 0 {
        bail!("--checkpoint-every must be ≥ 1");
    }
    let run = Pi0Run {
        env_id: spec.id,
        kwargs: &kw,
        backbone,
        config: &wocar,
        dir: &a.out,
        checkpoint_every: a.checkpoint_every,
    };
    let ck = run.checkpoint();
    let resumed = ck.exists();
    if resumed {
        eprintln!(
            "resuming from the training checkpoint in {} (replaying its actions first)",
            ck.dir.display()
        );
    }
    let config = if robust {
        serde_json::json!({"algo": a.algo, "env": spec.id, "env_kwargs": a.env.set, "wocar": wocar})
    } else {
        serde_json::json!({"algo": a.algo, "env": spec.id, "env_kwargs": a.env.set, "ppo": cfg})
    };
    // A checkpoint of another run is refused before anything in the folder is overwritten.
    let config_path = a.out.join("config.json");
    if resumed
        && let Ok(text) = std::fs::read_to_string(&config_path)
        && serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .as_ref()
            != Some(&config)
    {
        bail!(
            "{} holds the checkpoint of another run (its config.json differs from this command's \
             settings); use another --out, or delete the folder to start again",
            a.out.display()
        );
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    std::fs::write(&config_path, serde_json::to_string_pretty(&config)?)?;
    let bar = ProgressBar::new(a.steps as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} steps ({eta} left) {msg}",
        )
        .expect("template"),
    );
    let t0 = Instant::now();
    let mut last_return = None;
    let mut on_row = |row: &PpoLogRow| {
        bar.set_position(row.global_step as u64);
        last_return = row.episodic_return.or(last_return);
        bar.set_message(format!(
            "return {:.1}, {:.0} steps/s",
            last_return.unwrap_or(f64::NAN),
            row.sps
        ));
    };
    let trained = run.train(&mut on_row)?;
    bar.finish_and_clear();
    let (policy, log) = (trained.policy, trained.log);
    let wall = t0.elapsed().as_secs_f64();
    policy.save(&a.out.join("policy"))?;
    let mut env = make_with(spec.id, &kw)?;
    let returns = ppo::evaluate(&policy, env.as_mut(), a.eval_episodes, 1000)?;
    let (m, s) = mean_std(&returns);
    let rob = wocar_ppo::robustness(&policy, env.as_mut(), a.eval_episodes, wocar.eps, 2000)?;
    let steps_done = log.last().map(|r| r.global_step).unwrap_or(0);
    let summary = serde_json::json!({
        "algo": a.algo, "env": spec.id, "steps": steps_done, "seed": a.seed,
        "final_return": m, "final_return_std": s, "eval_returns": returns,
        // A resumed run's wall time is this process's; its speed is the training loop's since
        // the resume (the last row's steps/s).
        "wall_s": wall, "resumed": resumed,
        "env_steps_per_sec": if resumed { log.last().map_or(0.0, |r| r.sps) } else { steps_done as f64 / wall },
        "robustness": rob,
    });
    std::fs::write(
        a.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    train_checkpoint::remove(&ck)?;
    println!("{summary}");
    Ok(())
}

pub fn eval(a: &EvalArgs) -> Result<()> {
    let Some(policy) = &a.policy else {
        return super::train_dqn::eval_random(&a.env, a.episodes, a.seed);
    };
    if let Some(q) = super::train_dqn::dqn_policy_at(policy, &a.env.env)? {
        return super::train_dqn::eval(q, &a.env, a.episodes, a.seed, a.attack_eps);
    }
    let mut env = make_with(&a.env.env, &parse_kwargs(&a.env.set)?)?;
    let dir = if policy.join("policy").join("policy.json").is_file() {
        policy.join("policy")
    } else {
        policy.clone()
    };
    let policy = PpoPolicy::load(
        &dir,
        env.observation_space().flat_dim(),
        env.action_space().flat_dim(),
    )?;
    let returns = ppo::evaluate(&policy, env.as_mut(), a.episodes, a.seed)?;
    let (m, s) = mean_std(&returns);
    let eps = a
        .attack_eps
        .unwrap_or_else(|| WocarConfig::for_env(env.id()).eps);
    if !(eps.is_finite() && eps >= 0.0) {
        bail!("--attack-eps must be finite and ≥ 0, got {eps}");
    }
    let rob = if eps > 0.0 {
        Some(wocar_ppo::robustness(
            &policy,
            env.as_mut(),
            a.episodes,
            eps,
            a.seed + 1000,
        )?)
    } else {
        None
    };
    println!(
        "{}",
        serde_json::json!({"env": env.id(), "episodes": a.episodes, "mean_return": m, "std_return": s, "returns": returns, "robustness": rob})
    );
    Ok(())
}
