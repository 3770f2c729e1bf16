//! TD3+BC's time per 1,000 iterations over a stage on a saved D_n (docs/performance.md: the rate
//! must stay flat over a stage). It prints one line per 1,000 iterations with the critic loss.
//!
//! ```text
//! cargo run --release --example td3_bc_rate -- RUN/seed-1/data-0.npz [--iterations 10000] [--smoothing]
//! ```
use serl_bench::algos::backbones::td3_bc::{self, Td3BcConfig};
use serl_bench::algos::lapse::offline::transitions;
use serl_bench::evolutions::Dataset;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args
        .iter()
        .find(|a| !a.starts_with("--") && a.ends_with(".npz"))
    else {
        anyhow::bail!("usage: td3_bc_rate DATA.npz [--iterations N] [--smoothing]");
    };
    let iterations = match args.iter().position(|a| a == "--iterations") {
        Some(i) => args
            .get(i + 1)
            .ok_or_else(|| anyhow::anyhow!("--iterations N"))?
            .parse()?,
        None => 10_000,
    };
    let data = transitions(&Dataset::load(std::path::Path::new(path))?, true)?;
    // `--smoothing`: Lapse's variant (Eq. 41 term with weight 0.1).
    let smoothing_weight = if args.iter().any(|a| a == "--smoothing") {
        0.1
    } else {
        0.0
    };
    let cfg = Td3BcConfig {
        iterations,
        smoothing_weight,
        ..Td3BcConfig::default()
    };
    let mut last = std::time::Instant::now();
    td3_bc::train(&data, 1.0, &cfg, 1000, &mut |r| {
        let ms = last.elapsed().as_secs_f64() * 1000.0 / 1000.0_f64.min(r.iteration as f64);
        println!(
            "{} {ms:.2} ms/it critic_loss {:.4}",
            r.iteration, r.critic_loss
        );
        last = std::time::Instant::now();
    })?;
    Ok(())
}
