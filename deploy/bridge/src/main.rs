//! `bridge`: carries one host's iceoryx2 history-slice and weight services over zenoh, so actors
//! on other hosts feed a learner (deploy/README.md). `launch.sh --listen` / `--connect` start it.

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use clap::Parser;

#[derive(Debug, Parser)]
#[command(name = "bridge", version, about = "Carry Playroom's slices, weights and credits between this host's iceoryx2 and zenoh")]
struct Cli {
    #[command(flatten)]
    config: protocol::ConfigArgs,
    /// `learner`: this host runs the learner and listens; `actors`: this host runs actors and connects.
    #[arg(long, value_enum)]
    role: bridge::Role,
    /// zenoh endpoint to listen on (learner) or connect to (actors), e.g. tcp/10.0.0.5:7447;
    /// repeatable. Default: network.listen or network.connect of the config.
    #[arg(long = "endpoint", value_name = "ENDPOINT")]
    endpoints: Vec<String>,
}

fn main() -> ExitCode {
    protocol::logging::init();
    let cli = Cli::parse();
    protocol::exit_code(run(&cli))
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let mut config = cli.config.load()?;
    if !cli.endpoints.is_empty() {
        match cli.role {
            bridge::Role::Learner => config.network.listen = cli.endpoints.clone(),
            bridge::Role::Actors => config.network.connect = cli.endpoints.clone(),
        }
        protocol::config::validate(&config)?;
    }
    let role = cli.role;
    let endpoints = match cli.role {
        bridge::Role::Learner => config.network.listen.clone(),
        bridge::Role::Actors => config.network.connect.clone(),
    };
    // A node of our own installs iceoryx2's SIGINT/SIGTERM handling and tells us when to stop.
    let signals = protocol::transport::Transport::open(&config, "bridge")?;
    let stop = Arc::new(AtomicBool::new(false));
    let worker = {
        let stop = stop.clone();
        std::thread::spawn(move || bridge::run(&config, role, &endpoints, stop.clone()))
    };
    while !worker.is_finished() {
        if signals.termination_requested() {
            stop.store(true, Ordering::Relaxed);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let counters = worker.join().map_err(|_| anyhow::anyhow!("the bridge panicked"))??;
    let [slices, weights, progress, refused] = counters.snapshot();
    tracing::info!(slices, weights, progress, refused, "bridge stopped");
    Ok(())
}
