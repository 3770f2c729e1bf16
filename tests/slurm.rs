//! `serl-bench sweep --slurm` against a real Slurm: a single-node cluster on this machine, started
//! by tools/slurm-local.sh (Debian's slurm-wlm and munge; `.ci/run` starts it first, and this
//! test starts it itself when it is not up and it runs as root). A quick-preset grid of two
//! methods × two seeds on Hopper is submitted as job arrays (π_0 pretraining, then the runs after
//! it), one running array task is killed with `scancel`, `sweep status` names it failed, `sweep
//! resume` resubmits it, and the report of the finished sweep equals that of a local sweep of
//! the same spec. If the daemons cannot be started, the test fails and says why.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("serl-bench-slurm-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The local cluster answers `scontrol ping`; started by tools/slurm-local.sh if it does not.
fn cluster() {
    let up = || {
        Command::new("scontrol")
            .arg("ping")
            .output()
            .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("UP"))
    };
    // Both tests call this at once: one of them starts the cluster, the other waits for it.
    static START: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = START.lock().unwrap_or_else(|e| e.into_inner());
    if up() {
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/slurm-local.sh");
    let o = Command::new(&script)
        .output()
        .expect("runs tools/slurm-local.sh");
    assert!(
        o.status.success() && up(),
        "no Slurm cluster answers and {} could not start one (it needs root and Debian's \
         slurm-wlm and munge):\n{}",
        script.display(),
        text(&o)
    );
}

fn serl(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_serl-bench"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("runs")
}

/// Two methods × two seeds, quick preset (five stages: ≈ 10 s a run, long enough to be caught
/// running), on Hopper.
fn spec(dir: &Path) -> PathBuf {
    let p = dir.join("grid.toml");
    std::fs::write(
        &p,
        "preset = \"quick\"\nenvs = [\"hopper\"]\nseeds = [0, 1]\n\
         [[run]]\nalgo = \"lapse\"\n\n[[run]]\nalgo = \"offline\"\n",
    )
    .unwrap();
    p
}

/// `sweep status DIR` as (state, run, detail) lines.
fn status(dir: &Path, out: &str) -> Vec<(String, String, String)> {
    let o = serl(dir, &["sweep", "status", out]);
    assert!(o.status.success(), "{}", text(&o));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter(|l| !l.contains(" runs: ") && !l.starts_with("π_0 "))
        .map(|l| {
            let mut w = l.split_whitespace();
            let (s, n) = (w.next().unwrap_or(""), w.next().unwrap_or(""));
            (s.into(), n.into(), w.collect::<Vec<_>>().join(" "))
        })
        .collect()
}

/// Polls `sweep status` until `done(lines)` or the time is up.
fn wait_for(
    dir: &Path,
    out: &str,
    limit: Duration,
    done: impl Fn(&[(String, String, String)]) -> bool,
) -> Vec<(String, String, String)> {
    let t0 = Instant::now();
    loop {
        let s = status(dir, out);
        if done(&s) {
            return s;
        }
        assert!(
            t0.elapsed() < limit,
            "timed out; status: {s:?}\nqueue: {}",
            text(&Command::new("squeue").output().unwrap())
        );
        std::thread::sleep(Duration::from_secs(2));
    }
}

fn settled(s: &[(String, String, String)]) -> bool {
    s.iter().all(|(w, ..)| w != "queued" && w != "running")
}

