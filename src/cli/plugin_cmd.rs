//! `serl-bench plugin new DIR`: writes a plug-in crate that builds outside this workspace.
//!
//! A crate of its own depending on serl-bench meets two problems the workspace solves through its
//! own `.cargo/config.toml`: mujoco-rs's build script must find MuJoCo 3.17.0 (here: the pkg-config
//! stand-in tools/pkg-config → tools/provision_mujoco.py), and the binary must find libmujoco at run
//! time. The template answers both in files of its own:
//!
//! - `.cargo/config.toml` points `PKG_CONFIG` at this checkout's stand-in and `SERL_MUJOCO_HOME` at
//!   the MuJoCo folder this checkout provisioned (re-provisioned by the stand-in if it is gone), so
//!   mujoco-rs links exactly as in the workspace and serl-envs finds the model files there;
//! - `build.rs` adds an rpath to `$SERL_MUJOCO_HOME/lib` (or `$MUJOCO_DYNAMIC_LINK_DIR`) to the
//!   crate's binaries only (a `rustflags` entry would differ from the workspace's and rebuild every
//!   dependency);
//! - `Cargo.toml` repeats the workspace's `[profile.*]` tables (read from its Cargo.toml at compile
//!   time), so dependencies are optimised alike
//!   (and artifacts of a shared target directory can be reused: tests/plugin_out_of_tree.rs);
//! - `src/main.rs` is examples/plugin_minimal.rs: one trivial agent registered, then `main_with`.
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};

#[derive(Subcommand, Debug)]
pub enum PluginCommand {
    /// Write a plug-in crate (Cargo.toml, build.rs, .cargo/config.toml, src/main.rs) in DIR that
    /// depends on this serl-bench checkout and builds there with a plain `cargo build`.
    New(NewArgs),
}

#[derive(Args, Debug)]
pub struct NewArgs {
    /// Folder to create (must not exist or be empty).
    pub dir: PathBuf,
    /// Package (and binary) name; default: DIR's last component.
    #[arg(long)]
    pub name: Option<String>,
}

/// The checkout this binary was built from: the template's path dependency and pkg-config stand-in.
const CHECKOUT: &str = env!("CARGO_MANIFEST_DIR");
/// The MuJoCo folder (lib/, include/, assets/) the workspace build provisioned, as its
/// `.cargo/config.toml` set it; provision_mujoco.py's default otherwise.
const MUJOCO_HOME: Option<&str> = option_env!("SERL_MUJOCO_HOME");
/// The template's main.rs, compiled in this package as the example `plugin_minimal`.
const MAIN_RS: &str = include_str!("../../examples/plugin_minimal.rs");

const BUILD_RS: &str = r#"//! Lets the binaries find libmujoco at run time without LD_LIBRARY_PATH: an rpath, for this
//! package's binaries only, to $MUJOCO_DYNAMIC_LINK_DIR if set (a MuJoCo of your own), else to
//! $SERL_MUJOCO_HOME/lib (set in .cargo/config.toml).
use std::env::var_os;
use std::path::{Path, PathBuf};

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    println!("cargo::rerun-if-env-changed=SERL_MUJOCO_HOME");
    let lib = var_os("MUJOCO_DYNAMIC_LINK_DIR")
        .map(PathBuf::from)
        .or_else(|| var_os("SERL_MUJOCO_HOME").map(|home| Path::new(&home).join("lib")));
    let windows = std::env::var("CARGO_CFG_TARGET_OS").is_ok_and(|os| os == "windows");
    if let (Some(lib), false) = (lib, windows) {
        println!("cargo::rustc-link-arg-bins=-Wl,-rpath,{}", lib.display());
    }
}
"#;

pub fn run(cmd: PluginCommand) -> Result<()> {
    match cmd {
        PluginCommand::New(a) => new_crate(&a),
    }
}

