//! `serl-bench sweep SPEC.toml [--jobs N]`: a grid of protocol runs (methods × tasks × seeds, each
//! with its preset, switches and `--set`s) on this machine's cores. Every cell is one
//! `serl-bench --algo … --env … --seeds S --out DIR` child process with its own run folder, so a
//! sweep resumes exactly as its runs do: a rerun skips finished cells (results.json present) and
//! resumes interrupted ones. Each distinct π_0 (cache entry) is pretrained once: the first cell
//! needing it runs alone, the others wait for its cache entry (the cache's file lock guards the
//! same across sweeps and processes). The whole spec is checked — methods, tasks, switches,
//! configs — before anything starts.
//!
//! A spec:
//! ```toml
//! preset = "paper"                       # default preset of every run
//! envs = ["hopper", "walker2d"]          # default tasks
//! seeds = [0, 1, 2]                      # default seeds
//! # stages = 2, schedule = "paper", set = ["protocol.eval_episodes=5"], cache = "DIR", out = "DIR"
//!
//! [[run]]
//! algo = "lapse"
//!
//! [[run]]
//! algo = "lapse"
//! switches = ["no-offline"]              # a method's switches; `fixed-kappa=0.5` gives a value
//! name = "lapse-no-offline"              # default: algo and switches joined by `-`
//! # set = […], envs = […], seeds = […], preset = "quick" override the defaults for this run
//! ```
use super::run_cmd::{self, RunArgs};
use super::slurm;
use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use serl_zoo::Zoo;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub action: Option<SweepAction>,
    /// The sweep spec (TOML: defaults, then one `[[run]]` table per method setting).
    #[arg(required = true)]
    pub spec: Option<PathBuf>,
    /// Concurrent runs (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Sweep folder (default: the spec's `out`, else runs/sweep-<spec file name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// π_0 cache folder (default: the spec's `cache`, else the runs' default).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Check the spec and list the cells with their state and command (with --slurm: print the
    /// batch scripts and the sbatch commands), run and submit nothing.
    #[arg(long)]
    pub dry_run: bool,
    #[command(flatten)]
    pub slurm: slurm::SlurmOptions,
}

/// What to do with a sweep folder.
#[derive(clap::Subcommand, Debug)]
pub enum SweepAction {
    /// Done / running / queued / failed per run of a sweep folder (run folders, squeue).
    Status {
        /// The sweep folder.
        dir: PathBuf,
    },
    /// Resubmit to Slurm what failed or was cancelled in a sweep folder submitted with --slurm
    /// (an interrupted run resumes from its last phase).
    Resume {
        /// The sweep folder.
        dir: PathBuf,
    },
}

/// The spec file.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct Spec {
    out: Option<PathBuf>,
    cache: Option<PathBuf>,
    jobs: Option<usize>,
    #[serde(default = "paper")]
    preset: String,
    #[serde(default)]
    envs: Vec<String>,
    #[serde(default)]
    seeds: Vec<u64>,
    stages: Option<usize>,
    schedule: Option<String>,
    #[serde(default)]
    set: Vec<String>,
    #[serde(default)]
    run: Vec<RunEntry>,
}

fn paper() -> String {
    "paper".into()
}

/// One `[[run]]`: a method with its settings, over the spec's (or its own) tasks and seeds.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct RunEntry {
    algo: String,
    name: Option<String>,
    #[serde(default)]
    switches: Vec<String>,
    #[serde(default)]
    set: Vec<String>,
    envs: Option<Vec<String>>,
    seeds: Option<Vec<u64>>,
    preset: Option<String>,
}

/// One run of the grid: its folder name and the command-line arguments that make it.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
struct Cell {
    name: String,
    /// The `[[run]]` it comes from (its `name`, or the name made from its method and switches).
    #[serde(skip)]
    run: String,
    args: Vec<String>,
    /// The π_0 cache entry folder it needs (cells with equal entries pretrain once).
    #[serde(skip)]
    pi0: PathBuf,
}

