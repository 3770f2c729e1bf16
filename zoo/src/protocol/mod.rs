//! The SERL protocol (paper §4.2, C.4, Alg. 3), resumable, for any registered method:
//!
//! pretrain π_0 in M_0 → evaluate J_0(π_0) → for n = 0..N−1: collect D_n with π_n acting
//! deterministically on s_n during the overlap period (paired s_n, s_{n+1}; `trajectories`
//! episodes) → `adapt` from D_n alone → evaluate π_{n+1} for `eval_episodes` episodes in M_{n+1}
//! (and the agent's component policies) → next stage. The score is
//! 100 · (1/N) Σ_{n=1..N} J_n(π_n) / J_0(π_0).
//!
//! Files: [`seed_run`] runs one seed's phases, [`run_state`] is its `state.json`, [`pi0_cache`]
//! the shared π_0 cache, [`evaluation`] the episodes, [`results`] `results.json` and
//! `stages.csv`. The runner knows no method: per-stage columns come from the method's
//! declaration ([`crate::Method::columns`]), component policies from [`crate::Agent::variants`].
//!
//! Run folder: `config.toml` (the resolved config), `seed-S/state.json`, `seed-S/pi0/` (and
//! `pi0-metrics.csv`, π_0's training curve), `seed-S/data-N.npz`, `seed-S/policy-stage-N/`, and
//! `results.json` / `stages.csv` once the seeds finish. Starting a run again with the same
//! folder resumes after the last completed phase; a folder made with another config is refused.
pub mod evaluation;
pub mod lock_file;
pub mod pi0_cache;
pub mod results;
pub mod run_state;
pub mod seed_run;

pub use results::{RESULTS_FORMAT, RunResults, load_results};
pub use run_state::{Pi0Result, SeedState, StageResult};

use crate::config::section;
use crate::error::{Result, ZooError, io};
use crate::method::Method;
use crate::registry::Zoo;
use run_state::write_atomic;
use serde::{Deserialize, Serialize};
use serl_algos::options::{OptionHelp, Options};
use serl_evolutions::{DatasetSize, Schedule, StagedEnv};
use std::path::PathBuf;
use toml::Table;

/// `[protocol]` of a run config (every method has it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProtocolConfig {
    /// Built-in schedule name or a TOML schedule file.
    pub schedule: String,
    /// Number of evolutions N to run (default: all of the schedule's).
    pub stages: Option<usize>,
    pub trajectories: usize,
    /// D_n continues with whole episodes until it holds this many transitions (the authors'
    /// collector takes 10,000 steps; the paper's C.4 gives trajectories). Unset: exactly
    /// `trajectories` episodes. Never more than 100 episodes.
    pub min_steps: Option<usize>,
    /// Standard deviation of Gaussian noise added to every continuous action component of the
    /// behaviour policy while D_n is collected (0: π_n acts deterministically, as the authors'
    /// collector). The noisy action is executed (clipped to the box) and stored.
    pub behaviour_noise: f64,
    pub eval_episodes: usize,
    /// Episodes of J_0(π_0), the normaliser of every score (unset: `eval_episodes`, the paper's
    /// protocol). A 10-episode J_0 of a π_0 that falls now and then is a noisy normaliser.
    pub j0_episodes: Option<usize>,
}

impl Default for ProtocolConfig {
    fn default() -> Self {
        Self {
            schedule: "paper".into(),
            stages: None,
            trajectories: 10,
            min_steps: None,
            behaviour_noise: 0.0,
            eval_episodes: 10,
            j0_episodes: None,
        }
    }
}

impl Options for ProtocolConfig {
    fn help() -> Vec<OptionHelp> {
        vec![
            OptionHelp::new(
                "schedule",
                "string",
                "paper, paper-15, official or a TOML file",
            ),
            OptionHelp::new(
                "stages",
                "integer or unset",
                "evolutions to run (unset: all)",
            ),
            OptionHelp::new(
                "trajectories",
                "integer",
                "episodes of D_n per stage (1–100)",
            ),
            OptionHelp::new(
                "min_steps",
                "integer or unset",
                "more episodes until D_n has this many steps",
            ),
            OptionHelp::new(
                "behaviour_noise",
                "float",
                "σ of Gaussian noise on D_n's actions (0: deterministic)",
            ),
            OptionHelp::new(
                "eval_episodes",
                "integer",
                "episodes per evaluation of J_n (1–100)",
            ),
            OptionHelp::new(
                "j0_episodes",
                "integer or unset",
                "episodes of J_0 (1–100; unset: eval_episodes)",
            ),
        ]
    }
    fn validate(&self) -> std::result::Result<(), String> {
        // Reset seeds are spaced 100 apart per stage (data and evaluation never share one).
        if !(1..=100).contains(&self.trajectories) || !(1..=100).contains(&self.eval_episodes) {
            return Err("trajectories and eval_episodes must be between 1 and 100".into());
        }
        if self.j0_episodes.is_some_and(|k| !(1..=100).contains(&k)) {
            return Err("j0_episodes must be between 1 and 100 (or unset)".into());
        }
        if self.min_steps.is_some_and(|m| m == 0 || m > 1_000_000) {
            return Err("min_steps must be between 1 and 1000000 (or unset)".into());
        }
        if !(0.0..=10.0).contains(&self.behaviour_noise) {
            return Err(format!(
                "behaviour_noise = {} must be between 0 and 10",
                self.behaviour_noise
            ));
        }
        Ok(())
    }
}

