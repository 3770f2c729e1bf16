//! A third-party algorithm plugged into serl-bench without editing it: `linear-recon` keeps π_0
//! and, at every stage, fits a ridge-regression map s_n ≈ W s_{n+1} + c on D_n's paired
//! observations, acting with π_0 ∘ map_1 ∘ … ∘ map_n. It registers itself in a zoo and hands the
//! zoo to serl-bench's own command line, so every option of the main job works:
//!
//! ```text
//! cargo run --release --example plugin_algo -- --algo linear-recon --env hopper --preset quick
//! cargo run --release --example plugin_algo -- list algos
//! ```
use serl_bench::algos::backbones::ppo::PpoPolicy;
use serl_bench::algos::options::{OptionHelp, Options};
use serl_bench::envs::{Action, Obs};
use serl_bench::zoo::agent::Progress;
use serl_bench::zoo::agents::pretrain::PretrainConfig;
use serl_bench::zoo::config::section;
use serl_bench::zoo::{Agent, Method, Report, Section, StageInfo, Zoo, ZooError};
use std::path::Path;

/// The algorithm's own section per preset; `[protocol]` and `[pretrain]` come from serl-bench's
/// shared presets (configs/common.toml), so this plug-in reuses the built-in methods' cached π_0.
pub const DEFAULTS: &str = r#"
[paper.linear_recon]
ridge = 1e-3
"#;

#[derive(serde::Serialize, serde::Deserialize, Clone, Debug)]
#[serde(default, deny_unknown_fields)]
pub struct LinearReconConfig {
    /// Ridge penalty λ of (XᵀX + λI) W = XᵀY (on standardised inputs).
    pub ridge: f64,
}

impl Default for LinearReconConfig {
    fn default() -> Self {
        Self { ridge: 1e-3 }
    }
}

/// The schema of `[linear_recon]`: what `--set linear_recon.KEY=…` accepts and `describe` shows.
impl Options for LinearReconConfig {
    fn help() -> Vec<OptionHelp> {
        vec![OptionHelp::new(
            "ridge",
            "float",
            "ridge penalty λ (standardised inputs)",
        )]
    }
    fn validate(&self) -> Result<(), String> {
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(format!("ridge must be ≥ 0, got {}", self.ridge));
        }
        Ok(())
    }
}

/// s_old ≈ W (s_new) + c, W row-major [old × new].
#[derive(serde::Serialize, serde::Deserialize, Clone, Debug)]
pub struct LinearMap {
    pub new_dim: usize,
    pub old_dim: usize,
    pub w: Vec<f64>,
    pub c: Vec<f64>,
}

impl LinearMap {
    fn apply(&self, x: &[f64]) -> Vec<f64> {
        (0..self.old_dim)
            .map(|i| {
                self.c[i]
                    + (0..self.new_dim)
                        .map(|j| self.w[i * self.new_dim + j] * x[j])
                        .sum::<f64>()
            })
            .collect()
    }
}

/// Solves A X = B (A n×n, B n×m, both row-major) by Gauss–Jordan elimination with partial pivoting.
fn solve(mut a: Vec<f64>, mut b: Vec<f64>, n: usize, m: usize) -> Option<Vec<f64>> {
    for col in 0..n {
        let piv =
            (col..n).max_by(|&i, &j| a[i * n + col].abs().total_cmp(&a[j * n + col].abs()))?;
        if a[piv * n + col].abs() < 1e-12 {
            return None;
        }
        for k in 0..n {
            a.swap(col * n + k, piv * n + k);
        }
        for k in 0..m {
            b.swap(col * m + k, piv * m + k);
        }
        let p = a[col * n + col];
        for r in 0..n {
            if r != col {
                let f = a[r * n + col] / p;
                for k in 0..n {
                    a[r * n + k] -= f * a[col * n + k];
                }
                for k in 0..m {
                    b[r * m + k] -= f * b[col * m + k];
                }
            }
        }
    }
    for r in 0..n {
        let p = a[r * n + r];
        for k in 0..m {
            b[r * m + k] /= p;
        }
    }
    Some(b)
}

/// Ridge regression of `old` rows on `new` rows (with an intercept column).
pub fn fit(new: &[f64], old: &[f64], nd: usize, od: usize, ridge: f64) -> Option<LinearMap> {
    let rows = new.len() / nd;
    let d = nd + 1;
    let (mut xtx, mut xty) = (vec![0.0; d * d], vec![0.0; d * od]);
    for r in 0..rows {
        let x: Vec<f64> = new[r * nd..(r + 1) * nd]
            .iter()
            .copied()
            .chain([1.0])
            .collect();
        let y = &old[r * od..(r + 1) * od];
        for i in 0..d {
            for j in 0..d {
                xtx[i * d + j] += x[i] * x[j];
            }
            for k in 0..od {
                xty[i * od + k] += x[i] * y[k];
            }
        }
    }
    for i in 0..nd {
        xtx[i * d + i] += ridge * rows as f64;
    }
    let beta = solve(xtx, xty, d, od)?; // [d × od]
    Some(LinearMap {
        new_dim: nd,
        old_dim: od,
        w: (0..od)
            .flat_map(|i| (0..nd).map(move |j| (i, j)))
            .map(|(i, j)| beta[j * od + i])
            .collect(),
        c: (0..od).map(|i| beta[nd * od + i]).collect(),
    })
}

