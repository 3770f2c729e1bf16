//! A minimal serl-bench plug-in: one algorithm, `zero-action`, registered beside the built-in ones
//! and run through serl-bench's own command line (`serl_bench::cli::main_with`), so every option of
//! the main job works for it:
//!
//! ```text
//! cargo run -- --algo zero-action --env hopper --preset quick --stages 1 --out runs/zero
//! cargo run -- list algos
//! ```
//!
//! `serl-bench plugin new DIR` writes this file as `DIR/src/main.rs`; in serl-bench it is also the
//! example `plugin_minimal`, which keeps it compiling against the current API. The agent is the
//! smallest one the protocol accepts (always the zero action, nothing learnt): replace it with your
//! method. A method that learns is examples/plugin_algo.rs in serl-bench.
use serl_bench::envs::{Action, Obs};
use serl_bench::evolutions::Dataset;
use serl_bench::zoo::agent::Progress;
use serl_bench::zoo::error::io;
use serl_bench::zoo::{Agent, Method, Report, Result, StageInfo, Zoo};
use std::path::Path;

/// The name the algorithm is registered under (`--algo zero-action`).
const ALGO: &str = "zero-action";

/// Its own config sections per preset (`[paper.<section>]`, `[quick.<section>]`): none here. The
/// shared `[protocol]` presets (`paper`, `quick`) come from serl-bench's configs/common.toml.
const DEFAULTS: &str = "";

/// Acts with the zero action; π_0 is nothing but the action dimension of M_0.
struct ZeroAction {
    action_dim: usize,
}

impl ZeroAction {
    fn read_env(&mut self, env_id: &str) -> Result<()> {
        self.action_dim = serl_bench::envs::make(env_id)?.action_space().flat_dim();
        Ok(())
    }
    fn write(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(io("saving zero-action"))?;
        std::fs::write(dir.join("action_dim"), self.action_dim.to_string())
            .map_err(io("saving zero-action"))
    }
}

impl Agent for ZeroAction {
    fn pretrain_key(&self) -> String {
        ALGO.to_string()
    }
    fn pretrain(&mut self, env_id: &str, _: u64, _: &Path, _: Progress) -> Result<Report> {
        self.read_env(env_id)?;
        Ok(Report::new())
    }
    fn save_pretrained(&self, dir: &Path) -> Result<()> {
        self.write(dir)
    }
    fn load_pretrained(&mut self, _: &Path, env_id: &str) -> Result<()> {
        self.read_env(env_id)
    }
    fn act(&self, _obs: &Obs) -> Result<Action> {
        Ok(Action::Continuous(vec![0.0; self.action_dim]))
    }
    fn adapt(&mut self, data: &Dataset, _: &StageInfo, _: Progress) -> Result<Report> {
        Ok(Report::from([(
            "transitions".to_string(),
            data.len() as f64,
        )]))
    }
    fn save(&self, dir: &Path) -> Result<()> {
        self.write(dir)
    }
    fn load(&mut self, dir: &Path) -> Result<()> {
        let text =
            std::fs::read_to_string(dir.join("action_dim")).map_err(io("loading zero-action"))?;
        self.action_dim = text.trim().parse().map_err(|_| {
            serl_bench::zoo::ZooError::Config(format!("{}: not a number", dir.display()))
        })?;
        Ok(())
    }
}

fn main() -> std::process::ExitCode {
    let mut zoo = Zoo::builtin();
    // The declaration: name, description, presets, factory; add `.section(Section::of::<YourConfig>(
    // "your_section"))` for options users may set, `.ablation(…)`, `.column(…)`, `.chart(…)`.
    let method = Method::new(
        ALGO,
        "plug-in template: always the zero action",
        DEFAULTS,
        |_config, _env_id| Ok(Box::new(ZeroAction { action_dim: 0 })),
    )
    .column("transitions", "rows of D_n");
    let registered = zoo.register(method);
    if let Err(e) = registered {
        eprintln!("error: {e}");
        return std::process::ExitCode::FAILURE;
    }
    serl_bench::cli::main_with(zoo)
}
