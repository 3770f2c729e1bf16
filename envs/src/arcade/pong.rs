//! `PongNative-v0`: Atari 2600 Pong's mechanics in Rust, one Atari frame per step (docs/games/pong.md).
//!
//! The agent's green paddle (right) plays the computer's orange paddle (left). The ball bounces
//! off the top and bottom walls. Off a paddle, its vertical speed is set by where it hits, so an
//! edge hit returns it steeply. Every return speeds it up, to a cap. The computer's paddle tracks
//! the ball with a speed limit below the ball's steepest vertical speed and only while the ball
//! comes towards it, so steep returns beat it. Reward +1 when the computer misses, −1 when the
//! agent misses; the game ends when a side reaches 21 points. Actions are ALE Pong's minimal set:
//! NOOP, FIRE, RIGHT (up), LEFT (down), RIGHTFIRE, LEFTFIRE; FIRE does nothing, since Atari Pong
//! serves by itself. Screen layout as the ALE's: scores in rows 0–23, walls in rows 24–33 and
//! 194–209, paddles 4 × 16 px in columns 16–19 and 140–143, a 2 × 4 px ball. Deterministic for a
//! seed (the serve angles are drawn from it).
use super::{Canvas, Game};
use crate::core::Info;
use crate::error::{EnvError, Result};
use crate::kwargs::KwReader;
use rand::Rng;
use rand::rngs::StdRng;

const BACKGROUND: [u8; 3] = [144, 72, 17];
const WALL: [u8; 3] = [236, 236, 236];
const BALL: [u8; 3] = [236, 236, 236];
const CPU: [u8; 3] = [213, 130, 74];
const AGENT: [u8; 3] = [92, 186, 92];
/// The court between the walls, rows [TOP, BOTTOM).
const TOP: f64 = 34.0;
const BOTTOM: f64 = 194.0;
const PADDLE_H: f64 = 16.0;
const PADDLE_W: f64 = 4.0;
const CPU_X: f64 = 16.0;
const AGENT_X: f64 = 140.0;
const BALL_W: f64 = 2.0;
const BALL_H: f64 = 4.0;
/// The computer reacts once the ball is left of this column (it reads the play late).
const CPU_REACT_X: f64 = 100.0;
/// Frames between a point and the next serve.
const SERVE_DELAY: u32 = 60;
const WIN: u32 = 21;

/// Pong's settings (keywords of `make_with`).
#[derive(Clone, Debug, PartialEq)]
pub struct PongConfig {
    /// The agent paddle's top speed, px per frame.
    pub paddle_speed: f64,
    /// The computer paddle's top speed, px per frame.
    pub cpu_speed: f64,
    /// The ball's horizontal speed at a serve and its cap, px per frame.
    pub ball_speed: f64,
    pub ball_speed_max: f64,
    /// The steepest vertical speed a paddle edge gives the ball, px per frame.
    pub max_vy: f64,
}

impl PongConfig {
    fn from_kwargs(kw: &mut KwReader) -> Result<Self> {
        let c = Self {
            paddle_speed: kw.f64("paddle_speed", 3.0)?,
            cpu_speed: kw.f64("cpu_speed", 1.9)?,
            ball_speed: kw.f64("ball_speed", 2.0)?,
            ball_speed_max: kw.f64("ball_speed_max", 3.5)?,
            max_vy: kw.f64("max_vy", 3.0)?,
        };
        let all = [
            c.paddle_speed,
            c.cpu_speed,
            c.ball_speed,
            c.ball_speed_max,
            c.max_vy,
        ];
        if all.iter().any(|v| !(v.is_finite() && *v > 0.0)) || c.ball_speed_max < c.ball_speed {
            return Err(EnvError::Invalid(format!(
                "PongNative-v0: speeds must be positive and ball_speed_max ≥ ball_speed, got {c:?}"
            )));
        }
        Ok(c)
    }
}

