//! `serl-bench report`: the Table 1 style Markdown table (paper §4.2, Table 1) of the normalised
//! score 100 · (1/N) Σ_n J_n/J_0, mean ± sample std over seeds (with the paper's Table 1 number beside
//! it) and J_n/J_0 per stage, from hand-made run folders
//! whose results.json files follow the protocol's format (see docs/results/lapse/*/results.json).
//! Seeds of one method and task are merged across folders; the cells are checked character for
//! character against values worked out by hand.
mod support;

use serde_json::{Value, json};
use std::path::Path;
use support::{bin, scratch};

/// One seed with J_0 = 1000 and two stages: score = 100 · (j_1 + j_2) / 2 / 1000.
fn seed(seed: u64, j: [f64; 2]) -> Value {
    let stage = |n: usize| {
        json!({
            "stage": n + 1, "j": j[n], "j_std": 1.0, "ratio": j[n] / 1000.0,
            "variants": {}, "report": {}, "data_return": 900.0, "act_ms_per_1000": 1.0,
            "wall_s": 1.0,
        })
    };
    json!({
        "seed": seed,
        "pi0": {"j0": 1000.0, "j0_std": 10.0, "report": {}, "from_cache": false, "wall_s": 1.0},
        "data_done": [0, 1],
        "adapted": [{}, {}],
        "stages": [stage(0), stage(1)],
        "score": 100.0 * (j[0] + j[1]) / 2.0 / 1000.0,
    })
}

fn run_folder(dir: &Path, algo: &str, env: &str, seeds: Vec<Value>) {
    std::fs::create_dir_all(dir).unwrap();
    let scores: Vec<f64> = seeds.iter().map(|s| s["score"].as_f64().unwrap()).collect();
    let m = scores.iter().sum::<f64>() / scores.len() as f64;
    let sd = (scores.iter().map(|x| (x - m).powi(2)).sum::<f64>() / scores.len() as f64).sqrt();
    let r = json!({
        "format": "serl-bench/results/1", "algo": algo, "label": algo, "env": env,
        "preset": "quick", "schedule": "paper", "seeds": seeds, "score_mean": m, "score_std": sd,
    });
    std::fs::write(
        dir.join("results.json"),
        serde_json::to_string_pretty(&r).unwrap(),
    )
    .unwrap();
}

#[test]
fn report_prints_mean_and_sample_std_the_papers_number_and_stages() {
    let root = scratch("report");
    // Lapse on Hopper, seed 0 in one folder, seed 1 in another:
    //   seed 0: 100 · (60 + 73.4)/2/1000 = 6.67;  seed 1: 100 · (170 + 190.2)/2/1000 = 18.01
    //   mean (6.67 + 18.01)/2 = 12.34, sample std |18.01 − 6.67|/√2 = 8.02 → "12.34 ± 8.02 (n=2)"
    run_folder(
        &root.join("lapse-hopper-s0"),
        "lapse",
        "Hopper-v5",
        vec![seed(0, [60.0, 73.4])],
    );
    run_folder(
        &root.join("lapse-hopper-s1"),
        "lapse",
        "Hopper-v5",
        vec![seed(1, [170.0, 190.2])],
    );
    // Offline on HalfCheetah, seeds 0 and 2 in one folder:
    //   seed 0: 100 · (90 + 110)/2/1000 = 10;  seed 2: 100 · (40 + 60)/2/1000 = 5
    //   mean 7.5, sample std 5/√2 = 3.54 → "7.50 ± 3.54 (n=2)"
    run_folder(
        &root.join("offline-halfcheetah"),
        "offline",
        "HalfCheetah-v5",
        vec![seed(0, [90.0, 110.0]), seed(2, [40.0, 60.0])],
    );
    let o = bin()
        .arg("report")
        .arg(root.join("lapse-hopper-s0"))
        .arg(root.join("offline-halfcheetah"))
        .arg(root.join("lapse-hopper-s1"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let lines: Vec<&str> = stdout.lines().map(str::trim_end).collect();
    assert_eq!(
        lines[..4],
        [
            "| Task | lapse | offline |",
            "|---|---|---|",
            "| Hopper-v5 | 12.34 ± 8.02 (n=2); paper 98.89 ± 3.09 | —; paper 74.16 ± 9.33 |",
            "| HalfCheetah-v5 | —; paper 82.56 ± 4.48 | 7.50 ± 3.54 (n=2); paper 15.01 ± 2.71 |",
        ],
        "{stdout}"
    );
    // J_n/J_0 per stage, mean over seeds: Hopper (6 + 17)/2 and (7.34 + 19.02)/2; HalfCheetah
    // (9 + 4)/2 and (11 + 6)/2.
    for row in [
        "| Hopper-v5 | lapse | 11.5 | 13.2 |",
        "| HalfCheetah-v5 | offline | 6.5 | 8.5 |",
    ] {
        assert!(lines.contains(&row), "{row} missing:\n{stdout}");
    }
    assert!(stdout.contains("sample std"), "{stdout}");
    let _ = std::fs::remove_dir_all(root);
}

/// A switch given as the `--set` it stands for is reported as the switch: the label is read off
/// the run's config.toml (the resolved config), not the method name in results.json.
#[test]
fn a_switch_set_by_hand_is_reported_under_the_switch() {
    let root = scratch("report-label");
    let cases = [
        ("plain", "", "lapse"),
        ("set", "no_offline = true\n", "lapse --no-offline"),
        ("valued", "fixed_kappa = 0.25\n", "lapse --fixed-kappa 0.25"),
        ("off", "no_recon = false\n", "lapse"),
    ];
    let mut cmd = bin();
    cmd.arg("report");
    for (k, (name, lapse, _)) in cases.iter().enumerate() {
        let dir = root.join(name);
        run_folder(
            &dir,
            "lapse",
            "Hopper-v5",
            vec![seed(k as u64, [500.0, 500.0])],
        );
        let config = format!(
            "[run]\nalgo = \"lapse\"\nenv = \"Hopper-v5\"\npreset = \"quick\"\n\n[lapse]\n{lapse}"
        );
        std::fs::write(dir.join("config.toml"), config).unwrap();
        cmd.arg(&dir);
    }
    let o = cmd.output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(
        stdout.lines().next().map(str::trim_end),
        Some("| Task | lapse | lapse --no-offline | lapse --fixed-kappa 0.25 |"),
        "{stdout}"
    );
    // "plain" and "off" are one label with two seeds.
    assert!(stdout.contains("50.00 ± 0.00 (n=2)"), "{stdout}");
    let _ = std::fs::remove_dir_all(root);
}
