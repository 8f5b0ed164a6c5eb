//! The actor's step, stage by stage, on one thread: the real `ActorLoop::step` with its stage timer
//! on (physics, render + readback, encode, policy, world-model loss, history and publish), so what
//! is measured is the loop that runs in `actor run`. This process plays the learner's side of the
//! services: between steps, outside the clock, it drains the slices and hands back every credit at
//! once, so the actor never waits.
//!
//! With `flush_every` = n it also flushes the last-level cache every n steps, outside the clock:
//! what an actor in the running system finds after each turn, since between two of its turns the
//! learner's update and the other actors' turns have run (notes/performance.md, "Benchmarks").

use protocol::Config;
use protocol::transport::Transport;

use crate::actor_loop::ActorLoop;
use crate::stages::Stages;

/// Run `steps` actor steps of `config` (warm-up excluded) and time each stage; with `flush_every`
/// > 0, on a cold last-level cache every `flush_every` steps.
pub fn run(config: &Config, steps: usize, flush_every: usize) -> anyhow::Result<Stages> {
    let mut flush = CacheFlush::new(flush_every);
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
        flush.after_step(step);
    }
    Ok(actor.stages().expect("timing was started"))
}

/// Writes one byte per cache line through a buffer three times the last-level cache, so the next
/// step reads its code, weights and buffers from memory as it does after another process's turn.
struct CacheFlush {
    every: usize,
    buffer: Vec<u8>,
}

impl CacheFlush {
    fn new(every: usize) -> Self {
        let buffer = if every > 0 { vec![1; 3 * last_level_cache_bytes().max(16 << 20)] } else { Vec::new() };
        Self { every, buffer }
    }

    fn after_step(&mut self, step: usize) {
        if self.every == 0 || !(step + 1).is_multiple_of(self.every) {
            return;
        }
        for i in (0..self.buffer.len()).step_by(64) {
            self.buffer[i] = self.buffer[i].wrapping_add(1);
        }
        std::hint::black_box(&self.buffer);
    }
}

/// The largest cache of CPU 0 as sysfs gives it (`32768K`), 32 MiB where it cannot be read.
fn last_level_cache_bytes() -> usize {
    let dir = std::path::Path::new("/sys/devices/system/cpu/cpu0/cache");
    let sizes = std::fs::read_dir(dir).into_iter().flatten().flatten().filter_map(|entry| {
        let text = std::fs::read_to_string(entry.path().join("size")).ok()?;
        let text = text.trim();
        let (digits, unit) = text.split_at(text.find(|c: char| !c.is_ascii_digit()).unwrap_or(text.len()));
        let scale = match unit {
            "K" => 1 << 10,
            "M" => 1 << 20,
            "" => 1,
            _ => return None,
        };
        Some(digits.parse::<usize>().ok()? * scale)
    });
    sizes.max().unwrap_or(32 << 20)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stages_of_the_real_step_add_up_and_the_actor_never_waits_warm_or_cold() {
        let config = protocol::testing::smoke(&[]);
        for flush_every in [0, 3] {
            let stages = run(&config, 30, flush_every).unwrap();
            assert_eq!(stages.steps, 30);
            assert_eq!(stages.credit_wait, 0.0, "the bench hands back every credit");
            let parts: f64 = stages.rows().iter().map(|(_, ms)| ms).sum::<f64>() * stages.steps as f64 / 1e3;
            assert!((parts - stages.total).abs() <= 1e-3 * stages.total.max(1e-3), "stages {parts} s, step {} s", stages.total);
            assert!(stages.rows().iter().all(|(_, ms)| *ms > 0.0), "every stage ran: {:?}", stages.rows());
        }
    }

    #[test]
    fn the_flush_covers_more_than_the_last_level_cache() {
        let llc = last_level_cache_bytes();
        assert!(llc >= 1 << 20, "a last-level cache of {llc} bytes");
        assert!(CacheFlush::new(3).buffer.len() > llc);
        assert!(CacheFlush::new(0).buffer.is_empty(), "a warm bench allocates nothing");
    }
}
