//! Pins the paper's closed-form equations to values worked out by hand (the arithmetic is in the
//! comments; nothing here calls the code under test to make its expectations):
//!
//! - Eq. 9 (§3.3): κ_{n+1} = min(J_n/J_0, 1) · D(π^off) / (D(π^recon) + D(π^off)), with the
//!   divergences `kl` (Σ_j (a_j − μ_j)² / (2σ_j²) per row) and `action-mse` (mean over the action
//!   dimensions), the ratio clamped to [0, 1] (the paper writes the bare ratio; the clamp keeps κ a
//!   weight) and an even split when D(π^recon) + D(π^off) is zero or not finite —
//!   `serl_algos::lapse::kappa`;
//! - Eq. 6–7 (§3.2): β_{n+1} = β_max (1 − e^{−τ n}) with Table 3's β_max = 2.5, τ = 0.5 —
//!   `serl_algos::lapse::offline::beta`;
//! - Eq. 43 and Alg. 4 (appendix D.3): the occupancy weights c_0 = Π_j κ_j,
//!   c_i = (1 − κ_i) Π_{j>i} κ_j of the recursive ensemble, pruning below the 0.2 threshold and
//!   renormalising — `serl_algos::lapse::ensemble`;
//! - Eq. 41 (appendix C.3): the policy-smoothing term E_s max_k ‖π(s) − π(s + δ_k)‖² of π^off's
//!   actor loss — `serl_algos::backbones::td3_bc::smoothing_term`.
//!
//! The paper is "Learning to Reuse Policies in State Evolvable Environments" (Lapse).
use serl_algos::backbones::td3_bc::smoothing_term;
use serl_algos::lapse::Divergence;
use serl_algos::lapse::ensemble::{
    live_weights, normalised, occupancy_weights, surviving, surviving_for,
};
use serl_algos::lapse::kappa::{divergence, kappa};
use serl_algos::lapse::offline::beta;

fn close(got: &[f64], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len(), "{got:?} vs {want:?}");
    for (g, w) in got.iter().zip(want) {
        assert!(
            (g - w).abs() <= tol,
            "{got:?} vs {want:?} (tolerance {tol})"
        );
    }
}

// Two rows of two action dimensions, σ = (0.5, 2): every difference and square is exact in
// binary, so the expectations are exact.
//   row 1: pred − target = (1 − 0, 2 − 0) = (1, 2), squares (1, 4)
//   row 2: pred − target = (0 − 0.5, −1 − 1) = (−0.5, −2), squares (0.25, 4)
const SIGMA: [f32; 2] = [0.5, 2.0];
const PRED: [f32; 4] = [1.0, 2.0, 0.0, -1.0];
const TARGET: [f32; 4] = [0.0, 0.0, 0.5, 1.0];

#[test]
fn kl_divergence_is_the_gaussian_kl_with_pi0_sigma() {
    // row 1: 1/(2·0.25) + 4/(2·4) = 2 + 0.5 = 2.5; row 2: 0.25/0.5 + 4/8 = 0.5 + 0.5 = 1.0;
    // mean over rows (2.5 + 1.0)/2 = 1.75.
    assert_eq!(divergence(Divergence::Kl, &PRED, &TARGET, &SIGMA), 1.75);
    // Identical actions diverge by 0.
    assert_eq!(divergence(Divergence::Kl, &PRED, &PRED, &SIGMA), 0.0);
}

#[test]
fn action_mse_is_the_mean_squared_action_difference() {
    // row 1: (1 + 4)/2 = 2.5; row 2: (0.25 + 4)/2 = 2.125; mean (2.5 + 2.125)/2 = 2.3125.
    assert_eq!(
        divergence(Divergence::ActionMse, &PRED, &TARGET, &SIGMA),
        2.3125
    );
    // σ does not enter the MSE: with σ = (1, 1) the same 2.3125.
    assert_eq!(
        divergence(Divergence::ActionMse, &PRED, &TARGET, &[1.0, 1.0]),
        2.3125
    );
}

