//! `learner`: batches from live actors, libtorch updates, weight broadcast, checkpoints and metrics
//! (SPEC §5). Thin: parse flags, set up logging, hand over to the library.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "learner", version, about = "The Playroom learner: trains the world model and self-model on history slices from the actors")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train on slices from the actors and broadcast weights back (SPEC §5).
    Run(learner::RunArgs),
    /// Start a learner and N actors as processes, supervise them, stop them cleanly (what launch.sh runs).
    Launch(learner::launch::LaunchArgs),
}

fn main() -> ExitCode {
    shared::logging::init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => learner::run(&args).map(|_| ()),
        Command::Launch(args) => learner::launch::launch(&args),
    };
    shared::exit_code(result)
}
