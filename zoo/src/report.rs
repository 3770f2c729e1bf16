//! The Table 1 style report over finished run folders: per task (row) and method label
//! (column), the mean ± **sample** std (n − 1) over seeds of the normalised score, with the
//! paper's Table 1 number beside ours where the label is one of the paper's methods
//! ([`PAPER_TABLE1`]); and per (task, label) the mean over seeds of J_n/J_0 at every stage. A seed
//! of one (task, label) found in two folders counts once: with the same score it is merged (and
//! said), with different scores the report is refused, naming both folders.
use crate::Zoo;
use crate::error::{Result, ZooError};
use crate::protocol::{RunResults, evaluation::mean_sample_std};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The paper's Table 1 as data: `[env id] label = [mean, ±]` (configs/paper-table1.toml).
pub const PAPER_TABLE1: &str = include_str!("../../configs/paper-table1.toml");

/// A reference score: mean and, where the source gives one, its ±.
pub type Reference = (f64, Option<f64>);

/// Reference scores by (env id, label).
pub type References = BTreeMap<(String, String), Reference>;

/// Parses a reference table in the form of [`PAPER_TABLE1`].
pub fn references(text: &str) -> Result<References> {
    let bad = |m: String| ZooError::Config(format!("reference scores: {m}"));
    let table: toml::Table = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
    let mut out = References::new();
    for (env, row) in &table {
        let row = row
            .as_table()
            .ok_or_else(|| bad(format!("[{env}] is not a table")))?;
        for (label, v) in row {
            let nums: Option<Vec<f64>> = v.as_array().and_then(|a| {
                a.iter()
                    .map(|x| x.as_float().or(x.as_integer().map(|i| i as f64)))
                    .collect()
            });
            let r = match nums.as_deref() {
                Some([m]) => (*m, None),
                Some([m, s]) => (*m, Some(*s)),
                _ => return Err(bad(format!("{env}.{label} must be [mean] or [mean, std]"))),
            };
            out.insert((env.clone(), label.clone()), r);
        }
    }
    Ok(out)
}

/// One seed of a cell: its score, J_n/J_0 per stage and the folder it came from.
#[derive(Debug)]
struct SeedScore {
    score: f64,
    ratios: Vec<f64>,
    from: PathBuf,
}

/// The scores of one cell, by seed.
type Cell = BTreeMap<u64, SeedScore>;

/// The table.
#[derive(Debug, Default)]
pub struct ScoreTable {
    /// Row order: tasks as first seen.
    pub envs: Vec<String>,
    /// Column order: labels as first seen.
    pub labels: Vec<String>,
    cells: BTreeMap<(String, String), Cell>,
    /// Seeds found twice with equal scores (merged), as messages.
    pub merged: Vec<String>,
}

