//! The CUP baseline (paper §4.1, B.3): π_0 as Lapse's plus source policies trained in randomised
//! domains of M_0; at every stage TD3+BC on D_n guided by the pool members that read S_n. The
//! learning is [`serl_algos::baselines::cup`]; this agent holds the pool. Its π_0 has one cache
//! part per policy: part 0 is Lapse's π_0 (the same entry), part i the i-th source.
use super::lapse::max_action;
use super::offline::td3_or_pi0_act;
use super::pretrain::{PretrainConfig, load_pi0};
use crate::agent::{Agent, Progress, Report, StageInfo};
use crate::config::section;
use crate::error::{Result, ZooError};
use serl_algos::backbones::ppo::PpoPolicy;
use serl_algos::backbones::td3_bc::Td3BcPolicy;
use serl_algos::baselines::cup::{self, CupConfig, Member};
use serl_envs::{Action, Obs};
use serl_evolutions::Dataset;
use std::path::Path;
use toml::Table;

pub struct CupAgent {
    pretrain: PretrainConfig,
    cfg: CupConfig,
    pi0: Option<PpoPolicy>,
    sources: Vec<Option<PpoPolicy>>,
    /// π_n once a stage has been adapted (it joins the pool).
    current: Option<Td3BcPolicy>,
    max_action: f32,
}

pub fn make(config: &Table, env_id: &str) -> Result<Box<dyn Agent>> {
    let cfg: CupConfig = section(config, "cup")?;
    serl_algos::options::Options::validate(&cfg)
        .map_err(|e| ZooError::Config(format!("[cup] {e}")))?;
    for d in &cfg.sources {
        d.kwargs(env_id)?; // a domain the task cannot make is refused before any training
    }
    Ok(Box::new(CupAgent {
        pretrain: section(config, "pretrain")?,
        sources: cfg.sources.iter().map(|_| None).collect(),
        cfg,
        pi0: None,
        current: None,
        max_action: max_action(env_id)?,
    }))
}

impl CupAgent {
    fn missing(what: &str) -> ZooError {
        ZooError::Config(format!("cup: no {what} yet"))
    }
    fn source_dir(dir: &Path, i: usize) -> std::path::PathBuf {
        dir.join(format!("source-{i}"))
    }
}

impl Agent for CupAgent {
    fn pretrain_key(&self) -> String {
        self.pretrain_parts().join("\n")
    }
    fn pretrain_parts(&self) -> Vec<String> {
        let mut keys = vec![serde_json::to_string(&self.pretrain).expect("json")];
        keys.extend(self.cfg.sources.iter().map(|d| {
            serde_json::json!({"cup_source": d, "pretrain": self.cfg.source_pretrain}).to_string()
        }));
        keys
    }
    fn pretrain(
        &mut self,
        env_id: &str,
        seed: u64,
        log_dir: &Path,
        progress: Progress,
    ) -> Result<Report> {
        let mut report = Report::new();
        for part in 0..=self.sources.len() {
            let dir = log_dir.join(format!("part-{part}"));
            report.extend(self.pretrain_part(part, env_id, seed, &dir, progress)?);
        }
        Ok(report)
    }
    fn pretrain_part(
        &mut self,
        part: usize,
        env_id: &str,
        seed: u64,
        log_dir: &Path,
        progress: Progress,
    ) -> Result<Report> {
        if part == 0 {
            let (pi0, rep) = self.pretrain.run(env_id, seed, log_dir, progress)?;
            self.pi0 = Some(pi0);
            return Ok(rep);
        }
        let i = part - 1;
        let kwargs = self.cfg.sources[i].kwargs(env_id)?;
        let name = format!("source {part}");
        let (p, rep) =
            self.cfg
                .source_pretrain
                .run_in(env_id, &kwargs, seed, log_dir, &mut |_, f| {
                    progress(&name, f)
                })?;
        self.sources[i] = Some(p);
        Ok(rep
            .into_iter()
            .map(|(k, v)| (k.replace("pretrain/", &format!("source{part}/")), v))
            .collect())
    }
    fn save_pretrained_part(&self, part: usize, dir: &Path) -> Result<()> {
        let p = match part {
            0 => self.pi0.as_ref(),
            i => self.sources.get(i - 1).and_then(|s| s.as_ref()),
        };
        Ok(p.ok_or_else(|| Self::missing("π_0"))?.save(dir)?)
    }
    fn load_pretrained_part(&mut self, part: usize, dir: &Path, env_id: &str) -> Result<()> {
        let p = load_pi0(dir, env_id)?;
        match part {
            0 => self.pi0 = Some(p),
            i => {
                let slot = self
                    .sources
                    .get_mut(i - 1)
                    .ok_or_else(|| ZooError::Config(format!("cup: no source {i}")))?;
                *slot = Some(p);
            }
        }
        Ok(())
    }
    /// π_0 in `dir`, source i in `dir/source-i`.
    fn save_pretrained(&self, dir: &Path) -> Result<()> {
        self.save_pretrained_part(0, dir)?;
        for i in 1..=self.sources.len() {
            self.save_pretrained_part(i, &Self::source_dir(dir, i))?;
        }
        Ok(())
    }
    fn load_pretrained(&mut self, dir: &Path, env_id: &str) -> Result<()> {
        self.load_pretrained_part(0, dir, env_id)?;
        for i in 1..=self.sources.len() {
            self.load_pretrained_part(i, &Self::source_dir(dir, i), env_id)?;
        }
        Ok(())
    }
    fn act(&self, obs: &Obs) -> Result<Action> {
        td3_or_pi0_act(self.current.as_ref(), self.pi0.as_ref(), obs, "cup")
    }
    /// The candidates: π_0 and the sources at the first stage, π_n afterwards.
    fn adapt(&mut self, data: &Dataset, info: &StageInfo, progress: Progress) -> Result<Report> {
        let members: Vec<Member> = match &self.current {
            Some(p) => vec![Member::Adapted(p)],
            None => {
                let pi0 = self.pi0.as_ref().ok_or_else(|| Self::missing("π_0"))?;
                let mut m = vec![Member::Ppo(pi0)];
                for s in &self.sources {
                    m.push(Member::Ppo(
                        s.as_ref().ok_or_else(|| Self::missing("source"))?,
                    ));
                }
                m
            }
        };
        let (p, rep) = cup::adapt(
            data,
            &members,
            self.max_action,
            &self.cfg,
            info.seed,
            progress,
        )?;
        self.current = Some(p);
        Ok(rep)
    }
    fn save(&self, dir: &Path) -> Result<()> {
        match &self.current {
            Some(p) => Ok(p.save(&dir.join("cup"))?),
            None => self.save_pretrained(&dir.join("pi0")),
        }
    }
    fn load(&mut self, dir: &Path) -> Result<()> {
        self.current = Some(Td3BcPolicy::load_saved(&dir.join("cup"))?);
        Ok(())
    }
}
