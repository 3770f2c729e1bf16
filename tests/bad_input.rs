//! Bad input gets a typed error that says what is wrong — never a panic, never a silent value.
use serl_envs::{Action, EnvError, KwValue, Kwargs, PhysicsState, make, make_with, trace};
use std::path::PathBuf;

fn kw(pairs: &[(&str, KwValue)]) -> Kwargs {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect()
}

fn tmp(name: &str, contents: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("serl-bench-bad-input-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, contents).unwrap();
    p
}

#[test]
fn wrong_action_length_is_refused() {
    let mut env = make("Hopper-v5").unwrap();
    env.reset(Some(0)).unwrap();
    let e = env.step(&Action::Continuous(vec![0.0; 4])).unwrap_err();
    assert!(
        matches!(
            e,
            EnvError::ActionDim {
                expected: 3,
                got: 4
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string()
            .contains("4 components but the action space has 3"),
        "{e}"
    );
}

#[test]
fn nan_and_infinite_actions_are_refused() {
    let mut env = make("walker").unwrap();
    env.reset(Some(0)).unwrap();
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut a = vec![0.0; 6];
        a[2] = bad;
        let e = env.step(&Action::Continuous(a)).unwrap_err();
        assert!(
            matches!(e, EnvError::NonFiniteAction { index: 2, .. }),
            "{e}"
        );
    }
    // The env is still usable after a refused action.
    env.step(&Action::Continuous(vec![0.0; 6])).unwrap();
}

#[test]
fn discrete_action_on_a_continuous_env_is_refused() {
    let mut env = make("ant").unwrap();
    env.reset(Some(0)).unwrap();
    let e = env.step(&Action::Discrete(1)).unwrap_err();
    assert!(
        matches!(
            e,
            EnvError::ActionKind {
                expected: "continuous",
                got: "discrete"
            }
        ),
        "{e}"
    );
}

#[test]
fn step_before_reset_is_refused() {
    let mut env = make("hopper").unwrap();
    let e = env.step(&Action::Continuous(vec![0.0; 3])).unwrap_err();
    assert!(matches!(e, EnvError::StepBeforeReset), "{e}");
}

#[test]
fn step_after_termination_without_reset_is_refused() {
    let mut env = make("hopper").unwrap();
    env.reset(Some(0)).unwrap();
    let mut terminated = false;
    for _ in 0..1000 {
        if env
            .step(&Action::Continuous(vec![1.0, -1.0, 1.0]))
            .unwrap()
            .terminated
        {
            terminated = true;
            break;
        }
    }
    assert!(
        terminated,
        "full-torque actions should make the hopper fall"
    );
    let e = env.step(&Action::Continuous(vec![0.0; 3])).unwrap_err();
    assert!(matches!(e, EnvError::StepAfterDone), "{e}");
    assert!(e.to_string().contains("call reset() first"));
    env.reset(None).unwrap();
    env.step(&Action::Continuous(vec![0.0; 3])).unwrap();
}

#[test]
fn step_after_truncation_without_reset_is_refused() {
    let mut env = make_with(
        "halfcheetah",
        &kw(&[("max_episode_steps", KwValue::Num(3.0))]),
    )
    .unwrap();
    env.reset(Some(0)).unwrap();
    for t in 0..3 {
        let s = env.step(&Action::Continuous(vec![0.0; 6])).unwrap();
        assert_eq!(s.truncated, t == 2);
    }
    assert!(matches!(
        env.step(&Action::Continuous(vec![0.0; 6])).unwrap_err(),
        EnvError::StepAfterDone
    ));
}

#[test]
fn unknown_id_lists_known_ids_and_the_closest() {
    let e = make("Hoper-v5").unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("did you mean `Hopper-v5`"), "{msg}");
    assert!(
        msg.contains("HalfCheetah-v5") && msg.contains("Ant-v5"),
        "{msg}"
    );
    let e = make("walkr").unwrap_err().to_string();
    assert!(e.contains("did you mean `Walker2d-v5`"), "{e}");
    let e = make("CartPole-v1").unwrap_err();
    assert!(matches!(e, EnvError::UnknownId { .. }));
}

#[test]
fn unknown_keyword_lists_known_ones_and_the_closest() {
    let e = make_with("hopper", &kw(&[("healty_reward", KwValue::Num(2.0))])).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("no keyword `healty_reward`") && msg.contains("did you mean `healthy_reward`"),
        "{msg}"
    );
    // Ant's keywords are not Hopper's.
    let e = make_with("hopper", &kw(&[("contact_cost_weight", KwValue::Num(1.0))])).unwrap_err();
    assert!(matches!(e, EnvError::UnknownKeyword { .. }), "{e}");
}

#[test]
fn keyword_of_the_wrong_type_is_refused() {
    let cases = [
        ("terminate_when_unhealthy", KwValue::Num(1.0)),
        ("reset_noise_scale", KwValue::Bool(true)),
        ("healthy_z_range", KwValue::Num(0.5)),
        ("healthy_z_range", KwValue::Pair(2.0, 1.0)),
        ("frame_skip", KwValue::Num(2.5)),
        ("frame_skip", KwValue::Num(0.0)),
        ("max_episode_steps", KwValue::Num(-1.0)),
        ("reset_noise_scale", KwValue::Num(f64::NAN)),
    ];
    for (k, v) in cases {
        let e = make_with("hopper", &kw(&[(k, v.clone())])).unwrap_err();
        assert!(
            matches!(e, EnvError::InvalidKeyword { .. }),
            "{k}={v:?}: {e}"
        );
        assert!(e.to_string().contains(k));
    }
    let e = make_with("ant", &kw(&[("main_body", KwValue::Num(99.0))])).unwrap_err();
    assert!(e.to_string().contains("body 99 does not exist"), "{e}");
}

