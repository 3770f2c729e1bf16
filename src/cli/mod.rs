//! The `serl-bench` command line (clap): argument definitions and dispatch.
mod average_cmd;
mod data_cmd;
mod describe_cmd;
mod env_cmd;
mod periodic_eval;
mod plot_cmd;
mod plugin_cmd;
mod render_cmd;
pub mod run_cmd;
mod slurm;
mod sweep_cmd;
mod train_cmd;
pub mod train_dqn;

use clap::{Arg, ArgAction, ArgMatches, CommandFactory, FromArgMatches, Parser, Subcommand};

/// serl-bench: state-evolvable reinforcement learning on Gymnasium-exact MuJoCo tasks.
///
/// The main job (no subcommand): run the SERL protocol for an algorithm on a task —
///   serl-bench --algo lapse --env hopper
///   serl-bench --algo lapse --env hopper --preset quick --seeds 0,1,2 --out runs/quick
///   serl-bench --algo lapse --env hopper --no-recon          (a method's switches: see "Method switches" below)
///   serl-bench describe lapse                                (every option of a method, with its default)
///   serl-bench report runs/lapse-hopper runs/offline-hopper --plot table.png
///   serl-bench sweep configs/sweeps/table1-mujoco.toml --jobs 2   (a grid of runs, resumable)
///
/// Other examples:
///   serl-bench env list
///   serl-bench env info --env hopper
///   serl-bench env bench --env hopper --steps 200000
///   serl-bench env trace --env Hopper-v5 --state state.json --actions actions.json
///   serl-bench train --algo ppo --env hopper --steps 1000000 --seed 1 --out runs/ppo-hopper
///   serl-bench eval --policy runs/ppo-hopper --env hopper --episodes 10
///   serl-bench average --out runs/pong/policy-swa runs/pong/snapshots/700000 runs/pong
///   serl-bench plot --runs runs/ppo-hopper-s1 runs/ppo-hopper-s2 --smooth 10 --out hopper.png
///   serl-bench list evolutions
///   serl-bench env describe --env hopper --schedule paper --seed 0
///   serl-bench data collect --env hopper --schedule paper --stage 1 --out d1.npz
///   serl-bench plugin new ../my-algo
#[derive(Parser, Debug)]
#[command(
    name = "serl-bench",
    version,
    about,
    long_about,
    verbatim_doc_comment,
    args_conflicts_with_subcommands = true
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub run: run_cmd::RunArgs,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Environments: list, describe, benchmark, trace and check them.
    #[command(subcommand)]
    Env(env_cmd::EnvCommand),
    /// List what serl-bench knows: environments, evolution operators and schedules.
    List {
        #[arg(value_enum)]
        what: ListWhat,
    },
    /// Train a backbone online in M_0 (progress bar, metrics.csv, policy/, summary.json).
    Train(train_cmd::TrainArgs),
    /// Evaluate a saved policy with deterministic actions.
    Eval(train_cmd::EvalArgs),
    /// The mean of the weights of Q-network policies of one run (SWA's average), e.g. of the
    /// snapshots `train --keep-every` saved: a policy folder for `eval`.
    Average(average_cmd::AverageArgs),
    /// A grid of runs (methods × tasks × seeds) from a spec file, N at a time, resumable.
    Sweep(sweep_cmd::SweepArgs),
    /// Table 1 style Markdown table (mean ± std of the normalised score) of finished run folders.
    Report(run_cmd::ReportArgs),
    /// Plot learning curves of run folders (metrics.csv) as a PNG; seeds of one algo+env merged into mean ± std.
    Plot(plot_cmd::PlotArgs),
    /// Datasets D_n of paired observations: collect and inspect them.
    #[command(subcommand)]
    Data(data_cmd::DataCommand),
    /// What a method declares: presets, switches, per-stage columns, every option with its default.
    Describe {
        /// The method (`serl-bench list algos`).
        algo: String,
    },
    /// Plug-in crates: `plugin new DIR` writes one that builds outside this workspace.
    #[command(subcommand)]
    Plugin(plugin_cmd::PluginCommand),
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum ListWhat {
    Envs,
    Evolutions,
    Algos,
}

/// Parses the command line, runs it with the built-in algorithms, and turns errors into a message
/// and exit code 1.
pub fn main() -> std::process::ExitCode {
    main_with(serl_zoo::Zoo::builtin())
}

