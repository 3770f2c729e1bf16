//! `serl-bench train --algo dqn|radial-dqn --env pong`: DQN (RADIAL-DQN's robust loss with
//! `radial-dqn`) ([`serl_algos::backbones::dqn`]) on an arcade game
//! behind the ALE stack spelled out here — `AtariPreprocessing` (no-op reset, frame skip 4 with
//! max-pooling, grey, the `--crop` rectangle, resize to `--screen`²), `FrameStackObservation` (`--stack` frames), rewards
//! clipped to ±1 for learning; `--dqn-preset radial` is RADIAL-DQN's pipeline (one 84×84 frame,
//! restricted actions; its 168×168 crop is left out) — with a progress bar, `metrics.csv` (a row per episode and per
//! 1,000 steps), the Q-network in `policy/` and `summary.json` with the greedy policy's unclipped
//! returns. Every `--checkpoint-every` × 2,048 steps the run checkpoints itself into
//! `OUT/checkpoint/` ([`serl_algos::backbones::dqn_checkpoint`]); the same command with the same
//! `--out` resumes it bit-exactly, and the checkpoint is removed once the results are saved.
use super::env_cmd::EnvArgs;
use super::periodic_eval::PeriodicEval;
use super::train_cmd::TrainArgs;
use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use serl_algos::backbones::dqn::{self, DqnConfig, DqnPolicy, RadialConfig};
use serl_algos::backbones::pixel_attack::{self, PgdAttack};
use serl_algos::backbones::prioritized_replay::PerConfig;
use serl_algos::backbones::train_checkpoint::{self, TrainCheckpoint};
use serl_algos::nn::conv::{ConvNet, ConvSpec};
use serl_envs::wrappers::{
    AtariConfig, AtariPreprocessing, ClipReward, Crop, FrameStackObservation, RestrictActions,
};
use serl_envs::{Env, make_with, parse_kwargs};
use std::io::Write;
use std::path::Path;
use std::time::Instant;

/// The default frame side (`--screen`) and frames stacked (`--stack`): docs/games/README.md.
pub const DEFAULT_SCREEN: usize = 42;
pub const DEFAULT_STACK: usize = 4;

/// The pipeline of `--dqn-preset` (`--screen`, `--stack`, `--crop` and `--actions` unless
/// `radial`); `small` on Pong crops to [`PONG_COURT`], keeps [`PONG_NO_FIRE`] and resizes to
/// [`PONG_FRAME`] unless told.
fn pipeline(a: &TrainArgs, id: &str) -> Result<Pipeline> {
    let small_pong = a.dqn_preset.as_deref() == Some("small") && id == "PongNative-v0";
    let (screen, screen_width) = match (a.screen, a.screen_width) {
        (None, None) if small_pong => (PONG_FRAME.0, Some(PONG_FRAME.1)),
        (s, w) => (s.unwrap_or(DEFAULT_SCREEN), w),
    };
    match a.dqn_preset.as_deref() {
        None | Some("small") => Ok(Pipeline {
            screen,
            screen_width,
            stack: a.stack,
            actions: match a.actions.as_deref() {
                Some(k) => Some(Kept::parse(k)?),
                None => small_pong.then_some(PONG_NO_FIRE),
            },
            crop: match a.crop.as_deref() {
                Some(c) => Some(parse_crop(c)?),
                None => small_pong.then_some(PONG_COURT),
            },
        }),
        Some("radial") if a.crop.is_some() => {
            bail!("--crop: the radial preset keeps the whole frame (its 168×168 crop is left out)")
        }
        Some("radial") if a.actions.is_some() => {
            bail!("--actions: the radial preset keeps RADIAL-DQN's own action sets")
        }
        Some("radial") => Ok(Pipeline {
            screen: 84,
            screen_width: None,
            stack: 1,
            actions: radial_actions(id).map(Kept::first),
            crop: None,
        }),
        Some(p) => bail!("unknown --dqn-preset `{p}`; known: radial, small"),
    }
}

/// Pong's court between its walls, all columns (rows 34–193): `--dqn-preset small` crops Pong's
/// frames to it, cutting the scores and walls before the resize (docs/games/README.md: greedy −4.6
/// and −4.0 against −10.0 and −10.5 on the whole frame, seeds 1 and 2, 300k steps).
pub const PONG_COURT: Crop = Crop {
    top: 34,
    left: 0,
    height: 160,
    width: 160,
};

/// The frame `--dqn-preset small` resizes Pong's court to, (rows, columns), unless `--screen`
/// or `--screen-width` is given: 56 × 32, the court's rows at 2.9 px a pixel and its columns
/// at 5 px (1.05× the time per step of 42 × 42; docs/games/README.md, "taller frames").
pub const PONG_FRAME: (usize, usize) = (56, 32);

/// Pong's NOOP, RIGHT and LEFT without their FIRE twins (FIRE does nothing in this Pong):
/// `--dqn-preset small` keeps these three on Pong (docs/games/README.md, "the action set").
pub const PONG_NO_FIRE: Kept = Kept(0b1101);

