//! The options schema of the algorithms' configs: every typed config struct that users may set
//! from a run config (`[lapse]`, `[offline]`, `[pretrain]`, …) implements [`Options`], which
//! documents each key (its path, type and one line of help) and checks a deserialised value
//! before any work is spent. The struct is the schema, as burn's `#[derive(Config)]` is: the
//! key list comes from [`Options::help`], the defaults from `Default`, validation from
//! [`Options::validate`]. The zoo uses it to refuse unknown keys with a suggestion, to print
//! `serl-bench describe ALGO`, and to refuse invalid values such as a zero-width layer before π_0
//! is trained.
use crate::backbones::behaviour_cloning::BcConfig;
use crate::backbones::td3_bc::Td3BcConfig;
use crate::baselines::cup::CupConfig;
use crate::baselines::fpt::FptConfig;
use crate::baselines::lusr::LusrConfig;
use crate::baselines::pad::PadConfig;
use crate::baselines::rl_gan::RlGanConfig;
use crate::lapse::LapseConfig;
use crate::lapse::reconstruction::ReconConfig;
use crate::pi0::PretrainConfig;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// One documented key of a config section.
#[derive(Clone, Debug, PartialEq)]
pub struct OptionHelp {
    /// Path inside the section, e.g. `recon.iterations`.
    pub key: String,
    /// `integer`, `float`, `bool`, `string`, `[integer]`, `float or unset`, …
    pub kind: &'static str,
    pub help: &'static str,
}

impl OptionHelp {
    pub fn new(key: &str, kind: &'static str, help: &'static str) -> Self {
        Self {
            key: key.to_string(),
            kind,
            help,
        }
    }
}

/// A config section users may set. Implementations list every key their serialised `Default`
/// has (and optional keys it leaves out); `tests` check the two agree.
pub trait Options: Serialize + DeserializeOwned + Default {
    fn help() -> Vec<OptionHelp>;
    /// Checks values that deserialise but cannot work (a zero-width layer, zero iterations, …).
    fn validate(&self) -> Result<(), String> {
        Ok(())
    }
}

/// `sub`'s keys under `prefix.`.
pub fn nested(prefix: &str, sub: Vec<OptionHelp>) -> Vec<OptionHelp> {
    sub.into_iter()
        .map(|o| OptionHelp {
            key: format!("{prefix}.{}", o.key),
            ..o
        })
        .collect()
}

/// Errors unless every width of a hidden-layer list is ≥ 1.
pub fn check_hidden(key: &str, hidden: &[usize]) -> Result<(), String> {
    if hidden.contains(&0) {
        return Err(format!(
            "{key} = {hidden:?}: every hidden layer needs at least one unit"
        ));
    }
    Ok(())
}

/// Errors unless `v` is ≥ 1.
pub fn check_positive(key: &str, v: usize) -> Result<(), String> {
    if v == 0 {
        return Err(format!("{key} must be ≥ 1, got 0"));
    }
    Ok(())
}

/// Errors unless `v` is finite and > 0.
pub fn check_rate(key: &str, v: f64) -> Result<(), String> {
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("{key} must be a positive number, got {v}"));
    }
    Ok(())
}

impl Options for Td3BcConfig {
    fn help() -> Vec<OptionHelp> {
        vec![
            OptionHelp::new("iterations", "integer", "gradient steps of the critics"),
            OptionHelp::new("batch_size", "integer", "transitions per minibatch"),
            OptionHelp::new("gamma", "float", "discount γ"),
            OptionHelp::new("tau", "float", "target-network update rate τ_TD3"),
            OptionHelp::new("policy_noise", "float", "target policy smoothing noise σ"),
            OptionHelp::new("noise_clip", "float", "clip of the target smoothing noise"),
            OptionHelp::new("policy_freq", "integer", "critic steps per actor step"),
            OptionHelp::new(
                "alpha",
                "float",
                "α of TD3+BC (Lapse replaces it by β_{n+1})",
            ),
            OptionHelp::new("learning_rate", "float", "Adam's learning rate"),
            OptionHelp::new("hidden", "[integer]", "hidden widths of actor and critics"),
            OptionHelp::new(
                "smoothing_weight",
                "float",
                "weight of the smoothing term (Eq. 41)",
            ),
            OptionHelp::new(
                "smoothing_eps",
                "float",
                "ε of the smoothing perturbations, × mean |s|",
            ),
            OptionHelp::new(
                "smoothing_samples",
                "integer",
                "perturbations per state (Eq. 41)",
            ),
            OptionHelp::new(
                "smoothing_batch",
                "integer",
                "states per batch the smoothing term sees",
            ),
            OptionHelp::new(
                "clip_actions",
                "bool",
                "learn from clip(a) instead of D_n's raw actions",
            ),
            OptionHelp::new("seed", "integer", "set per stage by the protocol"),
        ]
    }
    fn validate(&self) -> Result<(), String> {
        check_positive("iterations", self.iterations)?;
        check_positive("batch_size", self.batch_size)?;
        check_positive("policy_freq", self.policy_freq)?;
        check_hidden("hidden", &self.hidden)?;
        check_rate("learning_rate", self.learning_rate)?;
        if self.smoothing_weight > 0.0 {
            check_positive("smoothing_samples", self.smoothing_samples)?;
            check_positive("smoothing_batch", self.smoothing_batch)?;
        }
        Ok(())
    }
}

