//! The actor's step, stage by stage, on one thread: the real `ActorLoop::step` with its stage timer
//! on (physics, render + readback, encode, policy, world-model loss, history and publish), so what
//! is measured is the loop that runs in `actor run`. This process plays the learner's side of the
//! services: between steps, outside the clock, it drains the slices and hands back every credit at
//! once, so the actor never waits.

use protocol::transport::Transport;
use protocol::Config;

use crate::actor_loop::ActorLoop;
use crate::stages::Stages;

/// Run `steps` actor steps of `config` (warm-up excluded) and time each stage.
pub fn run(config: &Config, steps: usize) -> anyhow::Result<Stages> {
    let mut config = config.clone();
    config.transport.service_prefix = format!("bench-step-{}", std::process::id());
    let learner = Transport::open(&config, "learner")?;
    let subscriber = learner.history_subscriber()?;
    let progress = learner.progress_publisher()?;
    let mut actor = ActorLoop::new(config.clone(), 0)?;
    let mut credits = vec![0u64; 2 * config.transport.max_actors];
    credits[0] = actor.incarnation();
    actor.begin();
    let warm_up = 50;
    for step in 0..warm_up + steps {
        if step == warm_up {
            actor.start_timing();
        }
        // A termination request ends the bench: stages of a cut-short run are not a measurement.
        anyhow::ensure!(actor.step()?, "interrupted after {step} steps");
        while subscriber.receive()?.is_some() {}
        credits[1] = actor.stats.contributions;
        Transport::publish_progress(&progress, 0, 1, &credits)?;
    }
    Ok(actor.stages().expect("timing was started"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stages_of_the_real_step_add_up_and_the_actor_never_waits() {
        let config = protocol::testing::smoke(&[]);
        let stages = run(&config, 30).unwrap();
        assert_eq!(stages.steps, 30);
        assert_eq!(stages.credit_wait, 0.0, "the bench hands back every credit");
        let parts: f64 = stages.rows().iter().map(|(_, ms)| ms).sum::<f64>() * stages.steps as f64 / 1e3;
        assert!((parts - stages.total).abs() <= 1e-3 * stages.total.max(1e-3), "stages {parts} s, step {} s", stages.total);
        assert!(stages.rows().iter().all(|(_, ms)| *ms > 0.0), "every stage ran: {:?}", stages.rows());
    }
}