pub struct LinearRecon {
    pretrain: PretrainConfig,
    cfg: LinearReconConfig,
    pi0: Option<PpoPolicy>,
    maps: Vec<LinearMap>,
}

pub fn make(config: &toml::Table, _env: &str) -> serl_bench::zoo::Result<Box<dyn Agent>> {
    Ok(Box::new(LinearRecon {
        pretrain: section(config, "pretrain")?,
        cfg: section(config, "linear_recon")?,
        pi0: None,
        maps: Vec::new(),
    }))
}

fn err(m: &str) -> ZooError {
    ZooError::Config(format!("linear-recon: {m}"))
}

impl Agent for LinearRecon {
    fn pretrain_key(&self) -> String {
        serde_json::to_string(&self.pretrain).unwrap()
    }
    fn pretrain(
        &mut self,
        env: &str,
        seed: u64,
        log_dir: &Path,
        progress: Progress,
    ) -> serl_bench::zoo::Result<Report> {
        let (p, r) = self.pretrain.run(env, seed, log_dir, progress)?;
        self.pi0 = Some(p);
        Ok(r)
    }
    fn save_pretrained(&self, dir: &Path) -> serl_bench::zoo::Result<()> {
        Ok(self.pi0.as_ref().ok_or_else(|| err("no π_0"))?.save(dir)?)
    }
    fn load_pretrained(&mut self, dir: &Path, env: &str) -> serl_bench::zoo::Result<()> {
        let e = serl_bench::envs::make(env)?;
        self.pi0 = Some(PpoPolicy::load(
            dir,
            e.observation_space().flat_dim(),
            e.action_space().flat_dim(),
        )?);
        self.maps.clear();
        Ok(())
    }
    fn act(&self, obs: &Obs) -> serl_bench::zoo::Result<Action> {
        let mut s = serl_bench::zoo::agent::vector(obs, "linear-recon")?.to_vec();
        for m in self.maps.iter().rev() {
            s = m.apply(&s);
        }
        let pi0 = self.pi0.as_ref().ok_or_else(|| err("no π_0"))?;
        Ok(Action::Continuous(pi0.mean(&s)))
    }
    fn adapt(
        &mut self,
        data: &serl_bench::evolutions::Dataset,
        _: &StageInfo,
        _: Progress,
    ) -> serl_bench::zoo::Result<Report> {
        use serl_bench::evolutions::dataset::Column;
        let (Column::F64(old), Column::F64(new)) = (&data.obs, &data.obs_next_stage) else {
            return Err(err("vector observations only"));
        };
        let n = data.len();
        let (od, nd) = (old.len() / n, new.len() / n);
        let map = fit(new, old, nd, od, self.cfg.ridge).ok_or_else(|| err("singular system"))?;
        let mse = (0..n)
            .map(|r| {
                let p = map.apply(&new[r * nd..(r + 1) * nd]);
                p.iter()
                    .zip(&old[r * od..(r + 1) * od])
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    / od as f64
            })
            .sum::<f64>()
            / n as f64;
        self.maps.push(map);
        Ok(Report::from([("recon/mse".to_string(), mse)]))
    }
    fn save(&self, dir: &Path) -> serl_bench::zoo::Result<()> {
        self.save_pretrained(&dir.join("pi0"))?;
        std::fs::write(
            dir.join("maps.json"),
            serde_json::to_string(&self.maps).unwrap(),
        )
        .map_err(|e| err(&e.to_string()))
    }
    fn load(&mut self, dir: &Path) -> serl_bench::zoo::Result<()> {
        let text =
            std::fs::read_to_string(dir.join("maps.json")).map_err(|e| err(&e.to_string()))?;
        self.maps =
            serde_json::from_str(&text).map_err(|e| err(&format!("corrupt maps.json: {e}")))?;
        Ok(())
    }
}

/// The plug-in's entry point: one `register` call per algorithm, declaring its config sections
/// (and, if it has them, switches, per-stage columns and charts; see `serl_bench::zoo::Method`).
pub fn register(zoo: &mut Zoo) {
    let m = Method::new(
        "linear-recon",
        "example plug-in: π_0 ∘ ridge-regression maps from each new observation space back to S_0",
        DEFAULTS,
        make,
    )
    .section(Section::of::<PretrainConfig>("pretrain"))
    .section(Section::of::<LinearReconConfig>("linear_recon"))
    .column(
        "recon/mse",
        "in-sample mean squared error of the stage's map",
    );
    zoo.register(m).expect("valid defaults");
}

fn main() -> std::process::ExitCode {
    let mut zoo = Zoo::builtin();
    register(&mut zoo);
    serl_bench::cli::main_with(zoo)
}
