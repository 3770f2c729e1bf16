//! `serl-bench sweep SPEC --slurm`: the sweep's grid as Slurm job arrays, and `sweep status` /
//! `sweep resume` over its folder. docs/slurm.md shows the scripts it writes.
//!
//! In the sweep folder, `slurm/`:
//! - `pretrain.sh`: one array task per distinct π_0 the grid needs and the cache lacks; task g
//!   runs `serl-bench … --pretrain-only --out <sweep>/pretrain/<entry>` (the same command a run
//!   would start with, stopped after π_0);
//! - `runs.sh`: one array task per run (task i = the i-th cell of the grid), each the same
//!   `serl-bench --algo … --out <sweep>/<run>` command a local sweep starts;
//! - the runs needing π_0 g are one array submitted with `--dependency=afterok:<pretrain>_<g>`
//!   (and `--kill-on-invalid-dep=yes`, so that a failed pretraining cancels them instead of
//!   leaving them pending forever); runs whose π_0 is cached are one array with no dependency;
//! - `jobs.json`: every submission (job id, script, array task → run or π_0), for `status`;
//! - `state/<name>.exit`: the exit code a task left (`cancelled` on SIGTERM, as `scancel` sends: the
//!   script's trap, or 143 when the signal reached the task's process before the script's trap ran).
//!
//! Everything is checked before anything is submitted: the spec (as a local sweep checks it),
//! `sbatch` on the PATH, the partition (`scontrol show partition`), the account (`sacctmgr`), the
//! time limit's form, and then `sbatch --test-only` with the written options.
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The `#SBATCH` options a user may set (`serl-bench sweep --help`).
#[derive(clap::Args, Debug, Default, Clone)]
pub struct SlurmOptions {
    /// Submit the grid to Slurm as job arrays instead of running it here.
    #[arg(long)]
    pub slurm: bool,
    /// Slurm partition (default: the cluster's default partition).
    #[arg(long, requires = "slurm")]
    pub partition: Option<String>,
    /// Time limit per array task, [D-]HH:MM:SS (default: the partition's).
    #[arg(long, requires = "slurm")]
    pub time: Option<String>,
    /// CPUs per array task (default 1: the runs are single-threaded).
    #[arg(long, requires = "slurm")]
    pub cpus_per_task: Option<u32>,
    /// Memory per array task, as sbatch takes it (e.g. 4G).
    #[arg(long, requires = "slurm")]
    pub mem: Option<String>,
    /// Slurm account to charge.
    #[arg(long, requires = "slurm")]
    pub account: Option<String>,
    /// Further sbatch options, written as `#SBATCH` lines (e.g. "--qos=long --exclusive").
    #[arg(long, requires = "slurm", allow_hyphen_values = true)]
    pub extra_sbatch: Option<String>,
}

/// A run of the grid as the scripts need it: name, arguments, and its π_0 entry.
pub struct Task<'a> {
    pub name: &'a str,
    pub args: &'a [String],
    pub pi0: &'a Path,
}

/// One `sbatch` submission, as recorded in `jobs.json`.
#[derive(Serialize, Deserialize, Clone, Debug)]
struct Submission {
    job: String,
    script: String,
    /// Array task id → run name (`runs.sh`) or π_0 entry (`pretrain.sh`).
    tasks: BTreeMap<u32, String>,
}

const JOBS_FILE: &str = "jobs.json";

/// Which array task is what, `tasks.json`: written once with the scripts, read by `resume`.
#[derive(Serialize, Deserialize, Clone, Debug)]
struct Layout {
    /// Task i of `runs.sh`.
    runs: Vec<RunTask>,
    /// Task g of `pretrain.sh`.
    pretrain: Vec<PretrainTask>,
}

#[derive(Serialize, Deserialize, Clone, Debug)]
struct RunTask {
    name: String,
    pi0: PathBuf,
    /// Its pretraining task, if the cache lacked its π_0 when the sweep was submitted.
    pretrain: Option<u32>,
}

