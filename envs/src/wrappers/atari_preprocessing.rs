//! `AtariPreprocessing` (`gymnasium.wrappers.AtariPreprocessing`, Machado et al. 2018's
//! conventions) for the arcade games ([`crate::arcade`]), which step one frame at a time:
//!
//! - reset: the env's reset, then 1..=`noop_max` NOOPs (action 0; drawn from the reset's seed),
//!   resetting again should a NOOP end the episode;
//! - step: the action repeated `frame_skip` times, rewards summed, stopping early at the episode's
//!   end; the observation is the pixel-wise max of the last two frames (Gymnasium's buffers: the
//!   frame after step `frame_skip − 1` and after step `frame_skip`; a frame that ends the episode
//!   is not captured, as in Gymnasium);
//! - grey-scale (ITU-R 601 luma, (299 R + 587 G + 114 B) / 1000 rounded — the ALE reads grey from
//!   its palette instead) and a resize to `screen_size`² by area averaging (cv2's `INTER_AREA`
//!   formula: every output pixel the coverage-weighted mean of the input pixels under it), or to
//!   `screen_size` rows × `screen_width` columns when that is set (Gymnasium's
//!   `screen_size=(width, height)`);
//! - `terminal_on_life_loss`: the episode ends when the info's `lives` drops;
//! - `crop` (not a Gymnasium option; None by default): a rectangle of the frame kept before the
//!   resize, as the Pong pipelines of Lapan's *Deep Reinforcement Learning Hands-On* (rows 18–102 of
//!   an 84 × 110 frame: the court without the scores) and RADIAL-DQN's public code (168 × 168) do.
use crate::core::{Action, Env, Image, Info, Obs, Step};
use crate::error::{EnvError, Result};
use crate::spaces::{BoxSpace, DType, Space};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// The wrapper's settings (Gymnasium's defaults).
#[derive(Clone, Debug, PartialEq)]
pub struct AtariConfig {
    pub noop_max: usize,
    pub frame_skip: usize,
    pub screen_size: usize,
    /// The frame's width when it is not square (None: `screen_size`).
    pub screen_width: Option<usize>,
    pub grayscale: bool,
    pub terminal_on_life_loss: bool,
    /// The part of the frame kept before the resize (None: the whole frame).
    pub crop: Option<Crop>,
}

/// A rectangle of a frame: rows `top..top + height`, columns `left..left + width`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Crop {
    pub top: usize,
    pub left: usize,
    pub height: usize,
    pub width: usize,
}

impl Crop {
    /// `img`'s pixels inside the rectangle (which [`AtariPreprocessing::new`] checked fits).
    pub fn apply(&self, img: &Image) -> Image {
        let c = img.channels;
        let mut data = Vec::with_capacity(self.height * self.width * c);
        for r in self.top..self.top + self.height {
            let start = (r * img.width + self.left) * c;
            data.extend_from_slice(&img.data[start..start + self.width * c]);
        }
        Image {
            height: self.height,
            width: self.width,
            channels: c,
            data,
        }
    }
}

impl Default for AtariConfig {
    fn default() -> Self {
        Self {
            noop_max: 30,
            frame_skip: 4,
            screen_size: 84,
            screen_width: None,
            grayscale: true,
            terminal_on_life_loss: false,
            crop: None,
        }
    }
}

pub struct AtariPreprocessing<E> {
    env: E,
    cfg: AtariConfig,
    space: Space,
    rng: StdRng,
    /// The last two captured frames (after grey-scale, before the resize).
    buffers: [Option<Image>; 2],
    lives: Option<f64>,
    /// The resize from the env's frame to the screen, planned once.
    resize: AreaResize,
}

