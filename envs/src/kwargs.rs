//! Keyword overrides for `make` (Gymnasium's `gym.make(id, **kwargs)`), with typed values and a
//! reader that rejects keywords nobody asked for.
use crate::error::{EnvError, Result, closest};
use std::collections::BTreeMap;

/// One keyword value.
#[derive(Clone, Debug, PartialEq)]
pub enum KwValue {
    Bool(bool),
    Num(f64),
    /// A `(low, high)` pair such as `healthy_z_range`.
    Pair(f64, f64),
    Text(String),
}

impl KwValue {
    /// Parses a command-line value: `true`/`false`, a number (`inf` allowed), a pair `a,b`
    /// (optionally in `()` or `[]`), anything else is text.
    pub fn parse(s: &str) -> KwValue {
        let t = s.trim();
        match t.to_ascii_lowercase().as_str() {
            "true" => return KwValue::Bool(true),
            "false" => return KwValue::Bool(false),
            _ => {}
        }
        if let Ok(v) = t.parse::<f64>() {
            return KwValue::Num(v);
        }
        let inner = t
            .trim_start_matches(['(', '['])
            .trim_end_matches([')', ']']);
        if let Some((a, b)) = inner.split_once(',')
            && let (Ok(a), Ok(b)) = (a.trim().parse::<f64>(), b.trim().parse::<f64>())
        {
            return KwValue::Pair(a, b);
        }
        KwValue::Text(t.to_string())
    }
    fn describe(&self) -> String {
        match self {
            KwValue::Bool(b) => format!("{b}"),
            KwValue::Num(v) => format!("{v}"),
            KwValue::Pair(a, b) => format!("({a}, {b})"),
            KwValue::Text(s) => format!("\"{s}\""),
        }
    }
}

/// Keyword overrides by name.
pub type Kwargs = BTreeMap<String, KwValue>;

/// Parses `key=value` strings (the CLI's `--set`).
pub fn parse_kwargs<S: AsRef<str>>(items: &[S]) -> Result<Kwargs> {
    let mut out = Kwargs::new();
    for item in items {
        let item = item.as_ref();
        let (k, v) = item.split_once('=').ok_or_else(|| {
            EnvError::Invalid(format!("keyword `{item}` must be written key=value"))
        })?;
        out.insert(k.trim().to_string(), KwValue::parse(v));
    }
    Ok(out)
}

/// Hands keyword values to a constructor, remembering which keywords exist, so that the ones
/// nobody asked for can be rejected with a suggestion.
pub struct KwReader<'a> {
    env: String,
    given: &'a Kwargs,
    known: Vec<(&'static str, String)>,
}

impl<'a> KwReader<'a> {
    pub fn new(env: &str, given: &'a Kwargs) -> Self {
        Self {
            env: env.to_string(),
            given,
            known: Vec::new(),
        }
    }
    fn bad(&self, key: &str, reason: String) -> EnvError {
        EnvError::InvalidKeyword {
            env: self.env.clone(),
            key: key.to_string(),
            reason,
        }
    }
    fn note(&mut self, key: &'static str, default: String) -> Option<&'a KwValue> {
        self.known.push((key, default));
        self.given.get(key)
    }
    pub fn f64(&mut self, key: &'static str, default: f64) -> Result<f64> {
        match self.note(key, format!("{default}")) {
            None => Ok(default),
            Some(KwValue::Num(v)) if !v.is_nan() => Ok(*v),
            Some(v) => Err(self.bad(key, format!("expected a number, got {}", v.describe()))),
        }
    }
    pub fn usize(&mut self, key: &'static str, default: usize) -> Result<usize> {
        match self.note(key, format!("{default}")) {
            None => Ok(default),
            Some(KwValue::Num(v)) if *v >= 0.0 && v.fract() == 0.0 && *v < 1e15 => Ok(*v as usize),
            Some(v) => Err(self.bad(
                key,
                format!("expected a non-negative integer, got {}", v.describe()),
            )),
        }
    }
    pub fn bool(&mut self, key: &'static str, default: bool) -> Result<bool> {
        match self.note(key, format!("{default}")) {
            None => Ok(default),
            Some(KwValue::Bool(b)) => Ok(*b),
            Some(v) => Err(self.bad(key, format!("expected true or false, got {}", v.describe()))),
        }
    }
    pub fn range(&mut self, key: &'static str, default: (f64, f64)) -> Result<(f64, f64)> {
        match self.note(key, format!("({}, {})", default.0, default.1)) {
            None => Ok(default),
            Some(KwValue::Pair(a, b)) if a <= b => Ok((*a, *b)),
            Some(v) => Err(self.bad(
                key,
                format!(
                    "expected a pair low,high with low <= high, got {}",
                    v.describe()
                ),
            )),
        }
    }
    pub fn text(&mut self, key: &'static str, default: &str) -> Result<String> {
        match self.note(key, format!("\"{default}\"")) {
            None => Ok(default.to_string()),
            Some(KwValue::Text(s)) => Ok(s.clone()),
            Some(KwValue::Num(v)) => Ok(format!("{v}")),
            Some(v) => Err(self.bad(key, format!("expected text, got {}", v.describe()))),
        }
    }
    /// The keywords asked for so far, with their defaults.
    pub fn known(&self) -> &[(&'static str, String)] {
        &self.known
    }
    /// Fails on the first given keyword that no constructor asked for.
    pub fn finish(self) -> Result<()> {
        for key in self.given.keys() {
            if !self.known.iter().any(|(k, _)| k == key) {
                let names: Vec<&str> = self.known.iter().map(|(k, _)| *k).collect();
                return Err(EnvError::UnknownKeyword {
                    env: self.env,
                    key: key.clone(),
                    suggestion: closest(key, names.iter().copied()),
                    known: names.iter().map(|s| s.to_string()).collect(),
                });
            }
        }
        Ok(())
    }
}
