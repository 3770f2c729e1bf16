//! The registry: ids, aliases, the spec's TimeLimit, keyword overrides that change behaviour.
use serl_envs::{
    Action, Env, KwValue, Kwargs, Space, keywords, make, make_with, parse_kwargs, registry,
};

fn kw(items: &[&str]) -> Kwargs {
    parse_kwargs(items).unwrap()
}

fn obs_dim(env: &dyn Env) -> usize {
    env.observation_space().flat_dim()
}

#[test]
fn ids_and_aliases_resolve_to_the_v5_tasks_with_gymnasium_spaces() {
    let cases = [
        (&["Hopper-v5", "hopper", "HOPPER"][..], "Hopper-v5", 11, 3),
        (
            &["HalfCheetah-v5", "halfcheetah", "cheetah"][..],
            "HalfCheetah-v5",
            17,
            6,
        ),
        (
            &["Walker2d-v5", "walker2d", "walker"][..],
            "Walker2d-v5",
            17,
            6,
        ),
        (&["Ant-v5", "ant"][..], "Ant-v5", 105, 8),
    ];
    for (names, id, obs, act) in cases {
        for name in names {
            let env = make(name).unwrap();
            assert_eq!(env.id(), id);
            assert_eq!(obs_dim(env.as_ref()), obs, "{id} obs");
            let Space::Box(b) = env.action_space() else {
                panic!()
            };
            assert_eq!(b.len(), act, "{id} actions");
            assert!(
                b.low.iter().all(|&l| l == -1.0) && b.high.iter().all(|&h| h == 1.0),
                "{id} ctrlrange"
            );
        }
    }
    assert_eq!(registry().len(), 8);
}

#[test]
fn pong_and_freeway_resolve_with_ale_frames_and_their_minimal_action_sets() {
    for name in ["PongNative-v0", "pong", "Pong"] {
        let mut env = make(name).unwrap();
        assert_eq!(env.id(), "PongNative-v0");
        let Space::Box(b) = env.observation_space() else {
            panic!()
        };
        assert_eq!(b.shape, vec![210, 160, 3]);
        let Space::Discrete(d) = env.action_space() else {
            panic!()
        };
        assert_eq!(d.n, 6);
        let (obs, _) = env.reset(Some(0)).unwrap();
        assert!(obs.as_image().is_some());
    }
    let mut env = make("freeway").unwrap();
    assert_eq!(env.id(), "FreewayNative-v0");
    assert_eq!(env.action_space().flat_dim(), 1);
    assert!(matches!(env.action_space(), Space::Discrete(d) if d.n == 3));
    assert!(env.reset(Some(0)).unwrap().0.as_image().is_some());
    // A slower computer paddle is a keyword; a bad value is refused.
    assert!(make_with("pong", &kw(&["cpu_speed=1.0"])).is_ok());
    let e = make_with("pong", &kw(&["cpu_speed=-1"]))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("speeds must be positive"), "{e}");
}

#[test]
fn make_adds_a_time_limit_of_1000_steps() {
    let mut env = make("halfcheetah").unwrap();
    env.reset(Some(0)).unwrap();
    let a = Action::Continuous(vec![0.0; 6]);
    for t in 1..=1000 {
        let s = env.step(&a).unwrap();
        assert_eq!(s.truncated, t == 1000, "step {t}");
        assert!(!s.terminated);
    }
}

#[test]
fn max_episode_steps_keyword_changes_the_limit_and_zero_removes_it() {
    let mut env = make_with("halfcheetah", &kw(&["max_episode_steps=5"])).unwrap();
    env.reset(Some(0)).unwrap();
    let a = Action::Continuous(vec![0.0; 6]);
    let truncs: Vec<bool> = (0..5).map(|_| env.step(&a).unwrap().truncated).collect();
    assert_eq!(truncs, [false, false, false, false, true]);
    let mut env = make_with("halfcheetah", &kw(&["max_episode_steps=0"])).unwrap();
    env.reset(Some(0)).unwrap();
    for _ in 0..1100 {
        assert!(!env.step(&a).unwrap().truncated);
    }
}

