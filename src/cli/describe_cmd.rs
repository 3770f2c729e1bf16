//! `serl-bench describe ALGO`: what a registered method declares — its presets, command-line
//! switches, per-stage columns and charts, and every option of its config sections with the value
//! the `paper` preset gives it (the struct's default where the preset is silent).
use anyhow::Result;
use serl_zoo::Zoo;
use serl_zoo::config::lookup;
use toml::Value;

/// A value as TOML, floats that are f32 values printed as f32 (0.99, not 0.9900000095367432).
fn show(v: Option<&Value>) -> String {
    match v {
        None => "unset".into(),
        Some(Value::Float(x)) if (*x as f32) as f64 == *x => format!("{:?}", *x as f32),
        Some(v) => v.to_string(),
    }
}

pub fn describe(zoo: &Zoo, name: &str) -> Result<()> {
    let m = zoo.get(name)?;
    println!("{} — {}", m.name, m.description);
    println!("presets: {} (--preset NAME)", zoo.presets(name)?.join(", "));
    let paper = zoo.resolve(name, "paper", None, &[])?;
    if !m.ablations.is_empty() {
        println!("\nswitches:");
        for a in &m.ablations {
            let flag = match a.value {
                Some(v) => format!("--{} {v}", a.flag),
                None => format!("--{}", a.flag),
            };
            println!("  {flag:<24} {} (sets {})", a.help, a.sets.join(", "));
        }
    }
    if !m.columns.is_empty() {
        println!("\nper-stage columns (stages.csv, results.json):");
        for c in &m.columns {
            println!("  {:<24} {}", c.key, c.help);
        }
    }
    if !m.variants.is_empty() {
        println!("\ncomponent policies (evaluated after every stage, `<name>_return`):");
        for v in &m.variants {
            println!("  {:<24} {}", v.name, v.help);
        }
    }
    for c in &m.charts {
        println!("chart {}: {}", c.file, c.title);
    }
    for sec in &m.sections {
        println!(
            "\n[{}]  (paper preset; --set {}.KEY=VALUE)",
            sec.name, sec.name
        );
        let defaults = (sec.defaults)();
        for o in (sec.help)() {
            let v = lookup(&paper, &format!("{}.{}", sec.name, o.key))
                .or_else(|| defaults.as_table().and_then(|d| lookup(d, &o.key)));
            println!(
                "  {:<26} {:<16} = {:<14} {}",
                o.key,
                o.kind,
                show(v),
                o.help
            );
        }
    }
    Ok(())
}
