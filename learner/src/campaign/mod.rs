//! `learner campaign`: train every run of a plan to its number of updates, evaluate what changed,
//! rebuild the report — and, interrupted at any point, carry on where it stopped when run again.
//!
//! ```text
//! load and check the plan (every run's config resolves)
//! make the held-out datasets if they are missing (they are regenerated from their seed), and
//!     the probe's own if the plan names them
//! for each run, in plan order:
//!     if it takes C from a twin: `learner calibrate` the twin once, train with its proposed C
//!     if it continues an earlier run: start from that run's final checkpoint and rows
//!     while it is short of its updates: `learner launch` it (resuming from its checkpoint)
//!     once trained: probe the final encoder (on the plan's probe sets, if it names them), export
//!         its weights, keep only the newest checkpoint,
//!         record a video of the agent and its Figure 5 view
//!     rebuild the campaign's report
//! ```
//! Each step is a child process of this binary (`learner launch`, `probe`, …), so the campaign
//! holds no model and a crash of one step loses only that step.

mod plan;
mod progress;

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

use crate::run_dir;

pub use plan::{CFrom, LoadedPlan, Plan, PlanError, RunPlan};
pub use progress::RunState;

#[derive(Debug, clap::Args)]
pub struct CampaignArgs {
    /// The plan file.
    #[arg(long, value_name = "FILE", default_value = "results/cpu/campaign.toml")]
    pub plan: PathBuf,
    /// Print where the campaign stands and exit.
    #[arg(long)]
    pub status: bool,
    /// Stop cleanly after this many minutes (the running step is interrupted and checkpoints), so a
    /// session can end with its runs resumable.
    #[arg(long, value_name = "M")]
    pub minutes: Option<f64>,
    /// Actor processes per run (default: each run's training.actors).
    #[arg(long, value_name = "N")]
    pub actors: Option<usize>,
    /// Train only (the datasets are still made first, so live validation runs); leave probes,
    /// exports and the report for a later call.
    #[arg(long)]
    pub skip_eval: bool,
}

