//! `FreewayNative-v0`: Atari 2600 Freeway's mechanics in Rust, one Atari frame per step
//! (docs/games/freeway.md).
//!
//! A chicken crosses ten lanes of traffic from the bottom pavement to the top one: +1 per
//! crossing, after which it starts again at the bottom. Cars drive right in the five lower lanes
//! and left in the five upper ones, each lane at its own speed (slowest near the pavements,
//! fastest in the middle). A car that hits the chicken pushes it back a lane and stuns it for a
//! moment. The game lasts 2 min 16 s of Atari time (8,160 frames) and then ends (`terminated`).
//! Actions are ALE Freeway's minimal set: NOOP, UP, DOWN. The cars' starting positions are drawn
//! from the reset's seed.
use super::{Canvas, Game, WIDTH};
use crate::core::Info;
use crate::error::{EnvError, Result};
use crate::kwargs::KwReader;
use rand::Rng;
use rand::rngs::StdRng;

const ROAD: [u8; 3] = [142, 142, 142];
const PAVEMENT: [u8; 3] = [170, 170, 170];
const LINE: [u8; 3] = [214, 214, 214];
const MEDIAN: [u8; 3] = [252, 252, 84];
const CHICKEN: [u8; 3] = [252, 252, 84];
const SCORE: [u8; 3] = [228, 111, 111];
const CAR_COLOURS: [[u8; 3]; 10] = [
    [210, 164, 74],
    [135, 183, 84],
    [24, 26, 167],
    [228, 111, 111],
    [84, 92, 214],
    [104, 25, 154],
    [162, 98, 33],
    [50, 132, 50],
    [180, 50, 180],
    [200, 72, 72],
];
/// Lane i (0 = top) spans rows [LANES_TOP + 16 i, LANES_TOP + 16 (i + 1)).
const LANES_TOP: f64 = 23.0;
const LANE_H: f64 = 16.0;
const LANES: usize = 10;
const CHICKEN_X: f64 = 44.0;
const CHICKEN_W: f64 = 6.0;
const CHICKEN_H: f64 = 8.0;
/// The chicken's start (top row) on the bottom pavement, and the row it must reach.
const START_Y: f64 = LANES_TOP + LANE_H * LANES as f64 + 2.0;
const GOAL_Y: f64 = LANES_TOP - CHICKEN_H;
const CAR_W: f64 = 12.0;
const CAR_H: f64 = 8.0;
/// Speed of the lanes from the pavement inwards, px per frame (× `speed_scale`).
const SPEEDS: [f64; 5] = [0.6, 0.9, 1.2, 1.6, 2.2];
/// 2 min 16 s at 60 frames per second.
const GAME_FRAMES: u32 = 8160;
/// Frames a hit chicken cannot move.
const STUN: u32 = 36;

pub struct Freeway {
    speed_scale: f64,
    chicken_speed: f64,
    chicken_y: f64,
    stunned: u32,
    cars: [f64; LANES],
    score: u32,
    frame: u32,
    road: Canvas,
}

impl Freeway {
    /// ALE Freeway's minimal action set.
    pub const ACTION_NAMES: [&'static str; 3] = ["NOOP", "UP", "DOWN"];

    fn new(kw: &mut KwReader) -> Result<Self> {
        let speed_scale = kw.f64("speed_scale", 1.0)?;
        let chicken_speed = kw.f64("chicken_speed", 1.0)?;
        if !(speed_scale.is_finite()
            && speed_scale > 0.0
            && chicken_speed.is_finite()
            && chicken_speed > 0.0)
        {
            return Err(EnvError::Invalid(format!(
                "FreewayNative-v0: speed_scale and chicken_speed must be positive, got {speed_scale}, {chicken_speed}"
            )));
        }
        Ok(Self {
            speed_scale,
            chicken_speed,
            chicken_y: START_Y,
            stunned: 0,
            cars: [0.0; LANES],
            score: 0,
            frame: 0,
            road: road(),
        })
    }

    /// Crossings so far.
    pub fn score(&self) -> u32 {
        self.score
    }

    /// Lane `i`'s signed speed: leftwards in the upper five lanes, rightwards in the lower five.
    fn lane_speed(&self, i: usize) -> f64 {
        let inward = if i < 5 { i } else { LANES - 1 - i };
        let v = SPEEDS[inward] * self.speed_scale;
        if i < 5 { -v } else { v }
    }

    fn car_y(i: usize) -> f64 {
        LANES_TOP + LANE_H * i as f64 + (LANE_H - CAR_H) / 2.0
    }

    /// Whether a car overlaps the chicken.
    fn hit(&self) -> bool {
        (0..LANES).any(|i| {
            let (x, y) = (self.cars[i], Self::car_y(i));
            let dx = x < CHICKEN_X + CHICKEN_W && x + CAR_W > CHICKEN_X;
            dx && y < self.chicken_y + CHICKEN_H && y + CAR_H > self.chicken_y
        })
    }
}

/// Pavements, lanes, lane lines and the yellow median.
fn road() -> Canvas {
    let mut c = Canvas::default();
    c.clear([0, 0, 0]);
    let top = LANES_TOP as i64;
    c.rect(0, top - 10, 160, 10, PAVEMENT);
    c.rect(0, top, 160, (LANE_H as i64) * LANES as i64, ROAD);
    c.rect(0, top + 16 * LANES as i64, 160, 14, PAVEMENT);
    for i in 1..LANES as i64 {
        let y = top + 16 * i;
        if i == 5 {
            c.rect(0, y - 1, 160, 2, MEDIAN);
        } else {
            for x in (0..160).step_by(8) {
                c.rect(x, y, 4, 1, LINE);
            }
        }
    }
    c
}

impl Game for Freeway {
    const ID: &'static str = "FreewayNative-v0";
    const ACTIONS: usize = 3;