/// `sweep.json` in the sweep folder: every cell ever run there with its arguments.
const STATE_FILE: &str = "sweep.json";
const STATE_FORMAT: &str = "serl-bench/sweep/1";

pub fn run(zoo: &Zoo, a: &SweepArgs) -> Result<()> {
    match &a.action {
        Some(SweepAction::Status { dir }) => return status(dir),
        Some(SweepAction::Resume { dir }) => return slurm::resume(dir),
        None => {}
    }
    let spec_path = a.spec.as_ref().context("give a sweep spec")?;
    let text = std::fs::read_to_string(spec_path)
        .with_context(|| format!("reading the sweep spec {}", spec_path.display()))?;
    let spec: Spec =
        toml::from_str(&text).with_context(|| format!("sweep spec {}", spec_path.display()))?;
    let stem = spec_path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("spec");
    let out = (a.out.clone().or(spec.out.clone()))
        .unwrap_or_else(|| PathBuf::from(format!("runs/sweep-{stem}")));
    let cache =
        (a.cache.clone().or(spec.cache.clone())).unwrap_or_else(serl_zoo::protocol::default_cache);
    let cells = cells(zoo, &spec, &out, &cache)?;
    check_folder(&out, &cells)?;
    let jobs = a.jobs.or(spec.jobs).unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    if a.slurm.slurm {
        let tasks: Vec<slurm::Task> = cells
            .iter()
            .map(|c| slurm::Task {
                name: &c.name,
                args: &c.args,
                pi0: &c.pi0,
            })
            .collect();
        if !a.dry_run {
            std::fs::create_dir_all(out.join("logs"))
                .with_context(|| format!("creating {}", out.display()))?;
        }
        slurm::submit(&out, &tasks, &a.slurm, a.dry_run)?;
        if !a.dry_run {
            save_state(&out, &cells)?;
        }
        return Ok(());
    }
    if a.dry_run {
        for c in &cells {
            println!("{:<9} {}  {}", state(&out, c), c.name, c.args.join(" "));
        }
        return Ok(());
    }
    std::fs::create_dir_all(out.join("logs"))
        .with_context(|| format!("creating {}", out.display()))?;
    save_state(&out, &cells)?;
    println!(
        "sweep folder: {} ({} runs, {jobs} at a time)",
        out.display(),
        cells.len()
    );
    let failed = execute(&out, &cells, jobs)?;
    if let Some(table) = grid_table(&out, &cells, zoo)? {
        let paper = serl_zoo::report::references(serl_zoo::report::PAPER_TABLE1)?;
        print!("{}", table.markdown(&paper));
    }
    if !failed.is_empty() {
        bail!(
            "{} of {} runs failed: {} (logs in {}; rerun the sweep to retry them)",
            failed.len(),
            cells.len(),
            failed.join(", "),
            out.join("logs").display()
        );
    }
    Ok(())
}

