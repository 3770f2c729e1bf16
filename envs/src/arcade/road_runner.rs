//! `RoadRunnerNative-v0`: Atari 2600 Road Runner's mechanics in Rust, one Atari frame per step
//! (docs/games/roadrunner.md).
//!
//! The Road Runner runs left along a desert road, away from the Coyote, who chases it a little
//! slower than it can run. Piles of birdseed lie on the road: +100 each. Trucks drive along the
//! road from the left; a truck or the Coyote reaching the Road Runner costs a life, and a truck
//! that hits the Coyote sends him back off the right edge (+1,000). Running left past column 60
//! scrolls the road: seeds and trucks move right, so progress means running left. Three lives;
//! the game ends when they are gone. Actions are the ALE's 18 (NOOP, FIRE, the eight directions and
//! each with FIRE); FIRE does nothing here. Seeds and trucks appear from the reset's seed.
use super::{Canvas, Game, WIDTH};
use crate::core::Info;
use crate::error::{EnvError, Result};
use crate::kwargs::KwReader;
use rand::Rng;
use rand::rngs::StdRng;

const SKY: [u8; 3] = [84, 92, 214];
const DESERT: [u8; 3] = [210, 164, 74];
const ROAD: [u8; 3] = [110, 110, 110];
const RUNNER: [u8; 3] = [101, 111, 228];
const COYOTE: [u8; 3] = [162, 98, 33];
const TRUCK: [u8; 3] = [200, 72, 72];
const SEED: [u8; 3] = [236, 236, 236];
const TEXT: [u8; 3] = [252, 252, 84];
/// The road's rows [ROAD_TOP, ROAD_BOTTOM).
const ROAD_TOP: f64 = 110.0;
const ROAD_BOTTOM: f64 = 180.0;
const BIRD: [f64; 2] = [8.0, 12.0];
const TRUCK_SIZE: [f64; 2] = [24.0, 12.0];
const SEED_SIZE: [f64; 2] = [4.0, 2.0];
/// Left of this column the road scrolls instead of the Road Runner moving.
const SCROLL_X: f64 = 60.0;
const RUNNER_SPEED: f64 = 1.6;
const TRUCK_SPEED: f64 = 2.5;
const LIVES: u32 = 3;
/// Frames after a lost life before play resumes.
const RESPAWN: u32 = 60;

/// The ALE's 18 actions as (dx, dy) directions.
const MOVES: [(f64, f64); 18] = [
    (0.0, 0.0),   // NOOP
    (0.0, 0.0),   // FIRE
    (0.0, -1.0),  // UP
    (1.0, 0.0),   // RIGHT
    (-1.0, 0.0),  // LEFT
    (0.0, 1.0),   // DOWN
    (1.0, -1.0),  // UPRIGHT
    (-1.0, -1.0), // UPLEFT
    (1.0, 1.0),   // DOWNRIGHT
    (-1.0, 1.0),  // DOWNLEFT
    (0.0, -1.0),  // UPFIRE
    (1.0, 0.0),   // RIGHTFIRE
    (-1.0, 0.0),  // LEFTFIRE
    (0.0, 1.0),   // DOWNFIRE
    (1.0, -1.0),  // UPRIGHTFIRE
    (-1.0, -1.0), // UPLEFTFIRE
    (1.0, 1.0),   // DOWNRIGHTFIRE
    (-1.0, 1.0),  // DOWNLEFTFIRE
];

fn overlap(a: [f64; 2], sa: [f64; 2], b: [f64; 2], sb: [f64; 2]) -> bool {
    a[0] < b[0] + sb[0] && b[0] < a[0] + sa[0] && a[1] < b[1] + sb[1] && b[1] < a[1] + sa[1]
}

pub struct RoadRunner {
    coyote_speed: f64,
    runner: [f64; 2],
    coyote: [f64; 2],
    seeds: Vec<[f64; 2]>,
    trucks: Vec<[f64; 2]>,
    lives: u32,
    score: u32,
    respawn_in: u32,
    /// Sky, desert and road: the background of every frame.
    backdrop: Canvas,
}

