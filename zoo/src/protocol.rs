//! The SERL protocol (paper §4.2, C.4, Alg. 3), resumable:
//!
//! pretrain π_0 in M_0 → evaluate J_0(π_0) → for n = 0..N−1: collect D_n with π_n acting
//! deterministically on s_n during the overlap period (paired s_n, s_{n+1}; `trajectories`
//! episodes) → `adapt` from D_n alone → evaluate π_{n+1} for `eval_episodes` episodes in M_{n+1}
//! (and the agent's component policies) → next stage. The score is
//! 100 · (1/N) Σ_{n=1..N} J_n(π_n) / J_0(π_0).
//!
//! Run folder: `config.toml` (the resolved config), `seed-S/state.json` (completed phases and
//! their numbers, written atomically after every phase), `seed-S/pi0/` (and `pi0-metrics.csv`, π_0's
//! training curve), `seed-S/data-N.npz`,
//! `seed-S/policy-stage-N/`, and `results.json` / `stages.csv` once a seed finishes. Starting a
//! run again with the same folder resumes after the last completed phase; a folder made with
//! another config is refused. π_0 is cached under `cache/` keyed by env, the agent's pretraining
//! config and the seed, so comparing methods does not retrain it.
use crate::agent::{Agent, Report, StageInfo};
use crate::config::{fnv1a, section};
use crate::error::{Result, ZooError, io};
use crate::registry::Zoo;
use serde::{Deserialize, Serialize};
use serl_envs::{Action, Env};
use serl_evolutions::{Dataset, Schedule, StagedEnv};
use std::path::{Path, PathBuf};
use toml::Table;

/// `[protocol]` of a run config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProtocolConfig {
    /// Built-in schedule name or a TOML schedule file.
    pub schedule: String,
    /// Number of evolutions N to run (default: all of the schedule's).
    pub stages: Option<usize>,
    pub trajectories: usize,
    pub eval_episodes: usize,
}

