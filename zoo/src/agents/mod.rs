//! The built-in methods: Lapse (with its ablations as settings), the Offline, FPT, LUSR and CUP
//! baselines on a Wocar-PPO π_0 ([`pretrain`]; CUP adds source policies), RL-GAN and PAD on plain-PPO π_0s. Each is registered with its declaration — typed config
//! sections, ablation switches, per-stage columns and charts — the same way a third-party crate
//! registers its own (examples/plugin_algo.rs).
pub mod cup;
pub mod fpt;
pub mod lapse;
pub mod lusr;
pub mod offline;
pub mod pad;
pub mod pretrain;
pub mod reuse;
pub mod rl_gan;

use crate::error::Result;
use crate::method::{Ablation, Method, Section, StageChart};
use crate::registry::Zoo;
use pretrain::PretrainConfig;

/// `--no-robust`: π_0 by plain PPO instead of Wocar-PPO (both methods pretrain the same way).
const NO_ROBUST: Ablation = Ablation {
    flag: "no-robust",
    help: "ablation: π_0 by plain PPO instead of Wocar-PPO",
    value: None,
    sets: &["pretrain.algo=\"ppo\""],
};

/// Lapse (paper §3) and its ablations (Figure 5, §4.4).
pub fn lapse_method() -> Method {
    Method::new(
        "lapse",
        "Lapse (paper §3): cGAN reconstruction + offline TD3+BC with β schedule and smoothing, κ-weighted recursive ensemble with pruning",
        include_str!("../../../configs/lapse.toml"),
        lapse::make,
    )
    .section(Section::of::<PretrainConfig>("pretrain"))
    .section(Section::of::<serl_algos::lapse::LapseConfig>("lapse"))
    .ablation(Ablation {
        flag: "no-recon",
        help: "ablation: no reconstruction path (κ = 0)",
        value: None,
        sets: &["lapse.no_recon=true"],
    })
    .ablation(Ablation {
        flag: "no-offline",
        help: "ablation: no offline policy (κ = 1)",
        value: None,
        sets: &["lapse.no_offline=true"],
    })
    .ablation(NO_ROBUST)
    .ablation(Ablation {
        flag: "fixed-kappa",
        help: "ablation: a fixed κ in [0, 1] instead of Eq. 9",
        value: Some("K"),
        sets: &["lapse.fixed_kappa={}"],
    })
    .column("kappa", "κ_{n+1} of Eq. 9 (the reconstruction path's weight)")
    .variant("recon", "π^recon_{n+1} = π_n ∘ g_n alone (Figure 4)")
    .variant("offline", "π^off_{n+1} alone (Figure 4)")
    .chart(StageChart {
        file: "kappa.png",
        title: "adaptive weight κ per stage",
        y_label: "κ_n",
        series: &[("kappa", "κ_n")],
    })
}

/// The Offline baseline (paper B.3).
pub fn offline_method() -> Method {
    Method::new(
        "offline",
        "Offline baseline (paper B.3): TD3+BC alone on each D_n in the new observation space",
        include_str!("../../../configs/offline.toml"),
        offline::make,
    )
    .section(Section::of::<PretrainConfig>("pretrain"))
    .section(Section::of::<serl_algos::backbones::td3_bc::Td3BcConfig>(
        "offline",
    ))
    .ablation(NO_ROBUST)
}

/// The RL-GAN baseline (paper §4.1, B.3).
pub fn rl_gan_method() -> Method {
    Method::new(
        "rl-gan",
        "RL-GAN baseline (paper B.3): pix2pix translation S_{n+1} → S_n per stage, plain-PPO π_0 reused through all of them",
        include_str!("../../../configs/rl-gan.toml"),
        reuse::make::<serl_algos::baselines::rl_gan::RlGanPolicy>,
    )
    .section(Section::of::<PretrainConfig>("pretrain"))
    .section(Section::of::<serl_algos::baselines::rl_gan::RlGanConfig>(
        "rl_gan",
    ))
    .column(
        "translation/final_loss",
        "g_n's last L1 term (standardised units)",
    )
}

/// The FPT baseline (paper §4.1, B.3).
pub fn fpt_method() -> Method {
    Method::new(
        "fpt",
        "FPT baseline (paper B.3): pix2pix translation per stage, then π_n's actions on translated states cloned into π_{n+1}",
        include_str!("../../../configs/fpt.toml"),
        reuse::make::<serl_algos::baselines::fpt::FptPolicy>,
    )
    .section(Section::of::<PretrainConfig>("pretrain"))
    .section(Section::of::<serl_algos::baselines::fpt::FptConfig>("fpt"))
    .ablation(NO_ROBUST)
    .column(
        "clone/target_gap",
        "mean squared gap between the cloning targets π_n(g_n(s')) and D_n's actions",
    )
}

/// The PAD baseline (paper §4.1, B.3, Eq. 31).
pub fn pad_method() -> Method {
    Method::new(
        "pad",
        "PAD baseline (paper B.3): PPO + inverse-dynamics loss in M_0, then the encoder alone trained on that loss over D_n",
        include_str!("../../../configs/pad.toml"),
        pad::make,
    )
    .section(Section::of::<PretrainConfig>("pretrain"))
    .section(Section::of::<serl_algos::baselines::pad::PadConfig>("pad"))
    .column("ss/final_loss", "L_SS at the end of the stage's encoder training")
}

/// The LUSR baseline (paper §4.1, B.3).
pub fn lusr_method() -> Method {
    Method::new(
        "lusr",
        "LUSR baseline (paper B.3): cycle-consistent VAE over both stages' observations per stage, TD3+BC on its content codes",
        include_str!("../../../configs/lusr.toml"),
        reuse::make::<serl_algos::baselines::lusr::LusrPolicy>,
    )
    .section(Section::of::<PretrainConfig>("pretrain"))
    .section(Section::of::<serl_algos::baselines::lusr::LusrConfig>("lusr"))
    .ablation(NO_ROBUST)
    .column("lusr/cross_loss", "the paired cross-domain reconstruction error at the stage's end")
}

/// The CUP baseline (paper §4.1, B.3).
pub fn cup_method() -> Method {
    Method::new(
        "cup",
        "CUP baseline (paper B.3): source policies from randomised M_0 domains and the adapted policies guide offline TD3+BC on D_n by the critic's one-step improvement",
        include_str!("../../../configs/cup.toml"),
        cup::make,
    )
    .section(Section::of::<PretrainConfig>("pretrain"))
    .section(Section::of::<serl_algos::baselines::cup::CupConfig>("cup"))
    .ablation(NO_ROBUST)
    .column(
        "cup/guided",
        "share of the actor's states on which a pool member guided the target",
    )
}

/// Registers the built-in methods.
pub fn register(zoo: &mut Zoo) -> Result<()> {
    zoo.register(lapse_method())?;
    zoo.register(offline_method())?;
    zoo.register(rl_gan_method())?;
    zoo.register(fpt_method())?;
    zoo.register(pad_method())?;
    zoo.register(lusr_method())?;
    zoo.register(cup_method())
}

impl Zoo {
    /// The methods serl-bench ships.
    pub fn builtin() -> Self {
        let mut z = Self::new();
        register(&mut z).expect("the shipped configs pass their schemas");
        z
    }
}
