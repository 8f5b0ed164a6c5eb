//! The actor's loop (the supplement's data-gathering box):
//!
//! ```text
//! wait for the learner's weights
//! loop:
//!     take the newest weights, if any                       (never stalls)
//!     a_t ~ π(· | o_{t−1}, o_t)                              (random until two frames of a scene)
//!     o_{t+1} = playroom.step(a_t); encode o_{t+1} once
//!     l_{t+1} = world-model loss of a_t from o_{t−1}, o_t, o_{t+1}
//!     history ← (o_{t+1}, a_t, masked a_t, l_{t+1}, ground truth)
//!     every gather_per_batch steps: wait for a credit, cut batch_size / N slices, publish
//! ```

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shared::model::{Models, Policy};
use shared::transport::{HistoryPublisher, ProgressSubscriber, Transport, WeightsSubscriber};
use shared::wire::{SliceHeader, SliceLayout, WeightsHeader, FORMAT_VERSION};
use shared::Config;
use tch::Tensor;

use crate::history::History;
use crate::playroom::Playroom;
use crate::stages::{lap, Clock, Stages, Timer};

/// A running actor logs where its CPU went every this many env steps (about a minute with 16
/// actors on two cores), so a user can see the step's parts in the system, not only in a bench.
const STAGE_LOG_EVERY: u64 = 1000;

/// Mixed into the scene seed for the slice-cutting RNG, so it draws a stream of its own.
const SLICE_RNG: u64 = 0x5eed_511c;

mod decisions;
mod preview;
mod seeds;
mod window;
use decisions::{Decisions, StateKind};
use preview::Previews;
use window::Window;

/// Counters an actor reports with every slice (cumulative since it started).
#[derive(Debug, Default, Clone, Copy)]
pub struct ActorStats {
    pub env_steps: u64,
    pub play_steps: u64,
    pub play2_steps: u64,
    pub distance_sum: f64,
    pub contributions: u64,
}

/// Where the actor stands with the learner's credits (backpressure).
#[derive(Debug, Default)]
struct Credits {
    learner: u64,
    /// Contributions numbered below this are given up: published before the current learner
    /// appeared (lost with its predecessor), or written off after a long silence.
    offset: u64,
    /// The learner's count of this incarnation's contributions done (consumed, or skipped because a
    /// later one was consumed), by our own numbering.
    consumed: u64,
    /// When `learner` or `consumed` last changed.
    changed: Option<Instant>,
}

/// Weights the actor is acting with, and the broadcasts it refused.
#[derive(Debug, Default)]
struct WeightsState {
    policy_version: Option<u64>,
    /// The incarnation of the learner that broadcast the weights in use (once `policy_version` is set).
    learner_incarnation: u64,
    /// Broadcast blobs refused: of another format version, unreadable, or weights that do not fit
    /// this model or hold NaN/inf. Each left the weights in use as they were.
    refused: u64,
}

impl WeightsState {
    /// Whether weights broadcast with `header` should replace those in use: the first weights, any
    /// from another learner incarnation (a learner resumed from a checkpoint restarts at its older
    /// version, and its predecessor's versions mean nothing to it), or a higher version from the
    /// same incarnation. Anything else is a replay or a straggler and must not move the actor back.
    /// Only weights actually taken are recorded here, so a refused blob's version, however high,
    /// never blocks the good ones after it.
    fn should_take(&self, header: &WeightsHeader) -> bool {
        match self.policy_version {
            None => true,
            Some(in_use) => header.learner_incarnation != self.learner_incarnation || header.policy_version > in_use,
        }
    }

    /// Record that the weights broadcast with `header` are now in use.
    fn taken(&mut self, header: &WeightsHeader) {
        self.policy_version = Some(header.policy_version);
        self.learner_incarnation = header.learner_incarnation;
    }
}

pub struct ActorLoop {
    id: u32,
    config: Config,
    incarnation: u64,
    transport: Transport,
    publisher: HistoryPublisher,
    notifier: iceoryx2::port::notifier::Notifier<shared::transport::Svc>,
    weights: WeightsSubscriber,
    progress: ProgressSubscriber,
    progress_listener: iceoryx2::port::listener::Listener<shared::transport::Svc>,
    models: Models,
    policy: Policy,
    playroom: Playroom,
    history: History,
    layout: SliceLayout,
    rng: ChaCha8Rng,
    weights_state: WeightsState,
    credits: Credits,
    pub stats: ActorStats,
    /// Env steps taken by this incarnation.
    step: u64,
    window: Window,
    /// The stage timer: thread CPU seconds in `run`, wall seconds under `actor bench`.
    timer: Option<Timer>,
    /// Seconds of the last contribution spent waiting for a credit (for the timer).
    credit_waited: f64,
    /// Wall seconds spent waiting for credits since the last stage log.
    credit_waited_logged: f64,
    /// The policy's decisions since the last stage log, by kind of state.
    decisions: Decisions,
    previews: Previews,
}

