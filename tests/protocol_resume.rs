//! The SERL protocol (paper §4.2, Alg. 3) resumes after its last completed phase instead of
//! starting over. Training and evaluation are deterministic, so equal numbers after a rerun
//! cannot tell a resume from a restart; instead a quick run is finished, the later phases are
//! forgotten (seed-0/state.json and their files, as if the run had been killed during stage 2's
//! data collection), sentinel numbers are written into the phases that stay recorded (π_0's and
//! stage 1's `wall_s`, stage 1's `data_return`), and the run is started again: the sentinels
//! must survive (a restart would have measured them again) and the redone phases must give the
//! first run's numbers exactly. Likewise a π_0 pretraining killed after its first training
//! checkpoint: the rerun's training curve starts with the killed run's own rows, wall-clock
//! `charts/SPS` included, which a restart would have measured again.
mod support;

use serde_json::{Value, json};
use support::{bin, num, ok, quick, read_json, scratch, stages};

const PI0_WALL: f64 = 424_242.5;
const STAGE1_WALL: f64 = 31_337.25;
const STAGE1_DATA: f64 = -777.125;

/// Forgets everything after stage 1's evaluation and plants the sentinels.
fn rewind_to_stage_1(seed_dir: &std::path::Path) {
    support::forget_after_stage_1(seed_dir, 3);
    let path = seed_dir.join("state.json");
    let mut s = read_json(&path);
    s["pi0"]["wall_s"] = json!(PI0_WALL);
    s["stages"][0]["wall_s"] = json!(STAGE1_WALL);
    s["stages"][0]["data_return"] = json!(STAGE1_DATA);
    std::fs::write(&path, serde_json::to_string_pretty(&s).unwrap()).unwrap();
}

/// The numbers of a stage that do not depend on the wall clock.
fn measured(st: &Value) -> Value {
    json!({
        "stage": st["stage"], "j": st["j"], "j_std": st["j_std"], "ratio": st["ratio"],
        "variants": st["variants"], "report": st["report"], "data_return": st["data_return"],
    })
}

#[test]
fn a_rerun_resumes_after_the_last_recorded_phase() {
    let t0 = std::time::Instant::now();
    let (out, cache) = (scratch("resume"), scratch("resume-cache"));
    let args = ["--seeds", "0", "--stages", "3"];
    ok(&quick("lapse", &out, &cache, &args));
    let first = read_json(&out.join("results.json"));
    let first_seed = &first["seeds"][0];
    assert_eq!(stages(first_seed).len(), 3);

    rewind_to_stage_1(&out.join("seed-0"));
    std::fs::remove_file(out.join("results.json")).unwrap();
    let o = quick("lapse", &out, &cache, &args);
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("resuming"), "{err}");

    let again = read_json(&out.join("results.json"));
    let seed = &again["seeds"][0];
    // The recorded phases are the interrupted run's own: nothing measured them again.
    assert_eq!(num(&seed["pi0"]["wall_s"], "π_0 wall_s"), PI0_WALL);
    let st = stages(seed);
    assert_eq!(num(&st[0]["wall_s"], "stage 1 wall_s"), STAGE1_WALL);
    assert_eq!(
        num(&st[0]["data_return"], "stage 1 data_return"),
        STAGE1_DATA
    );
    assert_eq!(seed["pi0"]["j0"], first_seed["pi0"]["j0"]);
    assert_eq!(measured(&st[0])["j"], measured(&stages(first_seed)[0])["j"]);
    // The redone phases (D_1, π_2, D_2, π_3 and their evaluations) equal the first run's.
    assert_eq!(st.len(), 3);
    for (a, b) in st.iter().zip(stages(first_seed)).skip(1) {
        assert_eq!(measured(a), measured(b), "stage {} differs", b["stage"]);
        assert_ne!(num(&a["wall_s"], "wall_s"), STAGE1_WALL);
    }
    assert_eq!(seed["score"], first_seed["score"]);
    assert_eq!(again["score_mean"], first["score_mean"]);
    // The sentinel also reaches stages.csv (written from the resumed state).
    let csv = std::fs::read_to_string(out.join("stages.csv")).unwrap();
    assert!(csv.contains("31337.25"), "{csv}");
    println!("resume test {:.1} s", t0.elapsed().as_secs_f64());
    let _ = std::fs::remove_dir_all(out);
    let _ = std::fs::remove_dir_all(cache);
}

/// The data rows of a training curve (metrics.csv); a last line cut short by a kill is dropped.
fn csv_rows(text: &str) -> Vec<String> {
    let width = text.lines().next().map_or(0, |h| h.split(',').count());
    text.lines()
        .skip(1)
        .filter(|l| l.split(',').count() == width)
        .map(str::to_string)
        .collect()
}

#[test]
fn a_killed_pretraining_resumes_from_its_checkpoint() {
    let t0 = std::time::Instant::now();
    let (out, cache) = (scratch("resume-pi0"), scratch("resume-pi0-cache"));
    let args = ["--seeds", "0", "--stages", "1"];
    let mut child = bin()
        .args(["--algo", "lapse", "--env", "hopper", "--preset", "quick"])
        .arg("--out")
        .arg(&out)
        .arg("--cache")
        .arg(&cache)
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let train = out.join("seed-0/pi0-train");
    let ck = train.join("checkpoint/state/state.json");
    let waited = std::time::Instant::now();
    while !ck.is_file() && waited.elapsed().as_secs() < 300 {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(ck.is_file(), "no training checkpoint appeared");
    let killed = csv_rows(&std::fs::read_to_string(train.join("metrics.csv")).unwrap());
    assert!(!killed.is_empty());

    let o = quick("lapse", &out, &cache, &args);
    ok(&o);
    let curve = csv_rows(&std::fs::read_to_string(out.join("seed-0/pi0-metrics.csv")).unwrap());
    // Leading rows identical to the killed run's, SPS (measured wall-clock speed) included.
    let kept = curve
        .iter()
        .zip(&killed)
        .take_while(|(a, b)| a == b)
        .count();
    assert!(
        kept >= 1,
        "the rerun's first training row differs from the killed run's (a restart?):\n{}\nvs\n{}",
        curve[0],
        killed[0]
    );
    assert!(
        curve.len() > kept,
        "nothing was trained after the checkpoint"
    );
    println!(
        "{kept} of {} training rows are the killed run's; {:.1} s",
        curve.len(),
        t0.elapsed().as_secs_f64()
    );
    let _ = std::fs::remove_dir_all(out);
    let _ = std::fs::remove_dir_all(cache);
}
