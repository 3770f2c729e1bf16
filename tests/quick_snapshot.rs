//! A labelled snapshot of quick-preset runs on Hopper-v5, seed 0, all five stages of the `paper`
//! schedule (Table 2): Lapse, and the Offline, RL-GAN, FPT, PAD, LUSR and CUP baselines (Offline, FPT, LUSR and CUP
//! take Lapse's π_0 from the shared cache, RL-GAN and PAD train their own, CUP its sources). It pins J_0(π_0), each stage's J_n(π_n) and κ_n (Eq. 9; Lapse only) and the
//! normalised score 100 · (1/N) Σ_n J_n/J_0 (§4.2) to the numbers in
//! tests/fixtures/quick-snapshot-{lapse,offline,rl-gan,fpt,pad,lusr,cup}-hopper.json, to a relative 1e-9, so that a
//! refactor that changes any number shows. When a change of numbers is intended, regenerate the
//! fixtures with `SERL_UPDATE_SNAPSHOT=1 cargo test --test quick_snapshot` and commit them with
//! the reason.
mod support;

use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use support::{num, ok, quick, read_json, scratch, stages};

const REL: f64 = 1e-9;

fn fixture(algo: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(format!("quick-snapshot-{algo}-hopper.json"))
}

/// The pinned numbers of a finished run's results.json.
fn snapshot(algo: &str, out: &Path) -> Value {
    let r = read_json(&out.join("results.json"));
    let s = &r["seeds"][0];
    let st: Vec<Value> = stages(s)
        .iter()
        .map(|x| {
            json!({
                "stage": x["stage"],
                "j": num(&x["j"], "j"),
                "kappa": x["report"].get("kappa").cloned().unwrap_or(Value::Null),
            })
        })
        .collect();
    json!({
        "what": format!("serl-bench --algo {algo} --env hopper --preset quick --seeds 0 (all stages)"),
        "regenerate": "SERL_UPDATE_SNAPSHOT=1 cargo test --test quick_snapshot",
        "seed": s["seed"],
        "j0": num(&s["pi0"]["j0"], "j0"),
        "stages": st,
        "score": num(&s["score"], "score"),
        "score_mean": num(&r["score_mean"], "score_mean"),
    })
}

fn differs(a: &Value, b: &Value) -> bool {
    match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => (x - y).abs() > REL * y.abs().max(1e-300),
        _ => a != b,
    }
}

/// Every pinned number that moved, as "what: now X, snapshot Y" lines.
fn changes(now: &Value, want: &Value) -> Vec<String> {
    let mut out = Vec::new();
    let mut check = |what: String, a: &Value, b: &Value| {
        if differs(a, b) {
            out.push(format!("{what}: now {a}, snapshot {b}"));
        }
    };
    for k in ["seed", "j0", "score", "score_mean"] {
        check(k.to_string(), &now[k], &want[k]);
    }
    let (a, b) = (stages(now), stages(want));
    check("number of stages".into(), &json!(a.len()), &json!(b.len()));
    for (x, y) in a.iter().zip(b) {
        for k in ["stage", "j", "kappa"] {
            check(format!("stage {} {k}", y["stage"]), &x[k], &y[k]);
        }
    }
    out
}

/// Compares `algo`'s run in `out` with its fixture (or rewrites the fixture on request); returns
/// the differences.
fn compare(algo: &str, out: &Path) -> Vec<String> {
    let now = snapshot(algo, out);
    let path = fixture(algo);
    if std::env::var_os("SERL_UPDATE_SNAPSHOT").is_some_and(|v| v == "1") {
        std::fs::write(&path, serde_json::to_string_pretty(&now).unwrap() + "\n").unwrap();
        println!("rewrote {}", path.display());
        return Vec::new();
    }
    assert!(
        path.is_file(),
        "no snapshot {}: generate it with SERL_UPDATE_SNAPSHOT=1",
        path.display()
    );
    changes(&now, &read_json(&path))
        .into_iter()
        .map(|c| format!("{algo}: {c}"))
        .collect()
}

#[test]
fn quick_runs_on_hopper_reproduce_their_snapshot() {
    let t0 = std::time::Instant::now();
    let cache = scratch("snapshot-cache");
    let mut diffs = Vec::new();
    for algo in ["lapse", "offline", "rl-gan", "fpt", "pad", "lusr", "cup"] {
        let out = scratch(&format!("snapshot-{algo}"));
        ok(&quick(algo, &out, &cache, &["--seeds", "0"]));
        assert_eq!(
            stages(&read_json(&out.join("results.json"))["seeds"][0]).len(),
            5
        );
        diffs.extend(compare(algo, &out));
        let _ = std::fs::remove_dir_all(out);
    }
    let _ = std::fs::remove_dir_all(cache);
    println!("seven quick runs in {:.1} s", t0.elapsed().as_secs_f64());
    assert!(
        diffs.is_empty(),
        "numbers changed: if intended, regenerate with SERL_UPDATE_SNAPSHOT=1 \
         (SERL_UPDATE_SNAPSHOT=1 cargo test --test quick_snapshot)\n{}",
        diffs.join("\n")
    );
}
