pub fn probe() -> usize {
    let dir = std::env::var("SERL_MUJOCO_HOME").unwrap_or_default();
    let m = mujoco_rs::prelude::MjModel::from_xml(format!("{dir}/assets/hopper.xml")).unwrap();
    m.ffi().nq as usize
}
#[cfg(test)]
mod t { #[test] fn p() { assert_eq!(super::probe(), 6); } }
