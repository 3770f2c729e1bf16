//! `serl-bench average --out DIR POLICY...`: the uniform mean of the weights of Q-network policies
//! of one run (SWA's average, Izmailov et al. 2018: [`serl_algos::nn::weight_average`]), written as
//! a policy folder that `eval`, `env render --policy` and the protocol read like any other. The
//! usual inputs are the snapshots of `train --keep-every N` (`OUT/snapshots/STEP/`) late in a run,
//! with or without its final `policy/`:
//!
//! ```text
//! serl-bench average --out runs/pong/policy-swa runs/pong/snapshots/{620000..780000..20000} runs/pong
//! ```
//!
//! Every input must come from the same pipeline and game (their meta, step aside, must agree), so
//! the mean plays on the frames all of them were trained on.
use super::train_dqn::q_network_dir;
use anyhow::{Context, Result, bail};
use clap::Args;
use serl_algos::backbones::dqn::DqnPolicy;
use serl_algos::nn::weight_average;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct AverageArgs {
    /// The policy folder written (created; refused if it already holds a network).
    #[arg(long)]
    pub out: PathBuf,
    /// Q-network policies: policy folders (net.json, weights.bin) or run folders with `policy/`.
    #[arg(required = true, num_args = 1..)]
    pub policies: Vec<PathBuf>,
}

pub fn run(a: &AverageArgs) -> Result<()> {
    if a.out.join("net.json").exists() {
        bail!(
            "{} already holds a network; choose another --out",
            a.out.display()
        );
    }
    let mut policies = Vec::new();
    let mut first_meta: Option<serde_json::Value> = None;
    for path in &a.policies {
        let dir = q_network_dir(path).with_context(|| {
            format!(
                "{}: no Q-network (net.json) there or in its policy/",
                path.display()
            )
        })?;
        let (policy, mut meta) =
            DqnPolicy::load(&dir).with_context(|| format!("reading {}", dir.display()))?;
        meta.as_object_mut().map(|m| m.remove("step"));
        match &first_meta {
            Some(m) if *m != meta => bail!(
                "{} was trained on another game, pipeline or action set than {} (their meta differ)",
                dir.display(),
                a.policies[0].display()
            ),
            Some(_) => {}
            None => first_meta = Some(meta),
        }
        policies.push(policy);
    }
    let nets: Vec<_> = policies.iter().map(|p| p.net.clone()).collect();
    let mean = weight_average::mean_of(&nets)?;
    let mut meta = first_meta.expect("at least one policy");
    let from: Vec<String> = a.policies.iter().map(|p| p.display().to_string()).collect();
    meta["averaged_from"] = serde_json::json!(from);
    let p = &policies[0];
    let averaged = DqnPolicy::of_net(mean, p.actions, (p.dueling, p.quantiles), &a.out)?;
    averaged.save(&a.out, meta)?;
    println!(
        "{}",
        serde_json::json!({"out": a.out.display().to_string(), "averaged": from.len()})
    );
    Ok(())
}