#[test]
fn a_sweep_on_slurm_survives_a_cancelled_task_and_reports_as_a_local_sweep() {
    cluster();
    let dir = scratch("grid");
    let p = spec(&dir);
    let p = p.to_str().unwrap();
    let o = serl(
        &dir,
        &[
            "sweep", p, "--slurm", "--out", "sl", "--cache", "cache", "--time", "00:40:00",
        ],
    );
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(
        t.contains("submitted pretrain.sh") && t.contains("after π_0 job"),
        "{t}"
    );
    let scripts = dir.join("sl/slurm");
    let runs = std::fs::read_to_string(scripts.join("runs.sh")).unwrap();
    assert!(runs.contains("#SBATCH --time=00:40:00"), "{runs}");

    // Cancel the first method run seen running (after its π_0 job) whose command has begun (its
    // log exists, so the script's trap is set), then let the rest finish. Slurm lists a task as
    // running a moment before its script starts; one cancelled then never started, and says so.
    let begun = |n: &str| dir.join("sl/logs").join(format!("{n}.log")).is_file();
    let s = wait_for(&dir, "sl", Duration::from_secs(900), |s| {
        s.iter().any(|(w, n, _)| w == "running" && begun(n))
    });
    let (_, victim, id) = s
        .iter()
        .find(|(w, n, _)| w == "running" && begun(n))
        .unwrap()
        .clone();
    let o = Command::new("scancel").arg(&id).output().unwrap();
    assert!(o.status.success(), "scancel {id}: {}", text(&o));
    let s = wait_for(&dir, "sl", Duration::from_secs(1200), settled);
    let row = s.iter().find(|(_, n, _)| *n == victim).unwrap();
    assert_eq!(row.0, "failed", "{s:?}");
    assert!(row.2.contains("cancelled"), "{s:?}");
    assert_eq!(s.iter().filter(|(w, ..)| w == "done").count(), 3, "{s:?}");

    // Resume resubmits only the cancelled run; it resumes its folder and finishes.
    let o = serl(&dir, &["sweep", "resume", "sl"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(
        t.contains("submitted runs.sh") && t.contains("(1 task(s))"),
        "{t}"
    );
    assert!(!t.contains("pretrain.sh"), "π_0 is cached: {t}");
    let s = wait_for(&dir, "sl", Duration::from_secs(900), settled);
    assert!(s.iter().all(|(w, ..)| w == "done"), "{s:?}");

    // The same spec run here: the same report.
    let o = serl(
        &dir,
        &[
            "sweep", p, "--out", "local", "--cache", "cache", "--jobs", "2",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let report = |d: &str| {
        let o = serl(&dir, &["report", d]);
        assert!(o.status.success(), "{}", text(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let (a, b) = (report("sl"), report("local"));
    assert!(a.contains("| Hopper-v5 |"), "{a}");
    assert_eq!(a, b, "Slurm and local sweeps of one spec report the same");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_slurm_options_are_refused_before_anything_is_submitted() {
    cluster();
    let dir = scratch("bad");
    let p = spec(&dir);
    let p = p.to_str().unwrap();
    let cases: [(&[&str], &str); 5] = [
        (
            &["--partition", "nosuch"],
            "unknown Slurm partition `nosuch`",
        ),
        (&["--account", "nosuch"], "--account `nosuch`"),
        (&["--time", "2h"], "--time `2h`"),
        (&["--extra-sbatch", "qos=long"], "not an sbatch option"),
        (
            &["--cpus-per-task", "0"],
            "--cpus-per-task must be at least 1",
        ),
    ];
    for (extra, want) in cases {
        let mut args = vec!["sweep", p, "--slurm", "--out", "sl", "--cache", "cache"];
        args.extend(extra);
        let o = serl(&dir, &args);
        assert!(!o.status.success(), "{extra:?} was accepted");
        assert!(text(&o).contains(want), "{extra:?}: {}", text(&o));
        assert!(!dir.join("sl/slurm").exists(), "{extra:?}: nothing written");
    }
    // No sbatch on the PATH.
    let o = Command::new(env!("CARGO_BIN_EXE_serl-bench"))
        .current_dir(&dir)
        .env("PATH", "/nonexistent")
        .args(["sweep", p, "--slurm", "--out", "sl", "--cache", "cache"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("sbatch was not found"), "{}", text(&o));
    // An unknown method, as a local sweep refuses it.
    std::fs::write(
        dir.join("bad.toml"),
        "envs = [\"hopper\"]\nseeds = [0]\n[[run]]\nalgo = \"nosuch\"\n",
    )
    .unwrap();
    let o = serl(&dir, &["sweep", "bad.toml", "--slurm", "--out", "sl"]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("unknown algorithm `nosuch`"),
        "{}",
        text(&o)
    );
    // Resume of a folder never submitted.
    let o = serl(&dir, &["sweep", "resume", "nowhere"]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("was not submitted with --slurm"),
        "{}",
        text(&o)
    );
    let _ = std::fs::remove_dir_all(dir);
}