#[test]
fn observation_keywords_change_the_layout() {
    assert_eq!(
        obs_dim(
            make_with(
                "hopper",
                &kw(&["exclude_current_positions_from_observation=false"])
            )
            .unwrap()
            .as_ref()
        ),
        12
    );
    assert_eq!(
        obs_dim(
            make_with("ant", &kw(&["include_cfrc_ext_in_observation=false"]))
                .unwrap()
                .as_ref()
        ),
        27
    );
    assert_eq!(
        obs_dim(
            make_with(
                "ant",
                &kw(&["exclude_current_positions_from_observation=false"])
            )
            .unwrap()
            .as_ref()
        ),
        107
    );
}

#[test]
fn zero_reset_noise_starts_at_the_model_default_pose() {
    let mut env = make_with("hopper", &kw(&["reset_noise_scale=0"])).unwrap();
    let (obs, _) = env.reset(Some(3)).unwrap();
    // qpos0 of hopper.xml: rootz = 1.25 (its ref), everything else 0; qvel 0.
    let mut expected = vec![0.0; 11];
    expected[0] = 1.25;
    assert_eq!(obs.as_vector().unwrap(), expected.as_slice());
}

#[test]
fn reward_and_termination_keywords_take_effect() {
    // Without termination the hopper keeps going after it falls.
    let mut env = make_with(
        "hopper",
        &kw(&[
            "terminate_when_unhealthy=false",
            "healthy_reward=0",
            "ctrl_cost_weight=0",
        ]),
    )
    .unwrap();
    env.reset(Some(0)).unwrap();
    let a = Action::Continuous(vec![1.0, -1.0, 1.0]);
    let mut rewards = Vec::new();
    for _ in 0..300 {
        let s = env.step(&a).unwrap();
        assert!(!s.terminated);
        assert_eq!(s.info.get("reward_survive"), Some(0.0));
        assert_eq!(s.reward, s.info.get("reward_forward").unwrap());
        rewards.push(s.reward);
    }
    // A healthy-z range that no state satisfies terminates at once.
    let mut env = make_with("hopper", &kw(&["healthy_z_range=5,inf"])).unwrap();
    env.reset(Some(0)).unwrap();
    assert!(
        env.step(&Action::Continuous(vec![0.0; 3]))
            .unwrap()
            .terminated
    );
    let mut env = make_with("ant", &kw(&["healthy_z_range=(0.2, 0.3)"])).unwrap();
    env.reset(Some(0)).unwrap();
    assert!(
        env.step(&Action::Continuous(vec![0.0; 8]))
            .unwrap()
            .terminated
    );
}

#[test]
fn keywords_are_listed_with_their_defaults() {
    let k = keywords("hopper").unwrap();
    let get = |name: &str| k.iter().find(|(n, _)| *n == name).map(|(_, d)| d.clone());
    assert_eq!(get("healthy_z_range").as_deref(), Some("(0.7, inf)"));
    assert_eq!(get("ctrl_cost_weight").as_deref(), Some("0.001"));
    assert_eq!(get("max_episode_steps").as_deref(), Some("1000"));
    let k = keywords("ant").unwrap();
    assert!(
        k.iter()
            .any(|(n, d)| *n == "contact_cost_weight" && d == "0.0005")
    );
}

#[test]
fn command_line_values_parse_to_typed_keywords() {
    assert_eq!(KwValue::parse("true"), KwValue::Bool(true));
    assert_eq!(KwValue::parse("0.25"), KwValue::Num(0.25));
    assert_eq!(
        KwValue::parse("(0.5, inf)"),
        KwValue::Pair(0.5, f64::INFINITY)
    );
    assert_eq!(KwValue::parse("[-1,1]"), KwValue::Pair(-1.0, 1.0));
    assert_eq!(
        KwValue::parse("hopper.xml"),
        KwValue::Text("hopper.xml".into())
    );
    assert!(parse_kwargs(&["no_equals_sign"]).is_err());
}
