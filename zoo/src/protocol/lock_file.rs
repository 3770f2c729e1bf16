//! Lock files that work on a shared filesystem (NFS, Lustre) as well as on a local disk: the π_0
//! cache's entries and the run folders are guarded by them, so that concurrent jobs of a sweep —
//! on one machine or on several nodes of a cluster — never train the same π_0 twice or run one
//! run folder twice at once.
//!
//! - **Taking** a lock: its owner (host, pid, a random token, start time, a heartbeat counter) is
//!   written to a file of its own and hard-linked to `<name>.lock`; `link(2)` is atomic and fails
//!   when the target exists, on NFS too (where `O_EXCL` and advisory locks were long unreliable).
//! - **Holding** it: a thread rewrites the owner with the next heartbeat every
//!   [`LockTimes::heartbeat`]; dropping the [`LockFile`] stops it and removes the file.
//! - **Stale** locks, left by a job killed mid-work: a waiter takes a lock over when its owner's
//!   process is gone (same host: no `/proc/<pid>`), or when the file has not changed for
//!   [`LockTimes::stale_after`] by the waiter's own clock (any host: no clock of another node is
//!   trusted), or at once when the file is empty (a leftover of the advisory locks of earlier
//!   versions; this protocol never leaves one empty). A take-over is itself guarded by
//!   `<name>.lock.takeover` (taken by link, stale after the same time), so two waiters never
//!   both take one lock over; the taker re-reads the lock under the guard and removes it only if
//!   it is still the one it judged stale.
use crate::error::{Result, ZooError, io};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Who holds a lock, as written in the lock file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LockOwner {
    pub host: String,
    pub pid: u32,
    /// Unique per acquisition: a lock is the one judged stale only if its token is unchanged.
    pub token: String,
    /// Unix time (s) at which it was taken, for people reading the file.
    pub since: u64,
    /// Incremented by the holder every heartbeat.
    pub beat: u64,
}

impl std::fmt::Display for LockOwner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "pid {} on {} since unix time {}",
            self.pid, self.host, self.since
        )
    }
}

/// How often a holder beats and when a silent lock counts as stale.
#[derive(Clone, Copy, Debug)]
pub struct LockTimes {
    pub heartbeat: Duration,
    pub stale_after: Duration,
    pub poll: Duration,
}

impl Default for LockTimes {
    /// Heartbeat 10 s, stale after 120 s of silence, poll 0.5 s; `SERL_BENCH_LOCK_STALE_SECS`
    /// overrides the stale time (the heartbeat is then a twelfth of it).
    fn default() -> Self {
        let stale = std::env::var("SERL_BENCH_LOCK_STALE_SECS")
            .ok()
            .and_then(|s| s.parse::<f64>().ok())
            .filter(|s| *s > 0.0)
            .unwrap_or(120.0);
        Self {
            heartbeat: Duration::from_secs_f64(stale / 12.0),
            stale_after: Duration::from_secs_f64(stale),
            poll: Duration::from_millis(500),
        }
    }
}

/// A held lock; dropping it releases the lock.
#[derive(Debug)]
pub struct LockFile {
    path: PathBuf,
    owner: LockOwner,
    stop: Arc<AtomicBool>,
    beat: Option<std::thread::JoinHandle<()>>,
}

/// What [`LockFile::acquire`] reports while it waits.
pub enum LockWait<'a> {
    /// Another live process holds the lock.
    Held(&'a LockOwner),
    /// A stale lock was taken over.
    TookOver(&'a LockOwner),
}

impl LockFile {
    /// Takes the lock at `path`, waiting while a live owner holds it; `on_wait` hears of the
    /// first wait and of every take-over.
    pub fn acquire(
        path: &Path,
        times: LockTimes,
        on_wait: &mut dyn FnMut(LockWait),
    ) -> Result<LockFile> {
        let mut watch = Watch::default();
        let mut told = false;
        loop {
            match Self::try_acquire_once(path, times, &mut watch, on_wait)? {
                Ok(lock) => return Ok(lock),
                Err(owner) => {
                    if !told {
                        if let Some(o) = &owner {
                            on_wait(LockWait::Held(o));
                        }
                        told = true;
                    }
                }
            }
            std::thread::sleep(times.poll);
        }
    }

    /// Takes the lock at `path` if it is free or stale; returns its live owner otherwise.
    pub fn try_acquire(
        path: &Path,
        times: LockTimes,
    ) -> Result<std::result::Result<LockFile, Option<LockOwner>>> {
        Self::try_acquire_once(path, times, &mut Watch::default(), &mut |_| {})
    }

    fn try_acquire_once(
        path: &Path,
        times: LockTimes,
        watch: &mut Watch,
        on_wait: &mut dyn FnMut(LockWait),
    ) -> Result<std::result::Result<LockFile, Option<LockOwner>>> {
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .map_err(io(format!("creating {}", parent.display())))?;
        }
        let owner = LockOwner::new();
        if link_new(path, &owner)? {
            return Ok(Ok(Self::hold(path, owner, times)));
        }
        let current = read_owner(path);
        if watch.is_stale(path, current.as_ref(), times) && take_over(path, current.as_ref())? {
            if let Some(o) = &current {
                on_wait(LockWait::TookOver(o));
            }
            *watch = Watch::default();
            return Self::try_acquire_once(path, times, watch, on_wait);
        }
        Ok(Err(current))
    }

    fn hold(path: &Path, owner: LockOwner, times: LockTimes) -> LockFile {
        let stop = Arc::new(AtomicBool::new(false));
        let (p, mut o, s) = (path.to_path_buf(), owner.clone(), stop.clone());
        let beat = std::thread::spawn(move || {
            let mut last = Instant::now();
            while !s.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(50).min(times.heartbeat));
                if last.elapsed() >= times.heartbeat {
                    o.beat += 1;
                    rewrite(&p, &o);
                    last = Instant::now();
                }
            }
        });
        LockFile {
            path: path.to_path_buf(),
            owner,
            stop,
            beat: Some(beat),
        }
    }

    /// The owner this lock was taken as.
    pub fn owner(&self) -> &LockOwner {
        &self.owner
    }
}

