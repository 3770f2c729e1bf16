//! The SERL stage machine (paper §2 and Alg. 3): an env wrapper that, at stage n, returns
//! observations in S_n, and during the overlap period — when the agent, knowing which sensors go
//! into maintenance, can still read both — also the paired observation s_{n+1}.
use crate::error::{EvoError, Result};
use crate::evolution::Context;
use crate::layout::Layout;
use crate::schedule::Chain;
use rand::SeedableRng;
use rand::rngs::StdRng;
use serl_envs::{Action, Env, EnvError, Info, Obs, PhysicsState, SensorGroup, Space, Step};

impl From<EvoError> for EnvError {
    fn from(e: EvoError) -> Self {
        match e {
            EvoError::Env(e) => e,
            e => EnvError::Invalid(e.to_string()),
        }
    }
}

/// `env` seen through the first `stage` evolutions of `chain`.
pub struct StagedEnv {
    env: Box<dyn Env>,
    chain: Chain,
    stage: usize,
    overlap: bool,
    /// One noise generator per operator, so that S_n's noise does not depend on whether S_{n+1}
    /// is computed too.
    rngs: Vec<StdRng>,
    obs: Vec<Obs>,
    space: Space,
    seed: u64,
}

impl StagedEnv {
    /// Starts at `stage` (0 = the task's own observation). `seed` seeds the per-step noise.
    pub fn new(env: Box<dyn Env>, chain: Chain, stage: usize, seed: u64) -> Result<Self> {
        let space = chain.layout(stage)?.space();
        let rngs = Self::fresh_rngs(chain.len(), seed);
        Ok(Self {
            env,
            chain,
            stage,
            overlap: false,
            rngs,
            obs: Vec::new(),
            space,
            seed,
        })
    }
    fn fresh_rngs(n: usize, seed: u64) -> Vec<StdRng> {
        (0..n)
            .map(|k| {
                StdRng::seed_from_u64(
                    seed.wrapping_mul(0x2545_F491_4F6C_DD1D)
                        .wrapping_add(k as u64 + 1),
                )
            })
            .collect()
    }
    pub fn stage(&self) -> usize {
        self.stage
    }
    /// Moves to another stage (takes effect from the next reset or step).
    pub fn set_stage(&mut self, stage: usize) -> Result<()> {
        self.space = self.chain.layout(stage)?.space();
        self.stage = stage;
        if self.overlap && stage >= self.chain.len() {
            self.overlap = false;
        }
        Ok(())
    }
    /// Turns the overlap period on or off: while on, [`paired`](Self::paired) gives (s_n, s_{n+1}).
    pub fn set_overlap(&mut self, on: bool) -> Result<()> {
        if on && self.stage >= self.chain.len() {
            return Err(EvoError::NoSuchStage {
                stage: self.stage + 1,
                last: self.chain.len(),
            });
        }
        self.overlap = on;
        Ok(())
    }
    pub fn chain(&self) -> &Chain {
        &self.chain
    }
    pub fn layout(&self) -> &Layout {
        &self.chain.layouts[self.stage]
    }
    pub fn inner(&self) -> &dyn Env {
        self.env.as_ref()
    }
    /// (s_n, s_{n+1}) of the last reset or step, during the overlap period.
    pub fn paired(&self) -> Option<(&Obs, &Obs)> {
        if self.overlap {
            Some((&self.obs[self.stage], &self.obs[self.stage + 1]))
        } else {
            None
        }
    }
    /// s_k of the last reset or step, for every k computed (0..=n, or n+1 during the overlap).
    pub fn stage_obs(&self, k: usize) -> Option<&Obs> {
        self.obs.get(k)
    }

    fn evolve(&mut self, raw: Obs) -> Result<Obs> {
        let top = self.stage + usize::from(self.overlap);
        self.obs.clear();
        self.obs.push(raw);
        for k in 0..top {
            let ctx = Context {
                env: self.env.as_ref(),
                raw: &self.obs[0],
            };
            let next = self.chain.ops[k].apply(&self.obs[k], ctx, &mut self.rngs[k])?;
            self.obs.push(next);
        }
        Ok(self.obs[self.stage].clone())
    }
}

impl Env for StagedEnv {
    fn reset(&mut self, seed: Option<u64>) -> serl_envs::Result<(Obs, Info)> {
        if let Some(s) = seed {
            self.rngs = Self::fresh_rngs(self.chain.len(), self.seed ^ s.rotate_left(17));
        }
        let (raw, info) = self.env.reset(seed)?;
        for (op, rng) in self.chain.ops.iter_mut().zip(&mut self.rngs) {
            op.reset(rng);
        }
        Ok((self.evolve(raw)?, info))
    }
    fn step(&mut self, action: &Action) -> serl_envs::Result<Step> {
        let mut s = self.env.step(action)?;
        s.obs = self.evolve(s.obs)?;
        Ok(s)
    }
    fn observation_space(&self) -> &Space {
        &self.space
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    fn id(&self) -> &str {
        self.env.id()
    }
    fn sensor_panel(&self) -> &[SensorGroup] {
        self.env.sensor_panel()
    }
    fn read_sensors(&self, groups: &[usize], out: &mut Vec<f64>) -> serl_envs::Result<()> {
        self.env.read_sensors(groups, out)
    }
    fn set_physics_state(&mut self, state: &PhysicsState) -> serl_envs::Result<Obs> {
        let raw = self.env.set_physics_state(state)?;
        Ok(self.evolve(raw)?)
    }
    fn physics_state(&self) -> serl_envs::Result<PhysicsState> {
        self.env.physics_state()
    }
}