/// The grid of `spec`, every cell checked as `serl-bench` would check it (method, task,
/// switches, resolved config), with the π_0 cache entry it needs.
fn cells(zoo: &Zoo, spec: &Spec, out: &Path, cache: &Path) -> Result<Vec<Cell>> {
    if spec.run.is_empty() {
        bail!("the sweep spec has no [[run]] table: nothing to run");
    }
    let mut cells: Vec<Cell> = Vec::new();
    for (i, r) in spec.run.iter().enumerate() {
        let ctx = || format!("[[run]] #{} ({})", i + 1, r.algo);
        let envs = r.envs.as_ref().unwrap_or(&spec.envs);
        let seeds = r.seeds.as_ref().unwrap_or(&spec.seeds);
        if envs.is_empty() || seeds.is_empty() {
            bail!(
                "{}: no envs or no seeds (give them in the spec or the run)",
                ctx()
            );
        }
        let switches = switches(&r.switches).with_context(ctx)?;
        let run_name = r.name.clone().unwrap_or_else(|| {
            std::iter::once(r.algo.as_str())
                .chain(r.switches.iter().map(|s| s.as_str()))
                .collect::<Vec<_>>()
                .join("-")
                .replace('=', "")
        });
        for env in envs {
            let id = serl_envs::spec(env).with_context(ctx)?.id;
            let short = id.split('-').next().unwrap_or(id).to_lowercase();
            for &seed in seeds {
                let name = format!("{run_name}-{short}-s{seed}");
                let run = RunArgs {
                    algo: Some(r.algo.clone()),
                    env: id.to_string(),
                    seeds: vec![seed],
                    stages: spec.stages,
                    schedule: spec.schedule.clone(),
                    preset: r.preset.clone().unwrap_or_else(|| spec.preset.clone()),
                    out: Some(out.join(&name)),
                    config: None,
                    sets: spec.set.iter().chain(&r.set).cloned().collect(),
                    cache: Some(cache.to_path_buf()),
                    ablations: switches.clone(),
                    pretrain_only: false,
                };
                let prepared = run_cmd::prepare(zoo, &run).with_context(ctx)?;
                let agent = zoo
                    .make(&r.algo, &prepared.config, &prepared.env)
                    .with_context(ctx)?;
                let (_, pi0) = serl_zoo::protocol::pi0_cache::entry(&prepared, &*agent, seed);
                if cells.iter().any(|c| c.name == name) {
                    bail!(
                        "{}: a second run named `{name}` (give each [[run]] its own `name`)",
                        ctx()
                    );
                }
                cells.push(Cell {
                    args: arguments(&run),
                    name,
                    run: run_name.clone(),
                    pi0,
                });
            }
        }
    }
    Ok(cells)
}

/// The score table of the grid's finished runs, each under its method's label
/// ([`serl_zoo::report::load_labelled`]); where runs of two `[[run]]`s (say two `set` variants of
/// one method) would share a label on a task, each is shown as `label [run]` instead. None when no
/// run has finished.
fn grid_table(
    out: &Path,
    cells: &[Cell],
    zoo: &Zoo,
) -> Result<Option<serl_zoo::report::ScoreTable>> {
    let mut runs = Vec::new();
    for c in cells {
        let dir = out.join(&c.name);
        if dir.join("results.json").is_file() {
            let r = serl_zoo::report::load_labelled(&dir, zoo)?;
            runs.push((c, r, dir));
        }
    }
    if runs.is_empty() {
        return Ok(None);
    }
    let shared: Vec<bool> = runs
        .iter()
        .map(|(c, r, _)| {
            runs.iter()
                .any(|(o, q, _)| o.run != c.run && q.env == r.env && q.label == r.label)
        })
        .collect();
    let mut table = serl_zoo::report::ScoreTable::default();
    for ((c, mut r, dir), shared) in runs.into_iter().zip(shared) {
        if shared {
            r.label = format!("{} [{}]", r.label, c.run);
        }
        table.add(&dir, &r)?;
    }
    Ok(Some(table))
}

/// `["no-offline", "fixed-kappa=0.5"]` as (flag, value) pairs.
fn switches(given: &[String]) -> Result<Vec<(String, Option<String>)>> {
    given
        .iter()
        .map(|s| {
            let s = s.trim_start_matches("--");
            if s.is_empty() {
                bail!("an empty switch");
            }
            Ok(match s.split_once('=') {
                Some((f, v)) => (f.to_string(), Some(v.to_string())),
                None => (s.to_string(), None),
            })
        })
        .collect()
}

/// The command line of a cell (without the program).
fn arguments(r: &RunArgs) -> Vec<String> {
    let mut v: Vec<String> = vec![
        "--algo".into(),
        r.algo.clone().unwrap_or_default(),
        "--env".into(),
        r.env.clone(),
        "--seeds".into(),
        r.seeds
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(","),
        "--preset".into(),
        r.preset.clone(),
    ];
    if let Some(n) = r.stages {
        v.extend(["--stages".into(), n.to_string()]);
    }
    if let Some(s) = &r.schedule {
        v.extend(["--schedule".into(), s.clone()]);
    }
    for (flag, value) in &r.ablations {
        v.push(format!("--{flag}"));
        v.extend(value.clone());
    }
    for s in &r.sets {
        v.extend(["--set".into(), s.clone()]);
    }
    for (k, p) in [("--out", &r.out), ("--cache", &r.cache)] {
        if let Some(p) = p {
            v.extend([k.into(), p.display().to_string()]);
        }
    }
    v
}

