//! The plug-in example (examples/plugin_algo.rs) built into this test: it registers an algorithm
//! of its own in a zoo and runs it through serl-bench's command line front end.
#[allow(dead_code)]
#[path = "../examples/plugin_algo.rs"]
mod plugin_algo;

use clap::Parser;
use serl_bench::cli::{Cli, run_with};
use serl_bench::zoo::Zoo;

#[test]
fn a_third_party_algorithm_runs_through_the_cli() {
    let mut zoo = Zoo::builtin();
    plugin_algo::register(&mut zoo);
    assert!(zoo.names().contains(&"linear-recon"));
    let dir = std::env::temp_dir().join(format!("serl-bench-plugin-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (out, cache) = (dir.join("run"), dir.join("cache"));
    let args = [
        "serl-bench",
        "--algo",
        "linear-recon",
        "--env",
        "hopper",
        "--preset",
        "quick",
        "--stages",
        "2",
        "--out",
        out.to_str().unwrap(),
        "--cache",
        cache.to_str().unwrap(),
    ];
    run_with(&zoo, Cli::parse_from(args)).unwrap();
    let r = serl_bench::zoo::protocol::load_results(&out).unwrap();
    assert_eq!(r.algo, "linear-recon");
    assert_eq!(r.seeds[0].stages.len(), 2);
    // Stage 2 is a rotation: a linear map undoes it almost exactly.
    let mse = r.seeds[0].stages[1].report["recon/mse"];
    assert!(mse < 1e-3, "rotation not undone: mse {mse}");
    assert!(r.score_mean.is_finite());
    // The built-in zoo does not know it.
    let e = run_with(&Zoo::builtin(), Cli::parse_from(args)).unwrap_err();
    assert!(
        e.to_string().contains("unknown algorithm `linear-recon`"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