pub fn campaign(args: &CampaignArgs) -> Result<()> {
    // `{:#}`: the refusal with what it wraps (a run's config error, the reason a read failed).
    let plan = LoadedPlan::load(&args.plan).map_err(|e| protocol::UsageError(format!("{:#}", anyhow::Error::new(e))))?;
    let states = || plan.plan.runs.iter().map(|r| RunState::read(&plan, r)).collect::<Vec<_>>();
    print!("{}", progress::table(&states()));
    if args.status {
        return Ok(());
    }
    protocol::termination::install().context("installing the SIGINT/SIGTERM handlers")?;
    let deadline = args.minutes.map(|m| Instant::now() + Duration::from_secs_f64(60.0 * m));
    let steps = Steps { exe: std::env::current_exe().context("finding this binary")?, deadline };
    // Before any training: without them a run trains without live validation, and its curves
    // cannot be made afterwards (only the newest checkpoint is kept).
    steps.datasets(&plan.plan.config, &plan.plan.set)?;
    if !plan.plan.probe_sets().is_empty() {
        steps.datasets(&plan.plan.config, &plan.plan.probe_sets())?;
    }
    let mut failed: Vec<String> = Vec::new();
    if !args.skip_eval {
        // Runs evaluated before videos existed get theirs first (seconds each), so the report links
        // every trained agent even while the rest of the plan trains.
        let mut made = false;
        for run in &plan.plan.runs {
            let (dir, state) = (plan.run_dir(run), RunState::read(&plan, run));
            if state.evaluated && !dir.join(run_dir::REPLAY_GIF).exists() && !steps.should_stop() {
                println!("==> a video and the Figure 5 view of {}", run.name);
                match steps.views(&dir, &run.name, state.done) {
                    Ok(()) => made = true,
                    Err(e) => failed.push(format!("{}: {e:#}", run.name)),
                }
            }
        }
        if made {
            steps.report(&plan)?;
        }
    }
    for (run, config) in plan.plan.runs.iter().zip(&plan.configs) {
        let dir = plan.run_dir(run);
        let mut state = RunState::read(&plan, run);
        let mut sets = plan.plan.sets_for(run);
        if !state.trained()
            && let Some(from) = &run.c_from
        {
            let c = steps.calibrated_c(&plan, from)?;
            sets.push(format!("policy.loss_bins=[{}]", loss_bins(c, from.edges)));
        }
        if let Some(source) = run.continues.as_deref().and_then(|name| plan.run(name))
            && state.done == 0
        {
            continue_from(&plan.run_dir(source), &dir).with_context(|| format!("{}: starting from {}", run.name, source.name))?;
            state = RunState::read(&plan, run);
        }
        while !state.trained() {
            if steps.should_stop() {
                return stopped(&states(), &failed);
            }
            println!(
                "==> training {} ({}, seed {}) from {} to {} updates in {}",
                run.name,
                run.variant,
                run.seed,
                state.done,
                run.updates,
                dir.display()
            );
            steps.train(&plan, &sets, config, &dir, args.actors)?;
            let before = state.done;
            state = RunState::read(&plan, run);
            if steps.should_stop() {
                return stopped(&states(), &failed);
            }
            if state.done <= before && !state.trained() {
                bail!(
                    "{}: `learner launch` ended without progress ({} updates); see {}",
                    run.name,
                    state.done,
                    run_dir::logs(&dir).display()
                );
            }
        }
        if !args.skip_eval && !state.evaluated {
            if steps.should_stop() {
                return stopped(&states(), &failed);
            }
            println!("==> evaluating {} at {} updates", run.name, state.done);
            if let Err(e) = steps.evaluate(&dir, &plan.plan.probe_sets()) {
                if steps.should_stop() {
                    return stopped(&states(), &failed);
                }
                // One run's evaluation must not hold up the training of the rest (a probe's LAPACK
                // failure once ended a campaign and left the machine idle); the next call
                // evaluates it again, and this one ends non-zero saying so.
                println!("==> evaluating {} failed: {e:#}\n    going on with the next run", run.name);
                failed.push(format!("{}: {e:#}", run.name));
                continue;
            }
            prune_to_newest(&run_dir::checkpoints(&dir));
            progress::mark_evaluated(&dir, state.done)
                .with_context(|| format!("writing {}", dir.join(run_dir::EVALUATED_JSON).display()))?;
            // After the mark: a failed video is made again by the next call's first pass, without
            // probing the run again.
            if let Err(e) = steps.views(&dir, &run.name, state.done) {
                println!("==> the video of {} failed: {e:#}", run.name);
                failed.push(format!("{}: {e:#}", run.name));
            }
            steps.report(&plan)?;
        }
    }
    if !args.skip_eval {
        // Cheap (seconds), and a report that failed after a run's evaluation is made again here.
        steps.report(&plan)?;
    }
    print!("{}", progress::table(&states()));
    evaluations_failed(&failed)
}

/// The `policy.loss_bins` list for a calibrated C: C itself, or with three edges C times the
/// paper's two-object spread.
fn loss_bins(c: f64, edges: usize) -> String {
    use crate::evaluation::calibrate::PAPER_SPREAD;
    let bins: Vec<f64> = if edges == 3 { PAPER_SPREAD.iter().map(|k| k * c).collect() } else { vec![c] };
    bins.iter().map(|b| b.to_string()).collect::<Vec<_>>().join(", ")
}

fn stopped(states: &[RunState], failed: &[String]) -> Result<()> {
    println!("==> campaign stopped; run the same command again to continue");
    print!("{}", progress::table(states));
    evaluations_failed(failed)
}