impl ActorLoop {
    pub fn new(config: Config, id: u32) -> Result<ActorLoop> {
        // Until the first weights say where the run stands (`begin` reseeds from there).
        let seed = seeds::scene_seed(config.training.seed, id, 0);
        shared::model::init_torch(config.policy.threads);
        tch::manual_seed(seed as i64);
        let device = shared::model::device(&config.policy.device);
        // Never 0 (the learner's empty slot); in the node name, so the learner can tell whether
        // this incarnation's process is alive before it lets another take over the id.
        let incarnation = rand::rng().next_u64() | 1;
        let node = shared::transport::actor_node_name(id, incarnation);
        let transport = Transport::open(&config, &node).context("opening iceoryx2 services")?;
        let fixed_shape = config.playroom.fixed_shape_per_actor.then_some(id as usize % 16);
        let playroom = Playroom::new(&config.playroom, seed, fixed_shape).context("building the playroom")?;
        let previews = Previews::new(&transport, &config, id, incarnation);
        Ok(ActorLoop {
            id,
            incarnation,
            previews,
            publisher: transport.history_publisher()?,
            notifier: transport.history_notifier()?,
            weights: transport.weights_subscriber()?,
            progress: transport.progress_subscriber()?,
            progress_listener: transport.progress_listener()?,
            models: Models::new(&config, device),
            policy: Policy::new(&config),
            history: History::new(config.training.history_len, config.policy.horizon),
            layout: SliceLayout::new(&config),
            rng: ChaCha8Rng::seed_from_u64(seed ^ SLICE_RNG),
            playroom,
            transport,
            config,
            weights_state: WeightsState::default(),
            credits: Credits::default(),
            stats: ActorStats::default(),
            step: 0,
            window: Window::default(),
            timer: None,
            credit_waited: 0.0,
            credit_waited_logged: 0.0,
            decisions: Decisions::default(),
        })
    }

    /// The policy_version the actor acts with (None before the first weights).
    pub fn policy_version(&self) -> Option<u64> {
        self.weights_state.policy_version
    }

    /// Run until SIGTERM/SIGINT, or for `max_steps` env steps when given (tests, tools).
    pub fn run(&mut self, max_steps: Option<u64>) -> Result<()> {
        if !self.wait_for_weights()? {
            return Ok(());
        }
        self.begin();
        if self.timer.is_none() {
            self.timer = Some(Timer::new(Clock::ThreadCpu));
        }
        let mut log_started = Instant::now();
        while max_steps.is_none_or(|m| self.step < m) {
            if !self.step()? {
                break;
            }
            if self.step % STAGE_LOG_EVERY == 0 {
                self.log_stages(log_started.elapsed().as_secs_f64());
                self.decisions.log(self.id, self.weights_state.policy_version.unwrap_or(0));
                log_started = Instant::now();
            }
        }
        Ok(())
    }

    /// One line of CPU milliseconds per step by stage since the last line, and the share of wall
    /// time spent waiting for credits (the learner behind) — then start counting afresh.
    fn log_stages(&mut self, wall_s: f64) {
        let Some(timer) = &mut self.timer else { return };
        let s = timer.take();
        let ms = |x: f64| (1e3 * x / s.steps.max(1) as f64 * 1000.0).round() / 1000.0;
        let credit_wait_share = std::mem::take(&mut self.credit_waited_logged) / wall_s.max(1e-9);
        tracing::info!(
            id = self.id, steps = s.steps, cpu_ms_per_step = ms(s.total), physics = ms(s.physics), render = ms(s.render),
            encode = ms(s.encode), policy = ms(s.policy), world_model_loss = ms(s.world_model_loss),
            weights = ms(s.weights), history_publish = ms(s.history_publish),
            credit_wait_share = (credit_wait_share * 1000.0).round() / 1000.0,
            "actor step, CPU ms per step by stage"
        );
    }

