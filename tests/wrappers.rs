//! Wrappers behave as their Gymnasium namesakes.
use serl_envs::wrappers::{
    ClipAction, NormalizeObservation, RecordEpisodeStatistics, RunningMeanStd, TimeLimit,
    TransformObservation,
};
use serl_envs::{Action, Env, KwValue, Kwargs, Obs, Space, make, make_with};

fn raw(id: &str) -> Box<dyn Env> {
    let kw: Kwargs = [("max_episode_steps".to_string(), KwValue::Num(0.0))]
        .into_iter()
        .collect();
    make_with(id, &kw).unwrap()
}

#[test]
fn time_limit_truncates_and_resets_its_counter() {
    let mut env = TimeLimit::new(raw("halfcheetah"), 4);
    let a = Action::Continuous(vec![0.1; 6]);
    for _ in 0..2 {
        env.reset(Some(0)).unwrap();
        let t: Vec<bool> = (0..4).map(|_| env.step(&a).unwrap().truncated).collect();
        assert_eq!(t, [false, false, false, true]);
    }
}

#[test]
fn record_episode_statistics_reports_return_and_length() {
    let mut env = RecordEpisodeStatistics::new(TimeLimit::new(raw("halfcheetah"), 7));
    env.reset(Some(0)).unwrap();
    let a = Action::Continuous(vec![0.3; 6]);
    let mut total = 0.0;
    let mut last = None;
    for _ in 0..7 {
        let s = env.step(&a).unwrap();
        total += s.reward;
        last = Some(s);
    }
    let last = last.unwrap();
    assert_eq!(last.info.get("episode_l"), Some(7.0));
    assert!((last.info.get("episode_r").unwrap() - total).abs() < 1e-12);
    assert_eq!(env.last_episode().unwrap().l, 7);
}

#[test]
fn normalize_observation_matches_running_mean_std_and_can_be_frozen() {
    let mut env = NormalizeObservation::new(raw("hopper")).unwrap();
    let mut reference = raw("hopper");
    let mut rms = RunningMeanStd::new(11);
    let (o, _) = env.reset(Some(5)).unwrap();
    let (r, _) = reference.reset(Some(5)).unwrap();
    let check = |o: &Obs, r: &Obs, rms: &mut RunningMeanStd| {
        let mut x = r.as_vector().unwrap().to_vec();
        rms.update(&x);
        rms.normalize(&mut x, 1e-8);
        assert_eq!(o.as_vector().unwrap(), x.as_slice());
    };
    check(&o, &r, &mut rms);
    let a = Action::Continuous(vec![0.2, -0.1, 0.05]);
    for _ in 0..10 {
        let (so, sr) = (env.step(&a).unwrap(), reference.step(&a).unwrap());
        check(&so.obs, &sr.obs, &mut rms);
    }
    assert_eq!(env.stats(), &rms);
    // Variance of a constant-count start: count = 1e-4 + 11 updates.
    assert!((env.stats().count - (1e-4 + 11.0)).abs() < 1e-9);
    env.freeze(true);
    let before = env.stats().clone();
    env.step(&a).unwrap();
    assert_eq!(env.stats(), &before, "frozen statistics must not move");
}

#[test]
fn normalisation_statistics_round_trip_through_a_file() {
    let mut env = NormalizeObservation::new(raw("walker")).unwrap();
    env.reset(Some(1)).unwrap();
    for _ in 0..5 {
        env.step(&Action::Continuous(vec![0.1; 6])).unwrap();
    }
    let p = std::env::temp_dir().join(format!("serl-bench-rms-{}.json", std::process::id()));
    env.stats().save(&p).unwrap();
    let loaded = RunningMeanStd::load(&p, 17).unwrap();
    assert_eq!(&loaded, env.stats(), "bit-exact round trip");
    let mut other = NormalizeObservation::new(raw("walker")).unwrap();
    other.set_stats(loaded).unwrap();
    assert!(other.set_stats(RunningMeanStd::new(3)).is_err());
}

#[test]
fn clip_action_clips_to_the_bounds_before_the_env_sees_it() {
    // The control cost uses the raw action, so a clipped action costs less.
    let mut clipped = ClipAction::new(raw("halfcheetah"));
    let mut plain = raw("halfcheetah");
    clipped.reset(Some(0)).unwrap();
    plain.reset(Some(0)).unwrap();
    let big = Action::Continuous(vec![3.0; 6]);
    let a = clipped.step(&big).unwrap();
    let b = plain.step(&big).unwrap();
    assert!((a.info.get("reward_ctrl").unwrap() - (-0.1 * 6.0)).abs() < 1e-6);
    assert!((b.info.get("reward_ctrl").unwrap() - (-0.1 * 54.0)).abs() < 1e-5);
    // MuJoCo clamps ctrl itself, so the physics is the same.
    assert_eq!(a.obs, b.obs);
    assert!(
        clipped
            .step(&Action::Continuous(vec![f32::NAN; 6]))
            .is_err()
    );
}

#[test]
fn transform_observation_applies_its_function_and_space() {
    let space = Space::Box(serl_envs::BoxSpace::unbounded(2));
    let mut env = TransformObservation::new(
        make("hopper").unwrap(),
        |o: Obs| Obs::Vector(o.as_vector().unwrap()[..2].to_vec()),
        space.clone(),
    );
    let (o, _) = env.reset(Some(0)).unwrap();
    assert_eq!(o.as_vector().unwrap().len(), 2);
    assert_eq!(env.observation_space(), &space);
    let s = env.step(&Action::Continuous(vec![0.0; 3])).unwrap();
    assert_eq!(s.obs.as_vector().unwrap().len(), 2);
    // Forwarded: the sensor panel of the env inside.
    assert!(!env.sensor_panel().is_empty());
}