#[test]
fn kappa_is_eq_9() {
    // min(0.8, 1) · 3 / (1 + 3) = 0.8 · 0.75 = 0.6 (Python: 0.8 * 0.75 = 0.6000000000000001).
    assert!((kappa(0.8, 1.0, 3.0) - 0.6).abs() < 1e-15);
    // A perfect reconstruction (D_recon = 0) gets the whole ratio: 0.9 · 2/(0 + 2) = 0.9.
    assert_eq!(kappa(0.9, 0.0, 2.0), 0.9);
    // A perfect offline policy (D_off = 0) gets everything: κ = 0.
    assert_eq!(kappa(1.0, 2.0, 0.0), 0.0);
    // Equal divergences split evenly: 1 · 1/(1 + 1) = 0.5.
    assert_eq!(kappa(1.0, 0.25, 0.25), 0.5);
}

#[test]
fn kappa_clamps_the_performance_ratio_to_0_1() {
    // min(J_n/J_0, 1): a π_n better than π_0 (ratio 1.7) counts as 1 → 1 · 3/(1 + 3) = 0.75.
    assert_eq!(kappa(1.7, 1.0, 3.0), 0.75);
    // A negative ratio (J_n < 0 < J_0) counts as 0 → κ = 0.
    assert_eq!(kappa(-0.3, 1.0, 3.0), 0.0);
    // A ratio that is not finite (J_0 = 0 upstream) counts as 1 (nothing to scale): 0.75.
    assert_eq!(kappa(f64::NAN, 1.0, 3.0), 0.75);
    assert_eq!(kappa(f64::INFINITY, 1.0, 3.0), 0.75);
}

#[test]
fn kappa_splits_evenly_when_the_denominator_degenerates() {
    // D_recon + D_off = 0: share 0.5, κ = 0.5 · 0.5 = 0.25.
    assert_eq!(kappa(0.5, 0.0, 0.0), 0.25);
    // An infinite or NaN divergence: share 0.5 as well, κ = 1 · 0.5.
    assert_eq!(kappa(1.0, f64::INFINITY, 1.0), 0.5);
    assert_eq!(kappa(1.0, f64::NAN, 1.0), 0.5);
    assert_eq!(kappa(1.0, 1.0, f64::NAN), 0.5);
}

#[test]
fn beta_follows_eq_7_for_the_first_five_stages() {
    // β_{n+1} = 2.5 (1 − exp(−0.5 n)), n = 0..4 (Python, f64):
    //   0, 0.9836733507184164, 1.5803013970713942, 1.9421745996289255, 2.161661791908468
    // i.e. 0, 0.98367, 1.58030, 1.94217, 2.16166 to five places. β is f32 (≈ 2.4e−7 relative).
    let want = [
        0.0,
        0.983_673_350_718_416_4,
        1.580_301_397_071_394_2,
        1.942_174_599_628_925_5,
        2.161_661_791_908_468,
    ];
    for (n, w) in want.iter().enumerate() {
        let b = beta(n, 2.5, 0.5) as f64;
        assert!((b - w).abs() < 1e-6, "β_{} = {b}, expected {w}", n + 1);
    }
    // The first adaptation is pure behaviour cloning (plus smoothing): exactly 0.
    assert_eq!(beta(0, 2.5, 0.5), 0.0);
}

