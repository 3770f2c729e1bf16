//! One seed of the protocol (paper Alg. 3), phase by phase, each saved to `state.json` when done:
//! π_0 and J_0, then per stage n: collect D_n with π_n acting deterministically on s_n during the
//! overlap period → adapt from D_n alone → evaluate π_{n+1} (and the agent's component policies)
//! in M_{n+1}. A rerun skips completed phases, restoring π_n from `policy-stage-n/` as needed.
use super::evaluation::{mean_std, returns, returns_timed};
use super::run_state::{Pi0Result, SeedState, StageResult};
use super::{Event, ProtocolConfig, RunSpec, arithmetic, pi0_cache, staged};
use crate::agent::{Agent, StageInfo};
use crate::error::{Result, io};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serl_envs::{Action, Obs};
use serl_evolutions::{Dataset, Schedule};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// D_n's behaviour policy: π_n's action, plus N(0, σ²) on every continuous component when
/// `noise` = σ > 0 (`protocol.behaviour_noise`).
fn behave(agent: &dyn Agent, o: &Obs, noise: f64, rng: &mut StdRng) -> Result<Action> {
    let mut a = agent.act(o)?;
    if let (Action::Continuous(v), true) = (&mut a, noise > 0.0) {
        for x in v.iter_mut() {
            *x += (noise * rng.sample::<f64, _>(StandardNormal)) as f32;
        }
    }
    Ok(a)
}

/// Reset seeds: data and evaluation of a stage never share one (spaced 100 apart per stage).
fn data_seed(seed: u64, n: usize) -> u64 {
    500_000 + seed * 1000 + n as u64 * 100
}
fn eval_seed(seed: u64, stage: usize) -> u64 {
    1_000_000 + seed * 1000 + stage as u64 * 100
}

/// Everything one seed's phases share.
pub struct SeedRun<'a> {
    pub spec: &'a RunSpec,
    pub proto: &'a ProtocolConfig,
    pub schedule: &'a Schedule,
    pub seed: u64,
    pub dir: PathBuf,
    pub agent: Box<dyn Agent>,
    pub state: SeedState,
    /// Report keys the method declares as stage columns (printed after each stage).
    pub columns: Vec<&'static str>,
    /// The stage k whose policy π_k the agent holds.
    loaded: usize,
}

impl<'a> SeedRun<'a> {
    pub fn open(
        spec: &'a RunSpec,
        proto: &'a ProtocolConfig,
        schedule: &'a Schedule,
        seed: u64,
        agent: Box<dyn Agent>,
    ) -> Result<Self> {
        let dir = spec.out.join(format!("seed-{seed}"));
        std::fs::create_dir_all(&dir).map_err(io(format!("creating {}", dir.display())))?;
        let state = SeedState::load_or_new(&dir.join("state.json"), seed)?;
        Ok(Self {
            spec,
            proto,
            schedule,
            seed,
            dir,
            agent,
            state,
            columns: Vec::new(),
            loaded: 0,
        })
    }

    fn save(&self) -> Result<()> {
        self.state.save(&self.dir.join("state.json"))
    }

    fn policy_dir(&self, k: usize) -> PathBuf {
        self.dir.join(format!("policy-stage-{k}"))
    }

    /// Makes the agent hold π_k.
    fn restore(&mut self, k: usize) -> Result<()> {
        if self.loaded != k {
            if k == 0 {
                self.agent
                    .load_pretrained(&self.dir.join("pi0"), &self.spec.env)?;
            } else {
                self.agent.load(&self.policy_dir(k))?;
            }
            self.loaded = k;
        }
        Ok(())
    }

    /// Runs every phase not done yet for stages 1..=`n_stages`; returns the finished state.
    pub fn run(mut self, n_stages: usize, ui: &mut dyn FnMut(Event)) -> Result<SeedState> {
        let fp = arithmetic();
        if let Some(before) = self.state.note_arithmetic(fp) {
            ui(Event::Message(format!(
                "seed {}: resumed on a machine of arithmetic fingerprint {fp}; its earlier phases \
                 were computed on {before}, so the remaining numbers differ from what that machine \
                 would give",
                self.seed
            )));
        }
        self.pi0(ui)?;
        for n in 0..n_stages {
            if self.state.stages.len() > n {
                continue; // evaluated already
            }
            let t0 = std::time::Instant::now();
            let data = self.collect(n, ui)?;
            self.adapt(n, &data, ui)?;
            self.evaluate(n, &data, t0, ui)?;
        }
        self.state.score = Some(self.state.normalised_score(n_stages));
        self.save()?;
        Ok(self.state)
    }

    /// Phase 1: π_0 (cached by env, pretraining config and seed) and J_0.
    fn pi0(&mut self, ui: &mut dyn FnMut(Event)) -> Result<()> {
        let pi0_dir = self.dir.join("pi0");
        if self.state.pi0.is_some() {
            return self.agent.load_pretrained(&pi0_dir, &self.spec.env);
        }
        let seed = self.seed;
        ui(Event::Phase {
            seed,
            phase: "pretrain π_0",
        });
        let t0 = std::time::Instant::now();
        let (report, from_cache) =
            pi0_cache::obtain(self.spec, self.agent.as_mut(), seed, &self.dir, ui)?;
        self.agent.save_pretrained(&pi0_dir)?;
        let mut env = staged(self.spec, self.schedule, 0, seed)?;
        let agent = &self.agent;
        let r = returns(
            &mut env,
            self.proto.j0_episodes.unwrap_or(self.proto.eval_episodes),
            eval_seed(seed, 0),
            &|o| agent.act(o),
        )?;
        let (j0, j0_std) = mean_std(&r);
        ui(Event::Message(format!(
            "seed {seed}: J_0(π_0) = {j0:.1} ± {j0_std:.1}"
        )));
        self.state.pi0 = Some(Pi0Result {
            j0,
            j0_std,
            report,
            from_cache,
            wall_s: t0.elapsed().as_secs_f64(),
        });
        self.loaded = 0;
        self.save()
    }

