//! `FrameStackObservation` (`gymnasium.wrappers.FrameStackObservation`) for image observations:
//! the last `k` frames side by side along the channel axis, (h, w, c) → (h, w, k·c), oldest
//! first; after a reset the stack is filled with the reset frame (Gymnasium's `padding_type =
//! "reset"`).
use super::forward_env;
use crate::core::{Action, Env, Image, Info, Obs, Step};
use crate::error::{EnvError, Result};
use crate::spaces::{BoxSpace, DType, Space};
use std::collections::VecDeque;

pub struct FrameStackObservation<E> {
    env: E,
    k: usize,
    frames: VecDeque<Image>,
    space: Space,
}

impl<E: Env> FrameStackObservation<E> {
    pub fn new(env: E, k: usize) -> Result<Self> {
        let shape = match env.observation_space() {
            Space::Box(b) if b.shape.len() == 3 && b.dtype == DType::U8 => b.shape.clone(),
            _ => {
                return Err(EnvError::Invalid(
                    "FrameStackObservation stacks u8 image observations (h, w, c)".into(),
                ));
            }
        };
        if k == 0 {
            return Err(EnvError::Invalid(
                "FrameStackObservation: k must be ≥ 1".into(),
            ));
        }
        let space = Space::Box(BoxSpace::uniform(
            0.0,
            255.0,
            vec![shape[0], shape[1], shape[2] * k],
            DType::U8,
        ));
        Ok(Self {
            env,
            k,
            frames: VecDeque::new(),
            space,
        })
    }

    fn push(&mut self, obs: Obs) -> Result<Obs> {
        let Obs::Image(img) = obs else {
            return Err(EnvError::Invalid(
                "FrameStackObservation: not an image".into(),
            ));
        };
        if self.frames.is_empty() {
            self.frames
                .extend(std::iter::repeat_n(img.clone(), self.k - 1));
        } else if self.frames.len() == self.k {
            self.frames.pop_front();
        }
        self.frames.push_back(img);
        let f = &self.frames[0];
        let (c, n) = (f.channels, f.height * f.width);
        let mut data = Vec::with_capacity(n * c * self.k);
        for p in 0..n {
            for fr in &self.frames {
                data.extend_from_slice(&fr.data[p * c..(p + 1) * c]);
            }
        }
        Ok(Obs::Image(Image {
            height: f.height,
            width: f.width,
            channels: c * self.k,
            data,
        }))
    }
}

impl<E: Env> Env for FrameStackObservation<E> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        let (obs, info) = self.env.reset(seed)?;
        self.frames.clear();
        Ok((self.push(obs)?, info))
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        let s = self.env.step(action)?;
        let obs = self.push(s.obs)?;
        Ok(Step { obs, ..s })
    }
    fn observation_space(&self) -> &Space {
        &self.space
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    forward_env!();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wrappers::{AtariConfig, AtariPreprocessing, ClipReward, StickyAction};

    /// The ALE stack for Pong: sticky actions, preprocessing, 4 stacked frames, clipped rewards.
    #[test]
    fn the_ale_stack_on_pong_stacks_four_frames_oldest_first() {
        let env = StickyAction::new(crate::make("pong").unwrap(), 0.25).unwrap();
        let env = AtariPreprocessing::new(env, AtariConfig::default()).unwrap();
        let env = ClipReward::new(env, -1.0, 1.0).unwrap();
        let mut env = FrameStackObservation::new(env, 4).unwrap();
        assert_eq!(
            env.observation_space().as_box().unwrap().shape,
            vec![84, 84, 4]
        );
        let (o0, _) = env.reset(Some(2)).unwrap();
        let i0 = o0.as_image().unwrap();
        // After a reset all four slots hold the reset frame.
        assert!(i0.data.chunks(4).all(|p| p.iter().all(|&v| v == p[0])));
        let mut last = i0.clone();
        for _ in 0..30 {
            let s = env.step(&Action::Discrete(2)).unwrap();
            let now = s.obs.as_image().unwrap().clone();
            // Slot j of this stack is slot j + 1 of the previous one.
            for (p, q) in now.data.chunks(4).zip(last.data.chunks(4)) {
                assert_eq!(&p[..3], &q[1..]);
            }
            assert!(s.reward.abs() <= 1.0);
            last = now;
        }
        assert!(StickyAction::new(crate::make("pong").unwrap(), 1.0).is_err());
        // RADIAL-DQN's restricted set: the first 4 of Pong's 6 actions.
        let mut four =
            crate::wrappers::RestrictActions::new(crate::make("pong").unwrap(), 4).unwrap();
        assert_eq!(four.action_space().flat_dim(), 1);
        four.reset(Some(0)).unwrap();
        assert!(four.step(&Action::Discrete(3)).is_ok());
        assert!(four.step(&Action::Discrete(4)).is_err());
        assert!(crate::wrappers::RestrictActions::new(crate::make("pong").unwrap(), 7).is_err());
        // A subset renumbers: Pong's NOOP, RIGHT, LEFT as 0, 1, 2 play as the game's 0, 2, 3.
        let subset = |keep: &[usize]| {
            crate::wrappers::RestrictActions::subset(crate::make("pong").unwrap(), keep)
        };
        let (mut three, mut six) = (subset(&[0, 2, 3]).unwrap(), crate::make("pong").unwrap());
        assert_eq!(
            three.action_space(),
            &Space::Discrete(crate::spaces::Discrete { n: 3 })
        );
        three.reset(Some(4)).unwrap();
        six.reset(Some(4)).unwrap();
        for k in 0..300 {
            let (a, b) = [(0, 0), (1, 2), (2, 3)][k / 7 % 3];
            let (x, y) = (
                three.step(&Action::Discrete(a)),
                six.step(&Action::Discrete(b)),
            );
            assert_eq!(x.unwrap().obs, y.unwrap().obs, "step {k}");
        }
        assert!(three.step(&Action::Discrete(3)).is_err());
        for bad in [&[][..], &[0, 0], &[1, 6]] {
            assert!(subset(bad).is_err(), "{bad:?}");
        }
        assert!(FrameStackObservation::new(crate::make("hopper").unwrap(), 4).is_err());
    }
}
