//! The main job: `serl-bench --algo lapse --env hopper` runs the SERL protocol (pretrain π_0,
//! then collect → adapt → evaluate per stage) with progress bars, writes the run folder
//! (config.toml, results.json, stages.csv, checkpoints, PNG plots), and resumes it when started
//! again with the same `--out`. `serl-bench report DIR…` tabulates finished runs (Table 1 style).
use crate::plot::{self, Series};
use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serl_zoo::protocol::{self, Event, RunResults, RunSpec};
use serl_zoo::{Method, Zoo};
use std::path::{Path, PathBuf};

#[derive(Args, Debug, Default)]
pub struct RunArgs {
    /// Algorithm (`serl-bench list algos`): lapse, offline, …
    #[arg(long)]
    pub algo: Option<String>,
    /// Environment id or alias (`serl-bench env list`).
    #[arg(long, default_value = "hopper")]
    pub env: String,
    /// Seeds, comma-separated: 0,1,2.
    #[arg(long, default_value = "0", value_delimiter = ',')]
    pub seeds: Vec<u64>,
    /// Number of evolutions to run (default: all of the schedule's).
    #[arg(long)]
    pub stages: Option<usize>,
    /// Schedule: paper, paper-15, official, or a TOML file.
    #[arg(long)]
    pub schedule: Option<String>,
    /// Budgets: `paper` (the paper's) or `quick` (a few minutes, for smoke runs).
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Run folder (default: runs/<algo>-<env>-<UTC timestamp>). An existing folder is resumed.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A TOML file merged over the preset ([protocol], [pretrain], [<algo>] tables).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Overrides, e.g. --set lapse.recon.iterations=2000 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// π_0 cache folder (default $SERL_BENCH_CACHE or ~/.cache/serl-bench/pi0).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Only pretrain π_0 into the cache (or find it there) and stop: what a sweep's
    /// pretraining job on a cluster runs.
    #[arg(long)]
    pub pretrain_only: bool,
    /// The methods' own switches given on the command line (`--no-recon`, `--fixed-kappa 0.5`),
    /// as (flag, value); filled from the flags the registered methods declare.
    #[arg(skip)]
    pub ablations: Vec<(String, Option<String>)>,
}

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// Run folders (each with results.json), or sweep folders (their finished runs).
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Also draw the comparison as a bar chart PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write Table 1 (paper's column order, best per row in bold, paper's values, Overall row) to
    /// FILE (default docs/results/table1.md) and a Figure 2 style plot per task beside it.
    #[arg(long, value_name = "FILE", num_args = 0..=1, default_missing_value = "docs/results/table1.md")]
    pub table1: Option<PathBuf>,
}

/// UTC `YYYYMMDD-HHMMSS` (civil-from-days, Howard Hinnant's algorithm).
fn timestamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// The run `a` asks for, checked before any work: the algorithm, the env, the method's switches
/// and the resolved config (preset, `--config`, `--set`) against the method's schema.
pub fn prepare(zoo: &Zoo, a: &RunArgs) -> Result<RunSpec> {
    let Some(algo) = a.algo.as_deref() else {
        bail!(
            "give an algorithm: `serl-bench --algo {} --env hopper` (algorithms: {}), or a subcommand (`serl-bench --help`)",
            zoo.names().first().copied().unwrap_or("NAME"),
            zoo.names().join(", ")
        );
    };
    zoo.get(algo)?;
    let env = serl_envs::spec(&a.env)?.id.to_string();
    let mut sets = Vec::new();
    if let Some(s) = &a.schedule {
        sets.push(format!("protocol.schedule={}", toml_str(s)));
    }
    if let Some(n) = a.stages {
        sets.push(format!("protocol.stages={n}"));
    }
    sets.extend(ablations(zoo, algo, &a.ablations)?);
    sets.extend(a.sets.iter().cloned());
    let file = match &a.config {
        Some(p) => {
            Some(std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?)
        }
        None => None,
    };
    let config = zoo.resolve(algo, &a.preset, file.as_deref(), &sets)?;
    let label = zoo.label(algo, &a.preset, &config)?;
    let short = env.split('-').next().unwrap_or(&env).to_lowercase();
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/{algo}-{short}-{}", timestamp())));
    Ok(RunSpec {
        algo: algo.to_string(),
        label,
        env,
        seeds: a.seeds.clone(),
        preset: a.preset.clone(),
        config,
        out,
        cache: a.cache.clone().unwrap_or_else(protocol::default_cache),
    })
}

