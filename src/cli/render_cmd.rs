//! `serl-bench env render --env pong --frames N --out DIR [--schedule S --stage K] [--seed K]
//! [--policy DIR]`: plays N frames — with seeded random actions, or with `--policy` a Q-network
//! from `train --algo dqn|radial-dqn` acting greedily through the pipeline it was trained with
//! (frame skip 4: one decision per 4 frames) — and writes each `--every`-th frame as a PNG — the
//! raw frame, or with `--schedule` the frame as the agent sees it at stage K — plus `strip.png`,
//! up to eight of them side by side, and `animation.gif` of all of them at their Atari timing, so
//! that a person can see the game, what an evolution does to it, and how a policy plays it.
use super::env_cmd::{EnvArgs, staged};
use super::train_dqn;
use anyhow::{Context, Result, bail};
use clap::Args;
use rand::SeedableRng;
use rand::rngs::StdRng;
use serl_algos::backbones::dqn::DqnPolicy;
use serl_envs::{Action, Env, Image, Info, Obs, Space, Step, make_with, parse_kwargs};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

#[derive(Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub env: EnvArgs,
    /// Env steps to play (random actions drawn from --seed).
    #[arg(long, default_value_t = 240)]
    pub frames: usize,
    /// Keep every K-th frame.
    #[arg(long, default_value_t = 30)]
    pub every: usize,
    /// Folder of the PNGs (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Show the frames as the agent sees them in stage --stage of this schedule.
    #[arg(long)]
    pub schedule: Option<String>,
    #[arg(long, default_value_t = 0, requires = "schedule")]
    pub stage: usize,
    /// Seed of the reset, the actions and the schedule's parameters.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A Q-network (`train --algo dqn` run folder or its `policy/`) plays instead of random
    /// actions, on the frames of --schedule's stage when one is given.
    #[arg(long)]
    pub policy: Option<PathBuf>,
}

pub fn run(a: &RenderArgs) -> Result<()> {
    if a.frames == 0 || a.every == 0 {
        bail!("--frames and --every must be ≥ 1");
    }
    let env = make_with(&a.env.env, &parse_kwargs(&a.env.set)?)?;
    if !train_dqn::has_frames(env.as_ref()) {
        bail!(
            "{} has vector observations: `env render` draws image observations (the arcade games)",
            env.id()
        );
    }
    let mut env: Box<dyn Env> = match &a.schedule {
        Some(s) => Box::new(staged(env, s, a.stage, a.seed)?),
        None => env,
    };
    let policy = a
        .policy
        .as_deref()
        .map(|p| load(p, &a.env.env))
        .transpose()?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let frames = match policy {
        Some((policy, pipe)) => played(env, &policy, pipe, a)?,
        None => random(env.as_mut(), a)?,
    };
    let mut kept = Vec::new();
    for (t, img) in frames.into_iter().enumerate().step_by(a.every) {
        write(&a.out.join(format!("frame-{t:05}.png")), &img)?;
        kept.push(img);
    }
    let strip = side_by_side(&kept[..kept.len().min(8)]);
    write(&a.out.join("strip.png"), &strip)?;
    // GIF delays are in hundredths of a second; the games run at 60 frames per second.
    gif(
        &a.out.join("animation.gif"),
        &kept,
        (a.every * 100 / 60).max(1) as u16,
    )?;
    println!(
        "{} frames, strip.png ({}×{}) and animation.gif in {}",
        kept.len(),
        strip.width,
        strip.height,
        a.out.display()
    );
    Ok(())
}

/// The observations of `a.frames` steps of seeded random actions.
fn random(env: &mut dyn Env, a: &RenderArgs) -> Result<Vec<Image>> {
    let mut rng = StdRng::seed_from_u64(a.seed);
    let (mut obs, _) = env.reset(Some(a.seed))?;
    let mut frames = Vec::with_capacity(a.frames);
    while frames.len() < a.frames {
        frames.push(obs.as_image().context("an image observation")?.clone());
        let step = env.step(&env.action_space().sample_action(&mut rng))?;
        obs = if step.terminated || step.truncated {
            env.reset(None)?.0
        } else {
            step.obs
        };
    }
    Ok(frames)
}

