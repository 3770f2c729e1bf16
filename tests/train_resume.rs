//! Training checkpoints: a PPO or Wocar-PPO run interrupted after some iterations and started
//! again from its checkpoint ends with exactly the policy and log of the run that was never
//! interrupted; checkpoints of another run, or with a damaged action record, are refused.
use serl_algos::backbones::ppo::{self, PpoConfig, PpoLogRow, PpoPolicy};
use serl_algos::backbones::train_checkpoint::TrainCheckpoint;
use serl_algos::backbones::wocar_ppo::{self, WocarConfig};
use serl_envs::Kwargs;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;

fn small(seed: u64) -> PpoConfig {
    PpoConfig {
        total_steps: 6 * 256,
        num_steps: 256,
        num_minibatches: 4,
        update_epochs: 2,
        seed,
        ..PpoConfig::default()
    }
}

fn small_wocar() -> WocarConfig {
    let mut w = WocarConfig::for_env("Hopper-v5");
    w.ppo = small(3);
    w.search_candidates = 4;
    w.search_steps = 2;
    w.sgld_steps = 2;
    w.eps_ramp = 0.5;
    w
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("serl-bench-resume-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Everything of a log row but the wall-clock speed.
fn rows(log: &[PpoLogRow]) -> Vec<PpoLogRow> {
    log.iter()
        .map(|r| PpoLogRow {
            sps: 0.0,
            ..r.clone()
        })
        .collect()
}

fn same_policy(a: &PpoPolicy, b: &PpoPolicy) {
    assert_eq!(a.actor.weights(), b.actor.weights(), "actor weights differ");
    assert_eq!(a.log_std, b.log_std, "log-std differs");
    assert_eq!(
        a.obs_rms.mean, b.obs_rms.mean,
        "observation statistics differ"
    );
    assert_eq!(a.obs_rms.var, b.obs_rms.var);
}

type Train<'a> = &'a dyn Fn(
    &TrainCheckpoint,
    &mut dyn FnMut(&PpoLogRow),
) -> serl_algos::Result<(PpoPolicy, Vec<PpoLogRow>)>;

/// Runs `train` uninterrupted, then interrupted (a panic in the callback at row `stop`) and
/// resumed, and checks both end the same.
fn interrupted_equals_uninterrupted(name: &str, train: Train, stop: usize) {
    let ck_a = TrainCheckpoint {
        dir: tmp(&format!("{name}-a")),
        every: 2,
    };
    let (pa, la) = train(&ck_a, &mut |_| {}).unwrap();

    let ck = TrainCheckpoint {
        dir: tmp(&format!("{name}-b")),
        every: 2,
    };
    let mut first = Vec::new();
    let r = catch_unwind(AssertUnwindSafe(|| {
        train(&ck, &mut |r| {
            first.push(r.clone());
            if first.len() == stop {
                panic!("interrupted on purpose");
            }
        })
    }));
    assert!(r.is_err(), "the first run should have been interrupted");
    assert!(
        ck.exists(),
        "no checkpoint was written before the interruption"
    );
    let mut replayed = Vec::new();
    let (pb, lb) = train(&ck, &mut |r| replayed.push(r.clone())).unwrap();
    same_policy(&pa, &pb);
    assert_eq!(rows(&la), rows(&lb), "log rows differ");
    assert_eq!(
        rows(&replayed),
        rows(&lb),
        "callback did not see every row once"
    );
    // It did resume (a run from scratch would end the same): the rows before the checkpoint are
    // the interrupted run's own, wall-clock speed included.
    let k = (stop - 1) / 2 * 2;
    assert!(k > 0);
    assert_eq!(
        replayed[..k],
        first[..k],
        "rows before the checkpoint were recomputed"
    );
    let _ = std::fs::remove_dir_all(&ck.dir);
    let _ = std::fs::remove_dir_all(&ck_a.dir);
}

#[test]
fn ppo_resumes_bit_exactly() {
    let cfg = small(7);
    // Stopped at row 4: checkpoint after iteration 2, actions of iteration 3 recorded past it
    // (cut off on resume).
    interrupted_equals_uninterrupted(
        "ppo",
        &|ck, cb| ppo::train_checkpointed("Hopper-v5", &Kwargs::new(), &cfg, ck, cb),
        4,
    );
}

#[test]
fn a_checkpointed_run_equals_a_plain_one() {
    let cfg = small(5);
    let (pa, la) = ppo::train("Hopper-v5", &Kwargs::new(), &cfg, &mut |_| {}).unwrap();
    let ck = TrainCheckpoint {
        dir: tmp("plain"),
        every: 1,
    };
    let (pb, lb) =
        ppo::train_checkpointed("Hopper-v5", &Kwargs::new(), &cfg, &ck, &mut |_| {}).unwrap();
    same_policy(&pa, &pb);
    assert_eq!(rows(&la), rows(&lb));
    let _ = std::fs::remove_dir_all(&ck.dir);
}

#[test]
fn wocar_ppo_resumes_bit_exactly() {
    let w = small_wocar();
    // Stopped at row 5: checkpoint after iteration 4, with the worst-case Q̲ and its optimiser.
    interrupted_equals_uninterrupted(
        "wocar",
        &|ck, cb| wocar_ppo::train_checkpointed("Hopper-v5", &Kwargs::new(), &w, ck, cb),
        5,
    );
}

#[test]
fn checkpoints_of_another_run_or_damaged_ones_are_refused() {
    let cfg = small(11);
    let ck = TrainCheckpoint {
        dir: tmp("refuse"),
        every: 1,
    };
    let mut seen = 0;
    let r = catch_unwind(AssertUnwindSafe(|| {
        ppo::train_checkpointed("Hopper-v5", &Kwargs::new(), &cfg, &ck, &mut |_| {
            seen += 1;
            if seen == 3 {
                panic!("interrupted on purpose");
            }
        })
    }));
    assert!(r.is_err() && ck.exists());
    // Another seed, another env.
    let other = small(12);
    let e = ppo::train_checkpointed("Hopper-v5", &Kwargs::new(), &other, &ck, &mut |_| {})
        .err()
        .expect("another config must be refused")
        .to_string();
    assert!(e.contains("another run"), "{e}");
    let e = ppo::train_checkpointed("Walker2d-v5", &Kwargs::new(), &cfg, &ck, &mut |_| {})
        .err()
        .expect("another env must be refused")
        .to_string();
    assert!(e.contains("another run"), "{e}");
    // A Wocar-PPO run does not pick up a PPO checkpoint.
    let mut w = small_wocar();
    w.ppo = cfg.clone();
    assert!(
        wocar_ppo::train_checkpointed("Hopper-v5", &Kwargs::new(), &w, &ck, &mut |_| {}).is_err()
    );
    // An action record changed by one value: the replay does not rebuild the checkpoint's env.
    let actions = ck.dir.join("actions.f32");
    let original = std::fs::read(&actions).unwrap();
    let mut changed = original.clone();
    changed[..4].copy_from_slice(&0.123f32.to_le_bytes());
    std::fs::write(&actions, &changed).unwrap();
    let e = ppo::train_checkpointed("Hopper-v5", &Kwargs::new(), &cfg, &ck, &mut |_| {})
        .err()
        .expect("a replay that differs must be refused")
        .to_string();
    assert!(e.contains("did not rebuild"), "{e}");
    std::fs::write(&actions, &original).unwrap();
    // A damaged action record.
    let len = std::fs::metadata(&actions).unwrap().len();
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(&actions)
        .unwrap();
    f.set_len(len / 3).unwrap();
    let e = ppo::train_checkpointed("Hopper-v5", &Kwargs::new(), &cfg, &ck, &mut |_| {})
        .err()
        .expect("a truncated action record must be refused")
        .to_string();
    assert!(e.contains("truncated"), "{e}");
    // A corrupt state file.
    let state = ck.dir.join("state").join("state.json");
    std::fs::write(&state, b"{not json").unwrap();
    let e = ppo::train_checkpointed("Hopper-v5", &Kwargs::new(), &cfg, &ck, &mut |_| {})
        .err()
        .expect("a corrupt state must be refused")
        .to_string();
    assert!(e.contains("corrupt"), "{e}");
    let _ = std::fs::remove_dir_all(&ck.dir);
}
