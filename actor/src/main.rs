//! `actor`: one playroom and the self-model policy, as a process (SPEC §5), plus tools to look at
//! the playroom. Thin: parse flags, set up logging, hand over to the library.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "actor", version, about = "A Playroom actor: one playroom, the self-model policy, history slices to the learner")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Act in one playroom and feed history slices to the learner over iceoryx2 (SPEC §5).
    Run(actor::RunArgs),
}

fn main() -> ExitCode {
    shared::logging::init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => actor::run(&args),
    };
    shared::exit_code(result)
}
