//! The SERL protocol end to end through the command line, in the quick preset: a Lapse run with
//! its outputs, determinism for a seed (a second run from the cached π_0 gives the same numbers),
//! resuming after an interruption between phases and after a kill during π_0's pretraining, two runs needing one π_0 at once (trained once, under the cache lock; a killed holder never blocks), refusal of a mismatched config and of a corrupt
//! checkpoint, and clear errors for unknown algorithms and config keys.
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_serl-bench"))
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("serl-bench-protocol-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A quick Lapse run of seed 0 on Hopper into `out`, π_0 from / into `cache`.
fn command(out: &Path, cache: &Path, extra: &[&str]) -> Command {
    let mut c = bin();
    c.args([
        "--algo", "lapse", "--env", "hopper", "--preset", "quick", "--seeds", "0",
    ])
    .arg("--out")
    .arg(out)
    .arg("--cache")
    .arg(cache)
    .args(extra);
    c
}

fn run(out: &Path, cache: &Path, extra: &[&str]) -> std::process::Output {
    command(out, cache, extra).output().expect("runs")
}

/// A one-stage quick run with `--set`s in a scratch folder `name`; `read` takes what it needs
/// from the finished folder before the folder is removed.
fn one_stage<T>(name: &str, cache: &Path, sets: &[&str], read: impl FnOnce(&Path) -> T) -> T {
    let out = scratch(name);
    let mut extra = vec!["--stages", "1"];
    for s in sets {
        extra.extend(["--set", s]);
    }
    ok(&run(&out, cache, &extra));
    let v = read(&out);
    let _ = std::fs::remove_dir_all(out);
    v
}

fn ok(o: &std::process::Output) {
    assert!(
        o.status.success(),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn stage_returns(out: &Path) -> Vec<f64> {
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let s = &r["seeds"][0];
    std::iter::once(s["pi0"]["j0"].as_f64().unwrap())
        .chain(
            s["stages"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x["j"].as_f64().unwrap()),
        )
        .collect()
}

#[test]
fn the_quick_protocol_runs_resumes_and_refuses_mismatches() {
    let t0 = std::time::Instant::now();
    let (a, cache) = (scratch("a"), scratch("cache"));
    let o = run(&a, &cache, &[]);
    ok(&o);
    let first = t0.elapsed().as_secs_f64();
    // Outputs of a finished run.
    for f in [
        "config.toml",
        "results.json",
        "stages.csv",
        "returns.png",
        "kappa.png",
    ] {
        assert!(a.join(f).is_file(), "missing {f}");
    }
    let csv = std::fs::read_to_string(a.join("stages.csv")).unwrap();
    let width = |l: &str| l.split(',').count();
    let header = csv.lines().next().unwrap();
    assert_eq!(
        csv.lines().count(),
        7,
        "header, π_0 and five stages:\n{csv}"
    );
    assert!(
        csv.lines().all(|l| width(l) == width(header)),
        "rows and header of stages.csv differ in width:\n{csv}"
    );
    let j = stage_returns(&a);
    assert_eq!(j.len(), 6, "J_0 and five stages: {j:?}");
    assert!(j.iter().all(|x| x.is_finite()));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("results.json")).unwrap()).unwrap();
    let st = &r["seeds"][0]["stages"][0];
    let kappa = st["report"]["kappa"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&kappa));
    assert_eq!(
        st["report"]["beta"].as_f64().unwrap(),
        0.0,
        "β_1 = 0 (Eq. 7)"
    );
    assert!(st["variants"]["recon"].is_number() && st["variants"]["offline"].is_number());
    let score = r["score_mean"].as_f64().unwrap();
    let expect = 100.0 * j[1..].iter().sum::<f64>() / 5.0 / j[0];
    assert!((score - expect).abs() < 1e-9, "{score} vs {expect}");

    // Determinism: a second folder, π_0 from the cache, the same numbers.
    let b = scratch("b");
    let o = run(&b, &cache, &[]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("from the cache"));
    assert_eq!(stage_returns(&b), j);

    // Resume: forget everything after stage 2's data collection (as if killed during its
    // adaptation), then run again: it picks up there and ends with the same numbers.
    let state_path = b.join("seed-0/state.json");
    let mut state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&state_path).unwrap()).unwrap();
    state["data_done"] = serde_json::json!([0, 1]);
    state["adapted"].as_array_mut().unwrap().truncate(1);
    state["stages"].as_array_mut().unwrap().truncate(1);
    state["score"] = serde_json::Value::Null;
    std::fs::write(&state_path, state.to_string()).unwrap();
    std::fs::remove_file(b.join("results.json")).unwrap();
    let o = run(&b, &cache, &[]);
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("resuming"), "{err}");
    assert!(!err.contains("stage 1 J"), "stage 1 was redone: {err}");
    assert_eq!(stage_returns(&b), j);

    // Killed during π_0's pretraining (fresh cache): the rerun resumes from the training
    // checkpoint and ends with the same π_0 (byte for byte) and the same numbers.
    let (c, cache2) = (scratch("c"), scratch("cache2"));
    let mut child = bin()
        .args([
            "--algo", "lapse", "--env", "hopper", "--preset", "quick", "--seeds", "0",
        ])
        .arg("--out")
        .arg(&c)
        .arg("--cache")
        .arg(&cache2)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let ck = c.join("seed-0/pi0-train/checkpoint/state/state.json");
    let waited = std::time::Instant::now();
    while !ck.is_file() && waited.elapsed().as_secs() < 300 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(ck.is_file(), "no training checkpoint appeared");
    let o = run(&c, &cache2, &[]);
    ok(&o);
    assert_eq!(stage_returns(&c), j);
    let pi0 = |cache: &Path| {
        let entry = std::fs::read_dir(cache)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.join("done").is_file())
            .expect("a cache entry");
        std::fs::read(entry.join("actor.mlp")).unwrap()
    };
    assert_eq!(pi0(&cache2), pi0(&cache), "resumed π_0 differs");
    assert!(
        !c.join("seed-0/pi0-train").exists(),
        "the training folder is removed once π_0 is cached"
    );

    // Another config in the same folder is refused.
    let o = run(&b, &cache, &["--set", "lapse.recon.iterations=301"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("another config"));

    // A corrupt checkpoint is refused with a message naming it.
    let mut state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&state_path).unwrap()).unwrap();
    state["stages"].as_array_mut().unwrap().truncate(1);
    std::fs::write(&state_path, state.to_string()).unwrap();
    std::fs::write(b.join("seed-0/policy-stage-2/ensemble.json"), "{not json").unwrap();
    let o = run(&b, &cache, &[]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("ensemble.json") && err.contains("corrupt"),
        "{err}"
    );
    println!(
        "first quick run {first:.1} s, whole test {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    for d in [a, b, c, cache, cache2] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn a_small_kappa_prunes_pi0_and_every_component_still_acts() {
    // κ = 0.1 < the 0.2 pruning threshold: π_0 leaves the ensemble at stage 1, yet π^recon_1 =
    // π_0 ∘ g_0 must still be evaluable, and the stage-2 ensemble must act after a reload.
    let (out, cache) = (scratch("kappa"), scratch("cache-kappa"));
    let o = run(&out, &cache, &["--fixed-kappa", "0.1", "--stages", "2"]);
    ok(&o);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    for st in r["seeds"][0]["stages"].as_array().unwrap() {
        assert_eq!(st["report"]["kappa"].as_f64(), Some(0.1));
        assert_eq!(st["report"]["ensemble/members"].as_f64(), Some(1.0), "{st}");
        assert!(st["variants"]["recon"].is_number(), "{st}");
        assert!(st["variants"]["offline"].is_number(), "{st}");
    }
    let _ = std::fs::remove_dir_all(out);
    let _ = std::fs::remove_dir_all(cache);
}

