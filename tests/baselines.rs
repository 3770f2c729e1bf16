//! The RL-GAN, FPT, PAD, LUSR and CUP baselines (paper B.3) through the command line, quick preset, Hopper seed 0:
//! each runs the protocol and writes its declared column; a run cut after stage 1 resumes from its
//! saved stage-1 policy (Agent::load) and gives the uninterrupted run's stage-2 numbers exactly —
//! the adapted policy survives saving and loading bit for bit; RL-GAN's π_0 is plain PPO (its own
//! cache entry), PAD's is PPO + its self-supervised head (another), while FPT, LUSR and CUP share
//! the Wocar-PPO π_0 of Lapse and Offline; CUP adds one cache entry per source policy.
mod support;

use support::{forget_after_stage_1, ok, quick, read_json, scratch, stages};

/// Runs `algo` for two stages, then forgets stage 2 and reruns it; returns the run folder.
fn run_and_resume(algo: &str, cache: &std::path::Path, column: &str) {
    let out = scratch(&format!("baseline-{algo}"));
    let args = ["--seeds", "0", "--stages", "2"];
    ok(&quick(algo, &out, cache, &args));
    let first = read_json(&out.join("results.json"));
    let st = stages(&first["seeds"][0]);
    assert_eq!(st.len(), 2);
    for s in st {
        assert!(s["j"].as_f64().unwrap().is_finite(), "{s}");
        assert!(
            s["report"][column].as_f64().unwrap().is_finite(),
            "{algo}: {s}"
        );
    }
    let csv = std::fs::read_to_string(out.join("stages.csv")).unwrap();
    assert!(csv.lines().next().unwrap().contains(column), "{csv}");

    forget_after_stage_1(&out.join("seed-0"), 2);
    std::fs::remove_file(out.join("results.json")).unwrap();
    let o = quick(algo, &out, cache, &args);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("resuming"));
    let again = read_json(&out.join("results.json"));
    let (a, b) = (&stages(&again["seeds"][0])[1], &st[1]);
    for k in ["j", "j_std", "data_return", "report"] {
        assert_eq!(
            a[k], b[k],
            "{algo}: stage 2 {k} after loading stage 1's policy"
        );
    }
    assert_eq!(again["score_mean"], first["score_mean"]);
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn rl_gan_fpt_pad_lusr_and_cup_run_resume_from_their_saved_policies_and_pick_their_pi0() {
    let t0 = std::time::Instant::now();
    let cache = scratch("baseline-cache");
    run_and_resume("rl-gan", &cache, "translation/final_loss");
    run_and_resume("fpt", &cache, "clone/target_gap");
    run_and_resume("pad", &cache, "ss/final_loss");
    run_and_resume("lusr", &cache, "lusr/cross_loss");
    run_and_resume("cup", &cache, "cup/guided");
    let mut keys: Vec<String> = std::fs::read_dir(&cache)
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_dir())
        .map(|e| std::fs::read_to_string(e.path().join("done")).unwrap())
        .collect();
    keys.sort();
    // Sorted: RL-GAN's plain PPO, FPT's, LUSR's and CUP's Wocar-PPO, CUP's two sources
    // ({"cup_source":…}), PAD's PPO + π_s ({"pad":…,"pretrain":…}).
    assert_eq!(keys.len(), 5, "{keys:?}");
    assert!(
        keys[0].contains("\"algo\":\"ppo\"") && keys[1].contains("\"wocar-ppo\""),
        "{keys:?}"
    );
    assert!(
        keys[2..4]
            .iter()
            .all(|k| k.contains("\"cup_source\"") && k.contains("\"algo\":\"ppo\"")),
        "{keys:?}"
    );
    assert_ne!(keys[2], keys[3], "each source domain has its own entry");
    assert!(
        keys[4].contains("\"ss_weight\"") && keys[4].contains("\"algo\":\"ppo\""),
        "{keys:?}"
    );
    // FPT's π_0 is the one Lapse uses: a Lapse run on this cache trains nothing.
    let out = scratch("baseline-lapse");
    let o = quick("lapse", &out, &cache, &["--seeds", "0", "--stages", "1"]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("π_0 from the cache"));
    let _ = std::fs::remove_dir_all(out);
    let _ = std::fs::remove_dir_all(cache);
    println!("baseline runs in {:.1} s", t0.elapsed().as_secs_f64());
}