impl Drop for LockFile {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(b) = self.beat.take() {
            let _ = b.join();
        }
        // Remove the file only while it is still ours (a holder silent for longer than the
        // stale time may have been taken over).
        if read_owner(&self.path).is_some_and(|o| o.token == self.owner.token) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

impl LockOwner {
    fn new() -> Self {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        let pid = std::process::id();
        Self {
            host: host_name(),
            pid,
            token: format!("{:x}-{pid:x}-{:x}", now.as_nanos(), rand::random::<u64>()),
            since: now.as_secs(),
            beat: 0,
        }
    }

    /// Whether the owner is a process of this host that no longer exists.
    fn is_dead_here(&self) -> bool {
        cfg!(target_os = "linux")
            && self.host == host_name()
            && Path::new("/proc/self").exists()
            && !Path::new("/proc").join(self.pid.to_string()).exists()
    }
}

/// This machine's host name (as the lock files name their owners).
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .or_else(|_| std::env::var("HOSTNAME"))
        .unwrap_or_else(|_| "unknown-host".into())
}

/// A waiter's view of one lock file over time: the content last seen and since when.
#[derive(Default)]
struct Watch {
    seen: Option<(Vec<u8>, Instant)>,
}

impl Watch {
    fn is_stale(&mut self, path: &Path, owner: Option<&LockOwner>, times: LockTimes) -> bool {
        if owner.is_some_and(|o| o.is_dead_here()) {
            return true;
        }
        let bytes = std::fs::read(path).unwrap_or_default();
        if bytes.is_empty() && path.exists() {
            // Never a lock of this protocol (its files are linked or renamed in whole): an empty
            // file left by the advisory-lock implementation of earlier versions.
            return true;
        }
        match &self.seen {
            Some((b, t)) if *b == bytes => t.elapsed() >= times.stale_after,
            _ => {
                self.seen = Some((bytes, Instant::now()));
                false
            }
        }
    }
}

/// Writes `owner` to a file of its own and hard-links it to `path`: true if this made the lock.
fn link_new(path: &Path, owner: &LockOwner) -> Result<bool> {
    let tmp = side_file(path, &owner.token);
    let text = serde_json::to_string(owner).expect("a lock owner serialises");
    std::fs::write(&tmp, text).map_err(io(format!("writing {}", tmp.display())))?;
    let made = std::fs::hard_link(&tmp, path);
    let _ = std::fs::remove_file(&tmp);
    match made {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
        Err(e) => Err(ZooError::Io {
            context: format!("taking the lock {}", path.display()),
            cause: e,
        }),
    }
}

/// The holder's heartbeat: the owner with its new beat, written over the lock file through a
/// side file and a rename — unless the lock was taken over (then it is left alone).
fn rewrite(path: &Path, owner: &LockOwner) {
    if read_owner(path).is_none_or(|o| o.token != owner.token) {
        return;
    }
    let tmp = side_file(path, &format!("{}-beat", owner.token));
    if std::fs::write(&tmp, serde_json::to_string(owner).unwrap_or_default()).is_ok()
        && std::fs::rename(&tmp, path).is_err()
    {
        let _ = std::fs::remove_file(&tmp);
    }
}

