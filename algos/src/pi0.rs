//! π_0: the policy trained online in M_0 before any evolution (Lapse Eq. 5, App. C.1) — Wocar-PPO
//! (the paper's robust π_0) or plain PPO — with its training curve and checkpoint on disk. The one
//! training function behind both `serl-bench train` ([`Pi0Run::train`]) and the protocol's
//! pretraining ([`PretrainConfig::run`], the `[pretrain]` section of a run config).
use crate::backbones::ppo::{self, PpoLogRow, PpoPolicy};
use crate::backbones::train_checkpoint::TrainCheckpoint;
use crate::backbones::wocar_ppo::{self, WocarConfig};
use crate::error::{AlgoError, Result, io};
use serde::{Deserialize, Serialize};
use serl_envs::Kwargs;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// The backbone that trains π_0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pi0Backbone {
    /// Plain PPO with Wocar-PPO's PPO settings.
    Ppo,
    /// Wocar-PPO with the task's settings ([`WocarConfig::for_env`]).
    WocarPpo,
}

impl Pi0Backbone {
    /// The names [`parse`](Self::parse) accepts.
    pub const NAMES: &[&str] = &["ppo", "wocar-ppo"];

    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "ppo" => Some(Self::Ppo),
            "wocar-ppo" => Some(Self::WocarPpo),
            _ => None,
        }
    }
}

/// One π_0 training run: what it trains and where it writes.
pub struct Pi0Run<'a> {
    pub env_id: &'a str,
    pub kwargs: &'a Kwargs,
    pub backbone: Pi0Backbone,
    /// Wocar-PPO's settings; plain PPO trains with their `ppo` part.
    pub config: &'a WocarConfig,
    /// Folder of `metrics.csv` (CleanRL's columns, a row per iteration as it is made) and of the
    /// training checkpoint `checkpoint/` (created if missing).
    pub dir: &'a Path,
    /// Iterations between training checkpoints (≥ 1).
    pub checkpoint_every: usize,
}

/// What a π_0 run ends with.
pub struct Pi0Training {
    pub policy: PpoPolicy,
    pub log: Vec<PpoLogRow>,
    /// `pretrain/final_train_return` (the mean return of the last logged episodes, NaN if none
    /// ended) and `pretrain/env_steps_per_sec` (the last row's training speed).
    pub report: BTreeMap<String, f64>,
}

impl Pi0Run<'_> {
    /// Where the run checkpoints itself: `dir/checkpoint/`.
    pub fn checkpoint(&self) -> TrainCheckpoint {
        TrainCheckpoint {
            dir: self.dir.join("checkpoint"),
            every: self.checkpoint_every,
        }
    }

    /// Trains π_0, writing `metrics.csv` as it goes and checkpoints every `checkpoint_every`
    /// iterations; a checkpoint found in `dir/checkpoint/` is resumed bit-exactly (its rows are
    /// written and passed to `on_row` first). The checkpoint is left for the caller to remove
    /// once it has saved what it needs.
    pub fn train(&self, on_row: &mut dyn FnMut(&PpoLogRow)) -> Result<Pi0Training> {
        std::fs::create_dir_all(self.dir)
            .map_err(io(format!("creating {}", self.dir.display())))?;
        let csv_path = self.dir.join("metrics.csv");
        let writing = || format!("writing {}", csv_path.display());
        let mut csv = std::io::BufWriter::new(
            std::fs::File::create(&csv_path)
                .map_err(io(format!("creating {}", csv_path.display())))?,
        );
        writeln!(csv, "{}", PpoLogRow::COLUMNS.join(",")).map_err(io(writing()))?;
        let (mut io_err, mut last_return, mut sps) = (None, f64::NAN, 0.0);
        let mut cb = |r: &PpoLogRow| {
            if let Some(x) = r.episodic_return {
                last_return = x;
            }
            sps = r.sps;
            if let Err(e) = writeln!(csv, "{}", r.to_csv()).and_then(|_| csv.flush()) {
                io_err.get_or_insert(e);
            }
            on_row(r);
        };
        let (k, ck) = (self.kwargs, self.checkpoint());
        let (policy, log) = match self.backbone {
            Pi0Backbone::WocarPpo => {
                wocar_ppo::train_checkpointed(self.env_id, k, self.config, &ck, &mut cb)?
            }
            Pi0Backbone::Ppo => {
                ppo::train_checkpointed(self.env_id, k, &self.config.ppo, &ck, &mut cb)?
            }
        };
        if let Some(e) = io_err {
            return Err(io(writing())(e));
        }
        let report = BTreeMap::from([
            ("pretrain/final_train_return".to_string(), last_return),
            ("pretrain/env_steps_per_sec".to_string(), sps),
        ]);
        Ok(Pi0Training {
            policy,
            log,
            report,
        })
    }
}