/// Whether any run's evaluation failed in this call: then the call ends non-zero, naming them.
fn evaluations_failed(failed: &[String]) -> Result<()> {
    if failed.is_empty() {
        return Ok(());
    }
    bail!("evaluation failed for {} run(s); run the campaign again to retry:\n  {}", failed.len(), failed.join("\n  "))
}

/// Start `dir` where the trained run in `source` ended: its config.toml (so `--resume` refuses a
/// continuation that would train the checkpoint under another experiment), its rows of metrics.csv
/// and validation.csv (so curves and the time to attention span the whole training), then its
/// newest checkpoint, which `learner launch --resume` continues. The checkpoint comes last and
/// every copy is atomic, so an interruption leaves `dir` without a checkpoint and the next call
/// copies again.
fn continue_from(source: &Path, dir: &Path) -> Result<()> {
    let checkpoint = crate::checkpoint::list(&run_dir::checkpoints(source)).into_iter().next().context("it has no checkpoint")?;
    std::fs::create_dir_all(run_dir::checkpoints(dir))?;
    for name in [run_dir::CONFIG_TOML, run_dir::METRICS_CSV, run_dir::VALIDATION_CSV] {
        if source.join(name).exists() {
            copy_atomically(&source.join(name), &dir.join(name))?;
        }
    }
    let name = checkpoint.file_name().context("a checkpoint file name")?;
    copy_atomically(&checkpoint, &run_dir::checkpoints(dir).join(name))?;
    println!("==> {} starts from {}", dir.display(), checkpoint.display());
    Ok(())
}

fn copy_atomically(from: &Path, to: &Path) -> Result<()> {
    protocol::atomic::copy(from, to).with_context(|| format!("copying {} to {}", from.display(), to.display()))
}

/// Keep only the newest checkpoint of a trained run: what a later session needs to continue it
/// (e.g. to a higher target), at 2.5 MB per run on the cpu profile.
fn prune_to_newest(dir: &Path) {
    for old in crate::checkpoint::list(dir).into_iter().skip(1) {
        let _ = std::fs::remove_file(old);
    }
}

/// Start a step that stops cleanly (SIGINT: a launch checkpoints) if the campaign dies, even by
/// SIGKILL; spawned from the main thread, which lives as long as the campaign (PR_SET_PDEATHSIG
/// fires when the forking thread exits).
fn spawn(mut cmd: Command) -> std::io::Result<Child> {
    let campaign = std::process::id() as libc::pid_t;
    // SAFETY: prctl, getppid and _exit are async-signal-safe and the closure allocates nothing.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGINT as libc::c_ulong, 0, 0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The campaign died before prctl took effect: do not run unsupervised.
            if libc::getppid() != campaign {
                libc::_exit(1);
            }
            Ok(())
        });
    }
    cmd.spawn()
}

/// The child processes of a campaign.
struct Steps {
    exe: PathBuf,
    deadline: Option<Instant>,
}

impl Steps {
    fn should_stop(&self) -> bool {
        protocol::termination::requested() || self.deadline.is_some_and(|d| Instant::now() >= d)
    }

    /// `sets`: the run's overrides (`Plan::sets_for`, and a calibrated C).
    fn train(&self, plan: &LoadedPlan, sets: &[String], config: &protocol::Config, dir: &Path, actors: Option<usize>) -> Result<()> {
        let mut cmd = Command::new(&self.exe);
        cmd.arg("launch").arg("--config").arg(&plan.plan.config).arg("--run-dir").arg(dir);
        if run_dir::holds_run(dir)?.is_some() {
            cmd.arg("--resume");
        }
        for set in sets {
            cmd.arg("--set").arg(set);
        }
        let actors = actors.unwrap_or(config.training.actors);
        cmd.arg("--set").arg(format!("training.actors={actors}"));
        self.wait(spawn(cmd).context("starting `learner launch`")?, "learner launch")
    }