/// `--crop TOP,LEFT,HEIGHT,WIDTH` (pixels of the game's 210 × 160 frame).
fn parse_crop(s: &str) -> Result<Crop> {
    let v: Vec<usize> = s
        .split(',')
        .map(|p| p.trim().parse())
        .collect::<Result<_, _>>()
        .ok()
        .filter(|v: &Vec<usize>| v.len() == 4)
        .with_context(|| {
            format!("--crop `{s}`: give TOP,LEFT,HEIGHT,WIDTH in pixels, e.g. 34,0,160,160")
        })?;
    Ok(Crop {
        top: v[0],
        left: v[1],
        height: v[2],
        width: v[3],
    })
}

/// RADIAL-DQN's restricted action sets (its public code): the first 4 of Pong's, the first 6 of
/// Bank Heist's and Road Runner's; Freeway keeps its 3.
fn radial_actions(id: &str) -> Option<usize> {
    match id {
        "PongNative-v0" => Some(4),
        "BankHeistNative-v0" | "RoadRunnerNative-v0" => Some(6),
        _ => None,
    }
}

/// The ALE stack of the arcade games for DQN: `actions` kept (None: all), frames resized to
/// `screen`², `frames` stacked, rewards clipped to ±1 when `clip`.
fn stack(env: &EnvArgs, pipe: Pipeline, clip: bool) -> Result<Box<dyn Env>> {
    stack_on(make_with(&env.env, &parse_kwargs(&env.set)?)?, pipe, clip)
}

/// What a DQN policy sees of a game: frames cropped (None: whole), resized to `screen`²
/// (`screen` rows × `screen_width` columns when that is set), `stack` of them stacked, the
/// `actions` kept (None: all).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pipeline {
    pub screen: usize,
    pub screen_width: Option<usize>,
    pub stack: usize,
    pub actions: Option<Kept>,
    pub crop: Option<Crop>,
}

/// The actions of a game a pipeline keeps, as a set of indices < 32 (bit i: action i).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kept(u32);

impl Kept {
    /// The first `n` actions (RADIAL-DQN's restricted sets).
    pub fn first(n: usize) -> Kept {
        Kept(((1u64 << n.min(32)) - 1) as u32)
    }
    /// The set of `indices` (each below 32).
    fn of(indices: &[usize]) -> Kept {
        Kept(indices.iter().fold(0, |m, &i| m | 1 << i))
    }
    /// The kept indices, ascending.
    pub fn list(self) -> Vec<usize> {
        (0..32).filter(|i| self.0 >> i & 1 == 1).collect()
    }
    /// `--actions`: `N` (the first N) or a list `A,B,…` of the game's action indices.
    fn parse(s: &str) -> Result<Kept> {
        let bad =
            || format!("--actions `{s}`: give N (the first N) or distinct indices A,B,… below 32");
        let v: Vec<usize> = s
            .split(',')
            .map(|p| p.trim().parse())
            .collect::<Result<_, _>>()
            .ok()
            .filter(|v: &Vec<usize>| {
                // Distinct: the set holds as many indices as the list.
                v.iter().all(|&i| i < 32) && Kept::of(v).0.count_ones() as usize == v.len()
            })
            .with_context(bad)?;
        match v[..] {
            [n] if !s.contains(',') => Ok(Kept::first(n)),
            _ => Ok(Kept::of(&v)),
        }
    }
    /// As config.json and the policy's meta record it: N when the first N, else the list.
    fn to_json(self) -> serde_json::Value {
        let l = self.list();
        if Kept::first(l.len()) == self {
            l.len().into()
        } else {
            serde_json::json!(l)
        }
    }
    fn from_json(v: &serde_json::Value) -> Result<Option<Kept>> {
        match v {
            serde_json::Value::Null => Ok(None),
            v if v.is_u64() => Ok(v.as_u64().map(|n| Kept::first(n as usize))),
            v => {
                let l: Vec<usize> = serde_json::from_value(v.clone())
                    .ok()
                    .filter(|l: &Vec<usize>| l.iter().all(|&i| i < 32))
                    .context("the policy's kept_actions: a number or a list of indices below 32")?;
                Ok(Some(Kept::of(&l)))
            }
        }
    }
}

impl Pipeline {
    /// `train`'s defaults: the whole frame at [`DEFAULT_SCREEN`]², [`DEFAULT_STACK`] deep.
    pub const DEFAULT: Self = Self {
        screen: DEFAULT_SCREEN,
        screen_width: None,
        stack: DEFAULT_STACK,
        actions: None,
        crop: None,
    };

    /// The keys config.json and the policy's meta record (`crop` and `screen_width` only when
    /// set, so the runs from before them keep their config).
    fn record(&self, into: &mut serde_json::Value) {
        into["screen"] = self.screen.into();
        if let Some(w) = self.screen_width {
            into["screen_width"] = w.into();
        }
        into["stack"] = self.stack.into();
        into["kept_actions"] = self.actions.map_or(serde_json::Value::Null, Kept::to_json);
        if let Some(c) = self.crop {
            into["crop"] = serde_json::json!(c);
        }
    }

    /// The pipeline a policy's meta records ([`Self::record`]).
    fn from_meta(meta: &serde_json::Value) -> Result<Self> {
        let n = |k: &str| {
            meta[k]
                .as_u64()
                .map(|n| n as usize)
                .with_context(|| format!("the policy's meta has no {k}"))
        };
        Ok(Self {
            screen: n("screen")?,
            screen_width: meta
                .get("screen_width")
                .map(|_| n("screen_width"))
                .transpose()?,
            stack: n("stack")?,
            actions: Kept::from_json(&meta["kept_actions"])?,
            crop: match meta.get("crop") {
                None | Some(serde_json::Value::Null) => None,
                Some(c) => Some(serde_json::from_value(c.clone()).context("the policy's crop")?),
            },
        })
    }
}

