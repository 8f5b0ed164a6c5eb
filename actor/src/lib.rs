//! The actor: a rapier3d playroom rendered by wgpu, the self-model policy in tch, and the loop that
//! feeds history slices to the learner (SPEC §2, §4, §5).

use std::path::PathBuf;

use shared::ConfigArgs;

/// Options of `actor run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// This actor's index, 0-based; seeds its playroom (training.seed + id) and names it to the learner.
    #[arg(long, default_value_t = 0)]
    pub id: u32,
    /// Run directory shared with the learner (logs, resolved config).
    #[arg(long, value_name = "DIR", default_value = "runs/default")]
    pub run_dir: PathBuf,
}

/// Entry point of `actor run`, callable in-process by tests.
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    let config = args.config.load()?;
    tracing::info!(id = args.id, profile = %config.profile, variant = %config.model.variant, "actor starting");
    anyhow::bail!("the actor loop is not built yet (issue 5); config {} is valid", args.config.config.display())
}