/// Runs the protocol for `a` with the algorithms of `zoo`.
pub fn run(zoo: &Zoo, a: &RunArgs) -> Result<()> {
    let spec = prepare(zoo, a)?;
    if a.pretrain_only {
        return pretrain(zoo, &spec);
    }
    let (out, algo) = (spec.out.clone(), spec.algo.clone());
    let algo = algo.as_str();
    println!("run folder: {}", out.display());
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {msg:<32} {wide_bar} {percent:>3}% ({eta} left)",
        )
        .expect("template"),
    );
    let t0 = std::time::Instant::now();
    let (mut phase_msg, mut last_part) = (String::new(), String::new());
    let results = protocol::run(zoo, &spec, &mut |e| match e {
        Event::Phase { seed, phase } => {
            bar.reset();
            phase_msg = format!("seed {seed}: {phase}");
            last_part.clear();
            bar.set_message(phase_msg.clone());
        }
        Event::Progress { part, fraction } => {
            if part != last_part {
                // A new part of the phase (reconstruction, then offline): restart the bar's ETA.
                bar.reset();
                last_part = part.to_string();
                bar.set_message(format!("{phase_msg} ({part})"));
            }
            bar.set_position((fraction.clamp(0.0, 1.0) * 1000.0) as u64)
        }
        Event::Message(m) if bar.is_hidden() => eprintln!("{m}"),
        Event::Message(m) => bar.println(m),
    })?;
    bar.finish_and_clear();
    plots(&out, &results, zoo.get(algo)?)?;
    println!(
        "{} on {}: normalised score {:.1} ± {:.1} over {} seed(s) in {:.1} min — {}",
        results.label,
        results.env,
        results.score_mean,
        results.score_std,
        results.seeds.len(),
        t0.elapsed().as_secs_f64() / 60.0,
        out.join("results.json").display()
    );
    Ok(())
}

/// `--pretrain-only`: π_0 of every seed into the cache, one line per seed.
fn pretrain(zoo: &Zoo, spec: &RunSpec) -> Result<()> {
    let mut say = |e: Event| match e {
        Event::Message(m) => eprintln!("{m}"),
        Event::Phase { seed, phase } => eprintln!("seed {seed}: {phase}"),
        Event::Progress { .. } => {}
    };
    let cached = protocol::pretrain(zoo, spec, &mut say)?;
    for (seed, hit) in spec.seeds.iter().zip(cached) {
        let how = if hit {
            "was in the cache"
        } else {
            "pretrained"
        };
        println!("seed {seed}: π_0 {how} ({})", spec.cache.display());
    }
    Ok(())
}

fn toml_str(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
}

/// Mean ± std over seeds per stage of `f`.
fn per_stage(
    r: &RunResults,
    name: &str,
    f: &dyn Fn(usize, &protocol::SeedState) -> Option<f64>,
) -> Option<Series> {
    let stages = r.seeds.iter().map(|s| s.stages.len()).max().unwrap_or(0);
    let (mut pts, mut band) = (Vec::new(), Vec::new());
    for k in 0..=stages {
        let v: Vec<f64> = r
            .seeds
            .iter()
            .filter_map(|s| f(k, s))
            .filter(|x| x.is_finite())
            .collect();
        let Some((m, sd)) = plot::mean_std(&v) else {
            continue;
        };
        pts.push((k as f64, m));
        band.push((k as f64, m - sd, m + sd));
    }
    (!pts.is_empty()).then(|| Series {
        name: name.into(),
        points: pts,
        band: (r.seeds.len() > 1).then_some(band),
    })
}

