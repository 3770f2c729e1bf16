//! CUP, Critic-gUided Policy reuse (Zhang, Li & Zhang 2022), as the Lapse paper runs it (§4.1,
//! appendix B.3): source policies pretrained in M_0 on randomised domains guide the target
//! policy; the adapted policy joins the pool for later stages.
//!
//! CUP's guidance (the original, on SAC; weights from its public code,
//! ../shared/notes/baselines-and-backbones.md): for each state the candidates are the target
//! policy and the source policies; with the target's critic, Q̃_i = Q(s, ã_i) for ã_i the action
//! of candidate i; k = argmax_i Q̃_i, the guidance weight w = min(Q̃_k − Q̃_0, ε|Q̃_0|) (no
//! gradient, ε = 3·10⁻³, zero when the target itself is best), and the actor loss gains
//! β · w · KL(π_target ‖ π_k) with β = 30.
//!
//! In SERL (no interaction after M_0) the target learns offline from D_n, so here:
//! - the backbone is TD3+BC (α = 2.5, as the Offline baseline) on D_n's transitions in S_{n+1},
//!   with CUP's term added to its actor loss ([`crate::backbones::td3_bc::ActorTerm`]);
//! - a candidate reads the observation it was trained on: D_n pairs each s_{n+1} with s_n, so the
//!   candidates of stage n are the pool members acting on S_n — at n = 0 π_0 and the sources
//!   (M_0's space), later the policy adapted at the previous stage (every stage of the
//!   benchmark's schedules changes the space, so older members read no column of D_n). Their
//!   actions are clip(μ_i(s_n)), evaluated by the target critic at s_{n+1};
//! - the target is deterministic (TD3), so KL(π_target ‖ π_k) is taken between Gaussians with
//!   the guide's σ_k around both means: Σ_d (π_d(s) − μ_{k,d})² / (2σ²_{k,d}), σ_k the PPO
//!   policy's own σ for π_0 and the sources, `adapted_std` · a_max for an adapted TD3+BC member
//!   (TD3's exploration noise);
//! - the term is multiplied by TD3+BC's λ = α / mean|Q| as its Q term is, so that its weight
//!   relative to the Q term is CUP's. The guidance has its own α, `guide_alpha` (2.5, TD3+BC's
//!   published α): λ_g = guide_alpha / mean|Q|, equal to λ at `offline.alpha = 2.5`. So the term
//!   keeps that scale when the backbone runs at another α — at α = 0 (the Offline baseline's
//!   preset, behaviour cloning on D_n) λ is 0 and would switch the guidance off;
//! - randomised domains: each source is plain PPO with π_0's budget in M_0 made with other
//!   Gymnasium keywords ([`CupDomain`]: frame skip shifted, reset noise scaled) — dynamics
//!   randomisation as in CUP's multi-task sources; the paper does not say which randomisation.
use crate::backbones::ppo::PpoPolicy;
use crate::backbones::td3_bc::{self, ActorTerm, Td3BcConfig, Td3BcPolicy};
use crate::error::{AlgoError, Result};
use crate::lapse::offline::transitions;
use crate::pi0::PretrainConfig;
use serde::{Deserialize, Serialize};
use serl_envs::{KwValue, Kwargs};
use serl_evolutions::Dataset;
use std::collections::BTreeMap;

/// One randomised domain of M_0 a source policy is trained in, relative to the task's defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CupDomain {
    /// Added to the task's frame skip (MuJoCo steps per action).
    pub frame_skip: i64,
    /// Factor on the task's reset noise scale.
    pub reset_noise: f64,
}

impl Default for CupDomain {
    fn default() -> Self {
        Self {
            frame_skip: 0,
            reset_noise: 1.0,
        }
    }
}

impl CupDomain {
    /// The keywords that make this domain of `env_id`, refusing a frame skip below 1 or a
    /// non-positive noise factor.
    pub fn kwargs(&self, env_id: &str) -> Result<Kwargs> {
        let defaults = serl_envs::keywords(env_id)?;
        let default = |k: &str| -> Result<f64> {
            defaults
                .iter()
                .find(|(name, _)| *name == k)
                .and_then(|(_, v)| v.parse::<f64>().ok())
                .ok_or_else(|| AlgoError::Invalid(format!("{env_id} has no numeric `{k}`")))
        };
        let skip = default("frame_skip")? as i64 + self.frame_skip;
        if skip < 1 || !(self.reset_noise.is_finite() && self.reset_noise > 0.0) {
            return Err(AlgoError::Invalid(format!(
                "CUP source domain {self:?}: frame skip {skip} < 1 or reset noise factor ≤ 0"
            )));
        }
        let noise = default("reset_noise_scale")? * self.reset_noise;
        Ok(Kwargs::from([
            ("frame_skip".to_string(), KwValue::Num(skip as f64)),
            ("reset_noise_scale".to_string(), KwValue::Num(noise)),
        ]))
    }
}

