//! What the DQN's Pong frames allow, against what the DQN does (issue 15: the trained π_0s score
//! −6 to +7 while a paddle that tracks the ball from the game's state wins by +16.5). Plays full
//! games of `PongNative-v0` behind `train`'s ALE stack (`--dqn-preset small`: the court crop,
//! 42 × 42, 4 frames) with:
//!
//! - `track`: a rule that reads only the newest frame of the observation — the ball's row (the
//!   brightest pixel off the paddles' columns, where none: the court's middle) and the agent
//!   paddle's row (the centroid of its columns) — and moves the paddle towards the ball; the
//!   same rule as the game's own test but on what the network sees;
//! - `policy DIR`: a saved DQN policy, greedy and with ε = 0.01 and 0.05 random actions.
//!
//! ```text
//! cargo run --release --example pong_obs_ceiling -- GAMES [POLICY_DIR] [--screen N] [--screen-width W]
//! ```
//!
//! `--screen N` gives the rule N × N frames instead of 42 × 42, `--screen-width W` N rows × W
//! columns (the policy keeps its own).
use anyhow::Context;
use rand::{Rng, SeedableRng};
use serl_bench::cli::train_dqn::{PONG_COURT, Pipeline, load_policy, stack_on};
use serl_bench::envs::{Action, Env, Obs, make};
use std::path::Path;

/// Rows (ball, paddle) in obs pixels from the newest frame of a (h, w, k) stack.
fn rows(obs: &Obs) -> (Option<f64>, Option<f64>) {
    let img = obs.as_image().expect("an image");
    let (h, w, k) = (img.height, img.width, img.channels);
    let px = |r: usize, c: usize| img.data[(r * w + c) * k + k - 1] as f64;
    let bg = px(h / 2, w / 2 - 3).min(px(2, w / 2));
    // The agent's paddle: columns 140–143 of 160.
    let (pc0, pc1) = (140 * w / 160, (144 * w).div_ceil(160));
    let (mut pw, mut py) = (0.0, 0.0);
    for r in 0..h {
        for c in pc0..pc1 {
            let d = (px(r, c) - bg).abs();
            pw += d;
            py += d * r as f64;
        }
    }
    // The ball: the brightest excess off both paddles' columns.
    let (mut best, mut by) = (0.0, None);
    for r in 0..h {
        for c in (20 * w).div_ceil(160)..pc0 {
            let d = px(r, c) - bg;
            if d > best {
                (best, by) = (d, Some(r as f64));
            }
        }
    }
    (by.filter(|_| best > 20.0), (pw > 0.0).then(|| py / pw))
}

fn track(obs: &Obs) -> usize {
    let (ball, paddle) = rows(obs);
    let h = obs.as_image().unwrap().height as f64;
    let (b, p) = (ball.unwrap_or(h / 2.0), paddle.unwrap_or(h / 2.0));
    if b < p - 1.0 {
        2
    } else if b > p + 1.0 {
        3
    } else {
        0
    }
}

/// One game's return; for every point lost, pushes onto `misses` the ball's row minus the
/// paddle's (obs pixels) at the last step the ball was seen before it.
fn play(
    env: &mut dyn Env,
    seed: u64,
    act: &mut dyn FnMut(&Obs) -> usize,
    misses: &mut Vec<f64>,
) -> anyhow::Result<f64> {
    let (mut obs, _) = env.reset(Some(seed))?;
    let (mut ret, mut last) = (0.0, None);
    loop {
        let s = env.step(&Action::Discrete(act(&obs)))?;
        ret += s.reward;
        if s.reward < 0.0 {
            misses.extend(last.take());
        }
        if s.terminated || s.truncated {
            return Ok(ret);
        }
        obs = s.obs;
        if let (Some(b), Some(p)) = rows(&obs) {
            last = Some(b - p);
        }
    }
}

/// Plays `games` games from reset seeds 1000, 1001, … and prints their returns and misses.
fn report(
    env: &mut dyn Env,
    games: u64,
    name: &str,
    act: &mut dyn FnMut(&Obs) -> usize,
) -> anyhow::Result<()> {
    let mut misses = Vec::new();
    let r: Vec<f64> = (0..games)
        .map(|g| play(env, 1000 + g, act, &mut misses))
        .collect::<anyhow::Result<_>>()?;
    let mean = r.iter().sum::<f64>() / r.len() as f64;
    println!("{name:>16}: mean {mean:+.1} over {games} games {r:?}");
    let mut hist = [0usize; 5];
    for m in &misses {
        hist[((m.abs() / 2.0) as usize).min(4)] += 1;
    }
    println!(
        "{:>16}  points lost by |ball − paddle| row at the last sight, 0-2/2-4/4-6/6-8/8+ px: {hist:?}",
        ""
    );
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let mut args: Vec<String> = std::env::args().collect();
    let mut flag = |name: &str| -> anyhow::Result<Option<usize>> {
        let Some(k) = args.iter().position(|a| a == name) else {
            return Ok(None);
        };
        let v = args
            .get(k + 1)
            .with_context(|| format!("{name} N"))?
            .parse();
        args.drain(k..k + 2);
        Ok(Some(v.with_context(|| format!("{name} N"))?))
    };
    let screen = flag("--screen")?.unwrap_or(Pipeline::DEFAULT.screen);
    let screen_width = flag("--screen-width")?;
    let games: u64 = args.get(1).map_or(Ok(5), |g| g.parse()).context("GAMES")?;
    // `train --dqn-preset small`'s frames on Pong (the court, all six actions), rewards unclipped.
    let court = Pipeline {
        crop: Some(PONG_COURT),
        screen,
        screen_width,
        ..Pipeline::DEFAULT
    };
    report(
        stack_on(make("pong")?, court, false)?.as_mut(),
        games,
        "track (obs)",
        &mut track,
    )?;
    if let Some(dir) = args.get(2) {
        // The policy's own pipeline (its crop and kept actions), as `serl-bench eval` reads it.
        let (pol, pipe) = load_policy(Path::new(dir), "pong")?;
        let mut env = stack_on(make("pong")?, pipe, false)?;
        for eps in [0.0, 0.01, 0.05] {
            let mut rng = rand::rngs::StdRng::seed_from_u64(7);
            let mut act = |o: &Obs| {
                if rng.random::<f64>() < eps {
                    rng.random_range(0..pol.actions)
                } else {
                    pol.act(o).expect("a policy action")
                }
            };
            report(env.as_mut(), games, &format!("dqn eps={eps}"), &mut act)?;
        }
    }
    Ok(())
}
