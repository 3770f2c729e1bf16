//! The `serl-bench` command line (clap): argument definitions and dispatch.
mod env_cmd;

use clap::{Parser, Subcommand};

/// serl-bench: state-evolvable reinforcement learning on Gymnasium-exact MuJoCo tasks.
///
/// Examples:
///   serl-bench env list
///   serl-bench env info --env hopper
///   serl-bench env bench --env hopper --steps 200000
///   serl-bench env trace --env Hopper-v5 --state state.json --actions actions.json
#[derive(Parser, Debug)]
#[command(name = "serl-bench", version, about, long_about, verbatim_doc_comment)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Environments: list, describe, benchmark, trace and check them.
    #[command(subcommand)]
    Env(env_cmd::EnvCommand),
}

/// Parses the command line, runs it, and turns errors into a message and exit code 1.
pub fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Env(cmd) => env_cmd::run(cmd),
    }
}
