//! The offline adaptive policy π^off_{n+1} (paper §3.2, Eq. 6–7, Alg. 2, C.2): TD3+BC trained on the
//! new-stage half of D_n, {(s_{n+1}, a, r, s'_{n+1}, terminated)}, with the actor loss
//! −β_{n+1} / mean|Q| · Q(s, π(s)) + ‖π(s) − a‖² + α_robust · smoothing (Eq. 41), where
//! β_{n+1} = β_max (1 − exp(−τ n)) (Eq. 7): the first adaptation (n = 0) is pure behaviour cloning
//! plus smoothing, later ones trust the critic more. Defaults are Table 3's: β_max 2.5, τ 0.5,
//! α_robust 0.1, ε 0.001, policy delay 2, 10k iterations, lr 3e-4, τ_TD3 0.005, γ 0.99.
use crate::backbones::td3_bc::{Td3BcConfig, Transitions};
use crate::error::{AlgoError, Result};
use serl_evolutions::dataset::{Column, Dataset};

/// β_{n+1} = β_max (1 − exp(−τ n)) (paper §3.2, the schedule of Eq. 6–7).
pub fn beta(n: usize, beta_max: f32, tau: f32) -> f32 {
    beta_max * (1.0 - (-tau * n as f32).exp())
}

/// Table 3's TD3+BC settings for Lapse (α is replaced by β_{n+1} at each stage).
pub fn lapse_td3_bc() -> Td3BcConfig {
    Td3BcConfig {
        smoothing_weight: 0.1,
        smoothing_eps: 0.001,
        ..Td3BcConfig::default()
    }
}

fn f32s(c: &Column, what: &str) -> Result<Vec<f32>> {
    match c {
        Column::F64(v) => Ok(v.iter().map(|&x| x as f32).collect()),
        Column::U8(_) => Err(AlgoError::Invalid(format!(
            "{what}: image observations need the pixel variant (CQL on QR-DQN), not TD3+BC"
        ))),
    }
}

/// The transitions of D_n in S_{n+1} (`next_stage`) or in S_n (`!next_stage`).
pub fn transitions(data: &Dataset, next_stage: bool) -> Result<Transitions> {
    let (o, o2) = if next_stage {
        (&data.obs_next_stage, &data.next_obs_next_stage)
    } else {
        (&data.obs, &data.next_obs)
    };
    let n = data.len();
    let obs = f32s(o, "D_n")?;
    if n == 0 || obs.len() % n != 0 {
        return Err(AlgoError::Invalid("D_n is empty or ragged".into()));
    }
    Ok(Transitions {
        obs_dim: obs.len() / n,
        act_dim: data.meta.action_dim,
        obs,
        actions: data.actions.clone(),
        rewards: data.rewards.iter().map(|&r| r as f32).collect(),
        next_obs: f32s(o2, "D_n")?,
        terminals: data
            .terminated
            .iter()
            .map(|&t| if t { 1.0 } else { 0.0 })
            .collect(),
    })
}

/// Observation rows of one column of D_n as f64.
pub fn rows(c: &Column) -> Result<&[f64]> {
    match c {
        Column::F64(v) => Ok(v),
        Column::U8(_) => Err(AlgoError::Invalid(
            "image observations are not supported by the vector Lapse".into(),
        )),
    }
}
