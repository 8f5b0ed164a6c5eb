//! `learner`: batches from live actors, libtorch updates, weight broadcast, checkpoints and metrics.
//! Thin: parse flags, set up logging, hand over to the library.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "learner",
    version,
    about = "The Playroom learner: trains the world model and self-model on history slices from the actors"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train on slices from the actors and broadcast weights back.
    Run(learner::RunArgs),
    /// Start a learner and N actors as processes, supervise them, stop them cleanly (what launch.sh runs).
    Launch(learner::launch::LaunchArgs),
    /// Fit elastic-net transfer probes on every encoder layer; write probe.json.
    Probe(learner::evaluation::probe::ProbeArgs),
    /// Draw training curves of one or more runs as PNGs.
    Plot(learner::evaluation::plot::PlotArgs),
    /// Propose loss bins C from a short ID-RP run's recorded losses.
    Calibrate(learner::evaluation::calibrate::CalibrateArgs),
    /// Evaluate checkpoints on the ID validation sets; append to DIR/validation.csv.
    Validate(learner::evaluation::validation::ValidateArgs),
    /// Write Table 1 (ours beside the paper's) as report.md and report.json from run directories.
    Report(learner::evaluation::report::ReportArgs),
    /// Write a checkpoint's weights as plain safetensors (for `actor selfpred` and PyTorch).
    Export(learner::evaluation::export::ExportArgs),
    /// Train every run of a plan file to its updates, resuming, evaluate, rebuild the report.
    Campaign(learner::campaign::CampaignArgs),
    /// Serve the live page of a run: its actors, the self-model's maps, the curves (launch starts it).
    Watch(learner::watch::WatchArgs),
}

fn main() -> ExitCode {
    // First, so every file and directory of a run — and of the processes `launch` starts, which
    // inherit it — is created under it.
    if let Err(e) = owner_only_files() {
        return protocol::exit_code(Err(e));
    }
    protocol::logging::init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => learner::run(&args).map(|_| ()),
        Command::Launch(args) => learner::launch::launch(&args),
        Command::Probe(args) => learner::evaluation::probe::probe(&args).map(|_| ()),
        Command::Plot(args) => learner::evaluation::plot::plot(&args).map(|_| ()),
        Command::Export(args) => learner::evaluation::export::export(&args).map(|_| ()),
        Command::Calibrate(args) => learner::evaluation::calibrate::calibrate(&args).map(|_| ()),
        Command::Validate(args) => learner::evaluation::validation::validate(&args).map(|_| ()),
        Command::Report(args) => learner::evaluation::report::report(&args),
        Command::Campaign(args) => learner::campaign::campaign(&args),
        Command::Watch(args) => learner::watch::watch(&args),
    };
    protocol::exit_code(result)
}

/// Run files (configs, checkpoints, metrics, logs) are the user's alone: umask 077 makes files 0600
/// and directories 0700. `PLAYROOM_UMASK` (octal, e.g. 022) chooses another mask, e.g. to share
/// runs with a group.
fn owner_only_files() -> anyhow::Result<()> {
    let mask = match std::env::var("PLAYROOM_UMASK") {
        Err(std::env::VarError::NotPresent) => 0o077,
        Ok(v) => match u32::from_str_radix(v.trim(), 8) {
            Ok(m) if m <= 0o777 => m,
            _ => return Err(protocol::UsageError(format!("PLAYROOM_UMASK must be an octal mask such as 022 or 077, got '{v}'")).into()),
        },
        Err(e) => return Err(protocol::UsageError(format!("PLAYROOM_UMASK: {e}")).into()),
    };
    // SAFETY: umask(2) only sets this process's file-mode creation mask; it cannot fail.
    unsafe {
        libc::umask(mask as libc::mode_t);
    }
    Ok(())
}