/// The policy (a run folder, its `policy/`, or a running run's last checkpoint) and its pipeline.
fn load(dir: &Path, env: &str) -> Result<(DqnPolicy, train_dqn::Pipeline)> {
    match train_dqn::dqn_policy_at(dir, env)? {
        Some((policy, pipe, _)) => Ok((policy, pipe)),
        // Let the loader say what is missing.
        None => train_dqn::load_policy(dir, env),
    }
}

/// The first `a.frames` game frames (as `env` shows them) while `policy` plays greedily through
/// its pipeline on top of `env`; a [`Tap`] under the pipeline keeps every frame it passes up.
fn played(
    env: Box<dyn Env>,
    policy: &DqnPolicy,
    pipe: train_dqn::Pipeline,
    a: &RenderArgs,
) -> Result<Vec<Image>> {
    let seen = Arc::new(Mutex::new(Vec::new()));
    let tap = Tap {
        inner: env,
        seen: seen.clone(),
    };
    let mut agent = train_dqn::stack_on(Box::new(tap), pipe, false)?;
    let (mut obs, _) = agent.reset(Some(a.seed))?;
    while seen.lock().expect("one thread").len() < a.frames {
        let action = Action::Discrete(policy.act(&obs)?);
        let step = agent.step(&action)?;
        obs = if step.terminated || step.truncated {
            agent.reset(None)?.0
        } else {
            step.obs
        };
    }
    let mut frames = std::mem::take(&mut *seen.lock().expect("one thread"));
    frames.truncate(a.frames);
    Ok(frames)
}

/// Passes an env through and keeps a copy of every image observation it returns.
struct Tap {
    inner: Box<dyn Env>,
    seen: Arc<Mutex<Vec<Image>>>,
}

impl Tap {
    fn keep(&self, obs: &Obs) {
        if let Some(img) = obs.as_image() {
            self.seen.lock().expect("one thread").push(img.clone());
        }
    }
}

impl Env for Tap {
    fn reset(&mut self, seed: Option<u64>) -> serl_envs::Result<(Obs, Info)> {
        let (obs, info) = self.inner.reset(seed)?;
        self.keep(&obs);
        Ok((obs, info))
    }
    fn step(&mut self, action: &Action) -> serl_envs::Result<Step> {
        let step = self.inner.step(action)?;
        self.keep(&step.obs);
        Ok(step)
    }
    fn observation_space(&self) -> &Space {
        self.inner.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.inner.action_space()
    }
    fn id(&self) -> &str {
        self.inner.id()
    }
}

/// Images of one size side by side with a 4-px white gap.
fn side_by_side(imgs: &[Image]) -> Image {
    let (h, w, c) = (imgs[0].height, imgs[0].width, imgs[0].channels);
    let width = imgs.len() * (w + 4) - 4;
    let mut data = vec![255u8; h * width * c];
    for (k, img) in imgs.iter().enumerate() {
        for r in 0..h {
            let dst = (r * width + k * (w + 4)) * c;
            data[dst..dst + w * c].copy_from_slice(&img.data[r * w * c..(r + 1) * w * c]);
        }
    }
    Image {
        height: h,
        width,
        channels: c,
        data,
    }
}

/// The frames as an animated GIF (each frame's own palette), `delay` hundredths of a second apart.
fn gif(path: &Path, frames: &[Image], delay: u16) -> Result<()> {
    let (w, h) = (frames[0].width as u16, frames[0].height as u16);
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = gif::Encoder::new(std::io::BufWriter::new(file), w, h, &[])
        .with_context(|| format!("writing {}", path.display()))?;
    enc.set_repeat(gif::Repeat::Infinite)?;
    for img in frames {
        let mut f = gif::Frame::from_rgb_speed(w, h, &rgb(img)?, 10);
        f.delay = delay;
        enc.write_frame(&f)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// The pixels as RGB (grey repeated three times).
fn rgb(img: &Image) -> Result<Vec<u8>> {
    Ok(match img.channels {
        3 => img.data.clone(),
        1 => img.data.iter().flat_map(|&v| [v, v, v]).collect(),
        c => bail!("cannot draw a {c}-channel image"),
    })
}

/// An RGB or grey image as a PNG.
fn write(path: &Path, img: &Image) -> Result<()> {
    crate::plot::write_png(path, (img.width as u32, img.height as u32), &rgb(img)?)
}
