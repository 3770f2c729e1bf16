//! Gymnasium parity (EnvPool-style alignment test): replays the reference traces made by
//! `tools/make_parity_traces.py` with gymnasium 1.4.0 + mujoco 3.17.0 through the code path of
//! `serl-bench env trace`, and requires the reset observation, every step's observation and reward
//! to be bit-for-bit Gymnasium's (f64 `==` on the traces' values, which Python wrote as round-trip
//! decimals and serde_json's `float_roundtrip` reads back exactly) and equal
//! `terminated`/`truncated` at every step, for all four tasks. Every differing value is reported
//! with both numbers and their distance in ulps.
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

/// Distance in units in the last place between two finite f64 of the same sign (0 = bit-equal).
fn ulps(a: f64, b: f64) -> u64 {
    if a == b {
        return 0;
    }
    let key = |x: f64| {
        let i = x.to_bits() as i64;
        if i < 0 { i64::MIN - i } else { i }
    };
    key(a).abs_diff(key(b))
}

/// Records a mismatch unless `got` equals `want` exactly (f64 `==`: bit-equal, up to the sign of
/// a zero).
fn same(got: f64, want: f64, what: &str, bad: &mut Vec<String>) {
    if got != want {
        bad.push(format!(
            "{what}: {got:e} vs gymnasium {want:e} (difference {:e}, {} ulps)",
            got - want,
            ulps(got, want)
        ));
    }
}

#[test]
fn every_task_matches_gymnasium_step_by_step() {
    let all = fixtures();
    let mut envs_seen = std::collections::BTreeSet::new();
    let mut terminating = std::collections::BTreeSet::new();
    let mut bad = Vec::new();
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
        let before = bad.len();
        let want_obs0 = floats(&fx["obs0"]);
        assert_eq!(obs0.len(), want_obs0.len(), "{name}: reset obs size");
        for (i, (a, b)) in obs0.iter().zip(&want_obs0).enumerate() {
            same(*a, *b, &format!("{name} reset obs[{i}]"), &mut bad);
        }
        for (t, (got, want)) in steps.iter().zip(expected).enumerate() {
            let want_obs = floats(&want["obs"]);
            assert_eq!(got.obs.len(), want_obs.len(), "{name} step {t}: obs size");
            for (i, (a, b)) in got.obs.iter().zip(&want_obs).enumerate() {
                same(*a, *b, &format!("{name} step {t} obs[{i}]"), &mut bad);
            }
            same(
                got.reward,
                want["reward"].as_f64().unwrap(),
                &format!("{name} step {t} reward"),
                &mut bad,
            );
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
            "{name}: {} steps, {} values differ",
            steps.len(),
            bad.len() - before
        );
    }
    assert!(
        bad.is_empty(),
        "{} values are not bit-exact (the first 100):\n{}",
        bad.len(),
        bad[..bad.len().min(100)].join("\n")
    );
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