    /// Start the scene stream where the run stands, observe the first frame (o_0). Once, after the
    /// first weights and before the first `step`.
    pub fn begin(&mut self) {
        let version = self.weights_state.policy_version.unwrap_or(0);
        let seed = seeds::scene_seed(self.config.training.seed, self.id, version);
        self.playroom.reseed(seed);
        tch::manual_seed(seed as i64);
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ SLICE_RNG);
        tracing::info!(id = self.id, policy_version = version, scene_seed = seed, "first scene");
        let first = self.observe();
        self.history.push_frame(self.step, self.playroom.scene_id(), self.playroom.frame(), first, None);
    }

    /// One env step of the loop in this file's header; false once termination is requested. With
    /// timing on (`start_timing`), the clock is read between the stages.
    pub fn step(&mut self) -> Result<bool> {
        if self.transport.termination_requested() {
            tracing::info!(id = self.id, step = self.step, "termination requested; actor stops");
            return Ok(false);
        }
        if let Some(t) = &mut self.timer {
            t.start();
        }
        self.take_newest_weights()?;
        lap(&mut self.timer, |s| &mut s.weights);

        // Act on o_t (random until the history holds two frames of this scene).
        let codes = &self.window.codes;
        let prev = (codes.len() >= 2).then(|| &codes[codes.len() - 2]);
        let (action, decision) = self.policy.decide(&self.models, prev, codes.back().expect("o_t encoded"));
        if let Some(d) = decision {
            self.decisions.record(StateKind::of(self.playroom.ground_truth()), &d);
        }
        lap(&mut self.timer, |s| &mut s.policy);
        let physics = self.playroom.step_physics(&action);
        lap(&mut self.timer, |s| &mut s.physics);
        if physics.scene_over {
            self.playroom.reset();
        } else {
            self.playroom.render();
        }
        lap(&mut self.timer, |s| &mut s.render);
        self.history.set_action(&action, &physics.masked_action);
        if self.previews.due(self.step) {
            self.preview(&action, decision.map(|d| d.sigma_chosen));
        }
        self.step += 1;
        self.window.acted(action, physics.masked_action, physics.scene_over);
        lap(&mut self.timer, |s| &mut s.history_publish);

        // Encode o_{t+1} once; its world-model loss needs two earlier frames of the scene.
        let truth = self.observe();
        lap(&mut self.timer, |s| &mut s.encode);
        let loss = self.window.loss(&self.models);
        lap(&mut self.timer, |s| &mut s.world_model_loss);
        self.history.push_frame(self.step, self.playroom.scene_id(), self.playroom.frame(), truth, loss);
        self.count(&truth);

        let go_on = self.step % self.config.training.gather_per_batch as u64 != 0 || self.contribute()?;
        lap(&mut self.timer, |s| &mut s.history_publish);
        let waited = std::mem::take(&mut self.credit_waited);
        self.credit_waited_logged += waited;
        if let Some(t) = &mut self.timer {
            t.credit_waited(waited);
            t.finish();
        }
        Ok(go_on)
    }

    /// Time the stages of every step from now on in wall-clock seconds (`actor bench`).
    pub fn start_timing(&mut self) {
        self.timer = Some(Timer::new(Clock::Wall));
    }

    /// The stages timed so far, if timing is on.
    pub fn stages(&self) -> Option<Stages> {
        self.timer.map(|t| t.stages)
    }

    /// This process's incarnation (the learner's credits name it).
    pub fn incarnation(&self) -> u64 {
        self.incarnation
    }

    /// Show the live page the state just acted in (o_{t−1}, o_t) and the action taken.
    fn preview(&mut self, action: &[f32], sigma: Option<f64>) {
        let Some((_, scene_id, truth, previous, frame)) = self.history.newest() else { return };
        let version = self.weights_state.policy_version.unwrap_or(0);
        self.previews.publish(self.step, scene_id, version, sigma, shared::transport::PreviewView { truth, action, previous, frame });
    }

    /// Encode the current frame into the window; return its ground truth.
    fn observe(&mut self) -> shared::GroundTruth {
        let p = &self.config.playroom;
        let frame = Tensor::from_slice(self.playroom.frame())
            .view([1, p.image_height as i64, p.image_width as i64, 3])
            .to_device(self.models.device());
        self.window.observed(self.models.encode(&frame));
        *self.playroom.ground_truth()
    }

    fn count(&mut self, truth: &shared::GroundTruth) {
        self.stats.env_steps += 1;
        self.stats.play_steps += u64::from(truth.n_actionable >= 1);
        self.stats.play2_steps += u64::from(truth.n_actionable >= 2);
        self.stats.distance_sum += f64::from(truth.mean_distance);
    }

    /// Block until the learner's weights arrive (an actor never acts with weights it was not sent).
    /// Returns false if termination was requested while waiting.
    fn wait_for_weights(&mut self) -> Result<bool> {
        let started = Instant::now();
        let mut last_log = Instant::now();
        while self.weights_state.policy_version.is_none() {
            if self.transport.termination_requested() {
                return Ok(false);
            }
            self.take_newest_weights()?;
            if self.weights_state.policy_version.is_none() {
                if last_log.elapsed() > Duration::from_secs(10) {
                    // A refused blob leaves the actor waiting; say so, or it looks like no learner.
                    tracing::info!(
                        id = self.id, waited_s = started.elapsed().as_secs(), refused = self.weights_state.refused,
                        "waiting for the learner's weights"
                    );
                    last_log = Instant::now();
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        Ok(true)
    }

    /// Load broadcast weights that move the actor forward (`WeightsState::should_take`). Never
    /// blocks, and nothing a publisher sends ends the actor: a blob that does not load is refused
    /// (counted, logged) and the actor acts on with the weights it has, which `load_weights` leaves
    /// untouched. Only a failing subscriber port is an error.
    fn take_newest_weights(&mut self) -> Result<()> {
        // One sample at a time, each released before the next is received: the port lends one
        // sample per publisher, and with several publishers (a restarted learner overlapping its
        // predecessor, a tool) the last to arrive is not necessarily the newest.
        while let Some(sample) = self.weights.receive().context("receiving weights")? {
            let header = *sample.user_header();
            if header.format_version != FORMAT_VERSION {
                let reason = format!("format version {}, expected {FORMAT_VERSION}", header.format_version);
                self.refuse_weights(&header, &reason);
                continue;
            }
            if !self.weights_state.should_take(&header) {
                tracing::debug!(
                    id = self.id, policy_version = header.policy_version, learner_incarnation = header.learner_incarnation,
                    in_use = self.weights_state.policy_version, "ignoring weights no newer than those in use"
                );
                continue;
            }
            if let Err(e) = self.models.load_weights(sample.payload()) {
                self.refuse_weights(&header, &e);
                continue;
            }
            let state = &mut self.weights_state;
            if state.policy_version.is_none() {
                tracing::info!(id = self.id, policy_version = header.policy_version, "got the learner's weights; acting");
            } else if header.learner_incarnation != state.learner_incarnation {
                tracing::info!(
                    id = self.id, policy_version = header.policy_version, previous = state.policy_version,
                    "took the weights of a new learner incarnation"
                );
            }
            state.taken(&header);
        }
        Ok(())
    }

    /// Count a refused blob and log it, rate-limited (the first, then every power of two) so a
    /// publisher sending garbage on every update cannot flood the log.
    fn refuse_weights(&mut self, header: &WeightsHeader, reason: &dyn std::fmt::Display) {
        self.weights_state.refused += 1;
        let refused = self.weights_state.refused;
        if refused.is_power_of_two() {
            tracing::warn!(
                id = self.id, refused, policy_version = header.policy_version,
                learner_incarnation = header.learner_incarnation, in_use = self.weights_state.policy_version,
                "refused broadcast weights, acting on with those in use: {reason}"
            );
        }
    }

    /// Broadcast weight blobs refused since the actor started.
    pub fn weights_refused(&self) -> u64 {
        self.weights_state.refused
    }

    fn read_credits(&mut self) -> Result<()> {
        // Each notice copied out and released before the next is received: the port lends one
        // sample at a time, and holding the last while receiving another ended an actor with
        // ExceedsMaxBorrows (campaign run ID-SP-s1, 2026-12-18) when two notices were waiting.
        // Every notice counts, not only the last received: with two publishers the last to
        // arrive is not the newest, and within one learner the count only grows.
        while let Some(sample) = self.progress.receive().context("receiving progress")? {
            let (learner, payload) = (sample.user_header().learner_incarnation, sample.payload().to_vec());
            drop(sample);
            if learner != self.credits.learner {
                // A new learner: whatever the old one had not consumed died with it.
                self.credits = Credits { learner, offset: self.stats.contributions, consumed: 0, changed: Some(Instant::now()) };
            }
            let i = 2 * self.id as usize;
            // More done than we ever sent would free every credit at once: not from our learner.
            let plausible = |done: u64| done <= self.stats.contributions;
            if payload.len() > i + 1 && payload[i] == self.incarnation && payload[i + 1] > self.credits.consumed && plausible(payload[i + 1]) {
                self.credits.consumed = payload[i + 1];
                self.credits.changed = Some(Instant::now());
            }
        }
        Ok(())
    }

    fn in_flight(&self) -> u64 {
        self.stats.contributions.saturating_sub(self.credits.offset.max(self.credits.consumed))
    }

    /// Publish one contribution once a credit is free. Waiting is bounded by events and termination,
    /// never by the learner's liveness: an actor without a learner waits, and carries on when one
    /// (re)appears. Returns false if termination was requested.
    fn contribute(&mut self) -> Result<bool> {
        self.read_credits()?;
        let waiting_since = Instant::now();
        let timeout = Duration::from_millis(self.config.transport.credit_timeout_ms);
        let must_wait = self.in_flight() >= self.config.transport.max_in_flight as u64;
        while self.in_flight() >= self.config.transport.max_in_flight as u64 {
            if self.transport.termination_requested() {
                return Ok(false);
            }
            // Across hosts a bridge restart or a network outage can lose every contribution in
            // flight, and then no credit would ever come back: after a long silence they are
            // written off. If they were only delayed (a learner busy validating), nothing is lost:
            // the learner's count is by our numbering and catches up with the next one consumed.
            let quiet_since = self.credits.changed.map_or(waiting_since, |c| c.max(waiting_since));
            if quiet_since.elapsed() >= timeout {
                tracing::warn!(
                    id = self.id, in_flight = self.in_flight(), timeout_ms = timeout.as_millis() as u64,
                    "no credit came back; taking the contributions in flight as lost"
                );
                self.credits.offset = self.stats.contributions;
                break;
            }
            let _ = self.progress_listener.timed_wait(|_| {}, Duration::from_millis(100));
            self.take_newest_weights()?;
            self.read_credits()?;
        }
        if must_wait {
            self.credit_waited += waiting_since.elapsed().as_secs_f64();
        }
        let header = SliceHeader {
            format_version: FORMAT_VERSION,
            actor_id: self.id,
            incarnation: self.incarnation,
            policy_version: self.weights_state.policy_version.unwrap_or(0),
            contribution: self.stats.contributions,
            env_steps: self.stats.env_steps,
            play_steps: self.stats.play_steps,
            play2_steps: self.stats.play2_steps,
            distance_sum: self.stats.distance_sum,
            ..self.layout.header()
        };
        let slices = self.history.cut_slices(self.config.slices_per_actor(), &self.layout, header, &mut self.rng);
        if slices.is_empty() {
            return Ok(true);
        }
        for slice in &slices {
            Transport::publish_slice(&self.publisher, &self.layout, slice)?;
        }
        self.stats.contributions += 1;
        let _ = self.notifier.notify();
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(learner_incarnation: u64, policy_version: u64) -> WeightsHeader {
        WeightsHeader { format_version: FORMAT_VERSION, _pad: 0, policy_version, learner_incarnation }
    }

    /// Take `h` if the rule says so, as `take_newest_weights` does for blobs that load.
    fn offer(state: &mut WeightsState, h: WeightsHeader) -> bool {
        let take = state.should_take(&h);
        if take {
            state.taken(&h);
        }
        take
    }

    #[test]
    fn weights_versions_only_move_forward_within_one_learner_incarnation() {
        let (a, b) = (0xa11ce, 0xb0b);
        let mut state = WeightsState::default();
        assert!(offer(&mut state, header(a, 5)), "the first weights are taken, whatever their version");
        assert!(!offer(&mut state, header(a, 5)), "the same version again (a history replay)");
        assert!(!offer(&mut state, header(a, 3)), "an older version of the same learner");
        assert!(offer(&mut state, header(a, 6)), "a newer version of the same learner");
        assert_eq!(state.policy_version, Some(6));

        // A learner resumed from a checkpoint comes back at an older version, as a new incarnation.
        assert!(offer(&mut state, header(b, 2)), "a new learner incarnation, at an older version");
        assert_eq!((state.policy_version, state.learner_incarnation), (Some(2), b));
        assert!(!offer(&mut state, header(b, 1)), "an older version of the new learner");

        // A refused blob (it did not load) is never recorded: its high version blocks nothing.
        assert!(state.should_take(&header(b, 1_000_000)));
        assert!(offer(&mut state, header(b, 3)), "the next good version after a refused one");
        assert_eq!(state.policy_version, Some(3));
    }
}
