//! `serl-bench train` / `eval`: the run folder's files, and clear errors for bad input.
use serde_json::Value;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_serl-bench"))
}

#[test]
fn train_writes_metrics_policy_and_summary_and_eval_reads_them() {
    let out = std::env::temp_dir().join(format!("serl-bench-train-{}", std::process::id()));
    let o = bin()
        .args([
            "train",
            "--algo",
            "ppo",
            "--env",
            "hopper",
            "--steps",
            "4096",
            "--seed",
            "2",
            "--eval-episodes",
            "2",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "algo",
        "env",
        "steps",
        "seed",
        "final_return",
        "wall_s",
        "env_steps_per_sec",
    ] {
        assert!(!summary[key].is_null(), "summary.json lacks {key}");
    }
    assert_eq!(summary["steps"], 4096);
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert!(
        csv.lines()
            .next()
            .unwrap()
            .contains("charts/episodic_return,")
    );
    assert_eq!(csv.lines().count(), 3, "header + 2 iterations");
    let o = bin()
        .args([
            "eval",
            "--env",
            "hopper",
            "--episodes",
            "2",
            "--seed",
            "1000",
            "--policy",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ev: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        ev["mean_return"], summary["final_return"],
        "eval with the same seeds reproduces the summary"
    );
    // A Hopper policy on HalfCheetah is refused, and so is a corrupt policy.
    let o = bin()
        .args(["eval", "--env", "halfcheetah", "--policy"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("this env has 17 and 6"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::write(out.join("policy/actor.mlp"), b"garbage").unwrap();
    let o = bin()
        .args(["eval", "--env", "hopper", "--policy"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("bad magic"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn unknown_algorithms_and_bad_budgets_are_clear_errors() {
    let o = bin()
        .args([
            "train",
            "--algo",
            "ppp",
            "--env",
            "hopper",
            "--out",
            "/tmp/never",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("did you mean `ppo`"));
    let o = bin()
        .args([
            "train",
            "--algo",
            "ppo",
            "--env",
            "hopper",
            "--steps",
            "100",
            "--out",
            "/tmp/never",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("at most total_steps"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
