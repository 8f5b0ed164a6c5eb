//! Where a learner update's CPU goes: a stage timer that the loop in `learner.rs` laps between its
//! stages, logged every [`LOG_EVERY`] updates, so a user sees what the learner does around
//! `train_step` in the running system (where an update costs more than in the bench: notes/performance.md).

use protocol::sched::thread_cpu_seconds;

/// About a minute of a 16-actor cpu-profile run between log lines.
pub const LOG_EVERY: u64 = 250;

/// The learner's stages, in loop order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Taking slices from the history service, checking them, the batcher's bookkeeping.
    Receive,
    /// Slices into one batch of tensors.
    Batch,
    /// Losses, backward, clipping, Adam.
    Train,
    /// The finiteness check, serialising the weights, publishing them.
    Broadcast,
    /// Publishing credits (progress) and notifying the actors.
    Credits,
    /// The metrics row (CSV, TensorBoard), status.json.
    Bookkeeping,
    /// Which actors are alive, cleaning up after dead ones (every `transport.dead_node_check_ms`).
    Liveness,
    Validation,
    Checkpoint,
    /// The WaitSet's own work while the learner waits for data (the wait itself costs no CPU).
    Wait,
}

const STAGES: [Stage; 10] = [
    Stage::Receive,
    Stage::Batch,
    Stage::Train,
    Stage::Broadcast,
    Stage::Credits,
    Stage::Bookkeeping,
    Stage::Liveness,
    Stage::Validation,
    Stage::Checkpoint,
    Stage::Wait,
];

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Receive => "receive",
            Stage::Batch => "batch",
            Stage::Train => "train",
            Stage::Broadcast => "broadcast",
            Stage::Credits => "credits",
            Stage::Bookkeeping => "bookkeeping",
            Stage::Liveness => "liveness",
            Stage::Validation => "validation",
            Stage::Checkpoint => "checkpoint",
            Stage::Wait => "wait",
        }
    }
}

/// Thread CPU seconds by stage since the last [`Timer::take`], and the updates in them.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stages {
    seconds: [f64; STAGES.len()],
    pub updates: u64,
}

impl Stages {
    /// (name, CPU milliseconds per update) of every stage, in loop order.
    pub fn per_update_ms(&self) -> Vec<(&'static str, f64)> {
        let n = self.updates.max(1) as f64;
        STAGES.iter().map(|&s| (s.name(), 1e3 * self.seconds[s as usize] / n)).collect()
    }
    pub fn total_ms(&self) -> f64 {
        1e3 * self.seconds.iter().sum::<f64>() / self.updates.max(1) as f64
    }
}

/// The clock at the last lap, and the stages so far.
#[derive(Debug)]
pub struct Timer {
    last: f64,
    stages: Stages,
}

impl Default for Timer {
    fn default() -> Self {
        Timer { last: thread_cpu_seconds(), stages: Stages::default() }
    }
}

impl Timer {
    /// The CPU time since the last lap goes to `stage`.
    pub fn lap(&mut self, stage: Stage) {
        let now = thread_cpu_seconds();
        self.stages.seconds[stage as usize] += now - self.last;
        self.last = now;
    }
    pub fn updated(&mut self) {
        self.stages.updates += 1;
    }
    /// The stages since the last take, and start counting afresh.
    pub fn take(&mut self) -> Stages {
        std::mem::take(&mut self.stages)
    }
    /// Log the stages since the last line (every [`LOG_EVERY`] updates), then start afresh.
    pub fn log_if_due(&mut self, policy_version: u64) {
        if self.stages.updates == 0 || !policy_version.is_multiple_of(LOG_EVERY) {
            return;
        }
        let s = self.take();
        let rounded = |x: f64| (x * 1000.0).round() / 1000.0;
        let by_stage: Vec<String> = s.per_update_ms().iter().map(|(name, ms)| format!("{name}={}", rounded(*ms))).collect();
        tracing::info!(
            policy_version,
            updates = s.updates,
            cpu_ms_per_update = rounded(s.total_ms()),
            "learner update, CPU ms per update by stage: {}",
            by_stage.join(" ")
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stages_add_up_to_the_cpu_spent_and_are_counted_per_update() {
        let mut timer = Timer::default();
        let started = thread_cpu_seconds();
        let spin = |ms: f64| {
            let t = thread_cpu_seconds();
            while thread_cpu_seconds() - t < ms / 1e3 {}
        };
        for _ in 0..2 {
            spin(4.0);
            timer.lap(Stage::Train);
            spin(1.0);
            timer.lap(Stage::Broadcast);
            timer.updated();
        }
        let spent_ms = 1e3 * (thread_cpu_seconds() - started);
        let s = timer.take();
        assert_eq!(s.updates, 2);
        let ms: std::collections::HashMap<_, _> = s.per_update_ms().into_iter().collect();
        assert!(ms["train"] >= 4.0 && ms["broadcast"] >= 1.0, "{ms:?}");
        assert!(ms["train"] > ms["broadcast"], "{ms:?}");
        assert!((2.0 * s.total_ms() - spent_ms).abs() < 0.5, "stages {} ms per update, spent {spent_ms} ms", s.total_ms());
        assert_eq!(timer.take().updates, 0, "take starts afresh");
    }
}