impl ProtocolConfig {
    /// How much D_n holds: `trajectories` episodes, or with `min_steps` more whole episodes
    /// until that many transitions (at most 100 episodes: reset seeds are spaced 100 apart per
    /// stage).
    pub fn dataset_size(&self) -> DatasetSize {
        DatasetSize {
            episodes: self.trajectories,
            min_steps: self.min_steps.unwrap_or(0),
            max_episodes: if self.min_steps.is_some() {
                100
            } else {
                self.trajectories
            },
        }
    }
}

/// What to run.
#[derive(Clone, Debug)]
pub struct RunSpec {
    pub algo: String,
    /// A label for reports (the algorithm and its ablation switches).
    pub label: String,
    /// Resolved env id (`Hopper-v5`).
    pub env: String,
    pub seeds: Vec<u64>,
    pub preset: String,
    /// The resolved config table.
    pub config: Table,
    pub out: PathBuf,
    /// Where π_0 checkpoints are cached.
    pub cache: PathBuf,
}

/// Progress events for the front end.
pub enum Event<'a> {
    /// A phase started (seed, phase name).
    Phase { seed: u64, phase: &'a str },
    /// Fraction done of the running phase, and of which part of it (as the agent names it).
    Progress { part: &'a str, fraction: f64 },
    /// A line worth printing.
    Message(String),
}

/// The run folder's config file: the resolved table plus a `[run]` header.
fn config_text(spec: &RunSpec) -> String {
    let mut t = spec.config.clone();
    let mut run = Table::new();
    run.insert("algo".into(), spec.algo.clone().into());
    run.insert("env".into(), spec.env.clone().into());
    run.insert("preset".into(), spec.preset.clone().into());
    t.insert("run".into(), toml::Value::Table(run));
    toml::to_string(&t).expect("toml")
}

/// This machine's arithmetic fingerprint (`serl_algos::nn::arithmetic_fingerprint_hex`),
/// computed once per process: recorded per seed and per π_0 cache entry, so that numbers that
/// differ between machines can be told apart from a change of code.
pub fn arithmetic() -> &'static str {
    static FP: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    FP.get_or_init(serl_algos::nn::arithmetic_fingerprint_hex)
}

/// The env of stage `stage` for `seed`, executing continuous actions clipped to the action box
/// (`ClipAction`, as the policies were trained; the one place the protocol clips).
pub fn staged(spec: &RunSpec, schedule: &Schedule, stage: usize, seed: u64) -> Result<StagedEnv> {
    let env = serl_envs::make(&spec.env)?;
    let chain = schedule.build(env.as_ref(), seed)?;
    let env: Box<dyn serl_envs::Env> = Box::new(serl_envs::wrappers::ClipAction::new(env));
    Ok(StagedEnv::new(env, chain, stage, seed)?)
}

/// Checks `spec` before any work (the config against the method's schema, `[protocol]`
/// included); returns the method, the protocol section, schedule and stage count.
fn prepare<'z>(
    zoo: &'z Zoo,
    spec: &RunSpec,
) -> Result<(&'z Method, ProtocolConfig, Schedule, usize)> {
    let method = zoo.get(&spec.algo)?;
    crate::config::check(&spec.config, &method.sections, &spec.algo)?;
    let proto: ProtocolConfig = section(&spec.config, "protocol")?;
    if spec.seeds.iter().any(|&s| s >= 1_000_000) {
        return Err(ZooError::Config("seeds must be below 1,000,000".into()));
    }
    if spec.seeds.is_empty() {
        return Err(ZooError::Config("no seeds to run".into()));
    }
    zoo.make(&spec.algo, &spec.config, &spec.env)?;
    let probe = serl_envs::make(&spec.env)?;
    let schedule = Schedule::named(&proto.schedule, probe.as_ref())?;
    let n_total = schedule.build(probe.as_ref(), 0)?.len();
    let n_stages = proto.stages.unwrap_or(n_total);
    if n_stages == 0 || n_stages > n_total {
        return Err(ZooError::Config(format!(
            "[protocol] stages = {n_stages}: the schedule `{}` has {n_total} evolutions",
            proto.schedule
        )));
    }
    Ok((method, proto, schedule, n_stages))
}