/// `[cup]`: the offline backbone, CUP's weights and the source domains.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CupConfig {
    /// TD3+BC on D_n (the Offline baseline's settings).
    pub offline: Td3BcConfig,
    /// β, the weight of the KL term (CUP: 30).
    pub beta: f32,
    /// ε of the weight cap w ≤ ε|Q̃_0| (CUP: 3e-3).
    pub max_improvement: f32,
    /// σ of an adapted (deterministic) member in the KL, × a_max (TD3's exploration noise 0.1).
    pub adapted_std: f32,
    /// The α of the guidance's own λ_g = α / mean|Q| (module doc; TD3+BC's published 2.5, so at
    /// `offline.alpha = 2.5` λ_g is TD3+BC's λ).
    pub guide_alpha: f32,
    /// One source policy per domain.
    pub sources: Vec<CupDomain>,
    /// The sources' training in their domains (plain PPO, π_0's budget).
    pub source_pretrain: PretrainConfig,
}

impl Default for CupConfig {
    fn default() -> Self {
        Self {
            offline: Td3BcConfig::default(),
            beta: 30.0,
            max_improvement: 3e-3,
            adapted_std: 0.1,
            guide_alpha: 2.5,
            sources: vec![
                CupDomain {
                    frame_skip: -1,
                    ..CupDomain::default()
                },
                CupDomain {
                    frame_skip: 1,
                    ..CupDomain::default()
                },
            ],
            source_pretrain: PretrainConfig {
                algo: "ppo".into(),
                ..PretrainConfig::default()
            },
        }
    }
}

/// A pool member that can guide: a PPO policy (π_0 or a source) or an adapted TD3+BC policy.
pub enum Member<'a> {
    Ppo(&'a PpoPolicy),
    Adapted(&'a Td3BcPolicy),
}

impl Member<'_> {
    fn obs_dim(&self) -> usize {
        match self {
            Member::Ppo(p) => p.obs_rms.mean.len(),
            Member::Adapted(p) => p.obs_dim(),
        }
    }
    /// clip(μ(s)) and 1/σ² per action dimension.
    fn action(&self, s: &[f64], ma: f32) -> Vec<f32> {
        let a = match self {
            Member::Ppo(p) => p.mean(s),
            Member::Adapted(p) => p.act(s),
        };
        a.into_iter().map(|v| v.clamp(-ma, ma)).collect()
    }
    fn inv_var(&self, act_dim: usize, ma: f32, adapted_std: f32) -> Vec<f32> {
        match self {
            Member::Ppo(p) => p.log_std.iter().map(|l| (-2.0 * l).exp()).collect(),
            Member::Adapted(_) => vec![1.0 / (adapted_std * ma).powi(2); act_dim],
        }
    }
}

/// What the guidance did over training.
#[derive(Clone, Debug, Default)]
pub struct GuideStats {
    pub states: u64,
    pub guided: u64,
    pub weight_sum: f64,
    /// Guided states per candidate.
    pub by_member: Vec<u64>,
}

/// CUP's guidance term on TD3+BC's actor: the candidates' actions on every row of D_n.
pub struct Guide {
    act_dim: usize,
    /// Per candidate, its action on each row (`[rows, act_dim]`).
    actions: Vec<Vec<f32>>,
    inv_var: Vec<Vec<f32>>,
    beta: f32,
    cap: f32,
    /// The guidance's own α (None: TD3+BC's λ).
    alpha: Option<f32>,
    pub stats: GuideStats,
}

impl Guide {
    /// The guidance of `actions` (per candidate, `[rows, act_dim]`) with inverse variances
    /// `inv_var` (per candidate, `[act_dim]`).
    pub fn new(
        actions: Vec<Vec<f32>>,
        inv_var: Vec<Vec<f32>>,
        act_dim: usize,
        beta: f32,
        cap: f32,
    ) -> Self {
        let stats = GuideStats {
            by_member: vec![0; actions.len()],
            ..GuideStats::default()
        };
        Self {
            act_dim,
            actions,
            inv_var,
            beta,
            cap,
            alpha: None,
            stats,
        }
    }

    /// Scales the term by λ_g = `alpha` / mean|Q(s, π(s))| instead of TD3+BC's λ (None keeps λ).
    pub fn with_alpha(self, alpha: Option<f32>) -> Self {
        Self { alpha, ..self }
    }
}

