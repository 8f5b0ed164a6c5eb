//! The actor: a rapier3d playroom rendered by wgpu, the self-model policy in tch, and the loop that
//! feeds history slices to the learner (SPEC §2, §4, §5).

pub mod actor_loop;
pub mod dataset;
pub mod history;
pub mod playroom;
pub mod render;
pub mod tools;

use shared::ConfigArgs;

/// Options of `actor run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// This actor's index, 0-based; seeds its playroom (training.seed + id) and names it to the learner.
    #[arg(long, default_value_t = 0)]
    pub id: u32,
    /// Stop after this many env steps (default: run until SIGTERM or Ctrl-C).
    #[arg(long, value_name = "N")]
    pub max_steps: Option<u64>,
}

/// Entry point of `actor run`, callable in-process by tests.
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    let config = args.config.load()?;
    if args.id as usize >= config.transport.max_actors {
        return Err(shared::ConfigError::Invalid {
            field: "--id".into(),
            rule: format!("must be below transport.max_actors ({}), got {}", config.transport.max_actors, args.id),
        }
        .into());
    }
    tracing::info!(id = args.id, profile = %config.profile, variant = %config.model.variant, "actor starting");
    let mut actor = actor_loop::ActorLoop::new(config, args.id)?;
    actor.run(args.max_steps)?;
    tracing::info!(
        id = args.id, env_steps = actor.stats.env_steps, contributions = actor.stats.contributions,
        weights_refused = actor.weights_refused(), "actor stopped"
    );
    Ok(())
}
