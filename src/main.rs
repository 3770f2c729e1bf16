//! The `serl-bench` command line. See `serl-bench --help`.
fn main() -> std::process::ExitCode {
    serl_bench::cli::main()
}
