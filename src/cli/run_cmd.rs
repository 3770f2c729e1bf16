//! The main job: `serl-bench --algo lapse --env hopper` runs the SERL protocol (pretrain π_0,
//! then collect → adapt → evaluate per stage) with progress bars, writes the run folder
//! (config.toml, results.json, stages.csv, checkpoints, PNG plots), and resumes it when started
//! again with the same `--out`. `serl-bench report DIR…` tabulates finished runs (Table 1 style).
use crate::plot::{self, Series};
use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serl_zoo::Zoo;
use serl_zoo::protocol::{self, Event, RunResults, RunSpec};
use std::collections::BTreeMap;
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
    /// Ablation: no reconstruction path (Lapse's κ = 0).
    #[arg(long)]
    pub no_recon: bool,
    /// Ablation: no offline policy (Lapse's κ = 1).
    #[arg(long)]
    pub no_offline: bool,
    /// Ablation: π_0 by plain PPO instead of Wocar-PPO.
    #[arg(long)]
    pub no_robust: bool,
    /// Ablation: a fixed κ instead of Eq. 9.
    #[arg(long)]
    pub fixed_kappa: Option<f64>,
    /// π_0 cache folder (default $SERL_BENCH_CACHE or ~/.cache/serl-bench/pi0).
    #[arg(long)]
    pub cache: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// Run folders (each with results.json).
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Also draw the comparison as a bar chart PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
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

/// Runs the protocol for `a` with the algorithms of `zoo`.
pub fn run(zoo: &Zoo, a: &RunArgs) -> Result<()> {
    let Some(algo) = a.algo.as_deref() else {
        bail!(
            "give an algorithm: `serl-bench --algo lapse --env hopper` (algorithms: {}), or a subcommand (`serl-bench --help`)",
            zoo.names().join(", ")
        );
    };
    zoo.get(algo)?;
    let env = serl_envs::spec(&a.env)?.id.to_string();
    let mut sets = Vec::new();
    let mut label = algo.to_string();
    if let Some(s) = &a.schedule {
        sets.push(format!("protocol.schedule={}", toml_str(s)));
    }
    if let Some(n) = a.stages {
        sets.push(format!("protocol.stages={n}"));
    }
    for (on, key, name) in [
        (a.no_recon, "lapse.no_recon=true", " --no-recon"),
        (a.no_offline, "lapse.no_offline=true", " --no-offline"),
        (a.no_robust, "pretrain.algo=\"ppo\"", " --no-robust"),
    ] {
        if on {
            if algo != "lapse" && key.starts_with("lapse.") {
                bail!("{} is an ablation of lapse, not of {algo}", name.trim());
            }
            sets.push(key.to_string());
            label += name;
        }
    }
    if let Some(k) = a.fixed_kappa {
        if algo != "lapse" {
            bail!("--fixed-kappa is an ablation of lapse, not of {algo}");
        }
        sets.push(format!("lapse.fixed_kappa={k}"));
        label += &format!(" --fixed-kappa {k}");
    }
    sets.extend(a.sets.iter().cloned());
    let file = match &a.config {
        Some(p) => {
            Some(std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?)
        }
        None => None,
    };
    let config = zoo.resolve(algo, &a.preset, file.as_deref(), &sets)?;
    let short = env.split('-').next().unwrap_or(&env).to_lowercase();
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/{algo}-{short}-{}", timestamp())));
    let spec = RunSpec {
        algo: algo.to_string(),
        label,
        env,
        seeds: a.seeds.clone(),
        preset: a.preset.clone(),
        config,
        out: out.clone(),
        cache: a.cache.clone().unwrap_or_else(protocol::default_cache),
    };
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
    plots(&out, &results)?;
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
        if v.is_empty() {
            continue;
        }
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        pts.push((k as f64, m));
        band.push((k as f64, m - sd, m + sd));
    }
    (!pts.is_empty()).then(|| Series {
        name: name.into(),
        points: pts,
        band: (r.seeds.len() > 1).then_some(band),
    })
}

/// returns.png (J per stage, Figure 2 style) and components.png (κ and the component returns,
/// Figure 4 style).
fn plots(out: &Path, r: &RunResults) -> Result<()> {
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
    for v in ["recon", "offline"] {
        let f = move |k: usize, s: &protocol::SeedState| {
            if k == 0 {
                None
            } else {
                s.stages
                    .get(k - 1)
                    .and_then(|st| st.variants.get(v).copied())
            }
        };
        series.extend(per_stage(r, &format!("π^{v}_n"), &f));
    }
    plot::line_chart(
        &out.join("returns.png"),
        &format!("{}: return per stage ({})", r.env, r.label),
        "stage n",
        "J_n (mean over evaluation episodes)",
        &series,
    )?;
    let kappa = |k: usize, s: &protocol::SeedState| {
        (k > 0)
            .then(|| {
                s.stages
                    .get(k - 1)
                    .and_then(|st| st.report.get("kappa").copied())
            })
            .flatten()
    };
    if let Some(ks) = per_stage(r, "κ_n", &kappa) {
        plot::line_chart(
            &out.join("kappa.png"),
            &format!("{}: adaptive weight κ per stage ({})", r.env, r.label),
            "stage n",
            "κ_n",
            &[ks],
        )?;
    }
    Ok(())
}

/// `serl-bench report`: the Table 1 style Markdown table of normalised scores.
pub fn report(a: &ReportArgs) -> Result<()> {
    let mut cells: BTreeMap<(String, String), Vec<f64>> = BTreeMap::new();
    let (mut envs, mut labels) = (Vec::new(), Vec::new());
    for d in &a.runs {
        let r = protocol::load_results(d)?;
        if !envs.contains(&r.env) {
            envs.push(r.env.clone());
        }
        if !labels.contains(&r.label) {
            labels.push(r.label.clone());
        }
        cells
            .entry((r.env.clone(), r.label.clone()))
            .or_default()
            .extend(r.seeds.iter().filter_map(|s| s.score));
    }
    let stat = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
        (
            m,
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt(),
        )
    };
    println!("| Task | {} |", labels.join(" | "));
    println!("|---|{}", "---|".repeat(labels.len()));
    let mut groups = Vec::new();
    for e in &envs {
        let mut row = Vec::new();
        let mut bars = Vec::new();
        for l in &labels {
            match cells.get(&(e.clone(), l.clone())) {
                Some(v) if !v.is_empty() => {
                    let (m, s) = stat(v);
                    row.push(format!("{m:.2} ± {s:.2} (n={})", v.len()));
                    bars.push((l.clone(), m, s));
                }
                _ => row.push("—".into()),
            }
        }
        println!("| {e} | {} |", row.join(" | "));
        groups.push((e.clone(), bars));
    }
    if let Some(p) = &a.plot {
        plot::bar_chart(p, "Normalised retained performance (%)", "score", &groups)?;
        println!("{}", p.display());
    }
    Ok(())
}

/// `serl-bench list algos`.
pub fn list_algos(zoo: &Zoo) {
    for e in zoo.entries() {
        println!("  {:<10} {}", e.name, e.description);
    }
}
