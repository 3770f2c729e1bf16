//! `serl-bench plot`: learning curves of run folders as a PNG, the seeds of one algo and env
//! merged into one mean ± std curve.
use crate::plot::{self, Series};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// Run folders written by `serl-bench train`, each with a metrics.csv. Runs with the same
    /// label (`algo env` from summary.json, or config.json, else the folder name) become one
    /// mean ± std curve.
    #[arg(long, num_args = 1.., required = true)]
    pub runs: Vec<PathBuf>,
    /// metrics.csv column on the y axis.
    #[arg(long, default_value = "charts/episodic_return")]
    pub column: String,
    /// metrics.csv column on the x axis.
    #[arg(long, default_value = "global_step")]
    pub x: String,
    /// Output PNG file (800×500).
    #[arg(long, default_value = "plot.png")]
    pub out: PathBuf,
    /// Chart title (default: the env, if all runs share one, and the y column).
    #[arg(long)]
    pub title: Option<String>,
    /// Centred moving average over this many rows of each run before merging (1: raw values).
    #[arg(long, default_value_t = 1)]
    pub smooth: usize,
}

/// The `algo` and `env` a run folder records in summary.json (written at the end of training) or,
/// for a run still going, config.json (written at its start).
fn run_meta(dir: &Path) -> (Option<String>, Option<String>) {
    for file in ["summary.json", "config.json"] {
        let Ok(text) = std::fs::read_to_string(dir.join(file)) else {
            continue;
        };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
            eprintln!(
                "warning: {} is not valid JSON; ignored",
                dir.join(file).display()
            );
            continue;
        };
        let field = |k: &str| v.get(k).and_then(|x| x.as_str()).map(str::to_string);
        let (algo, env) = (field("algo"), field("env"));
        if algo.is_some() || env.is_some() {
            return (algo, env);
        }
    }
    (None, None)
}

/// The folder's own name (`hopper-s1`), or the path as given if it has none (`.`).
fn dir_name(dir: &Path) -> String {
    dir.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| dir.display().to_string())
}

/// The runs that share one label: one curve of the chart.
struct Group {
    label: String,
    env: Option<String>,
    curves: Vec<Vec<(f64, f64)>>,
}

/// Reads the runs and merges them by label: the chart's title and curves.
fn load(args: &PlotArgs) -> Result<(String, Vec<Series>)> {
    if args.runs.is_empty() {
        bail!("no run folders given (--runs DIR ...)");
    }
    // In the order labels first appear on the command line.
    let mut groups: Vec<Group> = Vec::new();
    for dir in &args.runs {
        let csv = dir.join("metrics.csv");
        if !csv.is_file() {
            bail!(
                "{}: no metrics.csv (not a `serl-bench train` run folder?)",
                dir.display()
            );
        }
        let curve = plot::read_csv_column(&csv, &args.x, &args.column)?;
        if curve.is_empty() {
            eprintln!(
                "warning: {} has no value in column {:?}",
                csv.display(),
                args.column
            );
        }
        let curve = plot::smooth(&curve, args.smooth);
        let (algo, env) = run_meta(dir);
        let label = match (&algo, &env) {
            (Some(a), Some(e)) => format!("{a} {e}"),
            (Some(s), None) | (None, Some(s)) => s.clone(),
            (None, None) => dir_name(dir),
        };
        match groups.iter_mut().find(|g| g.label == label) {
            Some(g) => g.curves.push(curve),
            None => groups.push(Group {
                label,
                env,
                curves: vec![curve],
            }),
        }
    }

    let mut series: Vec<Series> = Vec::with_capacity(groups.len());
    for Group { label, curves, .. } in &groups {
        let name = match curves.len() {
            1 => label.clone(),
            n => format!("{label} (mean ± std, {n} runs)"),
        };
        match plot::mean_band(name, curves) {
            Ok(s) => series.push(s),
            // One label's runs being empty or disjoint should not hide the others.
            Err(e) if groups.len() > 1 => eprintln!("warning: skipping {label}: {e:#}"),
            Err(e) => return Err(e),
        }
    }
    let title = args.title.clone().unwrap_or_else(|| {
        let first_env = groups.first().and_then(|g| g.env.as_deref());
        match first_env {
            Some(e) if groups.iter().all(|g| g.env.as_deref() == Some(e)) => {
                format!("{e}: {}", args.column)
            }
            _ => args.column.clone(),
        }
    });
    Ok((title, series))
}

