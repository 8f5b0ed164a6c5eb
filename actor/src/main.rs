//! `actor`: one playroom and the self-model policy, as a process, plus tools to look at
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
    /// Act in one playroom and feed history slices to the learner over iceoryx2.
    Run(actor::RunArgs),
    /// Run a random policy for a few steps; write the frames as PNGs and the ground truth as JSON.
    Snapshot(actor::tools::snapshot::SnapshotArgs),
    /// Render the 16 shapes, each in front of the camera, into one contact sheet (4x4, id order).
    Shapes(actor::tools::shapes::ShapesArgs),
    /// Time one playroom single-threaded (physics, render, both) and the full actor step by stage.
    Bench(actor::tools::bench::BenchArgs),
    /// Self-prediction maps for a rollout of a trained agent, as PNGs (the paper's Figure 5).
    Selfpred(actor::tools::selfpred::SelfPredArgs),
    /// σ of given candidate actions in one state, as the curious policy scores them (raw f32 files).
    Score(actor::tools::score::ScoreArgs),
    /// A video of a trained agent acting in a seeded room: camera beside a plan, as a GIF.
    Replay(actor::tools::replay::ReplayArgs),
    /// Generate the evaluation datasets (ID validation, transfer) with a random policy (docs/datasets.md).
    Dataset(actor::dataset::DatasetArgs),
}

fn main() -> ExitCode {
    protocol::logging::init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => actor::run(&args),
        Command::Snapshot(args) => actor::tools::snapshot::snapshot(&args),
        Command::Shapes(args) => actor::tools::shapes::shapes(&args),
        Command::Bench(args) => {
            let result = actor::tools::bench::bench(&args);
            // The bench's nodes are dropped: leave no iceoryx2 segment behind, as a stopped run
            // does not (the launcher does this for `run`).
            protocol::transport::remove_idle_global_segment();
            result
        }
        Command::Selfpred(args) => actor::tools::selfpred::selfpred(&args),
        Command::Dataset(args) => actor::dataset::dataset(&args),
        Command::Replay(args) => actor::tools::replay::replay(&args),
        Command::Score(args) => actor::tools::score::score(&args),
    };
    protocol::exit_code(result)
}
