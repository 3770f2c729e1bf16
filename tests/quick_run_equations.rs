//! The paper's equations recomputed by hand from the files a quick protocol run writes (Lapse on
//! Hopper-v5, seeds 0, 1, 2, two stages, pruning off so that every ensemble member stays):
//!
//! - the normalised score (§4.2, "Overall Adaptation Performance"; Table 1): 100 · (1/N) Σ_{n=1..N} J_n(π_n)/J_0(π_0) per seed, and its
//!   population mean and standard deviation over the seeds (`score_mean`, `score_std`);
//! - Eq. 9 (§3.3): each κ_{n+1} from the reported divergences and J's,
//!   min(J_n/J_0, 1) · D_off / (D_recon + D_off), with J_n/J_0 = 1 for the first adaptation;
//! - Eq. 6–7 (§3.2): the reported β_1 = 0 and β_2 = 2.5 (1 − e^{−0.5}) = 0.98367;
//! - Eq. 8 (§3.3): the saved ensembles act as κ_{n+1} · π^recon_{n+1}(s) + (1 − κ_{n+1}) ·
//!   π^off_{n+1}(s), recursively (π^recon_2 = π_1 ∘ g_1), and their member weights are Eq. 43's
//!   c = (κ_1 κ_2, (1 − κ_1) κ_2, 1 − κ_2) (appendix D.3);
//! - with `lapse.copies = 2`, g_n and π^off act as the mean of their two trainings.
mod support;

use serde_json::Value;
use serl_algos::lapse::LapsePolicy;
use std::path::Path;
use support::{num, ok, quick, read_json, scratch, stages};

fn close(a: f64, b: f64, rel: f64, what: &str) {
    assert!(
        (a - b).abs() <= rel * b.abs().max(1e-12),
        "{what}: {a} vs {b} by hand"
    );
}

fn normalised_score_per_seed_and_over_seeds(r: &Value) {
    let seeds = r["seeds"].as_array().unwrap();
    assert_eq!(seeds.len(), 3);
    let mut scores = Vec::new();
    for s in seeds {
        let j0 = num(&s["pi0"]["j0"], "j0");
        let st = stages(s);
        assert_eq!(st.len(), 2);
        let mut sum = 0.0;
        for x in st {
            let ratio = num(&x["j"], "j") / j0;
            close(num(&x["ratio"], "ratio"), ratio, 1e-12, "J_n/J_0");
            sum += ratio;
        }
        let score = 100.0 * sum / 2.0;
        close(num(&s["score"], "score"), score, 1e-12, "seed score");
        scores.push(score);
    }
    // Population statistics over the three seeds (divide by 3, not 2).
    let m = (scores[0] + scores[1] + scores[2]) / 3.0;
    let var = ((scores[0] - m).powi(2) + (scores[1] - m).powi(2) + (scores[2] - m).powi(2)) / 3.0;
    close(num(&r["score_mean"], "score_mean"), m, 1e-12, "score_mean");
    close(
        num(&r["score_std"], "score_std"),
        var.sqrt(),
        1e-9,
        "score_std",
    );
    let sample = (var * 3.0 / 2.0).sqrt();
    assert!(
        (num(&r["score_std"], "score_std") - sample).abs() > 1e-9 * sample,
        "score_std is the sample std, the population std was expected"
    );
}

fn kappa_and_beta_of_every_stage(r: &Value) {
    for s in r["seeds"].as_array().unwrap() {
        let j0 = num(&s["pi0"]["j0"], "j0");
        let st = stages(s);
        for (n, x) in st.iter().enumerate() {
            let rep = &x["report"];
            let (dr, doff) = (
                num(&rep["divergence/recon"], "D_recon"),
                num(&rep["divergence/offline"], "D_off"),
            );
            let j_n = if n == 0 {
                j0
            } else {
                num(&st[n - 1]["j"], "j")
            };
            let kappa = (j_n / j0).clamp(0.0, 1.0) * doff / (dr + doff);
            close(num(&rep["kappa"], "kappa"), kappa, 1e-12, "κ (Eq. 9)");
        }
        assert_eq!(num(&st[0]["report"]["beta"], "β_1"), 0.0);
        close(
            num(&st[1]["report"]["beta"], "β_2"),
            0.983_673_350_718_416_4,
            1e-6,
            "β_2",
        );
    }
}

