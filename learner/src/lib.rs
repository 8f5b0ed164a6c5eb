//! The learner: assembles batches from live actors, runs the libtorch updates, broadcasts weights,
//! checkpoints and writes metrics; and `launch`, the supervisor of a whole run.

pub mod batcher;
pub mod campaign;
pub mod checkpoint;
pub mod evaluation;
pub mod launch;
pub mod learner;
pub mod metrics;
pub mod run_dir;
pub mod stages;
pub mod tfevents;
pub mod watch;

use std::path::PathBuf;

use protocol::ConfigArgs;

/// Options of `learner run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Run directory: resolved config, metrics, checkpoints.
    #[arg(long, value_name = "DIR", default_value = "runs/default")]
    pub run_dir: PathBuf,
    /// Resume from the newest checkpoint in the run directory (weights, optimiser, policy_version).
    /// Needed, like --fresh, to start in a directory that already holds a run.
    #[arg(long)]
    pub resume: bool,
    /// Start over in a run directory that already holds a run: move it aside to
    /// DIR.replaced-<UTC time> (nothing is deleted), then train from scratch.
    #[arg(long, conflicts_with = "resume")]
    pub fresh: bool,
}

/// The options of the commands that read a trained run (`learner validate`, `probe`, `export`).
#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    /// Run directory: its config.toml and checkpoints are read, results are written beside them.
    #[arg(long, value_name = "DIR")]
    pub run_dir: PathBuf,
    /// One checkpoint file (default: the run's own checkpoints).
    #[arg(long, value_name = "FILE")]
    pub checkpoint: Option<PathBuf>,
    /// Config (default: DIR/config.toml, the run's resolved config).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one config value, e.g. `--set evaluation.dataset_dir=data/cpu`; repeatable.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub sets: Vec<String>,
}

impl EvalArgs {
    /// The config to evaluate with: --config or the run's resolved config, with --set applied.
    pub fn load_config(&self) -> Result<protocol::Config, protocol::ConfigError> {
        let path = self.config.clone().unwrap_or_else(|| run_dir::config_toml(&self.run_dir));
        protocol::Config::load(&path, &self.sets)
    }
}

/// Entry point of `learner run`, callable in-process by tests.
pub fn run(args: &RunArgs) -> anyhow::Result<learner::Stop> {
    let config = args.config.load()?;
    let start = run_dir::Start::from_flags(args.resume, args.fresh);
    if let Some(aside) = run_dir::prepare(&args.run_dir, &config, start).map_err(run_dir::RunDirError::into_anyhow)? {
        eprintln!("learner: moved the old run in {} aside to {}", args.run_dir.display(), aside.display());
    }
    config.write_resolved(&args.run_dir)?;
    tracing::info!(
        profile = %config.profile, variant = %config.model.variant, actors = config.training.actors,
        run_dir = %args.run_dir.display(), "learner starting"
    );
    let mut learner = learner::Learner::new(config, args.run_dir.clone(), args.resume)?;
    learner.run()
}