impl Options for ReconConfig {
    fn help() -> Vec<OptionHelp> {
        vec![
            OptionHelp::new(
                "iterations",
                "integer",
                "T_recon: discriminator + generator steps",
            ),
            OptionHelp::new("batch_size", "integer", "pairs per minibatch"),
            OptionHelp::new(
                "learning_rate",
                "float",
                "Adam's learning rate (both networks)",
            ),
            OptionHelp::new("lambda", "float", "λ of Eq. 3"),
            OptionHelp::new(
                "p",
                "integer",
                "p of Eq. 2: 2 (squared) or 1 (absolute error)",
            ),
            OptionHelp::new(
                "hidden",
                "[integer]",
                "hidden widths of generator and discriminator",
            ),
            OptionHelp::new(
                "adversarial",
                "bool",
                "false: g_n on λ·L_p alone (no discriminator)",
            ),
            OptionHelp::new(
                "linear_skip",
                "bool",
                "g_n = least-squares linear map + the cGAN on its residual (ours)",
            ),
            OptionHelp::new(
                "linear_ridge",
                "float",
                "ridge of the linear part, per row in standardised units",
            ),
            OptionHelp::new("seed", "integer", "set per stage by the protocol"),
        ]
    }
    fn validate(&self) -> Result<(), String> {
        check_positive("iterations", self.iterations)?;
        check_positive("batch_size", self.batch_size)?;
        check_hidden("hidden", &self.hidden)?;
        check_rate("learning_rate", self.learning_rate)?;
        if !(self.p == 1 || self.p == 2) {
            return Err(format!("p must be 1 or 2, got {}", self.p));
        }
        Ok(())
    }
}

impl Options for PretrainConfig {
    fn help() -> Vec<OptionHelp> {
        vec![
            OptionHelp::new(
                "algo",
                "string",
                "`wocar-ppo` (the paper, Eq. 5) or `ppo` (--no-robust)",
            ),
            OptionHelp::new(
                "steps",
                "integer",
                "environment steps of π_0's training in M_0",
            ),
            OptionHelp::new("num_steps", "integer", "steps per rollout"),
            OptionHelp::new("num_minibatches", "integer", "minibatches per rollout"),
            OptionHelp::new("update_epochs", "integer", "epochs over each rollout"),
        ]
    }
    fn validate(&self) -> Result<(), String> {
        if !matches!(self.algo.as_str(), "wocar-ppo" | "ppo") {
            return Err(format!("algo `{}`: expected wocar-ppo or ppo", self.algo));
        }
        check_positive("steps", self.steps)?;
        check_positive("num_steps", self.num_steps)?;
        check_positive("num_minibatches", self.num_minibatches)?;
        check_positive("update_epochs", self.update_epochs)?;
        if !self.num_steps.is_multiple_of(self.num_minibatches) || self.num_steps > self.steps {
            return Err(format!(
                "num_steps = {} must be a multiple of num_minibatches = {} and at most steps = {}",
                self.num_steps, self.num_minibatches, self.steps
            ));
        }
        Ok(())
    }
}

impl Options for LapseConfig {
    fn help() -> Vec<OptionHelp> {
        let mut v = vec![
            OptionHelp::new(
                "beta_max",
                "float",
                "β_max of β_{n+1} = β_max(1 − e^{−τn}) (Eq. 7)",
            ),
            OptionHelp::new("tau_adapt", "float", "τ of the β schedule (Eq. 7)"),
            OptionHelp::new(
                "divergence",
                "string",
                "Eq. 9's D: `kl` (paper) or `action-mse` (code)",
            ),
            OptionHelp::new(
                "prune_threshold",
                "float",
                "prune members with weight below it (D.3)",
            ),
            OptionHelp::new(
                "no_recon",
                "bool",
                "ablation: no reconstruction path (κ = 0)",
            ),
            OptionHelp::new("no_offline", "bool", "ablation: no offline policy (κ = 1)"),
            OptionHelp::new(
                "fixed_kappa",
                "float or unset",
                "ablation: κ fixed instead of Eq. 9",
            ),
            OptionHelp::new(
                "kappa_holdout",
                "integer",
                "trajectories of D_n held out for κ only",
            ),
            OptionHelp::new("kappa_executed", "bool", "κ on clipped (executed) actions"),
            OptionHelp::new(
                "kappa_refit",
                "bool",
                "after κ, retrain g_n and π^off on all of D_n (with kappa_holdout)",
            ),
            OptionHelp::new(
                "blend",
                "string",
                "members' actions: `mean` (Eq. 8), `mode` (heaviest member) or `switch` (κ ≥ ½)",
            ),
            OptionHelp::new(
                "copies",
                "integer",
                "trainings of g_n and π^off per stage, averaged (1 = paper)",
            ),
        ];
        v.extend(nested("recon", ReconConfig::help()));
        v.extend(nested("offline", Td3BcConfig::help()));
        v
    }
    fn validate(&self) -> Result<(), String> {
        LapseConfig::validate(self).map_err(|e| e.to_string())?;
        self.recon.validate().map_err(|e| format!("recon.{e}"))?;
        Options::validate(&self.offline).map_err(|e| format!("offline.{e}"))
    }
}

