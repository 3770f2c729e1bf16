//! The `serl-bench` binary: `env trace` prints exactly the Gymnasium reference trace, `env bench`
//! ends with a JSON line, and bad input gives exit code 1 with a message that says what to do.
use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_serl-bench"))
}

fn tmp(name: &str, contents: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("serl-bench-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, contents).unwrap();
    p
}

#[test]
fn env_trace_prints_the_gymnasium_trace_line_by_line() {
    let fx_path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/parity/hopper_small_actions_terminates.json");
    let fx: Value = serde_json::from_str(&std::fs::read_to_string(fx_path).unwrap()).unwrap();
    let state = tmp("state.json", &fx["state"].to_string());
    // Append extra actions: the trace must stop at the terminating step anyway.
    let mut actions = fx["actions"].as_array().unwrap().clone();
    actions.extend(actions.clone());
    let actions = tmp("actions.json", &Value::Array(actions).to_string());
    let out = bin()
        .args(["env", "trace", "--env", "Hopper-v5", "--state"])
        .arg(&state)
        .arg("--actions")
        .arg(&actions)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let want = fx["steps"].as_array().unwrap();
    assert_eq!(lines.len(), want.len(), "stops after the terminating step");
    for (got, want) in lines.iter().zip(want) {
        assert_eq!(got, want, "bit-exact obs/reward/terminated/truncated");
    }
    assert_eq!(lines.last().unwrap()["terminated"], Value::Bool(true));
}

#[test]
fn env_bench_ends_with_a_json_line() {
    let out = bin()
        .args(["env", "bench", "--env", "hopper", "--steps", "2000"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let last: Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(last["env"], "Hopper-v5");
    assert_eq!(last["steps"], 2000);
    assert!(last["steps_per_sec"].as_f64().unwrap() > 0.0);
    let out = bin()
        .args([
            "env",
            "bench",
            "--env",
            "hopper",
            "--steps",
            "2000",
            "--envs",
            "4",
            "--workers",
            "2",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    let last: Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(
        (last["envs"].as_u64(), last["workers"].as_u64()),
        (Some(4), Some(2))
    );
}

#[test]
fn env_info_and_check_and_list_work() {
    let out = bin()
        .args(["env", "info", "--env", "ant", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["id"], "Ant-v5");
    assert!(v["sensor_panel"].as_array().unwrap().len() > 50);
    assert!(v["patch_panel"].is_null());
    // A game's sensors are the patches of the pixel schedule's grid, tiling the whole frame.
    let out = bin()
        .args(["env", "info", "--env", "freeway", "--json"])
        .output()
        .unwrap();
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let patches = v["patch_panel"]["patches"].as_array().unwrap();
    assert_eq!(patches.len(), 16);
    let area: u64 = patches
        .iter()
        .map(|r| {
            let r: Vec<u64> = r
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_u64().unwrap())
                .collect();
            (r[1] - r[0]) * (r[3] - r[2])
        })
        .sum();
    assert_eq!(area, 210 * 160);
    let out = bin()
        .args(["env", "check", "--env", "walker"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let out = bin().args(["env", "list"]).output().unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    for id in ["Hopper-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5"] {
        assert!(text.contains(id));
    }
}

fn fails_with(args: &[&str], needle: &str) {
    let out = bin().args(args).output().unwrap();
    assert_eq!(out.status.code(), Some(1), "{args:?} should fail");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(needle),
        "{args:?}: stderr {err:?} lacks {needle:?}"
    );
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
}

#[test]
fn bad_input_on_the_command_line_is_a_clear_error() {
    fails_with(
        &["env", "info", "--env", "hoppr"],
        "did you mean `Hopper-v5`",
    );
    fails_with(
        &["env", "info", "--env", "hopper", "--set", "reset_noise=1"],
        "did you mean `reset_noise_scale`",
    );
    fails_with(
        &["env", "info", "--env", "hopper", "--set", "frame_skip"],
        "key=value",
    );
    let state = tmp(
        "s.json",
        "{\"qpos\": [0, 1.25, 0, 0, 0, 0], \"qvel\": [0, 0, 0, 0, 0, 0]}",
    );
    let bad_state = tmp("bad.json", "{\"qpos\": [0, 1.25");
    let short_state = tmp(
        "short.json",
        "{\"qpos\": [0, 1.25], \"qvel\": [0, 0, 0, 0, 0, 0]}",
    );
    let actions = tmp("a.json", "[[0.1, 0.2, 0.3]]");
    let bad_actions = tmp("ba.json", "[[0.1, 0.2]]");
    let s = state.to_str().unwrap();
    let a = actions.to_str().unwrap();
    fails_with(
        &[
            "env",
            "trace",
            "--env",
            "hopper",
            "--state",
            "/nonexistent.json",
            "--actions",
            a,
        ],
        "cannot read",
    );
    fails_with(
        &[
            "env",
            "trace",
            "--env",
            "hopper",
            "--state",
            bad_state.to_str().unwrap(),
            "--actions",
            a,
        ],
        "not a physics state",
    );
    fails_with(
        &[
            "env",
            "trace",
            "--env",
            "hopper",
            "--state",
            short_state.to_str().unwrap(),
            "--actions",
            a,
        ],
        "2 qpos values, this model needs 6",
    );
    fails_with(
        &[
            "env",
            "trace",
            "--env",
            "hopper",
            "--state",
            s,
            "--actions",
            bad_actions.to_str().unwrap(),
        ],
        "action 0 has 2 numbers",
    );
    fails_with(
        &["env", "bench", "--env", "hopper", "--steps", "0"],
        "at least 1",
    );
}

/// Output into a pipe whose reader has gone (`serl-bench describe lapse | head`) ends the program
/// by SIGPIPE, as other Unix tools, instead of a panic in `println!`. The reading end is closed
/// before the program has started writing.
#[test]
fn a_closed_pipe_ends_quietly() {
    let mut child = bin()
        .args(["describe", "lapse"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
}

/// `env render` writes the kept frames and a strip of them as PNGs, raw and at a stage of the
/// pixel schedule; a vector task is refused before anything is written.
#[test]
fn env_render_writes_pong_frames_raw_and_evolved() {
    let dir = std::env::temp_dir().join(format!("serl-render-{}", std::process::id()));
    for (sub, extra) in [
        ("raw", vec![]),
        ("stage2", vec!["--schedule", "paper", "--stage", "2"]),
    ] {
        let out = dir.join(sub);
        let o = bin()
            .args([
                "env", "render", "--env", "pong", "--frames", "61", "--every", "30",
            ])
            .args(["--out", out.to_str().unwrap()])
            .args(&extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let mut names: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(
            names,
            [
                "animation.gif",
                "frame-00000.png",
                "frame-00030.png",
                "frame-00060.png",
                "strip.png"
            ]
        );
        let png = std::fs::read(out.join("strip.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let gif = std::fs::read(out.join("animation.gif")).unwrap();
        assert_eq!(&gif[..6], b"GIF89a");
    }
    let raw = std::fs::read(dir.join("raw/frame-00030.png")).unwrap();
    let evolved = std::fs::read(dir.join("stage2/frame-00030.png")).unwrap();
    assert_ne!(raw, evolved, "stage 2 hides patches and adds distractors");
    let out = dir.join("hopper");
    fails_with(
        &[
            "env",
            "render",
            "--env",
            "hopper",
            "--out",
            out.to_str().unwrap(),
        ],
        "vector observations",
    );
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(dir);
}

/// `train --algo dqn` runs the ALE stack on Pong and writes its run folder; a MuJoCo task is
/// refused before anything is written.
#[test]
fn train_dqn_on_pong_writes_its_run_folder() {
    let dir = std::env::temp_dir().join(format!("serl-dqn-{}", std::process::id()));
    let out = dir.join("pong");
    let o = bin()
        .args(["train", "--algo", "dqn", "--env", "pong", "--steps", "600"])
        .args(["--eval-episodes", "1", "--out", out.to_str().unwrap()])
        .args(["--dqn", "n_step=3"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "config.json",
        "metrics.csv",
        "summary.json",
        "policy/net.json",
        "policy/weights.bin",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(s["final_return"].as_f64().unwrap() >= -21.0);
    // The saved Q-network plays again through `eval`, on the pipeline it was trained with.
    let o = eval_once(&out, "pong");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(e["mean_return"].as_f64().unwrap() >= -21.0, "{e}");
    assert!(e["attacked_mean_return"].is_null(), "{e}");
    let cfg: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["dqn"]["n_step"], 3);
    // It plays the frames `env render --policy` draws, raw and at an evolution stage.
    for (name, extra) in [
        ("raw", vec![]),
        ("stage3", vec!["--schedule", "paper", "--stage", "3"]),
    ] {
        let r = dir.join(name);
        let o = bin()
            .args([
                "env", "render", "--env", "pong", "--frames", "40", "--every", "10",
            ])
            .args([
                "--policy",
                out.to_str().unwrap(),
                "--out",
                r.to_str().unwrap(),
            ])
            .args(&extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        for f in [
            "frame-00000.png",
            "frame-00030.png",
            "strip.png",
            "animation.gif",
        ] {
            assert!(r.join(f).is_file(), "{name}: {f}");
        }
        assert!(!r.join("frame-00040.png").exists());
    }
    // The random floor through the same pipeline, in eval and in the run's summary.
    let o = bin()
        .args(["eval", "--random", "--env", "pong", "--episodes", "1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e: Value = serde_json::from_slice(&o.stdout).unwrap();
    let m = e["mean_return"].as_f64().unwrap();
    assert!(
        (-21.0..=21.0).contains(&m) && e["policy"] == "random",
        "{e}"
    );
    assert_eq!(s["random_returns"].as_array().unwrap().len(), 1, "{s}");
    fails_with(
        &["eval", "--random", "--env", "hopper"],
        "vector observations",
    );
    let o = bin().args(["eval", "--env", "pong"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "a usage error");
    assert!(String::from_utf8_lossy(&o.stderr).contains("--policy"));
    let (o, r) = (out.to_str().unwrap(), dir.join("freeway"));
    fails_with(
        &[
            "env",
            "render",
            "--env",
            "freeway",
            "--policy",
            o,
            "--out",
            r.to_str().unwrap(),
        ],
        "was trained on PongNative-v0",
    );
    assert!(!r.exists());
    let bad = dir.join("hopper");
    for (set, want) in [
        ("nope=1", "not a DQN setting"),
        ("n_step=three", "a value of the wrong type"),
    ] {
        let (b, d) = (bad.to_str().unwrap(), "--dqn");
        fails_with(
            &[
                "train", "--algo", "dqn", "--env", "pong", "--out", b, d, set,
            ],
            want,
        );
    }
    fails_with(
        &[
            "train",
            "--algo",
            "dqn",
            "--env",
            "hopper",
            "--out",
            bad.to_str().unwrap(),
        ],
        "image observations",
    );
    let b = bad.to_str().unwrap();
    let zero = [
        "train",
        "--algo",
        "dqn",
        "--env",
        "pong",
        "--out",
        b,
        "--threads",
        "0",
    ];
    fails_with(&zero, "--threads must be ≥ 1");
    let never = [&zero[..zero.len() - 2], &["--eval-every", "0"]].concat();
    fails_with(&never, "--eval-every must be ≥ 1");
    let keep = [&zero[..zero.len() - 2], &["--keep-every", "0"]].concat();
    fails_with(&keep, "--keep-every must be ≥ 1");
    let ppo = ["train", "--algo", "ppo", "--env", "hopper", "--out", b];
    fails_with(
        &[&ppo[..], &["--eval-every", "9"]].concat(),
        "needs --algo dqn",
    );
    fails_with(
        &[&ppo[..], &["--keep-every", "9"]].concat(),
        "needs --algo dqn",
    );
    assert!(!bad.exists());
    let _ = std::fs::remove_dir_all(dir);
}

/// `serl-bench eval` of the policy at `policy` on `game`: one greedy episode, no attack.
fn eval_once(policy: &std::path::Path, game: &str) -> std::process::Output {
    bin()
        .args(["eval", "--policy", policy.to_str().unwrap(), "--env", game])
        .args(["--episodes", "1", "--attack-eps", "0"])
        .output()
        .unwrap()
}

/// `serl-bench average` on a run of [`train_dqn_resumes_bit_exactly_after_a_kill`]: one snapshot
/// is its own mean, the mean of the snapshot and the final policy plays, and an existing network
/// is not overwritten.
fn averages_the_run(dir: &std::path::Path, run: &std::path::Path) {
    let average = |out: &std::path::Path, inputs: &[&std::path::Path]| {
        let mut c = bin();
        c.args(["average", "--out", out.to_str().unwrap()]);
        inputs.iter().for_each(|p| {
            c.arg(p);
        });
        c.output().unwrap()
    };
    let (snap, one, two) = (run.join("snapshots/1500"), dir.join("one"), dir.join("two"));
    let o = average(&one, &[&snap]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let w = |d: &std::path::Path| std::fs::read(d.join("weights.bin")).unwrap();
    assert_eq!(w(&one), w(&snap));
    let o = average(&two, &[&snap, run]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_ne!(w(&two), w(&snap));
    let o = eval_once(&two, "pong");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = average(&two, &[&snap]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("already holds a network"));
}

/// `train --algo dqn` killed after its first checkpoint and started again with the same command
/// ends with the Q-network and metrics of the run that was never interrupted; the checkpoint is
/// gone once the results are saved, and another command's checkpoint is refused.
#[test]
fn train_dqn_resumes_bit_exactly_after_a_kill() {
    let dir = std::env::temp_dir().join(format!("serl-dqn-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let args = |out: &std::path::Path| {
        let mut c = bin();
        c.args(["train", "--algo", "dqn", "--env", "pong", "--steps", "3000"])
            .args(["--checkpoint-every", "1", "--eval-episodes", "1"])
            .args(["--eval-every", "1000", "--keep-every", "1500"])
            .args([
                "--dqn",
                "conv=[]",
                "--dqn",
                "hidden=[8]",
                "--dqn",
                "learning_starts=1000",
            ])
            .args(["--dqn", "n_step=3", "--out", out.to_str().unwrap()]);
        c
    };
    let (full, cut) = (dir.join("full"), dir.join("cut"));
    let o = args(&full).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut child = args(&cut)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let state = cut.join("checkpoint/state/state.json");
    let t0 = std::time::Instant::now();
    while !state.is_file() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "finished before its checkpoint"
        );
        assert!(t0.elapsed().as_secs() < 300, "no checkpoint after 300 s");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!cut.join("summary.json").exists());
    // The stopped run plays from its checkpoint's Q-network, and says at which step.
    let eval = |game: &str| eval_once(&cut, game);
    let o = eval("pong");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e: Value = serde_json::from_slice(&o.stdout).unwrap();
    let saved: Value = serde_json::from_slice(&std::fs::read(&state).unwrap()).unwrap();
    assert_eq!(e["checkpoint_step"], saved["steps"]);
    assert!(e["mean_return"].as_f64().unwrap() >= -21.0);
    let o = eval("freeway");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("trained on PongNative-v0"));
    let o = args(&cut).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("resuming from the training checkpoint"),
        "{err}"
    );
    let read = |d: &std::path::Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(
        read(&full, "policy/weights.bin"),
        read(&cut, "policy/weights.bin")
    );
    assert_eq!(read(&full, "metrics.csv"), read(&cut, "metrics.csv"));
    // The evaluations at 1,000 and 2,000 steps, made before the checkpoint at 2,048, are kept,
    // with the returns of the run that was never stopped; the best is saved as a policy.
    let evals = |d: &std::path::Path| {
        let text = String::from_utf8(read(d, "evaluations.csv")).unwrap();
        let rows = text.lines().skip(1).map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].to_string(), f[2].to_string(), f[3].to_string())
        });
        rows.collect::<Vec<_>>()
    };
    let steps: Vec<String> = evals(&full).into_iter().map(|r| r.0).collect();
    assert_eq!(steps, ["1000", "2000"]);
    assert_eq!(evals(&full), evals(&cut));
    assert!(cut.join("policy-best/net.json").is_file());
    // The snapshot at 1,500 steps (`--keep-every`), made before the checkpoint, is the one of the
    // run that was never stopped; averaged with the final policy it is a policy `eval` plays.
    let snap = "snapshots/1500/weights.bin";
    assert_eq!(read(&full, snap), read(&cut, snap));
    assert_ne!(read(&full, snap), read(&full, "policy/weights.bin"));
    averages_the_run(&dir, &full);
    assert!(!cut.join("checkpoint").exists());
    let s: Value = serde_json::from_slice(&read(&cut, "summary.json")).unwrap();
    assert_eq!(s["resumed"], true);
    // A checkpoint left by one command is not resumed by another.
    let other = dir.join("other");
    let mut child = args(&other)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    while !other.join("checkpoint/state/state.json").is_file() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "finished before its checkpoint"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let o = args(&other)
        .args(["--dqn", "learning_rate=0.001"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("checkpoint of another run"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(dir);
}
