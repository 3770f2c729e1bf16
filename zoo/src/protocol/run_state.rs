//! A seed's progress through the protocol, `seed-S/state.json`: the phases completed and their
//! numbers, written atomically after every phase so that a run resumes after the last one.
//! Reported scalars may be non-finite (a diverged loss): they are stored as the strings `NaN`,
//! `inf` and `-inf` (JSON has no such numbers), so that such a run still resumes.
use crate::agent::Report;
use crate::error::{Result, ZooError, io};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// π_0's phase.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Pi0Result {
    pub j0: f64,
    pub j0_std: f64,
    #[serde(with = "finite_map")]
    pub report: Report,
    pub from_cache: bool,
    pub wall_s: f64,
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
    /// Returns of the agent's component policies ([`crate::Agent::variants`]).
    #[serde(with = "finite_map")]
    pub variants: BTreeMap<String, f64>,
    /// What the agent reported at this adaptation.
    #[serde(with = "finite_map")]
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
    #[serde(with = "finite_maps")]
    pub adapted: Vec<Report>,
    pub stages: Vec<StageResult>,
    pub score: Option<f64>,
    /// The arithmetic fingerprints (`serl_algos::nn::arithmetic_fingerprint_hex`) of the machines
    /// that worked on this seed, in the order they first did: one entry unless a run moved between
    /// machines. The same seed repeats its numbers on machines of the same fingerprint; another
    /// fingerprint sums the matrix products in another order (absent in results written before
    /// 2026-12-22).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub arithmetic: Vec<String>,
}

impl SeedState {
    /// The state saved at `path`, or a fresh one for `seed` when there is none.
    pub fn load_or_new(path: &Path, seed: u64) -> Result<Self> {
        match std::fs::read_to_string(path) {
            Ok(t) => serde_json::from_str(&t).map_err(|e| ZooError::RunFolder {
                path: path.display().to_string(),
                message: format!("corrupt progress file ({e}); delete the seed folder to redo it"),
            }),
            Err(_) => Ok(Self {
                seed,
                ..Self::default()
            }),
        }
    }
    pub fn save(&self, path: &Path) -> Result<()> {
        write_atomic(path, &serde_json::to_string_pretty(self).expect("json"))
    }
    /// Records that a machine of fingerprint `fp` works on this seed now; returns the previous
    /// machine's fingerprint when it differs (a resumed run whose later numbers will not be the
    /// ones the first machine would have computed).
    pub fn note_arithmetic(&mut self, fp: &str) -> Option<String> {
        let last = self.arithmetic.last().cloned();
        if last.as_deref() == Some(fp) {
            return None;
        }
        if !self.arithmetic.iter().any(|a| a == fp) {
            self.arithmetic.push(fp.to_string());
        }
        last
    }
    /// The normalised score 100 · (1/N) Σ_{n=1..N} J_n(π_n) / J_0(π_0) over the first
    /// `n_stages` stages (paper §4.2).
    pub fn normalised_score(&self, n_stages: usize) -> f64 {
        let ratios: Vec<f64> = self.stages.iter().take(n_stages).map(|s| s.ratio).collect();
        100.0 * ratios.iter().sum::<f64>() / ratios.len().max(1) as f64
    }
}

/// Writes `text` to a temporary file beside `path` and renames it over `path`.
pub fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(io(format!("writing {}", tmp.display())))?;
    std::fs::rename(&tmp, path).map_err(io(format!("writing {}", path.display())))
}

/// A float as JSON: a number when finite, else `"NaN"`, `"inf"` or `"-inf"`.
#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum JsonF64 {
    Num(f64),
    Text(String),
    /// What older files hold for a non-finite value.
    Null(()),
}

fn to_json(v: f64) -> JsonF64 {
    if v.is_finite() {
        JsonF64::Num(v)
    } else if v.is_nan() {
        JsonF64::Text("NaN".into())
    } else {
        JsonF64::Text(if v > 0.0 { "inf" } else { "-inf" }.into())
    }
}