impl RoadRunner {
    fn new(kw: &mut KwReader) -> Result<Self> {
        let coyote_speed = kw.f64("coyote_speed", 1.25)?;
        if !(coyote_speed.is_finite() && coyote_speed > 0.0) {
            return Err(EnvError::Invalid(format!(
                "RoadRunnerNative-v0: coyote_speed must be positive, got {coyote_speed}"
            )));
        }
        Ok(Self {
            coyote_speed,
            runner: [0.0; 2],
            coyote: [0.0; 2],
            seeds: Vec::new(),
            trucks: Vec::new(),
            lives: LIVES,
            score: 0,
            respawn_in: 0,
            backdrop: {
                let mut c = Canvas::default();
                c.clear(SKY);
                c.rect(0, 60, 160, 50, DESERT);
                c.rect(
                    0,
                    ROAD_TOP as i64,
                    160,
                    (ROAD_BOTTOM - ROAD_TOP) as i64,
                    ROAD,
                );
                c.rect(0, ROAD_BOTTOM as i64, 160, 30, DESERT);
                c
            },
        })
    }

    /// Points so far and lives left.
    pub fn score(&self) -> (u32, u32) {
        (self.score, self.lives)
    }

    /// Road Runner in the middle, Coyote behind it, the road cleared.
    fn place(&mut self) {
        self.runner = [90.0, 140.0];
        self.coyote = [150.0, 140.0];
        self.trucks.clear();
    }

    fn road_y(rng: &mut StdRng, h: f64) -> f64 {
        rng.random_range(ROAD_TOP..ROAD_BOTTOM - h)
    }

    /// Moves the Road Runner (or scrolls the road by its leftward speed); returns the scroll.
    fn run(&mut self, action: usize) -> f64 {
        let (dx, dy) = MOVES[action];
        let r = &mut self.runner;
        r[1] = (r[1] + dy * RUNNER_SPEED).clamp(ROAD_TOP, ROAD_BOTTOM - BIRD[1]);
        let x = r[0] + dx * RUNNER_SPEED;
        if x < SCROLL_X {
            r[0] = SCROLL_X;
            SCROLL_X - x
        } else {
            r[0] = x.min(WIDTH as f64 - BIRD[0]);
            0.0
        }
    }

    /// Seeds and trucks move with the scroll; new ones come in from the left.
    fn scroll(&mut self, by: f64, rng: &mut StdRng) {
        for s in &mut self.seeds {
            s[0] += by;
        }
        for t in &mut self.trucks {
            t[0] += by + TRUCK_SPEED;
        }
        self.coyote[0] += by;
        self.seeds.retain(|s| s[0] < WIDTH as f64);
        self.trucks.retain(|t| t[0] < WIDTH as f64);
        if self.seeds.len() < 3 && rng.random_bool(0.02) {
            let y = Self::road_y(rng, SEED_SIZE[1]);
            self.seeds.push([-SEED_SIZE[0], y]);
        }
        if self.trucks.is_empty() && rng.random_bool(0.004) {
            let y = Self::road_y(rng, TRUCK_SIZE[1]);
            self.trucks.push([-TRUCK_SIZE[0], y]);
        }
    }

    /// The Coyote chases the Road Runner at `coyote_speed` per axis.
    fn chase(&mut self) {
        for k in 0..2 {
            let d = self.runner[k] - self.coyote[k];
            self.coyote[k] += d.clamp(-self.coyote_speed, self.coyote_speed);
        }
    }