impl<E: Env> AtariPreprocessing<E> {
    /// Wraps an env of RGB (or grey) frames; refuses other observations and zero settings.
    pub fn new(env: E, cfg: AtariConfig) -> Result<Self> {
        let Space::Box(b) = env.observation_space() else {
            return Err(EnvError::Invalid(
                "AtariPreprocessing needs image observations".into(),
            ));
        };
        if b.dtype != DType::U8 || b.shape.len() != 3 {
            return Err(EnvError::Invalid(format!(
                "AtariPreprocessing needs image observations (u8 frames h × w × c); {} gives {}",
                env.id(),
                env.observation_space()
            )));
        }
        if cfg.frame_skip == 0 || cfg.screen_size == 0 || cfg.screen_width == Some(0) {
            return Err(EnvError::Invalid(format!(
                "AtariPreprocessing: frame_skip, screen_size and screen_width must be ≥ 1, got {cfg:?}"
            )));
        }
        let (h, w) = (b.shape[0], b.shape[1]);
        let frame = match cfg.crop {
            Some(k)
                if k.height == 0
                    || k.width == 0
                    || k.top + k.height > h
                    || k.left + k.width > w =>
            {
                return Err(EnvError::Invalid(format!(
                    "AtariPreprocessing: the crop {k:?} is empty or leaves {}'s {h} × {w} frame",
                    env.id()
                )));
            }
            Some(k) => (k.height, k.width),
            None => (h, w),
        };
        let c = if cfg.grayscale { 1 } else { b.shape[2] };
        let out = (cfg.screen_size, cfg.screen_width.unwrap_or(cfg.screen_size));
        let resize = AreaResize::new(frame, out);
        let space = Space::Box(BoxSpace::uniform(
            0.0,
            255.0,
            vec![out.0, out.1, c],
            DType::U8,
        ));
        Ok(Self {
            env,
            cfg,
            space,
            rng: StdRng::seed_from_u64(0),
            buffers: [None, None],
            lives: None,
            resize,
        })
    }

    fn capture(&self, obs: &Obs) -> Result<Image> {
        let img = obs.as_image().ok_or_else(|| {
            EnvError::Invalid("AtariPreprocessing: a frame is not an image".into())
        })?;
        let cropped;
        let img = match &self.cfg.crop {
            Some(k) => {
                cropped = k.apply(img);
                &cropped
            }
            None => img,
        };
        Ok(if self.cfg.grayscale {
            grey(img)
        } else {
            img.clone()
        })
    }

    /// max(buffer 0, buffer 1) resized.
    fn observation(&self) -> Obs {
        let mut frame = self.buffers[0].clone().expect("a frame was captured");
        if self.cfg.frame_skip > 1
            && let Some(b) = &self.buffers[1]
        {
            frame
                .data
                .iter_mut()
                .zip(&b.data)
                .for_each(|(a, b)| *a = (*a).max(*b));
        }
        Obs::Image(self.resize.apply(&frame))
    }
}

/// ITU-R 601 luma of an RGB image (a one-channel image is returned as it is).
pub fn grey(img: &Image) -> Image {
    if img.channels == 1 {
        return img.clone();
    }
    let data = img
        .data
        .chunks_exact(img.channels)
        .map(|p| ((299 * p[0] as u32 + 587 * p[1] as u32 + 114 * p[2] as u32 + 500) / 1000) as u8)
        .collect();
    Image {
        height: img.height,
        width: img.width,
        channels: 1,
        data,
    }
}

/// Area-average resize (cv2's `INTER_AREA` for shrinking): each output pixel is the mean of the
/// input region it covers, input pixels weighted by their covered fraction, rounded half to even.
pub fn resize_area(img: &Image, height: usize, width: usize) -> Image {
    AreaResize::new((img.height, img.width), (height, width)).apply(img)
}

/// A planned [`resize_area`] between two frame sizes: which input pixels each output row and
/// column covers, and by how much.
#[derive(Clone, Debug)]
pub struct AreaResize {
    out: (usize, usize),
    in_width: usize,
    rows: Vec<Vec<(usize, f64)>>,
    cols: Vec<Vec<(usize, f64)>>,
    area: f64,
}

