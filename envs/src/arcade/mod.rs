//! Native Rust arcade games with Atari-like frames (210 × 160 RGB, the ALE's screen), one file per
//! game. Each steps one Atari frame per `step` — as ALE's `NoFrameskip` ids do — so that frame
//! skipping, max-pooling, grey-scale, resizing and stacking stay wrappers
//! ([`crate::wrappers`]), as in Gymnasium's `AtariPreprocessing`. Their rules and how they differ from
//! the Atari originals are in docs/games/. A game implements [`Game`] (its rules: restart,
//! frame, draw); [`Arcade`] runs any of them as an [`Env`].
//!
//! - [`pong`]: `PongNative-v0` (alias `pong`);
//! - [`bank_heist`]: `BankHeistNative-v0` (alias `bankheist`);
//! - [`freeway`]: `FreewayNative-v0` (alias `freeway`);
//! - [`road_runner`]: `RoadRunnerNative-v0` (alias `roadrunner`).
pub mod bank_heist;
pub mod freeway;
pub mod pong;
pub mod road_runner;

pub use bank_heist::BankHeist;
pub use freeway::Freeway;
pub use pong::Pong;
pub use road_runner::RoadRunner;

use crate::core::{Action, Env, Info, Obs, Step};
use crate::error::{EnvError, Result};
use crate::kwargs::KwReader;
use crate::spaces::{Discrete, Space};
use rand::SeedableRng;
use rand::rngs::StdRng;

/// One arcade game's rules, which [`Arcade`] runs as an [`Env`] (reset and step bookkeeping,
/// spaces, action checks and the frame are the same for every game).
pub trait Game: Send + Sized {
    const ID: &'static str;
    /// The size of the game's minimal action set (`Discrete(ACTIONS)`).
    const ACTIONS: usize;
    /// The game with its keywords (`make_with`).
    fn from_kwargs(kw: &mut KwReader) -> Result<Self>;
    /// A new game, drawing what is random from `rng` (seeded by the reset).
    fn restart(&mut self, rng: &mut StdRng);
    /// One Atari frame under action `a` (< ACTIONS): (reward, game over).
    fn frame(&mut self, a: usize, rng: &mut StdRng) -> (f64, bool);
    /// Draws the current frame.
    fn draw(&self, canvas: &mut Canvas);
    fn info(&self) -> Info;
}

/// A [`Game`] as an environment: one frame per step, 210 × 160 RGB observations.
pub struct Arcade<G> {
    game: G,
    canvas: Canvas,
    rng: StdRng,
    obs_space: Space,
    act_space: Space,
    /// None before the first reset; Some(true) after the game ended.
    needs_reset: Option<bool>,
}

impl<G: Game> Arcade<G> {
    pub fn from_kwargs(kw: &mut KwReader) -> Result<Self> {
        Ok(Self {
            game: G::from_kwargs(kw)?,
            canvas: Canvas::default(),
            rng: StdRng::seed_from_u64(0),
            obs_space: frame_space(),
            act_space: Space::Discrete(Discrete { n: G::ACTIONS }),
            needs_reset: None,
        })
    }
    /// The game's state.
    pub fn game(&self) -> &G {
        &self.game
    }
    fn observe(&mut self) -> Obs {
        self.game.draw(&mut self.canvas);
        Obs::Image(self.canvas.image())
    }
}

impl<G: Game> Env for Arcade<G> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        if let Some(s) = seed {
            self.rng = StdRng::seed_from_u64(s);
        }
        self.game.restart(&mut self.rng);
        self.needs_reset = Some(false);
        Ok((self.observe(), self.game.info()))
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        match self.needs_reset {
            None => return Err(EnvError::StepBeforeReset),
            Some(true) => return Err(EnvError::StepAfterDone),
            Some(false) => {}
        }
        action.validate(&self.act_space)?;
        let Action::Discrete(a) = *action else {
            unreachable!("validated as discrete")
        };
        let (reward, terminated) = self.game.frame(a, &mut self.rng);
        self.needs_reset = Some(terminated);
        Ok(Step {
            obs: self.observe(),
            reward,
            terminated,
            truncated: false,
            info: self.game.info(),
        })
    }
    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }
    fn id(&self) -> &str {
        G::ID
    }
}