    /// The C that `from`'s twin proposes by the rule (|C| = 1), calibrating it first unless its
    /// calibration.json already read the losses from `from.min_policy_version` on. The twin is an
    /// earlier run of the plan (the plan check says so), so it is trained by now; its losses.csv
    /// and calibration.json are committed with it, so a resume on another machine gets the same C.
    fn calibrated_c(&self, plan: &LoadedPlan, from: &CFrom) -> Result<f64> {
        use crate::evaluation::calibrate::{proposed_c, proposed_relative_c};
        let twin = plan.run(&from.run).expect("the plan check found the twin");
        let dir = plan.run_dir(twin);
        anyhow::ensure!(RunState::read(plan, twin).trained(), "c_from: `{}` is not trained yet", from.run);
        let read = |dir: &Path| match from.relative {
            Some(width) => proposed_relative_c(dir, width).map(|(v, c)| (v, Some(c))),
            None => proposed_c(dir),
        };
        let current = read(&dir).ok().filter(|(v, _)| *v == from.min_policy_version);
        let (_, c) = match current {
            Some(found) => found,
            None => {
                println!("==> calibrating C from {} (losses from policy_version {})", from.run, from.min_policy_version);
                let mut cmd = Command::new(&self.exe);
                cmd.arg("calibrate").arg("--run-dir").arg(&dir).arg("--min-policy-version").arg(from.min_policy_version.to_string());
                if let Some(width) = from.relative {
                    cmd.arg("--relative").arg(width.to_string());
                }
                self.wait(spawn(cmd).context("starting `learner calibrate`")?, "calibrate")?;
                if self.should_stop() {
                    bail!("interrupted during `learner calibrate`; run the campaign again to redo it");
                }
                read(&dir)?
            }
        };
        c.with_context(|| {
            format!(
                "c_from: the ego-motion and play losses of `{}` overlap, so the rule proposes no C (see {}); give this run a C with set = [\"policy.loss_bins=[...]\"] instead",
                from.run,
                dir.join(run_dir::CALIBRATION_JSON).display()
            )
        })
    }

    /// Probe the final encoder (probe.json records the checkpoint) and export its weights.
    fn evaluate(&self, dir: &Path, probe_sets: &[String]) -> Result<()> {
        for step in ["probe", "export"] {
            let mut cmd = Command::new(&self.exe);
            cmd.arg(step).arg("--run-dir").arg(dir);
            if step == "probe" {
                for set in probe_sets {
                    cmd.arg("--set").arg(set);
                }
            }
            self.wait(spawn(cmd).with_context(|| format!("starting `learner {step}`"))?, step)?;
            if self.should_stop() {
                bail!("interrupted during `learner {step}`; run the campaign again to redo it");
            }
        }
        Ok(())
    }

    /// What a reader looks at: a video of the agent acting (`actor replay`) and its self-prediction
    /// maps with the Figure 5 view (`actor selfpred`), both from the exported final weights.
    fn views(&self, dir: &Path, name: &str, updates: u64) -> Result<()> {
        let actor = self.exe.with_file_name("actor");
        let (config, weights) = (run_dir::config_toml(dir), dir.join(run_dir::WEIGHTS_SAFETENSORS));
        if !weights.exists() {
            // Exports are not committed; the final checkpoint is.
            let mut cmd = Command::new(&self.exe);
            cmd.arg("export").arg("--run-dir").arg(dir);
            self.wait(spawn(cmd).context("starting `learner export`")?, "export")?;
        }
        let mut cmd = Command::new(&actor);
        cmd.arg("replay").arg("--config").arg(&config).arg("--weights").arg(&weights).arg("--out").arg(dir.join(run_dir::REPLAY_GIF));
        cmd.arg("--label").arg(format!("{name}, update {updates}"));
        self.wait(spawn(cmd).context("starting `actor replay`")?, "actor replay")?;
        let mut cmd = Command::new(&actor);
        cmd.arg("selfpred").arg("--config").arg(&config).arg("--weights").arg(&weights).arg("--out").arg(dir.join(run_dir::SELFPRED_DIR));
        cmd.args(["--steps", "200", "--figure5-only"]);
        self.wait(spawn(cmd).context("starting `actor selfpred`")?, "actor selfpred")
    }