#[derive(Serialize, Deserialize, Clone, Debug)]
struct PretrainTask {
    entry: String,
    pi0: PathBuf,
}

const LAYOUT_FILE: &str = "tasks.json";

/// What a runs array waits for: a pretraining task submitted with it, or one already queued.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Dep {
    None,
    New(u32),
    Queued(String),
}

/// One `sbatch` call of a plan: script, array tasks (id → name), dependency.
type Step = (&'static str, BTreeMap<u32, String>, Dep);

/// Writes the scripts and submits the unfinished runs of `tasks` (after checking the cluster
/// and the options); with `dry_run`, prints the scripts and the sbatch commands instead.
pub fn submit(out: &Path, tasks: &[Task], o: &SlurmOptions, dry_run: bool) -> Result<()> {
    let lines = sbatch_lines(o)?;
    let exe = std::env::current_exe().context("locating the serl-bench executable")?;
    let cwd = std::env::current_dir().context("reading the current folder")?;
    let abs_out = cwd.join(out);
    let groups = pretrain_groups(tasks);
    let layout = Layout {
        runs: tasks
            .iter()
            .map(|t| RunTask {
                name: t.name.to_string(),
                pi0: t.pi0.to_path_buf(),
                pretrain: groups.iter().position(|g| g.pi0 == t.pi0).map(|g| g as u32),
            })
            .collect(),
        pretrain: groups
            .iter()
            .map(|g| PretrainTask {
                entry: entry_name(g.pi0),
                pi0: g.pi0.to_path_buf(),
            })
            .collect(),
    };
    let pretrain = pretrain_script(&abs_out, &cwd, &exe, &lines, &groups);
    let runs = runs_script(&abs_out, &cwd, &exe, &lines, tasks);
    let plan = plan(out, &layout, &BTreeMap::new());
    if dry_run {
        println!("# {}\n{pretrain}", out.join("slurm/pretrain.sh").display());
        println!("# {}\n{runs}", out.join("slurm/runs.sh").display());
        for (script, array, dep) in &plan {
            let dep = match dep {
                Dep::New(g) => format!(" --dependency=afterok:<pretrain job>_{g}"),
                _ => String::new(),
            };
            let array = array_list(array.keys());
            let script = out.join("slurm").join(script);
            println!("sbatch --array={array}{dep} {}", script.display());
        }
        return Ok(());
    }
    preflight(o)?;
    let dir = out.join("slurm");
    if dir.join(LAYOUT_FILE).is_file() {
        bail!(
            "{} was submitted to Slurm already: follow it with `serl-bench sweep status {0}` \
             and resubmit what failed with `serl-bench sweep resume {0}`",
            out.display()
        );
    }
    std::fs::create_dir_all(dir.join("state"))
        .with_context(|| format!("creating {}", dir.display()))?;
    write_script(&dir.join("pretrain.sh"), &pretrain)?;
    write_script(&dir.join("runs.sh"), &runs)?;
    test_only(&dir.join("runs.sh"))?;
    let text = serde_json::to_string_pretty(&layout)?;
    std::fs::write(dir.join(LAYOUT_FILE), text).context("writing slurm/tasks.json")?;
    send(out, plan)
}

/// Submits `plan` (pretraining first, its job id filling the runs' dependencies).
fn send(out: &Path, plan: Vec<Step>) -> Result<()> {
    let dir = out.join("slurm");
    let mut pretrain_job: Option<String> = None;
    let mut subs = Vec::new();
    for (script, tasks, dep) in plan {
        let mut args = vec![
            "--parsable".to_string(),
            format!("--array={}", array_list(tasks.keys())),
        ];
        let after = match &dep {
            Dep::None => None,
            Dep::New(g) => Some(format!(
                "{}_{g}",
                pretrain_job
                    .as_ref()
                    .context("a dependency before its pretraining")?
            )),
            Dep::Queued(id) => Some(id.clone()),
        };
        if let Some(a) = &after {
            args.push(format!("--dependency=afterok:{a}"));
            args.push("--kill-on-invalid-dep=yes".into());
        }
        let job = sbatch(&args, &dir.join(script))?;
        println!(
            "submitted {script} as job {job} ({} task(s){})",
            tasks.len(),
            after.map_or(String::new(), |a| format!(", after π_0 job {a}"))
        );
        if script == "pretrain.sh" {
            pretrain_job = Some(job.clone());
        }
        subs.push(Submission {
            job,
            script: script.into(),
            tasks,
        });
    }
    if subs.is_empty() {
        println!("nothing to submit: every run has finished or is queued");
    }
    record(out, subs)?;
    println!("follow it with `serl-bench sweep status {}`", out.display());
    Ok(())
}

/// The distinct π_0 entries of the runs that the cache lacks, in grid order: group g is
/// pretraining task g, made from the first run needing it.
fn pretrain_groups<'a>(tasks: &'a [Task<'a>]) -> Vec<&'a Task<'a>> {
    let mut groups: Vec<&Task> = Vec::new();
    for t in tasks {
        if !t.pi0.join("done").is_file() && !groups.iter().any(|g| g.pi0 == t.pi0) {
            groups.push(t);
        }
    }
    groups
}

/// What to submit given the tasks' cluster states (empty on the first submission): the runs
/// neither finished (results.json) nor queued/running, one array per dependency, after the
/// pretraining of the π_0 entries they need that the cache lacks and no live job is making.
fn plan(out: &Path, layout: &Layout, states: &BTreeMap<String, (JobState, String)>) -> Vec<Step> {
    let live = |n: &str| {
        states
            .get(n)
            .filter(|(s, _)| matches!(s, JobState::Queued | JobState::Running))
            .map(|(_, id)| id.clone())
    };
    let mut needed = BTreeMap::new();
    let mut by_dep: BTreeMap<Dep, BTreeMap<u32, String>> = BTreeMap::new();
    for (i, r) in layout.runs.iter().enumerate() {
        if out.join(&r.name).join("results.json").is_file() || live(&r.name).is_some() {
            continue;
        }
        let dep = match r.pretrain {
            Some(g) if !r.pi0.join("done").is_file() => {
                let entry = &layout.pretrain[g as usize].entry;
                match live(entry) {
                    Some(id) => Dep::Queued(id),
                    None => {
                        needed.insert(g, entry.clone());
                        Dep::New(g)
                    }
                }
            }
            _ => Dep::None,
        };
        by_dep
            .entry(dep)
            .or_default()
            .insert(i as u32, r.name.clone());
    }
    let mut plan: Vec<Step> = Vec::new();
    if !needed.is_empty() {
        plan.push(("pretrain.sh", needed, Dep::None));
    }
    plan.extend(by_dep.into_iter().map(|(d, runs)| ("runs.sh", runs, d)));
    plan
}

fn entry_name(pi0: &Path) -> String {
    pi0.file_name()
        .map_or_else(|| "pi0".into(), |n| n.to_string_lossy().into_owned())
}

/// `#SBATCH` lines of the options, checked for form.
fn sbatch_lines(o: &SlurmOptions) -> Result<Vec<String>> {
    let mut v = vec![format!("--cpus-per-task={}", o.cpus_per_task.unwrap_or(1))];
    if o.cpus_per_task == Some(0) {
        bail!("--cpus-per-task must be at least 1");
    }
    if let Some(t) = &o.time {
        if !time_ok(t) {
            bail!("--time `{t}`: give [D-]HH:MM:SS (e.g. 02:00:00 or 1-00:00:00)");
        }
        v.push(format!("--time={t}"));
    }
    for (flag, val) in [
        ("partition", &o.partition),
        ("mem", &o.mem),
        ("account", &o.account),
    ] {
        if let Some(x) = val {
            if x.is_empty() || x.contains(char::is_whitespace) {
                bail!("--{flag} `{x}`: a single word");
            }
            v.push(format!("--{flag}={x}"));
        }
    }
    if let Some(extra) = &o.extra_sbatch {
        let words = shlex::split(extra)
            .with_context(|| format!("--extra-sbatch `{extra}`: unbalanced quotes"))?;
        for w in words {
            if !w.starts_with('-') {
                bail!("--extra-sbatch: `{w}` is not an sbatch option (options start with -)");
            }
            v.push(w);
        }
    }
    Ok(v)
}

/// `[D-]HH:MM:SS`, `HH:MM:SS`, `MM:SS` or minutes.
fn time_ok(t: &str) -> bool {
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, t),
    };
    let num = |s: &str| !s.is_empty() && s.len() <= 4 && s.chars().all(|c| c.is_ascii_digit());
    days.is_none_or(num)
        && !rest.is_empty()
        && rest.split(':').count() <= 3
        && rest.split(':').all(num)
}

