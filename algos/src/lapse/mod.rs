//! Lapse (the paper's §3): reconstruction g_n (Eq. 1–3), the offline adaptive policy (Eq. 6–7, 41),
//! the adaptive weight κ (Eq. 9) and the recursive ensemble with pruning (Eq. 8, appendix D.3).
//! One file per component.
pub mod reconstruction;
