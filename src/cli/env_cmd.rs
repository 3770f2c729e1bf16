//! `serl-bench env …`: list, info, trace, bench, check, describe, render.
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use rand::SeedableRng;
use rand::rngs::StdRng;
use serl_envs::vector::{AutoresetMode, VectorEnv};
use serl_envs::{Action, Env, make_with, parse_kwargs, registry, trace};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Subcommand, Debug)]
pub enum EnvCommand {
    /// List the registered environment ids and their aliases.
    List,
    /// Show an environment's spaces, timestep, keywords (with defaults) and sensor panel.
    Info(InfoArgs),
    /// Set the simulator to a state, apply actions, print one JSON object per step.
    ///
    /// STATE is {"qpos": [...], "qvel": [...]}; ACTIONS is a JSON array of action arrays. The env is
    /// reset with --seed, set to STATE (then mj_forward), and each action (rounded to float32, as
    /// Gymnasium's action space is) is applied. Each line is
    /// {"obs": [...], "reward": r, "terminated": b, "truncated": b}; the trace stops after a step
    /// that terminates or truncates.
    Trace(TraceArgs),
    /// Measure env steps per second with random actions (resets included).
    ///
    /// The last line printed is a JSON object with env, steps, envs, workers, seconds, steps_per_sec.
    Bench(BenchArgs),
    /// Run the env checker (API conventions, spaces, seeding determinism) on an environment.
    Check(EnvArgs),
    /// Print each stage's observation layout under a state-evolution schedule.
    Describe(DescribeArgs),
    /// Write frames of an image env (raw, or as the agent sees them at a stage) as PNGs.
    Render(super::render_cmd::RenderArgs),
}

