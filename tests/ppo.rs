//! PPO: GAE against a hand-computed example, a small-budget run whose value loss falls and whose
//! return rises, determinism for a seed, and the saved policy round trip.
use serl_algos::backbones::ppo::{PpoConfig, PpoPolicy, evaluate, gae, train};
use serl_envs::{Kwargs, make};

#[test]
fn gae_matches_a_hand_computed_example() {
    // Three steps, the episode ends after step 1 (so step 2 starts a new one), bootstrap 0.5.
    let (r, v, d) = ([1.0f32, 2.0, 3.0], [0.5f32, 1.0, 1.5], [0.0f32, 0.0, 1.0]);
    let (g, l) = (0.9f32, 0.8f32);
    let adv = gae(&r, &v, &d, 0.5, 0.0, g, l);
    let d2 = 3.0 + g * 0.5 - 1.5; // bootstraps from next_value
    let a2 = d2;
    let d1 = 2.0 - 1.0; // dones[2] = 1: no bootstrap into the next episode
    let a1 = d1;
    let d0 = 1.0 + g * 1.0 - 0.5;
    let a0 = d0 + g * l * a1;
    for (got, want) in adv.iter().zip([a0, a1, a2]) {
        assert!((got - want).abs() < 1e-6, "{adv:?} vs {:?}", [a0, a1, a2]);
    }
}

#[test]
fn a_short_run_learns_is_deterministic_and_saves() {
    let cfg = PpoConfig {
        total_steps: 8 * 1024,
        num_steps: 1024,
        num_minibatches: 16,
        seed: 3,
        ..PpoConfig::default()
    };
    let (policy, log) = train("Hopper-v5", &Kwargs::new(), &cfg, &mut |_| {}).unwrap();
    assert_eq!(log.len(), 8);
    let first = log[0].value_loss;
    let last = log.iter().rev().take(2).map(|r| r.value_loss).sum::<f32>() / 2.0;
    assert!(last < first, "value loss {first} -> {last}");
    let r0 = log[0].episodic_return.unwrap();
    let r_end = log
        .iter()
        .rev()
        .take(2)
        .filter_map(|r| r.episodic_return)
        .sum::<f64>()
        / 2.0;
    assert!(r_end > r0, "episodic return {r0} -> {r_end}");
    // Same seed, same first updates.
    let cfg2 = PpoConfig {
        total_steps: 2 * 1024,
        ..cfg.clone()
    };
    let (_, a) = train("Hopper-v5", &Kwargs::new(), &cfg2, &mut |_| {}).unwrap();
    let (_, b) = train("Hopper-v5", &Kwargs::new(), &cfg2, &mut |_| {}).unwrap();
    assert_eq!(
        a.iter()
            .map(|r| (r.value_loss, r.policy_loss))
            .collect::<Vec<_>>(),
        b.iter()
            .map(|r| (r.value_loss, r.policy_loss))
            .collect::<Vec<_>>()
    );
    // Save, load, evaluate identically.
    let dir = std::env::temp_dir().join(format!("serl-bench-ppo-{}", std::process::id()));
    policy.save(&dir).unwrap();
    let back = PpoPolicy::load(&dir, 11, 3).unwrap();
    let mut env = make("Hopper-v5").unwrap();
    assert_eq!(
        evaluate(&policy, env.as_mut(), 2, 0).unwrap(),
        evaluate(&back, env.as_mut(), 2, 0).unwrap()
    );
    assert!(
        PpoPolicy::load(&dir, 17, 6).is_err(),
        "a Hopper policy is refused for HalfCheetah's sizes"
    );
    for r in &log {
        println!(
            "{} return {:?} vloss {:.3} pg {:.4} kl {:.4} sps {:.0}",
            r.global_step, r.episodic_return, r.value_loss, r.policy_loss, r.approx_kl, r.sps
        );
    }
}
