//! The [`Zoo`]: methods by name, each a [`Method`] declaration (description, presets, typed
//! config sections, ablations, report columns, charts, factory). The built-in methods register
//! themselves in `crate::agents`; this file knows none of them.
use crate::agent::Agent;
use crate::config;
use crate::error::{Result, ZooError};
use crate::method::{Method, Section};
use crate::protocol::ProtocolConfig;
use std::collections::BTreeMap;
use toml::Table;

/// The registry.
#[derive(Clone, Default)]
pub struct Zoo {
    entries: BTreeMap<String, Method>,
}

impl Zoo {
    /// An empty zoo.
    pub fn new() -> Self {
        Self::default()
    }
    /// Adds (or replaces) a method. Its defaults must parse, and every preset of them (over
    /// configs/common.toml) must pass its own schema.
    pub fn register(&mut self, mut m: Method) -> Result<()> {
        if !m.sections.iter().any(|s| s.name == "protocol") {
            m.sections
                .insert(0, Section::of::<ProtocolConfig>("protocol"));
        }
        let t = config::parse(&m.defaults, &format!("defaults of {}", m.name))?;
        let names: Vec<&str> = m.sections.iter().map(|s| s.name).collect();
        for p in ["paper".to_string()].into_iter().chain(config::presets(&t)) {
            let resolved = config::preset(&t, &p, &m.name, &names)?;
            config::check(&resolved, &m.sections, &m.name)
                .map_err(|e| ZooError::Config(format!("preset `{p}` of {}: {e}", m.name)))?;
        }
        self.entries.insert(m.name.clone(), m);
        Ok(())
    }
    pub fn names(&self) -> Vec<&str> {
        self.entries.keys().map(|s| s.as_str()).collect()
    }
    pub fn entries(&self) -> impl Iterator<Item = &Method> {
        self.entries.values()
    }
    /// The method `name`, or an error naming the closest registered one.
    pub fn get(&self, name: &str) -> Result<&Method> {
        self.entries.get(name).ok_or_else(|| ZooError::UnknownAlgo {
            name: name.to_string(),
            hint: serl_envs::error::closest(name, self.names())
                .map(|s| format!(" (did you mean `{s}`?)"))
                .unwrap_or_default(),
            available: self.names().join(", "),
        })
    }
    /// The preset names of `name` (its own and configs/common.toml's).
    pub fn presets(&self, name: &str) -> Result<Vec<String>> {
        let own = config::parse(&self.get(name)?.defaults, name)?;
        let mut all = config::presets(&config::parse(config::COMMON, "configs/common.toml")?);
        all.extend(config::presets(&own));
        all.sort();
        all.dedup();
        Ok(all)
    }
    /// The resolved config: preset, then `config_file` text, then `--set` assignments — checked
    /// against the method's schema (unknown sections or keys, invalid values) before it is
    /// returned.
    pub fn resolve(
        &self,
        name: &str,
        preset: &str,
        config_file: Option<&str>,
        sets: &[String],
    ) -> Result<Table> {
        let e = self.get(name)?;
        let defaults = config::parse(&e.defaults, &format!("defaults of {name}"))?;
        let names: Vec<&str> = e.sections.iter().map(|s| s.name).collect();
        let mut t = config::preset(&defaults, preset, name, &names)?;
        if let Some(text) = config_file {
            config::merge(&mut t, &config::parse(text, "--config file")?);
        }
        for s in sets {
            config::set(&mut t, s)?;
        }
        config::check(&t, &e.sections, name)?;
        Ok(t)
    }
    /// The label a run is reported under: the method's name, then each of its switches that the
    /// resolved `config` has on and its preset `preset` has not, in the order the method declares
    /// them — `lapse --no-offline` whether the run was given `--no-offline` or
    /// `--set lapse.no_offline=true`, `lapse --fixed-kappa 0.5` with a valued switch's value.
    pub fn label(&self, name: &str, preset: &str, config: &Table) -> Result<String> {
        let base = self.resolve(name, preset, None, &[])?;
        let mut label = name.to_string();
        for ab in &self.get(name)?.ablations {
            match ab.state_in(config, &base) {
                Some(None) => label += &format!(" --{}", ab.flag),
                Some(Some(v)) => label += &format!(" --{} {v}", ab.flag),
                None => {}
            }
        }
        Ok(label)
    }
    /// Builds the agent.
    pub fn make(&self, name: &str, config: &Table, env_id: &str) -> Result<Box<dyn Agent>> {
        (self.get(name)?.factory)(config, env_id)
    }
}
