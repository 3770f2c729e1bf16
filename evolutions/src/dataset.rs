//! The paper's dataset D_n = {(s_n, s_{n+1}, a, r, s'_n, s'_{n+1}, terminated, truncated)}
//! (§2, Alg. 3), collected from a policy acting on S_n during the overlap period, and saved as
//! `.npz` (NumPy reads it: `np.load("d.npz")`), with the layouts as JSON alongside.
use crate::error::{EvoError, Result};
use crate::layout::Layout;
use crate::stage::StagedEnv;
use serde::{Deserialize, Serialize};
use serl_envs::{Action, Env, Obs};
use std::path::Path;

/// A column of observations: float64 vectors or u8 images, `rows × width` values.
#[derive(Clone, Debug, PartialEq)]
pub enum Column {
    F64(Vec<f64>),
    U8(Vec<u8>),
}

impl Column {
    fn for_obs(o: &Obs) -> Column {
        match o {
            Obs::Vector(_) => Column::F64(Vec::new()),
            Obs::Image(_) => Column::U8(Vec::new()),
        }
    }
    fn push(&mut self, o: &Obs) {
        match (self, o) {
            (Column::F64(c), Obs::Vector(v)) => c.extend_from_slice(v),
            (Column::U8(c), Obs::Image(i)) => c.extend_from_slice(&i.data),
            _ => unreachable!("a stage's observations keep their kind"),
        }
    }
    pub fn len(&self) -> usize {
        match self {
            Column::F64(v) => v.len(),
            Column::U8(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What travels with the arrays (stored as the JSON byte array `meta_json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    pub format: String,
    pub env: String,
    pub schedule: String,
    pub schedule_seed: u64,
    pub stage: usize,
    /// Layouts of S_n and S_{n+1}.
    pub layout: Layout,
    pub next_layout: Layout,
    pub action_dim: usize,
}

pub const FORMAT: &str = "serl-bench/dataset/1";

/// D_n.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    pub meta: Meta,
    /// s_n, s_{n+1}, s'_n, s'_{n+1}: one row per transition.
    pub obs: Column,
    pub obs_next_stage: Column,
    pub next_obs: Column,
    pub next_obs_next_stage: Column,
    /// `rows × action_dim` (a discrete action is stored as one value).
    pub actions: Vec<f32>,
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    pub episode_returns: Vec<f64>,
    pub episode_lengths: Vec<u64>,
}

/// How much data [`Dataset::collect_sized`] gathers: whole episodes, at least `episodes`, more
/// until `min_steps` transitions, never more than `max_episodes`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size {
    pub episodes: usize,
    pub min_steps: usize,
    pub max_episodes: usize,
}

impl Size {
    /// Exactly `n` episodes.
    pub fn episodes(n: usize) -> Self {
        Self {
            episodes: n,
            min_steps: 0,
            max_episodes: n.max(1),
        }
    }
}

impl Dataset {
    pub fn len(&self) -> usize {
        self.rewards.len()
    }
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Collects `trajectories` episodes with `policy` acting on s_n, with the overlap period on.
    /// The env is reset with `seed`, `seed + 1`, … for the successive episodes. Actions are
    /// stored as the policy gave them (the behaviour policy's output, as the authors' code stores
    /// it; a Gaussian policy's mean may lie outside the box) and passed to `env` unchanged: build
    /// the staged env on `serl_envs::wrappers::ClipAction` to execute them clipped to the action
    /// box, as the policies were trained (the protocol and `serl-bench data collect` do).
    pub fn collect(
        env: &mut StagedEnv,
        trajectories: usize,
        seed: u64,
        policy: &mut dyn FnMut(&Obs) -> Action,
    ) -> Result<Dataset> {
        Self::collect_sized(env, Size::episodes(trajectories), seed, policy)
    }

    /// As [`Dataset::collect`], sized by `size`: at least `size.episodes` whole episodes, then
    /// more whole episodes until D_n holds `size.min_steps` transitions or `size.max_episodes`
    /// episodes were collected (the authors' collector takes a fixed 10,000 steps; a policy that
    /// falls early then still yields that much data).
    pub fn collect_sized(
        env: &mut StagedEnv,
        size: Size,
        seed: u64,
        policy: &mut dyn FnMut(&Obs) -> Action,
    ) -> Result<Dataset> {
        if size.episodes == 0 || size.max_episodes < size.episodes {
            return Err(EvoError::Invalid {
                op: "collect",
                message: format!(
                    "collect at least one trajectory and at most max_episodes = {} (asked {})",
                    size.max_episodes, size.episodes
                ),
            });
        }
        let stage = env.stage();
        env.set_overlap(true)?;
        let chain = env.chain();
        let meta = Meta {
            format: FORMAT.into(),
            env: env.id().to_string(),
            schedule: chain.name.clone(),
            schedule_seed: chain.seed,
            stage,
            layout: chain.layouts[stage].clone(),
            next_layout: chain.layouts[stage + 1].clone(),
            action_dim: env.action_space().flat_dim(),
        };
        let mut d: Option<Dataset> = None;
        let enough = |d: &Option<Dataset>, ep: usize| {
            ep >= size.max_episodes
                || (ep >= size.episodes && d.as_ref().map_or(0, Dataset::len) >= size.min_steps)
        };
        let mut ep = 0;
        while !enough(&d, ep) {
            env.reset(Some(seed.wrapping_add(ep as u64)))?;
            ep += 1;
            let (mut s, mut s1) = pair(env);
            let (mut ret, mut len) = (0.0, 0u64);
            loop {
                let a = policy(&s);
                let step = env.step(&a)?;
                let (ns, ns1) = pair(env);
                let data = d.get_or_insert_with(|| Dataset {
                    meta: meta.clone(),
                    obs: Column::for_obs(&s),
                    obs_next_stage: Column::for_obs(&s1),
                    next_obs: Column::for_obs(&s),
                    next_obs_next_stage: Column::for_obs(&s1),
                    actions: Vec::new(),
                    rewards: Vec::new(),
                    terminated: Vec::new(),
                    truncated: Vec::new(),
                    episode_returns: Vec::new(),
                    episode_lengths: Vec::new(),
                });
                data.obs.push(&s);
                data.obs_next_stage.push(&s1);
                data.next_obs.push(&ns);
                data.next_obs_next_stage.push(&ns1);
                match &a {
                    Action::Continuous(v) => data.actions.extend_from_slice(v),
                    Action::Discrete(k) => data.actions.push(*k as f32),
                }
                data.rewards.push(step.reward);
                data.terminated.push(step.terminated);
                data.truncated.push(step.truncated);
                ret += step.reward;
                len += 1;
                if step.done() {
                    data.episode_returns.push(ret);
                    data.episode_lengths.push(len);
                    break;
                }
                (s, s1) = (ns, ns1);
            }
        }
        env.set_overlap(false)?;
        Ok(d.expect("at least one step was taken"))
    }

    /// Mean episode return.
    pub fn mean_return(&self) -> f64 {
        self.episode_returns.iter().sum::<f64>() / self.episode_returns.len().max(1) as f64
    }

    /// Writes the arrays `obs`, `obs_next_stage`, `actions`, `rewards`, `next_obs`,
    /// `next_obs_next_stage`, `terminated`, `truncated`, `episode_returns`, `episode_lengths`
    /// and `meta_json` (UTF-8 bytes of [`Meta`]).
    pub fn save(&self, path: &Path) -> Result<()> {
        let err = |e: std::io::Error| EvoError::Dataset {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        let tmp = path.with_extension("npz.partial");
        {
            let mut npz = npyz::npz::NpzWriter::create(&tmp).map_err(err)?;
            let n = self.len() as u64;
            let width = |l: &Layout| l.dim() as u64;
            let obs_shape = |l: &Layout| match l {
                Layout::Image(i) => vec![n, i.height as u64, i.width as u64, i.channels as u64],
                Layout::Vector(_) => vec![n, width(l)],
            };
            let (l0, l1) = (&self.meta.layout, &self.meta.next_layout);
            for (name, col, layout) in [
                ("obs", &self.obs, l0),
                ("obs_next_stage", &self.obs_next_stage, l1),
                ("next_obs", &self.next_obs, l0),
                ("next_obs_next_stage", &self.next_obs_next_stage, l1),
            ] {
                match col {
                    Column::F64(v) => write(&mut npz, name, &obs_shape(layout), v).map_err(err)?,
                    Column::U8(v) => write(&mut npz, name, &obs_shape(layout), v).map_err(err)?,
                }
            }
            write(
                &mut npz,
                "actions",
                &[n, self.meta.action_dim as u64],
                &self.actions,
            )
            .map_err(err)?;
            write(&mut npz, "rewards", &[n], &self.rewards).map_err(err)?;
            write(&mut npz, "terminated", &[n], &self.terminated).map_err(err)?;
            write(&mut npz, "truncated", &[n], &self.truncated).map_err(err)?;
            write(
                &mut npz,
                "episode_returns",
                &[self.episode_returns.len() as u64],
                &self.episode_returns,
            )
            .map_err(err)?;
            write(
                &mut npz,
                "episode_lengths",
                &[self.episode_lengths.len() as u64],
                &self.episode_lengths,
            )
            .map_err(err)?;
            let meta = serde_json::to_vec(&self.meta).expect("meta serialises");
            write(&mut npz, "meta_json", &[meta.len() as u64], &meta).map_err(err)?;
        }
        std::fs::rename(&tmp, path).map_err(err)
    }

    /// Reads a dataset written by [`save`](Self::save); a file of another format, or whose arrays
    /// disagree with its layouts, is refused.
    pub fn load(path: &Path) -> Result<Dataset> {
        let bad = |m: String| EvoError::Dataset {
            path: path.display().to_string(),
            message: m,
        };
        let mut npz = npyz::npz::NpzArchive::open(path)
            .map_err(|e| bad(format!("cannot open as .npz: {e}")))?;
        let meta_bytes: Vec<u8> = read(&mut npz, "meta_json").map_err(&bad)?;
        let meta: Meta = serde_json::from_slice(&meta_bytes)
            .map_err(|e| bad(format!("meta_json is not a serl-bench dataset header: {e}")))?;
        if meta.format != FORMAT {
            return Err(bad(format!(
                "format `{}`, expected `{FORMAT}`",
                meta.format
            )));
        }
        let col = |npz: &mut npyz::npz::NpzArchive<_>,
                   name: &str,
                   layout: &Layout|
         -> std::result::Result<Column, String> {
            Ok(match layout {
                Layout::Vector(_) => Column::F64(read(npz, name)?),
                Layout::Image(_) => Column::U8(read(npz, name)?),
            })
        };
        let d = Dataset {
            obs: col(&mut npz, "obs", &meta.layout).map_err(&bad)?,
            obs_next_stage: col(&mut npz, "obs_next_stage", &meta.next_layout).map_err(&bad)?,
            next_obs: col(&mut npz, "next_obs", &meta.layout).map_err(&bad)?,
            next_obs_next_stage: col(&mut npz, "next_obs_next_stage", &meta.next_layout)
                .map_err(&bad)?,
            actions: read(&mut npz, "actions").map_err(&bad)?,
            rewards: read(&mut npz, "rewards").map_err(&bad)?,
            terminated: read(&mut npz, "terminated").map_err(&bad)?,
            truncated: read(&mut npz, "truncated").map_err(&bad)?,
            episode_returns: read(&mut npz, "episode_returns").map_err(&bad)?,
            episode_lengths: read(&mut npz, "episode_lengths").map_err(&bad)?,
            meta,
        };
        let n = d.rewards.len();
        let (w0, w1) = (d.meta.layout.dim(), d.meta.next_layout.dim());
        let ok = d.obs.len() == n * w0
            && d.next_obs.len() == n * w0
            && d.obs_next_stage.len() == n * w1
            && d.next_obs_next_stage.len() == n * w1
            && d.actions.len() == n * d.meta.action_dim
            && d.terminated.len() == n
            && d.truncated.len() == n
            && d.episode_returns.len() == d.episode_lengths.len()
            && d.episode_lengths.iter().map(|&l| l as u128).sum::<u128>() == n as u128;
        if !ok {
            return Err(bad(
                "array sizes disagree with the layouts in meta_json (truncated or edited file?)"
                    .into(),
            ));
        }
        Ok(d)
    }
}

fn pair(env: &StagedEnv) -> (Obs, Obs) {
    let (a, b) = env
        .paired()
        .expect("the overlap period is on while collecting");
    (a.clone(), b.clone())
}

fn write<T: npyz::AutoSerialize + Copy, W: std::io::Write + std::io::Seek>(
    npz: &mut npyz::npz::NpzWriter<W>,
    name: &str,
    shape: &[u64],
    data: &[T],
) -> std::io::Result<()> {
    use npyz::WriterBuilder;
    let mut w = npz
        .array::<T>(name, Default::default())?
        .default_dtype()
        .shape(shape)
        .begin_nd()?;
    w.extend(data.iter().copied())?;
    w.finish()
}

fn read<T: npyz::Deserialize, R: std::io::Read + std::io::Seek>(
    npz: &mut npyz::npz::NpzArchive<R>,
    name: &str,
) -> std::result::Result<Vec<T>, String> {
    let arr = npz
        .by_name(name)
        .map_err(|e| format!("array `{name}`: {e}"))?
        .ok_or_else(|| format!("array `{name}` is missing"))?;
    arr.into_vec::<T>()
        .map_err(|e| format!("array `{name}`: {e}"))
}
