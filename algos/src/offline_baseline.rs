//! The Offline baseline's learning (paper App. B.3): π_0 as Lapse's; at every stage TD3+BC
//! (Fujimoto & Gu 2021, [`crate::backbones::td3_bc`]; α = 2.5, no smoothing) trained on D_n's
//! transitions in S_{n+1} alone becomes π_{n+1}. The zoo's `offline` agent is the glue around it.
use crate::backbones::td3_bc::{self, Td3BcConfig, Td3BcPolicy};
use crate::error::Result;
use crate::lapse::offline::transitions;
use serl_evolutions::Dataset;
use std::collections::BTreeMap;

/// One adaptation: TD3+BC with `td3` (its seed replaced by `seed`) on D_n's transitions in
/// S_{n+1}, actions bounded by ±`max_action`. `progress` hears ("offline", fraction of the
/// iterations done) twenty times. Returns π_{n+1} and the last logged `offline/critic_loss` and
/// `offline/bc_loss`.
pub fn adapt(
    data: &Dataset,
    max_action: f32,
    td3: &Td3BcConfig,
    seed: u64,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<(Td3BcPolicy, BTreeMap<String, f64>)> {
    let cfg = Td3BcConfig {
        seed,
        ..td3.clone()
    };
    let total = cfg.iterations.max(1) as f64;
    let every = (cfg.iterations / 20).max(1);
    let (policy, log) = td3_bc::train(
        &transitions(data, true)?,
        max_action,
        &cfg,
        every,
        &mut |r| progress("offline", r.iteration as f64 / total),
    )?;
    let mut report = BTreeMap::new();
    if let Some(l) = log.last() {
        report.extend(
            l.report()
                .into_iter()
                .filter(|(k, _)| *k != "offline/smoothing_loss")
                .map(|(k, v)| (k.to_string(), v)),
        );
    }
    Ok((policy, report))
}
