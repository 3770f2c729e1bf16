//! Operators on vector observations (paper Table 2, MuJoCo row; appendix B.2):
//! [`RemoveSensors`], [`AddSensors`], [`Rotate`], [`LinearMap`] (with noise), [`UnitScale`], and
//! [`OfficialPhysics`], the authors' public code's evolution.
pub mod add_sensors;
pub mod linear_map;
pub mod official;
pub mod remove_sensors;
pub mod rotate;
pub mod unit_scale;

pub use add_sensors::AddSensors;
pub use linear_map::LinearMap;
pub use official::OfficialPhysics;
pub use remove_sensors::RemoveSensors;
pub use rotate::{PairMode, Rotate};
pub use unit_scale::UnitScale;

use crate::error::EvoError;
use crate::layout::Layout;

/// A typed "unknown sensor" error listing what the layout has.
pub(crate) fn unknown(
    op: &'static str,
    name: &str,
    known: Vec<String>,
    what: &'static str,
) -> EvoError {
    let suggestion = serl_envs::error::closest(name, known.iter().map(String::as_str));
    EvoError::UnknownSensor {
        op,
        name: name.to_string(),
        suggestion,
        what,
        known,
    }
}

pub(crate) fn names(layout: &Layout) -> Vec<String> {
    layout.segments().iter().map(|s| s.name.clone()).collect()
}

pub(crate) fn vector_only(op: &'static str, input: &Layout) -> Result<(), EvoError> {
    match input {
        Layout::Vector(_) => Ok(()),
        Layout::Image(_) => Err(EvoError::ObsKind {
            op,
            expected: "vector",
            got: "image",
        }),
    }
}