/// The cluster answers, and knows the partition and account, before anything is written.
fn preflight(o: &SlurmOptions) -> Result<()> {
    let probe = Command::new("sbatch").arg("--version").output();
    if !probe.as_ref().is_ok_and(|p| p.status.success()) {
        bail!(
            "sbatch was not found or does not run ({}): submit from a Slurm login node, or run the sweep here without --slurm",
            probe.map_or_else(
                |e| e.to_string(),
                |p| String::from_utf8_lossy(&p.stderr).trim().to_string()
            )
        );
    }
    if let Some(p) = &o.partition {
        let r = capture("scontrol", &["show", "partition", p])?;
        if !r.0 {
            bail!(
                "unknown Slurm partition `{p}` ({}); `sinfo -s` lists them",
                r.1.trim()
            );
        }
    }
    if let Some(a) = &o.account {
        let r = capture(
            "sacctmgr",
            &["-n", "-P", "show", "account", a, "format=Account"],
        )?;
        if !r.0 {
            bail!(
                "--account `{a}` cannot be checked: {} (this cluster keeps no accounts; leave --account out)",
                r.1.trim()
            );
        }
        if !r.1.lines().any(|l| l.trim() == a) {
            bail!("unknown Slurm account `{a}`; `sacctmgr show account` lists them");
        }
    }
    Ok(())
}