    fn j0(&self) -> f64 {
        self.state.pi0.as_ref().map_or(0.0, |p| p.j0)
    }

    /// Phase 2: D_n, collected with π_n on s_n (loaded when collected already).
    fn collect(&mut self, n: usize, ui: &mut dyn FnMut(Event)) -> Result<Dataset> {
        let path = self.dir.join(format!("data-{n}.npz"));
        if self.state.data_done.contains(&n) {
            return Ok(Dataset::load(&path)?);
        }
        self.restore(n)?;
        ui(Event::Phase {
            seed: self.seed,
            phase: &format!("stage {}: collect D_{n}", n + 1),
        });
        let mut env = staged(self.spec, self.schedule, n, self.seed)?;
        let (agent, mut err) = (&self.agent, None);
        let noise = self.proto.behaviour_noise;
        let mut rng = StdRng::seed_from_u64(data_seed(self.seed, n) ^ 0x5eed_b0a7);
        let d = Dataset::collect_sized(
            &mut env,
            self.proto.dataset_size(),
            data_seed(self.seed, n),
            &mut |o| match behave(agent.as_ref(), o, noise, &mut rng) {
                Ok(a) => a,
                Err(e) => {
                    err.get_or_insert(e);
                    // An empty action: the env refuses it, which ends the collection.
                    serl_envs::Action::Continuous(Vec::new())
                }
            },
        );
        if let Some(e) = err {
            return Err(e);
        }
        let d = d?;
        d.save(&path)?;
        self.state.data_done.push(n);
        self.save()?;
        Ok(d)
    }

    /// Phase 3: adapt to S_{n+1} from D_n alone, saving π_{n+1}.
    fn adapt(&mut self, n: usize, data: &Dataset, ui: &mut dyn FnMut(Event)) -> Result<()> {
        if self.state.adapted.len() > n {
            return self.restore(n + 1);
        }
        self.restore(n)?;
        ui(Event::Phase {
            seed: self.seed,
            phase: &format!("stage {}: adapt", n + 1),
        });
        let j0 = self.j0();
        let info = StageInfo {
            n,
            j0,
            j_n: if n == 0 {
                j0
            } else {
                self.state.stages[n - 1].j
            },
            seed: self.seed.wrapping_mul(1000).wrapping_add(n as u64),
        };
        let report = self.agent.adapt(data, &info, &mut |part, f| {
            ui(Event::Progress { part, fraction: f })
        })?;
        self.agent.save(&self.policy_dir(n + 1))?;
        self.loaded = n + 1;
        self.state.adapted.push(report);
        self.save()
    }

    /// Phase 4: evaluate π_{n+1} and its component policies in M_{n+1}.
    fn evaluate(
        &mut self,
        n: usize,
        data: &Dataset,
        t0: std::time::Instant,
        ui: &mut dyn FnMut(Event),
    ) -> Result<()> {
        let seed = self.seed;
        ui(Event::Phase {
            seed,
            phase: &format!("stage {}: evaluate", n + 1),
        });
        let mut env = staged(self.spec, self.schedule, n + 1, seed)?;
        let (episodes, es) = (self.proto.eval_episodes, eval_seed(seed, n + 1));
        let agent = &self.agent;
        let (r, act_ms_per_1000) = returns_timed(&mut env, episodes, es, &|o| agent.act(o))?;
        let (j, j_std) = mean_std(&r);
        let mut variants = BTreeMap::new();
        for v in agent.variants() {
            // A component that cannot act is left out of the results, not fatal.
            match returns(&mut env, episodes, es, &|o| agent.act_variant(v, o)) {
                Ok(r) => {
                    variants.insert(v.to_string(), mean_std(&r).0);
                }
                Err(e) => ui(Event::Message(format!(
                    "seed {seed}: π^{v} not evaluated: {e}"
                ))),
            }
        }
        let j0 = self.j0();
        let result = StageResult {
            stage: n + 1,
            j,
            j_std,
            // J_0 = 0 leaves the ratio undefined; 0 keeps the files readable.
            ratio: if j0 != 0.0 { j / j0 } else { 0.0 },
            variants,
            report: self.state.adapted[n].clone(),
            data_return: data.mean_return(),
            act_ms_per_1000,
            wall_s: t0.elapsed().as_secs_f64(),
        };
        let declared: String = self
            .columns
            .iter()
            .filter_map(|c| result.report.get(*c).map(|v| format!(", {c} = {v:.3}")))
            .collect();
        ui(Event::Message(format!(
            "seed {seed}: stage {} J = {j:.1} ({:.1} % of J_0){declared}",
            n + 1,
            100.0 * result.ratio,
        )));
        self.state.stages.push(result);
        self.save()
    }
}