#[test]
fn kappa_holdout_scores_the_candidates_on_the_last_trajectories_only() {
    // `lapse.kappa_holdout = 1`: the last of D_0's two trajectories is kept out of g_0's and
    // π^off's training and κ's divergences are computed on it alone.
    let (out, cache) = (scratch("holdout"), scratch("cache-holdout"));
    let o = run(
        &out,
        &cache,
        &["--stages", "1", "--set", "lapse.kappa_holdout=1"],
    );
    ok(&o);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let rep = &r["seeds"][0]["stages"][0]["report"];
    let data = serl_evolutions::Dataset::load(&out.join("seed-0").join("data-0.npz")).unwrap();
    assert_eq!(data.episode_lengths.len(), 2);
    assert_eq!(
        rep["kappa/holdout_rows"].as_f64(),
        Some(data.episode_lengths[1] as f64),
        "{rep}"
    );
    let k = rep["kappa"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&k) && rep["divergence/offline"].as_f64().unwrap() > 0.0);
    // `lapse.kappa_refit`: the same κ (decided by the held-out members), then the members that
    // act are trained again on all of D_0 — the very members of a run without a hold-out.
    let stage0 = |dir: &Path| -> serde_json::Value {
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap())
                .unwrap();
        r["seeds"][0]["stages"][0].clone()
    };
    let held = stage0(&out);
    let sets = ["lapse.kappa_holdout=1", "lapse.kappa_refit=true"];
    let refit = one_stage("holdout-refit", &cache, &sets, stage0);
    let all = one_stage("holdout-none", &cache, &["lapse.kappa_holdout=0"], stage0);
    assert_eq!(refit["report"]["kappa"], held["report"]["kappa"], "{refit}");
    assert_eq!(refit["variants"], all["variants"], "{refit}\n{all}");
    assert_ne!(refit["variants"], held["variants"], "{refit}\n{held}");
    let _ = std::fs::remove_dir_all(out);
    let _ = std::fs::remove_dir_all(cache);
}

