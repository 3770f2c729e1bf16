//! Optimiser-state checkpoints: burn's own optimiser record (Adam's moments and step counts, as
//! burnpack bytes) behind our header — `SERLOPT\0`, a little-endian u32 header length, a JSON header
//! (format version, kind, and the parameter ids the state belongs to, in the module's order).
//!
//! burn keys optimiser state by parameter id, and a network loaded from an [`super::checkpoint`]
//! file gets fresh ids; [`Mlp::with_param_ids`] gives it back the ids saved here, so that a run
//! resumed from (network, optimiser) files takes exactly the steps it would have taken.
use super::mlp::Mlp;
use crate::error::{AlgoError, Result};
use burn::module::{Param, ParamId};
use burn::optim::ModuleOptimizer;
use serde::{Deserialize, Serialize};
use std::io::Write;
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
    let tmp = path.with_extension("partial");
    let io = |e: std::io::Error| err(e.to_string());
    {
        let mut f = std::io::BufWriter::new(std::fs::File::create(&tmp).map_err(io)?);
        f.write_all(MAGIC).map_err(io)?;
        f.write_all(&(header.len() as u32).to_le_bytes())
            .map_err(io)?;
        f.write_all(&header).map_err(io)?;
        f.write_all(&record).map_err(io)?;
        f.flush().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)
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
