//! Several processes pretrain one π_0 into one cache at once (`serl-bench --pretrain-only`, quick
//! preset) and some are killed mid-way — the lock's holder first, then a waiter: the survivors
//! finish, one of them takes the killed holder's lock over, the entry is written once and whole,
//! and neither a lock file nor a half-written entry is left behind (zoo/src/protocol/lock_file.rs).
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("serl-bench-lock-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn pretrain(dir: &Path, i: usize) -> Child {
    Command::new(env!("CARGO_BIN_EXE_serl-bench"))
        .current_dir(dir)
        .args(["--algo", "lapse", "--env", "hopper", "--preset", "quick"])
        .args(["--seeds", "0", "--cache", "cache", "--pretrain-only"])
        .args(["--out", &format!("p{i}")])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts")
}

/// The pid written in the cache's lock file, once there is one.
fn holder(cache: &Path, not: Option<u32>, limit: Duration) -> u32 {
    let t0 = Instant::now();
    loop {
        let lock = std::fs::read_dir(cache)
            .into_iter()
            .flatten()
            .flatten()
            .find(|e| {
                e.file_name().to_string_lossy().ends_with(".lock")
                    && !e.file_name().to_string_lossy().starts_with('.')
            });
        if let Some(e) = lock
            && let Ok(t) = std::fs::read_to_string(e.path())
            && let Ok(v) = serde_json::from_str::<serde_json::Value>(&t)
            && let Some(pid) = v["pid"].as_u64()
            && Some(pid as u32) != not
        {
            return pid as u32;
        }
        assert!(t0.elapsed() < limit, "no lock holder appeared");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// SIGKILLs the child with `pid` and drops it from `kids`.
fn kill(kids: &mut Vec<Option<Child>>, pid: u32) {
    let k = kids
        .iter()
        .position(|c| c.as_ref().is_some_and(|c| c.id() == pid))
        .expect("the lock holder is one of ours");
    let mut c = kids[k].take().unwrap();
    c.kill().unwrap();
    c.wait().unwrap();
    kids.remove(k);
}

#[test]
fn killed_holders_and_waiters_leave_one_whole_entry() {
    let dir = scratch("kill");
    let cache = dir.join("cache");
    let mut kids: Vec<Option<Child>> = (0..4).map(|i| Some(pretrain(&dir, i))).collect();
    // The first holder, killed while it trains; one of the waiters takes its lock over.
    let first = holder(&cache, None, Duration::from_secs(120));
    std::thread::sleep(Duration::from_millis(300));
    kill(&mut kids, first);
    let second = holder(&cache, Some(first), Duration::from_secs(60));
    // A waiter (not the new holder) killed too.
    let waiter = kids
        .iter()
        .flatten()
        .map(|c| c.id())
        .find(|&p| p != second)
        .unwrap();
    kill(&mut kids, waiter);
    let outs: Vec<String> = kids
        .into_iter()
        .flatten()
        .map(|c| {
            let o = c.wait_with_output().unwrap();
            let t = format!(
                "{}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
            assert!(o.status.success(), "{t}");
            t
        })
        .collect();
    assert_eq!(outs.len(), 2);
    let all = outs.join("\n---\n");
    // `holder(…, Some(first), …)` above saw a new holder after the first was killed: the lock
    // was taken over. Who printed "took over" is not fixed: a waiter can take the freed lock in
    // the instant between another waiter's take-over and its relink, and that other waiter may
    // be the one killed next (seen once with four processes on two cores).
    assert_eq!(
        outs.iter().filter(|t| t.contains("π_0 pretrained")).count(),
        1,
        "one survivor trains it, the other loads it: {all}"
    );
    assert!(all.contains("π_0 was in the cache"), "{all}");
    let names: Vec<String> = std::fs::read_dir(&cache)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names.len(),
        1,
        "one entry, no lock or partial left: {names:?}"
    );
    assert!(cache.join(&names[0]).join("done").is_file(), "{names:?}");
    let _ = std::fs::remove_dir_all(dir);
}
