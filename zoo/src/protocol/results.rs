//! A finished run's results: `results.json` (every seed's phases and numbers, the normalised
//! score's mean ± std over seeds) and `stages.csv` (one row per seed and stage, with the columns
//! the method declares and the returns of its component policies).
use super::evaluation::mean_std;
use super::run_state::{SeedState, write_atomic};
use crate::error::{Result, ZooError};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const RESULTS_FORMAT: &str = "serl-bench/results/1";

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

impl RunResults {
    /// Results of `seeds`, with the score's mean ± std over those that finished.
    pub fn new(header: [&str; 5], seeds: Vec<SeedState>) -> Self {
        let [algo, label, env, preset, schedule] = header;
        let scores: Vec<f64> = seeds.iter().filter_map(|s| s.score).collect();
        let (score_mean, score_std) = mean_std(&scores);
        Self {
            format: RESULTS_FORMAT.into(),
            algo: algo.into(),
            label: label.into(),
            env: env.into(),
            preset: preset.into(),
            schedule: schedule.into(),
            seeds,
            score_mean,
            score_std,
        }
    }

    /// Writes `results.json` and `stages.csv` into `dir`; `columns` are the report keys the method
    /// declares (an empty cell where a stage lacks one), `variants` its component policies in
    /// declaration order.
    pub fn write(&self, dir: &Path, columns: &[&str], variants: &[&str]) -> Result<()> {
        write_atomic(
            &dir.join("results.json"),
            &serde_json::to_string_pretty(self).expect("json"),
        )?;
        write_atomic(&dir.join("stages.csv"), &self.stages_csv(columns, variants))
    }

    /// Component-policy names found in any stage: those of `declared` first, in its order, then
    /// any others by name.
    pub fn variants(&self, declared: &[&str]) -> Vec<String> {
        let mut v: Vec<String> = declared
            .iter()
            .filter(|d| {
                self.seeds
                    .iter()
                    .flat_map(|s| &s.stages)
                    .any(|st| st.variants.contains_key(**d))
            })
            .map(|d| d.to_string())
            .collect();
        for st in self.seeds.iter().flat_map(|s| &s.stages) {
            for k in st.variants.keys() {
                if !v.contains(k) {
                    v.push(k.clone());
                }
            }
        }
        v
    }

    /// `seed,stage,J,ratio,<columns…>,<variant>_return…,data_return,act_ms_per_1000,wall_s`.
    pub fn stages_csv(&self, columns: &[&str], declared: &[&str]) -> String {
        let variants = self.variants(declared);
        let mut header = vec!["seed", "stage", "J", "ratio"];
        header.extend(columns);
        let vnames: Vec<String> = variants.iter().map(|v| format!("{v}_return")).collect();
        header.extend(vnames.iter().map(|s| s.as_str()));
        header.extend(["data_return", "act_ms_per_1000", "wall_s"]);
        let blanks = columns.len() + variants.len() + 2;
        let mut csv = header.join(",") + "\n";
        let cell = |v: Option<&f64>| v.map(|x| x.to_string()).unwrap_or_default();
        for s in &self.seeds {
            if let Some(p) = &s.pi0 {
                csv += &format!(
                    "{},0,{},1,{}{}\n",
                    s.seed,
                    p.j0,
                    ",".repeat(blanks),
                    p.wall_s
                );
            }
            for st in &s.stages {
                let mut row = vec![
                    s.seed.to_string(),
                    st.stage.to_string(),
                    st.j.to_string(),
                    st.ratio.to_string(),
                ];
                row.extend(columns.iter().map(|c| cell(st.report.get(*c))));
                row.extend(variants.iter().map(|v| cell(st.variants.get(v))));
                row.extend([
                    st.data_return.to_string(),
                    st.act_ms_per_1000.to_string(),
                    st.wall_s.to_string(),
                ]);
                csv += &(row.join(",") + "\n");
            }
        }
        csv
    }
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