impl ActorTerm for Guide {
    /// λ · β · mean_s w(s) · Σ_d (π_d(s) − μ_{k,d})² / (2σ²_{k,d}) and its gradient (λ_g for λ
    /// with an own α).
    fn value_and_grad(
        &mut self,
        rows: &[usize],
        pi: &[f32],
        q_pi: &[f32],
        lambda: f32,
        critic: &mut dyn FnMut(&[f32]) -> Vec<f32>,
    ) -> (f32, Vec<f32>) {
        let (b, ad) = (rows.len(), self.act_dim);
        let gathered: Vec<Vec<f32>> = self
            .actions
            .iter()
            .map(|a| {
                rows.iter()
                    .flat_map(|&r| a[r * ad..(r + 1) * ad].iter().copied())
                    .collect()
            })
            .collect();
        let q: Vec<Vec<f32>> = gathered.iter().map(|a| critic(a)).collect();
        let (mut value, mut grad) = (0f32, vec![0f32; b * ad]);
        let lambda = match self.alpha {
            // TD3+BC's own λ, so λ_g equals λ bit for bit at the same α.
            Some(alpha) => td3_bc::bc_lambda(alpha, q_pi),
            None => lambda,
        };
        let scale = lambda * self.beta / b as f32;
        self.stats.states += b as u64;
        for r in 0..b {
            let k = (0..q.len()).fold(0, |k, i| if q[i][r] > q[k][r] { i } else { k });
            let gain = q[k][r] - q_pi[r];
            if gain <= 0.0 {
                continue; // the target is the best candidate: w = 0
            }
            let w = gain.min(self.cap * q_pi[r].abs());
            self.stats.guided += 1;
            self.stats.weight_sum += w as f64;
            self.stats.by_member[k] += 1;
            for d in 0..ad {
                let j = r * ad + d;
                let diff = pi[j] - gathered[k][j];
                value += scale * w * diff * diff * self.inv_var[k][d] / 2.0;
                grad[j] = scale * w * diff * self.inv_var[k][d];
            }
        }
        (value, grad)
    }
}