/// The config assignments of the method's switches given on the command line, in the order the
/// method declares them; a switch of another method is refused. (The run's label is read off the
/// resolved config: [`Zoo::label`].)
fn ablations(zoo: &Zoo, algo: &str, given: &[(String, Option<String>)]) -> Result<Vec<String>> {
    let method = zoo.get(algo)?;
    for (flag, _) in given {
        if method.find_ablation(flag).is_none() {
            let owners: Vec<&str> = zoo
                .entries()
                .filter(|m| m.find_ablation(flag).is_some())
                .map(|m| m.name.as_str())
                .collect();
            if owners.is_empty() {
                let own: Vec<&str> = method.ablations.iter().map(|a| a.flag).collect();
                bail!(
                    "unknown switch --{flag}{}; {algo}'s switches: {}",
                    serl_envs::error::closest(flag, own.clone())
                        .map(|s| format!(" (did you mean --{s}?)"))
                        .unwrap_or_default(),
                    own.iter()
                        .map(|f| format!("--{f}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                );
            }
            bail!(
                "--{flag} is an ablation of {}, not of {algo}",
                owners.join(" and ")
            );
        }
    }
    let mut sets = Vec::new();
    for ab in &method.ablations {
        if let Some((_, value)) = given.iter().find(|(f, _)| f == ab.flag) {
            sets.extend(ab.assignments(value.as_deref()));
        }
    }
    Ok(sets)
}

/// Per-stage series of a run: J (mean ± std over seeds) at stage k of `f`.
fn stage_series(
    r: &RunResults,
    name: &str,
    f: &dyn Fn(&protocol::StageResult) -> Option<f64>,
) -> Option<Series> {
    per_stage(r, name, &|k, s| {
        if k == 0 {
            None
        } else {
            s.stages.get(k - 1).and_then(f)
        }
    })
}

/// returns.png (J per stage with the component policies' returns, Figure 2 and 4 style) and the
/// charts the method declares (e.g. κ per stage).
fn plots(out: &Path, r: &RunResults, method: &Method) -> Result<()> {
    let j = |k: usize, s: &protocol::SeedState| {
        if k == 0 {
            s.pi0.as_ref().map(|p| p.j0)
        } else {
            s.stages.get(k - 1).map(|st| st.j)
        }
    };
    let mut series: Vec<Series> = per_stage(r, &format!("{} π_n", r.label), &j)
        .into_iter()
        .collect();
    let declared: Vec<&str> = method.variants.iter().map(|v| v.name).collect();
    for v in r.variants(&declared) {
        series.extend(stage_series(r, &format!("π^{v}_n"), &|st| {
            st.variants.get(&v).copied()
        }));
    }
    plot::line_chart(
        &out.join("returns.png"),
        &format!("{}: return per stage ({})", r.env, r.label),
        "stage n",
        "J_n (mean over evaluation episodes)",
        &series,
    )?;
    for chart in &method.charts {
        let drawn: Vec<Series> = chart
            .series
            .iter()
            .filter_map(|(key, name)| stage_series(r, name, &|st| st.report.get(*key).copied()))
            .collect();
        if !drawn.is_empty() {
            plot::line_chart(
                &out.join(chart.file),
                &format!("{}: {} ({})", r.env, chart.title, r.label),
                "stage n",
                chart.y_label,
                &drawn,
            )?;
        }
    }
    Ok(())
}

/// `serl-bench report`: the Table 1 style Markdown table of normalised scores.
pub fn report(zoo: &Zoo, a: &ReportArgs) -> Result<()> {
    let runs = expand_sweeps(&a.runs)?;
    let table = serl_zoo::report::score_table(&runs, zoo)?;
    for m in &table.merged {
        eprintln!("note: {m}");
    }
    let paper = serl_zoo::report::references(serl_zoo::report::PAPER_TABLE1)?;
    print!("{}", table.markdown(&paper));
    if let Some(f) = &a.table1 {
        table1(&table, &paper, f, &runs)?;
    }
    if let Some(p) = &a.plot {
        let groups: Vec<plot::BarGroup> = table
            .envs
            .iter()
            .map(|e| {
                let bars = table
                    .labels
                    .iter()
                    .filter_map(|l| table.stat(e, l).map(|(m, s, _)| (l.clone(), m, s)))
                    .collect();
                (e.clone(), bars)
            })
            .collect();
        plot::bar_chart(p, "Normalised retained performance (%)", "score", &groups)?;
        println!("{}", p.display());
    }
    Ok(())
}

/// The run folders given, a sweep folder (with `sweep.json`) standing for its finished runs.
fn expand_sweeps(given: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in given {
        if !p.join("sweep.json").is_file() {
            out.push(p.clone());
            continue;
        }
        let mut runs: Vec<PathBuf> = std::fs::read_dir(p)
            .with_context(|| format!("reading the sweep folder {}", p.display()))?
            .flatten()
            .map(|e| e.path())
            .filter(|d| d.join("results.json").is_file())
            .collect();
        if runs.is_empty() {
            bail!("the sweep folder {} has no finished run yet", p.display());
        }
        runs.sort();
        out.extend(runs);
    }
    Ok(out)
}

/// `--table1 FILE`: the Markdown table and `FILE`'s stem `-<task>.png` per task: J_n/J_0 per
/// stage, one line per method (Figure 2, normalised so that seeds with different J_0 average).
fn table1(
    table: &serl_zoo::report::ScoreTable,
    paper: &serl_zoo::report::References,
    file: &Path,
    runs: &[PathBuf],
) -> Result<()> {
    let dir = file
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let stem = file
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("table1");
    let mut text = format!(
        "# Table 1 (MuJoCo half) — regenerated by `serl-bench report … --table1`\n\nFrom {} run folder(s).\n\n",
        runs.len()
    );
    text += &table.table1_markdown(paper);
    for env in &table.envs {
        let series: Vec<Series> = table
            .table1_labels()
            .iter()
            .filter_map(|l| {
                let v = table.stage_means(env, l)?;
                let points = std::iter::once((0.0, 100.0))
                    .chain(v.iter().enumerate().map(|(i, x)| ((i + 1) as f64, *x)))
                    .collect();
                Some(Series {
                    name: l.clone(),
                    points,
                    band: None,
                })
            })
            .collect();
        if series.is_empty() {
            continue;
        }
        let short = env.split('-').next().unwrap_or(env).to_lowercase();
        let png = dir.join(format!("{stem}-{short}.png"));
        plot::line_chart(
            &png,
            &format!("{env}: return per stage"),
            "stage n",
            "J_n / J_0 (%), mean over seeds",
            &series,
        )?;
        text += &format!(
            "\n![{env}]({})\n",
            png.file_name().unwrap_or_default().to_string_lossy()
        );
    }
    std::fs::write(file, text).with_context(|| format!("writing {}", file.display()))?;
    println!("{}", file.display());
    Ok(())
}

/// `serl-bench list algos`.
pub fn list_algos(zoo: &Zoo) {
    for e in zoo.entries() {
        let flags: Vec<String> = e
            .ablations
            .iter()
            .map(|a| format!("--{}", a.flag))
            .collect();
        println!("  {:<10} {}", e.name, e.description);
        if !flags.is_empty() {
            println!("  {:<10} switches: {}", "", flags.join(" "));
        }
    }
    println!("(serl-bench describe NAME lists a method's options with their defaults)");
}