    fn from_kwargs(kw: &mut KwReader) -> Result<Self> {
        Freeway::new(kw)
    }
    fn restart(&mut self, rng: &mut StdRng) {
        for x in &mut self.cars {
            *x = rng.random_range(0.0..WIDTH as f64);
        }
        (self.chicken_y, self.stunned, self.score, self.frame) = (START_Y, 0, 0, 0);
    }
    fn frame(&mut self, a: usize, _rng: &mut StdRng) -> (f64, bool) {
        for i in 0..LANES {
            self.cars[i] = (self.cars[i] + self.lane_speed(i)).rem_euclid(WIDTH as f64);
        }
        if self.stunned > 0 {
            self.stunned -= 1;
        } else {
            let dy = match a {
                1 => -self.chicken_speed,
                2 => self.chicken_speed,
                _ => 0.0,
            };
            self.chicken_y = (self.chicken_y + dy).min(START_Y);
        }
        if self.stunned == 0 && self.hit() {
            self.chicken_y = (self.chicken_y + LANE_H).min(START_Y);
            self.stunned = STUN;
        }
        let mut reward = 0.0;
        if self.chicken_y <= GOAL_Y {
            self.score += 1;
            reward = 1.0;
            self.chicken_y = START_Y;
        }
        self.frame += 1;
        (reward, self.frame >= GAME_FRAMES)
    }
    fn draw(&self, c: &mut Canvas) {
        c.copy_from(&self.road);
        c.number(self.score, 40, 2, 3, SCORE);
        let r = |v: f64| v.round() as i64;
        for (i, x) in self.cars.iter().enumerate() {
            let y = r(Self::car_y(i));
            c.rect(r(*x), y, CAR_W as i64, CAR_H as i64, CAR_COLOURS[i]);
            // Wrap-around: the part beyond the right edge shows on the left.
            c.rect(
                r(*x) - WIDTH as i64,
                y,
                CAR_W as i64,
                CAR_H as i64,
                CAR_COLOURS[i],
            );
        }
        c.rect(r(CHICKEN_X), r(self.chicken_y), 6, 8, CHICKEN);
    }
    fn info(&self) -> Info {
        let mut info = Info::default();
        info.insert("score", self.score as f64);
        info.insert("frames_left", (GAME_FRAMES - self.frame) as f64);
        info
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn game(seed: u64, policy: &mut dyn FnMut(&Freeway) -> usize) -> (f64, u32) {
        let (ret, frames, env) = super::super::play::<Freeway>(seed, usize::MAX, policy);
        assert_eq!(env.game().score() as f64, ret);
        (ret, frames as u32)
    }

    /// Idle and always-down score 0; always-up crosses but loses time to hits (fewer crossings
    /// than a clear road allows). A game is 8,160 frames and a seed repeats it.
    #[test]
    fn idle_scores_nothing_up_scores_and_timing_scores_more() {
        assert_eq!(game(0, &mut |_| 0), (0.0, GAME_FRAMES));
        let (up, _) = game(0, &mut |_| 1);
        assert_eq!(game(0, &mut |_| 1).0, up, "same seed, same game");
        let (down, _) = game(0, &mut |_| 2);
        assert_eq!(down, 0.0);
        // Crossing takes ≈ 180 frames, so 45 is the most 8,160 frames allow; hits cost time.
        assert!((15.0..35.0).contains(&up), "always up: {up}");
    }
}
