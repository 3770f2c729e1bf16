//! The algorithm registry (`Zoo`), typed configs and the SERL protocol runner (paper §4.2, Alg. 3).
//!
//! Laid out now so that the layering is visible; filled by the Lapse end-to-end issue.
pub use serl_algos as algos;
