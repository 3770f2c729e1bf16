//! Run configs as TOML tables: an algorithm's shipped file (`configs/<algo>.toml`) holds a `paper`
//! preset and a `quick` preset that overrides parts of it; a `--config FILE` (same layout as one
//! preset: `[protocol]`, `[pretrain]`, `[<algo>]` tables) and `--set key.path=value` overrides
//! are merged on top, in that order. The resolved table is what a run folder records and what the
//! π_0 cache key is made from. [`check`] validates it against the method's typed sections (the
//! schema) before any work: unknown sections and keys are refused with the nearest known key
//! suggested, invalid values with the section's own message.
use crate::error::{Result, ZooError};
use crate::method::Section;
use serl_algos::options::Options;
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

/// The shared `[protocol]` / `[pretrain]` presets every method starts from.
pub const COMMON: &str = include_str!("../../configs/common.toml");

/// The preset `name` of a method: `configs/common.toml`'s `paper` with the method's `paper` over
/// it, then (for another preset) both files' preset `name` over that. Of the shared sections only
/// those the method reads (`sections`) are taken.
pub fn preset(defaults: &Table, name: &str, algo: &str, sections: &[&str]) -> Result<Table> {
    let mut common = parse(COMMON, "configs/common.toml")?;
    for (_, p) in common.iter_mut() {
        if let Value::Table(t) = p {
            t.retain(|k, _| sections.contains(&k));
        }
    }
    let get = |t: &Table, p: &str| t.get(p).and_then(|v| v.as_table()).cloned();
    let mut out = get(&common, "paper").unwrap_or_default();
    merge(&mut out, &get(defaults, "paper").unwrap_or_default());
    if name != "paper" {
        let (c, own) = (get(&common, name), get(defaults, name));
        if c.is_none() && own.is_none() {
            let mut all = presets(&common);
            all.extend(presets(defaults));
            all.sort();
            all.dedup();
            return Err(ZooError::Config(format!(
                "{algo} has no preset `{name}` (presets: {})",
                all.join(", ")
            )));
        }
        merge(&mut out, &c.unwrap_or_default());
        merge(&mut out, &own.unwrap_or_default());
    }
    Ok(out)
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
    let value = parse_value(raw);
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

/// A `--set` right-hand side as a value: TOML if it parses, else the text as a string.
pub fn parse_value(raw: &str) -> Value {
    format!("v = {}", raw.trim())
        .parse::<Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(raw.trim().to_string()))
}

/// The value at `key.path` in `table`, if every table on the way and the key exist.
pub fn lookup<'a>(table: &'a Table, path: &str) -> Option<&'a Value> {
    let mut keys = path.trim().split('.');
    let first = table.get(keys.next()?)?;
    keys.try_fold(first, |v, k| v.get(k))
}

/// Reads `table[key]` (or an empty table) into `T`. Keys and values were checked against the
/// method's schema by [`check`] before any agent is made; this is the typed read.
pub fn section<T: Options>(table: &Table, key: &str) -> Result<T> {
    let v = table
        .get(key)
        .cloned()
        .unwrap_or_else(|| Value::Table(Table::new()));
    typed(&v).map_err(|e| ZooError::Config(format!("[{key}]: {e}")))
}

/// `T` from a section's table laid over `T::default()` key by key (nested tables too), so that a
/// key the table leaves out keeps the struct's own default at every depth — e.g. Lapse's
/// `[lapse.offline]` keeps Lapse's smoothing weight, not plain TD3+BC's.
pub fn typed<T: Options>(v: &Value) -> std::result::Result<T, String> {
    let mut full = match Value::try_from(T::default()) {
        Ok(Value::Table(t)) => t,
        _ => Table::new(),
    };
    match v {
        Value::Table(t) => merge(&mut full, t),
        other => return Err(format!("expected a table, got `{other}`")),
    }
    Value::Table(full)
        .try_into()
        .map_err(|e: toml::de::Error| e.message().to_string())
}