/// Runs a Slurm command: (success, stdout and stderr).
fn capture(cmd: &str, args: &[&str]) -> Result<(bool, String)> {
    let o = Command::new(cmd)
        .args(args)
        .output()
        .with_context(|| format!("running {cmd}"))?;
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    Ok((o.status.success(), text))
}

/// `sbatch --test-only` on a written script: the cluster would take its options.
fn test_only(script: &Path) -> Result<()> {
    let o = Command::new("sbatch")
        .args(["--test-only", "--array=0"])
        .arg(script)
        .output()
        .context("running sbatch --test-only")?;
    if !o.status.success() {
        bail!(
            "Slurm refuses the job's options: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    Ok(())
}

/// `sbatch ARGS SCRIPT`, returning the job id.
fn sbatch(args: &[String], script: &Path) -> Result<String> {
    let o = Command::new("sbatch")
        .args(args)
        .arg(script)
        .output()
        .context("running sbatch")?;
    if !o.status.success() {
        bail!(
            "sbatch {} failed: {}",
            script.display(),
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&o.stdout);
    let job = text.trim().split(';').next().unwrap_or("").to_string();
    if job.is_empty() || !job.chars().all(|c| c.is_ascii_digit()) {
        bail!("sbatch printed no job id: `{}`", text.trim());
    }
    Ok(job)
}

fn write_script(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755))
            .with_context(|| format!("making {} executable", path.display()))?;
    }
    Ok(())
}

fn quote(s: &str) -> String {
    shlex::try_quote(s).map_or_else(|_| format!("'{s}'"), |q| q.into_owned())
}

fn quote_path(p: &Path) -> String {
    quote(&p.display().to_string())
}

