//! Methods declare, the runner obeys: every key of `--config` / `--set` is checked against the
//! method's typed sections before any work — unknown sections and keys are refused with a
//! suggestion, invalid values (a zero-width layer) with a clear message, and none of it panics or
//! trains π_0 first. `describe` lists every option with its default, and a method's switches
//! belong to it alone.
mod support;
use support::{bin, scratch};

/// Runs the main job with `args` in a scratch folder; returns (success, stderr, seconds).
fn main_job(args: &[&str]) -> (bool, String, f64) {
    let (out, cache) = (scratch("out"), scratch("cache"));
    let t0 = std::time::Instant::now();
    let o = bin()
        .args(["--env", "hopper", "--preset", "quick"])
        .args(args)
        .arg("--out")
        .arg(&out)
        .arg("--cache")
        .arg(&cache)
        .output()
        .unwrap();
    let secs = t0.elapsed().as_secs_f64();
    // Refused before any work: no run folder, nothing cached.
    if !o.status.success() {
        assert!(
            !out.join("config.toml").exists(),
            "{args:?} wrote a run folder"
        );
        assert!(!cache.exists(), "{args:?} touched the π_0 cache");
    }
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&cache);
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
        secs,
    )
}

#[test]
fn bad_config_is_refused_before_any_work() {
    for (args, needle) in [
        (
            vec!["--algo", "lapse", "--set", "lapse.offline.hidden=[0]"],
            "[lapse] offline.hidden = [0]: every hidden layer needs at least one unit",
        ),
        (
            vec!["--algo", "lapse", "--set", "lapse.recon.hidden=[64,0]"],
            "recon.hidden = [64, 0]",
        ),
        (
            vec!["--algo", "offline", "--set", "offline.hidden=[0]"],
            "[offline] hidden = [0]",
        ),
        (
            vec!["--algo", "lapse", "--set", "bogus.key=3"],
            "unknown section `[bogus]`",
        ),
        (
            vec!["--algo", "lapse", "--set", "offline.hidden=[0]"],
            "unknown section `[offline]`",
        ),
        (
            vec!["--algo", "lapse", "--set", "lapse.recon.iteratons=5"],
            "did you mean `lapse.recon.iterations`",
        ),
        (
            vec!["--algo", "lapse", "--set", "pretrain.stpes=5"],
            "did you mean `pretrain.steps`",
        ),
        (
            vec!["--algo", "lapse", "--set", "pretrain.algo=\"dqn\""],
            "expected wocar-ppo or ppo",
        ),
        (
            vec!["--algo", "lapse", "--set", "pretrain.num_minibatches=0"],
            "num_minibatches must be ≥ 1",
        ),
        (
            vec!["--algo", "lapse", "--set", "lapse.recon.p=3"],
            "p must be 1 or 2",
        ),
        (
            vec!["--algo", "offline", "--no-recon"],
            "--no-recon is an ablation of lapse, not of offline",
        ),
        (
            vec!["--algo", "lapse", "--fixed-kappa", "2"],
            "fixed_kappa must be in [0, 1]",
        ),
    ] {
        let (ok, err, secs) = main_job(&args);
        assert!(!ok, "{args:?} succeeded");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(secs < 30.0, "{args:?} took {secs:.1} s to be refused");
    }
}

#[test]
fn a_config_file_is_checked_like_set() {
    let dir = scratch("file");
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("my.toml");
    std::fs::write(&f, "[lapse.offline]\nhiden = [32]\n").unwrap();
    let (ok, err, _) = main_job(&["--algo", "lapse", "--config", f.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("did you mean `lapse.offline.hidden`"), "{err}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn describe_lists_every_option_with_its_default() {
    let o = bin().args(["describe", "lapse"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "presets: paper, quick",
        "--no-recon",
        "--fixed-kappa K",
        "[protocol]",
        "[pretrain]",
        "[lapse]",
        "recon.batch_size",
        "offline.smoothing_weight",
        "fixed_kappa",
        "kappa ",
    ] {
        assert!(s.contains(needle), "describe lapse lacks `{needle}`:\n{s}");
    }
    // The paper preset's values: 256 for the reconstruction batch, 10000 iterations.
    let line = s
        .lines()
        .find(|l| l.trim_start().starts_with("recon.batch_size"))
        .unwrap();
    assert!(line.contains("= 256"), "{line}");
    let o = bin().args(["describe", "ofline"]).output().unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("did you mean `offline`"));
}
