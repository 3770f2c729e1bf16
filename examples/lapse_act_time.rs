//! Time per action of a saved Lapse policy (`policy-stage-K` of a run folder): the figure the
//! protocol reports as `act_ms_per_1000`, here over 20,000 actions on fixed observations, without
//! the environment. Used for docs/performance.md's inference row.
//!
//! ```text
//! cargo run --release --example lapse_act_time -- RUN/seed-1/policy-stage-5
//! ```
use serl_bench::algos::lapse::LapsePolicy;

fn main() -> anyhow::Result<()> {
    let Some(dir) = std::env::args().nth(1) else {
        anyhow::bail!("usage: lapse_act_time POLICY_DIR");
    };
    let policy = LapsePolicy::load(std::path::Path::new(&dir))?;
    let dim = policy.obs_dim();
    let obs: Vec<Vec<f64>> = (0..100)
        .map(|r| {
            (0..dim)
                .map(|j| 0.3 * ((r * dim + j) as f64).sin())
                .collect()
        })
        .collect();
    let mut sink = 0f32;
    for o in &obs {
        sink += policy.act(o)?[0];
    }
    let t = std::time::Instant::now();
    for _ in 0..200 {
        for o in &obs {
            sink += policy.act(o)?[0];
        }
    }
    let us = t.elapsed().as_secs_f64() * 1e6 / 20_000.0;
    println!(
        "{dir}: {} stages, {} live members, {us:.2} µs per action ({:.2} ms per 1000) [{sink:.1}]",
        policy.stages.len(),
        policy.active_members(),
        us
    );
    // Where the time goes: each member and reconstructor alone, on its own input size.
    let time = |f: &dyn Fn(&[f64]) -> f32, d: usize| {
        let o: Vec<f64> = (0..d).map(|j| 0.3 * (j as f64).sin()).collect();
        let t = std::time::Instant::now();
        let mut s = 0f32;
        for _ in 0..20_000 {
            s += f(&o);
        }
        (t.elapsed().as_secs_f64() * 1e6 / 20_000.0, s)
    };
    let (us, _) = time(&|o| policy.pi0.mean(o)[0], policy.pi0.obs_rms.mean.len());
    println!("  π_0's mean: {us:.2} µs");
    for (k, st) in policy.stages.iter().enumerate() {
        if let Some(off) = &st.offline {
            let (us, _) = time(&|o| off.act(o)[0], st.obs_dim);
            println!("  π^off_{}: {us:.2} µs", k + 1);
        }
        if let Some(g) = &st.recon {
            let (us, _) = time(&|o| g.reconstruct(o).unwrap()[0] as f32, st.obs_dim);
            println!("  g_{k}: {us:.2} µs");
        }
    }
    Ok(())
}
