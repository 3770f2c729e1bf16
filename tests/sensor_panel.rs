//! Sensor panels: named groups that reproduce the default observation and carry real information.
use serl_envs::{Action, Env, make, sensor_index};

fn obs_groups(env: &dyn Env) -> Vec<usize> {
    let mut g: Vec<(usize, usize)> = env
        .sensor_panel()
        .iter()
        .enumerate()
        .filter_map(|(i, g)| g.obs_offset.map(|o| (o, i)))
        .collect();
    g.sort();
    g.into_iter().map(|(_, i)| i).collect()
}

#[test]
fn panel_groups_of_the_default_observation_reproduce_it_every_step() {
    for id in ["hopper", "halfcheetah", "walker", "ant"] {
        let mut env = make(id).unwrap();
        let groups = obs_groups(env.as_ref());
        let dims: usize = groups.iter().map(|&i| env.sensor_panel()[i].dim).sum();
        assert_eq!(dims, env.observation_space().flat_dim(), "{id}");
        env.reset(Some(0)).unwrap();
        let n = env.action_space().flat_dim();
        for t in 0..30 {
            let s = env
                .step(&Action::Continuous(vec![
                    if t % 2 == 0 { 0.5 } else { -0.5 };
                    n
                ]))
                .unwrap();
            let mut v = Vec::new();
            env.read_sensors(&groups, &mut v).unwrap();
            assert_eq!(Some(v.as_slice()), s.obs.as_vector(), "{id} step {t}");
            if s.done() {
                break;
            }
        }
    }
}

#[test]
fn hopper_panel_names_follow_gymnasiums_observation_order() {
    let env = make("hopper").unwrap();
    let names: Vec<&str> = obs_groups(env.as_ref())
        .iter()
        .map(|&i| env.sensor_panel()[i].name.as_str())
        .collect();
    assert_eq!(
        names,
        [
            "qpos/rootz",
            "qpos/rooty",
            "qpos/thigh_joint",
            "qpos/leg_joint",
            "qpos/foot_joint",
            "qvel/rootx",
            "qvel/rootz",
            "qvel/rooty",
            "qvel/thigh_joint",
            "qvel/leg_joint",
            "qvel/foot_joint"
        ]
    );
    // The excluded x position is on the panel but not in the observation.
    let x = sensor_index(env.sensor_panel(), "qpos/rootx").unwrap();
    assert_eq!(env.sensor_panel()[x].obs_offset, None);
}

#[test]
fn extra_sensors_carry_the_true_simulator_state() {
    let mut env = make("hopper").unwrap();
    env.reset(Some(0)).unwrap();
    let panel = env.sensor_panel().to_vec();
    let idx = |n: &str| sensor_index(&panel, n).unwrap();
    for _ in 0..20 {
        env.step(&Action::Continuous(vec![0.3, 0.1, -0.2])).unwrap();
    }
    let state = env.physics_state().unwrap();
    let mut x = Vec::new();
    env.read_sensors(&[idx("qpos/rootx")], &mut x).unwrap();
    assert_eq!(x, vec![state.qpos[0]]);
    // The torso's xpos: x follows rootx, z follows rootz (the torso body sits at the root joints).
    // xpos comes from the last substep's kinematics inside mj_step, so it lags qpos by one
    // substep (0.002 s): equal up to that motion, not to the last bit.
    let mut p = Vec::new();
    env.read_sensors(&[idx("xpos/torso")], &mut p).unwrap();
    assert!(
        (p[0] - state.qpos[0]).abs() < 1e-3 && (p[2] - state.qpos[1]).abs() < 1e-3,
        "{p:?} vs {:?}",
        state.qpos
    );
    assert!(
        p[0] != 0.0 && p[1] == 0.0,
        "a planar hopper moves in x only: {p:?}"
    );
    // The foot touches the floor at some point while the hopper stands, and contacts are 0/1 flags.
    env.reset(Some(0)).unwrap();
    let foot = idx("contact/foot_geom");
    let mut touched = false;
    for _ in 0..40 {
        let s = env.step(&Action::Continuous(vec![0.0; 3])).unwrap();
        let mut c = Vec::new();
        env.read_sensors(&[foot], &mut c).unwrap();
        assert!(c[0] == 0.0 || c[0] == 1.0);
        touched |= c[0] == 1.0;
        if s.done() {
            break;
        }
    }
    assert!(touched, "the foot never touched the floor");
}

#[test]
fn ant_contact_forces_in_the_panel_are_clipped_like_the_observation() {
    let mut env = make("ant").unwrap();
    env.reset(Some(0)).unwrap();
    for _ in 0..10 {
        env.step(&Action::Continuous(vec![1.0; 8])).unwrap();
    }
    let i = sensor_index(env.sensor_panel(), "cfrc_ext/torso").unwrap();
    assert_eq!(env.sensor_panel()[i].obs_offset, Some(27));
    let mut f = Vec::new();
    env.read_sensors(&[i], &mut f).unwrap();
    assert!(f.iter().all(|v| (-1.0..=1.0).contains(v)));
}

#[test]
fn relative_positions_are_xpos_minus_the_torso_and_stay_bounded() {
    // HalfCheetah runs forward under a fixed gait: the shin's world x grows, its position
    // measured from the torso does not.
    let mut env = make("halfcheetah").unwrap();
    env.reset(Some(1)).unwrap();
    let panel = env.sensor_panel().to_vec();
    let idx = |n: &str| sensor_index(&panel, n).unwrap();
    assert!(
        sensor_index(&panel, "xrel/torso").is_err(),
        "the root has no xrel"
    );
    let (mut first_x, mut last_x, mut max_rel) = (None, 0.0, 0f64);
    for t in 0..400 {
        let phase = t as f32 * 0.3;
        let a: Vec<f32> = (0..6).map(|j| (phase + j as f32).sin()).collect();
        env.step(&Action::Continuous(a)).unwrap();
        let (mut rel, mut shin, mut torso) = (Vec::new(), Vec::new(), Vec::new());
        env.read_sensors(&[idx("xrel/fshin")], &mut rel).unwrap();
        env.read_sensors(&[idx("xpos/fshin")], &mut shin).unwrap();
        env.read_sensors(&[idx("xpos/torso")], &mut torso).unwrap();
        for i in 0..3 {
            assert_eq!(rel[i], shin[i] - torso[i], "xrel = xpos − xpos(torso)");
        }
        max_rel = max_rel.max(rel.iter().fold(0f64, |m, v| m.max(v.abs())));
        first_x.get_or_insert(shin[0]);
        last_x = shin[0];
    }
    let travelled = (last_x - first_x.unwrap()).abs();
    assert!(
        travelled > 0.5,
        "the gait should carry the cheetah: {travelled} m"
    );
    assert!(
        max_rel < 1.5,
        "a limb stays within a body length of the torso: {max_rel}"
    );
}
