//! Vector env: autoreset semantics, seeding, and results independent of the number of workers.
use serl_envs::vector::{AutoresetMode, VectorEnv};
use serl_envs::{Action, Env, Kwargs, make, parse_kwargs};

fn kw(items: &[&str]) -> Kwargs {
    parse_kwargs(items).unwrap()
}

fn actions(n: usize, t: usize, dim: usize) -> Vec<Action> {
    (0..n)
        .map(|i| {
            Action::Continuous(
                (0..dim)
                    .map(|j| (((i * 7 + t * 3 + j) % 11) as f32 / 5.5) - 1.0)
                    .collect(),
            )
        })
        .collect()
}

#[test]
fn copies_are_seeded_seed_plus_index() {
    let mut v = VectorEnv::make("hopper", &Kwargs::new(), 3, 1, AutoresetMode::NextStep).unwrap();
    let (obs, _) = v.reset(Some(10)).unwrap();
    for (i, o) in obs.iter().enumerate() {
        let mut e = make("hopper").unwrap();
        assert_eq!(&e.reset(Some(10 + i as u64)).unwrap().0, o);
    }
}

#[test]
fn next_step_autoreset_returns_the_reset_observation_with_zero_reward() {
    let mut v = VectorEnv::make(
        "halfcheetah",
        &kw(&["max_episode_steps=3"]),
        2,
        1,
        AutoresetMode::NextStep,
    )
    .unwrap();
    v.reset(Some(0)).unwrap();
    for t in 0..3 {
        let s = v.step(&actions(2, t, 6)).unwrap();
        assert_eq!(s.truncated, vec![t == 2; 2]);
    }
    let s = v.step(&actions(2, 3, 6)).unwrap();
    assert_eq!(s.rewards, vec![0.0, 0.0]);
    assert_eq!(s.truncated, vec![false, false]);
    assert!(s.final_obs.iter().all(Option::is_none));
    // Then a fresh episode runs again.
    let s = v.step(&actions(2, 4, 6)).unwrap();
    assert!(s.rewards.iter().all(|r| *r != 0.0));
}

#[test]
fn same_step_autoreset_keeps_the_final_observation() {
    let mut v = VectorEnv::make(
        "halfcheetah",
        &kw(&["max_episode_steps=2"]),
        2,
        1,
        AutoresetMode::SameStep,
    )
    .unwrap();
    v.reset(Some(0)).unwrap();
    v.step(&actions(2, 0, 6)).unwrap();
    let s = v.step(&actions(2, 1, 6)).unwrap();
    assert_eq!(s.truncated, vec![true, true]);
    assert!(s.final_obs.iter().all(Option::is_some));
    assert_ne!(s.final_obs[0].as_ref().unwrap(), &s.obs[0]);
    let s = v.step(&actions(2, 2, 6)).unwrap();
    assert!(
        s.rewards.iter().all(|r| *r != 0.0),
        "SameStep never spends a step on the reset"
    );
}

#[test]
fn two_workers_give_exactly_the_results_of_one() {
    let run = |workers: usize| {
        let mut v = VectorEnv::make(
            "hopper",
            &Kwargs::new(),
            5,
            workers,
            AutoresetMode::NextStep,
        )
        .unwrap();
        let (mut all, _) = v.reset(Some(42)).unwrap();
        let mut rewards = Vec::new();
        for t in 0..120 {
            let s = v.step(&actions(5, t, 3)).unwrap();
            rewards.extend(s.rewards);
            all.extend(s.obs);
        }
        (all, rewards)
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn wrong_number_of_actions_is_an_error_and_errors_come_back_from_workers() {
    let mut v = VectorEnv::make("hopper", &Kwargs::new(), 4, 2, AutoresetMode::NextStep).unwrap();
    v.reset(Some(0)).unwrap();
    assert!(
        v.step(&actions(3, 0, 3))
            .unwrap_err()
            .to_string()
            .contains("3 actions for 4 envs")
    );
    let mut bad = actions(4, 0, 3);
    bad[3] = Action::Continuous(vec![0.0; 2]);
    assert!(v.step(&bad).is_err());
    assert!(VectorEnv::new(Vec::new(), 1, AutoresetMode::NextStep).is_err());
}