#[test]
fn occupancy_weights_follow_eq_43() {
    // κ = (0.5, 0.7, 0.9):
    //   c_0 = 0.5 · 0.7 · 0.9 = 0.315
    //   c_1 = (1 − 0.5) · 0.7 · 0.9 = 0.315
    //   c_2 = (1 − 0.7) · 0.9 = 0.27
    //   c_3 = 1 − 0.9 = 0.1                      (sum 1)
    let c = occupancy_weights(&[0.5, 0.7, 0.9]);
    close(&c, &[0.315, 0.315, 0.27, 0.10], 1e-12);
    assert!((c.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    // π_0 alone has weight 1; one stage with κ = 0.25: (0.25, 0.75).
    assert_eq!(occupancy_weights(&[]), vec![1.0]);
    assert_eq!(occupancy_weights(&[0.25]), vec![0.25, 0.75]);
}

#[test]
fn the_mode_blend_acts_with_the_heaviest_member_alone() {
    use serl_algos::lapse::Blend;
    // c = (0.315, 0.315, 0.27, 0.1): Eq. 8's mean keeps every weight; the mode takes the largest,
    // the newer of the two tied ones (member 1).
    let c = occupancy_weights(&[0.5, 0.7, 0.9]);
    assert_eq!(Blend::Mean.apply(&c, &[]), c);
    assert_eq!(Blend::Mode.apply(&c, &[]), vec![0.0, 1.0, 0.0, 0.0]);
    assert_eq!(
        Blend::Mode.apply(&[0.2, 0.0, 0.8], &[]),
        vec![0.0, 0.0, 1.0]
    );
    assert_eq!(Blend::Mode.apply(&[1.0], &[]), vec![1.0]);
}

#[test]
fn the_switch_blend_follows_kappa_down_the_reconstruction_path() {
    use serl_algos::lapse::Blend;
    // κ = (0.3, 0.6, 0.55): c = (0.099, 0.231, 0.22, 0.45). Mode acts with π^off_3 (0.45), the
    // switch follows κ_3 ≥ ½ and κ_2 ≥ ½ down to stage 1, where κ_1 < ½ picks π^off_1.
    let k = [0.3, 0.6, 0.55];
    let c = occupancy_weights(&k);
    assert_eq!(Blend::Mode.apply(&c, &k), vec![0.0, 0.0, 0.0, 1.0]);
    assert_eq!(Blend::Switch.apply(&c, &k), vec![0.0, 1.0, 0.0, 0.0]);
    // Every κ ≥ ½: down to π_0; the newest κ < ½: the newest π^off.
    assert_eq!(
        Blend::Switch.apply(&c, &[0.9, 0.6, 0.55]),
        vec![1.0, 0.0, 0.0, 0.0]
    );
    assert_eq!(
        Blend::Switch.apply(&c, &[0.9, 0.6, 0.45]),
        vec![0.0, 0.0, 0.0, 1.0]
    );
    // A pruned choice (weight 0) falls back to the mode.
    assert_eq!(
        Blend::Switch.apply(&[0.0, 0.3, 0.7], &[0.9, 0.6]),
        vec![0.0, 0.0, 1.0]
    );
}

#[test]
fn pruning_keeps_the_member_the_switch_acts_with() {
    use serl_algos::lapse::Blend;
    // Walker2d s1 of the switch study: κ = (0.78, 0.73, 0.68, 0.56, 0.63), each ≥ ½, so the switch
    // acts with π_0 through g_1..g_5, whose c_0 = Π κ = 0.78·0.73·0.68·0.56·0.63 ≈ 0.137 < 0.2.
    let k = [0.78, 0.73, 0.68, 0.56, 0.63];
    let c = occupancy_weights(&k);
    assert!((c[0] - 0.78 * 0.73 * 0.68 * 0.56 * 0.63).abs() < 1e-12 && c[0] < 0.2);
    let plain = surviving(&c, &[true; 6], 0.2);
    assert!(!plain[0], "Alg. 4 alone prunes π_0");
    let switch = surviving_for(Blend::Switch, (&c, &k), &[true; 6], 0.2);
    assert!(switch[0], "the switch's member survives");
    assert_eq!(&switch[1..], &plain[1..]);
    let w = normalised(&live_weights(&c, &switch));
    assert_eq!(
        Blend::Switch.apply(&w, &k),
        vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    );
    // Other blends prune as Alg. 4.
    assert_eq!(surviving_for(Blend::Mode, (&c, &k), &[true; 6], 0.2), plain);
}

#[test]
fn pruning_at_0_2_drops_the_light_member_and_renormalises() {
    // Alg. 4 with threshold 0.2 on c = (0.315, 0.315, 0.27, 0.1): only c_3 < 0.2 goes; the rest
    // renormalised by 0.9: (0.315/0.9, 0.315/0.9, 0.27/0.9) = (0.35, 0.35, 0.30).
    let c = occupancy_weights(&[0.5, 0.7, 0.9]);
    let alive = surviving(&c, &[true; 4], 0.2);
    assert_eq!(alive, vec![true, true, true, false]);
    close(
        &normalised(&live_weights(&c, &alive)),
        &[0.35, 0.35, 0.30, 0.0],
        1e-12,
    );
    // A member pruned before stays pruned, even if heavy enough now: (0.315, 0, 0.27) / 0.585.
    let alive = surviving(&c, &[true, false, true, true], 0.2);
    assert_eq!(alive, vec![true, false, true, false]);
    close(
        &normalised(&live_weights(&c, &alive)),
        &[0.315 / 0.585, 0.0, 0.27 / 0.585, 0.0],
        1e-12,
    );
}

#[test]
fn pruning_keeps_the_heaviest_member_and_drops_zero_weights() {
    // κ = (0.1, 0.1): c = (0.01, 0.9 · 0.1, 0.9) = (0.01, 0.09, 0.9); at threshold 0.95 every
    // member is below, and the heaviest (c_2) is kept so that the ensemble can still act.
    let c = occupancy_weights(&[0.1, 0.1]);
    close(&c, &[0.01, 0.09, 0.9], 1e-12);
    assert_eq!(surviving(&c, &[true; 3], 0.95), vec![false, false, true]);
    // κ = 1 (`--no-offline`): c = (1, 0); a zero weight goes even at threshold 0.
    let c = occupancy_weights(&[1.0]);
    assert_eq!(c, vec![1.0, 0.0]);
    assert_eq!(surviving(&c, &[true, true], 0.0), vec![true, false]);
    // Threshold 0 keeps every positive weight.
    let c = occupancy_weights(&[0.5, 0.7, 0.9]);
    assert_eq!(surviving(&c, &[true; 4], 0.0), vec![true; 4]);
}

#[test]
fn smoothing_term_is_the_mean_over_states_of_the_worst_perturbation() {
    // Two states, K = 2 perturbations, two action dimensions:
    //   π(s_1) = (0, 0):  π(s_1 + δ_1) = (0.1, 0.2) → 0.01 + 0.04 = 0.05
    //                     π(s_1 + δ_2) = (0.3, 0.0) → 0.09 + 0    = 0.09   max 0.09
    //   π(s_2) = (1, 1):  π(s_2 + δ_1) = (1.0, 1.0) → 0
    //                     π(s_2 + δ_2) = (0.5, 1.5) → 0.25 + 0.25 = 0.5    max 0.5
    //   mean (0.09 + 0.5)/2 = 0.295
    //   ∂/∂π(s_i + δ_k*) = 2(π(s_i + δ_k*) − π(s_i)) / 2 on each state's worst perturbation only:
    //   state 1: k* = 2, (0.3, 0.0); state 2: k* = 2, (−0.5, 0.5); ∂/∂π(s_i) is minus that.
    let clean = [0.0f32, 0.0, 1.0, 1.0];
    let perturbed = [0.1f32, 0.2, 0.3, 0.0, 1.0, 1.0, 0.5, 1.5];
    let (t, d_clean, d_pert) = smoothing_term(&clean, &perturbed, 2, 2);
    assert!((t - 0.295).abs() < 1e-6, "{t}");
    let want_pert = [0.0, 0.0, 0.3, 0.0, 0.0, 0.0, -0.5, 0.5];
    let want_clean = [-0.3, 0.0, 0.5, -0.5];
    for (g, w) in d_pert
        .iter()
        .chain(&d_clean)
        .zip(want_pert.iter().chain(&want_clean))
    {
        assert!((g - w).abs() < 1e-6, "{d_pert:?} {d_clean:?}");
    }
    // No perturbation moves the policy: 0.
    let same: Vec<f32> = clean.chunks(2).flat_map(|c| c.repeat(3)).collect();
    assert_eq!(smoothing_term(&clean, &same, 3, 2).0, 0.0);
}