/// [`stack`] around an env already made (the raw game, or the game at an evolution stage).
pub fn stack_on(env: Box<dyn Env>, pipe: Pipeline, clip: bool) -> Result<Box<dyn Env>> {
    let env: Box<dyn Env> = match pipe.actions {
        Some(k) => Box::new(RestrictActions::subset(env, &k.list())?),
        None => env,
    };
    let cfg = AtariConfig {
        screen_size: pipe.screen,
        screen_width: pipe.screen_width,
        crop: pipe.crop,
        ..AtariConfig::default()
    };
    let env = FrameStackObservation::new(AtariPreprocessing::new(env, cfg)?, pipe.stack)?;
    Ok(if clip {
        Box::new(ClipReward::new(env, -1.0, 1.0)?)
    } else {
        Box::new(env)
    })
}

/// DQN's settings for `--algo dqn|radial-dqn` on game `id` and `--dqn-preset`: the Nature CNN
/// (with its 512-unit layer) for RADIAL's 84×84 frames, the default small CNN otherwise; RADIAL's
/// robust loss for `radial-dqn`; Freeway explores with εz-greedy (μ = 2, Dabney et al. 2021):
/// under ε-greedy its chicken never crosses the road, and DQN never sees a point
/// (docs/games/README.md). `--dqn KEY=VALUE` goes over all of these.
fn config(a: &TrainArgs, id: &str) -> Result<DqnConfig> {
    let mut cfg = DqnConfig {
        total_steps: a.steps,
        seed: a.seed,
        radial: (a.algo == "radial-dqn").then(RadialConfig::default),
        ez_mu: if id == "FreewayNative-v0" { 2.0 } else { 0.0 },
        ..DqnConfig::default()
    };
    match a.dqn_preset.as_deref() {
        Some("radial") => {
            cfg.conv = dqn::NATURE_CNN.to_vec();
            cfg.hidden = vec![512];
        }
        Some("small") => small_preset(&mut cfg),
        _ => {}
    }
    let mut v = serde_json::to_value(&cfg)?;
    let keys = cfg.keys();
    for kv in &a.dqn_sets {
        let Some((k, val)) = kv.split_once('=') else {
            bail!("--dqn `{kv}`: give KEY=VALUE");
        };
        if !keys.iter().any(|known| known == k) {
            bail!("--dqn `{k}`: not a DQN setting; known: {}", keys.join(", "));
        }
        v[k] = serde_json::from_str(val).unwrap_or_else(|_| serde_json::Value::String(val.into()));
    }
    let cfg: DqnConfig = serde_json::from_value(v).context("--dqn: a value of the wrong type")?;
    cfg.validate()?;
    Ok(cfg)
}

/// `--dqn-preset small`: the best measured Pong learner (docs/games/README.md, "DQN π_0"): the
/// network 16@4s2 → 16@3s2 → 256, one update per agent step from step 10k on, 3-step returns,
/// prioritized replay, ε decayed over the first 100k steps (the settings of Lapan's *Deep
/// Reinforcement Learning Hands-On* Pong examples on a smaller network), a 50k buffer (−10.0 and
/// −10.5 greedy on seeds 1 and 2 after 300k steps, against −12.3 and −16.7 with Lapan's 10k), the
/// update on two shards (`update_threads = 2`, this machine's two cores: 1.55× the agent steps/s,
/// docs/performance.md), Adam decayed linearly from 1e-4 to 1e-5 over the first 490k steps after
/// learning starts and then held, and a minibatch of 16 rows (1.65× the steps/s of 32, learning
/// as much per step): +10.3 and +11.8 greedy in 2M steps with a 128-wide hidden layer (29 minutes
/// on the eleventh session's machine). Since the thirteenth session the hidden layer is 256 wide:
/// 1.3× the time per step, ahead at every 100k steps on seeds 1 and 2 (seed 1: +7.0 over
/// 500–600k steps against −0.2), and 1.2M steps in 30.6 and 28.0 minutes on both cores gave
/// +14.0 and +12.4 greedy over 10 games, +10.8 and +11.3 over 40 (seeds 1 and 2); Munchausen DQN's
/// target in place of double DQN's gave +12.05 and +6.9 over 40 on the same seeds. Since the
/// fourteenth session the rate decays on from 1e-5 to 1e-6 at the last step instead of being held
/// (`learning_rate_final`): +12.2 and +12.0 over 40 games on seeds 1 and 2, every game won. On Pong its
/// pipeline ([`pipeline`]) also crops the frames to [`PONG_COURT`] and keeps [`PONG_NO_FIRE`].
/// Since the sixteenth session it resizes Pong's court to [`PONG_FRAME`], 56 rows × 32 columns
/// (taller frames, 1.05× the time per step): +13.9 over 40 games on seed 1 (fifteenth session)
/// and ahead of 42 × 42 at every 100k steps on seeds 1 and 2 (docs/games/README.md, "taller
/// frames"); `--screen 42` gives the square frames back.
fn small_preset(cfg: &mut DqnConfig) {
    let conv = |channels, kernel| ConvSpec {
        channels,
        kernel,
        stride: 2,
    };
    cfg.conv = vec![conv(16, 4), conv(16, 3)];
    cfg.hidden = vec![256];
    cfg.train_freq = 1;
    cfg.buffer_size = 50_000;
    cfg.learning_starts = 10_000;
    cfg.n_step = 3;
    cfg.per = Some(PerConfig::default());
    cfg.learning_rate_end = Some(1e-5);
    cfg.learning_rate_decay_steps = Some(490_000);
    cfg.learning_rate_final = Some(1e-6);
    cfg.batch_size = 16;
    cfg.update_threads = 2;
    cfg.eps_fraction = (100_000.0 / cfg.total_steps.max(1) as f64).min(1.0);
}

