//! Vector environments: N copies stepped together with autoreset (Gymnasium's `SyncVectorEnv`,
//! with the work optionally spread over worker threads like `AsyncVectorEnv`).
use crate::core::{Action, Env, Info, Obs};
use crate::error::{EnvError, Result};
use crate::kwargs::Kwargs;
use crate::spaces::Space;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex, RwLock};
use std::thread::JoinHandle;

/// When a finished sub-environment is reset (Gymnasium 1.x `AutoresetMode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum AutoresetMode {
    /// The step after the last one resets the env and returns its first observation, with reward 0
    /// and `terminated = truncated = false`; that step's action is ignored (Gymnasium's default).
    #[default]
    NextStep,
    /// The last step resets at once: `obs` is the next episode's first observation and
    /// `final_obs` holds the episode's last one.
    SameStep,
}

/// The batched result of [`VectorEnv::step`].
#[derive(Clone, Debug, Default)]
pub struct VectorStep {
    pub obs: Vec<Obs>,
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    pub infos: Vec<Info>,
    /// `SameStep` mode: the last observation of each episode that ended at this step.
    pub final_obs: Vec<Option<Obs>>,
}

struct SlotOut {
    obs: Obs,
    reward: f64,
    terminated: bool,
    truncated: bool,
    info: Info,
    final_obs: Option<Obs>,
}

struct Slot {
    env: Box<dyn Env>,
    pending_reset: bool,
}

impl Slot {
    fn step(&mut self, action: &Action, mode: AutoresetMode) -> Result<SlotOut> {
        if self.pending_reset {
            self.pending_reset = false;
            let (obs, info) = self.env.reset(None)?;
            return Ok(SlotOut {
                obs,
                reward: 0.0,
                terminated: false,
                truncated: false,
                info,
                final_obs: None,
            });
        }
        let s = self.env.step(action)?;
        let mut out = SlotOut {
            obs: s.obs,
            reward: s.reward,
            terminated: s.terminated,
            truncated: s.truncated,
            info: s.info,
            final_obs: None,
        };
        if out.terminated || out.truncated {
            match mode {
                AutoresetMode::NextStep => self.pending_reset = true,
                AutoresetMode::SameStep => {
                    let (obs, _) = self.env.reset(None)?;
                    out.final_obs = Some(std::mem::replace(&mut out.obs, obs));
                }
            }
        }
        Ok(out)
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        self.pending_reset = false;
        self.env.reset(seed)
    }
}

/// What one round asks of every sub-environment.
enum Job {
    Idle,
    Reset(Vec<Option<u64>>),
    Step(Vec<Action>),
}

enum Out {
    Reset(Obs, Info),
    Step(SlotOut),
}

/// State shared by the calling thread and the worker threads. Sub-environments are claimed one at
/// a time from `next`, so whoever is free steps the next copy: the round ends when the last copy is
/// done, not when the slowest fixed chunk is (reset-heavy chunks would otherwise hold everyone up).
struct Shared {
    slots: Vec<Mutex<Slot>>,
    outs: Vec<Mutex<Option<Result<Out>>>>,
    job: RwLock<Job>,
    next: AtomicUsize,
    mode: AutoresetMode,
}