fn from_json<E: serde::de::Error>(v: JsonF64) -> Result<f64, E> {
    match v {
        JsonF64::Num(x) => Ok(x),
        JsonF64::Null(()) => Ok(f64::NAN),
        JsonF64::Text(t) => match t.as_str() {
            "NaN" => Ok(f64::NAN),
            "inf" => Ok(f64::INFINITY),
            "-inf" => Ok(f64::NEG_INFINITY),
            other => Err(E::custom(format!("`{other}` is not a number"))),
        },
    }
}

/// Serde for a map of named floats that may be non-finite.
pub mod finite_map {
    use super::*;
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(m: &BTreeMap<String, f64>, s: S) -> Result<S::Ok, S::Error> {
        s.collect_map(m.iter().map(|(k, v)| (k, to_json(*v))))
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
        BTreeMap::<String, JsonF64>::deserialize(d)?
            .into_iter()
            .map(|(k, v)| Ok((k, from_json(v)?)))
            .collect()
    }
}

/// Serde for a list of [`finite_map`]s.
pub mod finite_maps {
    use super::*;
    use serde::{Deserializer, Serializer};

    #[derive(Serialize, Deserialize)]
    struct Wrapped(#[serde(with = "finite_map")] BTreeMap<String, f64>);

    pub fn serialize<S: Serializer>(v: &[BTreeMap<String, f64>], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter().map(|m| Wrapped(m.clone())))
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Vec<BTreeMap<String, f64>>, D::Error> {
        Ok(Vec::<Wrapped>::deserialize(d)?
            .into_iter()
            .map(|w| w.0)
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_scalars_survive_a_save_and_load() {
        let dir = std::env::temp_dir().join(format!("serl-run-state-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("state.json");
        let mut rep = Report::new();
        rep.insert("nan".into(), f64::NAN);
        rep.insert("inf".into(), f64::INFINITY);
        rep.insert("ninf".into(), f64::NEG_INFINITY);
        rep.insert("x".into(), 0.25);
        let s = SeedState {
            seed: 3,
            adapted: vec![rep.clone()],
            stages: vec![StageResult {
                report: rep,
                ..StageResult::default()
            }],
            ..SeedState::default()
        };
        s.save(&path).unwrap();
        let back = SeedState::load_or_new(&path, 0).unwrap();
        let r = &back.stages[0].report;
        assert!(r["nan"].is_nan() && back.adapted[0]["nan"].is_nan());
        assert_eq!(
            (r["inf"], r["ninf"], r["x"]),
            (f64::INFINITY, f64::NEG_INFINITY, 0.25)
        );
        // Files written before: `null` for a non-finite value.
        std::fs::write(&path, r#"{"seed":1,"pi0":null,"data_done":[],"adapted":[{"k":null}],"stages":[],"score":null}"#).unwrap();
        assert!(SeedState::load_or_new(&path, 0).unwrap().adapted[0]["k"].is_nan());
        let _ = std::fs::remove_dir_all(dir);
    }

    /// A seed records each machine that works on it once, in order, and a resume on a machine
    /// of another fingerprint names the previous one; files written before have none.
    #[test]
    fn a_seed_records_the_arithmetic_of_the_machines_that_computed_it() {
        let old = r#"{"seed":1,"pi0":null,"data_done":[],"adapted":[],"stages":[],"score":null}"#;
        let mut s: SeedState = serde_json::from_str(old).unwrap();
        assert!(s.arithmetic.is_empty());
        assert_eq!(s.note_arithmetic("aa"), None);
        assert_eq!(s.note_arithmetic("aa"), None);
        assert_eq!(s.note_arithmetic("bb"), Some("aa".into()));
        assert_eq!(s.note_arithmetic("bb"), None);
        assert_eq!(s.arithmetic, ["aa", "bb"]);
        let back: SeedState = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(back.arithmetic, ["aa", "bb"]);
        let fresh = serde_json::to_string(&SeedState::default()).unwrap();
        assert!(
            !fresh.contains("arithmetic"),
            "left out while empty: {fresh}"
        );
    }
}
