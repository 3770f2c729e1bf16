//! A labelled snapshot of quick-preset runs on Hopper-v5, seed 0, all five stages of the `paper`
//! schedule (Table 2): Lapse, and the Offline, RL-GAN, FPT, PAD, LUSR and CUP baselines (Offline, FPT, LUSR and CUP
//! take Lapse's π_0 from the shared cache, RL-GAN and PAD train their own, CUP its sources). It pins J_0(π_0), each stage's J_n(π_n) and κ_n (Eq. 9; Lapse only) and the
//! normalised score 100 · (1/N) Σ_n J_n/J_0 (§4.2) to the numbers in
//! tests/fixtures/quick-snapshot/<fingerprint>/quick-snapshot-{lapse,offline,rl-gan,fpt,pad,lusr,cup}-hopper.json,
//! to a relative 1e-9, so that a refactor that changes any number shows.
//!
//! The numbers are this machine's: the same seed gives other numbers on a CPU whose matrix kernels sum
//! in another order (`serl_algos::nn::fingerprint`), so the fixtures are kept per arithmetic
//! fingerprint. On a machine whose fingerprint has no fixtures the test cannot pin numbers; it checks
//! instead that a second Lapse run (its π_0 trained again in a fresh cache) repeats the first bit
//! for bit, and says so. When a change of numbers is intended, regenerate the fixtures with
//! `SERL_UPDATE_SNAPSHOT=1 cargo test --test quick_snapshot` and commit them with the reason: that
//! writes this machine's folder and removes the other machines' (stale after the change).
mod support;

use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use support::{num, ok, quick, read_json, scratch, stages};

const REL: f64 = 1e-9;

/// The fixtures' folder of every machine.
fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/quick-snapshot")
}

/// This machine's fixtures' folder (its fingerprint computed once).
fn machine_dir() -> PathBuf {
    static FINGERPRINT: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    fixtures().join(FINGERPRINT.get_or_init(serl_algos::nn::arithmetic_fingerprint_hex))
}

fn fixture(algo: &str) -> PathBuf {
    machine_dir().join(format!("quick-snapshot-{algo}-hopper.json"))
}

fn updating() -> bool {
    std::env::var_os("SERL_UPDATE_SNAPSHOT").is_some_and(|v| v == "1")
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
    if updating() {
        std::fs::create_dir_all(machine_dir()).unwrap();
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

/// After a rewrite, the other machines' folders are stale: removed.
fn drop_other_machines() {
    for e in std::fs::read_dir(fixtures()).unwrap().flatten() {
        if e.path() != machine_dir() && e.path().is_dir() {
            std::fs::remove_dir_all(e.path()).unwrap();
            println!("removed the stale {}", e.path().display());
        }
    }
}

/// No fixtures for this machine: a second Lapse run, with π_0 trained again, must repeat the first.
fn repeat_lapse(first: &Value) -> Vec<String> {
    let (out, cache) = (
        scratch("snapshot-lapse-again"),
        scratch("snapshot-cache-again"),
    );
    ok(&quick("lapse", &out, &cache, &["--seeds", "0"]));
    let again = snapshot("lapse", &out);
    let _ = std::fs::remove_dir_all(out);
    let _ = std::fs::remove_dir_all(cache);
    changes(&again, first)
        .into_iter()
        .map(|c| format!("lapse, second run: {c}"))
        .collect()
}

#[test]
fn quick_runs_on_hopper_reproduce_their_snapshot() {
    let t0 = std::time::Instant::now();
    let pinned = machine_dir().is_dir() || updating();
    let cache = scratch("snapshot-cache");
    let (mut diffs, mut lapse) = (Vec::new(), Value::Null);
    for algo in ["lapse", "offline", "rl-gan", "fpt", "pad", "lusr", "cup"] {
        let out = scratch(&format!("snapshot-{algo}"));
        ok(&quick(algo, &out, &cache, &["--seeds", "0"]));
        assert_eq!(
            stages(&read_json(&out.join("results.json"))["seeds"][0]).len(),
            5
        );
        if pinned {
            diffs.extend(compare(algo, &out));
        } else if algo == "lapse" {
            lapse = snapshot(algo, &out);
        }
        let _ = std::fs::remove_dir_all(out);
    }
    let _ = std::fs::remove_dir_all(cache);
    if updating() {
        drop_other_machines();
    }
    if !pinned {
        println!(
            "no snapshot for this machine's arithmetic ({}): checked that Lapse repeats itself \
             instead; pin this machine's numbers with SERL_UPDATE_SNAPSHOT=1",
            machine_dir().display()
        );
        diffs.extend(repeat_lapse(&lapse));
    }
    println!("seven quick runs in {:.1} s", t0.elapsed().as_secs_f64());
    assert!(
        diffs.is_empty(),
        "numbers changed: if intended, regenerate with SERL_UPDATE_SNAPSHOT=1 \
         (SERL_UPDATE_SNAPSHOT=1 cargo test --test quick_snapshot)\n{}",
        diffs.join("\n")
    );
}