/// Writes the run folder's config.toml, or checks that an existing one matches.
fn open_folder(spec: &RunSpec, ui: &mut dyn FnMut(Event)) -> Result<()> {
    std::fs::create_dir_all(&spec.out).map_err(io(format!("creating {}", spec.out.display())))?;
    let cfg_path = spec.out.join("config.toml");
    let text = config_text(spec);
    match std::fs::read_to_string(&cfg_path) {
        Ok(old) if old != text => Err(ZooError::RunFolder {
            path: spec.out.display().to_string(),
            message: "it holds a run made with another config (see its config.toml); \
                      resume it with the same options or use a fresh --out"
                .into(),
        }),
        Ok(_) => {
            ui(Event::Message(format!(
                "resuming the run in {}",
                spec.out.display()
            )));
            Ok(())
        }
        Err(_) => write_atomic(&cfg_path, &text),
    }
}

/// Runs (or resumes) the protocol for every seed of `spec`; `ui` sees progress.
pub fn run(zoo: &Zoo, spec: &RunSpec, ui: &mut dyn FnMut(Event)) -> Result<RunResults> {
    let (method, proto, schedule, n_stages) = prepare(zoo, spec)?;
    let _running = lock_folder(spec, ui)?;
    open_folder(spec, ui)?;
    let columns: Vec<&'static str> = method.columns.iter().map(|c| c.key).collect();
    let variants: Vec<&'static str> = method.variants.iter().map(|v| v.name).collect();
    let mut seeds = Vec::new();
    for &seed in &spec.seeds {
        let agent = zoo.make(&spec.algo, &spec.config, &spec.env)?;
        let mut one = seed_run::SeedRun::open(spec, &proto, &schedule, seed, agent)?;
        one.columns = columns.clone();
        seeds.push(one.run(n_stages, ui)?);
    }
    let results = RunResults::new(
        [
            &spec.algo,
            &spec.label,
            &spec.env,
            &spec.preset,
            &proto.schedule,
        ],
        seeds,
    );
    results.write(&spec.out, &columns, &variants)?;
    Ok(results)
}

/// Pretrains (or finds in the cache) π_0 of every seed of `spec` and stops: what a cluster's
/// pretraining job runs before the method runs that need its entry (each part trains in
/// `spec.out/seed-S/`, resumable). Returns, per seed, whether it came from the cache.
pub fn pretrain(zoo: &Zoo, spec: &RunSpec, ui: &mut dyn FnMut(Event)) -> Result<Vec<bool>> {
    prepare(zoo, spec)?;
    let _running = lock_folder(spec, ui)?;
    let mut cached = Vec::new();
    for &seed in &spec.seeds {
        let mut agent = zoo.make(&spec.algo, &spec.config, &spec.env)?;
        let dir = spec.out.join(format!("seed-{seed}"));
        std::fs::create_dir_all(&dir).map_err(io(format!("creating {}", dir.display())))?;
        ui(Event::Phase {
            seed,
            phase: "pretrain π_0",
        });
        let (_, hit) = pi0_cache::obtain(spec, agent.as_mut(), seed, &dir, ui)?;
        cached.push(hit);
    }
    Ok(cached)
}

/// Takes `run.lock` in the run folder, waiting while another live process runs it (a job
/// resubmitted beside the one still running, say), so that one folder is never run twice at
/// once; a lock left by a killed run is taken over ([`lock_file`]).
fn lock_folder(spec: &RunSpec, ui: &mut dyn FnMut(Event)) -> Result<lock_file::LockFile> {
    std::fs::create_dir_all(&spec.out).map_err(io(format!(
        "creating the run folder {}",
        spec.out.display()
    )))?;
    let path = spec.out.join("run.lock");
    lock_file::LockFile::acquire(&path, lock_file::LockTimes::default(), &mut |w| {
        ui(Event::Message(match w {
            lock_file::LockWait::Held(o) => {
                format!("waiting for another process running this run folder ({o})")
            }
            lock_file::LockWait::TookOver(o) => {
                format!("took over the run folder from a run that stopped ({o})")
            }
        }))
    })
}

/// The default π_0 cache: `$SERL_BENCH_CACHE`, else `~/.cache/serl-bench/pi0`.
pub fn default_cache() -> PathBuf {
    if let Ok(p) = std::env::var("SERL_BENCH_CACHE") {
        return PathBuf::from(p);
    }
    std::env::var("HOME")
        .map(|h| PathBuf::from(h).join(".cache/serl-bench/pi0"))
        .unwrap_or_else(|_| PathBuf::from(".serl-bench-cache/pi0"))
}