impl Shared {
    /// Claims and runs sub-environments until none is left in this round.
    fn work(&self) {
        let job = self.job.read().unwrap_or_else(|e| e.into_inner());
        loop {
            let i = self.next.fetch_add(1, Ordering::AcqRel);
            if i >= self.slots.len() {
                break;
            }
            let mut slot = self.slots[i].lock().unwrap_or_else(|e| e.into_inner());
            let out = match &*job {
                Job::Idle => continue,
                Job::Reset(seeds) => slot.reset(seeds[i]).map(|(o, info)| Out::Reset(o, info)),
                Job::Step(actions) => slot.step(&actions[i], self.mode).map(Out::Step),
            };
            *self.outs[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(out);
        }
    }
}

struct Worker {
    go: Sender<()>,
    done: Receiver<()>,
    handle: Option<JoinHandle<()>>,
}

enum Backend {
    Local(Vec<Slot>),
    Pool {
        shared: Arc<Shared>,
        workers: Vec<Worker>,
    },
}

/// `num_envs` copies of an environment stepped in lockstep.
///
/// With `workers > 1`, the calling thread and `workers - 1` threads share each round's copies,
/// claiming them one at a time. Every copy keeps its own generator and results come back in env
/// order, so the outcome does not depend on `workers`.
pub struct VectorEnv {
    backend: Backend,
    num_envs: usize,
    mode: AutoresetMode,
    obs_space: Space,
    act_space: Space,
}

impl VectorEnv {
    /// Wraps existing envs (all with the same spaces).
    pub fn new(envs: Vec<Box<dyn Env>>, workers: usize, mode: AutoresetMode) -> Result<Self> {
        let first = envs
            .first()
            .ok_or_else(|| EnvError::Invalid("a vector env needs at least one env".into()))?;
        let (obs_space, act_space) = (
            first.observation_space().clone(),
            first.action_space().clone(),
        );
        if envs
            .iter()
            .any(|e| *e.observation_space() != obs_space || *e.action_space() != act_space)
        {
            return Err(EnvError::Invalid(
                "all envs of a vector env must have the same spaces".into(),
            ));
        }
        let num_envs = envs.len();
        let workers = workers.clamp(1, num_envs);
        let slots: Vec<Slot> = envs
            .into_iter()
            .map(|env| Slot {
                env,
                pending_reset: false,
            })
            .collect();
        let backend = if workers == 1 {
            Backend::Local(slots)
        } else {
            let shared = Arc::new(Shared {
                outs: (0..num_envs).map(|_| Mutex::new(None)).collect(),
                slots: slots.into_iter().map(Mutex::new).collect(),
                job: RwLock::new(Job::Idle),
                next: AtomicUsize::new(num_envs),
                mode,
            });
            let workers = (1..workers)
                .map(|k| spawn_worker(k, shared.clone()))
                .collect();
            Backend::Pool { shared, workers }
        };
        Ok(Self {
            backend,
            num_envs,
            mode,
            obs_space,
            act_space,
        })
    }
    /// `gym.make_vec(id, num_envs)`: `num_envs` copies made with the same keywords.
    pub fn make(
        id: &str,
        kwargs: &Kwargs,
        num_envs: usize,
        workers: usize,
        mode: AutoresetMode,
    ) -> Result<Self> {
        let envs = (0..num_envs)
            .map(|_| crate::make_with(id, kwargs))
            .collect::<Result<Vec<_>>>()?;
        Self::new(envs, workers, mode)
    }
    pub fn num_envs(&self) -> usize {
        self.num_envs
    }
    /// Observation space of one sub-environment.
    pub fn single_observation_space(&self) -> &Space {
        &self.obs_space
    }
    pub fn single_action_space(&self) -> &Space {
        &self.act_space
    }
    /// Resets every copy; with `Some(seed)`, copy `i` is seeded `seed + i` (as Gymnasium does).
    pub fn reset(&mut self, seed: Option<u64>) -> Result<(Vec<Obs>, Vec<Info>)> {
        let seeds: Vec<Option<u64>> = (0..self.num_envs)
            .map(|i| seed.map(|s| s.wrapping_add(i as u64)))
            .collect();
        let pairs: Vec<(Obs, Info)> = match &mut self.backend {
            Backend::Local(slots) => slots
                .iter_mut()
                .zip(&seeds)
                .map(|(s, seed)| s.reset(*seed))
                .collect::<Result<_>>()?,
            Backend::Pool { shared, workers } => round(shared, workers, Job::Reset(seeds))?
                .into_iter()
                .map(|o| match o {
                    Out::Reset(obs, info) => (obs, info),
                    Out::Step(_) => unreachable!("a reset round returns resets"),
                })
                .collect(),
        };
        Ok(pairs.into_iter().unzip())
    }
    /// Steps every copy with its action (autoresetting finished ones per the mode).
    pub fn step(&mut self, actions: &[Action]) -> Result<VectorStep> {
        if actions.len() != self.num_envs {
            return Err(EnvError::Invalid(format!(
                "{} actions for {} envs",
                actions.len(),
                self.num_envs
            )));
        }
        let mode = self.mode;
        let outs: Vec<SlotOut> = match &mut self.backend {
            Backend::Local(slots) => slots
                .iter_mut()
                .zip(actions)
                .map(|(s, a)| s.step(a, mode))
                .collect::<Result<_>>()?,
            Backend::Pool { shared, workers } => {
                round(shared, workers, Job::Step(actions.to_vec()))?
                    .into_iter()
                    .map(|o| match o {
                        Out::Step(s) => s,
                        Out::Reset(..) => unreachable!("a step round returns steps"),
                    })
                    .collect()
            }
        };
        let mut v = VectorStep::default();
        for o in outs {
            v.obs.push(o.obs);
            v.rewards.push(o.reward);
            v.terminated.push(o.terminated);
            v.truncated.push(o.truncated);
            v.infos.push(o.info);
            v.final_obs.push(o.final_obs);
        }
        Ok(v)
    }
}

/// Runs one round on the pool: publish the job, wake the workers, work along, wait, collect.
fn round(shared: &Shared, workers: &[Worker], job: Job) -> Result<Vec<Out>> {
    *shared.job.write().unwrap_or_else(|e| e.into_inner()) = job;
    shared.next.store(0, Ordering::Release);
    for w in workers {
        w.go.send(()).map_err(|_| dead())?;
    }
    shared.work();
    for w in workers {
        recv_spin(&w.done).map_err(|_| dead())?;
    }
    let mut out = Vec::with_capacity(shared.outs.len());
    let mut first_err = None;
    for o in &shared.outs {
        match o.lock().unwrap_or_else(|e| e.into_inner()).take() {
            Some(Ok(v)) => out.push(v),
            Some(Err(e)) => first_err = first_err.or(Some(e)),
            None => return Err(dead()),
        }
    }
    match first_err {
        Some(e) => Err(e),
        None => Ok(out),
    }
}

fn spawn_worker(k: usize, shared: Arc<Shared>) -> Worker {
    let (go, go_rx) = channel::<()>();
    let (done_tx, done) = channel::<()>();
    let handle = std::thread::Builder::new()
        .name(format!("vector-env-{k}"))
        .spawn(move || {
            while recv_spin(&go_rx).is_ok() {
                shared.work();
                if done_tx.send(()).is_err() {
                    break;
                }
            }
        })
        .expect("spawning a vector-env worker thread");
    Worker {
        go,
        done,
        handle: Some(handle),
    }
}

/// Receives with a short spin before blocking. On virtual machines a blocked thread can take tens
/// of microseconds to wake, which is comparable with a whole env step; both sides of a vector-env
/// round expect the other's message soon, so a brief spin keeps the two cores busy.
fn recv_spin<T>(rx: &Receiver<T>) -> std::result::Result<T, std::sync::mpsc::RecvError> {
    use std::sync::mpsc::TryRecvError;
    let start = std::time::Instant::now();
    loop {
        for _ in 0..64 {
            match rx.try_recv() {
                Ok(v) => return Ok(v),
                Err(TryRecvError::Disconnected) => return Err(std::sync::mpsc::RecvError),
                Err(TryRecvError::Empty) => std::hint::spin_loop(),
            }
        }
        if start.elapsed() > std::time::Duration::from_millis(2) {
            return rx.recv();
        }
    }
}

fn dead() -> EnvError {
    EnvError::Invalid("a vector-env worker thread stopped unexpectedly".into())
}

impl Drop for VectorEnv {
    fn drop(&mut self) {
        if let Backend::Pool { workers, .. } = &mut self.backend {
            for w in workers.iter_mut() {
                let (go, _) = channel();
                drop(std::mem::replace(&mut w.go, go));
                if let Some(h) = w.handle.take() {
                    let _ = h.join();
                }
            }
        }
    }
}
