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
use model::{Encoding, Models, Policy};
use protocol::Config;
use protocol::transport::{ActorPorts, Transport};
use protocol::wire::{FORMAT_VERSION, PlayStats, SliceHeader, SliceLayout, WeightsHeader};
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::Tensor;

use crate::history::History;
use crate::playroom::Playroom;
use crate::stages::{Clock, Stages, Timer, lap};
use crate::window::{Acted, Window};

/// A running actor logs where its CPU went every this many env steps (about a minute with 16
/// actors on two cores), so a user can see the step's parts in the system, not only in a bench.
const STAGE_LOG_EVERY: u64 = 1000;

/// Mixed into the scene seed for the slice-cutting RNG, so it draws a stream of its own.
const SLICE_RNG: u64 = 0x5eed_511c;

mod credits;
mod decisions;
pub(crate) mod episodes;
mod preview;
mod seeds;
mod weights;
use credits::Credits;
use decisions::Decisions;
use episodes::Episodes;
use preview::Previews;
use weights::{Offer, WeightsState};

/// Counters an actor reports with every slice (cumulative since it started).
#[derive(Debug, Default, Clone, Copy)]
pub struct ActorStats {
    pub play: PlayStats,
    pub contributions: u64,
}

pub struct ActorLoop {
    id: u32,
    config: Config,
    incarnation: u64,
    transport: Transport,
    ports: ActorPorts,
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
    window: Window<Encoding>,
    /// The stage timer: thread CPU seconds in `run`, wall seconds under `actor bench`.
    timer: Option<Timer>,
    /// Seconds of the last contribution spent waiting for a credit (for the timer).
    credit_waited: f64,
    /// Wall seconds spent waiting for credits since the last stage log.
    credit_waited_logged: f64,
    /// The policy's decisions since the last stage log, by kind of state.
    decisions: Decisions,
    /// Play episodes since the last stage log: how long, and what ended them.
    episodes: Episodes,
    previews: Previews,
}

