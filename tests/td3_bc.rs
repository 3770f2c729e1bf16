//! TD3+BC: on real Hopper transitions its behaviour-cloning part (α = 0) fits the data, the full
//! loss stays finite and is deterministic for a seed, and bad datasets are refused.
use serl_algos::backbones::td3_bc::{Td3BcConfig, Transitions, evaluate, train};
use serl_envs::{Action, make};

/// 10 Hopper episodes of a fixed, state-dependent controller: real rollouts with a learnable rule.
fn dataset() -> Transitions {
    let mut env = make("hopper").unwrap();
    let mut d = Transitions {
        obs_dim: 11,
        act_dim: 3,
        ..Default::default()
    };
    for ep in 0..10 {
        let (mut o, _) = env.reset(Some(ep)).unwrap();
        loop {
            let v = o.as_vector().unwrap().to_vec();
            let a: Vec<f32> = vec![
                (-2.0 * v[2]).tanh() as f32,
                (1.5 * v[3] - v[8]).tanh() as f32,
                (0.5 - v[4]).tanh() as f32,
            ];
            let s = env.step(&Action::Continuous(a.clone())).unwrap();
            d.obs.extend(v.iter().map(|x| *x as f32));
            d.actions.extend(a);
            d.rewards.push(s.reward as f32);
            d.next_obs
                .extend(s.obs.as_vector().unwrap().iter().map(|x| *x as f32));
            d.terminals.push(if s.terminated { 1.0 } else { 0.0 });
            if s.done() {
                break;
            }
            o = s.obs;
        }
    }
    d
}

#[test]
fn a_small_run_imitates_and_is_deterministic() {
    let data = dataset();
    // The first logged row (iteration 2) holds the untrained actor's behaviour-cloning error.
    let cfg = Td3BcConfig {
        iterations: 400,
        batch_size: 64,
        hidden: vec![64, 64],
        seed: 4,
        ..Td3BcConfig::default()
    };
    let (policy, log) = train(&data, 1.0, &cfg, 2, &mut |_| {}).unwrap();
    assert_eq!(log.len(), 200);
    assert!(
        log.iter()
            .all(|r| r.critic_loss.is_finite() && r.actor_loss.is_finite())
    );
    // (With α = 2.5 the Q term, normalised to magnitude α, outweighs the BC term on this small
    // dataset, so the BC error need not fall; the return check is the recorded benchmark.)
    // With alpha = 0 it is behaviour cloning alone, which must fit much closer.
    let bc_only = Td3BcConfig {
        alpha: 0.0,
        ..cfg.clone()
    };
    let (_, bc) = train(&data, 1.0, &bc_only, 2, &mut |_| {}).unwrap();
    assert!(
        bc[199].bc_loss < 0.2 * bc[0].bc_loss,
        "BC loss {} -> {}",
        bc[0].bc_loss,
        bc[199].bc_loss
    );
    let (_, again) = train(&data, 1.0, &cfg, 2, &mut |_| {}).unwrap();
    assert_eq!(
        log.iter().map(|r| r.critic_loss).collect::<Vec<_>>(),
        again.iter().map(|r| r.critic_loss).collect::<Vec<_>>()
    );
    let mut env = make("hopper").unwrap();
    let r = evaluate(&policy, env.as_mut(), 2, 0).unwrap();
    assert!(r.iter().all(|x| x.is_finite()));
}

#[test]
fn bad_datasets_are_refused() {
    let mut d = dataset();
    d.rewards[3] = f32::NAN;
    assert!(
        train(&d, 1.0, &Td3BcConfig::default(), 0, &mut |_| {})
            .err()
            .unwrap()
            .to_string()
            .contains("NaN")
    );
    let mut d = dataset();
    d.actions.pop();
    assert!(train(&d, 1.0, &Td3BcConfig::default(), 0, &mut |_| {}).is_err());
}

/// `clip_actions` trains on the executed actions clip(a, ±max_action): with behaviour outputs
/// three times outside the box the BC term can only reach them after clipping.
#[test]
fn clip_actions_learns_the_executed_actions() {
    let mut data = dataset();
    data.actions.iter_mut().for_each(|a| *a *= 3.0);
    let cfg = Td3BcConfig {
        iterations: 400,
        batch_size: 64,
        hidden: vec![64, 64],
        alpha: 0.0,
        seed: 4,
        ..Td3BcConfig::default()
    };
    let raw = train(&data, 1.0, &cfg, 400, &mut |_| {}).unwrap().1;
    let clip = Td3BcConfig {
        clip_actions: true,
        ..cfg
    };
    let clipped = train(&data, 1.0, &clip, 400, &mut |_| {}).unwrap().1;
    // The raw targets are out of the actor's reach by (|a| − 1)² on every saturated component.
    let floor: f32 = data
        .actions
        .iter()
        .map(|a| (a.abs() - 1.0).max(0.0).powi(2))
        .sum::<f32>()
        / data.actions.len() as f32;
    assert!(floor > 0.05, "the test data must leave the box ({floor})");
    assert!(
        raw[0].bc_loss >= floor * 0.9,
        "raw {} floor {floor}",
        raw[0].bc_loss
    );
    assert!(
        clipped[0].bc_loss < 0.5 * raw[0].bc_loss,
        "clipped {} raw {}",
        clipped[0].bc_loss,
        raw[0].bc_loss
    );
}

#[test]
fn truncate_keeps_the_first_rows() {
    let data = dataset();
    let n = data.len();
    let t = data.clone().truncate(5);
    assert_eq!(t.len(), 5);
    assert_eq!(t.obs, data.obs[..5 * 11]);
    assert_eq!(t.next_obs, data.next_obs[..5 * 11]);
    assert_eq!(t.actions, data.actions[..15]);
    assert_eq!(t.rewards, data.rewards[..5]);
    assert_eq!(t.terminals, data.terminals[..5]);
    assert_eq!(data.clone().truncate(n + 10).len(), n);
}