/// The cells recorded in `out/sweep.json` (None when the folder has none yet).
fn read_state(out: &Path) -> Result<Option<Vec<Cell>>> {
    let path = out.join(STATE_FILE);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(None);
    };
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is corrupt", path.display()))?;
    if v["format"] != STATE_FORMAT {
        bail!(
            "{} is not a sweep file of this version ({})",
            path.display(),
            v["format"]
        );
    }
    serde_json::from_value(v["cells"].clone())
        .map(Some)
        .with_context(|| format!("{} is corrupt", path.display()))
}

/// Refuses a sweep folder in which a cell of the same name ran with other arguments.
fn check_folder(out: &Path, cells: &[Cell]) -> Result<()> {
    let old = read_state(out)?.unwrap_or_default();
    for c in cells {
        if let Some(o) = old.iter().find(|o| o.name == c.name)
            && o.args != c.args
        {
            bail!(
                "{} was made from another spec: run `{}` ran with\n  {}\nthis spec gives\n  {}\n(use another --out, or remove that run folder and its entry)",
                out.display(),
                c.name,
                o.args.join(" "),
                c.args.join(" ")
            );
        }
    }
    Ok(())
}

/// Writes `sweep.json`: the cells of earlier specs in this folder and this spec's.
fn save_state(out: &Path, cells: &[Cell]) -> Result<()> {
    let path = out.join(STATE_FILE);
    let mut all = read_state(out)?.unwrap_or_default();
    for c in cells {
        if !all.iter().any(|o| o.name == c.name) {
            all.push(c.clone());
        }
    }
    let v = serde_json::json!({ "format": STATE_FORMAT, "cells": all });
    std::fs::write(&path, serde_json::to_string_pretty(&v)?)
        .with_context(|| format!("writing {}", path.display()))
}

/// `done`, `partial` (an interrupted run to resume) or `todo`.
fn state(out: &Path, c: &Cell) -> &'static str {
    let dir = out.join(&c.name);
    if dir.join("results.json").is_file() {
        "done"
    } else if dir.is_dir() {
        "partial"
    } else {
        "todo"
    }
}

/// `sweep status DIR`: each run's state — done (results.json), running / queued (squeue), failed
/// (the exit its job left), partial or todo (never submitted) — and a count per state.
fn status(out: &Path) -> Result<()> {
    let cells = read_state(out)?
        .with_context(|| format!("{} is not a sweep folder (no {STATE_FILE})", out.display()))?;
    let jobs = if slurm::is_slurm_sweep(out) {
        slurm::job_states(out)?
    } else {
        Default::default()
    };
    let mut counts: std::collections::BTreeMap<&str, usize> = Default::default();
    for c in &cells {
        let (word, detail) = match (state(out, c), jobs.get(&c.name)) {
            ("done", _) => ("done", String::new()),
            (_, Some((slurm::JobState::Queued, id))) => ("queued", id.clone()),
            (_, Some((slurm::JobState::Running, id))) => ("running", id.clone()),
            (_, Some((slurm::JobState::Ended(how), id))) => ("failed", format!("{id}: {how}")),
            (s, None) => (s, String::new()),
        };
        *counts.entry(word).or_default() += 1;
        println!("{word:<8} {:<36} {detail}", c.name);
    }
    for (name, (st, id)) in jobs
        .iter()
        .filter(|(n, _)| !cells.iter().any(|c| &c.name == *n))
    {
        let word = match st {
            slurm::JobState::Queued => "queued".to_string(),
            slurm::JobState::Running => "running".to_string(),
            slurm::JobState::Ended(how) => format!("ended: {how}"),
        };
        println!("π_0 {name:<40} {word} ({id})");
    }
    let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    println!("{} runs: {}", cells.len(), summary.join(", "));
    Ok(())
}