#[test]
fn d_n_sized_in_steps_and_collected_with_behaviour_noise() {
    // `protocol.min_steps`: whole episodes past `trajectories` until D_0 holds that many steps.
    // `protocol.behaviour_noise`: the same states (same π_0, same reset seeds), actions moved by
    // seeded Gaussian noise; the same seed gives the same D_0.
    let cache = scratch("cache-size");
    let d0 = |name: &str, set: &[&str]| {
        one_stage(name, &cache, set, |out| {
            serl_evolutions::Dataset::load(&out.join("seed-0").join("data-0.npz")).unwrap()
        })
    };
    let plain = d0("size-plain", &[]);
    let sized = d0("size-steps", &["protocol.min_steps=400"]);
    let n = sized.episode_lengths.len();
    let before_last: u64 = sized.episode_lengths[..n - 1].iter().sum();
    assert!(sized.len() >= 400 && n >= 2 && (before_last as usize) < 400.max(plain.len()));
    assert_eq!(sized.episode_lengths[..2], plain.episode_lengths[..]);
    let noisy = d0("size-noise", &["protocol.behaviour_noise=0.2"]);
    let ad = plain.meta.action_dim;
    let first = |d: &serl_evolutions::Dataset| match &d.obs {
        serl_evolutions::dataset::Column::F64(v) => v[..d.meta.layout.dim()].to_vec(),
        _ => panic!("vector observations"),
    };
    assert_eq!(first(&noisy), first(&plain), "same first state");
    let gap: f32 = (0..ad)
        .map(|i| (noisy.actions[i] - plain.actions[i]).abs())
        .sum();
    assert!(gap > 1e-4 && gap < 5.0 * 0.2 * ad as f32, "{gap}");
    assert_eq!(d0("size-noise-2", &["protocol.behaviour_noise=0.2"]), noisy);
    let _ = std::fs::remove_dir_all(cache);
}

#[test]
fn j0_over_its_own_number_of_episodes() {
    // `protocol.j0_episodes`: J_0 over K episodes from the same reset seeds; K = eval_episodes
    // (the quick preset's 2) gives the default's J_0 exactly, K = 6 another estimate.
    let cache = scratch("cache-j0");
    let j0 = |name: &str, set: &[&str]| {
        one_stage(name, &cache, set, |out| {
            let s = std::fs::read_to_string(out.join("seed-0").join("state.json")).unwrap();
            serde_json::from_str::<serde_json::Value>(&s).unwrap()["pi0"]["j0"]
                .as_f64()
                .unwrap()
        })
    };
    let plain = j0("j0-plain", &[]);
    assert_eq!(j0("j0-2", &["protocol.j0_episodes=2"]), plain);
    assert_ne!(j0("j0-6", &["protocol.j0_episodes=6"]), plain);
    let o = run(
        &scratch("j0-bad"),
        &cache,
        &["--set", "protocol.j0_episodes=0"],
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("j0_episodes"));
    let _ = std::fs::remove_dir_all(cache);
}

