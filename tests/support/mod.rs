//! Helpers shared by the tests that drive the `serl-bench` binary through quick protocol runs and
//! read what they wrote (results.json, state.json). Each test binary uses a part of them.
#![allow(dead_code)]
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_serl-bench"))
}

/// A fresh, empty folder under the system temp dir (outside the workspace), unique per process.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("serl-bench-pin-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// `serl-bench --algo ALGO --env hopper --preset quick --out OUT --cache CACHE EXTRA…`.
pub fn quick(algo: &str, out: &Path, cache: &Path, extra: &[&str]) -> Output {
    bin()
        .args(["--algo", algo, "--env", "hopper", "--preset", "quick"])
        .arg("--out")
        .arg(out)
        .arg("--cache")
        .arg(cache)
        .args(extra)
        .output()
        .expect("serl-bench starts")
}

/// Panics with the run's output unless it succeeded.
pub fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

pub fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

pub fn num(v: &Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {v}"))
}

/// The stage entries of seed entry `seed` of a results.json.
pub fn stages(seed: &Value) -> &Vec<Value> {
    seed["stages"].as_array().expect("a stages array")
}

/// `got` equals `want` element by element to a relative `tol` (f32 outputs checked against burn).
pub fn close(got: &[f32], want: &[f32], tol: f32, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol * (1.0 + w.abs()),
            "{what}[{i}]: {g} vs burn {w}"
        );
    }
}

/// Makes a finished run of `stages` stages look killed during stage 2's data collection: its
/// seed folder's state.json keeps π_0 and stage 1 only, and the later datasets and policies are
/// removed. A rerun then loads stage 1's saved policy and redoes the rest.
pub fn forget_after_stage_1(seed_dir: &Path, stages: usize) {
    let path = seed_dir.join("state.json");
    let mut s = read_json(&path);
    s["data_done"] = serde_json::json!([0]);
    s["adapted"].as_array_mut().unwrap().truncate(1);
    s["stages"].as_array_mut().unwrap().truncate(1);
    s["score"] = Value::Null;
    std::fs::write(&path, serde_json::to_string_pretty(&s).unwrap()).unwrap();
    for n in 1..stages {
        std::fs::remove_file(seed_dir.join(format!("data-{n}.npz"))).unwrap();
        std::fs::remove_dir_all(seed_dir.join(format!("policy-stage-{}", n + 1))).unwrap();
    }
}