    /// Draw the curves of every run that has trained (seeds around their means) and write the report.
    fn report(&self, plan: &LoadedPlan) -> Result<()> {
        let dirs: Vec<PathBuf> =
            plan.plan.runs.iter().filter(|r| r.table).map(|r| plan.run_dir(r)).filter(|d| d.join(run_dir::METRICS_CSV).exists()).collect();
        if dirs.is_empty() {
            return Ok(());
        }
        let out = plan.path.parent().unwrap_or(Path::new(".")).join(&plan.plan.runs_dir);
        let mut cmd = Command::new(&self.exe);
        cmd.arg("plot").arg("--out").arg(out.join(crate::evaluation::report::FIGURES_DIR));
        for d in &dirs {
            cmd.arg("--run-dir").arg(d);
        }
        self.wait(spawn(cmd).context("starting `learner plot`")?, "plot")?;
        let mut cmd = Command::new(&self.exe);
        cmd.arg("report").arg("--out").arg(&out).arg("--command").arg(format!("learner campaign --plan {}", plan.path.display()));
        for d in dirs {
            cmd.arg("--run-dir").arg(d);
        }
        self.wait(spawn(cmd).context("starting `learner report`")?, "report")
    }

    /// The held-out datasets of the profile (with the plan's overrides), made once (about ten
    /// minutes on the cpu profile).
    fn datasets(&self, profile: &Path, sets: &[String]) -> Result<()> {
        let config = protocol::Config::load(profile, sets)?;
        let dir = PathBuf::from(&config.evaluation.dataset_dir);
        if dir.join("id_easy/manifest.json").exists() && dir.join("recognition/manifest.json").exists() {
            return Ok(());
        }
        println!("==> making the held-out datasets in {} (from evaluation.dataset_seed)", dir.display());
        let actor = self.exe.with_file_name("actor");
        let mut cmd = Command::new(&actor);
        // The bytes do not depend on the thread count; every core makes them sooner.
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        cmd.arg("dataset").arg("--config").arg(profile).arg("--threads").arg(threads.to_string());
        for set in sets {
            cmd.arg("--set").arg(set);
        }
        self.wait(spawn(cmd).with_context(|| format!("starting {} dataset", actor.display()))?, "actor dataset")
    }

    /// Wait for a child; on an interrupt or the deadline, pass SIGINT on (the child stops cleanly:
    /// `learner launch` checkpoints) and wait for it to exit.
    fn wait(&self, mut child: Child, what: &str) -> Result<()> {
        let mut signalled = false;
        loop {
            if let Some(status) = child.try_wait()? {
                if !status.success() {
                    if !signalled {
                        bail!("`{what}` failed ({status})");
                    }
                    tracing::info!(step = what, %status, "interrupted step exited");
                }
                return Ok(());
            }
            if self.should_stop() && !signalled {
                // SAFETY: kill(2) on our own child's pid.
                unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
                signalled = true;
            }
            std::thread::sleep(Duration::from_millis(250));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::loss_bins;

    #[test]
    fn three_edges_spread_the_calibrated_c_as_the_paper_spread_its_two_object_bins() {
        assert_eq!(loss_bins(0.3, 1), "0.3");
        let bins: Vec<f64> = loss_bins(0.28, 3).split(", ").map(|b| b.parse().unwrap()).collect();
        assert_eq!(bins.len(), 3, "{bins:?}");
        for (b, paper) in bins.iter().zip([0.28, 0.44, 0.59]) {
            assert!((b - paper).abs() < 1e-12, "{bins:?}");
        }
    }
}
