//! Versioned MLP checkpoints: `SERLMLP\0`, a little-endian u32 header length, a JSON header
//! (format version, what the network is, its config and every tensor's shape), then the f32
//! weights in order. Loading checks every part against what the caller expects, so a file of
//! another network, shape or version is refused with a message that says which — never loaded
//! into the wrong slots.
use super::mlp::{Mlp, MlpConfig};
use crate::error::{AlgoError, Result};
use burn::tensor::Device;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

const MAGIC: &[u8; 8] = b"SERLMLP\0";
pub const VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct Header {
    version: u32,
    /// What the network is for, e.g. `ppo/policy_mean`.
    kind: String,
    config: MlpConfig,
    /// `[in, out]` per layer.
    shapes: Vec<[usize; 2]>,
}

/// Splits a framed file — `magic`, a little-endian u32 header length, the header, the body — into
/// (header, body); `what` names the kind of checkpoint in the error.
pub(crate) fn read_framed<'a>(
    bytes: &'a [u8],
    magic: &[u8; 8],
    what: &str,
) -> std::result::Result<(&'a [u8], &'a [u8]), String> {
    if bytes.len() < 12 || &bytes[..8] != magic {
        return Err(format!(
            "not a serl-bench {what} checkpoint (bad magic bytes)"
        ));
    }
    let hlen = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes")) as usize;
    let header = bytes
        .get(12..12 + hlen)
        .ok_or_else(|| "truncated header".to_string())?;
    Ok((header, &bytes[12 + hlen..]))
}