/// Deterministic test observations of `dim` values (the identities hold for any input).
fn observations(dim: usize) -> Vec<Vec<f64>> {
    (0..4)
        .map(|r| {
            (0..dim)
                .map(|j| 0.5 * (1.3 * j as f64 + 0.7 * r as f64).sin())
                .collect()
        })
        .collect()
}

/// a ≈ κ · recon + (1 − κ) · off, element by element (f32 actions).
fn blended(a: &[f32], recon: &[f32], off: &[f32], kappa: f64, what: &str) {
    assert_eq!(a.len(), recon.len());
    for ((x, r), o) in a.iter().zip(recon).zip(off) {
        let want = kappa * *r as f64 + (1.0 - kappa) * *o as f64;
        assert!(
            (*x as f64 - want).abs() <= 2e-6 * (1.0 + want.abs()),
            "{what}: {a:?} vs κ·{recon:?} + (1 − κ)·{off:?} with κ = {kappa}"
        );
    }
}

fn ensembles_blend_per_eq_8(seed_dir: &Path, r: &Value) {
    let st = stages(&r["seeds"][0]);
    let k1 = num(&st[0]["report"]["kappa"], "κ_1");
    let k2 = num(&st[1]["report"]["kappa"], "κ_2");
    let p1 = LapsePolicy::load(&seed_dir.join("policy-stage-1")).unwrap();
    let p2 = LapsePolicy::load(&seed_dir.join("policy-stage-2")).unwrap();
    println!("seed 0: κ_1 = {k1}, κ_2 = {k2}");
    assert_eq!(p2.stages.len(), 2);
    assert_eq!(p2.stages[0].kappa, k1);
    assert_eq!(p2.stages[1].kappa, k2);
    // Eq. 43 with nothing pruned.
    let want = [k1 * k2, (1.0 - k1) * k2, 1.0 - k2];
    for (w, c) in p2.weights().iter().zip(want) {
        close(*w, c, 1e-12, "member weight (Eq. 43)");
    }
    // Stage 1: π_1(s) = κ_1 π_0(g_0(s)) + (1 − κ_1) π^off_1(s).
    for s in observations(p1.obs_dim()) {
        let (a, rec, off) = (
            p1.act(&s).unwrap(),
            p1.act_recon(&s).unwrap(),
            p1.act_offline(&s).unwrap(),
        );
        blended(&a, &rec, &off, k1, "π_1");
    }
    // Stage 2: π_2(s) = κ_2 π_1(g_1(s)) + (1 − κ_2) π^off_2(s), π_1 being the stage-1 ensemble.
    let g1 = p2.stages[1].recon.as_ref().expect("g_1 kept");
    for s in observations(p2.obs_dim()) {
        let back = g1.reconstruct(&s).unwrap();
        let rec = p2.act_recon(&s).unwrap();
        let pi1 = p1.act(&back).unwrap();
        blended(&rec, &pi1, &pi1, 1.0, "π^recon_2 = π_1 ∘ g_1");
        let (a, off) = (p2.act(&s).unwrap(), p2.act_offline(&s).unwrap());
        blended(&a, &pi1, &off, k2, "π_2");
    }
}