/// The script's head: shebang, what it is, the `#SBATCH` lines.
fn head(what: &str, job: &str, out: &Path, cwd: &Path, lines: &[String]) -> String {
    let mut s = format!(
        "#!/usr/bin/env bash\n# serl-bench sweep: {what}. Written by `serl-bench sweep --slurm`; \
         task ids are listed in jobs.json.\n#SBATCH --job-name={job}\n#SBATCH --output={}\n\
         #SBATCH --chdir={}\n",
        out.join("logs").join("slurm-%A_%a.out").display(),
        cwd.display()
    );
    for l in lines {
        s += &format!("#SBATCH {l}\n");
    }
    s
}

/// The body shared by both scripts: pick the task's command, run it, leave its exit code.
fn body(out: &Path, exe: &Path, cases: &str, log_dir: &str) -> String {
    let state = out.join("slurm").join("state");
    format!(
        "set -uo pipefail\nexe={}\ncase \"${{SLURM_ARRAY_TASK_ID:?submit this script with sbatch --array}}\" in\n{cases}  \
         *) echo \"no task $SLURM_ARRAY_TASK_ID in this script\" >&2; exit 2 ;;\nesac\n\
         state={}\nmkdir -p \"$state\" {log_dir}\n\
         echo \"$SLURM_JOB_ID $(hostname) $(date +%s)\" > \"$state/$name.started\"\n\
         rm -f \"$state/$name.exit\"\n\
         trap 'echo cancelled > \"$state/$name.exit\"; kill -TERM \"$child\" 2>/dev/null; exit 143' TERM\n\
         \"$exe\" \"${{args[@]}}\" >> {log_dir}/\"$name.log\" 2>&1 &\nchild=$!\nwait \"$child\"\nrc=$?\n\
         if [ \"$rc\" -eq 143 ]; then echo cancelled; else echo \"$rc\"; fi > \"$state/$name.exit\"\n\
         exit \"$rc\"\n",
        quote_path(exe),
        quote_path(&state),
    )
}

fn case_line(id: usize, name: &str, args: &[String]) -> String {
    let args: Vec<String> = args.iter().map(|a| quote(a)).collect();
    format!(
        "  {id}) name={}; args=({}) ;;\n",
        quote(name),
        args.join(" ")
    )
}

fn pretrain_script(
    out: &Path,
    cwd: &Path,
    exe: &Path,
    lines: &[String],
    groups: &[&Task],
) -> String {
    let mut cases = String::new();
    for (g, t) in groups.iter().enumerate() {
        let name = entry_name(t.pi0);
        cases += &case_line(
            g,
            &name,
            &pretrain_args(t.args, &out.join("pretrain").join(&name)),
        );
    }
    let logs = quote_path(&out.join("logs").join("pretrain"));
    head(
        "π_0 pretraining, one array task per cache entry",
        "serl-pi0",
        out,
        cwd,
        lines,
    ) + &body(out, exe, &cases, &logs)
}

fn runs_script(out: &Path, cwd: &Path, exe: &Path, lines: &[String], tasks: &[Task]) -> String {
    let mut cases = String::new();
    for (i, t) in tasks.iter().enumerate() {
        cases += &case_line(i, t.name, t.args);
    }
    let logs = quote_path(&out.join("logs"));
    head(
        "the method runs, one array task per run",
        "serl-runs",
        out,
        cwd,
        lines,
    ) + &body(out, exe, &cases, &logs)
}

/// A run's arguments made into its pretraining: `--out` replaced, `--pretrain-only` added.
fn pretrain_args(args: &[String], out: &Path) -> Vec<String> {
    let mut v = args.to_vec();
    match v.iter().position(|a| a == "--out") {
        Some(i) if i + 1 < v.len() => v[i + 1] = out.display().to_string(),
        _ => v.extend(["--out".into(), out.display().to_string()]),
    }
    v.push("--pretrain-only".into());
    v
}