/// Checks a resolved config against the schema of `sections`, before any work is spent: every
/// top-level table must be one of the sections, every key inside one a documented key of its
/// schema (unknown ones are refused with the nearest known key, full path), and every section
/// must deserialise into its typed struct and pass its validation.
pub fn check(table: &Table, sections: &[Section], method: &str) -> Result<()> {
    let names: Vec<&str> = sections.iter().map(|s| s.name).collect();
    for (k, v) in table {
        let Some(sec) = sections.iter().find(|s| s.name == k) else {
            let hint = serl_envs::error::closest(k, names.iter().copied())
                .map(|s| format!(" (did you mean `{s}`?)"))
                .unwrap_or_default();
            return Err(ZooError::Config(format!(
                "unknown section `[{k}]`{hint}; {method} reads [{}]",
                names.join("], [")
            )));
        };
        let Some(t) = v.as_table() else {
            return Err(ZooError::Config(format!("`{k}` must be a table ([{k}])")));
        };
        let keys: Vec<String> = (sec.help)().into_iter().map(|o| o.key).collect();
        check_keys(t, "", &keys, k)?;
        (sec.check)(v).map_err(|e| ZooError::Config(format!("[{k}] {e}")))?;
    }
    Ok(())
}

/// Refuses a key of `t` (under `prefix`) that is neither a documented key nor a table holding
/// documented keys.
fn check_keys(t: &Table, prefix: &str, known: &[String], section: &str) -> Result<()> {
    for (k, v) in t {
        let path = format!("{prefix}{k}");
        if known.contains(&path) {
            continue;
        }
        let inner = format!("{path}.");
        if known.iter().any(|x| x.starts_with(&inner)) {
            let Some(sub) = v.as_table() else {
                return Err(ZooError::Config(format!(
                    "`{section}.{path}` is a table of options ([{section}.{path}]), not a value; \
                     `serl-bench describe` lists its keys"
                )));
            };
            check_keys(sub, &inner, known, section)?;
            continue;
        }
        let hint = serl_envs::error::closest(&path, known.iter().map(|s| s.as_str()))
            .map(|s| format!(" (did you mean `{section}.{s}`?)"))
            .unwrap_or_default();
        return Err(ZooError::Config(format!(
            "unknown key `{section}.{path}`{hint}; `serl-bench describe` lists the keys"
        )));
    }
    Ok(())
}

/// 64-bit FNV-1a of `text`: a hash that stays the same across Rust versions and machines (the
/// π_0 cache key).
pub fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serl_algos::lapse::LapseConfig;

    #[test]
    fn keys_left_out_keep_the_structs_own_defaults_at_every_depth() {
        let t = parse(
            "[lapse.offline]\niterations = 5\n[lapse.recon]\np = 1\n",
            "t",
        )
        .unwrap();
        let c: LapseConfig = section(&t, "lapse").unwrap();
        assert_eq!((c.offline.iterations, c.recon.p), (5, 1));
        // Lapse's TD3+BC keeps its smoothing weight, not plain TD3+BC's 0.
        assert_eq!(c.offline.smoothing_weight, 0.1);
        assert_eq!(c.beta_max, 2.5);
        let e = section::<LapseConfig>(&parse("lapse = 3\n", "t").unwrap(), "lapse").unwrap_err();
        assert!(e.to_string().contains("expected a table"), "{e}");
    }

    #[test]
    fn unknown_sections_and_keys_get_the_nearest_schema_key() {
        let sections = crate::agents::lapse_method().sections;
        let sections: Vec<_> =
            std::iter::once(Section::of::<crate::protocol::ProtocolConfig>("protocol"))
                .chain(sections)
                .collect();
        let check_text = |text: &str| check(&parse(text, "t").unwrap(), &sections, "lapse");
        assert!(check_text("[lapse.recon]\niterations = 5\n").is_ok());
        let e = check_text("[lapce]\nx = 1\n").unwrap_err().to_string();
        assert!(
            e.contains("unknown section `[lapce]` (did you mean `lapse`?)"),
            "{e}"
        );
        let e = check_text("[lapse.recon]\nbatch = 5\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("did you mean `lapse.recon.batch_size`"), "{e}");
        let e = check_text("[lapse]\nrecon = 5\n").unwrap_err().to_string();
        assert!(e.contains("`lapse.recon` is a table of options"), "{e}");
        let e = check_text("[pretrain]\nsteps = \"many\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("[pretrain]"), "{e}");
    }
}