/// `[pretrain]`: which backbone and its budget; everything else is Wocar's per-task setting. Run
/// folders record it, and its JSON (`serde_json::to_string`) is the key of the π_0 cache.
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

    /// Trains π_0 in `env_id` (default kwargs) with [`Pi0Run::train`] into `log_dir`,
    /// checkpointing every 10 iterations (the protocol removes `log_dir` once π_0 is cached);
    /// `progress` hears ("pretrain", fraction of the steps done). Returns π_0 and the report
    /// scalars of [`Pi0Training::report`].
    pub fn run(
        &self,
        env_id: &str,
        seed: u64,
        log_dir: &Path,
        progress: &mut dyn FnMut(&str, f64),
    ) -> Result<(PpoPolicy, BTreeMap<String, f64>)> {
        self.run_in(env_id, &Kwargs::new(), seed, log_dir, progress)
    }

    /// [`run`](Self::run) in `env_id` made with `kwargs` (a variant of M_0, e.g. CUP's source
    /// domains).
    pub fn run_in(
        &self,
        env_id: &str,
        kwargs: &Kwargs,
        seed: u64,
        log_dir: &Path,
        progress: &mut dyn FnMut(&str, f64),
    ) -> Result<(PpoPolicy, BTreeMap<String, f64>)> {
        let backbone = Pi0Backbone::parse(&self.algo).ok_or_else(|| {
            AlgoError::Invalid(format!(
                "[pretrain] algo `{}`: expected wocar-ppo or ppo",
                self.algo
            ))
        })?;
        let config = self.wocar(env_id, seed);
        let total = config.ppo.total_steps.max(1) as f64;
        let run = Pi0Run {
            env_id,
            kwargs,
            backbone,
            config: &config,
            dir: log_dir,
            checkpoint_every: 10,
        };
        let out = run.train(&mut |r| progress("pretrain", r.global_step as f64 / total))?;
        Ok((out.policy, out.report))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The π_0 cache key is this JSON: it must not change for the same config.
    #[test]
    fn pretrain_config_json_is_the_cache_key_it_always_was() {
        let key = serde_json::to_string(&PretrainConfig::default()).unwrap();
        assert_eq!(
            key,
            r#"{"algo":"wocar-ppo","steps":1000000,"num_steps":2048,"num_minibatches":32,"update_epochs":10}"#
        );
        let c: PretrainConfig = serde_json::from_str(r#"{"algo":"ppo","steps":4096}"#).unwrap();
        assert_eq!((c.algo.as_str(), c.steps, c.num_steps), ("ppo", 4096, 2048));
        assert!(serde_json::from_str::<PretrainConfig>(r#"{"stesp":1}"#).is_err());
    }

    #[test]
    fn unknown_backbones_are_refused_before_training() {
        let c = PretrainConfig {
            algo: "sac".into(),
            ..PretrainConfig::default()
        };
        let dir = std::env::temp_dir().join(format!("serl-pi0-bad-{}", std::process::id()));
        let Err(e) = c.run("Hopper-v5", 0, &dir, &mut |_, _| {}) else {
            panic!("an unknown backbone was accepted");
        };
        assert!(e.to_string().contains("expected wocar-ppo or ppo"), "{e}");
        assert!(!dir.exists(), "nothing is written for a refused config");
        assert_eq!(Pi0Backbone::parse("wocar-ppo"), Some(Pi0Backbone::WocarPpo));
        assert_eq!(Pi0Backbone::parse("ppo"), Some(Pi0Backbone::Ppo));
    }
}
