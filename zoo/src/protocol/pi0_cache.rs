//! The π_0 cache: pretrained policies under `cache/<env>-<key>-s<seed>/`, keyed by the env, the
//! seed and a hash (FNV-1a) of the agent's resolved pretraining config
//! ([`crate::Agent::pretrain_key`]), so that every method and ablation with equal pretraining
//! reuses one π_0. An entry is complete when its `done` file exists; it is written under a name
//! of this process and renamed into place, so that a run never reads a half-written entry, under
//! a lock file per entry ([`super::lock_file`], safe on a shared filesystem), so that runs
//! needing the same π_0 at once — on one machine or on a cluster's nodes — train it once.
use crate::agent::{Agent, Report};
use crate::config::fnv1a;
use crate::error::{Result, io};
use crate::protocol::lock_file::{LockFile, LockTimes, LockWait};
use crate::protocol::{Event, RunSpec};
use std::path::{Path, PathBuf};

/// The cache entry of `agent`'s π_0 for `spec.env` and `seed` (its first part's, for an agent
/// with several: [`crate::Agent::pretrain_parts`]).
pub fn entry(spec: &RunSpec, agent: &dyn Agent, seed: u64) -> (String, PathBuf) {
    let parts = agent.pretrain_parts();
    part_entry(spec, parts.first().map_or("", |k| k.as_str()), seed)
}

/// The cache entry of the π_0 part whose pretraining key is `key`.
fn part_entry(spec: &RunSpec, key: &str, seed: u64) -> (String, PathBuf) {
    let name = format!("{}-{:016x}-s{seed}", spec.env, fnv1a(key));
    let dir = spec.cache.join(&name);
    (name, dir)
}

/// Loads π_0 into `agent` from the cache, or pretrains it (resuming a pretraining cut short in
/// `seed_dir/pi0-train`) and fills the cache; π_0's training curve is copied into `seed_dir`
/// either way. Each part of an agent's π_0 ([`crate::Agent::pretrain_parts`]) is its own entry,
/// obtained in order. Returns the pretraining's report (empty from the cache) and whether it
/// all came from the cache.
pub fn obtain(
    spec: &RunSpec,
    agent: &mut dyn Agent,
    seed: u64,
    seed_dir: &Path,
    ui: &mut dyn FnMut(Event),
) -> Result<(Report, bool)> {
    let (mut report, mut cached) = (Report::new(), true);
    for (part, key) in agent.pretrain_parts().iter().enumerate() {
        let (rep, hit) = obtain_part(spec, agent, part, key, seed, seed_dir, ui)?;
        report.extend(rep);
        cached &= hit;
    }
    Ok((report, cached))
}