/// `0-3,7,9-10`.
fn array_list<'a>(ids: impl Iterator<Item = &'a u32>) -> String {
    let mut ranges: Vec<(u32, u32)> = Vec::new();
    for &i in ids {
        match ranges.last_mut() {
            Some((_, hi)) if *hi + 1 == i => *hi = i,
            _ => ranges.push((i, i)),
        }
    }
    let parts: Vec<String> = ranges
        .iter()
        .map(|&(a, b)| {
            if a == b {
                a.to_string()
            } else {
                format!("{a}-{b}")
            }
        })
        .collect();
    parts.join(",")
}

/// Appends submissions to `jobs.json`.
fn record(out: &Path, subs: Vec<Submission>) -> Result<()> {
    let path = out.join("slurm").join(JOBS_FILE);
    let mut all = submissions(out)?;
    all.extend(subs);
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(&all)?)
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))
}

fn submissions(out: &Path) -> Result<Vec<Submission>> {
    let path = out.join("slurm").join(JOBS_FILE);
    match std::fs::read_to_string(&path) {
        Err(_) => Ok(Vec::new()),
        Ok(t) => serde_json::from_str(&t).with_context(|| format!("{} is corrupt", path.display())),
    }
}

/// Whether `out` was submitted to Slurm.
pub fn is_slurm_sweep(out: &Path) -> bool {
    out.join("slurm").join(JOBS_FILE).is_file()
}

/// A run's (or π_0 task's) state on the cluster.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum JobState {
    Queued,
    Running,
    /// Left the queue with this exit (`cancelled`, a code, or `no exit recorded`).
    Ended(String),
}

/// The latest submission's state of every task name (runs and π_0 entries) of the sweep, with
/// its Slurm id (`<array job>_<task>`).
pub fn job_states(out: &Path) -> Result<BTreeMap<String, (JobState, String)>> {
    let subs = submissions(out)?;
    let queue = squeue()?;
    let mut states = BTreeMap::new();
    for s in &subs {
        for (task, name) in &s.tasks {
            let id = format!("{}_{task}", s.job);
            let st = match queue.get(&id).map(String::as_str) {
                Some("PENDING" | "CONFIGURING" | "REQUEUED" | "REQUEUE_HOLD") => JobState::Queued,
                Some("RUNNING" | "COMPLETING" | "SUSPENDED" | "STOPPED") => JobState::Running,
                _ => JobState::Ended(exit_of(out, name)),
            };
            states.insert(name.clone(), (st, id));
        }
    }
    Ok(states)
}

fn exit_of(out: &Path, name: &str) -> String {
    let state = out.join("slurm").join("state");
    match std::fs::read_to_string(state.join(format!("{name}.exit"))) {
        Ok(t) => t.trim().to_string(),
        Err(_) if state.join(format!("{name}.started")).is_file() => {
            "killed, no exit recorded".into()
        }
        Err(_) => "never started".into(),
    }
}

/// `squeue`: job id (`<array job>_<task>`) → state, every array task listed on its own.
fn squeue() -> Result<BTreeMap<String, String>> {
    let (ok, text) = capture("squeue", &["-h", "-r", "-o", "%i|%T"])
        .context("asking Slurm for the queue (squeue)")?;
    if !ok {
        bail!("squeue failed: {}", text.trim());
    }
    Ok(text
        .lines()
        .filter_map(|l| l.split_once('|'))
        .map(|(id, st)| (id.trim().to_string(), st.trim().to_string()))
        .collect())
}

/// Resubmits the runs that are neither finished, queued nor running (failed, cancelled, never
/// submitted), after the pretraining of the π_0 entries they need that the cache still lacks.
pub fn resume(out: &Path) -> Result<()> {
    let path = out.join("slurm").join(LAYOUT_FILE);
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{} was not submitted with --slurm (no {}); rerun its spec with `serl-bench sweep SPEC` to resume it here",
            out.display(),
            path.display()
        )
    })?;
    let layout: Layout =
        serde_json::from_str(&text).with_context(|| format!("{} is corrupt", path.display()))?;
    let states = job_states(out)?;
    send(out, plan(out, &layout, &states))
}
