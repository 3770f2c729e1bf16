//! Run configs as TOML tables: an algorithm's shipped file (`configs/<algo>.toml`) holds a `paper`
//! preset and a `quick` preset that overrides parts of it; a `--config FILE` (same layout as one
//! preset: `[protocol]`, `[pretrain]`, `[<algo>]` tables) and `--set key.path=value` overrides
//! are merged on top, in that order. The resolved table is what a run folder records and what the
//! π_0 cache key is made from. Unknown keys are refused when the table is read into the typed
//! structs (`deny_unknown_fields`), with the nearest known key suggested.
use crate::error::{Result, ZooError};
use toml::{Table, Value};

/// Deep-merges `over` into `base` (tables merge key by key, everything else is replaced).
pub fn merge(base: &mut Table, over: &Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(Value::Table(b)), Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// Parses TOML text, naming `what` in the error.
pub fn parse(text: &str, what: &str) -> Result<Table> {
    text.parse::<Table>()
        .map_err(|e| ZooError::Config(format!("{what}: {e}")))
}

/// The preset `name` of an algorithm's defaults: `paper`, or `quick` merged over `paper`.
pub fn preset(defaults: &Table, name: &str, algo: &str) -> Result<Table> {
    let get = |p: &str| -> Result<Table> {
        match defaults.get(p) {
            Some(Value::Table(t)) => Ok(t.clone()),
            _ => Err(ZooError::Config(format!(
                "{algo} has no preset `{p}` (presets: {})",
                presets(defaults).join(", ")
            ))),
        }
    };
    let mut t = get("paper")?;
    if name != "paper" {
        merge(&mut t, &get(name)?);
    }
    Ok(t)
}

/// Preset names in an algorithm's defaults.
pub fn presets(defaults: &Table) -> Vec<String> {
    defaults
        .iter()
        .filter(|(_, v)| v.is_table())
        .map(|(k, _)| k.clone())
        .collect()
}

/// Applies `key.path=value` (value parsed as TOML, else taken as a string).
pub fn set(table: &mut Table, assignment: &str) -> Result<()> {
    let (path, raw) = assignment.split_once('=').ok_or_else(|| {
        ZooError::Config(format!("--set `{assignment}`: expected key.path=value"))
    })?;
    let value = format!("v = {}", raw.trim())
        .parse::<Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(raw.trim().to_string()));
    let keys: Vec<&str> = path.trim().split('.').collect();
    if keys.iter().any(|k| k.is_empty()) {
        return Err(ZooError::Config(format!("--set `{assignment}`: empty key")));
    }
    let mut t = table;
    for k in &keys[..keys.len() - 1] {
        let entry = t
            .entry(k.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        t = entry.as_table_mut().ok_or_else(|| {
            ZooError::Config(format!("--set `{assignment}`: `{k}` is not a table"))
        })?;
    }
    t.insert(keys[keys.len() - 1].to_string(), value);
    Ok(())
}

/// Reads `table[key]` (or an empty table) into `T`, with unknown keys reported and the closest
/// known key suggested.
pub fn section<T: serde::de::DeserializeOwned>(table: &Table, key: &str) -> Result<T> {
    let v = table
        .get(key)
        .cloned()
        .unwrap_or_else(|| Value::Table(Table::new()));
    v.try_into().map_err(|e: toml::de::Error| {
        let msg = e.to_string();
        // serde's message lists the expected fields, and toml's names the nested table
        // ("… in `recon`"): suggest the nearest field with its full path.
        let first = msg.lines().next().unwrap_or("");
        let nested = msg
            .rsplit("in `")
            .next()
            .filter(|_| msg.contains("\nin `") || msg.contains("\n in `"))
            .and_then(|r| r.split('`').next())
            .map(|p| format!("{p}."))
            .unwrap_or_default();
        let hint = first
            .split("unknown field `")
            .nth(1)
            .and_then(|rest| rest.split('`').next())
            .and_then(|unknown| {
                let known: Vec<&str> = first
                    .split("expected one of ")
                    .nth(1)
                    .or_else(|| first.split("expected ").nth(1))
                    .unwrap_or("")
                    .split(", ")
                    .map(|s| s.trim_matches(|c: char| c == '`' || c.is_whitespace()))
                    .collect();
                serl_envs::error::closest(unknown, known.iter().copied())
                    .map(|s| format!(" (did you mean `{key}.{nested}{s}`?)"))
            })
            .unwrap_or_default();
        ZooError::Config(format!("[{key}]: {}{hint}", msg.trim()))
    })
}

/// 64-bit FNV-1a of `text`: a hash that stays the same across Rust versions and machines (the
/// π_0 cache key).
pub fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}