/// One stage: TD3+BC on D_n in S_{n+1} guided by `members` (the pool members acting on S_n) on
/// D_n's paired s_n, actions bounded by ±`max_action`, seeded by `seed`. `progress` hears
/// ("cup", fraction). Reports `offline/critic_loss`, `cup/guided` (the share of the actor's
/// states that were guided), `cup/weight` (the mean w of those) and `cup/source_guided` (the share
/// of guided states whose guide was not the first member, π_n).
pub fn adapt(
    data: &Dataset,
    members: &[Member],
    max_action: f32,
    cfg: &CupConfig,
    seed: u64,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<(Td3BcPolicy, BTreeMap<String, f64>)> {
    let p = super::paired(data)?;
    if let Some(m) = members.iter().find(|m| m.obs_dim() != p.old_dim) {
        return Err(AlgoError::Invalid(format!(
            "CUP: a pool member acts on {} values, D_n was collected on {}",
            m.obs_dim(),
            p.old_dim
        )));
    }
    let ad = data.meta.action_dim;
    let actions: Vec<Vec<f32>> = members
        .iter()
        .map(|m| {
            p.old
                .chunks(p.old_dim)
                .flat_map(|s| m.action(s, max_action))
                .collect()
        })
        .collect();
    let inv_var = members
        .iter()
        .map(|m| m.inv_var(ad, max_action, cfg.adapted_std))
        .collect();
    let mut guide = Guide::new(actions, inv_var, ad, cfg.beta, cfg.max_improvement)
        .with_alpha(Some(cfg.guide_alpha));
    let td3 = Td3BcConfig {
        seed,
        ..cfg.offline.clone()
    };
    let (total, every) = (td3.iterations.max(1) as f64, (td3.iterations / 20).max(1));
    let (policy, log) = td3_bc::train_with(
        &transitions(data, true)?,
        max_action,
        &td3,
        Some(&mut guide),
        every,
        &mut |r| progress("cup", r.iteration as f64 / total),
    )?;
    let s = &guide.stats;
    let guided = s.guided.max(1) as f64;
    let mut report = BTreeMap::from([
        (
            "cup/guided".to_string(),
            s.guided as f64 / s.states.max(1) as f64,
        ),
        ("cup/weight".to_string(), s.weight_sum / guided),
        (
            "cup/source_guided".to_string(),
            s.by_member.iter().skip(1).sum::<u64>() as f64 / guided,
        ),
    ]);
    if let Some(l) = log.last().filter(|l| !l.critic_loss.is_nan()) {
        report.insert("offline/critic_loss".into(), l.critic_loss as f64);
    }
    Ok((policy, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The guide follows the candidate the critic rates highest, caps its weight at ε|Q̃_0|,
    /// leaves states where the target is best alone, and its gradient matches finite
    /// differences of its value.
    #[test]
    fn guidance_picks_the_best_candidate_and_its_gradient_is_exact() {
        let ad = 2;
        // Two candidates on three dataset rows.
        let actions = vec![
            vec![0.1, 0.2, 0.3, -0.4, 0.5, 0.6],
            vec![-0.5, 0.5, 0.0, 0.1, 0.9, -0.9],
        ];
        let inv_var = vec![vec![4.0, 1.0], vec![2.0, 0.5]];
        let mut g = Guide::new(actions.clone(), inv_var.clone(), ad, 30.0, 3e-3);
        let rows = [2usize, 0, 1];
        let pi = vec![0.0, 0.1, 0.2, 0.3, -0.1, 0.4];
        // Q(s, a) = a_0 + 10 per row; the target's Q differs per row.
        let q_pi = vec![10.0, 10.9, 50.0];
        let mut critic = |a: &[f32]| -> Vec<f32> { a.chunks(ad).map(|a| a[0] + 10.0).collect() };
        let (v, grad) = g.value_and_grad(&rows, &pi, &q_pi, 0.5, &mut critic);
        // Row 0 (data row 2): candidate 1 (0.9 + 10 = 10.9) beats candidate 0 (10.5) and the
        // target (10.0): w = min(0.9, 0.03) = 0.03. Row 1 (data row 0): candidate 0 gives 10.1
        // and candidate 1 9.5, the target 10.9: unguided. Row 2: the target is best.
        assert_eq!(g.stats.guided, 1);
        assert_eq!(g.stats.by_member, vec![0, 1]);
        assert!((g.stats.weight_sum - 0.03).abs() < 1e-6);
        assert!(grad[2..].iter().all(|&x| x == 0.0));
        let value = |pi: &[f32]| {
            let mut g = Guide::new(actions.clone(), inv_var.clone(), ad, 30.0, 3e-3);
            let mut c = |a: &[f32]| -> Vec<f32> { a.chunks(ad).map(|a| a[0] + 10.0).collect() };
            g.value_and_grad(&rows, pi, &q_pi, 0.5, &mut c).0
        };
        assert!((value(&pi) - v).abs() < 1e-7);
        for j in 0..pi.len() {
            let h = 1e-3;
            let (mut up, mut down) = (pi.clone(), pi.clone());
            up[j] += h;
            down[j] -= h;
            let fd = (value(&up) - value(&down)) / (2.0 * h);
            assert!((fd - grad[j]).abs() < 1e-4, "∂/∂π_{j}: {fd} vs {}", grad[j]);
        }
        // The closed form: 0.5 · 30 / 3 · 0.03 · Σ_d (π − μ_1)² / (2σ²).
        let want =
            0.5 * 30.0 / 3.0 * 0.03 * ((0.0f32 - 0.9).powi(2) * 2.0 + (0.1f32 + 0.9).powi(2) * 0.5)
                / 2.0;
        assert!((v - want).abs() < 1e-6, "{v} vs {want}");
    }

    /// With its own α the guidance is scaled by α / mean|Q̃_0| whatever TD3+BC's λ is (0 at
    /// α = 0), and equals the λ-scaled term when λ has that value.
    #[test]
    fn an_own_alpha_scales_the_guidance_without_the_backbones_lambda() {
        let ad = 1;
        let actions = vec![vec![0.5, -0.5]];
        let run = |alpha: Option<f32>, lambda: f32| {
            let mut g =
                Guide::new(actions.clone(), vec![vec![1.0]], ad, 30.0, 3e-3).with_alpha(alpha);
            let mut critic = |a: &[f32]| -> Vec<f32> { a.iter().map(|v| v + 20.0).collect() };
            g.value_and_grad(&[0, 1], &[0.0, 0.0], &[10.0, 30.0], lambda, &mut critic)
        };
        let (off, _) = run(None, 0.0);
        assert_eq!(off, 0.0, "λ = 0 switches TD3+BC-scaled guidance off");
        let (own, grad) = run(Some(2.5), 0.0);
        let (same, grad_same) = run(None, 2.5 / 20.0);
        assert!(own > 0.0);
        assert_eq!((own, grad), (same, grad_same));
    }

    #[test]
    fn source_domains_shift_the_tasks_own_defaults() {
        let kw = CupDomain {
            frame_skip: 1,
            reset_noise: 2.0,
        }
        .kwargs("Hopper-v5")
        .unwrap();
        assert_eq!(kw["frame_skip"], KwValue::Num(5.0));
        assert_eq!(kw["reset_noise_scale"], KwValue::Num(0.01));
        serl_envs::make_with("Hopper-v5", &kw).expect("the domain makes an env");
        let bad = CupDomain {
            frame_skip: -4,
            ..CupDomain::default()
        };
        assert!(bad.kwargs("Hopper-v5").is_err());
    }
}