#[test]
fn concurrent_runs_needing_one_pi0_train_it_once() {
    // Two processes start at once on an empty cache: the lock makes one train π_0 and the other
    // wait and load it; both then hold the same π_0.
    let cache = scratch("cache-lock");
    let outs = [scratch("lock-a"), scratch("lock-b")];
    let children: Vec<_> = outs
        .iter()
        .map(|o| {
            command(o, &cache, &["--stages", "1"])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .expect("spawns")
        })
        .collect();
    let pi0: Vec<serde_json::Value> = children
        .into_iter()
        .zip(&outs)
        .map(|(c, o)| {
            ok(&c.wait_with_output().unwrap());
            let s = std::fs::read_to_string(o.join("seed-0").join("state.json")).unwrap();
            serde_json::from_str::<serde_json::Value>(&s).unwrap()
        })
        .collect();
    // Each seed and the cache entry name the machine's arithmetic fingerprint.
    let fp = serl_algos::nn::arithmetic_fingerprint_hex();
    assert!(
        pi0.iter()
            .all(|s| s["arithmetic"] == serde_json::json!([fp]))
    );
    let pi0: Vec<serde_json::Value> = pi0.iter().map(|s| s["pi0"].clone()).collect();
    let cached: Vec<bool> = pi0.iter().map(|p| p["from_cache"] == true).collect();
    assert_eq!(cached.iter().filter(|c| **c).count(), 1, "{pi0:?}");
    assert_eq!(pi0[0]["j0"], pi0[1]["j0"], "one π_0");
    let entries: Vec<_> = std::fs::read_dir(&cache).unwrap().collect();
    assert_eq!(
        entries.len(),
        1,
        "the entry alone: no lock file or partial left"
    );
    let entry = entries[0].as_ref().unwrap().path();
    assert_eq!(
        std::fs::read_to_string(entry.join("arithmetic")).unwrap(),
        fp
    );
    // A process killed while it holds the lock (mid-pretraining) leaves no lock that blocks.
    let (killed, cache2, next) = (
        scratch("lock-k"),
        scratch("cache-lock-k"),
        scratch("lock-n"),
    );
    let mut child = command(&killed, &cache2, &[])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawns");
    let t0 = std::time::Instant::now();
    while !killed.join("seed-0").join("pi0-train").exists() {
        assert!(t0.elapsed().as_secs() < 120, "pretraining never started");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let t1 = std::time::Instant::now();
    ok(&run(&next, &cache2, &["--stages", "1"]));
    assert!(t1.elapsed().as_secs() < 600);
    for o in outs.iter().chain([&killed, &next]) {
        let _ = std::fs::remove_dir_all(o);
    }
    let _ = std::fs::remove_dir_all(cache);
    let _ = std::fs::remove_dir_all(cache2);
}

#[test]
fn unknown_names_and_keys_get_suggestions() {
    let cache = scratch("cache-bad");
    let out = scratch("bad");
    for (args, needle) in [
        (vec!["--algo", "lapes"], "did you mean `lapse`"),
        (
            vec!["--algo", "lapse", "--set", "lapse.recon.iteratons=5"],
            "did you mean `lapse.recon.iterations`",
        ),
        (
            vec!["--algo", "lapse", "--preset", "fast"],
            "no preset `fast`",
        ),
        (vec!["--algo", "lapse", "--env", "hoper"], "Hopper-v5"),
        (vec!["--algo", "lapse", "--fixed-kappa", "2"], "fixed_kappa"),
        (
            vec!["--algo", "lapse", "--no-recon", "--no-offline"],
            "no policy",
        ),
        (vec!["--algo", "offline", "--no-recon"], "ablation of lapse"),
        (vec!["--algo", "lapse", "--stages", "9"], "has 5 evolutions"),
        (
            vec!["--algo", "lapse", "--set", "protocol.trajectories=500"],
            "between 1 and 100",
        ),
        (
            vec!["--algo", "lapse", "--set", "lapse.offline.policy_freq=0"],
            "policy_freq",
        ),
    ] {
        let o = bin()
            .args(&args)
            .arg("--out")
            .arg(&out)
            .arg("--cache")
            .arg(&cache)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    let o = bin().args(["list", "algos"]).output().unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("lapse") && s.contains("offline"), "{s}");
    let _ = std::fs::remove_dir_all(out);
}
