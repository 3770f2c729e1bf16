//! A plug-in crate outside the workspace (README, "Plug-ins"): `serl-bench plugin new` writes it in
//! a temporary folder, a plain `cargo build` there builds it (its own `.cargo/config.toml`, none of
//! the workspace's variables), and its binary — copied out of the target directory, started without
//! `LD_LIBRARY_PATH` — runs the quick protocol.
//!
//! To stay within minutes, the build reuses the registry crates the workspace's `cargo test` built.
//! Three things differ from a user's build, none of them about MuJoCo: it shares the workspace's
//! target directory (`CARGO_TARGET_DIR`) and starts from a copy of its Cargo.lock; it gets the
//! workspace's rustflags (the rpath flags of `.cargo/config.toml`: rustflags are part of every
//! unit's fingerprint, other flags would rebuild every dependency); and the crate gets the
//! workspace's dev-dependencies and is built with `--all-targets`, so that features unify as in the
//! workspace's `cargo test` (criterion and proptest add features to regex, bitflags, ciborium and
//! fastrand, and with other features the whole burn stack is rebuilt: 20 minutes on 2 cores). The
//! serl-* crates themselves are rebuilt: a path dependency outside the consumer's workspace gets
//! other `-C metadata` than a workspace member.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Instant;

const BIN: &str = env!("CARGO_BIN_EXE_serl-bench");
const WORKSPACE: &str = env!("CARGO_MANIFEST_DIR");