    /// Seeds eaten, trucks and the Coyote; returns the reward and whether a life was lost.
    fn collide(&mut self) -> (f64, bool) {
        let mut reward = 0.0;
        let r = self.runner;
        let before = self.seeds.len();
        self.seeds.retain(|s| !overlap(r, BIRD, *s, SEED_SIZE));
        reward += 100.0 * (before - self.seeds.len()) as f64;
        if self
            .trucks
            .iter()
            .any(|t| overlap(self.coyote, BIRD, *t, TRUCK_SIZE))
        {
            reward += 1000.0;
            self.coyote = [WIDTH as f64 + 20.0, self.coyote[1]];
        }
        let hit = self.trucks.iter().any(|t| overlap(r, BIRD, *t, TRUCK_SIZE))
            || overlap(r, BIRD, self.coyote, BIRD);
        (reward, hit)
    }
}

impl Game for RoadRunner {
    const ID: &'static str = "RoadRunnerNative-v0";
    const ACTIONS: usize = 18;

    fn from_kwargs(kw: &mut KwReader) -> Result<Self> {
        RoadRunner::new(kw)
    }
    fn restart(&mut self, _rng: &mut StdRng) {
        (self.lives, self.score, self.respawn_in) = (LIVES, 0, 0);
        self.seeds.clear();
        self.place();
    }
    fn frame(&mut self, a: usize, rng: &mut StdRng) -> (f64, bool) {
        if self.respawn_in > 0 {
            self.respawn_in -= 1;
            return (0.0, false);
        }
        let by = self.run(a);
        self.scroll(by, rng);
        self.chase();
        let (reward, hit) = self.collide();
        self.score += reward as u32;
        if hit {
            self.lives -= 1;
            self.respawn_in = RESPAWN;
            self.place();
        }
        (reward, self.lives == 0)
    }
    fn draw(&self, c: &mut Canvas) {
        c.copy_from(&self.backdrop);
        c.number(self.score, 50, 8, 3, TEXT);
        for k in 0..self.lives as i64 {
            c.rect(8 + 8 * k, 190, 4, 8, RUNNER);
        }
        let r = |v: f64| v.round() as i64;
        let mut draw =
            |p: [f64; 2], s: [f64; 2], rgb| c.rect(r(p[0]), r(p[1]), s[0] as i64, s[1] as i64, rgb);
        for s in &self.seeds {
            draw(*s, SEED_SIZE, SEED);
        }
        for t in &self.trucks {
            draw(*t, TRUCK_SIZE, TRUCK);
        }
        draw(self.coyote, BIRD, COYOTE);
        if self.respawn_in == 0 || self.respawn_in % 8 < 4 {
            draw(self.runner, BIRD, RUNNER);
        }
    }
    fn info(&self) -> Info {
        let mut info = Info::default();
        info.insert("lives", self.lives as f64);
        info.insert("score", self.score as f64);
        info
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn game(seed: u64, policy: &mut dyn FnMut(&RoadRunner) -> usize) -> (f64, usize) {
        let (ret, frames, _) = super::super::play::<RoadRunner>(seed, 30_000, policy);
        (ret, frames)
    }

    /// Standing still, the Coyote takes the three lives quickly for no points; running left and
    /// steering onto the seeds scores and lives longer; a seed repeats its game.
    #[test]
    fn idle_is_caught_running_for_seeds_scores() {
        let (idle, idle_frames) = game(0, &mut |_| 0);
        assert_eq!(idle, 0.0);
        assert!(idle_frames < 1000, "{idle_frames}");
        let mut runner = |e: &RoadRunner| {
            let target = e.seeds.iter().map(|s| s[1]).next().unwrap_or(140.0);
            let avoid = e.trucks.iter().any(|t| (t[1] - e.runner[1]).abs() < 14.0);
            match (avoid, target < e.runner[1]) {
                (true, _) if e.runner[1] > 140.0 => 7,
                (true, _) => 9,
                (false, true) => 7,
                (false, false) => 9,
            }
        };
        let (r1, f1) = game(1, &mut runner);
        assert_eq!(game(1, &mut runner), (r1, f1), "same seed, same game");
        assert!(r1 >= 1000.0 && f1 > idle_frames, "{r1} in {f1} frames");
    }
}
