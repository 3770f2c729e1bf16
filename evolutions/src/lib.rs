//! State-evolution operators f_n mapping an observation space S_n to S_{n+1} (paper §2, §4.1,
//! appendix B.2, Table 2), their stage schedules and the SERL stage machine.
//!
//! This crate is laid out now so that the layering is visible from the start; its operators come
//! with the next issue ("State-evolution operators, stage schedules and the SERL stage machine").
pub use serl_envs as envs;
