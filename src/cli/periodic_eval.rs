//! `train --algo dqn --eval-every N`: SB3's `EvalCallback` for the arcade games. Every N agent
//! steps the network as it stands plays `--eval-episodes` greedy games on a second copy of the
//! game (the final evaluation's pipeline and reset seeds, unclipped rewards); each evaluation is
//! a row of `OUT/evaluations.csv` — the step, the seconds since the process started (training and
//! the evaluations before it included; a resumed run counts from its own start) and the returns —
//! and the best mean so far is kept in `OUT/policy-best/` (`best_model_save_path`). Training's
//! numbers do not depend on it ([`serl_algos::backbones::dqn::DqnEval`]). The best of many noisy evaluations is an
//! optimistic pick: read it again on other reset seeds (`serl-bench eval --policy OUT/policy-best
//! --seed 2000`) before quoting it.
use anyhow::{Context, Result};
use serl_algos::backbones::dqn::DqnPolicy;
use serl_algos::backbones::pixel_attack;
use serl_envs::Env;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The reset seeds of the first game (the final evaluation's, `train_dqn`).
const SEED: u64 = 1000;
const HEADER: &str = "step,wall_s,mean_return,returns";

/// One evaluation: a row of evaluations.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalRow {
    pub step: usize,
    pub wall_s: f64,
    pub mean: f64,
    pub returns: Vec<f64>,
}

impl EvalRow {
    fn line(&self) -> String {
        let r: Vec<String> = self.returns.iter().map(f64::to_string).collect();
        format!(
            "{},{:.3},{},{}",
            self.step,
            self.wall_s,
            self.mean,
            r.join(" ")
        )
    }

    fn parse(line: &str) -> Option<EvalRow> {
        let mut f = line.split(',');
        let step = f.next()?.parse().ok()?;
        let wall_s = f.next()?.parse().ok()?;
        let mean = f.next()?.parse().ok()?;
        let returns = f
            .next()?
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .ok()?;
        Some(EvalRow {
            step,
            wall_s,
            mean,
            returns,
        })
    }
}

/// The evaluations of one run folder.
pub struct PeriodicEval {
    dir: PathBuf,
    env: Box<dyn Env>,
    episodes: usize,
    meta: serde_json::Value,
    t0: Instant,
    rows: Vec<EvalRow>,
}

impl PeriodicEval {
    /// Evaluations into `dir` on `env`, timed from `t0`; a run resumed at step `resumed_at` keeps
    /// the rows up to that step (those after it are made again) and rewrites the file, a fresh
    /// run starts it empty. `meta` goes with the saved best policy.
    pub fn open(
        dir: &Path,
        env: Box<dyn Env>,
        episodes: usize,
        meta: serde_json::Value,
        (t0, resumed_at): (Instant, Option<u64>),
    ) -> Result<PeriodicEval> {
        let path = dir.join("evaluations.csv");
        let mut rows = Vec::new();
        if let Some(at) = resumed_at
            && let Ok(text) = std::fs::read_to_string(&path)
        {
            for (i, line) in text.lines().enumerate().skip(1) {
                let row = EvalRow::parse(line)
                    .with_context(|| format!("{} line {}: not a row", path.display(), i + 1))?;
                if row.step as u64 <= at {
                    rows.push(row);
                }
            }
        }
        let e = PeriodicEval {
            dir: dir.to_path_buf(),
            env,
            episodes,
            meta,
            t0,
            rows,
        };
        e.write().map_err(anyhow::Error::from)?;
        Ok(e)
    }

    fn write(&self) -> serl_algos::Result<()> {
        let mut text = format!("{HEADER}\n");
        self.rows.iter().for_each(|r| text += &(r.line() + "\n"));
        let path = self.dir.join("evaluations.csv");
        std::fs::write(&path, text)
            .map_err(serl_algos::error::io(format!("writing {}", path.display())))
    }

    /// The best row so far (the first of equal means).
    pub fn best(&self) -> Option<&EvalRow> {
        self.rows
            .iter()
            .fold(None, |b: Option<&EvalRow>, r| match b {
                Some(b) if b.mean >= r.mean => Some(b),
                _ => Some(r),
            })
    }

    /// Plays the games at `step`, writes the row and, on a new best mean, `policy-best/`.
    pub fn run(&mut self, step: usize, policy: &DqnPolicy) -> serl_algos::Result<()> {
        let returns = pixel_attack::evaluate(policy, self.env.as_mut(), self.episodes, SEED, None)?;
        let mean = returns.iter().sum::<f64>() / returns.len().max(1) as f64;
        let best = self.best().map(|b| b.mean);
        self.rows.push(EvalRow {
            step,
            wall_s: self.t0.elapsed().as_secs_f64(),
            mean,
            returns,
        });
        self.write()?;
        if best.is_none_or(|b| mean > b) {
            let mut meta = self.meta.clone();
            meta["step"] = serde_json::json!(step);
            policy.save(&self.dir.join("policy-best"), meta)?;
        }
        Ok(())
    }

    /// What summary.json says of the evaluations.
    pub fn summary(&self) -> serde_json::Value {
        let best = self.best().map(|b| {
            serde_json::json!({"step": b.step, "wall_s": b.wall_s, "mean_return": b.mean,
                "returns": b.returns})
        });
        serde_json::json!({"evaluations": self.rows.len(), "best": best})
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_reads_back_as_written() {
        let r = EvalRow {
            step: 102_400,
            wall_s: 61.25,
            mean: 2.5,
            returns: vec![-21.0, 26.0],
        };
        assert_eq!(r.line(), "102400,61.250,2.5,-21 26");
        assert_eq!(EvalRow::parse(&r.line()), Some(r));
        assert_eq!(EvalRow::parse("1,2,3"), None);
        assert_eq!(EvalRow::parse("1,2,3,x"), None);
    }
}