/// Plays `G` from `seed` with `policy` until the game ends or `cap` frames; returns (return,
/// frames, the final game) — the games' tests.
#[cfg(test)]
pub(crate) fn play<G: Game>(
    seed: u64,
    cap: usize,
    policy: &mut dyn FnMut(&G) -> usize,
) -> (f64, usize, Arcade<G>) {
    let kw = crate::kwargs::Kwargs::new();
    let mut env = Arcade::<G>::from_kwargs(&mut KwReader::new(G::ID, &kw)).unwrap();
    env.reset(Some(seed)).unwrap();
    let (mut ret, mut frames) = (0.0, 0);
    loop {
        let a = policy(env.game());
        let s = env.step(&Action::Discrete(a)).unwrap();
        ret += s.reward;
        frames += 1;
        if s.terminated || frames == cap {
            return (ret, frames, env);
        }
    }
}

/// The ALE screen: rows, columns, channels.
pub const HEIGHT: usize = 210;
pub const WIDTH: usize = 160;

/// An RGB frame being drawn.
#[derive(Clone, Debug)]
pub struct Canvas {
    pub data: Vec<u8>,
}

impl Default for Canvas {
    fn default() -> Self {
        Self {
            data: vec![0; HEIGHT * WIDTH * 3],
        }
    }
}

impl Canvas {
    /// Fills the whole frame with `rgb`.
    pub fn clear(&mut self, rgb: [u8; 3]) {
        self.data[..3].copy_from_slice(&rgb);
        let mut filled = 3;
        while filled < self.data.len() {
            let n = filled.min(self.data.len() - filled);
            self.data.copy_within(..n, filled);
            filled += n;
        }
    }
    /// Fills rows `y..y+h`, columns `x..x+w` (clipped to the screen) with `rgb`.
    pub fn rect(&mut self, x: i64, y: i64, w: i64, h: i64, rgb: [u8; 3]) {
        let (x0, x1) = (x.max(0), (x + w).min(WIDTH as i64));
        let (y0, y1) = (y.max(0), (y + h).min(HEIGHT as i64));
        for row in y0..y1 {
            for col in x0..x1 {
                let i = (row as usize * WIDTH + col as usize) * 3;
                self.data[i..i + 3].copy_from_slice(&rgb);
            }
        }
    }
    /// Draws `value` in a blocky 3 × 5 font scaled by `scale`, its left edge at `x`.
    pub fn number(&mut self, value: u32, x: i64, y: i64, scale: i64, rgb: [u8; 3]) {
        let digits: Vec<u32> = value
            .to_string()
            .bytes()
            .map(|b| (b - b'0') as u32)
            .collect();
        for (k, d) in digits.iter().enumerate() {
            let left = x + k as i64 * 4 * scale;
            for (row, bits) in FONT[*d as usize].iter().enumerate() {
                for col in 0..3 {
                    if bits & (0b100 >> col) != 0 {
                        let (px, py) = (left + col * scale, y + row as i64 * scale);
                        self.rect(px, py, scale, scale, rgb);
                    }
                }
            }
        }
    }
    /// Copies another canvas (a game's static background).
    pub fn copy_from(&mut self, other: &Canvas) {
        self.data.copy_from_slice(&other.data);
    }
    /// The frame as an observation image.
    pub fn image(&self) -> crate::Image {
        crate::Image {
            height: HEIGHT,
            width: WIDTH,
            channels: 3,
            data: self.data.clone(),
        }
    }
}

/// Digits 0–9, five rows of three bits each (left bit first).
const FONT: [[u8; 5]; 10] = [
    [0b111, 0b101, 0b101, 0b101, 0b111],
    [0b010, 0b110, 0b010, 0b010, 0b111],
    [0b111, 0b001, 0b111, 0b100, 0b111],
    [0b111, 0b001, 0b111, 0b001, 0b111],
    [0b101, 0b101, 0b111, 0b001, 0b001],
    [0b111, 0b100, 0b111, 0b001, 0b111],
    [0b111, 0b100, 0b111, 0b101, 0b111],
    [0b111, 0b001, 0b001, 0b001, 0b001],
    [0b111, 0b101, 0b111, 0b101, 0b111],
    [0b111, 0b101, 0b111, 0b001, 0b111],
];

/// The observation space of every game: 210 × 160 × 3 bytes.
pub fn frame_space() -> crate::Space {
    crate::Space::Box(crate::BoxSpace::uniform(
        0.0,
        255.0,
        vec![HEIGHT, WIDTH, 3],
        crate::DType::U8,
    ))
}