/// As [`main`], with the algorithms of `zoo`: the entry point for crates that register algorithms
/// of their own (see examples/plugin_algo.rs).
pub fn main_with(zoo: serl_zoo::Zoo) -> std::process::ExitCode {
    default_sigpipe();
    let cli = match parse_from(&zoo, std::env::args_os()) {
        Ok(c) => c,
        Err(e) => e.exit(),
    };
    match run_with(&zoo, cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Restores the default action of SIGPIPE (Rust ignores it, so `println!` panics when the reader
/// closes the pipe): `serl-bench describe lapse | head` then ends quietly, as other Unix tools do.
fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to SIG_DFL before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// The command line with a flag for every switch the methods of `zoo` declare (`--no-recon`,
/// `--fixed-kappa K`, …; a flag declared by several methods appears once).
pub fn command(zoo: &serl_zoo::Zoo) -> clap::Command {
    let mut cmd = Cli::command();
    let mut seen = Vec::new();
    for a in zoo.entries().flat_map(|m| &m.ablations) {
        if seen.contains(&a.flag) {
            continue;
        }
        seen.push(a.flag);
        let arg = Arg::new(a.flag)
            .long(a.flag)
            .help(a.help)
            .help_heading("Method switches");
        cmd = cmd.arg(match a.value {
            Some(v) => arg.value_name(v).num_args(1).action(ArgAction::Set),
            None => arg.action(ArgAction::SetTrue),
        });
    }
    cmd
}

/// Parses `args` (program name first) against [`command`]`(zoo)`.
pub fn parse_from<I, T>(zoo: &serl_zoo::Zoo, args: I) -> Result<Cli, clap::Error>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let m = command(zoo).try_get_matches_from(args)?;
    let mut cli = Cli::from_arg_matches(&m)?;
    cli.run.ablations = given_switches(zoo, &m);
    Ok(cli)
}

/// The declared switches present in `m`, with their values.
fn given_switches(zoo: &serl_zoo::Zoo, m: &ArgMatches) -> Vec<(String, Option<String>)> {
    let mut out: Vec<(String, Option<String>)> = Vec::new();
    for a in zoo.entries().flat_map(|e| &e.ablations) {
        if out.iter().any(|(f, _)| f == a.flag) {
            continue;
        }
        let given = match a.value {
            Some(_) => m.get_one::<String>(a.flag).map(|v| Some(v.clone())),
            None => m.get_flag(a.flag).then_some(None),
        };
        if let Some(v) = given {
            out.push((a.flag.to_string(), v));
        }
    }
    out
}

/// Runs a parsed command line with the built-in algorithms.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    run_with(&serl_zoo::Zoo::builtin(), cli)
}

/// Runs a parsed command line with the algorithms of `zoo`.
pub fn run_with(zoo: &serl_zoo::Zoo, cli: Cli) -> anyhow::Result<()> {
    let Some(command) = cli.command else {
        return run_cmd::run(zoo, &cli.run);
    };
    match command {
        Command::Report(a) => run_cmd::report(zoo, &a),
        Command::Sweep(a) => sweep_cmd::run(zoo, &a),
        Command::Describe { algo } => describe_cmd::describe(zoo, &algo),
        Command::List {
            what: ListWhat::Algos,
        } => {
            println!("algorithms (serl-bench --algo NAME --env ID):");
            run_cmd::list_algos(zoo);
            Ok(())
        }
        Command::Env(cmd) => env_cmd::run(cmd),
        Command::Data(cmd) => data_cmd::run(cmd),
        Command::Train(a) => train_cmd::train(&a),
        Command::Eval(a) => train_cmd::eval(&a),
        Command::Average(a) => average_cmd::run(&a),
        Command::Plot(a) => plot_cmd::run(a),
        Command::Plugin(cmd) => plugin_cmd::run(cmd),
        Command::List {
            what: ListWhat::Envs,
        } => env_cmd::run(env_cmd::EnvCommand::List),
        Command::List {
            what: ListWhat::Evolutions,
        } => {
            println!("operators (use in a schedule file as `op = \"<name>\"`):");
            for (n, d) in serl_evolutions::schedule::OPERATORS {
                println!("  {n:<18} {d}");
            }
            println!("schedules (--schedule NAME, or a path to a TOML file):");
            for (n, d) in serl_evolutions::schedule::SCHEDULES {
                println!("  {n:<18} {d}");
            }
            Ok(())
        }
    }
}