impl ActorLoop {
    pub fn new(config: Config, id: u32) -> Result<ActorLoop> {
        // Until the first weights say where the run stands (`begin` reseeds from there).
        let seed = seeds::scene_seed(config.training.seed, id, 0);
        model::init_torch(config.policy.threads);
        tch::manual_seed(seed as i64);
        let device = model::device(&config.policy.device);
        // Never 0 (the learner's empty slot); in the node name, so the learner can tell whether
        // this incarnation's process is alive before it lets another take over the id.
        let incarnation = rand::rng().next_u64() | 1;
        let node = protocol::transport::actor_node_name(id, incarnation);
        let transport = Transport::open(&config, &node).context("opening iceoryx2 services")?;
        let fixed_shape = config.playroom.fixed_shape_per_actor.then_some(id as usize % 16);
        let playroom = Playroom::new(&config.playroom, seed, fixed_shape).context("building the playroom")?;
        let previews = Previews::new(&transport, &config, id, incarnation);
        Ok(ActorLoop {
            id,
            incarnation,
            previews,
            ports: ActorPorts::open(&transport)?,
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
            episodes: Episodes::default(),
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
            if self.step.is_multiple_of(STAGE_LOG_EVERY) {
                self.log_stages(log_started.elapsed().as_secs_f64());
                let version = self.weights_state.policy_version.unwrap_or(0);
                self.decisions.log(self.id, version);
                self.episodes.log(self.id, version);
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
            id = self.id,
            steps = s.steps,
            cpu_ms_per_step = ms(s.total),
            physics = ms(s.physics),
            render = ms(s.render),
            encode = ms(s.encode),
            policy = ms(s.policy),
            world_model_loss = ms(s.world_model_loss),
            weights = ms(s.weights),
            history_publish = ms(s.history_publish),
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
        let (prev, current) = self.window.newest().expect("o_t encoded");
        let (action, scored) = self.policy.decide_scored(&self.models, prev, current);
        let before = *self.playroom.ground_truth();
        if let Some(s) = &scored {
            self.decisions.record_scored(&self.config.playroom, &before, s, &action);
        }
        let decision = scored.map(|s| s.decision);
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
        if physics.scene_over {
            self.window.clear();
        } else {
            self.window.acted(Acted { raw: action, masked: physics.masked_action });
        }
        lap(&mut self.timer, |s| &mut s.history_publish);

        // Encode o_{t+1} once; its world-model loss needs two earlier frames of the scene.
        let truth = self.observe();
        lap(&mut self.timer, |s| &mut s.encode);
        let loss = self.window.full().map(|(codes, acted)| self.models.step_loss(codes, [&acted[0].masked, &acted[1].masked]));
        lap(&mut self.timer, |s| &mut s.world_model_loss);
        self.history.push_frame(self.step, self.playroom.scene_id(), self.playroom.frame(), truth, loss);
        self.count(&truth);
        self.episodes.step(&self.config.playroom, &before, &truth, physics.scene_over);

        let go_on = !self.step.is_multiple_of(self.config.training.gather_per_batch as u64) || self.contribute()?;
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
        let Some(crate::history::Newest { scene_id, truth, previous, frame }) = self.history.newest() else { return };
        let version = self.weights_state.policy_version.unwrap_or(0);
        self.previews.publish(self.step, scene_id, version, sigma, protocol::transport::PreviewView { truth, action, previous, frame });
    }

    /// Encode the current frame into the window; return its ground truth.
    fn observe(&mut self) -> protocol::GroundTruth {
        let p = &self.config.playroom;
        let frame = Tensor::from_slice(self.playroom.frame())
            .view([1, p.image_height as i64, p.image_width as i64, 3])
            .to_device(self.models.device());
        self.window.observed(self.models.encode(&frame));
        *self.playroom.ground_truth()
    }

    fn count(&mut self, truth: &protocol::GroundTruth) {
        self.stats.play.count(truth);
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
                        id = self.id,
                        waited_s = started.elapsed().as_secs(),
                        refused = self.weights_state.refused,
                        "waiting for the learner's weights"
                    );
                    last_log = Instant::now();
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        Ok(true)
    }

    /// Load broadcast weights that move the actor forward (`WeightsState::offer`). Never
    /// blocks, and nothing a publisher sends ends the actor: a blob that does not load is refused
    /// (counted, logged) and the actor acts on with the weights it has, which `load_weights` leaves
    /// untouched. Only a failing subscriber port is an error.
    fn take_newest_weights(&mut self) -> Result<()> {
        // The newest notices first: a blob is judged against what its learner announced, and an
        // actor that stalled between contributions must not hold a stale announcement.
        self.read_credits()?;
        // One sample at a time, each released before the next is received: the port lends one
        // sample per publisher, and with several publishers (a restarted learner overlapping its
        // predecessor, a tool) the last to arrive is not necessarily the newest.
        while let Some(sample) = self.ports.weights.receive().context("receiving weights")? {
            let header = *sample.user_header();
            if header.format_version != FORMAT_VERSION {
                let reason = format!("format version {}, expected {FORMAT_VERSION}", header.format_version);
                self.refuse_weights(&header, &reason);
                continue;
            }
            match self.weights_state.offer(&header) {
                Offer::Take => {}
                Offer::Ignore => {
                    tracing::debug!(
                        id = self.id,
                        policy_version = header.policy_version,
                        learner_incarnation = header.learner_incarnation,
                        in_use = self.weights_state.policy_version,
                        "ignoring weights no newer than those in use"
                    );
                    continue;
                }
                Offer::Refuse(reason) => {
                    self.refuse_weights(&header, &reason);
                    continue;
                }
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
                    id = self.id,
                    policy_version = header.policy_version,
                    previous = state.policy_version,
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
                id = self.id,
                refused,
                policy_version = header.policy_version,
                learner_incarnation = header.learner_incarnation,
                in_use = self.weights_state.policy_version,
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
        while let Some(sample) = self.ports.progress.receive().context("receiving progress")? {
            let (notice, payload) = (*sample.user_header(), sample.payload().to_vec());
            drop(sample);
            self.weights_state.announce(notice.learner_incarnation, notice.policy_version);
            self.credits.notice(notice.learner_incarnation, &payload, self.id, self.incarnation, self.stats.contributions);
        }
        Ok(())
    }

    fn in_flight(&self) -> u64 {
        self.credits.in_flight(self.stats.contributions)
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
            let quiet_since = self.credits.changed().map_or(waiting_since, |c| c.max(waiting_since));
            if quiet_since.elapsed() >= timeout {
                tracing::warn!(
                    id = self.id,
                    in_flight = self.in_flight(),
                    timeout_ms = timeout.as_millis() as u64,
                    "no credit came back; taking the contributions in flight as lost"
                );
                self.credits.write_off(self.stats.contributions);
                break;
            }
            self.ports.wait_for_progress(Duration::from_millis(100));
            self.take_newest_weights()?;
            self.read_credits()?;
        }
        if must_wait {
            self.credit_waited += waiting_since.elapsed().as_secs_f64();
        }
        let header = self.stats.play.into_header(SliceHeader {
            format_version: FORMAT_VERSION,
            actor_id: self.id,
            incarnation: self.incarnation,
            policy_version: self.weights_state.policy_version.unwrap_or(0),
            contribution: self.stats.contributions,
            ..self.layout.header()
        });
        let slices = self.history.cut_slices(self.config.slices_per_actor(), &self.layout, header, &mut self.rng);
        if slices.is_empty() {
            return Ok(true);
        }
        for slice in &slices {
            Transport::publish_slice(&self.ports.history, &self.layout, slice)?;
        }
        self.stats.contributions += 1;
        self.ports.notify_history();
        Ok(true)
    }
}
