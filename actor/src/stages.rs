//! Where an actor step's time goes: a stage timer that `ActorLoop::step` reads the clock into
//! between its stages when timing is on (`actor bench`), so what is measured is the loop that runs.

use std::time::Instant;

/// Seconds spent per stage over the timed steps, and the steps taken.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stages {
    pub physics: f64,
    pub render: f64,
    pub encode: f64,
    pub policy: f64,
    pub world_model_loss: f64,
    /// History, cutting and publishing slices, reading credits and taking weights.
    pub history_publish: f64,
    /// Waiting for a credit (backpressure): zero unless the learner is behind.
    pub credit_wait: f64,
    pub total: f64,
    pub steps: usize,
}

impl Stages {
    /// Neural-network work: encode, policy, world-model loss.
    pub fn network(&self) -> f64 {
        self.encode + self.policy + self.world_model_loss
    }
    /// What is neither the environment nor a network nor waiting: history, publish, bookkeeping.
    pub fn overhead(&self) -> f64 {
        self.total - self.physics - self.render - self.network() - self.credit_wait
    }
    /// Steps per second of work (credit waits excluded).
    pub fn steps_per_s(&self) -> f64 {
        self.steps as f64 / (self.total - self.credit_wait)
    }
    /// (name, milliseconds per step) of every working stage; the laps cover the whole step, so
    /// the stages add up to it.
    pub fn rows(&self) -> Vec<(&'static str, f64)> {
        let per = |s: f64| 1e3 * s / self.steps as f64;
        vec![
            ("physics", per(self.physics)),
            ("render + readback", per(self.render)),
            ("encode (both encoders)", per(self.encode)),
            ("policy (K candidates)", per(self.policy)),
            ("world-model loss", per(self.world_model_loss)),
            ("history + publish", per(self.history_publish)),
        ]
    }
}

/// A running stage timer: the stages so far and the clock of the last lap.
#[derive(Debug, Clone, Copy)]
pub struct Timer {
    pub stages: Stages,
    started: Instant,
    last: Instant,
}

impl Timer {
    /// Begin a step.
    pub fn start(&mut self) {
        (self.started, self.last) = (Instant::now(), Instant::now());
    }
    /// The time since the last lap goes to `stage`.
    pub fn lap(&mut self, stage: fn(&mut Stages) -> &mut f64) {
        let now = Instant::now();
        *stage(&mut self.stages) += (now - self.last).as_secs_f64();
        self.last = now;
    }
    /// End a step: its whole time goes to `total`.
    pub fn finish(&mut self) {
        self.stages.total += self.started.elapsed().as_secs_f64();
        self.stages.steps += 1;
    }
}

impl Default for Timer {
    fn default() -> Self {
        Timer { stages: Stages::default(), started: Instant::now(), last: Instant::now() }
    }
}

/// Lap `stage` on the timer, if timing is on.
pub fn lap(timer: &mut Option<Timer>, stage: fn(&mut Stages) -> &mut f64) {
    if let Some(t) = timer {
        t.lap(stage);
    }
}
