//! PPO's log row: one per iteration, CleanRL's namespaced metric names, written as a CSV line
//! (`metrics.csv`) and stored bit for bit in training checkpoints ([`super::train_checkpoint`]).
//! Its own file so that the loop ([`super::ppo`]), its hooks and the checkpoint all read it
//! without importing one another.
use serde::{Deserialize, Serialize};

/// One row of training metrics (CleanRL's namespaced names).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PpoLogRow {
    pub global_step: usize,
    #[serde(rename = "charts/episodic_return")]
    pub episodic_return: Option<f64>,
    #[serde(rename = "charts/episodic_length")]
    pub episodic_length: Option<f64>,
    #[serde(rename = "charts/learning_rate")]
    pub learning_rate: f64,
    #[serde(rename = "charts/SPS")]
    pub sps: f64,
    #[serde(rename = "losses/value_loss")]
    pub value_loss: f32,
    #[serde(rename = "losses/policy_loss")]
    pub policy_loss: f32,
    #[serde(rename = "losses/entropy")]
    pub entropy: f32,
    #[serde(rename = "losses/approx_kl")]
    pub approx_kl: f32,
    #[serde(rename = "losses/clipfrac")]
    pub clipfrac: f32,
    /// Wocar-PPO only: the worst-case Q loss, the SGLD regulariser, ε and κ_wst.
    #[serde(rename = "losses/worst_q_loss")]
    pub worst_q_loss: Option<f32>,
    #[serde(rename = "losses/robust_reg")]
    pub robust_reg: Option<f32>,
    #[serde(rename = "charts/eps")]
    pub eps: Option<f32>,
    #[serde(rename = "charts/kappa_wst")]
    pub kappa_wst: Option<f32>,
}

impl PpoLogRow {
    /// The CSV columns of [`to_csv`](Self::to_csv), CleanRL's names.
    pub const COLUMNS: &[&str] = &[
        "global_step",
        "charts/episodic_return",
        "charts/episodic_length",
        "charts/learning_rate",
        "charts/SPS",
        "losses/value_loss",
        "losses/policy_loss",
        "losses/entropy",
        "losses/approx_kl",
        "losses/clipfrac",
        "losses/worst_q_loss",
        "losses/robust_reg",
        "charts/eps",
        "charts/kappa_wst",
    ];
    /// One CSV line (no newline); missing values are empty cells.
    pub fn to_csv(&self) -> String {
        let v = serde_json::to_value(self).expect("row serialises");
        Self::COLUMNS
            .iter()
            .map(|c| {
                if v[*c].is_null() {
                    String::new()
                } else {
                    v[*c].to_string()
                }
            })
            .collect::<Vec<_>>()
            .join(",")
    }
}

impl PpoLogRow {
    /// The cells as bits (`f32` values widened to `f64`), in [`COLUMNS`](Self::COLUMNS) order: a
    /// checkpoint stores rows so, NaN and ∞ included (JSON has neither).
    pub fn to_bits(&self) -> Vec<Option<u64>> {
        let f = |x: f64| Some(x.to_bits());
        let g = |x: f32| Some(f64::from(x).to_bits());
        let o = |x: Option<f32>| x.map(|v| f64::from(v).to_bits());
        vec![
            Some(self.global_step as u64),
            self.episodic_return.map(f64::to_bits),
            self.episodic_length.map(f64::to_bits),
            f(self.learning_rate),
            f(self.sps),
            g(self.value_loss),
            g(self.policy_loss),
            g(self.entropy),
            g(self.approx_kl),
            g(self.clipfrac),
            o(self.worst_q_loss),
            o(self.robust_reg),
            o(self.eps),
            o(self.kappa_wst),
        ]
    }

    /// The row [`to_bits`](Self::to_bits) wrote; `None` for a malformed one.
    pub fn from_bits(v: &[Option<u64>]) -> Option<PpoLogRow> {
        if v.len() != Self::COLUMNS.len() {
            return None;
        }
        let f = |i: usize| v[i].map(f64::from_bits);
        let g = |i: usize| v[i].map(|b| f64::from_bits(b) as f32);
        Some(PpoLogRow {
            global_step: v[0]? as usize,
            episodic_return: f(1),
            episodic_length: f(2),
            learning_rate: f(3)?,
            sps: f(4)?,
            value_loss: g(5)?,
            policy_loss: g(6)?,
            entropy: g(7)?,
            approx_kl: g(8)?,
            clipfrac: g(9)?,
            worst_q_loss: g(10),
            robust_reg: g(11),
            eps: g(12),
            kappa_wst: g(13),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_rows_with_non_finite_values_round_trip() {
        let row = PpoLogRow {
            global_step: 4096,
            episodic_return: Some(f64::NAN),
            episodic_length: None,
            learning_rate: 3e-4,
            sps: f64::INFINITY,
            value_loss: f32::NAN,
            policy_loss: -0.25,
            entropy: f32::NEG_INFINITY,
            approx_kl: 1e-3,
            clipfrac: 0.1,
            worst_q_loss: Some(f32::NAN),
            robust_reg: None,
            eps: Some(0.075),
            kappa_wst: Some(0.1),
        };
        let json = serde_json::to_string(&row.to_bits()).unwrap();
        let back = PpoLogRow::from_bits(&serde_json::from_str::<Vec<Option<u64>>>(&json).unwrap())
            .unwrap();
        assert_eq!(format!("{row:?}"), format!("{back:?}"));
        assert!(PpoLogRow::from_bits(&[Some(1)]).is_none());
    }
}