/// The game state.
#[derive(Clone, Debug, Default)]
struct State {
    ball: [f64; 2],
    vel: [f64; 2],
    agent_y: f64,
    agent_vy: f64,
    cpu_y: f64,
    score: [u32; 2],
    /// Frames until the next serve (the ball is off the court meanwhile).
    serve_in: u32,
    /// The side the next serve goes to: +1 the agent's (right), −1 the computer's.
    serve_to: f64,
}

pub struct Pong {
    cfg: PongConfig,
    state: State,
    /// The court without scores, paddles and ball (the background of every frame).
    court: Canvas,
}

impl Pong {
    /// ALE Pong's minimal action set.
    pub const ACTION_NAMES: [&'static str; 6] =
        ["NOOP", "FIRE", "RIGHT", "LEFT", "RIGHTFIRE", "LEFTFIRE"];

    fn new(kw: &mut KwReader) -> Result<Self> {
        Ok(Self {
            cfg: PongConfig::from_kwargs(kw)?,
            state: State::default(),
            court: {
                let mut c = Canvas::default();
                c.clear(BACKGROUND);
                c.rect(0, 24, 160, 10, WALL);
                c.rect(0, 194, 160, 16, WALL);
                c
            },
        })
    }

    /// Points so far: (computer, agent).
    pub fn score(&self) -> (u32, u32) {
        (self.state.score[0], self.state.score[1])
    }

    /// Puts the ball in the middle, heading for `serve_to` at a random slope.
    fn serve(&mut self, rng: &mut StdRng) {
        let s = &mut self.state;
        s.ball = [79.0, rng.random_range(TOP + 40.0..BOTTOM - 40.0)];
        let slope = rng.random_range(0.25..0.75) * self.cfg.max_vy;
        let down = rng.random_bool(0.5);
        s.vel = [
            s.serve_to * self.cfg.ball_speed,
            if down { slope } else { -slope },
        ];
    }

    /// The agent's paddle: accelerates towards the commanded direction, stops when released.
    fn move_agent(&mut self, action: usize) {
        let dir = match action {
            2 | 4 => -1.0,
            3 | 5 => 1.0,
            _ => 0.0,
        };
        let s = &mut self.state;
        let target = dir * self.cfg.paddle_speed;
        s.agent_vy += (target - s.agent_vy).clamp(-1.0, 1.0);
        s.agent_y = (s.agent_y + s.agent_vy).clamp(TOP, BOTTOM - PADDLE_H);
    }

    /// The computer's paddle: follows the ball's centre at ≤ `cpu_speed` while the ball comes
    /// towards it through its part of the court (x < 100), drifts back to the middle otherwise.
    fn move_cpu(&mut self) {
        let s = &mut self.state;
        let target = if s.serve_in == 0 && s.vel[0] < 0.0 && s.ball[0] < CPU_REACT_X {
            s.ball[1] + BALL_H / 2.0 - PADDLE_H / 2.0
        } else {
            (TOP + BOTTOM - PADDLE_H) / 2.0
        };
        let step = (target - s.cpu_y).clamp(-self.cfg.cpu_speed, self.cfg.cpu_speed);
        s.cpu_y = (s.cpu_y + step).clamp(TOP, BOTTOM - PADDLE_H);
    }

    /// Returns the ball off a paddle whose top is `paddle_y`: the hit's offset from the paddle's
    /// centre sets the slope, every return is 5 % faster up to the cap.
    fn bounce(&mut self, paddle_y: f64, going_right: bool) {
        let s = &mut self.state;
        let offset = (s.ball[1] + BALL_H / 2.0 - (paddle_y + PADDLE_H / 2.0))
            / (PADDLE_H / 2.0 + BALL_H / 2.0);
        let speed = (s.vel[0].abs() * 1.05).min(self.cfg.ball_speed_max);
        s.vel = [
            if going_right { speed } else { -speed },
            offset.clamp(-1.0, 1.0) * self.cfg.max_vy,
        ];
    }

    /// Whether the ball's rows overlap a paddle whose top is `paddle_y`.
    fn overlaps(&self, paddle_y: f64) -> bool {
        let y = self.state.ball[1];
        y + BALL_H > paddle_y && y < paddle_y + PADDLE_H
    }

    /// One frame of ball flight: walls, paddles, goals. Returns the reward.
    fn move_ball(&mut self) -> f64 {
        let [x0, _] = self.state.ball;
        let s = &mut self.state;
        s.ball[0] += s.vel[0];
        s.ball[1] += s.vel[1];
        if s.ball[1] < TOP {
            s.ball[1] = 2.0 * TOP - s.ball[1];
            s.vel[1] = s.vel[1].abs();
        } else if s.ball[1] + BALL_H > BOTTOM {
            s.ball[1] = 2.0 * (BOTTOM - BALL_H) - s.ball[1];
            s.vel[1] = -s.vel[1].abs();
        }
        let (x, vx, agent_y, cpu_y) = (s.ball[0], s.vel[0], s.agent_y, s.cpu_y);
        if vx > 0.0 && x0 + BALL_W <= AGENT_X && x + BALL_W > AGENT_X && self.overlaps(agent_y) {
            self.state.ball[0] = AGENT_X - BALL_W;
            self.bounce(agent_y, false);
        } else if vx < 0.0 && x0 >= CPU_X + PADDLE_W && x < CPU_X + PADDLE_W && self.overlaps(cpu_y)
        {
            self.state.ball[0] = CPU_X + PADDLE_W;
            self.bounce(cpu_y, true);
        }
        let s = &mut self.state;
        let (scorer, reward) = if s.ball[0] + BALL_W < 0.0 {
            (1, 1.0)
        } else if s.ball[0] > super::WIDTH as f64 {
            (0, -1.0)
        } else {
            return 0.0;
        };
        s.score[scorer] += 1;
        s.serve_in = SERVE_DELAY;
        // The side that lost the point receives the next serve.
        s.serve_to = if scorer == 1 { -1.0 } else { 1.0 };
        reward
    }
}

impl Game for Pong {
    const ID: &'static str = "PongNative-v0";
    const ACTIONS: usize = 6;