impl AreaResize {
    /// The plan from `(height, width)` frames to `out` frames.
    pub fn new((h, w): (usize, usize), out: (usize, usize)) -> Self {
        // Per output index: the input indices it covers with their weights.
        let spans = |n_out: usize, n_in: usize| -> Vec<Vec<(usize, f64)>> {
            let scale = n_in as f64 / n_out as f64;
            (0..n_out)
                .map(|o| {
                    let (lo, hi) = (o as f64 * scale, (o as f64 + 1.0) * scale);
                    (lo.floor() as usize..(hi.ceil() as usize).min(n_in))
                        .map(|i| (i, (hi.min(i as f64 + 1.0) - lo.max(i as f64)).max(0.0)))
                        .filter(|(_, w)| *w > 0.0)
                        .collect()
                })
                .collect()
        };
        Self {
            out,
            in_width: w,
            rows: spans(out.0, h),
            cols: spans(out.1, w),
            area: (h as f64 / out.0 as f64) * (w as f64 / out.1 as f64),
        }
    }

    /// `img` (of the planned input size) resized.
    pub fn apply(&self, img: &Image) -> Image {
        let ((height, width), c) = (self.out, img.channels);
        let mut data = vec![0u8; height * width * c];
        for (r, rw) in self.rows.iter().enumerate() {
            for (q, cw) in self.cols.iter().enumerate() {
                for ch in 0..c {
                    let mut acc = 0.0;
                    for &(i, wi) in rw {
                        for &(j, wj) in cw {
                            acc += wi * wj * img.data[(i * self.in_width + j) * c + ch] as f64;
                        }
                    }
                    data[(r * width + q) * c + ch] =
                        (acc / self.area).round_ties_even().min(255.0) as u8;
                }
            }
        }
        Image {
            height,
            width,
            channels: c,
            data,
        }
    }
}

