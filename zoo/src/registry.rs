//! The [`Zoo`]: algorithms by name, each with a one-line description, its shipped TOML defaults
//! and a factory from a resolved config to a boxed [`Agent`].
use crate::agent::Agent;
use crate::config;
use crate::error::{Result, ZooError};
use std::collections::BTreeMap;
use toml::Table;

/// Makes an agent for `env_id` from its resolved config table.
pub type Factory = fn(config: &Table, env_id: &str) -> Result<Box<dyn Agent>>;

/// One registered algorithm.
#[derive(Clone)]
pub struct AlgoEntry {
    pub name: String,
    pub description: String,
    /// TOML text with a `[paper]` preset and optional others (`[quick]`) overriding it.
    pub defaults: String,
    pub factory: Factory,
}

/// The registry.
#[derive(Clone, Default)]
pub struct Zoo {
    entries: BTreeMap<String, AlgoEntry>,
}

impl Zoo {
    /// An empty zoo.
    pub fn new() -> Self {
        Self::default()
    }
    /// The algorithms serl-bench ships (see [`crate::agents::register`]).
    pub fn builtin() -> Self {
        let mut z = Self::new();
        crate::agents::register(&mut z);
        z
    }
    /// Adds (or replaces) an algorithm. The defaults must parse and have a `paper` preset.
    pub fn register(
        &mut self,
        name: &str,
        description: &str,
        defaults: &str,
        factory: Factory,
    ) -> Result<()> {
        let t = config::parse(defaults, &format!("defaults of {name}"))?;
        config::preset(&t, "paper", name)?;
        self.entries.insert(
            name.to_string(),
            AlgoEntry {
                name: name.to_string(),
                description: description.to_string(),
                defaults: defaults.to_string(),
                factory,
            },
        );
        Ok(())
    }
    pub fn names(&self) -> Vec<&str> {
        self.entries.keys().map(|s| s.as_str()).collect()
    }
    pub fn entries(&self) -> impl Iterator<Item = &AlgoEntry> {
        self.entries.values()
    }
    /// The entry for `name`, or an error naming the closest registered algorithm.
    pub fn get(&self, name: &str) -> Result<&AlgoEntry> {
        self.entries.get(name).ok_or_else(|| ZooError::UnknownAlgo {
            name: name.to_string(),
            hint: serl_envs::error::closest(name, self.names())
                .map(|s| format!(" (did you mean `{s}`?)"))
                .unwrap_or_default(),
            available: self.names().join(", "),
        })
    }
    /// The resolved config: preset, then `config_file` text, then `--set` assignments.
    pub fn resolve(
        &self,
        name: &str,
        preset: &str,
        config_file: Option<&str>,
        sets: &[String],
    ) -> Result<Table> {
        let e = self.get(name)?;
        let defaults = config::parse(&e.defaults, &format!("defaults of {name}"))?;
        let mut t = config::preset(&defaults, preset, name)?;
        if let Some(text) = config_file {
            config::merge(&mut t, &config::parse(text, "--config file")?);
        }
        for s in sets {
            config::set(&mut t, s)?;
        }
        Ok(t)
    }
    /// Builds the agent.
    pub fn make(&self, name: &str, config: &Table, env_id: &str) -> Result<Box<dyn Agent>> {
        (self.get(name)?.factory)(config, env_id)
    }
}