/// The training checkpoint of `a.out` (module doc) and, when the run resumes from it, the step
/// it resumes at (0 if unreadable: the trainer then says why); a checkpoint of another command
/// (its config.json differs) is refused before anything is overwritten.
fn checkpoint(a: &TrainArgs, config: &serde_json::Value) -> Result<(TrainCheckpoint, Option<u64>)> {
    if a.checkpoint_every == 0 {
        bail!("--checkpoint-every must be ≥ 1");
    }
    let ck = TrainCheckpoint {
        dir: a.out.join("checkpoint"),
        every: a.checkpoint_every * 2048,
    };
    if !ck.exists() {
        return Ok((ck, None));
    }
    let old: Option<serde_json::Value> = std::fs::read(a.out.join("config.json"))
        .ok()
        .and_then(|t| serde_json::from_slice(&t).ok());
    if old.as_ref() != Some(config) {
        bail!(
            "{} holds the checkpoint of another run (its config.json differs from this \
             command's); choose another --out or delete it",
            a.out.display()
        );
    }
    let at = train_checkpoint::peek(&ck).and_then(|v| v["steps"].as_u64());
    eprintln!(
        "resuming from the training checkpoint in {} at step {} (replaying its actions first)",
        ck.dir.display(),
        at.map_or("?".into(), |s| s.to_string())
    );
    Ok((ck, Some(at.unwrap_or(0))))
}