impl Options for BcConfig {
    fn help() -> Vec<OptionHelp> {
        vec![
            OptionHelp::new(
                "iterations",
                "integer",
                "gradient steps of behaviour cloning",
            ),
            OptionHelp::new("batch_size", "integer", "states per minibatch"),
            OptionHelp::new("learning_rate", "float", "Adam's learning rate"),
            OptionHelp::new("hidden", "[integer]", "hidden widths of the cloned actor"),
            OptionHelp::new("seed", "integer", "set per stage by the protocol"),
        ]
    }
    fn validate(&self) -> Result<(), String> {
        check_positive("iterations", self.iterations)?;
        check_positive("batch_size", self.batch_size)?;
        check_hidden("hidden", &self.hidden)?;
        check_rate("learning_rate", self.learning_rate)
    }
}

impl Options for RlGanConfig {
    fn help() -> Vec<OptionHelp> {
        nested("translation", ReconConfig::help())
    }
    fn validate(&self) -> Result<(), String> {
        self.translation
            .validate()
            .map_err(|e| format!("translation.{e}"))
    }
}

impl Options for FptConfig {
    fn help() -> Vec<OptionHelp> {
        let mut v = nested("translation", ReconConfig::help());
        v.extend(nested("clone", BcConfig::help()));
        v
    }
    fn validate(&self) -> Result<(), String> {
        self.translation
            .validate()
            .map_err(|e| format!("translation.{e}"))?;
        self.clone.validate().map_err(|e| format!("clone.{e}"))
    }
}

impl Options for PadConfig {
    fn help() -> Vec<OptionHelp> {
        vec![
            OptionHelp::new(
                "ss_weight",
                "float",
                "weight of L_SS beside PPO's loss in M_0 (Eq. 31)",
            ),
            OptionHelp::new(
                "ss_hidden",
                "[integer]",
                "hidden widths of the inverse-dynamics head π_s",
            ),
            OptionHelp::new(
                "ss_learning_rate",
                "float",
                "π_s's Adam learning rate in M_0",
            ),
            OptionHelp::new("iterations", "integer", "encoder steps on L_SS per stage"),
            OptionHelp::new("batch_size", "integer", "transitions per minibatch"),
            OptionHelp::new(
                "learning_rate",
                "float",
                "the encoder's Adam learning rate per stage",
            ),
        ]
    }
    fn validate(&self) -> Result<(), String> {
        if !(self.ss_weight.is_finite() && self.ss_weight >= 0.0) {
            return Err(format!(
                "ss_weight must be finite and ≥ 0, got {}",
                self.ss_weight
            ));
        }
        check_hidden("ss_hidden", &self.ss_hidden)?;
        check_rate("ss_learning_rate", self.ss_learning_rate)?;
        check_positive("iterations", self.iterations)?;
        check_positive("batch_size", self.batch_size)?;
        check_rate("learning_rate", self.learning_rate)
    }
}

impl Options for LusrConfig {
    fn help() -> Vec<OptionHelp> {
        let mut v = vec![
            OptionHelp::new(
                "content_dim",
                "integer",
                "size of the domain-general content code",
            ),
            OptionHelp::new(
                "class_dim",
                "integer",
                "size of the domain-specific class code",
            ),
            OptionHelp::new(
                "hidden",
                "[integer]",
                "hidden widths of encoders and decoders",
            ),
            OptionHelp::new(
                "beta",
                "float",
                "β on the forward loss's KL term (LUSR: 10)",
            ),
            OptionHelp::new(
                "cycle_weight",
                "float",
                "weight of the backward (cycle) loss",
            ),
            OptionHelp::new("iterations", "integer", "representation steps per stage"),
            OptionHelp::new("batch_size", "integer", "pairs per minibatch"),
            OptionHelp::new(
                "learning_rate",
                "float",
                "Adam's learning rate (representation)",
            ),
        ];
        v.extend(nested("policy", Td3BcConfig::help()));
        v
    }
    fn validate(&self) -> Result<(), String> {
        check_positive("content_dim", self.content_dim)?;
        check_positive("class_dim", self.class_dim)?;
        check_hidden("hidden", &self.hidden)?;
        check_positive("iterations", self.iterations)?;
        check_positive("batch_size", self.batch_size)?;
        check_rate("learning_rate", self.learning_rate)?;
        if !(self.beta.is_finite()
            && self.beta >= 0.0
            && self.cycle_weight.is_finite()
            && self.cycle_weight >= 0.0)
        {
            return Err("beta and cycle_weight must be finite and ≥ 0".into());
        }
        Options::validate(&self.policy).map_err(|e| format!("policy.{e}"))
    }
}

