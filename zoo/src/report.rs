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