impl Default for ProtocolConfig {
    fn default() -> Self {
        Self {
            schedule: "paper".into(),
            stages: None,
            trajectories: 10,
            eval_episodes: 10,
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
    /// A phase started (seed, phase name, stage index if any).
    Phase { seed: u64, phase: &'a str },
    /// Fraction done of the running phase, and of which part of it (`reconstruction`, `offline`).
    Progress { part: &'a str, fraction: f64 },
    /// A line worth printing.
    Message(String),
}

/// One evaluated stage.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct StageResult {
    /// Stage index n ≥ 1 (the policy π_n in M_n).
    pub stage: usize,
    /// J_n(π_n): mean return over the evaluation episodes.
    pub j: f64,
    pub j_std: f64,
    /// J_n(π_n) / J_0(π_0).
    pub ratio: f64,
    /// Returns of the agent's component policies (`recon`, `offline`).
    pub variants: std::collections::BTreeMap<String, f64>,
    /// What the agent reported at this adaptation.
    pub report: Report,
    /// Mean return of D_{n−1} (π_{n−1} acting in M_{n−1} with the overlap on).
    pub data_return: f64,
    /// Time π_n takes per 1,000 actions during its evaluation, in ms (Table 4).
    #[serde(default)]
    pub act_ms_per_1000: f64,
    pub wall_s: f64,
}

/// A seed's progress, saved after every phase.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SeedState {
    pub seed: u64,
    pub pi0: Option<Pi0Result>,
    /// Stage n (0-based evolution index) whose D_n has been collected.
    pub data_done: Vec<usize>,
    /// Adaptations done, with their reports (index n: D_n → π_{n+1}).
    pub adapted: Vec<Report>,
    pub stages: Vec<StageResult>,
    pub score: Option<f64>,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Pi0Result {
    pub j0: f64,
    pub j0_std: f64,
    pub report: Report,
    pub from_cache: bool,
    pub wall_s: f64,
}

/// Everything a finished run reports.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunResults {
    pub format: String,
    pub algo: String,
    pub label: String,
    pub env: String,
    pub preset: String,
    pub schedule: String,
    pub seeds: Vec<SeedState>,
    /// Mean and std (population) over seeds of the normalised score.
    pub score_mean: f64,
    pub score_std: f64,
}

pub const RESULTS_FORMAT: &str = "serl-bench/results/1";

fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(io(format!("writing {}", tmp.display())))?;
    std::fs::rename(&tmp, path).map_err(io(format!("writing {}", path.display())))
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt();
    (m, s)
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

/// Undiscounted returns of `episodes` deterministic episodes of `act` in `env`.
fn evaluate(
    env: &mut StagedEnv,
    episodes: usize,
    seed: u64,
    act: &dyn Fn(&[f64]) -> Result<Vec<f32>>,
) -> Result<Vec<f64>> {
    Ok(evaluate_timed(env, episodes, seed, act)?.0)
}

/// [`evaluate`] and the mean time per 1,000 calls of `act`, in ms.
fn evaluate_timed(
    env: &mut StagedEnv,
    episodes: usize,
    seed: u64,
    act: &dyn Fn(&[f64]) -> Result<Vec<f32>>,
) -> Result<(Vec<f64>, f64)> {
    let (mut acting, mut calls) = (std::time::Duration::ZERO, 0u64);
    let mut out = Vec::with_capacity(episodes);
    for ep in 0..episodes {
        let (mut obs, _) = env.reset(Some(seed + ep as u64))?;
        let mut total = 0.0;
        loop {
            let v = obs.as_vector().ok_or_else(|| {
                ZooError::Config("the vector protocol got image observations".into())
            })?;
            let t = std::time::Instant::now();
            let mut a = act(v)?;
            acting += t.elapsed();
            calls += 1;
            // Executed as `ClipAction` would (see `serl_algos::backbones::evaluate_with`).
            if let Some(b) = env.action_space().as_box() {
                b.clip_f32(&mut a);
            }
            let s = env.step(&Action::Continuous(a))?;
            total += s.reward;
            if s.done() {
                break;
            }
            obs = s.obs;
        }
        out.push(total);
    }
    Ok((out, acting.as_secs_f64() * 1e6 / calls.max(1) as f64))
}

/// Runs (or resumes) the protocol for every seed of `spec`; `ui` sees progress.
pub fn run(zoo: &Zoo, spec: &RunSpec, ui: &mut dyn FnMut(Event)) -> Result<RunResults> {
    let proto: ProtocolConfig = section(&spec.config, "protocol")?;
    // Reset seeds are spaced 100 apart per stage (data and evaluation never share one).
    if !(1..=100).contains(&proto.trajectories) || !(1..=100).contains(&proto.eval_episodes) {
        return Err(ZooError::Config(
            "[protocol] trajectories and eval_episodes must be between 1 and 100".into(),
        ));
    }
    if spec.seeds.iter().any(|&s| s >= 1_000_000) {
        return Err(ZooError::Config("seeds must be below 1,000,000".into()));
    }
    if spec.seeds.is_empty() {
        return Err(ZooError::Config("no seeds to run".into()));
    }
    // Validate the agent's config before touching the folder.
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
    std::fs::create_dir_all(&spec.out).map_err(io(format!("creating {}", spec.out.display())))?;
    let cfg_path = spec.out.join("config.toml");
    let text = config_text(spec);
    match std::fs::read_to_string(&cfg_path) {
        Ok(old) if old != text => {
            return Err(ZooError::RunFolder {
                path: spec.out.display().to_string(),
                message: "it holds a run made with another config (see its config.toml); \
                          resume it with the same options or use a fresh --out"
                    .into(),
            });
        }
        Ok(_) => ui(Event::Message(format!(
            "resuming the run in {}",
            spec.out.display()
        ))),
        Err(_) => write_atomic(&cfg_path, &text)?,
    }
    let mut seeds = Vec::new();
    for &seed in &spec.seeds {
        seeds.push(run_seed(zoo, spec, &proto, &schedule, n_stages, seed, ui)?);
    }
    let scores: Vec<f64> = seeds.iter().filter_map(|s| s.score).collect();
    let (m, s) = mean_std(&scores);
    let results = RunResults {
        format: RESULTS_FORMAT.into(),
        algo: spec.algo.clone(),
        label: spec.label.clone(),
        env: spec.env.clone(),
        preset: spec.preset.clone(),
        schedule: proto.schedule.clone(),
        seeds,
        score_mean: m,
        score_std: s,
    };
    write_atomic(
        &spec.out.join("results.json"),
        &serde_json::to_string_pretty(&results).expect("json"),
    )?;
    let mut csv = String::from(
        "seed,stage,J,ratio,kappa,recon_return,offline_return,data_return,act_ms_per_1000,wall_s\n",
    );
    for s in &results.seeds {
        if let Some(p) = &s.pi0 {
            csv += &format!("{},0,{},1,,,,,,{}\n", s.seed, p.j0, p.wall_s);
        }
        for st in &s.stages {
            let opt = |v: Option<&f64>| v.map(|x| x.to_string()).unwrap_or_default();
            csv += &format!(
                "{},{},{},{},{},{},{},{},{},{}\n",
                s.seed,
                st.stage,
                st.j,
                st.ratio,
                opt(st.report.get("kappa")),
                opt(st.variants.get("recon")),
                opt(st.variants.get("offline")),
                st.data_return,
                st.act_ms_per_1000,
                st.wall_s
            );
        }
    }
    write_atomic(&spec.out.join("stages.csv"), &csv)?;
    Ok(results)
}

fn staged(spec: &RunSpec, schedule: &Schedule, stage: usize, seed: u64) -> Result<StagedEnv> {
    let env = serl_envs::make(&spec.env)?;
    let chain = schedule.build(env.as_ref(), seed)?;
    Ok(StagedEnv::new(env, chain, stage, seed)?)
}

fn run_seed(
    zoo: &Zoo,
    spec: &RunSpec,
    proto: &ProtocolConfig,
    schedule: &Schedule,
    n_stages: usize,
    seed: u64,
    ui: &mut dyn FnMut(Event),
) -> Result<SeedState> {
    let dir = spec.out.join(format!("seed-{seed}"));
    std::fs::create_dir_all(&dir).map_err(io(format!("creating {}", dir.display())))?;
    let state_path = dir.join("state.json");
    let mut state: SeedState = match std::fs::read_to_string(&state_path) {
        Ok(t) => serde_json::from_str(&t).map_err(|e| ZooError::RunFolder {
            path: state_path.display().to_string(),
            message: format!("corrupt progress file ({e}); delete the seed folder to redo it"),
        })?,
        Err(_) => SeedState {
            seed,
            ..SeedState::default()
        },
    };
    let save =
        |s: &SeedState| write_atomic(&state_path, &serde_json::to_string_pretty(s).expect("json"));
    let mut agent: Box<dyn Agent> = zoo.make(&spec.algo, &spec.config, &spec.env)?;
    // Phase 1: π_0 (cached by env, pretraining config and seed) and J_0.
    let pi0_dir = dir.join("pi0");
    let key = format!("{}-{:016x}-s{seed}", spec.env, fnv1a(&agent.pretrain_key()));
    let cache_dir = spec.cache.join(&key);
    if state.pi0.is_none() {
        ui(Event::Phase {
            seed,
            phase: "pretrain π_0",
        });
        let t0 = std::time::Instant::now();
        let (report, from_cache) = if cache_dir.join("done").is_file() {
            // A pretraining of this seed cut short before another run filled the cache.
            let _ = std::fs::remove_dir_all(dir.join("pi0-train"));
            agent.load_pretrained(&cache_dir, &spec.env)?;
            ui(Event::Message(format!(
                "seed {seed}: π_0 from the cache {}",
                cache_dir.display()
            )));
            (Report::new(), true)
        } else {
            // Trained in the run folder (an interrupted pretraining resumes from its checkpoint
            // there), then written under a name of this process and renamed into the cache
            // unless another run filled the entry meanwhile (runs of several methods may
            // pretrain in parallel).
            let train_dir = dir.join("pi0-train");
            let rep = agent.pretrain(&spec.env, seed, &train_dir, &mut |part, f| {
                ui(Event::Progress { part, fraction: f })
            })?;
            let tmp = spec
                .cache
                .join(format!("{key}.partial-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&tmp);
            agent.save_pretrained(&tmp)?;
            if train_dir.join("metrics.csv").is_file() {
                std::fs::copy(train_dir.join("metrics.csv"), tmp.join("metrics.csv"))
                    .map_err(io("writing the π_0 cache"))?;
            }
            std::fs::write(tmp.join("done"), agent.pretrain_key())
                .map_err(io("writing the π_0 cache"))?;
            if cache_dir.join("done").is_file() {
                let _ = std::fs::remove_dir_all(&tmp);
            } else {
                let _ = std::fs::remove_dir_all(&cache_dir);
                std::fs::rename(&tmp, &cache_dir).map_err(io("filling the π_0 cache"))?;
            }
            let _ = std::fs::remove_dir_all(&train_dir);
            (rep, false)
        };
        agent.save_pretrained(&pi0_dir)?;
        // π_0's training curve travels with the cache entry into the run folder.
        if cache_dir.join("metrics.csv").is_file() {
            let _ = std::fs::copy(cache_dir.join("metrics.csv"), dir.join("pi0-metrics.csv"));
        }
        let mut env = staged(spec, schedule, 0, seed)?;
        let returns = evaluate(
            &mut env,
            proto.eval_episodes,
            1_000_000 + seed * 1000,
            &|o| agent.act(o),
        )?;
        let (j0, j0_std) = mean_std(&returns);
        ui(Event::Message(format!(
            "seed {seed}: J_0(π_0) = {j0:.1} ± {j0_std:.1}"
        )));
        state.pi0 = Some(Pi0Result {
            j0,
            j0_std,
            report,
            from_cache,
            wall_s: t0.elapsed().as_secs_f64(),
        });
        save(&state)?;
    } else {
        agent.load_pretrained(&pi0_dir, &spec.env)?;
    }
    let j0 = state.pi0.as_ref().map_or(0.0, |p| p.j0);
    // The policy in memory is π_k; restore π_n before each stage's first phase that needs it.
    let mut loaded = 0usize;
    for n in 0..n_stages {
        let policy_dir = |k: usize| dir.join(format!("policy-stage-{k}"));
        let restore = |agent: &mut Box<dyn Agent>, loaded: &mut usize, k: usize| -> Result<()> {
            if *loaded != k {
                if k == 0 {
                    agent.load_pretrained(&pi0_dir, &spec.env)?;
                } else {
                    agent.load(&policy_dir(k))?;
                }
                *loaded = k;
            }
            Ok(())
        };
        if state.stages.len() > n {
            continue; // evaluated already
        }
        let t0 = std::time::Instant::now();
        // Phase 2: D_n.
        let data_path = dir.join(format!("data-{n}.npz"));
        let data = if state.data_done.contains(&n) {
            Dataset::load(&data_path)?
        } else {
            restore(&mut agent, &mut loaded, n)?;
            ui(Event::Phase {
                seed,
                phase: &format!("stage {}: collect D_{n}", n + 1),
            });
            let mut env = staged(spec, schedule, n, seed)?;
            let mut err = None;
            let d = Dataset::collect(
                &mut env,
                proto.trajectories,
                500_000 + seed * 1000 + n as u64 * 100,
                &mut |o| {
                    let v = o.as_vector().unwrap_or(&[]);
                    match agent.act(v) {
                        Ok(a) => Action::Continuous(a),
                        Err(e) => {
                            err.get_or_insert(e);
                            Action::Continuous(vec![0.0; 0])
                        }
                    }
                },
            );
            if let Some(e) = err {
                return Err(e);
            }
            let d = d?;
            d.save(&data_path)?;
            state.data_done.push(n);
            save(&state)?;
            d
        };
        // Phase 3: adapt to S_{n+1} from D_n alone.
        if state.adapted.len() > n {
            restore(&mut agent, &mut loaded, n + 1)?;
        } else {
            restore(&mut agent, &mut loaded, n)?;
            ui(Event::Phase {
                seed,
                phase: &format!("stage {}: adapt", n + 1),
            });
            let j_n = if n == 0 { j0 } else { state.stages[n - 1].j };
            let info = StageInfo {
                n,
                j0,
                j_n,
                seed: seed.wrapping_mul(1000).wrapping_add(n as u64),
            };
            let report = agent.adapt(&data, &info, &mut |part, f| {
                ui(Event::Progress { part, fraction: f })
            })?;
            agent.save(&policy_dir(n + 1))?;
            loaded = n + 1;
            state.adapted.push(report);
            save(&state)?;
        }
        // Phase 4: evaluate π_{n+1} in M_{n+1}.
        ui(Event::Phase {
            seed,
            phase: &format!("stage {}: evaluate", n + 1),
        });
        let mut env = staged(spec, schedule, n + 1, seed)?;
        let eval_seed = 1_000_000 + seed * 1000 + (n as u64 + 1) * 100;
        let (returns, act_ms_per_1000) =
            evaluate_timed(&mut env, proto.eval_episodes, eval_seed, &|o| agent.act(o))?;
        let (j, j_std) = mean_std(&returns);
        let mut variants = std::collections::BTreeMap::new();
        for v in agent.variants() {
            // A component that cannot act is left out of the results, not fatal.
            let r = evaluate(&mut env, proto.eval_episodes, eval_seed, &|o| {
                agent.act_variant(v, o)
            });
            match r {
                Ok(r) => {
                    variants.insert(v.to_string(), mean_std(&r).0);
                }
                Err(e) => {
                    ui(Event::Message(format!(
                        "seed {seed}: π^{v} not evaluated: {e}"
                    )));
                }
            }
        }
        let result = StageResult {
            stage: n + 1,
            j,
            j_std,
            // J_0 = 0 leaves the ratio undefined; 0 keeps the files readable.
            ratio: if j0 != 0.0 { j / j0 } else { 0.0 },
            variants,
            report: state.adapted[n].clone(),
            data_return: data.mean_return(),
            act_ms_per_1000,
            wall_s: t0.elapsed().as_secs_f64(),
        };
        ui(Event::Message(format!(
            "seed {seed}: stage {} J = {j:.1} ({:.1} % of J_0){}",
            n + 1,
            100.0 * result.ratio,
            result
                .report
                .get("kappa")
                .map(|k| format!(", κ = {k:.3}"))
                .unwrap_or_default()
        )));
        state.stages.push(result);
        save(&state)?;
    }
    let ratios: Vec<f64> = state
        .stages
        .iter()
        .take(n_stages)
        .map(|s| s.ratio)
        .collect();
    state.score = Some(100.0 * ratios.iter().sum::<f64>() / ratios.len().max(1) as f64);
    save(&state)?;
    Ok(state)
}

/// Reads a run folder's `results.json`.
pub fn load_results(dir: &Path) -> Result<RunResults> {
    let path = dir.join("results.json");
    let text = std::fs::read_to_string(&path).map_err(|e| ZooError::RunFolder {
        path: dir.display().to_string(),
        message: format!("no results.json ({e}); is the run finished?"),
    })?;
    let r: RunResults = serde_json::from_str(&text).map_err(|e| ZooError::RunFolder {
        path: path.display().to_string(),
        message: format!("corrupt results ({e})"),
    })?;
    if r.format != RESULTS_FORMAT {
        return Err(ZooError::RunFolder {
            path: path.display().to_string(),
            message: format!("format {}, expected {RESULTS_FORMAT}", r.format),
        });
    }
    Ok(r)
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
