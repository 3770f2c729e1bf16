//! The Table 1 style report over finished run folders: per task (row) and method label
//! (column), the mean ± population std over seeds of the normalised score. A seed of one
//! (task, label) found in two folders counts once: with the same score it is merged (and said),
//! with different scores the report is refused, naming both folders.
use crate::error::{Result, ZooError};
use crate::protocol::{RunResults, evaluation::mean_std};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The scores of one cell, by seed, with the folder each came from.
type Cell = BTreeMap<u64, (f64, PathBuf)>;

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
        let cell = self
            .cells
            .entry((r.env.clone(), r.label.clone()))
            .or_default();
        for s in &r.seeds {
            let Some(score) = s.score else { continue };
            match cell.get(&s.seed) {
                None => {
                    cell.insert(s.seed, (score, dir.to_path_buf()));
                }
                Some((old, from)) if old.to_bits() == score.to_bits() => self.merged.push(format!(
                    "{} / {} seed {}: in {} and {} with the same score {score:.2}, counted once",
                    r.env,
                    r.label,
                    s.seed,
                    from.display(),
                    dir.display()
                )),
                Some((old, from)) => {
                    return Err(ZooError::RunFolder {
                        path: dir.display().to_string(),
                        message: format!(
                            "{} / {} seed {} is also in {} with another score ({old:.2} there, {score:.2} here); report each seed once",
                            r.env,
                            r.label,
                            s.seed,
                            from.display()
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// Mean, std and number of seeds of a cell, if it has any.
    pub fn stat(&self, env: &str, label: &str) -> Option<(f64, f64, usize)> {
        let c = self.cells.get(&(env.to_string(), label.to_string()))?;
        let v: Vec<f64> = c.values().map(|(s, _)| *s).collect();
        (!v.is_empty()).then(|| {
            let (m, s) = mean_std(&v);
            (m, s, v.len())
        })
    }

    /// The Markdown table: `| Task | label … |`, cells `m ± s (n=k)` or `—`.
    pub fn markdown(&self) -> String {
        let mut out = format!("| Task | {} |\n", self.labels.join(" | "));
        out += &format!("|---|{}\n", "---|".repeat(self.labels.len()));
        for e in &self.envs {
            let row: Vec<String> = self
                .labels
                .iter()
                .map(|l| match self.stat(e, l) {
                    Some((m, s, n)) => format!("{m:.2} ± {s:.2} (n={n})"),
                    None => "—".into(),
                })
                .collect();
            out += &format!("| {e} | {} |\n", row.join(" | "));
        }
        out
    }
}

/// The table over run folders.
pub fn score_table(dirs: &[PathBuf]) -> Result<ScoreTable> {
    let mut t = ScoreTable::default();
    for d in dirs {
        let r = crate::protocol::load_results(d)?;
        t.add(d, &r)?;
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::SeedState;

    fn run(env: &str, label: &str, scores: &[(u64, f64)]) -> RunResults {
        let seeds = scores
            .iter()
            .map(|&(seed, s)| SeedState {
                seed,
                score: Some(s),
                ..SeedState::default()
            })
            .collect();
        RunResults::new([label, label, env, "paper", "paper"], seeds)
    }

    #[test]
    fn mean_and_population_std_per_cell() {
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
        // (80, 90, 100): mean 90, population std sqrt(200/3) = 8.1650.
        let (m, s, n) = t.stat("Hopper-v5", "lapse").unwrap();
        assert_eq!((m, n), (90.0, 3));
        assert!((s - (200.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(
            t.markdown(),
            "| Task | lapse | offline |\n|---|---|---|\n\
             | Hopper-v5 | 90.00 ± 8.16 (n=3) | 10.00 ± 0.00 (n=1) |\n\
             | Ant-v5 | — | 5.00 ± 0.00 (n=1) |\n"
        );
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
}
