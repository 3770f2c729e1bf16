//! Gymnasium parity (EnvPool-style alignment test): replays the reference traces made by
//! `tools/make_parity_traces.py` with gymnasium 1.4.0 + mujoco 3.17.0 through the code path of
//! `serl-bench env trace`, and requires obs and reward within 1e-6 relative error and equal
//! `terminated`/`truncated` at every step, for all four tasks.
use serde_json::Value;
use serl_envs::{KwValue, Kwargs, make_with, trace};
use std::path::PathBuf;

fn fixtures() -> Vec<(String, Value)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/parity");
    let mut out: Vec<(String, Value)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .map(|p| {
            let v: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            (p.file_stem().unwrap().to_string_lossy().into_owned(), v)
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn kwargs(v: &Value) -> Kwargs {
    let mut kw = Kwargs::new();
    for (k, v) in v.as_object().unwrap() {
        let val = match v {
            Value::Bool(b) => KwValue::Bool(*b),
            Value::Number(n) => KwValue::Num(n.as_f64().unwrap()),
            Value::Array(a) => KwValue::Pair(a[0].as_f64().unwrap(), a[1].as_f64().unwrap()),
            Value::String(s) => KwValue::Text(s.clone()),
            _ => panic!("unsupported kwarg {k}"),
        };
        kw.insert(k.clone(), val);
    }
    kw
}

/// Relative error with a floor of 1e-12 on the scale, so that exact zeros compare sanely.
fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / b.abs().max(1e-12)
    }
}

#[test]
fn every_task_matches_gymnasium_step_by_step() {
    let all = fixtures();
    let mut envs_seen = std::collections::BTreeSet::new();
    let mut terminating = std::collections::BTreeSet::new();
    for (name, fx) in &all {
        let id = fx["env"].as_str().unwrap();
        envs_seen.insert(id.to_string());
        let mut env = make_with(id, &kwargs(&fx["kwargs"])).unwrap();
        let state = serde_json::from_value(fx["state"].clone()).unwrap();
        let actions: Vec<Vec<f64>> = fx["actions"]
            .as_array()
            .unwrap()
            .iter()
            .map(floats)
            .collect();
        let (obs0, steps) =
            trace::run(env.as_mut(), &state, &actions, fx["seed"].as_u64().unwrap()).unwrap();
        let expected = fx["steps"].as_array().unwrap();
        assert_eq!(steps.len(), expected.len(), "{name}: number of steps");
        let mut worst: f64 = 0.0;
        for (a, b) in obs0.iter().zip(floats(&fx["obs0"])) {
            worst = worst.max(rel(*a, b));
        }
        for (t, (got, want)) in steps.iter().zip(expected).enumerate() {
            let want_obs = floats(&want["obs"]);
            assert_eq!(got.obs.len(), want_obs.len(), "{name} step {t}: obs size");
            for (i, (a, b)) in got.obs.iter().zip(&want_obs).enumerate() {
                let e = rel(*a, *b);
                assert!(
                    e <= 1e-6,
                    "{name} step {t} obs[{i}]: {a} vs gymnasium {b} (rel err {e:e})"
                );
                worst = worst.max(e);
            }
            let r = want["reward"].as_f64().unwrap();
            let e = rel(got.reward, r);
            assert!(
                e <= 1e-6,
                "{name} step {t} reward: {} vs gymnasium {r} (rel err {e:e})",
                got.reward
            );
            worst = worst.max(e);
            assert_eq!(
                got.terminated,
                want["terminated"].as_bool().unwrap(),
                "{name} step {t}: terminated"
            );
            assert_eq!(
                got.truncated,
                want["truncated"].as_bool().unwrap(),
                "{name} step {t}: truncated"
            );
            if got.terminated {
                terminating.insert(id.to_string());
            }
        }
        println!(
            "{name}: {} steps, worst relative error {worst:e}",
            steps.len()
        );
    }
    for id in ["Hopper-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5"] {
        assert!(envs_seen.contains(id), "no parity fixture for {id}");
    }
    for id in ["Hopper-v5", "Walker2d-v5", "Ant-v5"] {
        assert!(
            terminating.contains(id),
            "no terminating parity trace for {id}"
        );
    }
}
