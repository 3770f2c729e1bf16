//! `serl-bench train --algo dqn --env pong`: DQN ([`serl_algos::backbones::dqn`]) on an arcade game
//! behind the ALE stack spelled out here — `AtariPreprocessing` (no-op reset, frame skip 4 with
//! max-pooling, grey, resize to `--screen`²), `FrameStackObservation` (`--stack` frames), rewards
//! clipped to ±1 for learning; `--dqn-preset radial` is RADIAL-DQN's pipeline (one 84×84 frame,
//! restricted actions; its 168×168 crop is left out) — with a progress bar, `metrics.csv` (a row per episode and per
//! 1,000 steps), the Q-network in `policy/` and `summary.json` with the greedy policy's unclipped
//! returns.
use super::train_cmd::TrainArgs;
use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use serl_algos::backbones::dqn::{self, DqnConfig, DqnPolicy};
use serl_envs::wrappers::{
    AtariConfig, AtariPreprocessing, ClipReward, FrameStackObservation, RestrictActions,
};
use serl_envs::{Action, Env, make_with, parse_kwargs};
use std::io::Write;
use std::time::Instant;

/// The frame side, frames stacked and actions kept (None: all) of `--dqn-preset`.
fn pipeline(a: &TrainArgs, id: &str) -> Result<(usize, usize, Option<usize>)> {
    match a.dqn_preset.as_deref() {
        None => Ok((a.screen, a.stack, None)),
        Some("radial") => Ok((84, 1, radial_actions(id))),
        Some(p) => bail!("unknown --dqn-preset `{p}`; known: radial"),
    }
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

/// The observation pipeline of the arcade games for DQN.
fn stack(a: &TrainArgs, clip: bool) -> Result<Box<dyn Env>> {
    let env = make_with(&a.env.env, &parse_kwargs(&a.env.set)?)?;
    let (screen, frames, actions) = pipeline(a, env.id())?;
    let env: Box<dyn Env> = match actions {
        Some(n) => Box::new(RestrictActions::new(env, n)?),
        None => env,
    };
    let cfg = AtariConfig {
        screen_size: screen,
        ..AtariConfig::default()
    };
    let env = FrameStackObservation::new(AtariPreprocessing::new(env, cfg)?, frames)?;
    Ok(if clip {
        Box::new(ClipReward::new(env, -1.0, 1.0)?)
    } else {
        Box::new(env)
    })
}

/// The greedy policy's returns over `episodes` episodes (seeds 1000..).
fn evaluate(p: &DqnPolicy, env: &mut dyn Env, episodes: usize) -> Result<Vec<f64>> {
    let mut out = Vec::new();
    for e in 0..episodes {
        let (mut obs, _) = env.reset(Some(1000 + e as u64))?;
        let mut ret = 0.0;
        loop {
            let s = env.step(&Action::Discrete(p.act(&obs)?))?;
            ret += s.reward;
            if s.terminated || s.truncated {
                break;
            }
            obs = s.obs;
        }
        out.push(ret);
    }
    Ok(out)
}

pub fn train(a: &TrainArgs) -> Result<()> {
    if a.out.join("summary.json").is_file() {
        bail!("{} holds a finished run (summary.json)", a.out.display());
    }
    let mut env = stack(a, true)?;
    let cfg = DqnConfig {
        total_steps: a.steps,
        seed: a.seed,
        ..DqnConfig::default()
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let config = serde_json::json!({"algo": "dqn", "env": env.id(), "env_kwargs": a.env.set,
        "screen": a.screen, "stack": a.stack, "dqn_preset": a.dqn_preset, "dqn": cfg});
    std::fs::write(
        a.out.join("config.json"),
        serde_json::to_string_pretty(&config)?,
    )?;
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
    let policy = dqn::train(env.as_mut(), &cfg, &mut |r| {
        bar.set_position(r.step as u64);
        last = r.episodic_return.unwrap_or(last);
        bar.set_message(format!("clipped return {last:.1}, ε {:.2}", r.epsilon));
        let ret = r.episodic_return.map(|v| v.to_string()).unwrap_or_default();
        if io.is_ok() {
            io = writeln!(csv, "{},{},{},{ret}", r.step, r.epsilon, r.loss)
                .and_then(|_| csv.flush());
        }
    })?;
    io.context("writing metrics.csv")?;
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    let mlp = policy.net.to_mlp(&serl_algos::nn::device());
    serl_algos::nn::save_policy_dir(
        &a.out.join("policy"),
        "dqn/q",
        "serl-bench/dqn-policy/1",
        &serl_algos::nn::MlpConfig::new(mlp.sizes(), serl_algos::nn::Activation::Relu),
        &mlp,
        serde_json::json!({"actions": policy.actions, "dueling": policy.dueling, "screen": a.screen, "stack": a.stack}),
    )?;
    let returns = evaluate(&policy, stack(a, false)?.as_mut(), a.eval_episodes)?;
    let mean = returns.iter().sum::<f64>() / returns.len().max(1) as f64;
    let summary = serde_json::json!({"algo": "dqn", "env": env.id(), "steps": a.steps, "seed": a.seed,
        "final_return": mean, "eval_returns": returns, "wall_s": wall,
        "env_steps_per_sec": a.steps as f64 / wall});
    std::fs::write(
        a.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    println!("{summary}");
    Ok(())
}
