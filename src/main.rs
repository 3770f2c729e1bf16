//! The `serl-bench` command line. See `serl-bench --help`.

/// mimalloc instead of the system allocator: glibc's malloc gives the pages of freed frames back
/// to the kernel at every step once more than 128 KiB sit free at the top of its heap, so a vector
/// env over the arcade games (several 100 KB frames alive per step) spent most of its time in page
/// faults (docs/performance.md).
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;
fn main() -> std::process::ExitCode {
    serl_bench::cli::main()
}
