//! Where an actor step's time goes: a stage timer that `ActorLoop::step` reads the clock into
//! between its stages, so what is measured is the loop that runs. `actor bench` times wall-clock
//! seconds on an otherwise idle machine; a running actor times its own thread's CPU seconds and
//! logs them now and then, because among 16 actors and a learner on two cores the wall clock
//! mostly measures who else the scheduler ran (and CPU seconds are what updates/s is bounded by).

use std::time::Instant;

/// Which clock the timer reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// Wall-clock seconds; credit waits are moved to their own stage.
    Wall,
    /// CPU seconds of the calling thread (`CLOCK_THREAD_CPUTIME_ID`); a credit wait blocks and
    /// costs next to none, so `credit_wait` stays zero and is reported from the wall clock apart.
    ThreadCpu,
}

impl Clock {
    fn now(self, base: Instant) -> f64 {
        match self {
            Clock::Wall => base.elapsed().as_secs_f64(),
            Clock::ThreadCpu => protocol::sched::thread_cpu_seconds(),
        }
    }
}

/// Seconds spent per stage over the timed steps, and the steps taken.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stages {
    pub physics: f64,
    pub render: f64,
    pub encode: f64,
    pub policy: f64,
    pub world_model_loss: f64,
    /// Receiving, checking and loading broadcast weights.
    pub weights: f64,
    /// History, cutting and publishing slices, reading credits.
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
            ("take weights", per(self.weights)),
            ("history + publish", per(self.history_publish)),
        ]
    }
}

/// A running stage timer: the stages so far and the clock at the step's start and last lap.
#[derive(Debug, Clone, Copy)]
pub struct Timer {
    pub stages: Stages,
    clock: Clock,
    base: Instant,
    started: f64,
    last: f64,
}

impl Timer {
    pub fn new(clock: Clock) -> Timer {
        Timer { stages: Stages::default(), clock, base: Instant::now(), started: 0.0, last: 0.0 }
    }
    /// Begin a step.
    pub fn start(&mut self) {
        self.started = self.clock.now(self.base);
        self.last = self.started;
    }
    /// The time since the last lap goes to `stage`.
    pub fn lap(&mut self, stage: fn(&mut Stages) -> &mut f64) {
        let now = self.clock.now(self.base);
        *stage(&mut self.stages) += now - self.last;
        self.last = now;
    }
    /// `seconds` of wall clock the step spent waiting for a credit, inside its publish stage.
    pub fn credit_waited(&mut self, seconds: f64) {
        if self.clock == Clock::Wall {
            self.stages.history_publish -= seconds;
            self.stages.credit_wait += seconds;
        }
    }
    /// End a step: its whole time goes to `total`.
    pub fn finish(&mut self) {
        self.stages.total += self.clock.now(self.base) - self.started;
        self.stages.steps += 1;
    }
    /// The stages since the last `take`, and start counting afresh.
    pub fn take(&mut self) -> Stages {
        std::mem::take(&mut self.stages)
    }
}

/// Lap `stage` on the timer, if timing is on.
pub fn lap(timer: &mut Option<Timer>, stage: fn(&mut Stages) -> &mut f64) {
    if let Some(t) = timer {
        t.lap(stage);
    }
}
