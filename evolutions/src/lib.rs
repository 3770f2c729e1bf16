//! State-evolution operators f_n mapping an observation space S_n to S_{n+1} (paper §2, §4.1,
//! appendix B.2, Table 2), their stage schedules and the SERL stage machine.
//!
//! - [`Evolution`]: one operator; [`Layout`]: what a stage observes (named segments, or an image
//!   with a patch grid);
//! - [`vector`]: RemoveSensors, AddSensors, Rotate, LinearMap (with noise), UnitScale, and the
//!   authors' public code's `official` physics evolution;
//! - [`pixel`]: PatchMask, PatchReveal, Distractors, ImageRotate, PixelLinearMap;
//! - [`schedule`]: `paper` (Table 2), `official`, TOML files; [`stage`]: the stage machine that
//!   yields S_n observations and (s_n, s_{n+1}) pairs during the overlap period, and collects D_n;
//!   [`dataset`]: D_n saved as `.npz`.
pub mod dataset;
pub mod error;
pub mod evolution;
pub mod layout;
pub mod pixel;
pub mod schedule;
pub mod stage;
pub mod vector;

pub use dataset::{Dataset, Size as DatasetSize};
pub use error::{EvoError, Result};
pub use evolution::{Context, Evolution};
pub use layout::{ImageLayout, Layout, Segment};
pub use schedule::{Chain, OpSpec, Schedule};
pub use serl_envs as envs;
pub use stage::StagedEnv;
