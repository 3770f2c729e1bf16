//! An env checker in the spirit of `gymnasium.utils.env_checker.check_env`: API conventions,
//! spaces, seeding determinism, order enforcement and the sensor panel's agreement with the
//! observation. Returns what it checked, or the first failure as an error.
use crate::core::{Action, Env, Obs};
use crate::error::{EnvError, Result};
use crate::spaces::Space;
use rand::SeedableRng;
use rand::rngs::StdRng;

fn fail(msg: String) -> EnvError {
    EnvError::Invalid(format!("env check failed: {msg}"))
}

fn check_obs(space: &Space, obs: &Obs, when: &str) -> Result<()> {
    match (space, obs) {
        (Space::Box(b), Obs::Vector(v)) => {
            if !b.contains(v) {
                return Err(fail(format!(
                    "{when}: observation of {} values is not in {space}",
                    v.len()
                )));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(fail(format!(
                    "{when}: observation[{i}] = {} is not finite",
                    v[i]
                )));
            }
            Ok(())
        }
        (Space::Box(b), Obs::Image(img)) => {
            if b.shape != [img.height, img.width, img.channels] || img.data.len() != b.len() {
                return Err(fail(format!(
                    "{when}: image {}x{}x{} does not match {space}",
                    img.height, img.width, img.channels
                )));
            }
            Ok(())
        }
        _ => Err(fail(format!(
            "{when}: observation kind does not match {space}"
        ))),
    }
}

fn rollout(env: &mut dyn Env, seed: u64, n: usize) -> Result<Vec<(Obs, f64)>> {
    let (obs, _) = env.reset(Some(seed))?;
    let mut rng = StdRng::seed_from_u64(seed);
    let space = env.action_space().clone();
    let mut out = vec![(obs, 0.0)];
    for _ in 0..n {
        let s = env.step(&space.sample_action(&mut rng))?;
        let done = s.done();
        out.push((s.obs, s.reward));
        if done {
            break;
        }
    }
    Ok(out)
}

/// Runs every check on `env` (it is reset several times).
pub fn check_env(env: &mut dyn Env) -> Result<Vec<String>> {
    let mut done = Vec::new();
    let obs_space = env.observation_space().clone();
    let act_space = env.action_space().clone();

    let (obs, _) = env.reset(Some(0))?;
    check_obs(&obs_space, &obs, "reset")?;
    done.push(format!("reset(seed) returns an observation in {obs_space}"));

    let mut rng = StdRng::seed_from_u64(0);
    for _ in 0..20 {
        let a = act_space.sample_action(&mut rng);
        a.validate(&act_space)
            .map_err(|e| fail(format!("a sampled action is invalid: {e}")))?;
        let s = env.step(&a)?;
        check_obs(&obs_space, &s.obs, "step")?;
        if !s.reward.is_finite() {
            return Err(fail(format!("reward {} is not finite", s.reward)));
        }
        if s.done() {
            env.reset(None)?;
        }
    }
    done.push(format!("step(sampled action) returns observations in the space and finite rewards; sampled actions lie in {act_space}"));

    let a = rollout(env, 7, 50)?;
    let b = rollout(env, 7, 50)?;
    if a != b {
        return Err(fail(
            "the same seed gave different observations or rewards".into(),
        ));
    }
    done.push("the same seed gives the same episode (50 steps)".into());
    let c = rollout(env, 8, 0)?;
    if c[0] == a[0] {
        done.push("note: seeds 7 and 8 gave the same first observation (no reset noise?)".into());
    } else {
        done.push("different seeds give different first observations".into());
    }

    env.reset(Some(1))?;
    let bad = match &act_space {
        Space::Box(b) => Action::Continuous(vec![0.0; b.len() + 1]),
        Space::Discrete(d) => Action::Discrete(d.n),
    };
    if env.step(&bad).is_ok() {
        return Err(fail("an action of the wrong size was accepted".into()));
    }
    if let Space::Box(b) = &act_space {
        let mut nan = vec![0.0f32; b.len()];
        nan[0] = f32::NAN;
        if env.step(&Action::Continuous(nan)).is_ok() {
            return Err(fail("a NaN action was accepted".into()));
        }
    }
    done.push("actions of the wrong size and NaN actions are refused".into());

    if !env.sensor_panel().is_empty() {
        let (obs, _) = env.reset(Some(2))?;
        let mut groups: Vec<(usize, usize)> = env
            .sensor_panel()
            .iter()
            .enumerate()
            .filter_map(|(i, g)| g.obs_offset.map(|o| (o, i)))
            .collect();
        groups.sort();
        let idx: Vec<usize> = groups.iter().map(|(_, i)| *i).collect();
        let mut v = Vec::new();
        env.read_sensors(&idx, &mut v)?;
        if Some(v.as_slice()) != obs.as_vector() {
            return Err(fail(
                "reading the panel groups of the default observation does not give the observation"
                    .into(),
            ));
        }
        done.push(format!(
            "the sensor panel ({} groups) reproduces the default observation",
            env.sensor_panel().len()
        ));
    }
    Ok(done)
}