    fn from_kwargs(kw: &mut KwReader) -> Result<Self> {
        Pong::new(kw)
    }
    fn restart(&mut self, _rng: &mut StdRng) {
        let mid = (TOP + BOTTOM - PADDLE_H) / 2.0;
        self.state = State {
            agent_y: mid,
            cpu_y: mid,
            serve_in: SERVE_DELAY,
            serve_to: 1.0,
            ..State::default()
        };
    }
    fn frame(&mut self, a: usize, rng: &mut StdRng) -> (f64, bool) {
        self.move_agent(a);
        self.move_cpu();
        let reward = if self.state.serve_in > 0 {
            self.state.serve_in -= 1;
            if self.state.serve_in == 0 {
                self.serve(rng);
            }
            0.0
        } else {
            self.move_ball()
        };
        (reward, self.state.score.iter().any(|&p| p >= WIN))
    }
    fn draw(&self, c: &mut Canvas) {
        let s = &self.state;
        c.copy_from(&self.court);
        c.number(s.score[0], 32, 1, 4, CPU);
        c.number(s.score[1], 112, 1, 4, AGENT);
        let r = |v: f64| v.round() as i64;
        c.rect(r(CPU_X), r(s.cpu_y), 4, 16, CPU);
        c.rect(r(AGENT_X), r(s.agent_y), 4, 16, AGENT);
        if s.serve_in == 0 {
            c.rect(r(s.ball[0]), r(s.ball[1]), 2, 4, BALL);
        }
    }
    fn info(&self) -> Info {
        let mut info = Info::default();
        info.insert("score_cpu", self.state.score[0] as f64);
        info.insert("score_agent", self.state.score[1] as f64);
        info
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{Action, Env};
    use crate::kwargs::Kwargs;

    fn play(
        seed: u64,
        cap: usize,
        policy: &mut dyn FnMut(&Pong) -> usize,
    ) -> (f64, usize, (u32, u32)) {
        let (r, f, env) = super::super::play::<Pong>(seed, cap, policy);
        (r, f, env.game().score())
    }

    /// A paddle that does nothing loses 0–21; one that follows the ball's centre wins the game
    /// (21 to at most 3) — a simple reactive policy beats the computer; a seed repeats its game.
    #[test]
    fn idle_loses_tracking_scores_and_a_seed_repeats() {
        let (r, _, score) = play(0, usize::MAX, &mut |_| 0);
        assert_eq!((r, score.0), (-21.0, 21));
        let mut track = |e: &Pong| {
            let centre = e.state.agent_y + PADDLE_H / 2.0;
            let ball = e.state.ball[1] + BALL_H / 2.0;
            // Aim a little off-centre so the returns come back steep.
            if ball < centre - 4.0 {
                2
            } else if ball > centre + 4.0 {
                3
            } else {
                0
            }
        };
        let (r1, f1, s1) = play(3, usize::MAX, &mut track);
        let (r2, f2, s2) = play(3, usize::MAX, &mut track);
        assert_eq!((r1, f1, s1), (r2, f2, s2), "same seed, same game");
        assert!(
            s1.1 == 21 && s1.0 <= 3,
            "a tracking paddle wins the game against the computer: {s1:?}"
        );
        assert_eq!(r1, s1.1 as f64 - s1.0 as f64);
    }

    /// Where the ball will cross the agent's column (walls reflect it), or the court's middle
    /// while it flies away or waits for a serve.
    fn intercept(s: &State) -> f64 {
        if s.serve_in > 0 || s.vel[0] <= 0.0 {
            return (TOP + BOTTOM) / 2.0;
        }
        let t = (AGENT_X - BALL_W - s.ball[0]) / s.vel[0];
        let span = BOTTOM - BALL_H - TOP;
        let y = (s.ball[1] + s.vel[1] * t - TOP).rem_euclid(2.0 * span);
        TOP + if y > span { 2.0 * span - y } else { y } + BALL_H / 2.0
    }

    /// At the agent's decision rate (one action held for 4 frames, the ALE frame skip) the game
    /// can be won 21–0: a paddle that moves to where the ball will cross its column wins every
    /// point; one that follows the ball's current height wins too, but by less. This is the
    /// ceiling the DQN π_0 is measured against (docs/games/README.md).
    #[test]
    fn at_frame_skip_4_predicting_wins_every_point_and_tracking_wins_by_less() {
        let skip4 = |aim: fn(&State) -> f64| {
            let (mut k, mut held) = (0usize, 0usize);
            move |e: &Pong| {
                if k % 4 == 0 {
                    let centre = e.state.agent_y + PADDLE_H / 2.0;
                    let y = aim(&e.state);
                    held = if y < centre - 4.0 {
                        2
                    } else if y > centre + 4.0 {
                        3
                    } else {
                        0
                    };
                }
                k += 1;
                held
            }
        };
        let ball = |s: &State| s.ball[1] + BALL_H / 2.0;
        for seed in 0..3 {
            let (r, _, score) = play(seed, usize::MAX, &mut skip4(intercept));
            assert_eq!((r, score), (21.0, (0, 21)), "seed {seed}");
        }
        let tracking: f64 = (0..3)
            .map(|seed| play(seed, usize::MAX, &mut skip4(ball)).0)
            .sum();
        assert!(
            (0.0..63.0).contains(&tracking),
            "tracking wins, by less than predicting: {tracking} over 3 games"
        );
    }

    #[test]
    fn frames_have_the_ale_layout() {
        let kw = Kwargs::new();
        let mut env =
            super::super::Arcade::<Pong>::from_kwargs(&mut KwReader::new(Pong::ID, &kw)).unwrap();
        let (obs, _) = env.reset(Some(1)).unwrap();
        let img = obs.as_image().unwrap();
        assert_eq!((img.height, img.width, img.channels), (210, 160, 3));
        let px = |r: usize, c: usize| &img.data[(r * 160 + c) * 3..(r * 160 + c) * 3 + 3];
        assert_eq!(px(28, 80), WALL);
        assert_eq!(px(100, 80), BACKGROUND);
        assert_eq!(px(110, 141), AGENT);
        assert_eq!(px(110, 17), CPU);
        assert!(env.step(&Action::Discrete(6)).is_err());
        assert!(env.step(&Action::Continuous(vec![0.0])).is_err());
    }
}