/// Removes a stale lock under the take-over guard if it is still the owner judged stale.
fn take_over(path: &Path, judged: Option<&LockOwner>) -> Result<bool> {
    let guard = path.with_extension("lock.takeover");
    let me = LockOwner::new();
    if !link_new(&guard, &me)? {
        let stale_guard = std::fs::metadata(&guard)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age > Duration::from_secs(60));
        if stale_guard {
            let _ = std::fs::remove_file(&guard);
        }
        return Ok(false);
    }
    let still = read_owner(path);
    let same = match (judged, &still) {
        (Some(j), Some(s)) => j.token == s.token && j.beat == s.beat,
        (None, None) => true,
        _ => false,
    };
    if same {
        let _ = std::fs::remove_file(path);
    }
    let _ = std::fs::remove_file(&guard);
    Ok(same)
}

fn side_file(path: &Path, tag: &str) -> PathBuf {
    let name = path
        .file_name()
        .map_or("lock".into(), |n| n.to_string_lossy());
    path.with_file_name(format!(".{name}.{tag}"))
}

/// The owner written in the lock file (None when it is missing or being rewritten).
pub fn read_owner(path: &Path) -> Option<LockOwner> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("serl-lock-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn fast() -> LockTimes {
        LockTimes {
            heartbeat: Duration::from_millis(50),
            stale_after: Duration::from_millis(400),
            poll: Duration::from_millis(20),
        }
    }

    fn plant(path: &Path, host: &str, pid: u32) {
        let o = LockOwner {
            host: host.into(),
            pid,
            token: "planted".into(),
            since: 0,
            beat: 0,
        };
        std::fs::write(path, serde_json::to_string(&o).unwrap()).unwrap();
    }

    #[test]
    fn a_held_lock_is_refused_and_freed_on_drop() {
        let d = scratch("held");
        let p = d.join("x.lock");
        let a = LockFile::try_acquire(&p, fast()).unwrap().unwrap();
        // Heartbeats keep it alive well past the stale time.
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(900) {
            let got = LockFile::try_acquire(&p, fast()).unwrap();
            assert_eq!(got.unwrap_err().unwrap().token, a.owner().token);
            std::thread::sleep(Duration::from_millis(30));
        }
        assert!(read_owner(&p).unwrap().beat > 3, "the holder beats");
        drop(a);
        assert!(!p.exists());
        assert!(LockFile::try_acquire(&p, fast()).unwrap().is_ok());
        let left: Vec<_> = std::fs::read_dir(&d).unwrap().flatten().collect();
        assert!(left.is_empty(), "no side files left: {left:?}");
    }

    #[test]
    fn a_dead_owner_on_this_host_is_taken_over_at_once() {
        let d = scratch("dead");
        let p = d.join("x.lock");
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        child.wait().unwrap();
        plant(&p, &host_name(), pid);
        let mut took = false;
        let t0 = Instant::now();
        let lock = LockFile::acquire(&p, fast(), &mut |w| {
            took |= matches!(w, LockWait::TookOver(o) if o.pid == pid)
        })
        .unwrap();
        assert!(took);
        assert!(t0.elapsed() < fast().stale_after, "no wait for silence");
        assert_eq!(read_owner(&p).unwrap().token, lock.owner().token);
    }

    #[test]
    fn an_empty_lock_file_of_earlier_versions_is_taken_over_at_once() {
        let d = scratch("empty");
        let p = d.join("x.lock");
        std::fs::write(&p, "").unwrap();
        let t0 = Instant::now();
        let _lock = LockFile::acquire(&p, fast(), &mut |_| {}).unwrap();
        assert!(t0.elapsed() < fast().stale_after);
    }

    #[test]
    fn a_silent_owner_elsewhere_is_taken_over_after_the_stale_time() {
        let d = scratch("silent");
        let p = d.join("x.lock");
        plant(&p, "another-node", 1);
        assert!(
            LockFile::try_acquire(&p, fast()).unwrap().is_err(),
            "not stale yet"
        );
        let t0 = Instant::now();
        let _lock = LockFile::acquire(&p, fast(), &mut |_| {}).unwrap();
        assert!(t0.elapsed() >= fast().stale_after);
    }

    #[test]
    fn waiters_in_threads_hold_the_lock_one_at_a_time() {
        let d = scratch("threads");
        let p = d.join("x.lock");
        let inside = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let handles: Vec<_> = (0..4)
            .map(|_| {
                let (p, inside) = (p.clone(), inside.clone());
                std::thread::spawn(move || {
                    for _ in 0..3 {
                        let _l = LockFile::acquire(&p, fast(), &mut |_| {}).unwrap();
                        assert_eq!(inside.fetch_add(1, Ordering::SeqCst), 0);
                        std::thread::sleep(Duration::from_millis(10));
                        inside.fetch_sub(1, Ordering::SeqCst);
                    }
                })
            })
            .collect();
        for h in handles {
            h.join().unwrap();
        }
    }
}