impl Options for CupConfig {
    fn help() -> Vec<OptionHelp> {
        let mut v = nested("offline", Td3BcConfig::help());
        v.extend(nested("source_pretrain", PretrainConfig::help()));
        v.extend([
            OptionHelp::new("beta", "float", "β: weight of CUP's KL term (CUP: 30)"),
            OptionHelp::new(
                "max_improvement",
                "float",
                "ε of the guidance weight cap w ≤ ε|Q̃_0| (CUP: 3e-3)",
            ),
            OptionHelp::new(
                "adapted_std",
                "float",
                "σ of an adapted policy in the KL, × max action",
            ),
            OptionHelp::new(
                "guide_alpha",
                "float",
                "α of the guidance's own λ_g = α / mean|Q| (2.5: TD3+BC's λ at offline.alpha = 2.5)",
            ),
            OptionHelp::new(
                "sources",
                "[table]",
                "source domains: {frame_skip = offset, reset_noise = factor} each",
            ),
        ]);
        v
    }
    fn validate(&self) -> Result<(), String> {
        self.offline
            .validate()
            .map_err(|e| format!("offline.{e}"))?;
        self.source_pretrain
            .validate()
            .map_err(|e| format!("source_pretrain.{e}"))?;
        check_rate("adapted_std", self.adapted_std as f64)?;
        let ok = |v: f32| v.is_finite() && v >= 0.0;
        if !(ok(self.beta) && ok(self.max_improvement) && ok(self.guide_alpha)) {
            return Err("beta, max_improvement and guide_alpha must be finite and ≥ 0".into());
        }
        if let Some(d) = self
            .sources
            .iter()
            .find(|d| !(d.reset_noise.is_finite() && d.reset_noise > 0.0))
        {
            return Err(format!(
                "sources: reset_noise must be > 0, got {}",
                d.reset_noise
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Leaf key paths of a serialised default.
    fn leaves(v: &toml::Value, prefix: &str, out: &mut Vec<String>) {
        match v.as_table() {
            Some(t) => {
                for (k, v) in t {
                    leaves(v, &format!("{prefix}{k}."), out);
                }
            }
            None => out.push(prefix.trim_end_matches('.').to_string()),
        }
    }

    /// Every key the default serialises is documented, and every documented key either is one
    /// of them or is optional ("or unset").
    fn complete<T: Options>() {
        let mut keys = Vec::new();
        leaves(&toml::Value::try_from(T::default()).unwrap(), "", &mut keys);
        let help = T::help();
        for k in &keys {
            assert!(help.iter().any(|o| &o.key == k), "`{k}` has no help entry");
        }
        for o in &help {
            assert!(
                keys.contains(&o.key) || o.kind.ends_with("or unset"),
                "help for `{}`, which the config does not have",
                o.key
            );
        }
        assert!(T::default().validate().is_ok());
    }

    #[test]
    fn every_key_is_documented() {
        complete::<Td3BcConfig>();
        complete::<ReconConfig>();
        complete::<LapseConfig>();
        complete::<PretrainConfig>();
        complete::<BcConfig>();
        complete::<CupConfig>();
        complete::<RlGanConfig>();
        complete::<FptConfig>();
        complete::<PadConfig>();
        complete::<LusrConfig>();
    }

    #[test]
    fn invalid_values_are_refused() {
        let bad = Td3BcConfig {
            hidden: vec![64, 0],
            ..Td3BcConfig::default()
        };
        assert!(bad.validate().unwrap_err().contains("hidden = [64, 0]"));
        let mut l = LapseConfig::default();
        l.offline.hidden = vec![0];
        assert!(
            Options::validate(&l)
                .unwrap_err()
                .starts_with("offline.hidden")
        );
        l = LapseConfig::default();
        l.recon.p = 3;
        assert!(
            Options::validate(&l)
                .unwrap_err()
                .contains("p must be 1 or 2")
        );
        l = LapseConfig::default();
        l.recon.learning_rate = f64::NAN;
        assert!(Options::validate(&l).is_err());
    }
}
