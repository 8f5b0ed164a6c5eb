//! The actor: a rapier3d playroom rendered by wgpu, the self-model policy in tch, and the loop that
//! feeds history slices to the learner (ARCHITECTURE.md, "Data flow").

pub mod actor_loop;
pub mod dataset;
pub mod history;
pub mod stages;
pub mod tools;
pub mod window;

use protocol::ConfigArgs;
pub use room::{playroom, render};

/// Options of `actor run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// This actor's index, 0-based; seeds its playroom (with training.seed and where the run stands) and names it to the learner.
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
        return Err(protocol::ConfigError::Invalid {
            field: "--id".into(),
            rule: format!("must be below transport.max_actors ({}), got {}", config.transport.max_actors, args.id),
        }
        .into());
    }
    ask_scheduler(&config.policy);
    tracing::info!(id = args.id, profile = %config.profile, variant = %config.model.variant, "actor starting");
    let mut actor = actor_loop::ActorLoop::new(config, args.id)?;
    actor.run(args.max_steps)?;
    tracing::info!(
        id = args.id,
        env_steps = actor.stats.play.env_steps,
        contributions = actor.stats.contributions,
        weights_refused = actor.weights_refused(),
        "actor stopped"
    );
    Ok(())
}

/// Yield the cores to the learner, the serial stage, and take longer turns (`policy.nice` and
/// `policy.slice_ms` say why and what each measured). A failure only costs speed, so it is logged,
/// not fatal.
fn ask_scheduler(policy: &protocol::config::PolicyConfig) {
    if let Err(e) = protocol::sched::lower_priority(policy.nice) {
        tracing::warn!(increment = policy.nice, "could not lower this actor's priority: {e}");
    }
    if let Err(e) = protocol::sched::set_slice_ms(policy.slice_ms) {
        tracing::warn!(slice_ms = policy.slice_ms, "could not set this actor's time slice: {e}");
    }
}