#[derive(Args, Debug)]
pub struct DescribeArgs {
    #[command(flatten)]
    pub env: EnvArgs,
    /// Schedule: paper, paper-15, official, or a TOML file (see `serl-bench list evolutions`).
    #[arg(long, default_value = "paper")]
    pub schedule: String,
    /// Seed that draws the schedule's parameters (angles, matrices, patches).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

#[derive(Args, Debug)]
pub struct EnvArgs {
    /// Environment id or alias (e.g. Hopper-v5, hopper, halfcheetah, walker, ant).
    #[arg(long)]
    pub env: String,
    /// Keyword overrides, as in gym.make(id, key=value): e.g. --set reset_noise_scale=0.01
    /// --set healthy_z_range=0.5,inf --set max_episode_steps=500.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    #[command(flatten)]
    pub env: EnvArgs,
    /// Print the information as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct TraceArgs {
    #[command(flatten)]
    pub env: EnvArgs,
    /// JSON file with {"qpos": [...], "qvel": [...]}.
    #[arg(long)]
    pub state: PathBuf,
    /// JSON file with an array of actions, each an array of numbers.
    #[arg(long)]
    pub actions: PathBuf,
    /// Seed of the reset that precedes setting the state (and of the schedule's parameters).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print observations in stage N of this schedule (paper, paper-15, official, or a TOML file).
    #[arg(long)]
    pub schedule: Option<String>,
    /// The stage whose observations are printed (0 = the task's own observation).
    #[arg(long, default_value_t = 0, requires = "schedule")]
    pub stage: usize,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(flatten)]
    pub env: EnvArgs,
    /// Total env steps to take (over all copies).
    #[arg(long, default_value_t = 100_000)]
    pub steps: usize,
    /// Number of env copies (a vector env when > 1).
    #[arg(long, default_value_t = 1)]
    pub envs: usize,
    /// Worker threads stepping the copies (default: 1 for one env, else min(envs, cores)).
    #[arg(long)]
    pub workers: Option<usize>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also measure the same copies on one worker, alternating runs, and report the speed-up (a
    /// ratio against an anchor measured in the same run; the machine is noisy), next to the ceiling
    /// of this machine: as many independent single-env loops on as many threads, with no sync.
    #[arg(long)]
    pub compare: bool,
}

fn make(args: &EnvArgs) -> Result<Box<dyn Env>> {
    let kw = parse_kwargs(&args.set)?;
    Ok(make_with(&args.env, &kw)?)
}

pub fn run(cmd: EnvCommand) -> Result<()> {
    match cmd {
        EnvCommand::List => {
            for s in registry() {
                println!(
                    "{:<16} aliases: {:<36} {}",
                    s.id,
                    s.aliases.join(", "),
                    s.description
                );
            }
            Ok(())
        }
        EnvCommand::Info(a) => info(&a),
        EnvCommand::Trace(a) => run_trace(&a),
        EnvCommand::Describe(a) => describe(&a),
        EnvCommand::Bench(a) => bench(&a),
        EnvCommand::Render(a) => super::render_cmd::run(&a),
        EnvCommand::Check(a) => {
            let mut env = make(&a)?;
            let report = serl_envs::checker::check_env(env.as_mut())?;
            for line in &report {
                println!("ok: {line}");
            }
            println!("{}: all {} checks passed", env.id(), report.len());
            Ok(())
        }
    }
}

fn info(a: &InfoArgs) -> Result<()> {
    let env = make(&a.env)?;
    let spec = serl_envs::spec(&a.env.env)?;
    let keywords = serl_envs::keywords(spec.id)?;
    if a.json {
        let v = serde_json::json!({
            "id": spec.id,
            "aliases": spec.aliases,
            "observation_space": env.observation_space(),
            "action_space": env.action_space(),
            "max_episode_steps": spec.max_episode_steps,
            "keywords": keywords.iter().map(|(k, d)| serde_json::json!({"name": k, "default": d})).collect::<Vec<_>>(),
            "sensor_panel": env.sensor_panel(),
            "patch_panel": patch_panel(env.as_ref())?.map(|l| serde_json::json!({
                "schedule": "paper",
                "grid": l.grid,
                "patches": (0..l.hidden.len()).map(|p| l.patch_rect(p)).collect::<Vec<_>>(),
            })),
            "assets": serl_envs::mujoco::assets_dir(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!("{} — {}", spec.id, spec.description);
    println!("observation space: {}", env.observation_space());
    println!("action space:      {}", env.action_space());
    println!("time limit:        {} steps", spec.max_episode_steps);
    println!(
        "model files:       {}",
        serl_envs::mujoco::assets_dir().display()
    );
    println!("keywords (default):");
    for (k, d) in &keywords {
        println!("  {k} = {d}");
    }
    if let Some(l) = patch_panel(env.as_ref())? {
        print_patch_panel(&l);
        return Ok(());
    }
    println!(
        "sensor panel ({} groups; `obs@k` = part of the default observation at offset k):",
        env.sensor_panel().len()
    );
    for g in env.sensor_panel() {
        let at = g.obs_offset.map(|o| format!("obs@{o}")).unwrap_or_default();
        println!("  {:<28} {:>2}  {:<8} {}", g.name, g.dim, at, g.source);
    }
    Ok(())
}

/// A pixel task's sensors: the patches of the grid the `paper` pixel schedule lays over the
/// frame (the layout after its first operator, which sets the grid), or None for a vector task.
fn patch_panel(env: &dyn Env) -> Result<Option<serl_evolutions::ImageLayout>> {
    if !matches!(
        serl_evolutions::Layout::of_env(env),
        serl_evolutions::Layout::Image(_)
    ) {
        return Ok(None);
    }
    let chain = serl_evolutions::Schedule::named("paper", env)?.build(env, 0)?;
    match chain.layout(1)? {
        serl_evolutions::Layout::Image(l) => {
            let mut l = l.clone();
            l.hidden.iter_mut().for_each(|h| *h = false);
            Ok(Some(l))
        }
        serl_evolutions::Layout::Vector(_) => Ok(None),
    }
}

fn print_patch_panel(l: &serl_evolutions::ImageLayout) {
    let (rows, cols) = l.grid;
    println!(
        "sensor panel: the frame's patches — the `paper` pixel schedule cuts the {}x{} frame into a {rows}x{cols} grid;",
        l.height, l.width
    );
    println!(
        "  patch k is row k / {cols}, column k % {cols}; `patch-mask` hides patches, `patch-reveal` shows hidden ones (docs/evolutions.md)"
    );
    for p in 0..l.hidden.len() {
        let (y0, y1, x0, x1) = l.patch_rect(p);
        println!(
            "  patch {p:<3} rows {y0:>3}..{y1:<3} columns {x0:>3}..{x1:<3} ({} x {} px)",
            y1 - y0,
            x1 - x0
        );
    }
}

/// The env at `stage` of `schedule` (built with `seed`).
pub fn staged(
    env: Box<dyn Env>,
    schedule: &str,
    stage: usize,
    seed: u64,
) -> Result<serl_evolutions::StagedEnv> {
    let sched = serl_evolutions::Schedule::named(schedule, env.as_ref())?;
    let chain = sched.build(env.as_ref(), seed)?;
    Ok(serl_evolutions::StagedEnv::new(env, chain, stage, seed)?)
}

fn describe(a: &DescribeArgs) -> Result<()> {
    let env = make(&a.env)?;
    let id = env.id().to_string();
    let sched = serl_evolutions::Schedule::named(&a.schedule, env.as_ref())?;
    let chain = sched.build(env.as_ref(), a.seed)?;
    println!(
        "{id} under schedule `{}` (seed {}), {} evolutions",
        chain.name,
        a.seed,
        chain.len()
    );
    for (n, layout) in chain.layouts.iter().enumerate() {
        if n == 0 {
            println!("\nstage 0: the task's own observation");
        } else {
            println!("\nstage {n}: f_{} = {}", n - 1, chain.ops[n - 1].describe());
        }
        print!("{layout}");
    }
    Ok(())
}

fn run_trace(a: &TraceArgs) -> Result<()> {
    let env = make(&a.env)?;
    let mut env: Box<dyn Env> = match &a.schedule {
        Some(s) => Box::new(staged(env, s, a.stage, a.seed)?),
        None => env,
    };
    let state = trace::load_state(&a.state)?;
    let actions = trace::load_actions(&a.actions)?;
    trace::check_actions(env.as_ref(), &actions, &a.actions)?;
    let (_, steps) = trace::run(env.as_mut(), &state, &actions, a.seed)?;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    for s in &steps {
        serde_json::to_writer(&mut out, s)?;
        out.write_all(b"\n")?;
    }
    out.flush()?;
    Ok(())
}

fn bench(a: &BenchArgs) -> Result<()> {
    if a.steps == 0 || a.envs == 0 {
        bail!("--steps and --envs must be at least 1");
    }
    let kw = parse_kwargs(&a.env.set)?;
    let spec = serl_envs::spec(&a.env.env)?;
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let workers = a
        .workers
        .unwrap_or(if a.envs == 1 { 1 } else { a.envs.min(cores) })
        .max(1);
    let (taken, episodes, seconds) = measure(spec.id, &kw, a.envs, workers, a.steps, a.seed)?;
    let sps = taken as f64 / seconds;
    println!(
        "{}: {taken} steps ({episodes} episodes) on {} env(s) × {workers} worker(s) in {seconds:.2} s",
        spec.id, a.envs
    );
    let mut out = serde_json::json!({"env": spec.id, "steps": taken, "envs": a.envs, "workers": workers,
        "episodes": episodes, "seconds": seconds, "steps_per_sec": sps});
    if a.compare {
        // Alternate one-worker and many-worker runs; take the best of each (noise only slows down).
        let (mut best1, mut best_w, mut best_free) = (0.0f64, sps, 0.0f64);
        for round in 0..3 {
            let (t, _, s) = measure(spec.id, &kw, a.envs, 1, a.steps, a.seed)?;
            best1 = best1.max(t as f64 / s);
            best_free = best_free.max(independent(spec.id, &kw, workers, a.steps, a.seed)?);
            if round < 2 {
                let (t, _, s) = measure(spec.id, &kw, a.envs, workers, a.steps, a.seed)?;
                best_w = best_w.max(t as f64 / s);
            }
        }
        println!(
            "speed-up of {workers} workers over 1: {:.2}x ({best_w:.0} vs {best1:.0} steps/s, best of 3); \
             ceiling ({workers} independent loops, no sync): {:.2}x",
            best_w / best1,
            best_free / best1
        );
        out["one_worker_steps_per_sec"] = best1.into();
        out["best_steps_per_sec"] = best_w.into();
        out["speedup"] = (best_w / best1).into();
        out["ceiling_speedup"] = (best_free / best1).into();
    }
    println!("{out}");
    Ok(())
}

/// `threads` independent single-env loops at once (no synchronisation): steps per second in all.
fn independent(
    id: &str,
    kw: &serl_envs::Kwargs,
    threads: usize,
    steps: usize,
    seed: u64,
) -> Result<f64> {
    let t0 = Instant::now();
    let per = steps.div_ceil(threads);
    let handles: Vec<_> = (0..threads)
        .map(|k| {
            let (id, kw) = (id.to_string(), kw.clone());
            std::thread::spawn(move || measure(&id, &kw, 1, 1, per, seed + k as u64).map(|r| r.0))
        })
        .collect();
    let mut total = 0;
    for h in handles {
        total += h
            .join()
            .map_err(|_| anyhow::anyhow!("a benchmark thread panicked"))??;
    }
    Ok(total as f64 / t0.elapsed().as_secs_f64())
}

/// Steps `envs` copies `steps` times in all with seeded random actions; returns (steps, episodes, seconds).
fn measure(
    id: &str,
    kw: &serl_envs::Kwargs,
    envs: usize,
    workers: usize,
    steps: usize,
    seed: u64,
) -> Result<(usize, usize, f64)> {
    let mut rng = StdRng::seed_from_u64(seed);
    if envs == 1 && workers == 1 {
        let mut env = make_with(id, kw)?;
        let space = env.action_space().clone();
        env.reset(Some(seed))?;
        let mut episodes = 0;
        let t0 = Instant::now();
        for _ in 0..steps {
            let s = env.step(&space.sample_action(&mut rng))?;
            if s.done() {
                episodes += 1;
                env.reset(None)?;
            }
        }
        return Ok((steps, episodes, t0.elapsed().as_secs_f64()));
    }
    let mut venv = VectorEnv::make(id, kw, envs, workers, AutoresetMode::NextStep)
        .context("building the vector env")?;
    let space = venv.single_action_space().clone();
    venv.reset(Some(seed))?;
    let rounds = steps.div_ceil(envs);
    let mut episodes = 0;
    let mut actions: Vec<Action> = Vec::with_capacity(envs);
    let t0 = Instant::now();
    for _ in 0..rounds {
        actions.clear();
        actions.extend((0..envs).map(|_| space.sample_action(&mut rng)));
        let s = venv.step(&actions)?;
        episodes += s
            .terminated
            .iter()
            .zip(&s.truncated)
            .filter(|(t, u)| **t || **u)
            .count();
    }
    Ok((rounds * envs, episodes, t0.elapsed().as_secs_f64()))
}