/// Runs `serl-bench plot`: writes the chart and prints its path.
pub fn run(args: PlotArgs) -> Result<()> {
    let (title, series) = load(&args)?;
    plot::line_chart(&args.out, &title, &args.x, &args.column, &series)
        .with_context(|| format!("plotting {}", args.out.display()))?;
    println!("{}", args.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh folder under the system temp dir for one test, removed when dropped.
    struct TmpDir(PathBuf);
    impl Drop for TmpDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
    fn tmp_dir(test: &str) -> TmpDir {
        let d = std::env::temp_dir().join(format!("serl-plot-cmd-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        TmpDir(d)
    }

    /// A run folder with a metrics.csv of `rows` rows (y = scale * step) and maybe a summary.json.
    fn fake_run(root: &Path, name: &str, summary: Option<&str>, scale: f64) -> PathBuf {
        let d = root.join(name);
        std::fs::create_dir_all(&d).unwrap();
        let mut csv = String::from("global_step,charts/episodic_return,losses/entropy\n");
        for i in 1..=20 {
            let step = i * 2048;
            // Every fifth row has no return, as in a real metrics.csv without finished episodes.
            let ret = if i % 5 == 0 {
                String::new()
            } else {
                (scale * step as f64).to_string()
            };
            csv.push_str(&format!("{step},{ret},1.0\n"));
        }
        std::fs::write(d.join("metrics.csv"), csv).unwrap();
        if let Some(s) = summary {
            std::fs::write(d.join("summary.json"), s).unwrap();
        }
        d
    }

    fn args(runs: Vec<PathBuf>, out: PathBuf) -> PlotArgs {
        PlotArgs {
            runs,
            column: "charts/episodic_return".into(),
            x: "global_step".into(),
            out,
            title: None,
            smooth: 1,
        }
    }

    #[test]
    fn runs_with_the_same_label_merge_into_one_band() {
        let t = tmp_dir("merge");
        let hopper = r#"{"algo": "ppo", "env": "Hopper-v5", "seed": 1}"#;
        let runs = vec![
            fake_run(&t.0, "hopper-s1", Some(hopper), 1.0),
            fake_run(&t.0, "hopper-s2", Some(hopper), 3.0),
            fake_run(&t.0, "other", None, 2.0),
            fake_run(&t.0, "broken", Some("{not json"), 2.0),
        ];
        let (title, series) = load(&args(runs.clone(), t.0.join("p.png"))).unwrap();
        assert_eq!(title, "charts/episodic_return"); // no common env
        let names: Vec<&str> = series.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            ["ppo Hopper-v5 (mean ± std, 2 runs)", "other", "broken"]
        );
        assert_eq!(series[0].points.len(), 16);
        assert_eq!(series[0].points[0], (2048.0, 4096.0)); // mean of 1x and 3x
        assert_eq!(
            series[0].band.as_ref().unwrap()[0],
            (2048.0, 2048.0, 6144.0)
        );
        assert!(series[1].band.is_none());

        let out = t.0.join("plots/p.png");
        run(args(runs[..2].to_vec(), out.clone())).unwrap();
        let bytes = std::fs::read(&out).unwrap();
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 5_000);
        let (title, _) = load(&args(runs[..2].to_vec(), out)).unwrap();
        assert_eq!(title, "Hopper-v5: charts/episodic_return");
    }

    #[test]
    fn bad_runs_and_columns_are_errors() {
        let t = tmp_dir("errors");
        let run_dir = fake_run(&t.0, "r", None, 1.0);
        let e = load(&args(vec![t.0.join("missing")], t.0.join("p.png"))).unwrap_err();
        assert!(e.to_string().contains("no metrics.csv"), "{e}");
        let mut a = args(vec![run_dir], t.0.join("p.png"));
        a.column = "charts/nope".into();
        let e = load(&a).unwrap_err().to_string();
        assert!(
            e.contains("available columns: global_step, charts/episodic_return"),
            "{e}"
        );
        assert!(!t.0.join("p.png").exists());
    }
}
