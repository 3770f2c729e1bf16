//! Vector evolution operators, schedules and the stage machine: sizes and layouts, norm
//! preservation, inverses, determinism, composition order, and typed errors on bad input.
use proptest::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;
use serl_envs::{Action, Env, Obs, make};
use serl_evolutions::vector::{AddSensors, LinearMap, PairMode, RemoveSensors, Rotate, UnitScale};
use serl_evolutions::{
    Context, Dataset, DatasetSize, EvoError, Evolution, Layout, Schedule, StagedEnv,
};

fn hopper() -> Box<dyn Env> {
    make("hopper").unwrap()
}

fn apply(op: &mut dyn Evolution, x: &[f64], env: &dyn Env) -> Vec<f64> {
    let raw = Obs::Vector(x.to_vec());
    let mut rng = StdRng::seed_from_u64(0);
    op.apply(&raw, Context { env, raw: &raw }, &mut rng)
        .unwrap()
        .into_vector()
        .unwrap()
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

proptest! {
    #[test]
    fn rotations_preserve_norms_and_invert(x in prop::collection::vec(-50.0f64..50.0, 11), seed in any::<u64>(), consecutive in any::<bool>()) {
        let env = hopper();
        let layout = Layout::of_env(env.as_ref());
        let mode = if consecutive { PairMode::Consecutive } else { PairMode::Physical };
        let mut rot = Rotate::new(&layout, 30.0, 5.0, 1.0, &mode, &mut StdRng::seed_from_u64(seed)).unwrap();
        prop_assert!((25.0..=35.0).contains(&rot.angle_deg()));
        let y = apply(&mut rot, &x, env.as_ref());
        prop_assert!((norm(&y) - norm(&x)).abs() <= 1e-5 * norm(&x).max(1.0));
        let mut inv = rot.inverse();
        let back = apply(&mut inv, &y, env.as_ref());
        for (a, b) in back.iter().zip(&x) {
            prop_assert!((a - b).abs() <= 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn noiseless_linear_map_inverts(x in prop::collection::vec(-10.0f64..10.0, 11), seed in any::<u64>(), extra in 0usize..4) {
        let env = hopper();
        let layout = Layout::of_env(env.as_ref());
        let mut m = LinearMap::new(&layout, Some(11 + extra), 0.0, 10.0, &mut StdRng::seed_from_u64(seed)).unwrap();
        prop_assert!((m.condition_number() - 10.0).abs() < 1e-6);
        let y = apply(&mut m, &x, env.as_ref());
        prop_assert_eq!(y.len(), 11 + extra);
        let back = m.invert_noiseless(&y);
        for (a, b) in back.iter().zip(&x) {
            prop_assert!((a - b).abs() <= 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn no_operator_makes_nan_from_finite_input(x in prop::collection::vec(-1e6f64..1e6, 11), seed in any::<u64>()) {
        let env = hopper();
        let l = Layout::of_env(env.as_ref());
        let mut rng = StdRng::seed_from_u64(seed);
        let mut ops: Vec<Box<dyn Evolution>> = vec![
            Box::new(RemoveSensors::new(&l, &["qvel/foot_joint".into()]).unwrap()),
            Box::new(AddSensors::new(&l, env.sensor_panel(), &["cvel/foot".into()]).unwrap()),
            Box::new(Rotate::new(&l, 30.0, 5.0, -1.0, &PairMode::Consecutive, &mut rng).unwrap()),
            Box::new(LinearMap::new(&l, None, 0.5, 100.0, &mut rng).unwrap()),
            Box::new(UnitScale::new(&l, &[("*".into(), 3.281)]).unwrap()),
        ];
        let mut env = hopper();
        env.reset(Some(seed)).unwrap();
        for op in ops.iter_mut() {
            let y = apply(op.as_mut(), &x, env.as_ref());
            prop_assert_eq!(y.len(), op.output().dim());
            prop_assert!(y.iter().all(|v| v.is_finite()), "{} gave a non-finite value", op.kind());
        }
    }
}

#[test]
fn remove_sensors_drops_exactly_the_named_groups() {
    let env = hopper();
    let l = Layout::of_env(env.as_ref());
    let mut op = RemoveSensors::new(&l, &["qpos/thigh_joint".into(), "qvel/rootz".into()]).unwrap();
    let x: Vec<f64> = (0..11).map(|i| i as f64).collect();
    // qpos/thigh_joint is value 2, qvel/rootz value 6.
    assert_eq!(
        apply(&mut op, &x, env.as_ref()),
        vec![0.0, 1.0, 3.0, 4.0, 5.0, 7.0, 8.0, 9.0, 10.0]
    );
    assert_eq!(op.output().dim(), 9);
    assert!(op.output().find("qvel/rootz").is_none() && op.output().find("qvel/rootx").is_some());
}

#[test]
fn added_sensors_read_the_true_state() {
    let mut env = hopper();
    env.reset(Some(3)).unwrap();
    for _ in 0..5 {
        env.step(&Action::Continuous(vec![0.2, -0.3, 0.1])).unwrap();
    }
    let l = Layout::of_env(env.as_ref());
    let mut op = AddSensors::new(
        &l,
        env.sensor_panel(),
        &["qpos/rootx".into(), "cvel/foot".into()],
    )
    .unwrap();
    let y = apply(&mut op, &[0.0; 11], env.as_ref());
    assert_eq!(y.len(), 11 + 1 + 6);
    assert_eq!(
        y[11],
        env.physics_state().unwrap().qpos[0],
        "qpos/rootx is the true x position"
    );
    assert!(y[12..].iter().any(|v| *v != 0.0), "cvel/foot moves");
    // Adding a sensor that is already observed is refused.
    let e = AddSensors::new(&l, env.sensor_panel(), &["qvel/rootx".into()])
        .err()
        .unwrap();
    assert!(e.to_string().contains("already observed"), "{e}");
}

#[test]
fn physical_planes_are_the_ones_the_public_code_rotates() {
    for (id, want) in [
        ("hopper", vec![[5, 6]]),
        ("halfcheetah", vec![[8, 9]]),
        ("walker", vec![[8, 9]]),
    ] {
        let env = make(id).unwrap();
        let l = Layout::of_env(env.as_ref());
        let rot = Rotate::with_angle(&l, 30.0, &PairMode::Physical).unwrap();
        assert_eq!(rot.pairs(), want.as_slice(), "{id}");
    }
    let env = make("ant").unwrap();
    let l = Layout::of_env(env.as_ref());
    let rot = Rotate::with_angle(&l, 30.0, &PairMode::Physical).unwrap();
    assert!(
        rot.pairs().starts_with(&[[13, 14], [16, 17]]),
        "{:?}",
        rot.pairs()
    );
}

#[test]
fn the_same_seed_builds_the_same_schedule_and_different_seeds_differ() {
    let env = hopper();
    let s = Schedule::named("paper", env.as_ref()).unwrap();
    let d = |seed| {
        s.build(env.as_ref(), seed)
            .unwrap()
            .ops
            .iter()
            .map(|o| o.describe())
            .collect::<Vec<_>>()
    };
    assert_eq!(d(7), d(7));
    assert_ne!(d(7), d(8));
}

#[test]
fn stages_compose_as_in_the_paper() {
    // S_2 = f_1(f_0(S_0)): the stage machine's stage-2 observation equals applying the two
    // operators by hand to the raw observation.
    let env = hopper();
    let sched = Schedule::named("paper", env.as_ref()).unwrap();
    let mut manual = sched.build(env.as_ref(), 5).unwrap();
    let mut staged = StagedEnv::new(hopper(), sched.build(env.as_ref(), 5).unwrap(), 2, 5).unwrap();
    let mut raw_env = hopper();
    let (raw, _) = raw_env.reset(Some(11)).unwrap();
    let (s2, _) = staged.reset(Some(11)).unwrap();
    let mut rng = StdRng::seed_from_u64(0);
    let ctx = Context {
        env: raw_env.as_ref(),
        raw: &raw,
    };
    let s1 = manual.ops[0].apply(&raw, ctx, &mut rng).unwrap();
    let want = manual.ops[1].apply(&s1, ctx, &mut rng).unwrap();
    assert_eq!(s2, want);
    assert_eq!(staged.observation_space().flat_dim(), 9);
    assert_eq!(staged.stage_obs(0), Some(&raw));
}

#[test]
fn overlap_period_gives_paired_observations() {
    let env = hopper();
    let chain = Schedule::named("paper", env.as_ref())
        .unwrap()
        .build(env.as_ref(), 0)
        .unwrap();
    let mut staged = StagedEnv::new(env, chain, 2, 0).unwrap();
    assert!(staged.paired().is_none());
    staged.set_overlap(true).unwrap();
    staged.reset(Some(0)).unwrap();
    let s = staged.step(&Action::Continuous(vec![0.1; 3])).unwrap();
    let (a, b) = staged.paired().unwrap();
    assert_eq!(a, &s.obs);
    assert_eq!(
        (a.as_vector().unwrap().len(), b.as_vector().unwrap().len()),
        (9, 18)
    );
    // S_3 = S_2 plus the new sensors, read from the true state.
    assert_eq!(&b.as_vector().unwrap()[..9], a.as_vector().unwrap());
    staged.set_stage(5).unwrap();
    assert!(staged.set_overlap(true).is_err(), "no stage after the last");
}

#[test]
fn official_schedule_scales_and_rotates_the_raw_observation() {
    let env = hopper();
    let chain = Schedule::named("official", env.as_ref())
        .unwrap()
        .build(env.as_ref(), 0)
        .unwrap();
    let mut staged = StagedEnv::new(hopper(), chain, 4, 0).unwrap();
    let (s4, _) = staged.reset(Some(2)).unwrap();
    let raw = staged.stage_obs(0).unwrap().as_vector().unwrap().to_vec();
    let s4 = s4.into_vector().unwrap();
    let (c, t) = (12.281, 60f64.to_radians());
    assert!((s4[0] - c * raw[0]).abs() < 1e-12);
    assert!((s4[5] - c * (t.cos() * raw[5] - t.sin() * raw[6])).abs() < 1e-9);
    assert!((s4[6] - c * (t.sin() * raw[5] + t.cos() * raw[6])).abs() < 1e-9);
}

#[test]
fn long_and_user_defined_schedules_run() {
    let env = make("halfcheetah").unwrap();
    let chain = Schedule::named("paper-15", env.as_ref())
        .unwrap()
        .build(env.as_ref(), 1)
        .unwrap();
    assert_eq!(chain.len(), 15);
    let mut staged = StagedEnv::new(env, chain, 15, 1).unwrap();
    staged.reset(Some(0)).unwrap();
    let s = staged.step(&Action::Continuous(vec![0.1; 6])).unwrap();
    assert!(s.obs.as_vector().unwrap().iter().all(|v| v.is_finite()));

    let text = r#"
        name = "mine"
        [[stage]]
        op = "unit-scale"
        scales = [["qvel/*", 3.281]]
        [[stage]]
        op = "rotate"
        angle_deg = 45.0
        jitter_deg = 0.0
        pairs = { explicit = [[0, 1]] }
        [[stage]]
        op = "linear-map"
        out_dim = 8
        noise_std = 0.0
    "#;
    let sched = Schedule::from_toml(text).unwrap();
    assert_eq!(
        Schedule::from_toml(&sched.to_toml()).unwrap(),
        sched,
        "TOML round trip"
    );
    let env = hopper();
    let chain = sched.build(env.as_ref(), 0).unwrap();
    assert_eq!(
        chain.layouts.iter().map(|l| l.dim()).collect::<Vec<_>>(),
        vec![11, 11, 11, 8]
    );
    assert!(chain.ops[1].describe().contains("+45.00°"));
}

#[test]
fn bad_input_is_a_typed_error() {
    let env = hopper();
    let l = Layout::of_env(env.as_ref());
    // Wrong input size.
    let mut op = UnitScale::new(&l, &[("*".into(), 2.0)]).unwrap();
    let raw = Obs::Vector(vec![0.0; 5]);
    let e = op
        .apply(
            &raw,
            Context {
                env: env.as_ref(),
                raw: &raw,
            },
            &mut StdRng::seed_from_u64(0),
        )
        .unwrap_err();
    assert!(
        matches!(
            e,
            EvoError::InputDim {
                expected: 11,
                got: 5,
                ..
            }
        ),
        "{e}"
    );
    // Unknown sensor names, with a suggestion.
    let e = RemoveSensors::new(&l, &["qvel/thigh_jiont".into()])
        .err()
        .unwrap();
    assert!(
        e.to_string().contains("did you mean `qvel/thigh_joint`"),
        "{e}"
    );
    let e = AddSensors::new(&l, env.sensor_panel(), &["cvel/fot".into()])
        .err()
        .unwrap();
    assert!(e.to_string().contains("did you mean `cvel/foot`"), "{e}");
    // Bad parameters.
    assert!(
        Rotate::new(
            &l,
            f64::NAN,
            5.0,
            1.0,
            &PairMode::Physical,
            &mut StdRng::seed_from_u64(0)
        )
        .is_err()
    );
    assert!(Rotate::with_angle(&l, 30.0, &PairMode::Explicit(vec![[0, 0]])).is_err());
    assert!(LinearMap::new(&l, Some(0), 0.0, 10.0, &mut StdRng::seed_from_u64(0)).is_err());
    assert!(LinearMap::new(&l, None, -1.0, 10.0, &mut StdRng::seed_from_u64(0)).is_err());
    assert!(UnitScale::new(&l, &[("qvel/*".into(), 0.0)]).is_err());
    assert!(
        RemoveSensors::new(
            &l,
            &l.segments()
                .iter()
                .map(|s| s.name.clone())
                .collect::<Vec<_>>()
        )
        .is_err()
    );
    // Malformed schedules.
    for text in [
        "name = \"x\"",
        "name = \"x\"\n[[stage]]\nop = \"spin\"",
        "name = \"x\"\n[[stage]]\nop = \"rotate\"\nangel_deg = 3",
        "[[stage",
    ] {
        assert!(
            matches!(
                Schedule::from_toml(text),
                Err(EvoError::ScheduleFile { .. })
            ),
            "{text:?}"
        );
    }
    let e = Schedule::named("papr", env.as_ref()).err().unwrap();
    assert!(e.to_string().contains("did you mean `paper`"), "{e}");
    let e = Schedule::from_file(std::path::Path::new("/nonexistent/s.toml"))
        .err()
        .unwrap();
    assert!(e.to_string().contains("cannot read"), "{e}");
    // A schedule that names a sensor the task does not have fails when built, saying which stage.
    let s = Schedule::from_toml(
        "name = \"x\"\n[[stage]]\nop = \"remove-sensors\"\nsensors = [\"qpos/nose\"]",
    )
    .unwrap();
    assert!(s.build(env.as_ref(), 0).is_err());
    // A stage outside the schedule.
    let chain = Schedule::named("paper", env.as_ref())
        .unwrap()
        .build(env.as_ref(), 0)
        .unwrap();
    assert!(matches!(
        StagedEnv::new(hopper(), chain, 6, 0).err().unwrap(),
        EvoError::NoSuchStage { stage: 6, last: 5 }
    ));
}

#[test]
fn datasets_hold_ten_trajectories_and_round_trip_through_npz() {
    let env = hopper();
    let chain = Schedule::named("paper", env.as_ref())
        .unwrap()
        .build(env.as_ref(), 3)
        .unwrap();
    let mut staged = StagedEnv::new(env, chain, 1, 3).unwrap();
    let space = staged.action_space().clone();
    let mut rng = StdRng::seed_from_u64(9);
    let d = Dataset::collect(&mut staged, 10, 100, &mut |_| space.sample_action(&mut rng)).unwrap();
    assert_eq!(d.episode_returns.len(), 10);
    assert_eq!(d.episode_lengths.iter().sum::<u64>() as usize, d.len());
    assert_eq!(
        d.terminated.iter().filter(|t| **t).count() + d.truncated.iter().filter(|t| **t).count(),
        10
    );
    assert_eq!((d.meta.layout.dim(), d.meta.next_layout.dim()), (9, 9));
    let p = std::env::temp_dir().join(format!("serl-bench-d1-{}.npz", std::process::id()));
    d.save(&p).unwrap();
    assert_eq!(Dataset::load(&p).unwrap(), d, "bit-exact round trip");
    // Same seeds, same data.
    let env = hopper();
    let chain = Schedule::named("paper", env.as_ref())
        .unwrap()
        .build(env.as_ref(), 3)
        .unwrap();
    let mut staged = StagedEnv::new(env, chain, 1, 3).unwrap();
    let mut rng = StdRng::seed_from_u64(9);
    assert_eq!(
        Dataset::collect(&mut staged, 10, 100, &mut |_| space.sample_action(&mut rng)).unwrap(),
        d
    );
    // Episode lengths that do not add up to the rows are refused.
    let mut bad = d.clone();
    bad.episode_lengths[0] += 1;
    bad.save(&p).unwrap();
    assert!(matches!(Dataset::load(&p), Err(EvoError::Dataset { .. })));
    // A file that is not a dataset is refused.
    std::fs::write(&p, b"not a zip").unwrap();
    assert!(matches!(Dataset::load(&p), Err(EvoError::Dataset { .. })));
}

#[test]
fn datasets_sized_in_steps_take_whole_episodes_until_the_budget_or_the_cap() {
    let staged = || {
        let env = hopper();
        let chain = Schedule::named("paper", env.as_ref())
            .unwrap()
            .build(env.as_ref(), 3)
            .unwrap();
        StagedEnv::new(env, chain, 1, 3).unwrap()
    };
    let space = staged().action_space().clone();
    let collect = |size: DatasetSize| {
        let mut rng = StdRng::seed_from_u64(9);
        Dataset::collect_sized(&mut staged(), size, 100, &mut |_| {
            space.sample_action(&mut rng)
        })
    };
    // Random actions fall within tens of steps: two episodes are far short of 400 steps.
    let size = |episodes, min_steps, max_episodes| DatasetSize {
        episodes,
        min_steps,
        max_episodes,
    };
    let two = collect(DatasetSize::episodes(2)).unwrap();
    assert!(two.len() < 400, "{} steps", two.len());
    let d = collect(size(2, 400, 100)).unwrap();
    let n = d.episode_lengths.len();
    assert!(d.len() >= 400 && n > 2, "{} steps in {n} episodes", d.len());
    let before_last: u64 = d.episode_lengths[..n - 1].iter().sum();
    assert!(
        (before_last as usize) < 400,
        "stops after the episode that reaches 400"
    );
    assert_eq!(d.episode_lengths.iter().sum::<u64>() as usize, d.len());
    assert_eq!(
        d.episode_lengths[..2],
        two.episode_lengths[..],
        "same first episodes"
    );
    // The cap wins over the step budget; a budget already met adds nothing.
    assert_eq!(
        collect(size(2, 100_000, 5)).unwrap().episode_lengths.len(),
        5
    );
    assert_eq!(collect(size(2, 1, 100)).unwrap(), two);
    assert!(matches!(
        collect(size(3, 0, 2)),
        Err(EvoError::Invalid { .. })
    ));
}
