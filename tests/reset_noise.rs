//! Reset noise follows Gymnasium's distributions (the generator differs from NumPy's PCG64, so the
//! check is statistical): U(±s) on qpos for all tasks; U(±s) on qvel for Hopper/Walker2d, s·N(0,1)
//! for HalfCheetah/Ant. Reseeding reproduces the same state; `reset(None)` continues the stream.
use serl_envs::{Env, make};

/// qpos and qvel after `n` resets, and the noiseless start state.
type Resets = (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<f64>, Vec<f64>);

fn reset_states(id: &str, n: usize) -> Resets {
    let mut env = make(id).unwrap();
    env.reset(Some(0)).unwrap();
    let (mut qs, mut vs) = (Vec::new(), Vec::new());
    for _ in 0..n {
        env.reset(None).unwrap();
        let s = env.physics_state().unwrap();
        qs.push(s.qpos);
        vs.push(s.qvel);
    }
    let mut z = make(id).unwrap();
    let kw = serl_envs::parse_kwargs(&["reset_noise_scale=0"]).unwrap();
    let mut z0 = serl_envs::make_with(id, &kw).unwrap();
    z.reset(Some(0)).unwrap();
    z0.reset(Some(0)).unwrap();
    let s0 = z0.physics_state().unwrap();
    (qs, vs, s0.qpos, s0.qvel)
}

fn moments(xs: &[Vec<f64>], base: &[f64], j: usize) -> (f64, f64, f64) {
    let d: Vec<f64> = xs.iter().map(|x| x[j] - base[j]).collect();
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let maxabs = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (mean, var, maxabs)
}

#[test]
fn noise_has_gymnasiums_distribution_per_task() {
    for (id, s, qvel_normal) in [
        ("hopper", 5e-3, false),
        ("walker", 5e-3, false),
        ("halfcheetah", 0.1, true),
        ("ant", 0.1, true),
    ] {
        let (qs, vs, q0, v0) = reset_states(id, 3000);
        for j in 0..q0.len() {
            let (mean, var, maxabs) = moments(&qs, &q0, j);
            assert!(maxabs <= s, "{id} qpos[{j}] noise {maxabs} beyond ±{s}");
            assert!(
                mean.abs() < 0.1 * s && (var / (s * s / 3.0) - 1.0).abs() < 0.1,
                "{id} qpos[{j}]: mean {mean} var {var}"
            );
        }
        for j in 0..v0.len() {
            let (mean, var, maxabs) = moments(&vs, &v0, j);
            if qvel_normal {
                assert!(
                    (var / (s * s) - 1.0).abs() < 0.1 && mean.abs() < 0.1 * s,
                    "{id} qvel[{j}]: mean {mean} var {var}"
                );
                assert!(maxabs > s, "{id} qvel[{j}] looks bounded, not normal");
            } else {
                assert!(
                    maxabs <= s && (var / (s * s / 3.0) - 1.0).abs() < 0.1,
                    "{id} qvel[{j}]: var {var}"
                );
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_reset_and_none_continues() {
    let mut a = make("ant").unwrap();
    let mut b = make("ant").unwrap();
    let (oa, _) = a.reset(Some(9)).unwrap();
    let (ob, _) = b.reset(Some(9)).unwrap();
    assert_eq!(oa, ob);
    let (oa2, _) = a.reset(None).unwrap();
    assert_ne!(oa, oa2);
    let (oc, _) = b.reset(Some(10)).unwrap();
    assert_ne!(oa, oc);
}
