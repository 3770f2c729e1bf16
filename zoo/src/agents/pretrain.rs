//! π_0 for the vector tasks: Wocar-PPO (Lapse Eq. 5, C.1) or plain PPO, trained online in M_0.
use crate::agent::{Progress, Report};
use crate::error::{Result, ZooError, io};
use serde::{Deserialize, Serialize};
use serl_algos::backbones::ppo::{self, PpoPolicy};
use serl_algos::backbones::train_checkpoint::TrainCheckpoint;
use serl_algos::backbones::wocar_ppo::{self, WocarConfig};
use serl_algos::options::{OptionHelp, Options, check_positive};
use serl_envs::Kwargs;
use std::io::Write;
use std::path::Path;

/// `[pretrain]`: which backbone and its budget; everything else is Wocar's per-task setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PretrainConfig {
    /// `wocar-ppo` (the paper) or `ppo`.
    pub algo: String,
    pub steps: usize,
    pub num_steps: usize,
    pub num_minibatches: usize,
    pub update_epochs: usize,
}

impl Default for PretrainConfig {
    fn default() -> Self {
        Self {
            algo: "wocar-ppo".into(),
            steps: 1_000_000,
            num_steps: 2048,
            num_minibatches: 32,
            update_epochs: 10,
        }
    }
}

impl Options for PretrainConfig {
    fn help() -> Vec<OptionHelp> {
        vec![
            OptionHelp::new(
                "algo",
                "string",
                "`wocar-ppo` (the paper, Eq. 5) or `ppo` (--no-robust)",
            ),
            OptionHelp::new(
                "steps",
                "integer",
                "environment steps of π_0's training in M_0",
            ),
            OptionHelp::new("num_steps", "integer", "steps per rollout"),
            OptionHelp::new("num_minibatches", "integer", "minibatches per rollout"),
            OptionHelp::new("update_epochs", "integer", "epochs over each rollout"),
        ]
    }
    fn validate(&self) -> std::result::Result<(), String> {
        if !matches!(self.algo.as_str(), "wocar-ppo" | "ppo") {
            return Err(format!("algo `{}`: expected wocar-ppo or ppo", self.algo));
        }
        for (k, v) in [
            ("steps", self.steps),
            ("num_steps", self.num_steps),
            ("num_minibatches", self.num_minibatches),
            ("update_epochs", self.update_epochs),
        ] {
            check_positive(k, v)?;
        }
        if !self.num_steps.is_multiple_of(self.num_minibatches) || self.num_steps > self.steps {
            return Err(format!(
                "num_steps = {} must be a multiple of num_minibatches = {} and at most steps = {}",
                self.num_steps, self.num_minibatches, self.steps
            ));
        }
        Ok(())
    }
}

/// Loads a π_0 saved for `env_id` (its observation and action sizes checked).
pub fn load_pi0(dir: &Path, env_id: &str) -> Result<PpoPolicy> {
    let env = serl_envs::make(env_id)?;
    Ok(PpoPolicy::load(
        dir,
        env.observation_space().flat_dim(),
        env.action_space().flat_dim(),
    )?)
}

impl PretrainConfig {
    /// The full backbone config for `env_id` and `seed`.
    pub fn wocar(&self, env_id: &str, seed: u64) -> WocarConfig {
        let mut w = WocarConfig::for_env(env_id);
        w.ppo.total_steps = self.steps;
        w.ppo.num_steps = self.num_steps;
        w.ppo.num_minibatches = self.num_minibatches;
        w.ppo.update_epochs = self.update_epochs;
        w.ppo.seed = seed;
        w
    }
    /// Trains π_0, writing its training curve to `log_dir/metrics.csv` (CleanRL's columns) as it
    /// goes and a training checkpoint to `log_dir/checkpoint/` every 10 iterations (resumed
    /// bit-exactly when found there; the protocol removes `log_dir` once π_0 is cached); reports `pretrain/final_train_return` (the last logged episodes' mean return) and
    /// `pretrain/env_steps_per_sec`.
    pub fn run(
        &self,
        env_id: &str,
        seed: u64,
        log_dir: &Path,
        progress: Progress,
    ) -> Result<(PpoPolicy, Report)> {
        std::fs::create_dir_all(log_dir).map_err(io(format!("creating {}", log_dir.display())))?;
        let csv_path = log_dir.join("metrics.csv");
        let mut csv = std::io::BufWriter::new(
            std::fs::File::create(&csv_path)
                .map_err(io(format!("creating {}", csv_path.display())))?,
        );
        writeln!(csv, "{}", ppo::PpoLogRow::COLUMNS.join(","))
            .map_err(io(format!("writing {}", csv_path.display())))?;
        let mut io_err = None;
        let mut sps = 0.0;
        let w = self.wocar(env_id, seed);
        let total = w.ppo.total_steps.max(1) as f64;
        let mut last = f64::NAN;
        let mut cb = |r: &ppo::PpoLogRow| {
            if let Some(x) = r.episodic_return {
                last = x;
            }
            sps = r.sps;
            if let Err(e) = writeln!(csv, "{}", r.to_csv()).and_then(|_| csv.flush()) {
                io_err.get_or_insert(e);
            }
            progress("pretrain", r.global_step as f64 / total);
        };
        // Checkpoints every 10 iterations: an interrupted pretraining resumes bit-exactly.
        let ck = TrainCheckpoint::new(log_dir.join("checkpoint"));
        let (policy, _) = match self.algo.as_str() {
            "wocar-ppo" => wocar_ppo::train_checkpointed(env_id, &Kwargs::new(), &w, &ck, &mut cb)?,
            "ppo" => ppo::train_checkpointed(env_id, &Kwargs::new(), &w.ppo, &ck, &mut cb)?,
            other => {
                return Err(ZooError::Config(format!(
                    "[pretrain] algo `{other}`: expected wocar-ppo or ppo"
                )));
            }
        };
        if let Some(e) = io_err {
            return Err(io(format!("writing {}", csv_path.display()))(e));
        }
        let mut rep = Report::new();
        rep.insert("pretrain/final_train_return".into(), last);
        rep.insert("pretrain/env_steps_per_sec".into(), sps);
        Ok((policy, rep))
    }
}
