//! Evidence run for the backbones issue: collect 10 trajectories with a trained PPO policy (action
//! means), train TD3+BC on them, and compare returns over 10 evaluation episodes.
//!
//!     cargo run --release --example td3_bc_from_ppo -- POLICY_DIR [ENV] [ITERATIONS] [SEED] [ALPHA]
//!
//! Prints one JSON line: ppo_return (of the collected episodes), td3bc_return, ratio.
use serl_algos::backbones::ppo::PpoPolicy;
use serl_algos::backbones::td3_bc::{Td3BcConfig, Transitions, evaluate, train};
use serl_envs::{Action, Env, make};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = PathBuf::from(args.first().ok_or_else(|| {
        anyhow::anyhow!("usage: td3_bc_from_ppo POLICY_DIR [ENV] [ITERATIONS] [SEED]")
    })?);
    let env_id = args.get(1).map(String::as_str).unwrap_or("Hopper-v5");
    let iterations: usize = args
        .get(2)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(10_000);
    let seed: u64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(0);
    let alpha: f32 = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(2.5);
    let mut env = make(env_id)?;
    let (od, ad) = (
        env.observation_space().flat_dim(),
        env.action_space().flat_dim(),
    );
    let dir = if dir.join("policy").is_dir() {
        dir.join("policy")
    } else {
        dir
    };
    let ppo = PpoPolicy::load(&dir, od, ad)?;
    let mut data = Transitions {
        obs_dim: od,
        act_dim: ad,
        ..Default::default()
    };
    let mut rng = rand::SeedableRng::seed_from_u64(seed);
    let mut ppo_returns = Vec::new();
    for ep in 0..10u64 {
        let (mut o, _) = env.reset(Some(500 + ep))?;
        let mut total = 0.0;
        loop {
            let v = o.as_vector().expect("vector obs").to_vec();
            // Executed and stored as `ClipAction` would pass it.
            let a: Vec<f32> = ppo
                .act(&v, true, &mut rng)
                .into_iter()
                .map(|x| x.clamp(-1.0, 1.0))
                .collect();
            let s = env.step(&Action::Continuous(a.clone()))?;
            total += s.reward;
            data.obs.extend(v.iter().map(|x| *x as f32));
            data.actions.extend(a.iter().copied());
            data.rewards.push(s.reward as f32);
            data.next_obs.extend(
                s.obs
                    .as_vector()
                    .expect("vector obs")
                    .iter()
                    .map(|x| *x as f32),
            );
            data.terminals.push(if s.terminated { 1.0 } else { 0.0 });
            if s.done() {
                break;
            }
            o = s.obs;
        }
        ppo_returns.push(total);
    }
    let ppo_return = ppo_returns.iter().sum::<f64>() / 10.0;
    let t0 = std::time::Instant::now();
    let cfg = Td3BcConfig {
        iterations,
        seed,
        alpha,
        ..Td3BcConfig::default()
    };
    let (policy, _) = train(&data, 1.0, &cfg, 0, &mut |_| {})?;
    let train_s = t0.elapsed().as_secs_f64();
    let returns = evaluate(&policy, env.as_mut(), 10, 1000)?;
    let td3bc_return = returns.iter().sum::<f64>() / 10.0;
    println!(
        "{}",
        serde_json::json!({"env": env_id, "transitions": data.len(), "iterations": iterations, "seed": seed, "alpha": alpha,
            "ppo_return": ppo_return, "td3bc_return": td3bc_return, "ratio": td3bc_return / ppo_return,
            "td3bc_returns": returns, "train_s": train_s})
    );
    Ok(())
}
