//! Optimiser-state checkpoints: burn's own optimiser record (Adam's moments and step counts, as
//! burnpack bytes) behind our header — `SERLOPT\0`, a little-endian u32 header length, a JSON header
//! (format version, kind, and the parameter ids the state belongs to, in the module's order).
//!
//! burn keys optimiser state by parameter id, and a network loaded from an [`super::checkpoint`]
//! file gets fresh ids; [`Mlp::with_param_ids`] gives it back the ids saved here, so that a run
//! resumed from (network, optimiser) files takes exactly the steps it would have taken.
use super::dense::Adam;
use super::mlp::Mlp;
use crate::error::{AlgoError, Result};
use burn::module::{Param, ParamId};
use burn::optim::ModuleOptimizer;
use serde::{Deserialize, Serialize};
use std::path::Path;

const MAGIC: &[u8; 8] = b"SERLOPT\0";
pub const OPTIM_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct Header {
    version: u32,
    kind: String,
    param_ids: Vec<u64>,
}

impl Mlp {
    /// The ids of the parameters, weight then bias per layer.
    pub fn param_ids(&self) -> Vec<u64> {
        self.layers
            .iter()
            .flat_map(|l| {
                std::iter::once(l.weight.id.val()).chain(l.bias.as_ref().map(|b| b.id.val()))
            })
            .collect()
    }
    /// The same network with the given parameter ids (from [`load_optimizer`]).
    pub fn with_param_ids(mut self, ids: &[u64]) -> Result<Mlp> {
        if ids.len() != self.param_ids().len() {
            return Err(AlgoError::Invalid(format!(
                "{} parameter ids for a network with {} parameters",
                ids.len(),
                self.param_ids().len()
            )));
        }
        let mut it = ids.iter();
        for l in &mut self.layers {
            let w = l.weight.val();
            l.weight = Param::initialized(ParamId::from(*it.next().expect("counted")), w);
            if let Some(b) = &l.bias {
                let v = b.val();
                l.bias = Some(Param::initialized(
                    ParamId::from(*it.next().expect("counted")),
                    v,
                ));
            }
        }
        Ok(self)
    }
}

/// Writes the state of `optimizer`, which steps the parameters `param_ids`, as `kind`.
pub fn save_optimizer(
    path: &Path,
    kind: &str,
    optimizer: &ModuleOptimizer,
    param_ids: &[u64],
) -> Result<()> {
    let err = |m: String| AlgoError::Checkpoint {
        path: path.display().to_string(),
        message: m,
    };
    let record = optimizer
        .into_bytes()
        .map_err(|e| err(format!("cannot encode the optimiser state: {e:?}")))?;
    let header = serde_json::to_vec(&Header {
        version: OPTIM_VERSION,
        kind: kind.to_string(),
        param_ids: param_ids.to_vec(),
    })
    .expect("header serialises");
    super::checkpoint::write_framed(path, MAGIC, &header, &record)
}

/// Reads a state written by [`save_optimizer`] into `optimizer` (a fresh one of the same kind and
/// settings); returns it with the parameter ids to give the network ([`Mlp::with_param_ids`]).
/// `expected_params` is the number of parameters of the network it will step.
pub fn load_optimizer(
    path: &Path,
    kind: &str,
    optimizer: ModuleOptimizer,
    expected_params: usize,
) -> Result<(ModuleOptimizer, Vec<u64>)> {
    let bad = |m: String| AlgoError::Checkpoint {
        path: path.display().to_string(),
        message: m,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let (body, record) = super::checkpoint::read_framed(&bytes, MAGIC, "optimiser").map_err(bad)?;
    let header: Header =
        serde_json::from_slice(body).map_err(|e| bad(format!("corrupt header: {e}")))?;
    if header.version != OPTIM_VERSION {
        return Err(bad(format!(
            "format version {}, this build reads version {OPTIM_VERSION}",
            header.version
        )));
    }
    if header.kind != kind {
        return Err(bad(format!(
            "holds the optimiser of `{}`, expected `{kind}`",
            header.kind
        )));
    }
    if header.param_ids.len() != expected_params {
        return Err(bad(format!(
            "state for {} parameters, the network has {expected_params}",
            header.param_ids.len()
        )));
    }
    let record = record.to_vec();
    let opt = optimizer
        .from_bytes(burn::tensor::Bytes::from_bytes_vec(record))
        .map_err(|e| bad(format!("corrupt optimiser state: {e:?}")))?;
    Ok((opt, header.param_ids))
}

const ADAM_MAGIC: &[u8; 8] = b"SERLADM\0";
pub const ADAM_VERSION: u32 = 1;

/// The header of a [`Adam`] state file; the body is every first moment, then every second
/// moment, little-endian f32, tensor by tensor.
#[derive(Serialize, Deserialize)]
struct AdamHeader {
    version: u32,
    kind: String,
    time: i32,
    beta_1: f32,
    beta_2: f32,
    epsilon: f32,
    /// Length of every parameter tensor, in the order stepped.
    lengths: Vec<usize>,
}

/// Writes the state of an [`Adam`] of the plain-buffer engine ([`super::dense`]) as `kind`.
pub fn save_adam(path: &Path, kind: &str, adam: &Adam) -> Result<()> {
    let header = serde_json::to_vec(&AdamHeader {
        version: ADAM_VERSION,
        kind: kind.to_string(),
        time: adam.time,
        beta_1: adam.beta_1,
        beta_2: adam.beta_2,
        epsilon: adam.epsilon,
        lengths: adam.lengths(),
    })
    .expect("header serialises");
    let body: Vec<u8> = adam
        .m
        .iter()
        .chain(&adam.v)
        .flatten()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    super::checkpoint::write_framed(path, ADAM_MAGIC, &header, &body)
}

/// Reads a state written by [`save_adam`], refusing one of another kind, version or parameter
/// shapes than `lengths` (the tensors it will step).
pub fn load_adam(path: &Path, kind: &str, lengths: &[usize]) -> Result<Adam> {
    let bad = |m: String| AlgoError::Checkpoint {
        path: path.display().to_string(),
        message: m,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let (body, data) =
        super::checkpoint::read_framed(&bytes, ADAM_MAGIC, "Adam state").map_err(bad)?;
    let h: AdamHeader =
        serde_json::from_slice(body).map_err(|e| bad(format!("corrupt header: {e}")))?;
    if h.version != ADAM_VERSION {
        return Err(bad(format!(
            "format version {}, this build reads version {ADAM_VERSION}",
            h.version
        )));
    }
    if h.kind != kind {
        return Err(bad(format!(
            "holds the optimiser of `{}`, expected `{kind}`",
            h.kind
        )));
    }
    if h.lengths != lengths {
        return Err(bad(format!(
            "state for tensors of lengths {:?}, the networks have {lengths:?}",
            h.lengths
        )));
    }
    let total: usize = lengths.iter().sum();
    if data.len() != 2 * total * 4 {
        return Err(bad(format!(
            "{} bytes of moments, expected {}",
            data.len(),
            2 * total * 4
        )));
    }
    let mut values = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")));
    let mut take = || -> Vec<Vec<f32>> {
        lengths
            .iter()
            .map(|&n| values.by_ref().take(n).collect())
            .collect()
    };
    let (m, v) = (take(), take());
    Ok(Adam {
        beta_1: h.beta_1,
        beta_2: h.beta_2,
        epsilon: h.epsilon,
        time: h.time,
        m,
        v,
    })
}
