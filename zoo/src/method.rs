//! What a registered method declares about itself, so that the runner, the command line and the
//! plots obey it without knowing it by name: its config sections (typed, with their schema), its
//! ablation switches, the per-stage report columns it writes, and the charts drawn from them.
use crate::agent::Agent;
use crate::error::Result;
use serl_algos::options::{OptionHelp, Options};
use toml::{Table, Value};

/// Makes an agent for `env_id` from its resolved config table.
pub type Factory = fn(config: &Table, env_id: &str) -> Result<Box<dyn Agent>>;

/// A config section a method reads (`[lapse]`, `[pretrain]`, `[protocol]`), with its schema.
#[derive(Clone)]
pub struct Section {
    pub name: &'static str,
    /// Every key of the section with its type and help.
    pub help: fn() -> Vec<OptionHelp>,
    /// The section's defaults (the typed struct's `Default`) as TOML.
    pub defaults: fn() -> Value,
    /// Deserialises and validates the section's table (unknown keys refused by the caller).
    pub check: fn(&Value) -> std::result::Result<(), String>,
}

fn defaults_of<T: Options>() -> Value {
    Value::try_from(T::default()).unwrap_or_else(|_| Value::Table(Table::new()))
}

fn check_of<T: Options>(v: &Value) -> std::result::Result<(), String> {
    crate::config::typed::<T>(v)?.validate()
}

impl Section {
    /// The section `name`, read into `T`.
    pub fn of<T: Options>(name: &'static str) -> Self {
        Self {
            name,
            help: T::help,
            defaults: defaults_of::<T>,
            check: check_of::<T>,
        }
    }
}

/// A command-line switch of a method (`--no-recon`, `--fixed-kappa 0.5`): config assignments
/// applied before `--config` and `--set`.
#[derive(Clone, Debug)]
pub struct Ablation {
    /// The flag without dashes: `no-recon`.
    pub flag: &'static str,
    pub help: &'static str,
    /// The value's name when the flag takes one (`K`), which replaces `{}` in `sets`.
    pub value: Option<&'static str>,
    /// `key.path=value` assignments, e.g. `lapse.no_recon=true`.
    pub sets: &'static [&'static str],
}

impl Ablation {
    /// The assignments for the given value (flags without a value ignore it).
    pub fn assignments(&self, value: Option<&str>) -> Vec<String> {
        self.sets
            .iter()
            .map(|s| s.replace("{}", value.unwrap_or("")))
            .collect()
    }
    /// Whether the resolved `config` has this switch on while `preset` (the same method's preset
    /// with nothing set) has not: `Some(None)` for a plain switch, `Some(Some(v))` for a valued
    /// one (its value in `config`), `None` when it is off. Given as the flag or as the `--set`s it
    /// stands for, the switch reads the same.
    pub fn state_in(&self, config: &Table, preset: &Table) -> Option<Option<String>> {
        let mut value = None;
        let mut differs = false;
        for s in self.sets {
            let (path, raw) = s.split_once('=')?;
            let now = crate::config::lookup(config, path)?;
            let before = crate::config::lookup(preset, path);
            if raw.contains("{}") {
                value.get_or_insert_with(|| match now {
                    Value::String(t) => t.clone(),
                    v => v.to_string(),
                });
            } else if *now != crate::config::parse_value(raw) {
                return None;
            }
            differs |= before != Some(now);
        }
        differs.then_some(value)
    }
}

/// A per-stage scalar the method reports (a key of [`Agent::adapt`]'s report) that the runner
/// writes as a column of `stages.csv`.
#[derive(Clone, Debug)]
pub struct StageColumn {
    pub key: &'static str,
    pub help: &'static str,
}

/// A component policy the agent may expose ([`Agent::variants`]); the runner evaluates it after
/// every adaptation and writes its return as `<name>_return`.
#[derive(Clone, Debug)]
pub struct Variant {
    pub name: &'static str,
    pub help: &'static str,
}

/// A chart of per-stage report values the front end draws for the method (mean ± std over
/// seeds), in addition to the return chart every method gets.
#[derive(Clone, Debug)]
pub struct StageChart {
    /// File name in the run folder, e.g. `kappa.png`.
    pub file: &'static str,
    pub title: &'static str,
    pub y_label: &'static str,
    /// (report key, legend label) per drawn series.
    pub series: &'static [(&'static str, &'static str)],
}

/// One registered method.
#[derive(Clone)]
pub struct Method {
    pub name: String,
    pub description: String,
    /// TOML text: a `[paper]` preset of the method's own sections and optional others (`[quick]`)
    /// overriding it. The shared `[protocol]` and `[pretrain]` presets come from
    /// `configs/common.toml` and are merged under it.
    pub defaults: String,
    /// The sections the method reads besides `[protocol]` (which every method has).
    pub sections: Vec<Section>,
    pub ablations: Vec<Ablation>,
    pub columns: Vec<StageColumn>,
    /// Component policies, in the order stages.csv and the return chart show them.
    pub variants: Vec<Variant>,
    pub charts: Vec<StageChart>,
    pub factory: Factory,
}

impl Method {
    /// A method with no ablations, columns or charts yet.
    pub fn new(name: &str, description: &str, defaults: &str, factory: Factory) -> Self {
        Self {
            name: name.to_string(),
            description: description.to_string(),
            defaults: defaults.to_string(),
            sections: Vec::new(),
            ablations: Vec::new(),
            columns: Vec::new(),
            variants: Vec::new(),
            charts: Vec::new(),
            factory,
        }
    }
    pub fn section(mut self, s: Section) -> Self {
        self.sections.push(s);
        self
    }
    pub fn ablation(mut self, a: Ablation) -> Self {
        self.ablations.push(a);
        self
    }
    pub fn column(mut self, key: &'static str, help: &'static str) -> Self {
        self.columns.push(StageColumn { key, help });
        self
    }
    pub fn variant(mut self, name: &'static str, help: &'static str) -> Self {
        self.variants.push(Variant { name, help });
        self
    }
    pub fn chart(mut self, c: StageChart) -> Self {
        self.charts.push(c);
        self
    }
    /// The ablation behind `--flag`, if this method declares it.
    pub fn find_ablation(&self, flag: &str) -> Option<&Ablation> {
        self.ablations.iter().find(|a| a.flag == flag)
    }
}
