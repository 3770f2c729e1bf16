//! The built-in agents: Lapse (with its ablations as settings) and the Offline baseline, both on a
//! Wocar-PPO π_0 ([`pretrain`]).
pub mod lapse;
pub mod offline;
pub mod pretrain;

use crate::registry::Zoo;

/// Registers the built-in algorithms (the entry point third-party crates copy: one
/// `zoo.register(name, description, defaults_toml, factory)` per algorithm).
pub fn register(zoo: &mut Zoo) {
    zoo.register(
        "lapse",
        "Lapse (paper §3): cGAN reconstruction + offline TD3+BC with β schedule and smoothing, κ-weighted recursive ensemble with pruning",
        include_str!("../../../configs/lapse.toml"),
        lapse::make,
    )
    .expect("configs/lapse.toml is valid");
    zoo.register(
        "offline",
        "Offline baseline (paper B.3): TD3+BC alone on each D_n in the new observation space",
        include_str!("../../../configs/offline.toml"),
        offline::make,
    )
    .expect("configs/offline.toml is valid");
}
