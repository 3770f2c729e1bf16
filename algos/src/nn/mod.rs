//! Networks on burn 0.22 (flex backend) with run-time sizes: observation sizes change with every
//! state evolution, so every size is a value, never a type.
//!
//! - [`mlp`]: the MLP builder (sizes, activation, orthogonal or default init, output gain);
//! - [`conv`]: convolutional Q-networks on plain buffers, with IBP and its backward pass (DQN,
//!   RADIAL-DQN);
//! - [`direct_conv`]: a 16-channel convolution's forward pass without im2col (the same bits, faster);
//! - [`input_grad`]: a layer's input gradient ∂L/∂z·Wᵀ for a few rows without gemm's copy of W (the same bits);
//! - [`dense`]: the same networks on plain buffers with hand-written backpropagation (hot loops);
//! - [`fingerprint`]: a hash of this machine's arithmetic on those paths (which machines reproduce each
//!   other's runs bit for bit);
//! - [`ibp`]: interval bound propagation through Linear/ReLU/Tanh layers (Gowal et al. 2018), used
//!   by Wocar-PPO and RADIAL;
//! - [`checkpoint`]: save/load of MLP weights, stamped with a format version and the shapes expected;
//! - [`optim_state`]: save/load of optimiser states (burn records, and the plain-buffer engine's
//!   Adam, behind a versioned header);
//! - [`weight_average`]: the uniform mean of several networks' weights (SWA's average).
pub mod checkpoint;
pub mod conv;
pub mod dense;
pub mod direct_conv;
pub mod fingerprint;
pub mod ibp;
pub mod input_grad;
pub mod mlp;
pub mod optim_state;
pub mod weight_average;

pub use checkpoint::{PolicyDir, load_mlp, load_policy_dir, save_mlp, save_policy_dir};
pub use dense::{Adam, Dense, Tape, clip_grad_norm};
pub use fingerprint::{arithmetic_fingerprint, arithmetic_fingerprint_hex};
pub use ibp::{Bounds, ibp_bounds};
pub use mlp::{Activation, Init, Mlp, MlpConfig};
pub use optim_state::{load_adam, load_optimizer, save_adam, save_optimizer};

/// The CPU device (burn's flex backend). Learning uses `device().autodiff()`.
pub fn device() -> burn::tensor::Device {
    burn::tensor::Device::flex()
}
