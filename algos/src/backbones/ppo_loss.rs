//! PPO's minibatch loss and its gradient, by hand on the plain-buffer engine
//! ([`crate::nn::dense`]): the clipped surrogate (Schulman et al. 2017, Eq. 7), the clipped value
//! loss and the entropy bonus, as CleanRL's `ppo_continuous_action.py` forms them —
//!
//! L = E[max(−Â r, −Â clip(r, 1 ± c))] − c_ent H + c_v ½ E[max((V − R)², (V_old + clip(V − V_old, ±c) − R)²)]
//!
//! with r = exp(log π(a|s) − log π_old(a|s)), log π(a|s) = Σ_j (−½ z_j² − log σ_j − ½ ln 2π),
//! z = (a − μ(s)) / σ, σ = exp(log_std) independent of the state, H = Σ_j (log σ_j + ½ + ½ ln 2π).
//! The gradients, B rows:
//!
//! - ∂L/∂log π_i = −Â_i r_i / B where the unclipped term is the larger; 0 where the clipped one is
//!   (it is larger only when r lies outside the clip range, where its slope is 0);
//! - ∂log π/∂μ_j = z_j / σ_j, ∂log π/∂log σ_j = z_j² − 1, ∂H/∂log σ_j = 1;
//! - ∂L/∂V_i = c_v (V_i − R_i) / B where the unclipped square is the larger, else
//!   c_v (V_c,i − R_i) / B inside the clip range and 0 outside it.
//!
//! tests/ppo_loss.rs checks value and gradients against burn's autodiff of the same expression.
use crate::nn::{Dense, Tape};

/// ln 2π.
pub const LN_2PI: f32 = 1.837_877_1;

/// PPO's parameters — actor mean, critic and the state-independent log-std — or gradients of the
/// same shapes.
#[derive(Clone, Debug, PartialEq)]
pub struct ActorCritic {
    pub actor: Dense,
    pub critic: Dense,
    pub log_std: Vec<f32>,
}

impl ActorCritic {
    /// Zeros of the same shapes (a gradient accumulator).
    pub fn zeros_like(&self) -> ActorCritic {
        ActorCritic {
            actor: self.actor.zeros_like(),
            critic: self.critic.zeros_like(),
            log_std: vec![0.0; self.log_std.len()],
        }
    }
    /// Every parameter tensor: the actor's, the critic's, then the log-std (the order Adam's
    /// saved state lists them in).
    pub fn params(&self) -> impl Iterator<Item = &Vec<f32>> {
        let tail = std::iter::once(&self.log_std);
        self.actor.params().chain(self.critic.params()).chain(tail)
    }
    pub fn params_mut(&mut self) -> impl Iterator<Item = &mut Vec<f32>> {
        let tail = std::iter::once(&mut self.log_std);
        self.actor
            .params_mut()
            .chain(self.critic.params_mut())
            .chain(tail)
    }
}

/// The loss's coefficients (PPO's config): clip range c, whether the value loss is clipped, c_ent
/// and c_v.
#[derive(Clone, Copy, Debug)]
pub struct LossCoefficients {
    pub clip_coef: f32,
    pub clip_vloss: bool,
    pub ent_coef: f32,
    pub vf_coef: f32,
}

/// One minibatch, gathered row by row from the rollout.
pub struct LossBatch<'a> {
    /// `[B, obs]` normalised observations.
    pub obs: &'a [f32],
    /// `[B, act]` actions taken.
    pub actions: &'a [f32],
    /// log π_old(a|s) of the rollout.
    pub old_logp: &'a [f32],
    /// Â as the surrogate uses them (standardised, shaped by the hooks).
    pub advantages: &'a [f32],
    /// R = Â + V_old (before standardisation).
    pub returns: &'a [f32],
    pub old_values: &'a [f32],
}

/// The minibatch's terms, as CleanRL logs them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossTerms {
    pub value_loss: f32,
    pub policy_loss: f32,
    pub entropy: f32,
    pub approx_kl: f32,
    pub clipfrac: f32,
}

impl LossTerms {
    /// L = L_clip − c_ent H + c_v L_V (without an extension's extra term).
    pub fn total(&self, c: &LossCoefficients) -> f32 {
        self.policy_loss - c.ent_coef * self.entropy + c.vf_coef * self.value_loss
    }
}

/// The records of the two forward passes, kept between minibatches (their buffers are reused).
#[derive(Default)]
pub struct LossTapes {
    pub actor: Tape,
    pub critic: Tape,
}