fn new_crate(a: &NewArgs) -> Result<()> {
    let name = match &a.name {
        Some(n) => n.clone(),
        None => a
            .dir
            .file_name()
            .and_then(|n| n.to_str())
            .with_context(|| format!("{}: give the package a --name", a.dir.display()))?
            .to_string(),
    };
    check_name(&name)?;
    let checkout = Path::new(CHECKOUT);
    if !checkout.join("tools/pkg-config").is_file() {
        bail!(
            "this serl-bench binary was built from {CHECKOUT}, which no longer holds tools/pkg-config; \
             run `plugin new` from a serl-bench checkout built in place"
        );
    }
    let home = MUJOCO_HOME
        .map(PathBuf::from)
        .unwrap_or_else(|| checkout.join("target/mujoco-3.17.0"));
    if a.dir.exists()
        && std::fs::read_dir(&a.dir)
            .with_context(|| format!("reading {}", a.dir.display()))?
            .next()
            .is_some()
    {
        bail!("{} exists and is not empty", a.dir.display());
    }
    let files = [
        ("Cargo.toml", cargo_toml(&name, checkout)?),
        ("build.rs", BUILD_RS.to_string()),
        (".cargo/config.toml", cargo_config(checkout, &home)?),
        ("src/main.rs", MAIN_RS.to_string()),
        (".gitignore", "/target\n".to_string()),
    ];
    for (rel, text) in &files {
        let path = a.dir.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("creating {}", parent.display()))?;
        }
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    println!("wrote the plug-in crate `{name}` in {}:", a.dir.display());
    for (rel, _) in &files {
        println!("  {rel}");
    }
    println!(
        "next: cd {} && cargo run -- --algo zero-action --env hopper --preset quick --stages 1",
        a.dir.display()
    );
    Ok(())
}

/// Cargo's rule for package names: ASCII letters, digits, `-` and `_`, not starting with a digit.
fn check_name(name: &str) -> Result<()> {
    let ok_chars = name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if name.is_empty() || !ok_chars || name.starts_with(|c: char| c.is_ascii_digit()) {
        bail!(
            "`{name}` is not a valid package name (ASCII letters, digits, `-`, `_`; not starting \
             with a digit): give one with --name"
        );
    }
    Ok(())
}

/// A TOML basic string holding `path` (JSON's string escapes are valid TOML).
fn toml_path(path: &Path) -> Result<String> {
    let s = path
        .to_str()
        .with_context(|| format!("{} is not valid UTF-8", path.display()))?;
    Ok(serde_json::to_string(s)?)
}

/// serl-bench's own manifest, for its `[profile.*]` tables.
const WORKSPACE_MANIFEST: &str = include_str!("../../Cargo.toml");

/// The workspace's `[profile.*]` tables as TOML text: the plug-in's profiles must be these exactly,
/// or every dependency compiles again under other settings (tests/plugin_out_of_tree.rs).
fn workspace_profiles() -> Result<String> {
    let manifest: toml::Table = WORKSPACE_MANIFEST
        .parse()
        .context("parsing serl-bench's Cargo.toml")?;
    let profile = manifest
        .get("profile")
        .cloned()
        .context("serl-bench's Cargo.toml has no [profile] tables")?;
    let mut t = toml::Table::new();
    t.insert("profile".into(), profile);
    Ok(toml::to_string(&t)?)
}

fn cargo_toml(name: &str, checkout: &Path) -> Result<String> {
    let dep = toml_path(checkout)?;
    let profiles = workspace_profiles()?;
    Ok(format!(
        r#"[package]
name = "{name}"
version = "0.1.0"
edition = "2024"
publish = false

[dependencies]
serl-bench = {{ path = {dep} }}

# A workspace of its own, wherever this folder lies.
[workspace]

# serl-bench's profiles (copied from its Cargo.toml): dependencies (physics, networks) optimised even
# in debug builds, code that only runs inside the compiler not.
{profiles}"#
    ))
}

fn cargo_config(checkout: &Path, home: &Path) -> Result<String> {
    let pkg_config = toml_path(&checkout.join("tools/pkg-config"))?;
    let home = toml_path(home)?;
    Ok(format!(
        r#"# MuJoCo 3.17.0 for mujoco-rs's build script, as in serl-bench's own .cargo/config.toml:
# pkg-config asks serl-bench's stand-in, which provisions SERL_MUJOCO_HOME from PyPI if it is
# missing. serl-envs reads the model files from SERL_MUJOCO_HOME/assets; build.rs sets an rpath to
# SERL_MUJOCO_HOME/lib so the binary starts without LD_LIBRARY_PATH.
[env]
PKG_CONFIG = {pkg_config}
SERL_MUJOCO_HOME = {home}
"#
    ))
}
