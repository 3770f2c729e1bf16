//! What the reconstruction path could return at each stage, against what it does (issue 13: the
//! stages where Lapse loses most, Walker2d's and Hopper's stage 5). For every saved stage K of a
//! finished Lapse seed folder it rolls out π_{K−1} in M_K deterministically, on the same reset seeds,
//! acting on three versions of s_{K−1}:
//!
//! - `g`: g_{K−1}(s_K), g's full output — the return of π^recon_K = π_{K−1} ∘ g_{K−1};
//! - `linear`: g_{K−1}'s linear part alone (the `linear_skip` least-squares map x·W, in g's
//!   standardised units), i.e. g with the cGAN's residual set to zero;
//! - `true`: the true s_{K−1} of the same state (the staged env computes every stage's observation):
//!   a perfect reconstruction, the ceiling of the reconstruction path at stage K. Where stage K's
//!   operator draws noise (the linear map with noise), `true` has none of it, so `true` − `linear`
//!   bounds what the noise through W costs together with W's error.
//!
//! ```text
//! cargo run --release --example recon_ceiling -- RUN/seed-S [EPISODES [STAGE|all [RIDGE]]]
//! ```
use anyhow::Context;
use serl_bench::algos::lapse::LapsePolicy;
use serl_bench::algos::lapse::reconstruction::Reconstructor;
use serl_bench::algos::lapse::seed_average::Averaged;
use serl_bench::envs::{Action, Env};
use serl_bench::evolutions::StagedEnv;
use std::path::Path;

#[path = "seed_folder/mod.rs"]
mod seed_folder;
use seed_folder::{Stage, seed_dir_and_episodes, staged_env, vector};

#[derive(Clone, Copy)]
enum Input {
    G,
    Linear,
    True,
}

/// The linear part alone, averaged over g's seed copies (one at the preset): each member's
/// `reconstruct_linear` with `ws[i]`, for rows of s_K laid out one after another.
fn linear_only(
    g: &Averaged<Reconstructor>,
    ws: &[Vec<f32>],
    s: &[f64],
) -> anyhow::Result<Vec<f64>> {
    let m0 = &g.members()[0];
    let mut sum = vec![0.0; s.len() / m0.new_dim() * m0.old_dim()];
    for (m, w) in g.members().iter().zip(ws) {
        let y = m.reconstruct_linear(w, s)?;
        sum.iter_mut().zip(y).for_each(|(a, b)| *a += b);
    }
    Ok(sum.into_iter().map(|v| v / g.copies() as f64).collect())
}

/// Per member of g: its own W, or with `ridge` W refitted on D_{K−1}'s pairs (`fit_linear`, the
/// fit `linear_skip` makes with `linear_ridge`).
fn linear_maps(
    g: &Averaged<Reconstructor>,
    (old, new): (&[f64], &[f64]),
    ridge: Option<f64>,
) -> anyhow::Result<Vec<Vec<f32>>> {
    g.members()
        .iter()
        .map(|m| match ridge {
            None => m.linear.clone().context("g_{K−1} has no linear part"),
            Some(r) => Ok(m.fit_linear(new, old, r)),
        })
        .collect()
}

/// Mean squared error per value, in g's standardised output units, of g and of the linear part on
/// the pairs g was trained on (D_{K−1}), printed to stderr.
fn fit_on_data(
    g: &Averaged<Reconstructor>,
    ws: &[Vec<f32>],
    (old, new): (&[f64], &[f64]),
) -> anyhow::Result<()> {
    let m = &g.members()[0];
    let od = m.old_dim();
    let (a, b) = (g.reconstruct_batch(new)?, linear_only(g, ws, new)?);
    let (mut e_g, mut e_l) = (0.0, 0.0);
    for ((a, b), t) in a.chunks(od).zip(b.chunks(od)).zip(old.chunks(od)) {
        for j in 0..od {
            let sd = m.out_std[j] as f64;
            e_g += ((a[j] - t[j]) / sd).powi(2);
            e_l += ((b[j] - t[j]) / sd).powi(2);
        }
    }
    let rows = old.len() / od;
    let n = (rows * od) as f64;
    eprintln!(
        "on D: g {:.5}, linear part {:.5} ({rows} rows)",
        e_g / n,
        e_l / n
    );
    Ok(())
}

/// Mean return of π_{K−1} on `input` over `episodes` episodes of M_K.
fn rollouts(
    staged: &mut StagedEnv,
    prev: &LapsePolicy,
    g: &Averaged<Reconstructor>,
    ws: &[Vec<f32>],
    input: Input,
    k: usize,
    episodes: usize,
) -> anyhow::Result<f64> {
    let mut total = 0.0;
    for ep in 0..episodes {
        let (mut obs, _) = staged.reset(Some(3_000_000 + 100 * k as u64 + ep as u64))?;
        loop {
            let s_k = vector(&obs)?;
            let x = match input {
                Input::G => g.reconstruct_batch(&s_k)?,
                Input::Linear => linear_only(g, ws, &s_k)?,
                Input::True => vector(staged.stage_obs(k - 1).context("s_{K−1}")?)?,
            };
            let s = staged.step(&Action::Continuous(prev.act(&x)?))?;
            total += s.reward;
            if s.done() {
                break;
            }
            obs = s.obs;
        }
    }
    Ok(total / episodes as f64)
}

fn stage(
    seed_dir: &Path,
    k: usize,
    episodes: usize,
    ridge: Option<f64>,
) -> anyhow::Result<[f64; 3]> {
    let st = Stage::load(seed_dir, k)?;
    let (prev, g) = (&st.prev, st.g()?);
    let (old, new) = st.pairs()?;
    let ws = linear_maps(g, (&old, &new), ridge)?;
    fit_on_data(g, &ws, (&old, &new))?;
    let mut staged = staged_env(&st.data.meta, k)?;
    let mut out = [0.0; 3];
    for (o, input) in out.iter_mut().zip([Input::G, Input::Linear, Input::True]) {
        *o = rollouts(&mut staged, prev, g, &ws, input, k, episodes)?;
    }
    Ok(out)
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (seed_dir, episodes) = seed_dir_and_episodes(
        &mut args,
        "recon_ceiling RUN/seed-S [EPISODES [STAGE|all [RIDGE]]]",
    )?;
    let only: Option<usize> = match args.next().as_deref() {
        None | Some("all") => None,
        Some(s) => Some(s.parse().context("STAGE: a stage number or `all`")?),
    };
    let ridge: Option<f64> = args
        .next()
        .map(|s| s.parse())
        .transpose()
        .context("RIDGE")?;
    println!("| stage K | π_(K−1) on g(s_K) | on its linear part | on the true s_(K−1) |");
    println!("|---|---|---|---|");
    for k in 1.. {
        if !seed_dir.join(format!("policy-stage-{k}")).is_dir() {
            break;
        }
        if only.is_some_and(|s| s != k) {
            continue;
        }
        let [g, lin, truth] = stage(&seed_dir, k, episodes, ridge)?;
        println!("| {k} | {g:.0} | {lin:.0} | {truth:.0} |");
    }
    Ok(())
}
