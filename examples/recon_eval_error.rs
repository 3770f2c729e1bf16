//! How well g_n reconstructs the states the adapted policy actually visits (issue 13: g_n's error
//! on evaluation rollouts, not only on its training data D_n). For every saved stage K of a
//! finished Lapse seed folder it rolls out π_K deterministically in M_K — the staged env computes
//! s_0 … s_K of every state, so the true s_{K−1} is known — and compares:
//!
//! - `err D` / `err eval`: ‖g_{K−1}(s_K) − s_{K−1}‖² as a fraction of D_{K−1}'s total variance of
//!   s_{K−1} (Σ_j var_j), on D_{K−1}'s pairs (the data g_{K−1} was trained on) and on π_K's
//!   evaluation states;
//! - `chain eval`: the same for the whole chain g_0 ∘ … ∘ g_{K−1}(s_K) against s_0 (variance of D_0);
//! - `Δa D` / `Δa eval`: ‖π_{K−1}(g_{K−1}(s_K)) − π_{K−1}(s_{K−1})‖₂ of the executed (clipped)
//!   actions — the action gap the paper's Figure 3 plots —, on D_{K−1} and on the evaluation states;
//! - `J_K`, and `J^recon_K` = the return of π^recon_K = π_{K−1} ∘ g_{K−1} alone.
//!
//! ```text
//! cargo run --release --example recon_eval_error -- RUN/seed-S [EPISODES]
//! ```
use anyhow::Context;
use serl_bench::envs::{Action, Env};
use serl_bench::evolutions::dataset::Dataset;
use std::path::Path;

#[path = "seed_folder/mod.rs"]
mod seed_folder;
use seed_folder::{Stage, seed_dir_and_episodes, staged_env, vector};

/// Per-value std of row-major `rows` (`d` wide).
fn column_std(rows: &[f64], d: usize) -> Vec<f64> {
    let n = (rows.len() / d) as f64;
    (0..d)
        .map(|j| {
            let m = rows.iter().skip(j).step_by(d).sum::<f64>() / n;
            let v = rows
                .iter()
                .skip(j)
                .step_by(d)
                .map(|x| (x - m).powi(2))
                .sum::<f64>()
                / n;
            v.sqrt()
        })
        .collect()
}

/// Σ_j (got_j − want_j)² / Σ_j sd_j²: the squared error as a fraction of the data's total
/// variance (per-value standardising would let a near-constant value dominate).
fn std_err(got: &[f64], want: &[f64], sd: &[f64]) -> f64 {
    let e: f64 = got.iter().zip(want).map(|(g, w)| (g - w).powi(2)).sum();
    e / sd.iter().map(|s| s * s).sum::<f64>()
}

fn action_gap(a: &[f32], b: &[f32], m: f32) -> f64 {
    let sq: f32 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x.clamp(-m, m) - y.clamp(-m, m)).powi(2))
        .sum();
    sq.sqrt() as f64
}

struct Row {
    err_d: f64,
    err_eval: f64,
    chain_eval: f64,
    gap_d: f64,
    gap_eval: f64,
    j: f64,
    j_recon: f64,
}

fn stage(seed_dir: &Path, k: usize, episodes: usize) -> anyhow::Result<Row> {
    let st = Stage::load(seed_dir, k)?;
    let (pi_k, prev, data, g) = (&st.pi_k, &st.prev, &st.data, st.g()?);
    let d0 = Dataset::load(&seed_dir.join("data-0.npz"))?;
    let (old, new) = st.pairs()?;
    let (od, nd) = (old.len() / data.len(), new.len() / data.len());
    let sd = column_std(&old, od);
    let d0_obs = serl_bench::algos::lapse::offline::rows(&d0.obs)?.to_vec();
    let sd0 = column_std(&d0_obs, d0_obs.len() / d0.len());
    let m = pi_k.max_action();
    let (mut err_d, mut gap_d) = (0.0, 0.0);
    for (s_old, s_new) in old.chunks(od).zip(new.chunks(nd)) {
        let back = g.reconstruct(s_new)?;
        err_d += std_err(&back, s_old, &sd);
        gap_d += action_gap(&prev.act(&back)?, &prev.act(s_old)?, m);
    }
    let n_d = data.len() as f64;
    let meta = &data.meta;
    let mut staged = staged_env(meta, k)?;
    let (mut err_e, mut chain_e, mut gap_e, mut steps) = (0.0, 0.0, 0.0, 0.0);
    let (mut j, mut j_recon) = (0.0, 0.0);
    for ep in 0..episodes {
        for recon_only in [false, true] {
            let (mut obs, _) = staged.reset(Some(3_000_000 + 100 * k as u64 + ep as u64))?;
            loop {
                let s_k = vector(&obs)?;
                if !recon_only {
                    let s_prev = vector(staged.stage_obs(k - 1).context("s_{K−1}")?)?;
                    let s_0 = vector(staged.stage_obs(0).context("s_0")?)?;
                    let back = g.reconstruct(&s_k)?;
                    err_e += std_err(&back, &s_prev, &sd);
                    gap_e += action_gap(&prev.act(&back)?, &prev.act(&s_prev)?, m);
                    let mut x = s_k.clone();
                    for st in pi_k.stages.iter().rev() {
                        x = st
                            .recon
                            .as_ref()
                            .context("a reconstructor was freed")?
                            .reconstruct(&x)?;
                    }
                    chain_e += std_err(&x, &s_0, &sd0);
                    steps += 1.0;
                }
                let a = if recon_only {
                    pi_k.act_recon(&s_k)?
                } else {
                    pi_k.act(&s_k)?
                };
                let s = staged.step(&Action::Continuous(a))?;
                *(if recon_only { &mut j_recon } else { &mut j }) += s.reward;
                if s.done() {
                    break;
                }
                obs = s.obs;
            }
        }
    }
    let e = episodes as f64;
    Ok(Row {
        err_d: err_d / n_d,
        err_eval: err_e / steps,
        chain_eval: chain_e / steps,
        gap_d: gap_d / n_d,
        gap_eval: gap_e / steps,
        j: j / e,
        j_recon: j_recon / e,
    })
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (seed_dir, episodes) =
        seed_dir_and_episodes(&mut args, "recon_eval_error RUN/seed-S [EPISODES]")?;
    println!("| stage K | err D | err eval | chain eval | Δa D | Δa eval | J_K | J^recon_K |");
    println!("|---|---|---|---|---|---|---|---|");
    for k in 1.. {
        if !seed_dir.join(format!("policy-stage-{k}")).is_dir() {
            break;
        }
        let r = stage(&seed_dir, k, episodes)?;
        println!(
            "| {k} | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} | {:.0} | {:.0} |",
            r.err_d, r.err_eval, r.chain_eval, r.gap_d, r.gap_eval, r.j, r.j_recon
        );
    }
    Ok(())
}