impl ScoreTable {
    /// Adds the finished seeds of a run loaded from `dir`.
    pub fn add(&mut self, dir: &Path, r: &RunResults) -> Result<()> {
        if !self.envs.contains(&r.env) {
            self.envs.push(r.env.clone());
        }
        if !self.labels.contains(&r.label) {
            self.labels.push(r.label.clone());
        }
        let key = (r.env.clone(), r.label.clone());
        let cell = self.cells.entry(key).or_default();
        for s in &r.seeds {
            let Some(score) = s.score else { continue };
            let what = format!("{} / {} seed {}", r.env, r.label, s.seed);
            match cell.get(&s.seed) {
                None => {
                    let ratios = s.stages.iter().map(|st| st.ratio).collect();
                    let from = dir.to_path_buf();
                    cell.insert(
                        s.seed,
                        SeedScore {
                            score,
                            ratios,
                            from,
                        },
                    );
                }
                Some(old) if old.score.to_bits() == score.to_bits() => self.merged.push(format!(
                    "{what}: in {} and {} with the same score {score:.2}, counted once",
                    old.from.display(),
                    dir.display()
                )),
                Some(old) => {
                    return Err(ZooError::RunFolder {
                        path: dir.display().to_string(),
                        message: format!(
                            "{what} is also in {} with another score ({:.2} there, {score:.2} here); report each seed once",
                            old.from.display(),
                            old.score
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// Mean, sample std and number of seeds of a cell, if it has any.
    pub fn stat(&self, env: &str, label: &str) -> Option<(f64, f64, usize)> {
        let c = self.cells.get(&(env.to_string(), label.to_string()))?;
        let v: Vec<f64> = c.values().map(|s| s.score).collect();
        (!v.is_empty()).then(|| {
            let (m, s) = mean_sample_std(&v);
            (m, s, v.len())
        })
    }

    /// Mean over a cell's seeds of J_n/J_0 (in %) at every stage n = 1, 2, … that all its seeds ran.
    pub fn stage_means(&self, env: &str, label: &str) -> Option<Vec<f64>> {
        let c = self.cells.get(&(env.to_string(), label.to_string()))?;
        let n = c.values().map(|s| s.ratios.len()).min()?;
        let k = c.len() as f64;
        Some(
            (0..n)
                .map(|i| 100.0 * c.values().map(|s| s.ratios[i]).sum::<f64>() / k)
                .collect(),
        )
    }

    /// The Markdown report: the score table — cells `m ± s (n=k)` (`m (n=1)` for one seed),
    /// `; paper m ± s` where
    /// `paper` has the (task, label), `—` for none — then J_n/J_0 per stage.
    pub fn markdown(&self, paper: &References) -> String {
        let mut out = format!("| Task | {} |\n", self.labels.join(" | "));
        out += &format!("|---|{}\n", "---|".repeat(self.labels.len()));
        for e in &self.envs {
            let row: Vec<String> = self
                .labels
                .iter()
                .map(|l| self.cell_text(e, l, paper))
                .collect();
            out += &format!("| {e} | {} |\n", row.join(" | "));
        }
        out += "\nNormalised score 100 · mean_n J_n/J_0 over the stages; ± is the sample std over seeds \
                (n − 1); the paper's ± is over its 5 seeds (kind not stated).\n";
        out + &self.stages_markdown()
    }

    fn cell_text(&self, env: &str, label: &str, paper: &References) -> String {
        let ours = match self.stat(env, label) {
            Some((m, _, 1)) => format!("{m:.2} (n=1)"),
            Some((m, s, n)) => format!("{m:.2} ± {s:.2} (n={n})"),
            None => "—".into(),
        };
        match paper.get(&(env.to_string(), label.to_string())) {
            Some((m, Some(s))) => format!("{ours}; paper {m:.2} ± {s:.2}"),
            Some((m, None)) => format!("{ours}; paper {m:.2}"),
            None => ours,
        }
    }

    /// The paper's column order (Table 1): its methods first, in its order, then any other label.
    pub fn table1_labels(&self) -> Vec<String> {
        const PAPER: [&str; 7] = ["rl-gan", "lusr", "pad", "offline", "fpt", "cup", "lapse"];
        let mut v: Vec<String> = PAPER
            .iter()
            .filter(|p| self.labels.iter().any(|l| l == *p))
            .map(|p| p.to_string())
            .collect();
        v.extend(
            self.labels
                .iter()
                .filter(|l| !PAPER.contains(&l.as_str()))
                .cloned(),
        );
        v
    }

    /// Table 1 as the paper prints it: a row per task and an `Overall` row (the mean over the
    /// tasks a method ran), a column per method in the paper's order, `mean ± std (n)` with the
    /// best mean of each row in bold and the paper's number below it in the same cell.
    pub fn table1_markdown(&self, paper: &References) -> String {
        let labels = self.table1_labels();
        let mut out = format!(
            "| Task | {} |\n|---|{}\n",
            labels.join(" | "),
            "---|".repeat(labels.len())
        );
        for e in &self.envs {
            let stats: Vec<Option<(f64, f64, usize)>> =
                labels.iter().map(|l| self.stat(e, l)).collect();
            let best = stats
                .iter()
                .flatten()
                .map(|s| s.0)
                .fold(f64::NEG_INFINITY, f64::max);
            let cells: Vec<String> = labels
                .iter()
                .zip(&stats)
                .map(|(l, st)| {
                    let ours = match st {
                        Some((m, s, n)) => {
                            let v = if *n > 1 {
                                format!("{m:.2} ± {s:.2}")
                            } else {
                                format!("{m:.2}")
                            };
                            if *m == best {
                                format!("**{v}** ({n})")
                            } else {
                                format!("{v} ({n})")
                            }
                        }
                        None => "—".into(),
                    };
                    match paper.get(&(e.clone(), l.clone())) {
                        Some((m, Some(s))) => format!("{ours}<br>paper {m:.2} ± {s:.2}"),
                        Some((m, None)) => format!("{ours}<br>paper {m:.2}"),
                        None => ours,
                    }
                })
                .collect();
            out += &format!("| {e} | {} |\n", cells.join(" | "));
        }
        let overall: Vec<String> = labels
            .iter()
            .map(|l| {
                let v: Vec<f64> = self
                    .envs
                    .iter()
                    .filter_map(|e| self.stat(e, l))
                    .map(|s| s.0)
                    .collect();
                if v.is_empty() {
                    return "—".into();
                }
                let m = v.iter().sum::<f64>() / v.len() as f64;
                let papers: Vec<f64> = self
                    .envs
                    .iter()
                    .filter(|e| self.stat(e, l).is_some())
                    .filter_map(|e| paper.get(&(e.clone(), l.clone())).map(|r| r.0))
                    .collect();
                let theirs = if papers.len() == v.len() {
                    format!(
                        "<br>paper {:.2}",
                        papers.iter().sum::<f64>() / v.len() as f64
                    )
                } else {
                    String::new()
                };
                let tasks = if v.len() == 1 { "task" } else { "tasks" };
                format!("{m:.2} ({} {tasks}){theirs}", v.len())
            })
            .collect();
        out += &format!("| Overall | {} |\n", overall.join(" | "));
        out += "\nCells: normalised score 100 · mean_n J_n/J_0 over the stages, mean ± sample std (n − 1) over \
                seeds, (number of seeds); the best mean of each row in bold; below it the paper's Table 1 \
                (5 seeds; the kind of its ± is not stated). Overall: the mean over the tasks the method ran \
                (the paper's over the same tasks).\n";
        out + &self.stages_markdown()
    }

    /// J_n/J_0 (%) per stage, mean over seeds: one row per (task, label).
    fn stages_markdown(&self) -> String {
        let rows: Vec<(String, String, Vec<f64>)> = self
            .envs
            .iter()
            .flat_map(|e| self.labels.iter().map(move |l| (e, l)))
            .filter_map(|(e, l)| Some((e.clone(), l.clone(), self.stage_means(e, l)?)))
            .collect();
        let n = rows.iter().map(|r| r.2.len()).max().unwrap_or(0);
        if n == 0 {
            return String::new();
        }
        let heads: Vec<String> = (1..=n).map(|i| format!("stage {i}")).collect();
        let mut out = format!(
            "\nJ_n/J_0 per stage (%), mean over seeds:\n\n| Task | label | {} |\n|---|---|{}\n",
            heads.join(" | "),
            "---|".repeat(n)
        );
        for (e, l, v) in rows {
            let cells: Vec<String> = (0..n)
                .map(|i| v.get(i).map_or("—".into(), |x| format!("{x:.1}")))
                .collect();
            out += &format!("| {e} | {l} | {} |\n", cells.join(" | "));
        }
        out
    }
}

/// The table over run folders.
///
/// Each run is filed under the label `zoo` reads off its `config.toml` ([`Zoo::label`]), so that a
/// switch given as a `--set` (`lapse.no_offline=true`) is reported as the switch
/// (`lapse --no-offline`), not as the method; a run without `config.toml`, or of a method `zoo`
/// does not have, keeps the label in its results.json.
pub fn score_table(dirs: &[PathBuf], zoo: &Zoo) -> Result<ScoreTable> {
    let mut t = ScoreTable::default();
    for d in dirs {
        t.add(d, &load_labelled(d, zoo)?)?;
    }
    Ok(t)
}

/// The results of the run in `dir`, labelled from its resolved config where the method is
/// registered (a switch set by hand shows as the switch), else as written.
pub fn load_labelled(dir: &Path, zoo: &Zoo) -> Result<RunResults> {
    let mut r = crate::protocol::load_results(dir)?;
    if let Some(label) = label_from_config(dir, &r, zoo)? {
        r.label = label;
    }
    Ok(r)
}

/// The label of the run in `dir` from its resolved config (`config.toml` without its `[run]`).
fn label_from_config(dir: &Path, r: &RunResults, zoo: &Zoo) -> Result<Option<String>> {
    let path = dir.join("config.toml");
    if !path.is_file() || zoo.get(&r.algo).is_err() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| ZooError::RunFolder {
        path: path.display().to_string(),
        message: format!("unreadable ({e})"),
    })?;
    let mut config = crate::config::parse(&text, &path.display().to_string())?;
    config.remove("run");
    zoo.label(&r.algo, &r.preset, &config).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{SeedState, StageResult};

    fn run(env: &str, label: &str, scores: &[(u64, f64)]) -> RunResults {
        let seeds = scores
            .iter()
            .map(|&(seed, s)| SeedState {
                seed,
                score: Some(s),
                stages: (1..=2)
                    .map(|stage| StageResult {
                        stage,
                        ratio: s / 100.0 + 0.1 * (stage as f64 - 1.5),
                        ..StageResult::default()
                    })
                    .collect(),
                ..SeedState::default()
            })
            .collect();
        RunResults::new([label, label, env, "paper", "paper"], seeds)
    }

    #[test]
    fn mean_and_sample_std_per_cell_with_the_papers_number_and_stages() {
        let mut t = ScoreTable::default();
        t.add(
            Path::new("a"),
            &run("Hopper-v5", "lapse", &[(0, 80.0), (1, 90.0)]),
        )
        .unwrap();
        t.add(Path::new("b"), &run("Hopper-v5", "lapse", &[(2, 100.0)]))
            .unwrap();
        t.add(Path::new("c"), &run("Hopper-v5", "offline", &[(0, 10.0)]))
            .unwrap();
        t.add(Path::new("d"), &run("Ant-v5", "offline", &[(0, 5.0)]))
            .unwrap();
        // (80, 90, 100): mean 90, sample std sqrt(200/2) = 10.
        let (m, s, n) = t.stat("Hopper-v5", "lapse").unwrap();
        assert_eq!((m, n), (90.0, 3));
        assert!((s - 10.0).abs() < 1e-12);
        let paper = references(PAPER_TABLE1).unwrap();
        assert_eq!(
            paper[&("Hopper-v5".into(), "lapse".into())],
            (98.89, Some(3.09))
        );
        assert_eq!(
            paper[&("RoadRunner".into(), "offline".into())],
            (6.92, None)
        );
        let md = t.markdown(&paper);
        assert!(
            md.starts_with(
                "| Task | lapse | offline |\n|---|---|---|\n\
                 | Hopper-v5 | 90.00 ± 10.00 (n=3); paper 98.89 ± 3.09 | 10.00 (n=1); paper 74.16 ± 9.33 |\n\
                 | Ant-v5 | —; paper 84.02 ± 2.69 | 5.00 (n=1); paper 82.63 ± 4.95 |\n"
            ),
            "{md}"
        );
        // Stage means: (s/100 ∓ 0.05) · 100 averaged over seeds → 85 and 95 for lapse.
        assert!(md.contains("| Hopper-v5 | lapse | 85.0 | 95.0 |"), "{md}");
        assert!(md.contains("sample std"), "{md}");
    }

    #[test]
    fn bad_reference_tables_are_refused() {
        for bad in [
            "x = 1",
            "[\"Hopper-v5\"]\nlapse = \"high\"",
            "[\"Hopper-v5\"]\nlapse = [1, 2, 3]",
        ] {
            assert!(references(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_seed_in_two_folders_is_counted_once_or_refused() {
        let mut t = ScoreTable::default();
        t.add(
            Path::new("runs/a"),
            &run("Hopper-v5", "lapse", &[(0, 80.0), (1, 90.0)]),
        )
        .unwrap();
        // A copy of seed 0 with the same score: merged and said.
        t.add(
            Path::new("runs/b"),
            &run("Hopper-v5", "lapse", &[(0, 80.0), (2, 70.0)]),
        )
        .unwrap();
        assert_eq!(t.stat("Hopper-v5", "lapse").unwrap().2, 3);
        assert_eq!(t.merged.len(), 1);
        assert!(t.merged[0].contains("seed 0") && t.merged[0].contains("runs/a"));
        // A re-run of seed 1 with another score: refused, naming both folders.
        let e = t
            .add(
                Path::new("runs/c"),
                &run("Hopper-v5", "lapse", &[(1, 91.0)]),
            )
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("seed 1") && e.contains("runs/a") && e.contains("runs/c"),
            "{e}"
        );
        // The same seed under another label or task is another cell.
        t.add(
            Path::new("runs/d"),
            &run("Hopper-v5", "offline", &[(1, 5.0)]),
        )
        .unwrap();
    }

    #[test]
    fn table1_orders_columns_as_the_paper_bolds_the_best_and_averages_overall() {
        let mut t = ScoreTable::default();
        t.add(
            Path::new("a"),
            &run("Hopper-v5", "lapse", &[(0, 80.0), (1, 90.0)]),
        )
        .unwrap();
        t.add(Path::new("b"), &run("Hopper-v5", "fpt", &[(0, 95.0)]))
            .unwrap();
        t.add(Path::new("c"), &run("Ant-v5", "lapse", &[(0, 70.0)]))
            .unwrap();
        t.add(Path::new("d"), &run("Hopper-v5", "mine", &[(0, 10.0)]))
            .unwrap();
        assert_eq!(t.table1_labels(), ["fpt", "lapse", "mine"]);
        let md = t.table1_markdown(&references(PAPER_TABLE1).unwrap());
        let hopper = md
            .lines()
            .find(|l| l.starts_with("| Hopper-v5 | "))
            .unwrap();
        assert!(
            hopper.contains("**95.00** (1)<br>paper 78.94 ± 23.18"),
            "{hopper}"
        );
        assert!(
            hopper.contains("85.00 ± 7.07 (2)<br>paper 98.89 ± 3.09"),
            "{hopper}"
        );
        let ant = md.lines().find(|l| l.starts_with("| Ant-v5 | ")).unwrap();
        assert!(
            ant.starts_with("| Ant-v5 | —<br>paper 38.39 ± 5.31 | **70.00** (1)"),
            "{ant}"
        );
        let overall = md.lines().find(|l| l.starts_with("| Overall | ")).unwrap();
        // lapse: (85 + 70) / 2 over two tasks; the paper's (98.89 + 84.02) / 2 = 91.455 (91.45 in f64).
        assert!(
            overall.contains("77.50 (2 tasks)<br>paper 91.45"),
            "{overall}"
        );
        assert!(overall.contains("10.00 (1 task) |"), "{overall}");
    }
}