/// Writes a framed file (see [`read_framed`]): `magic`, the header's length, `header`, `body`, to a
/// temporary file first, then renamed, so an interrupted save never leaves half a file behind.
pub(crate) fn write_framed(path: &Path, magic: &[u8; 8], header: &[u8], body: &[u8]) -> Result<()> {
    let err = |e: std::io::Error| AlgoError::Checkpoint {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let tmp = path.with_extension("partial");
    {
        let mut f = std::io::BufWriter::new(std::fs::File::create(&tmp).map_err(err)?);
        f.write_all(magic).map_err(err)?;
        f.write_all(&(header.len() as u32).to_le_bytes())
            .map_err(err)?;
        f.write_all(header).map_err(err)?;
        f.write_all(body).map_err(err)?;
        f.flush().map_err(err)?;
    }
    std::fs::rename(&tmp, path).map_err(err)
}

/// Writes `mlp` (built from `config`) as `kind`. Written to a temporary file first, then renamed,
/// so an interrupted save never leaves a half-written checkpoint behind.
pub fn save_mlp(path: &Path, kind: &str, config: &MlpConfig, mlp: &Mlp) -> Result<()> {
    let weights = mlp.weights();
    let sizes = mlp.sizes();
    let shapes: Vec<[usize; 2]> = sizes.windows(2).map(|w| [w[0], w[1]]).collect();
    let header = Header {
        version: VERSION,
        kind: kind.to_string(),
        config: config.clone(),
        shapes,
    };
    let json = serde_json::to_vec(&header).expect("header serialises");
    let body: Vec<u8> = weights
        .iter()
        .flat_map(|(w, b)| w.iter().chain(b))
        .flat_map(|v| v.to_le_bytes())
        .collect();
    write_framed(path, MAGIC, &json, &body)
}

/// Reads a checkpoint written by [`save_mlp`], refusing one whose version, kind or shapes differ
/// from `kind` and `expected`.
pub fn load_mlp(path: &Path, kind: &str, expected: &MlpConfig, device: &Device) -> Result<Mlp> {
    let bad = |message: String| AlgoError::Checkpoint {
        path: path.display().to_string(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let (body, data) = read_framed(&bytes, MAGIC, "network").map_err(bad)?;
    let header: Header =
        serde_json::from_slice(body).map_err(|e| bad(format!("corrupt header: {e}")))?;
    if header.version != VERSION {
        return Err(bad(format!(
            "format version {}, this build reads version {VERSION}",
            header.version
        )));
    }
    if header.kind != kind {
        return Err(bad(format!(
            "holds a `{}` network, expected `{kind}`",
            header.kind
        )));
    }
    let show = |c: &MlpConfig| {
        format!(
            "{} {:?}",
            c.sizes
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join("-"),
            c.activation
        )
    };
    if header.config.sizes != expected.sizes || header.config.activation != expected.activation {
        return Err(bad(format!(
            "holds a {} network, this run expects {}",
            show(&header.config),
            show(expected)
        )));
    }
    let want: Vec<[usize; 2]> = expected.sizes.windows(2).map(|w| [w[0], w[1]]).collect();
    if header.shapes != want {
        return Err(bad(format!(
            "tensor shapes {:?} disagree with the config {:?}",
            header.shapes, want
        )));
    }
    let n_floats: usize = want.iter().map(|[i, o]| i * o + o).sum();
    if data.len() != 4 * n_floats {
        return Err(bad(format!(
            "{} weight bytes, the header announces {} (truncated or corrupt file)",
            data.len(),
            4 * n_floats
        )));
    }
    let floats: Vec<f32> = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    if floats.iter().any(|v| !v.is_finite()) {
        return Err(bad("holds non-finite weights".into()));
    }
    let mut at = 0;
    let layers: Vec<(Vec<f32>, Vec<f32>)> = want
        .iter()
        .map(|[i, o]| {
            let w = floats[at..at + i * o].to_vec();
            let b = floats[at + i * o..at + i * o + o].to_vec();
            at += i * o + o;
            (w, b)
        })
        .collect();
    let mlp = Mlp::from_weights(&expected.sizes, expected.activation, layers, device);
    Ok(mlp)
}

/// A saved policy folder: `actor.mlp` and `policy.json` — a format tag, the actor's config and
/// the policy's own fields (log-std, statistics, …). Writes both into `dir`.
pub fn save_policy_dir(
    dir: &Path,
    kind: &str,
    format: &str,
    config: &MlpConfig,
    actor: &Mlp,
    fields: serde_json::Value,
) -> Result<()> {
    let err = |e: std::io::Error| AlgoError::Checkpoint {
        path: dir.display().to_string(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(err)?;
    save_mlp(&dir.join("actor.mlp"), kind, config, actor)?;
    let mut meta = serde_json::json!({"format": format, "actor": config});
    if let (Some(m), serde_json::Value::Object(f)) = (meta.as_object_mut(), fields) {
        m.extend(f);
    }
    std::fs::write(
        dir.join("policy.json"),
        serde_json::to_string_pretty(&meta).expect("json"),
    )
    .map_err(err)
}

/// A policy folder read by [`load_policy_dir`]: its actor and `policy.json`.
pub struct PolicyDir {
    pub actor: Mlp,
    pub config: MlpConfig,
    meta: serde_json::Value,
    file: std::path::PathBuf,
}

impl PolicyDir {
    /// A field of `policy.json`.
    pub fn field<T: serde::de::DeserializeOwned>(&self, key: &str) -> Result<T> {
        serde_json::from_value(self.meta[key].clone())
            .map_err(|e| self.error(format!("field `{key}`: {e}")))
    }
    /// An error naming `policy.json`.
    pub fn error(&self, message: String) -> AlgoError {
        AlgoError::Checkpoint {
            path: self.file.display().to_string(),
            message,
        }
    }
}

/// Reads a folder written by [`save_policy_dir`], checking the format tag and that the actor maps
/// `obs_dim` observations to `act_dim` actions.
pub fn load_policy_dir(
    dir: &Path,
    kind: &str,
    format: &str,
    obs_dim: usize,
    act_dim: usize,
    device: &Device,
) -> Result<PolicyDir> {
    let file = dir.join("policy.json");
    let bad = |m: String| AlgoError::Checkpoint {
        path: file.display().to_string(),
        message: m,
    };
    let text = std::fs::read_to_string(&file).map_err(|e| bad(format!("cannot read: {e}")))?;
    let meta: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("corrupt: {e}")))?;
    if meta["format"] != format {
        return Err(bad(format!("format {}, expected {format}", meta["format"])));
    }
    let config: MlpConfig =
        serde_json::from_value(meta["actor"].clone()).map_err(|e| bad(e.to_string()))?;
    if config.sizes.first() != Some(&obs_dim) || config.sizes.last() != Some(&act_dim) {
        return Err(bad(format!(
            "policy for {} observations and {} actions, this env has {obs_dim} and {act_dim}",
            config.sizes.first().unwrap_or(&0),
            config.sizes.last().unwrap_or(&0)
        )));
    }
    let actor = load_mlp(&dir.join("actor.mlp"), kind, &config, device)?;
    Ok(PolicyDir {
        actor,
        config,
        meta,
        file,
    })
}