/// Every member acts as its burn network does: the acting path (nn::dense, plain loops) gives the
/// actions and reconstructions of a burn forward pass on the same weights, to f32 rounding.
fn acting_equals_the_burn_networks(seed_dir: &Path) {
    let p = LapsePolicy::load(&seed_dir.join("policy-stage-2")).unwrap();
    let dev = serl_algos::nn::device();
    let near = |got: &[f32], want: &[f32], what: &str| {
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(want) {
            assert!(
                (g - w).abs() <= 1e-5 * (1.0 + w.abs()),
                "{what}: {got:?} vs burn {want:?}"
            );
        }
    };
    for s in observations(p.pi0.obs_rms.mean.len()) {
        let burn = p.pi0.actor.forward_one(&p.pi0.normalize(&s), &dev);
        near(&p.pi0.mean(&s), &burn, "π_0's mean");
    }
    for (k, st) in p.stages.iter().enumerate() {
        for s in observations(st.obs_dim) {
            for off in st.offline.iter().flat_map(|o| o.members()) {
                let x: Vec<f32> = (0..s.len())
                    .map(|j| (s[j] as f32 - off.mean[j]) / off.std[j])
                    .collect();
                let burn: Vec<f32> = off
                    .actor
                    .forward_one(&x, &dev)
                    .iter()
                    .map(|u| off.max_action * u.tanh())
                    .collect();
                near(&off.act(&s), &burn, &format!("π^off_{}", k + 1));
            }
            for g in st.recon.iter().flat_map(|g| g.members()) {
                let x: Vec<f32> = (0..s.len())
                    .map(|j| ((s[j] - g.in_mean[j] as f64) / g.in_std[j] as f64) as f32)
                    .collect();
                let mut y = g.generator.forward_one(&x, &dev);
                // The preset's linear skip: + x·W (W new_dim × old_dim, row-major).
                if let Some(w) = &g.linear {
                    let od = y.len();
                    for (i, xi) in x.iter().enumerate() {
                        for (j, yj) in y.iter_mut().enumerate() {
                            *yj += xi * w[i * od + j];
                        }
                    }
                }
                let burn: Vec<f32> = y
                    .iter()
                    .zip(g.out_mean.iter().zip(&g.out_std))
                    .map(|(v, (m, sd))| (*v as f64 * *sd as f64 + *m as f64) as f32)
                    .collect();
                let got: Vec<f32> = g
                    .reconstruct(&s)
                    .unwrap()
                    .iter()
                    .map(|v| *v as f32)
                    .collect();
                near(&got, &burn, &format!("g_{k}"));
            }
        }
    }
}

/// With `lapse.copies = 2` every stage keeps two different trainings of g_n and of π^off, and
/// each component acts with their mean (`lapse::seed_average`).
fn copies_act_with_their_average(seed_dir: &Path) {
    let p = LapsePolicy::load(&seed_dir.join("policy-stage-2")).unwrap();
    for (k, st) in p.stages.iter().enumerate() {
        let (g, off) = (st.recon.as_ref().unwrap(), st.offline.as_ref().unwrap());
        assert_eq!((g.copies(), off.copies()), (2, 2), "stage {}", k + 1);
        let s = &observations(st.obs_dim)[1];
        let [a, b] = [0, 1].map(|i| off.members()[i].act(s));
        assert_ne!(a, b, "π^off_{}'s copies were trained alike", k + 1);
        let mean: Vec<f32> = a.iter().zip(&b).map(|(x, y)| (x + y) / 2.0).collect();
        blended(&off.act(s), &mean, &mean, 1.0, "π^off's average");
        let [x, y] = [0, 1].map(|i| g.members()[i].reconstruct(s).unwrap());
        assert_ne!(x, y, "g_{k}'s copies were trained alike");
        for (got, (u, v)) in g.reconstruct(s).unwrap().iter().zip(x.iter().zip(&y)) {
            close(*got, (u + v) / 2.0, 1e-12, "ĝ's average");
        }
    }
}

#[test]
fn a_quick_run_follows_the_equations() {
    let t0 = std::time::Instant::now();
    let (out, cache) = (scratch("equations"), scratch("equations-cache"));
    let o = quick(
        "lapse",
        &out,
        &cache,
        &[
            "--seeds",
            "0,1,2",
            "--stages",
            "2",
            "--set",
            "lapse.prune_threshold=0",
            // The paper's Eq. 7–9 as written (the preset departs from them: configs/lapse.toml).
            "--set",
            "lapse.beta_max=2.5",
            "--set",
            "lapse.kappa_holdout=0",
            "--set",
            "lapse.kappa_executed=false",
            "--set",
            "lapse.blend=\"mean\"",
            // Two seed-averaged copies of g_n and π^off per stage (an option of ours).
            "--set",
            "lapse.copies=2",
        ],
    );
    ok(&o);
    let r = read_json(&out.join("results.json"));
    normalised_score_per_seed_and_over_seeds(&r);
    kappa_and_beta_of_every_stage(&r);
    ensembles_blend_per_eq_8(&out.join("seed-0"), &r);
    acting_equals_the_burn_networks(&out.join("seed-0"));
    copies_act_with_their_average(&out.join("seed-0"));
    println!("quick run and checks {:.1} s", t0.elapsed().as_secs_f64());
    let _ = std::fs::remove_dir_all(out);
    let _ = std::fs::remove_dir_all(cache);
}