fn text(out: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("serl-bench-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Removes what `cargo test` puts into a test's environment (package variables, the workspace's
/// `[env]`, the dynamic-library path), so the child sees what a user's shell would. Variables of the
/// user's own (MUJOCO_DYNAMIC_LINK_DIR, SERL_MUJOCO_ASSETS, PKG_CONFIG_PATH) stay: the workspace was
/// built with them, and mujoco-rs's build script would run again without them.
fn user_env(cmd: &mut Command) -> &mut Command {
    for (k, _) in std::env::vars_os() {
        let k = k.to_string_lossy().into_owned();
        let cargo_set = k.starts_with("CARGO_PKG_")
            || k.starts_with("CARGO_BIN_")
            || k.starts_with("CARGO_MANIFEST_")
            || k.starts_with("CARGO_TARGET_")
            || [
                "CARGO_CRATE_NAME",
                "CARGO_PRIMARY_PACKAGE",
                "CARGO_RUSTC_CURRENT_DIR",
                "LD_LIBRARY_PATH",
                "OUT_DIR",
                "PKG_CONFIG",
                "SERL_MUJOCO_HOME",
            ]
            .contains(&k.as_str());
        if cargo_set {
            cmd.env_remove(&k);
        }
    }
    cmd
}

/// The target directory and profile folder this test binary was built in (…/target/debug/serl-bench).
fn target_dir() -> (PathBuf, String) {
    let profile_dir = Path::new(BIN).parent().unwrap();
    let profile = profile_dir
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    (profile_dir.parent().unwrap().to_path_buf(), profile)
}

/// The rustflags the workspace was built with: the environment's if it set them (the child inherits
/// them), else the `[target.'cfg(target_os = …)']` / `[build]` entries of `.cargo/config.toml`.
fn workspace_rustflags() -> Option<Vec<String>> {
    if std::env::var_os("CARGO_ENCODED_RUSTFLAGS").is_some()
        || std::env::var_os("RUSTFLAGS").is_some()
    {
        return None;
    }
    let path = Path::new(WORKSPACE).join(".cargo/config.toml");
    let config: toml::Table = std::fs::read_to_string(&path).ok()?.parse().unwrap();
    let flags = |v: &toml::Value| -> Vec<String> {
        let list = v.get("rustflags").and_then(|f| f.as_array());
        list.into_iter()
            .flatten()
            .map(|f| f.as_str().expect("rustflags are strings").to_string())
            .collect()
    };
    let mut out = Vec::new();
    for (key, section) in config
        .get("target")
        .and_then(|t| t.as_table())
        .into_iter()
        .flatten()
    {
        let os_key = format!("cfg(target_os = \"{}\")", std::env::consts::OS);
        let os_cfg = key.starts_with("cfg(target_os = ");
        assert!(
            os_cfg || !key.starts_with("cfg("),
            "{}: teach this test the target key `{key}`",
            path.display()
        );
        if *key == os_key {
            out.extend(flags(section));
        }
    }
    if out.is_empty() {
        out = config.get("build").map(flags).unwrap_or_default();
    }
    Some(out)
}

/// The workspace root's `[dev-dependencies]` as a table for another crate (`workspace = true`
/// entries resolved, relative paths made absolute).
fn workspace_dev_dependencies() -> String {
    let root: toml::Table = std::fs::read_to_string(Path::new(WORKSPACE).join("Cargo.toml"))
        .unwrap()
        .parse()
        .unwrap();
    let shared = root["workspace"]["dependencies"].as_table().unwrap();
    let mut deps = toml::Table::new();
    for (name, spec) in root["dev-dependencies"].as_table().unwrap() {
        let mut spec = match spec.get("workspace").and_then(|w| w.as_bool()) {
            Some(true) => {
                let mut base = match &shared[name] {
                    toml::Value::String(v) => {
                        toml::Table::from_iter([("version".into(), v.clone().into())])
                    }
                    other => other.as_table().unwrap().clone(),
                };
                let extra = spec.get("features").and_then(|f| f.as_array()).cloned();
                if let Some(extra) = extra {
                    let features = base.entry("features").or_insert(toml::Value::Array(vec![]));
                    features.as_array_mut().unwrap().extend(extra);
                }
                toml::Value::Table(base)
            }
            _ => spec.clone(),
        };
        if let Some(path) = spec.get_mut("path") {
            let abs = Path::new(WORKSPACE).join(path.as_str().unwrap());
            *path = abs.to_str().unwrap().into();
        }
        deps.insert(name.clone(), spec);
    }
    let mut out = toml::Table::new();
    out.insert("dev-dependencies".into(), toml::Value::Table(deps));
    format!("\n{}", toml::to_string(&out).unwrap())
}

#[test]
fn plugin_new_refuses_bad_names_and_non_empty_folders() {
    let dir = scratch("plugin-bad");
    let out = Command::new(BIN)
        .args(["plugin", "new"])
        .arg(dir.join("x"))
        .args(["--name", "9lives"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", text(&out));
    assert!(
        text(&out).contains("not a valid package name"),
        "{}",
        text(&out)
    );
    std::fs::write(dir.join("keep.txt"), "mine").unwrap();
    let out = Command::new(BIN)
        .args(["plugin", "new"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", text(&out));
    assert!(text(&out).contains("is not empty"), "{}", text(&out));
    assert_eq!(
        std::fs::read_to_string(dir.join("keep.txt")).unwrap(),
        "mine"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Writes the template in `dir/name` and checks the files a user gets.
fn write_template(dir: &Path, name: &str) -> PathBuf {
    let krate = dir.join(name);
    let out = Command::new(BIN)
        .args(["plugin", "new"])
        .arg(&krate)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));
    let read = |f: &str| std::fs::read_to_string(krate.join(f)).unwrap();
    let manifest: toml::Table = read("Cargo.toml").parse().unwrap();
    assert_eq!(manifest["package"]["name"].as_str(), Some(name));
    let dep = manifest["dependencies"]["serl-bench"]["path"]
        .as_str()
        .unwrap();
    assert_eq!(Path::new(dep), Path::new(WORKSPACE));
    let config: toml::Table = read(".cargo/config.toml").parse().unwrap();
    assert!(
        config["env"]["PKG_CONFIG"]
            .as_str()
            .unwrap()
            .ends_with("tools/pkg-config")
    );
    assert_eq!(
        read("src/main.rs"),
        std::fs::read_to_string(Path::new(WORKSPACE).join("examples/plugin_minimal.rs")).unwrap()
    );
    krate
}

#[test]
fn a_plugin_crate_outside_the_workspace_builds_and_runs_without_ld_library_path() {
    let dir = scratch("plugin-oot");
    let name = "serl-plugin-oot";
    let krate = write_template(&dir, name);
    std::fs::copy(
        Path::new(WORKSPACE).join("Cargo.lock"),
        krate.join("Cargo.lock"),
    )
    .unwrap();
    let manifest = krate.join("Cargo.toml");
    let mut manifest_text = std::fs::read_to_string(&manifest).unwrap();
    manifest_text.push_str(&workspace_dev_dependencies());
    std::fs::write(&manifest, manifest_text).unwrap();

    let (target, profile) = target_dir();
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut build = Command::new(cargo);
    user_env(&mut build)
        .current_dir(&krate)
        .args([
            "build",
            "--all-targets",
            // Everything it needs was fetched for the workspace.
            "--offline",
            "--message-format=json-render-diagnostics",
        ])
        .env("CARGO_TARGET_DIR", &target);
    if profile == "release" {
        build.arg("--release");
    }
    if let Some(flags) = workspace_rustflags() {
        build.env("CARGO_ENCODED_RUSTFLAGS", flags.join("\x1f"));
    }
    let t0 = Instant::now();
    let out = build.output().unwrap();
    let secs = t0.elapsed().as_secs_f64();
    assert!(
        out.status.success(),
        "cargo build failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rebuilt = rebuilt_packages(&String::from_utf8_lossy(&out.stdout));
    eprintln!(
        "plug-in build: {secs:.1} s; compiled: {}",
        rebuilt.join(", ")
    );
    // Registry crates come from the workspace's build: were one rebuilt here with the same
    // metadata, the workspace's next build would rebuild it (and all above it) back.
    let registry: Vec<&String> = rebuilt.iter().filter(|p| p.contains("registry+")).collect();
    assert!(
        registry.is_empty(),
        "registry crates rebuilt (not reused): {registry:?}"
    );

    // The binary, moved out of the target directory: only its own rpath can find libmujoco.
    let bin_dir = dir.join("bin");
    std::fs::create_dir_all(&bin_dir).unwrap();
    let exe = bin_dir.join(name);
    std::fs::copy(target.join(&profile).join(name), &exe).unwrap();
    let (run, cache) = (dir.join("run"), dir.join("cache"));
    let out = user_env(&mut Command::new(&exe))
        .current_dir(&dir)
        .args([
            "--algo",
            "zero-action",
            "--env",
            "hopper",
            "--preset",
            "quick",
            "--stages",
            "1",
        ])
        .arg("--out")
        .arg(&run)
        .arg("--cache")
        .arg(&cache)
        .output()
        .unwrap();
    assert!(out.status.success(), "plug-in run failed:\n{}", text(&out));
    let results = serl_bench::zoo::protocol::load_results(&run).unwrap();
    assert_eq!(results.algo, "zero-action");
    assert_eq!(results.seeds[0].stages.len(), 1);
    assert!(run.join("results.json").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Package ids of the `compiler-artifact` messages that were not fresh (what this build compiled).
fn rebuilt_packages(json_lines: &str) -> Vec<String> {
    let mut out: Vec<String> = json_lines
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|m| m["reason"] == "compiler-artifact" && m["fresh"] == false)
        .filter_map(|m| m["package_id"].as_str().map(str::to_string))
        .collect();
    out.dedup();
    out
}