/// [`obtain`] for part `part` (pretraining key `key`); part 0 trains in `seed_dir/pi0-train`
/// and gives the run its training curve, part i > 0 trains in `seed_dir/pi0-train-<i>`.
fn obtain_part(
    spec: &RunSpec,
    agent: &mut dyn Agent,
    part: usize,
    key: &str,
    seed: u64,
    seed_dir: &Path,
    ui: &mut dyn FnMut(Event),
) -> Result<(Report, bool)> {
    let (name, cache_dir) = part_entry(spec, key, seed);
    let train_dir = match part {
        0 => seed_dir.join("pi0-train"),
        i => seed_dir.join(format!("pi0-train-{i}")),
    };
    let _lock = lock(&spec.cache, &name, seed, ui)?;
    if cache_dir.join("done").is_file() {
        // A pretraining of this seed cut short before another run filled the cache.
        let _ = std::fs::remove_dir_all(&train_dir);
        agent.load_pretrained_part(part, &cache_dir, &spec.env)?;
        ui(Event::Message(format!(
            "seed {seed}: π_0{} from the cache {}{}",
            part_label(part),
            cache_dir.display(),
            trained_elsewhere(&cache_dir)
        )));
        if part == 0 {
            copy_curve(&cache_dir, seed_dir);
        }
        return Ok((Report::new(), true));
    }
    // Trained in the run folder (an interrupted pretraining resumes from its checkpoint there),
    // then written under a name of this process and renamed into the cache unless another run
    // filled the entry meanwhile (runs of several methods may pretrain in parallel).
    let rep = agent.pretrain_part(part, &spec.env, seed, &train_dir, &mut |p, f| {
        ui(Event::Progress {
            part: p,
            fraction: f,
        })
    })?;
    let tmp = spec
        .cache
        .join(format!("{name}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    agent.save_pretrained_part(part, &tmp)?;
    if train_dir.join("metrics.csv").is_file() {
        std::fs::copy(train_dir.join("metrics.csv"), tmp.join("metrics.csv"))
            .map_err(io("writing the π_0 cache"))?;
    }
    std::fs::write(tmp.join(ARITHMETIC), super::arithmetic())
        .map_err(io("writing the π_0 cache"))?;
    std::fs::write(tmp.join("done"), key).map_err(io("writing the π_0 cache"))?;
    if cache_dir.join("done").is_file() {
        let _ = std::fs::remove_dir_all(&tmp);
    } else {
        let _ = std::fs::remove_dir_all(&cache_dir);
        std::fs::rename(&tmp, &cache_dir).map_err(io("filling the π_0 cache"))?;
    }
    let _ = std::fs::remove_dir_all(&train_dir);
    if part == 0 {
        copy_curve(&cache_dir, seed_dir);
    }
    Ok((rep, false))
}

/// The file of an entry that holds the arithmetic fingerprint of the machine that trained it
/// (entries written before 2026-12-22 have none).
const ARITHMETIC: &str = "arithmetic";

/// `""`, or a note that the entry was trained on a machine of another arithmetic fingerprint (the
/// policy is the same; retraining it here would give another one).
fn trained_elsewhere(entry: &Path) -> String {
    match std::fs::read_to_string(entry.join(ARITHMETIC)) {
        Ok(fp) if fp.trim() != super::arithmetic() => format!(
            " (trained on arithmetic fingerprint {}, this machine's is {})",
            fp.trim(),
            super::arithmetic()
        ),
        _ => String::new(),
    }
}

/// `""` for π_0's first part, ` (part i)` for the others.
fn part_label(part: usize) -> String {
    match part {
        0 => String::new(),
        i => format!(" (part {i})"),
    }
}

/// Takes `<cache>/<key>.lock` for this process, waiting while another live process holds it:
/// runs that need the same π_0 at once train it once (the first; the others then load its entry).
/// A lock left by a killed run is taken over ([`super::lock_file`]: at once on this host, after
/// the stale time from another node), and the half-written `.partial-*` entries it left are
/// removed once the lock is held.
fn lock(cache: &Path, key: &str, seed: u64, ui: &mut dyn FnMut(Event)) -> Result<LockFile> {
    std::fs::create_dir_all(cache).map_err(io("creating the π_0 cache"))?;
    let path = cache.join(format!("{key}.lock"));
    let lock = LockFile::acquire(&path, LockTimes::default(), &mut |w| {
        ui(Event::Message(match w {
            LockWait::Held(o) => format!(
                "seed {seed}: waiting for another run training this π_0 ({o}; {})",
                path.display()
            ),
            LockWait::TookOver(o) => format!(
                "seed {seed}: took over the π_0 lock {} left by a run that stopped ({o})",
                path.display()
            ),
        }))
    })?;
    let partial = format!("{key}.partial-");
    for e in std::fs::read_dir(cache).into_iter().flatten().flatten() {
        if e.file_name().to_string_lossy().starts_with(&partial) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
    Ok(lock)
}

/// Copies π_0's training curve from its cache entry into the seed folder (`pi0-metrics.csv`).
fn copy_curve(cache_dir: &Path, seed_dir: &Path) {
    if cache_dir.join("metrics.csv").is_file() {
        let _ = std::fs::copy(
            cache_dir.join("metrics.csv"),
            seed_dir.join("pi0-metrics.csv"),
        );
    }
}