#[test]
fn missing_model_file_says_how_to_provision() {
    let e = make_with(
        "hopper",
        &kw(&[("xml_file", KwValue::Text("/nonexistent/hopper.xml".into()))]),
    )
    .unwrap_err();
    assert!(matches!(e, EnvError::ModelMissing { .. }), "{e}");
    assert!(e.to_string().contains("tools/provision_mujoco.py"), "{e}");
}

#[test]
fn corrupt_model_file_is_a_load_error() {
    let p = tmp(
        "corrupt.xml",
        "<mujoco><worldbody><body><geom type='sphere' size='oops'/></body></worldbody",
    );
    let e = make_with(
        "hopper",
        &kw(&[("xml_file", KwValue::Text(p.display().to_string()))]),
    )
    .unwrap_err();
    assert!(matches!(e, EnvError::ModelLoad { .. }), "{e}");
    assert!(e.to_string().contains("corrupt.xml"), "{e}");
}

#[test]
fn physics_state_of_the_wrong_size_or_not_finite_is_refused() {
    let mut env = make("hopper").unwrap();
    env.reset(Some(0)).unwrap();
    let e = env
        .set_physics_state(&PhysicsState {
            qpos: vec![0.0; 5],
            qvel: vec![0.0; 6],
        })
        .unwrap_err();
    assert!(
        matches!(
            e,
            EnvError::StateDim {
                what: "qpos",
                expected: 6,
                got: 5
            }
        ),
        "{e}"
    );
    let mut qvel = vec![0.0; 6];
    qvel[4] = f64::NAN;
    let e = env
        .set_physics_state(&PhysicsState {
            qpos: vec![0.0, 1.25, 0.0, 0.0, 0.0, 0.0],
            qvel,
        })
        .unwrap_err();
    assert!(
        matches!(
            e,
            EnvError::NonFiniteState {
                what: "qvel",
                index: 4,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn unreadable_or_malformed_state_and_actions_files_are_refused() {
    let missing = PathBuf::from("/nonexistent/state.json");
    let e = trace::load_state(&missing).unwrap_err();
    assert!(e.to_string().contains("cannot read"), "{e}");

    for (name, text) in [
        ("s1.json", "{\"qpos\": [0, 1,"),
        ("s2.json", "{\"qpos\": [0.1]}"),
        ("s3.json", "[1, 2]"),
        ("s4.json", "{\"qpos\": [\"a\"], \"qvel\": []}"),
    ] {
        let e = trace::load_state(&tmp(name, text)).unwrap_err();
        assert!(matches!(e, EnvError::BadFile { .. }), "{name}: {e}");
        assert!(e.to_string().contains("not a physics state"), "{name}: {e}");
    }
    for (name, text) in [
        ("a1.json", "[[0.1, 0.2], [0.3"),
        ("a2.json", "{\"a\": 1}"),
        ("a3.json", "[0.1, 0.2]"),
    ] {
        let e = trace::load_actions(&tmp(name, text)).unwrap_err();
        assert!(
            e.to_string().contains("not a list of actions"),
            "{name}: {e}"
        );
    }
    let env = make("hopper").unwrap();
    let p = tmp("a4.json", "[[0.1, 0.2, 0.3], [0.1, 0.2]]");
    let actions = trace::load_actions(&p).unwrap();
    let e = trace::check_actions(env.as_ref(), &actions, &p).unwrap_err();
    assert!(
        e.to_string()
            .contains("action 1 has 2 numbers, Hopper-v5 takes 3"),
        "{e}"
    );
}

#[test]
fn unknown_sensor_group_suggests_the_closest() {
    let env = make("hopper").unwrap();
    let e = serl_envs::sensor_index(env.sensor_panel(), "qvel/thigh_jiont").unwrap_err();
    assert!(
        e.to_string().contains("did you mean `qvel/thigh_joint`"),
        "{e}"
    );
    let mut out = Vec::new();
    assert!(env.read_sensors(&[9999], &mut out).is_err());
}

#[test]
fn corrupt_normalisation_statistics_are_refused() {
    use serl_envs::wrappers::RunningMeanStd;
    let p = tmp(
        "stats.json",
        "{\"format\": \"something-else\", \"stats\": {\"mean\": [0], \"var\": [1], \"count\": 1}}",
    );
    assert!(
        RunningMeanStd::load(&p, 1)
            .unwrap_err()
            .to_string()
            .contains("format")
    );
    let p = tmp("stats2.json", "not json");
    assert!(RunningMeanStd::load(&p, 1).is_err());
    let good = RunningMeanStd::new(3);
    let p = std::env::temp_dir().join(format!("serl-bench-stats-{}.json", std::process::id()));
    good.save(&p).unwrap();
    let e = RunningMeanStd::load(&p, 11).unwrap_err();
    assert!(
        e.to_string()
            .contains("statistics for 3 values, the observation has 11"),
        "{e}"
    );
}
