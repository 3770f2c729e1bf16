//! `serl-bench sweep` end to end in the quick preset: a grid of four runs sharing one π_0 runs
//! two at a time and pretrains it once; a rerun skips finished runs and reruns only a missing one;
//! a folder made from another spec, and bad specs, are refused before anything runs; two sweeps
//! at once over one cache train each π_0 once.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("serl-bench-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A quick one-stage grid on Hopper seed 0: Lapse, Offline, Lapse --no-offline and Offline with
/// fewer iterations (a `set` variant under its own name), plus `extra` lines at the top level.
fn spec(dir: &Path, extra: &str) -> PathBuf {
    let p = dir.join("grid.toml");
    std::fs::write(
        &p,
        format!(
            "preset = \"quick\"\nenvs = [\"hopper\"]\nseeds = [0]\nstages = 1\n{extra}\n\
             [[run]]\nalgo = \"lapse\"\n\n[[run]]\nalgo = \"offline\"\n\n\
             [[run]]\nalgo = \"lapse\"\nswitches = [\"no-offline\"]\n\n\
             [[run]]\nalgo = \"offline\"\nname = \"offline-short\"\nset = [\"offline.iterations=20\"]\n"
        ),
    )
    .unwrap();
    p
}

fn sweep(dir: &Path, spec: &Path, out: &str, cache: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_serl-bench"))
        .current_dir(dir)
        .arg("sweep")
        .arg(spec)
        .args(["--jobs", "2", "--out", out, "--cache", cache])
        .output()
        .expect("runs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

const CELLS: [&str; 4] = [
    "lapse-hopper-s0",
    "offline-hopper-s0",
    "lapse-no-offline-hopper-s0",
    "offline-short-hopper-s0",
];

/// How many of the sweep's run logs trained π_0 themselves (did not load it from the cache).
fn trained_pi0(out: &Path) -> usize {
    CELLS
        .iter()
        .map(|c| std::fs::read_to_string(out.join("logs").join(format!("{c}.log"))).unwrap())
        .filter(|log| !log.contains("π_0 from the cache"))
        .count()
}

#[test]
fn a_grid_runs_pretrains_once_resumes_and_refuses_another_spec() {
    let dir = scratch("grid");
    let p = spec(&dir, "");
    let o = sweep(&dir, &p, "sw", "cache");
    assert!(o.status.success(), "{}", text(&o));
    let out = dir.join("sw");
    for c in CELLS {
        assert!(
            out.join(c).join("results.json").is_file(),
            "{c}: {}",
            text(&o)
        );
    }
    assert_eq!(trained_pi0(&out), 1, "π_0 is pretrained once for the grid");
    let entries: Vec<_> = std::fs::read_dir(dir.join("cache"))
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_dir())
        .collect();
    assert_eq!(entries.len(), 1, "one cache entry for one π_0");
    // The table of the runs is printed at the end; the two Offline runs, one label on one task,
    // appear under their run names.
    let t = text(&o);
    assert!(t.contains("| Hopper-v5 |"), "{t}");
    assert!(t.contains("lapse --no-offline"), "{t}");
    assert!(
        t.contains("offline [offline]") && t.contains("offline [offline-short]"),
        "{t}"
    );

    // A rerun skips the finished runs and reruns only the one removed.
    let before = std::fs::read(out.join(CELLS[0]).join("results.json")).unwrap();
    std::fs::remove_dir_all(out.join(CELLS[1])).unwrap();
    let o = sweep(&dir, &p, "sw", "cache");
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("3 run(s) already finished: skipped"), "{t}");
    assert!(
        t.contains("start  offline-hopper-s0") && !t.contains("start  lapse-hopper-s0"),
        "{t}"
    );
    assert_eq!(
        std::fs::read(out.join(CELLS[0]).join("results.json")).unwrap(),
        before
    );
    assert!(out.join(CELLS[1]).join("results.json").is_file());

    // The same folder with a spec that changes a run's arguments is refused, nothing started.
    let p2 = spec(&dir, "set = [\"protocol.eval_episodes=3\"]");
    let o = sweep(&dir, &p2, "sw", "cache");
    assert!(!o.status.success());
    assert!(
        text(&o).contains("was made from another spec"),
        "{}",
        text(&o)
    );
    assert!(!text(&o).contains("start "), "{}", text(&o));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn two_sweeps_at_once_over_one_cache_train_each_pi0_once() {
    let dir = scratch("twice");
    let p = spec(&dir, "");
    let spawn = |out: &str| {
        Command::new(env!("CARGO_BIN_EXE_serl-bench"))
            .current_dir(&dir)
            .arg("sweep")
            .arg(&p)
            .args(["--jobs", "1", "--out", out, "--cache", "cache"])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("starts")
    };
    let (a, b) = (spawn("a"), spawn("b"));
    for child in [a, b] {
        let o = child.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", text(&o));
    }
    assert_eq!(
        trained_pi0(&dir.join("a")) + trained_pi0(&dir.join("b")),
        1,
        "six runs in two sweeps, one π_0 trained"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_specs_are_refused_before_anything_runs() {
    let dir = scratch("bad");
    let cases = [
        (
            "seed = [1]\n[[run]]\nalgo = \"lapse\"\n",
            "unknown field `seed`",
        ),
        ("envs = [\"hopper\"]\nseeds = [0]\n", "no [[run]] table"),
        (
            "envs = [\"hopper\"]\nseeds = [0]\n[[run]]\nalgo = \"lapce\"\n",
            "did you mean `lapse`",
        ),
        (
            "envs = [\"hoper\"]\nseeds = [0]\n[[run]]\nalgo = \"lapse\"\n",
            "did you mean `Hopper-v5`",
        ),
        (
            "envs = [\"hopper\"]\nseeds = [0]\n[[run]]\nalgo = \"lapse\"\nswitches = [\"no-ofline\"]\n",
            "did you mean --no-offline",
        ),
        (
            "envs = [\"hopper\"]\nseeds = [0]\n[[run]]\nalgo = \"offline\"\nswitches = [\"no-recon\"]\n",
            "--no-recon is an ablation of lapse, not of offline",
        ),
        (
            "envs = [\"hopper\"]\nseeds = [0]\n[[run]]\nalgo = \"lapse\"\nset = [\"lapse.nope=1\"]\n",
            "unknown key `lapse.nope`",
        ),
        (
            "envs = [\"hopper\"]\n[[run]]\nalgo = \"lapse\"\n",
            "no envs or no seeds",
        ),
        (
            "envs = [\"hopper\"]\nseeds = [0]\n[[run]]\nalgo = \"lapse\"\n[[run]]\nalgo = \"lapse\"\n",
            "a second run named `lapse-hopper-s0`",
        ),
    ];
    for (i, (body, expected)) in cases.iter().enumerate() {
        let p = dir.join(format!("bad{i}.toml"));
        std::fs::write(&p, body).unwrap();
        let o = sweep(&dir, &p, &format!("out{i}"), "cache");
        assert!(!o.status.success(), "case {i} was accepted");
        assert!(text(&o).contains(expected), "case {i}: {}", text(&o));
        assert!(
            !dir.join(format!("out{i}")).exists(),
            "case {i} wrote its folder"
        );
    }
    assert!(!dir.join("cache").exists(), "no bad spec touched the cache");
    let _ = std::fs::remove_dir_all(dir);
}