impl<E: Env> Env for AtariPreprocessing<E> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        if let Some(s) = seed {
            self.rng = StdRng::seed_from_u64(s ^ 0xA7A2_1000);
        }
        let (mut obs, mut info) = self.env.reset(seed)?;
        let noops = if self.cfg.noop_max > 0 {
            self.rng.random_range(1..=self.cfg.noop_max)
        } else {
            0
        };
        for _ in 0..noops {
            let s = self.env.step(&Action::Discrete(0))?;
            (obs, info) = (s.obs, s.info);
            if s.terminated || s.truncated {
                (obs, info) = self.env.reset(None)?;
            }
        }
        self.lives = info.get("lives");
        self.buffers = [Some(self.capture(&obs)?), None];
        Ok((self.observation(), info))
    }

    fn step(&mut self, action: &Action) -> Result<Step> {
        let fs = self.cfg.frame_skip;
        let (mut reward, mut last) = (0.0, None);
        for t in 0..fs {
            let mut s = self.env.step(action)?;
            reward += s.reward;
            if self.cfg.terminal_on_life_loss
                && let (Some(before), Some(now)) = (self.lives, s.info.get("lives"))
            {
                s.terminated |= now < before;
                self.lives = Some(now);
            }
            let end = s.terminated || s.truncated;
            if !end && t + 2 == fs {
                self.buffers[1] = Some(self.capture(&s.obs)?);
            } else if !end && t + 1 == fs {
                self.buffers[0] = Some(self.capture(&s.obs)?);
            }
            last = Some(s);
            if end {
                break;
            }
        }
        let s = last.expect("frame_skip ≥ 1");
        Ok(Step {
            obs: self.observation(),
            reward,
            ..s
        })
    }

    fn observation_space(&self) -> &Space {
        &self.space
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    fn id(&self) -> &str {
        self.env.id()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(h: usize, w: usize, data: Vec<u8>) -> Image {
        Image {
            height: h,
            width: w,
            channels: 1,
            data,
        }
    }

    #[test]
    fn area_resize_averages_covered_pixels() {
        // 4×4 → 2×2: plain 2×2 block means.
        let src = img(4, 4, (0..16).map(|v| v as u8 * 10).collect());
        let out = resize_area(&src, 2, 2);
        assert_eq!(out.data, vec![25, 45, 105, 125]);
        // 3 → 2 columns: output 0 covers pixel 0 fully and half of pixel 1.
        let src = img(1, 3, vec![0, 90, 180]);
        let out = resize_area(&src, 1, 2);
        assert_eq!(out.data, vec![30, 150]);
        let rgb = Image {
            height: 1,
            width: 1,
            channels: 3,
            data: vec![255, 0, 0],
        };
        assert_eq!(grey(&rgb).data, vec![76]);
    }

    #[test]
    fn pong_through_the_wrapper_gives_84x84_grey_frames_and_summed_rewards() {
        let mut env =
            AtariPreprocessing::new(crate::make("pong").unwrap(), AtariConfig::default()).unwrap();
        let (obs, _) = env.reset(Some(0)).unwrap();
        let i = obs.as_image().unwrap();
        assert_eq!((i.height, i.width, i.channels), (84, 84, 1));
        let mut total = 0.0;
        let mut steps = 0;
        loop {
            let s = env.step(&Action::Discrete(0)).unwrap();
            total += s.reward;
            steps += 1;
            if s.terminated {
                break;
            }
        }
        // An idle paddle loses every point: −21 over ≈ a quarter of the raw frames.
        assert_eq!(total, -21.0);
        assert!(steps < 1500, "{steps} agent steps");
        let (a, _) = env.reset(Some(5)).unwrap();
        let (b, _) = env.reset(Some(5)).unwrap();
        assert_eq!(a, b, "a seed repeats the no-op start");
        let bad = AtariPreprocessing::new(crate::make("hopper").unwrap(), AtariConfig::default());
        assert!(bad.is_err());
    }

    #[test]
    fn a_crop_keeps_its_rectangle_before_the_resize_and_must_fit_the_frame() {
        // Pong's court (rows 34–193, all 160 columns) without the scores, at 42 × 42.
        let court = Crop {
            top: 34,
            left: 0,
            height: 160,
            width: 160,
        };
        let cfg = AtariConfig {
            noop_max: 0,
            frame_skip: 1,
            screen_size: 42,
            crop: Some(court),
            ..AtariConfig::default()
        };
        let mut env = AtariPreprocessing::new(crate::make("pong").unwrap(), cfg.clone()).unwrap();
        let mut raw = crate::make("pong").unwrap();
        let (obs, _) = env.reset(Some(3)).unwrap();
        let (frame, _) = raw.reset(Some(3)).unwrap();
        let frame = frame.as_image().unwrap();
        let want = resize_area(&grey(&court.apply(frame)), 42, 42);
        assert_eq!(obs.as_image().unwrap(), &want);
        // A frame taller than wide (`screen_width`): 56 rows × 32 columns of the same court.
        let tall = AtariConfig {
            screen_size: 56,
            screen_width: Some(32),
            ..cfg.clone()
        };
        let mut env2 = AtariPreprocessing::new(crate::make("pong").unwrap(), tall.clone()).unwrap();
        let (obs2, _) = env2.reset(Some(3)).unwrap();
        let img2 = obs2.as_image().unwrap();
        assert_eq!((img2.height, img2.width), (56, 32));
        assert_eq!(img2, &resize_area(&grey(&court.apply(frame)), 56, 32));
        let Space::Box(b) = env2.observation_space() else {
            panic!("a box space")
        };
        assert_eq!(b.shape, vec![56, 32, 1]);
        let zero = AtariConfig {
            screen_width: Some(0),
            ..tall
        };
        assert!(AtariPreprocessing::new(crate::make("pong").unwrap(), zero).is_err());
        // The crop is the rows asked for: row 0 of the crop is row 34 of the frame.
        let k = court.apply(frame);
        assert_eq!(k.data[..160 * 3], frame.data[34 * 160 * 3..35 * 160 * 3]);
        for bad in [
            Crop {
                height: 177,
                ..court
            },
            Crop { left: 1, ..court },
            Crop { width: 0, ..court },
        ] {
            let cfg = AtariConfig {
                crop: Some(bad),
                ..cfg.clone()
            };
            let err = AtariPreprocessing::new(crate::make("pong").unwrap(), cfg).err();
            assert!(err.unwrap().to_string().contains("crop"), "{bad:?}");
        }
    }
}