/// The loss of `batch` under `model`; adds its gradient into `grads` (the caller zeroes them) and
/// leaves the forward passes in `tapes` (`tapes.actor.output()` is μ(s) of every row).
pub fn loss_and_gradients(
    model: &ActorCritic,
    batch: &LossBatch,
    c: &LossCoefficients,
    tapes: &mut LossTapes,
    grads: &mut ActorCritic,
) -> LossTerms {
    let b = batch.advantages.len();
    model.actor.forward_tape(batch.obs, b, &mut tapes.actor);
    model.critic.forward_tape(batch.obs, b, &mut tapes.critic);
    let (mut terms, d_mu) = surrogate(model, batch, c, tapes.actor.output(), grads);
    let (value_loss, d_v) = value_loss(batch, c, tapes.critic.output());
    terms.value_loss = value_loss;
    let ls = &model.log_std;
    terms.entropy = ls.iter().map(|l| l + 0.5 + 0.5 * LN_2PI).sum();
    grads.log_std.iter_mut().for_each(|g| *g -= c.ent_coef);
    let (actor, critic) = (&model.actor, &model.critic);
    actor.backward(&tapes.actor, &d_mu, Some(&mut grads.actor), false);
    critic.backward(&tapes.critic, &d_v, Some(&mut grads.critic), false);
    terms
}

/// The clipped surrogate and its diagnostics; returns ∂L/∂μ (`[B, act]`) and adds ∂L/∂log σ into
/// `grads.log_std`.
fn surrogate(
    model: &ActorCritic,
    batch: &LossBatch,
    c: &LossCoefficients,
    mu: &[f32],
    grads: &mut ActorCritic,
) -> (LossTerms, Vec<f32>) {
    let (b, ad) = (batch.advantages.len(), model.log_std.len());
    let ls = &model.log_std;
    let std: Vec<f32> = ls.iter().map(|l| l.exp()).collect();
    let inv_b = 1.0 / b as f32;
    let mut d_mu = vec![0f32; b * ad];
    let mut t = LossTerms::default();
    for i in 0..b {
        let (a, m) = (&batch.actions[i * ad..][..ad], &mu[i * ad..][..ad]);
        let z = |j: usize| (a[j] - m[j]) / std[j];
        let lp: f32 = (0..ad)
            .map(|j| -0.5 * z(j) * z(j) - ls[j] - 0.5 * LN_2PI)
            .sum();
        let log_ratio = lp - batch.old_logp[i];
        let r = log_ratio.exp();
        let adv = batch.advantages[i];
        let (pg1, pg2) = (
            -adv * r,
            -adv * r.clamp(1.0 - c.clip_coef, 1.0 + c.clip_coef),
        );
        t.policy_loss += pg1.max(pg2);
        t.approx_kl += (r - 1.0) - log_ratio;
        t.clipfrac += if (r - 1.0).abs() > c.clip_coef {
            1.0
        } else {
            0.0
        };
        if pg1 >= pg2 {
            let d_lp = -adv * r * inv_b;
            for j in 0..ad {
                let zj = z(j);
                d_mu[i * ad + j] = d_lp * zj / std[j];
                grads.log_std[j] += d_lp * (zj * zj - 1.0);
            }
        }
    }
    t.policy_loss *= inv_b;
    t.approx_kl *= inv_b;
    t.clipfrac *= inv_b;
    (t, d_mu)
}

/// ½ E[max((V − R)², (V_c − R)²)] (or ½ E[(V − R)²] unclipped) and c_v times its gradient in V.
fn value_loss(batch: &LossBatch, c: &LossCoefficients, v: &[f32]) -> (f32, Vec<f32>) {
    let b = batch.returns.len();
    let inv_b = 1.0 / b as f32;
    let mut total = 0f32;
    let mut d_v = vec![0f32; b];
    for i in 0..b {
        let (vi, ri, oi) = (v[i], batch.returns[i], batch.old_values[i]);
        let unclipped = (vi - ri) * (vi - ri);
        let (square, slope) = if c.clip_vloss {
            let vc = oi + (vi - oi).clamp(-c.clip_coef, c.clip_coef);
            let clipped = (vc - ri) * (vc - ri);
            if unclipped >= clipped {
                (unclipped, vi - ri)
            } else {
                let inside = (vi - oi).abs() < c.clip_coef;
                (clipped, if inside { vc - ri } else { 0.0 })
            }
        } else {
            (unclipped, vi - ri)
        };
        total += square;
        d_v[i] = c.vf_coef * slope * inv_b;
    }
    (0.5 * total * inv_b, d_v)
}