pub fn train(a: &TrainArgs) -> Result<()> {
    if a.out.join("summary.json").is_file() {
        bail!("{} holds a finished run (summary.json)", a.out.display());
    }
    if a.eval_every == Some(0) {
        bail!("--eval-every must be ≥ 1");
    }
    if a.eval_every.is_some() && a.eval_episodes == 0 {
        bail!("--eval-every needs --eval-episodes ≥ 1");
    }
    if a.keep_every == Some(0) {
        bail!("--keep-every must be ≥ 1");
    }
    let id = serl_envs::spec(&a.env.env)?.id;
    let pipe = pipeline(a, id)?;
    let mut env = stack(&a.env, pipe, true)?;
    let cfg = config(a, id)?;
    let mut config = serde_json::json!({"algo": a.algo, "env": env.id(), "env_kwargs": a.env.set});
    pipe.record(&mut config);
    config["dqn_preset"] = serde_json::json!(a.dqn_preset);
    config["dqn"] = serde_json::to_value(&cfg)?;
    let (ck, resumed_at) = checkpoint(a, &config)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    std::fs::write(
        a.out.join("config.json"),
        serde_json::to_string_pretty(&config)?,
    )?;
    // Rewritten whole: a resumed run hands the rows before its checkpoint over again.
    let mut csv = std::io::BufWriter::new(std::fs::File::create(a.out.join("metrics.csv"))?);
    writeln!(csv, "step,epsilon,loss,episodic_return")?;
    let bar = ProgressBar::new(a.steps as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} steps ({eta} left) {msg}",
        )
        .expect("template"),
    );
    let (t0, mut last, mut io) = (Instant::now(), f64::NAN, Ok(()));
    let run = dqn::DqnCheckpoint {
        ck: &ck,
        run: config.clone(),
    };
    let mut meta = serde_json::json!({"env": env.id(), "trained_as": a.algo});
    pipe.record(&mut meta);
    let mut evals = match a.eval_every {
        Some(_) => Some(PeriodicEval::open(
            &a.out,
            stack(&a.env, pipe, false)?,
            a.eval_episodes,
            meta.clone(),
            (t0, resumed_at),
        )?),
        None => None,
    };
    let (eval_every, keep_every) = (a.eval_every, a.keep_every);
    let mut run_hooks = |step: usize, p: &DqnPolicy| {
        if keep_every.is_some_and(|k| step.is_multiple_of(k)) {
            let mut meta = meta.clone();
            meta["step"] = serde_json::json!(step);
            p.save(&a.out.join("snapshots").join(step.to_string()), meta)?;
        }
        match evals.as_mut() {
            Some(e) if eval_every.is_some_and(|k| step.is_multiple_of(k)) => e.run(step, p),
            _ => Ok(()),
        }
    };
    // One hook at the steps either option asks for.
    let every = match (eval_every, keep_every) {
        (Some(e), Some(k)) => Some(gcd(e, k)),
        (e, k) => e.or(k),
    };
    let mut hook = every.map(|every| dqn::DqnEval {
        every,
        run: &mut run_hooks,
    });
    let policy = dqn::train_resumable(
        env.as_mut(),
        &cfg,
        &run,
        &mut |r| {
            bar.set_position(r.step as u64);
            last = r.episodic_return.unwrap_or(last);
            bar.set_message(format!("clipped return {last:.1}, ε {:.2}", r.epsilon));
            let ret = r.episodic_return.map(|v| v.to_string()).unwrap_or_default();
            if io.is_ok() {
                io = writeln!(csv, "{},{},{},{ret}", r.step, r.epsilon, r.loss)
                    .and_then(|_| csv.flush());
            }
        },
        hook.as_mut(),
    )?;
    io.context("writing metrics.csv")?;
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    policy.save(&a.out.join("policy"), meta)?;
    let mut clean = stack(&a.env, pipe, false)?;
    let returns = pixel_attack::evaluate(&policy, clean.as_mut(), a.eval_episodes, 1000, None)?;
    let random = random_returns(clean.as_mut(), a.eval_episodes, 1000)?;
    // A resumed run's wall time is this process's, its replay included.
    let summary = serde_json::json!({"algo": a.algo, "env": env.id(), "steps": a.steps, "seed": a.seed,
        "final_return": mean(&returns), "eval_returns": returns,
        "random_return": mean(&random), "random_returns": random, "wall_s": wall, "resumed": resumed_at.is_some(),
        "env_steps_per_sec": (a.steps as f64 - resumed_at.unwrap_or(0) as f64) / wall,
        "periodic_eval": evals.as_ref().map(PeriodicEval::summary)});
    std::fs::write(
        a.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    train_checkpoint::remove(&ck)?;
    println!("{summary}");
    Ok(())
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// The returns of uniformly random actions through the same pipeline and reset seeds as the
/// greedy evaluation ([`pixel_attack::evaluate`]): the floor a trained policy is read against.
fn random_returns(env: &mut dyn Env, episodes: usize, seed: u64) -> Result<Vec<f64>> {
    use rand::SeedableRng;
    let mut out = Vec::with_capacity(episodes);
    for e in 0..episodes as u64 {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed + e);
        env.reset(Some(seed + e))?;
        let mut ret = 0.0;
        loop {
            let s = env.step(&env.action_space().sample_action(&mut rng))?;
            ret += s.reward;
            if s.terminated || s.truncated {
                break;
            }
        }
        out.push(ret);
    }
    Ok(out)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The folder holding a Q-network under `path`: a `train --algo dqn` run folder's `policy/`, or
/// `path` itself; None when neither holds one.
pub fn q_network_dir(path: &Path) -> Option<std::path::PathBuf> {
    [path.join("policy"), path.to_path_buf()]
        .into_iter()
        .find(|d| d.join("net.json").is_file())
}

/// Whether `env` shows image observations (H × W × C), as the arcade games do.
pub fn has_frames(env: &dyn Env) -> bool {
    env.observation_space()
        .as_box()
        .is_some_and(|b| b.shape.len() == 3)
}

/// `serl-bench eval --random --env GAME`: [`random_returns`] through the default pipeline.
pub fn eval_random(env: &EnvArgs, episodes: usize, seed: u64) -> Result<()> {
    let probe = make_with(&env.env, &parse_kwargs(&env.set)?)?;
    if !has_frames(probe.as_ref()) {
        bail!(
            "--random plays an arcade game; {} has vector observations",
            probe.id()
        );
    }
    let mut e = stack_on(probe, Pipeline::DEFAULT, false)?;
    let returns = random_returns(e.as_mut(), episodes, seed)?;
    println!(
        "{}",
        serde_json::json!({"env": e.id(), "episodes": episodes, "policy": "random",
            "mean_return": mean(&returns), "returns": returns})
    );
    Ok(())
}

/// A Q-network written by `train --algo dqn|radial-dqn` and the pipeline it was trained with
/// (from its meta); a policy trained on another game than `env` is refused.
pub fn load_policy(dir: &Path, env: &str) -> Result<(DqnPolicy, Pipeline)> {
    let (policy, meta) = DqnPolicy::load(dir)?;
    let pipe = Pipeline::from_meta(&meta)?;
    trained_on(&meta, env, dir)?;
    Ok((policy, pipe))
}

/// Refuses a policy whose meta (or run config) `meta` names another game than `env`.
fn trained_on(meta: &serde_json::Value, env: &str, dir: &Path) -> Result<()> {
    let id = serl_envs::spec(env)?.id;
    let trained_on = meta["env"].as_str().unwrap_or("");
    if !trained_on.is_empty() && trained_on != id {
        bail!(
            "the policy in {} was trained on {trained_on}, not {id}",
            dir.display()
        );
    }
    Ok(())
}

/// The Q-network of a `train --algo dqn|radial-dqn` run still going or stopped (its folder holds no
/// `policy/` yet): the online network of its last training checkpoint, the pipeline of its
/// config.json and the step the checkpoint was saved at. None when `run` holds no checkpoint.
pub fn checkpoint_policy(run: &Path, env: &str) -> Result<Option<(DqnPolicy, Pipeline, u64)>> {
    let ck = TrainCheckpoint::new(run.join("checkpoint"));
    let q = ck.dir.join("state").join("q");
    if !q.join("net.json").is_file() {
        return Ok(None);
    }
    let path = run.join("config.json");
    let config: serde_json::Value = std::fs::read(&path)
        .map_err(anyhow::Error::from)
        .and_then(|t| Ok(serde_json::from_slice(&t)?))
        .with_context(|| format!("reading the run's {}", path.display()))?;
    let cfg: DqnConfig = serde_json::from_value(config["dqn"].clone())
        .with_context(|| format!("the DQN settings of {}", path.display()))?;
    let (net, _) = ConvNet::load(&q).with_context(|| {
        format!(
            "the checkpoint in {} (saved as you read?)",
            ck.dir.display()
        )
    })?;
    let nq = cfg.quantile_count();
    let actions = (net.output_size() / nq).saturating_sub(usize::from(cfg.dueling));
    let policy = DqnPolicy::of_net(net, actions, (cfg.dueling, nq), &q)?;
    trained_on(&config, env, run)?;
    let step = train_checkpoint::peek(&ck)
        .and_then(|v| v["steps"].as_u64())
        .with_context(|| format!("the step of the checkpoint in {}", ck.dir.display()))?;
    Ok(Some((policy, Pipeline::from_meta(&config)?, step)))
}

/// A Q-network policy at `path`: a finished run folder's `policy/` or a policy folder itself, else
/// a run's last training checkpoint ([`checkpoint_policy`], with its step); None when `path`
/// holds no Q-network.
pub fn dqn_policy_at(path: &Path, env: &str) -> Result<Option<(DqnPolicy, Pipeline, Option<u64>)>> {
    if let Some(dir) = q_network_dir(path) {
        let (p, pipe) = load_policy(&dir, env)?;
        return Ok(Some((p, pipe, None)));
    }
    Ok(checkpoint_policy(path, env)?.map(|(p, pipe, step)| (p, pipe, Some(step))))
}

/// `serl-bench eval --policy PATH` on a Q-network ([`dqn_policy_at`]): greedy returns on the
/// pipeline it was trained with, and with `--attack-eps` (pixel units / 255; default RADIAL's
/// 3/255) the return under a 10-step PGD attack. A checkpoint's step is part of the output.
pub fn eval(
    (policy, pipe, step): (DqnPolicy, Pipeline, Option<u64>),
    env: &EnvArgs,
    episodes: usize,
    seed: u64,
    eps: Option<f32>,
) -> Result<()> {
    let mut e = stack(env, pipe, false)?;
    let eps = eps.unwrap_or(RadialConfig::default().eps);
    if !(eps.is_finite() && eps >= 0.0) {
        bail!("--attack-eps must be finite and ≥ 0, got {eps}");
    }
    let clean = pixel_attack::evaluate(&policy, e.as_mut(), episodes, seed, None)?;
    let attack = PgdAttack { eps, steps: 10 };
    let attacked = if eps > 0.0 {
        Some(pixel_attack::evaluate(
            &policy,
            e.as_mut(),
            episodes,
            seed,
            Some(attack),
        )?)
    } else {
        None
    };
    println!(
        "{}",
        serde_json::json!({"env": e.id(), "checkpoint_step": step, "episodes": episodes,
            "mean_return": mean(&clean), "returns": clean, "attack_eps": eps, "attacked_mean_return": attacked.as_deref().map(mean),
            "attacked_returns": attacked})
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use serl_algos::backbones::munchausen::MunchausenConfig;
    use serl_algos::backbones::quantile_regression::QuantileConfig;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        train: TrainArgs,
    }

    fn cfg_of(args: &[&str]) -> Result<DqnConfig> {
        let a =
            Cli::try_parse_from([&["train", "--algo", "dqn", "--out", "x"], args].concat())?.train;
        config(&a, serl_envs::spec(&a.env.env)?.id)
    }

    /// Freeway explores with εz-greedy unless `--dqn` says otherwise; the other games with
    /// ε-greedy; a bad exponent is refused here, before the run folder is written.
    #[test]
    fn freeway_defaults_to_ez_greedy() {
        assert_eq!(cfg_of(&["--env", "freeway"]).unwrap().ez_mu, 2.0);
        assert_eq!(cfg_of(&["--env", "pong"]).unwrap().ez_mu, 0.0);
        let plain = cfg_of(&["--env", "freeway", "--dqn", "ez_mu=0"]).unwrap();
        assert_eq!(plain.ez_mu, 0.0);
        let bad = cfg_of(&["--env", "pong", "--dqn", "ez_mu=-1"]).unwrap_err();
        assert!(format!("{bad:#}").contains("ez_mu"), "{bad:#}");
    }

    /// `--dqn per={}` turns prioritized replay on at its defaults; a bad α is refused before the
    /// run folder is written.
    #[test]
    fn per_is_a_setting() {
        assert_eq!(cfg_of(&["--env", "pong"]).unwrap().per, None);
        let per = cfg_of(&["--env", "pong", "--dqn", "per={}"]).unwrap().per;
        assert_eq!(per, Some(PerConfig::default()));
        let bad = cfg_of(&["--env", "pong", "--dqn", r#"per={"alpha":2}"#]).unwrap_err();
        assert!(format!("{bad:#}").contains("alpha"), "{bad:#}");
    }

    /// `--dqn munchausen={}` is a setting although an unset one is left out of the JSON; it
    /// needs `double=false`, and says so.
    #[test]
    fn munchausen_is_a_setting() {
        let on = [
            "--env",
            "pong",
            "--dqn",
            "munchausen={}",
            "--dqn",
            "double=false",
        ];
        let m = cfg_of(&on).unwrap().munchausen;
        assert_eq!(m, Some(MunchausenConfig::default()));
        let bad = cfg_of(&["--env", "pong", "--dqn", "munchausen={}"]).unwrap_err();
        assert!(format!("{bad:#}").contains("double=false"), "{bad:#}");
    }

    /// `--dqn quantiles={"n":32}` (QR-DQN) is a setting although an unset one is left out of
    /// the JSON; N = 0 and QR-DQN beside Munchausen are refused with the reason.
    #[test]
    fn quantiles_are_a_setting() {
        let on = ["--env", "pong", "--dqn", r#"quantiles={"n":32}"#];
        let q = cfg_of(&on).unwrap().quantiles;
        assert_eq!(q, Some(QuantileConfig { n: 32, kappa: 1.0 }));
        let zero = cfg_of(&["--env", "pong", "--dqn", r#"quantiles={"n":0}"#]).unwrap_err();
        assert!(format!("{zero:#}").contains("n in 1..=10000"), "{zero:#}");
        let both = [
            "--env",
            "pong",
            "--dqn",
            "quantiles={}",
            "--dqn",
            "munchausen={}",
            "--dqn",
            "double=false",
        ];
        let bad = cfg_of(&both).unwrap_err();
        assert!(format!("{bad:#}").contains("munchausen"), "{bad:#}");
    }

    /// `--dqn-preset small` is the small-network Pong learner of docs/games/README.md (its
    /// settings, court crop and 56 × 32 frame as the committed run's config.json has them, ε over
    /// 100k steps); `--dqn`, `--crop`, `--screen` and `--screen-width` still override it, and it
    /// crops no other game; an unknown preset names the known ones.
    #[test]
    fn the_small_preset_is_the_committed_pong_run() {
        let small = [
            "--env",
            "pong",
            "--dqn-preset",
            "small",
            "--steps",
            "1200000",
        ];
        let cfg = cfg_of(&small).unwrap();
        let run = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/docs/results/dqn/pong-preset-tall56x32-2t-s1-1200k/config.json"
        ))
        .unwrap();
        let run: serde_json::Value = serde_json::from_str(&run).unwrap();
        let want: DqnConfig = serde_json::from_value(run["dqn"].clone()).unwrap();
        assert_eq!(cfg.eps_fraction, 100_000.0 / 1_200_000.0);
        assert_eq!(cfg.learning_rate_at(500_000), 1e-5);
        assert_eq!(cfg.learning_rate_at(1_200_000), 1e-6);
        assert_eq!((cfg.buffer_size, cfg.update_threads), (50_000, 2));
        assert_eq!(cfg.hidden, vec![256]);
        assert_eq!(DqnConfig { seed: 1, ..cfg }, want);
        let pipe = pipe_of(&small).unwrap();
        assert_eq!(pipe.crop, Some(PONG_COURT));
        assert_eq!(pipe.actions.map(Kept::list), Some(vec![0, 2, 3]));
        assert_eq!(Pipeline::from_meta(&run).unwrap(), pipe);
        assert_eq!((pipe.screen, pipe.screen_width), (56, Some(32)));
        let square = pipe_of(&[&small[..], &["--screen", "42"]].concat()).unwrap();
        assert_eq!((square.screen, square.screen_width), (42, None));
        let wide = pipe_of(&[&small[..], &["--screen-width", "48"]].concat()).unwrap();
        assert_eq!((wide.screen, wide.screen_width), (DEFAULT_SCREEN, Some(48)));
        let whole = pipe_of(&[&small[..], &["--crop", "0,0,210,160"]].concat()).unwrap();
        assert_eq!(whole.crop.map(|c| c.height), Some(210));
        let six = pipe_of(&[&small[..], &["--actions", "6"]].concat()).unwrap();
        assert_eq!(six.actions, Some(Kept::first(6)));
        let freeway = pipe_of(&["--env", "freeway", "--dqn-preset", "small"]).unwrap();
        assert_eq!((freeway.crop, freeway.actions), (None, None));
        assert_eq!(pipe_of(&["--env", "pong"]).unwrap(), Pipeline::DEFAULT);
        let narrow = cfg_of(&[&small[..], &["--dqn", "hidden=[128]"]].concat()).unwrap();
        assert_eq!(narrow.hidden, vec![128]);
        let a = Cli::try_parse_from([
            "train",
            "--algo",
            "dqn",
            "--out",
            "x",
            "--env",
            "pong",
            "--dqn-preset",
            "big",
        ])
        .unwrap()
        .train;
        let bad = pipeline(&a, "PongNative-v0").unwrap_err();
        assert!(
            format!("{bad:#}").contains("known: radial, small"),
            "{bad:#}"
        );
    }

    fn pipe_of(args: &[&str]) -> Result<Pipeline> {
        let a =
            Cli::try_parse_from([&["train", "--algo", "dqn", "--out", "x"], args].concat())?.train;
        pipeline(&a, serl_envs::spec(&a.env.env)?.id)
    }

    /// `--crop` reaches the wrapper and the policy's meta and back; a malformed crop, one that
    /// leaves the frame, and a crop with the radial preset are refused before any training.
    #[test]
    fn a_crop_is_part_of_the_pipeline_and_its_record() {
        let pipe = pipe_of(&["--env", "pong", "--crop", "34,0,160,160"]).unwrap();
        let court = Crop {
            top: 34,
            left: 0,
            height: 160,
            width: 160,
        };
        assert_eq!(pipe.crop, Some(court));
        let mut meta = serde_json::json!({});
        pipe.record(&mut meta);
        assert_eq!(Pipeline::from_meta(&meta).unwrap(), pipe);
        let mut plain = serde_json::json!({});
        Pipeline::DEFAULT.record(&mut plain);
        assert!(plain.get("crop").is_none(), "{plain}");
        assert_eq!(Pipeline::from_meta(&plain).unwrap(), Pipeline::DEFAULT);
        let env = stack_on(make_with("pong", &Default::default()).unwrap(), pipe, false).unwrap();
        assert_eq!(
            env.observation_space().as_box().unwrap().shape,
            vec![42, 42, 4]
        );
        for bad in ["34,0,160", "a,0,1,1", "34,0,-1,160"] {
            let e = pipe_of(&["--env", "pong", "--crop", bad]).unwrap_err();
            assert!(format!("{e:#}").contains("TOP,LEFT,HEIGHT,WIDTH"), "{e:#}");
        }
        let off = pipe_of(&["--env", "pong", "--crop", "34,0,177,160"]).unwrap();
        let e = stack_on(make_with("pong", &Default::default()).unwrap(), off, false).err();
        assert!(format!("{:#}", e.unwrap()).contains("crop"));
        let radial = [
            "--env",
            "pong",
            "--dqn-preset",
            "radial",
            "--crop",
            "34,0,160,160",
        ];
        assert!(pipe_of(&radial).is_err());
    }

    /// `--screen-width` makes the frame `--screen` rows by that many columns: it reaches the env's
    /// space and the policy's meta and back; unset, the meta has no `screen_width`.
    #[test]
    fn a_screen_width_is_part_of_the_pipeline_and_its_record() {
        let tall = ["--env", "pong", "--screen", "56", "--screen-width", "32"];
        let pipe = pipe_of(&tall).unwrap();
        assert_eq!((pipe.screen, pipe.screen_width), (56, Some(32)));
        let mut meta = serde_json::json!({});
        pipe.record(&mut meta);
        assert_eq!(meta["screen_width"], 32);
        assert_eq!(Pipeline::from_meta(&meta).unwrap(), pipe);
        let env = stack_on(make_with("pong", &Default::default()).unwrap(), pipe, false).unwrap();
        assert_eq!(
            env.observation_space().as_box().unwrap().shape,
            vec![56, 32, 4]
        );
        let mut plain = serde_json::json!({});
        Pipeline::DEFAULT.record(&mut plain);
        assert!(plain.get("screen_width").is_none(), "{plain}");
        let zero = pipe_of(&["--env", "pong", "--screen-width", "0"]).unwrap();
        let e = stack_on(make_with("pong", &Default::default()).unwrap(), zero, false).err();
        assert!(format!("{:#}", e.unwrap()).contains("screen_width"));
    }

    /// `--actions N` keeps the first N and is recorded as N (as the radial runs' meta has it),
    /// a list is recorded as the list; both come back from the meta and reach the env's action
    /// space; malformed lists, actions the game lacks and `--actions` beside radial's own sets are
    /// refused before any training.
    #[test]
    fn kept_actions_are_part_of_the_pipeline_and_its_record() {
        let four = pipe_of(&["--env", "pong", "--actions", "4"]).unwrap();
        let three = pipe_of(&["--env", "pong", "--actions", "0,2,3"]).unwrap();
        assert_eq!(four.actions.map(Kept::list), Some(vec![0, 1, 2, 3]));
        assert_eq!(three.actions.map(Kept::list), Some(vec![0, 2, 3]));
        for (pipe, want) in [
            (four, serde_json::json!(4)),
            (three, serde_json::json!([0, 2, 3])),
        ] {
            let mut meta = serde_json::json!({});
            pipe.record(&mut meta);
            assert_eq!(meta["kept_actions"], want);
            assert_eq!(Pipeline::from_meta(&meta).unwrap(), pipe);
            let env = stack_on(make_with("pong", &Default::default()).unwrap(), pipe, false);
            assert_eq!(env.unwrap().action_space().flat_dim(), 1);
        }
        let radial = pipe_of(&["--env", "pong", "--dqn-preset", "radial"]).unwrap();
        assert_eq!(radial.actions, Some(Kept::first(4)));
        let too_many = pipe_of(&["--env", "pong", "--actions", "0,6"]).unwrap();
        let e = stack_on(
            make_with("pong", &Default::default()).unwrap(),
            too_many,
            false,
        );
        assert!(format!("{:#}", e.err().unwrap()).contains("RestrictActions"));
        for bad in ["", "a", "0,,2", "40", "0,2,0"] {
            let e = pipe_of(&["--env", "pong", "--actions", bad]).unwrap_err();
            assert!(format!("{e:#}").contains("--actions"), "{bad}: {e:#}");
        }
        let both = ["--env", "pong", "--dqn-preset", "radial", "--actions", "3"];
        assert!(pipe_of(&both).is_err());
    }
}
