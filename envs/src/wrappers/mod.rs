//! Wrappers, grouped by what they change, as in `gymnasium.wrappers`:
//! - [`common`] — `TimeLimit`, `RecordEpisodeStatistics` (episode bookkeeping);
//! - [`atari_preprocessing`] — `AtariPreprocessing` (no-op reset, frame skip with max-pooling,
//!   grey-scale, resize: the ALE conventions for the arcade games);
//! - [`stateful_observation`] — `NormalizeObservation` (running statistics that travel with a policy);
//! - [`frame_stack`] — `FrameStackObservation` (the last k image frames);
//! - [`stateful_action`] — `StickyAction` (the previous action repeated with probability p);
//! - [`stateful_reward`] — `NormalizeReward`;
//! - [`transform_reward`] — `ClipReward`;
//! - [`transform_observation`] — `TransformObservation` (any function of the observation);
//! - [`transform_action`] — `ClipAction`, `RestrictActions`.
//!
//! Each wrapper is an [`Env`](crate::Env) that forwards what it does not change (sensor panel,
//! physics state) to the env inside.
pub mod atari_preprocessing;
pub mod common;
pub mod frame_stack;
pub mod stateful_action;
pub mod stateful_observation;
pub mod stateful_reward;
pub mod transform_action;
pub mod transform_observation;
pub mod transform_reward;

pub use atari_preprocessing::{AtariConfig, AtariPreprocessing, Crop};
pub use common::{EpisodeStats, RecordEpisodeStatistics, TimeLimit};
pub use frame_stack::FrameStackObservation;
pub use stateful_action::StickyAction;
pub use stateful_observation::{NormalizeObservation, RunningMeanStd};
pub use stateful_reward::NormalizeReward;
pub use transform_action::{ClipAction, RestrictActions};
pub use transform_observation::TransformObservation;
pub use transform_reward::ClipReward;

/// Implements the `Env` methods a wrapper leaves unchanged by forwarding them to `self.env`.
macro_rules! forward_env {
    (spaces) => {
        fn observation_space(&self) -> &$crate::Space {
            self.env.observation_space()
        }
        fn action_space(&self) -> &$crate::Space {
            self.env.action_space()
        }
        $crate::wrappers::forward_env!();
    };
    () => {
        fn id(&self) -> &str {
            self.env.id()
        }
        fn sensor_panel(&self) -> &[$crate::SensorGroup] {
            self.env.sensor_panel()
        }
        fn read_sensors(&self, groups: &[usize], out: &mut Vec<f64>) -> $crate::Result<()> {
            self.env.read_sensors(groups, out)
        }
        fn physics_state(&self) -> $crate::Result<$crate::PhysicsState> {
            self.env.physics_state()
        }
    };
}
pub(crate) use forward_env;
