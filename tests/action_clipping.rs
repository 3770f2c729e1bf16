//! Actions are executed as CleanRL's `ClipAction` wrapper executes them: evaluation and data
//! collection clip a policy's action to the action box before the step (a Gaussian policy's mean
//! may leave it; MuJoCo clamps the control, but Gymnasium's control cost is computed on the action
//! it is given); D_n stores the behaviour policy's output, as the Lapse authors' code does.
use serl_algos::backbones::evaluate_with;
use serl_envs::{Action, Env, make};
use serl_evolutions::{Dataset, Schedule, StagedEnv};

#[test]
fn evaluation_charges_the_control_cost_of_the_clipped_action() {
    let mut env = make("HalfCheetah-v5").unwrap();
    let ad = env.action_space().flat_dim();
    let inside = evaluate_with(env.as_mut(), 2, 7, &mut |_| vec![1.0; ad]).unwrap();
    let outside = evaluate_with(env.as_mut(), 2, 7, &mut |_| vec![3.0; ad]).unwrap();
    assert_eq!(
        inside, outside,
        "an action beyond the box is the box's edge"
    );
    // Unclipped, the env charges 0.1·Σa² for force MuJoCo never applies.
    env.reset(Some(7)).unwrap();
    let a = env.step(&Action::Continuous(vec![3.0; ad])).unwrap();
    env.reset(Some(7)).unwrap();
    let b = env.step(&Action::Continuous(vec![1.0; ad])).unwrap();
    assert!((b.reward - a.reward - 0.1 * 8.0 * ad as f64).abs() < 1e-4);
}

/// Hopper under `ClipAction`, staged as the protocol stages it.
fn staged_hopper() -> StagedEnv {
    let env: Box<dyn serl_envs::Env> = Box::new(serl_envs::wrappers::ClipAction::new(
        make("Hopper-v5").unwrap(),
    ));
    let chain = Schedule::named("paper", env.as_ref())
        .unwrap()
        .build(env.as_ref(), 2)
        .unwrap();
    StagedEnv::new(env, chain, 0, 2).unwrap()
}

#[test]
fn datasets_execute_clipped_and_store_the_policy_output() {
    let mut staged = staged_hopper();
    let d = Dataset::collect(&mut staged, 2, 5, &mut |_| {
        Action::Continuous(vec![2.5, -4.0, 0.5])
    })
    .unwrap();
    assert!(!d.actions.is_empty());
    for a in d.actions.chunks(3) {
        assert_eq!(a, [2.5, -4.0, 0.5]);
    }
    // Executed clipped: the same returns as the box's edge.
    let mut staged = staged_hopper();
    let e = Dataset::collect(&mut staged, 2, 5, &mut |_| {
        Action::Continuous(vec![1.0, -1.0, 0.5])
    })
    .unwrap();
    assert_eq!(d.episode_returns, e.episode_returns);
}