/// What a running cell is doing, from its run folder: pretraining or the stage in progress.
fn activity(out: &Path, c: &Cell, since: Instant) -> String {
    let dir = out.join(&c.name);
    let stages = std::fs::read_dir(&dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("seed-"))
        .filter_map(|e| std::fs::read_to_string(e.path().join("state.json")).ok())
        .filter_map(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .map(|v| {
            (
                v["pi0"].is_null(),
                v["stages"].as_array().map_or(0, |s| s.len()),
            )
        })
        .next();
    let what = match stages {
        None | Some((true, _)) => "π_0".to_string(),
        Some((false, k)) => format!("stage {}", k + 1),
    };
    format!(
        "{:<36} {what:<8} {:>4} min",
        c.name,
        since.elapsed().as_secs() / 60
    )
}

/// Runs the unfinished cells, `jobs` at a time, a cell whose π_0 another running cell is
/// pretraining held back until that entry exists. Returns the names of the failed cells.
fn execute(out: &Path, cells: &[Cell], jobs: usize) -> Result<Vec<String>> {
    let exe = std::env::current_exe().context("locating the serl-bench executable")?;
    let cache_done = |c: &Cell| c.pi0.join("done").is_file();
    let mut pending: Vec<&Cell> = Vec::new();
    let mut finished = 0usize;
    for c in cells {
        match state(out, c) {
            "done" => finished += 1,
            _ => pending.push(c),
        }
    }
    let multi = MultiProgress::new();
    let total = multi.add(ProgressBar::new(cells.len() as u64));
    total.set_style(
        ProgressStyle::with_template("sweep [{elapsed_precise}] {wide_bar} {pos}/{len} runs")
            .expect("template"),
    );
    total.set_position(finished as u64);
    let say = |m: String| {
        if total.is_hidden() {
            eprintln!("{m}");
        } else {
            total.println(m);
        }
    };
    if finished > 0 {
        say(format!("{finished} run(s) already finished: skipped"));
    }
    let mut running: Vec<(&Cell, Child, Instant, ProgressBar)> = Vec::new();
    let mut failed = Vec::new();
    while !pending.is_empty() || !running.is_empty() {
        while running.len() < jobs {
            let free = pending
                .iter()
                .position(|c| cache_done(c) || !running.iter().any(|(r, ..)| r.pi0 == c.pi0));
            let Some(i) = free else { break };
            let c = pending.remove(i);
            let child = spawn(&exe, out, c)?;
            let bar = multi.add(ProgressBar::new_spinner());
            say(format!("start  {}", c.name));
            running.push((c, child, Instant::now(), bar));
        }
        std::thread::sleep(Duration::from_millis(500));
        let mut k = 0;
        while k < running.len() {
            let (c, child, since, bar) = &mut running[k];
            match child.try_wait().context("waiting for a run")? {
                None => {
                    bar.set_message(activity(out, c, *since));
                    bar.tick();
                    k += 1;
                }
                Some(status) => {
                    let mins = since.elapsed().as_secs_f64() / 60.0;
                    if status.success() {
                        say(format!("done   {} ({mins:.1} min)", c.name));
                    } else {
                        say(format!(
                            "FAILED {} ({status}; log {})",
                            c.name,
                            out.join("logs").join(format!("{}.log", c.name)).display()
                        ));
                        failed.push(c.name.clone());
                    }
                    bar.finish_and_clear();
                    multi.remove(bar);
                    total.inc(1);
                    running.remove(k);
                }
            }
        }
    }
    total.finish_and_clear();
    Ok(failed)
}

/// Starts a cell's run, its output appended to `logs/<name>.log`.
fn spawn(exe: &Path, out: &Path, c: &Cell) -> Result<Child> {
    let path = out.join("logs").join(format!("{}.log", c.name));
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))?;
    let err = log.try_clone().context("opening the run's log")?;
    Command::new(exe)
        .args(&c.args)
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .spawn()
        .with_context(|| format!("starting {}", c.name))
}
