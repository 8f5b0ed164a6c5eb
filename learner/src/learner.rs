//! The learner's loop (the supplement's update box):
//!
//! ```text
//! broadcast the current weights
//! loop (woken by actors' events, never busy-polling):
//!     receive slices; refuse and count malformed or implausible ones, by reason
//!     while a batch of batch_size can be taken evenly from the live actors:
//!         L_ID (+ L_LF) and L_Λ; skip the update if a loss or gradient is not finite
//!         clip, Adam; policy_version += 1
//!         broadcast weights (only finite ones), publish credits, log metrics
//!         checkpoint every M updates or S seconds
//!     every dead_node_check_ms: clean up dead actor nodes, note which actors are alive
//! ```

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use model::{SkippedUpdate, TrainLosses, Trainer};
use protocol::Config;
use protocol::transport::{LearnerPorts, Svc, Transport};
use protocol::wire::{PlayStats, SliceError, SliceLayout};
use rand::RngCore;

use crate::batcher::{Accepted, Batcher, Refused, to_batch};
use crate::checkpoint::{self, Counters};
use crate::evaluation::calibrate::LossLog;
use crate::evaluation::validation::{self, Validator};
use crate::metrics::Metrics;
use crate::run_dir::{self, MetricsRow as Row};
use crate::stages::{Stage, Timer};

/// Models, optimiser and counters: what a checkpoint holds.
pub struct LearnerState {
    pub trainer: Trainer,
    pub counters: Counters,
}

/// How a learner run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    MaxUpdates,
    Signal,
}

pub struct Learner {
    config: Config,
    run_dir: PathBuf,
    transport: Transport,
    ports: LearnerPorts,
    pub state: LearnerState,
    batcher: Batcher,
    metrics: Metrics,
    layout: SliceLayout,
    incarnation: u64,
    started: Instant,
    /// Seconds trained before this process started (from the checkpoint), so wall_s continues.
    wall_before: f64,
    last_row: (Instant, u64, PlayStats),
    /// The last row written, to supersede it when counts move after the last update.
    last_logged: Option<Row>,
    last_checkpoint: Instant,
    idle: Duration,
    last_status: Instant,
    actors_alive: usize,
    /// Refusals before this process (the batcher counts this process's only): by reason, and the
    /// total of checkpoints written before refusals were counted by reason.
    refused_before: Refused,
    refused_unattributed: u64,
    /// Drops before this process.
    dropped_before: u64,
    /// `evaluation.record_losses`: per-slice losses for `learner calibrate`.
    loss_log: Option<LossLog>,
    /// The ID validation sets, when `evaluation.dataset_dir` holds them.
    validator: Option<Validator>,
    /// CPU per update by stage, logged now and then.
    timer: Timer,
}

/// With `--resume`: the newest checkpoint in `dir` that loads into `trainer` (weights, Adam state,
/// all finite), falling back to older ones. None if `dir` holds no checkpoint; an error if it holds
/// some and none loads — a resume never silently starts over a run that has checkpoints.
fn resume_from(dir: &std::path::Path, trainer: &mut Trainer, variant: &str, room_diagonal: f64) -> Result<Option<Counters>> {
    let files = checkpoint::list(dir);
    let mut failures = Vec::new();
    for path in &files {
        let loaded = checkpoint::load(path).map_err(anyhow::Error::from).and_then(|(c, state)| {
            anyhow::ensure!(c.variant == variant, "it is of variant {}, but the config trains {variant}", c.variant);
            if let Some(why) = c.play.impossible(room_diagonal) {
                anyhow::bail!("its totals are impossible ({why}: {:?})", c.play);
            }
            trainer.load_state(&state)?;
            Ok(c)
        });
        match loaded {
            Ok(c) => {
                tracing::info!(checkpoint = %path.display(), policy_version = c.policy_version, "resumed");
                return Ok(Some(c));
            }
            Err(e) => {
                tracing::warn!(checkpoint = %path.display(), "checkpoint does not load, trying the one before: {e:#}");
                failures.push(format!("{}: {e:#}", path.display()));
            }
        }
    }
    anyhow::ensure!(
        files.is_empty(),
        "--resume: none of the {} checkpoints in {} loads, so the run cannot continue; refusing to start          over it. Move the run aside or start over with --fresh. Why each failed:\n  {}",
        files.len(),
        dir.display(),
        failures.join("\n  ")
    );
    tracing::info!(dir = %dir.display(), "--resume: no checkpoint yet; starting at update 0");
    Ok(None)
}

impl Learner {
    /// Build the learner; with `resume`, continue from the newest checkpoint in the run directory
    /// that loads.
    pub fn new(config: Config, run_dir: PathBuf, resume: bool) -> Result<Learner> {
        model::init_torch(config.training.threads);
        if let Err(e) = protocol::sched::set_slice_ms(config.training.slice_ms) {
            tracing::warn!(slice_ms = config.training.slice_ms, "could not set the learner's time slice: {e}");
        }
        tch::manual_seed(config.training.seed as i64);
        let device = model::device(&config.training.device);
        let mut trainer = Trainer::new(&config, device);
        let mut counters = Counters { variant: config.model.variant.to_string(), profile: config.profile.clone(), ..Counters::default() };
        if resume
            && let Some(c) = resume_from(
                &run_dir::checkpoints(&run_dir),
                &mut trainer,
                &counters.variant,
                f64::from(protocol::wire::SliceLimits::new(&config).distance),
            )?
        {
            counters = c;
        }
        let transport = Transport::open(&config, "learner").context("opening iceoryx2 services")?;
        let weights_len = trainer.models.weights_to_bytes().len();
        let ports = LearnerPorts::open(&transport, weights_len)?;
        let layout = SliceLayout::new(&config);
        let batcher = Batcher::new(&config);
        // The updates past the checkpoint are trained again: their rows go.
        let (metrics, last_wall_s) = Metrics::open(&run_dir, counters.policy_version).context("opening metrics")?;
        validation::keep_rows_through(&run_dir, counters.policy_version)
            .with_context(|| format!("trimming {}", run_dir::VALIDATION_CSV))?;
        // Checkpoints from before wall_s was kept: the clock continues from the metrics instead.
        let wall_before = if counters.wall_s > 0.0 { counters.wall_s } else { last_wall_s.unwrap_or(0.0) };
        let validator = Validator::load_or_warn(std::path::Path::new(&config.evaluation.dataset_dir), &run_dir);
        let loss_log = config
            .evaluation
            .record_losses
            .then(|| LossLog::open(&run_dir))
            .transpose()
            .with_context(|| format!("opening {}", run_dir::LOSSES_CSV))?;
        let now = Instant::now();
        let totals = counters.play;
        let refused_before = Refused(std::array::from_fn(|i| counters.refused.get(SliceError::REASONS[i]).copied().unwrap_or(0)));
        let refused_unattributed = counters.slices_refused.saturating_sub(refused_before.total());
        let dropped_before = counters.slices_dropped;
        let mut learner = Learner {
            incarnation: rand::rng().next_u64() | 1,
            last_row: (now, counters.policy_version, totals),
            state: LearnerState { trainer, counters },
            config,
            run_dir,
            transport,
            ports,
            batcher,
            metrics,
            layout,
            started: now,
            wall_before,
            last_logged: None,
            last_checkpoint: now,
            idle: Duration::ZERO,
            last_status: now,
            actors_alive: 0,
            refused_before,
            refused_unattributed,
            dropped_before,
            loss_log,
            validator,
            timer: Timer::default(),
        };
        learner.batcher.resume(totals, wall_before);
        Ok(learner)
    }

    pub fn policy_version(&self) -> u64 {
        self.state.counters.policy_version
    }

    /// Train until `training.max_updates` or a termination signal; checkpoint on the way out.
    pub fn run(&mut self) -> Result<Stop> {
        self.broadcast()?;
        self.publish_progress()?;
        // The listener lives here, not in self: the WaitSet borrows it for the whole loop.
        let listener: Listener<Svc> = self.transport.history_listener()?;
        // Termination is protocol::termination's to judge (a signal's EINTR only wakes the loop).
        let waitset =
            WaitSetBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled).create::<Svc>().context("creating the WaitSet")?;
        let _data = waitset.attach_notification(&listener).context("attaching the history listener")?;
        // The interval only wakes an idle learner; the checks below run by the clock, so a learner
        // that always has data still notices dead actors and termination requests.
        let interval = Duration::from_millis(self.config.transport.dead_node_check_ms);
        let _tick = waitset.attach_interval(interval).context("attaching the dead-node interval")?;
        let mut last_check: Option<Instant> = None;
        let stop = loop {
            if last_check.is_none_or(|t| t.elapsed() >= interval) {
                self.check_dead_nodes();
                last_check = Some(Instant::now());
                self.timer.lap(Stage::Liveness);
            }
            self.receive()?;
            self.timer.lap(Stage::Receive);
            if let Some(stop) = self.train_available()? {
                break stop;
            }
            if self.transport.termination_requested() {
                break Stop::Signal;
            }
            // Sleep until an actor notifies, the interval fires, or a signal arrives.
            let waited = Instant::now();
            let result = waitset
                .wait_and_process_once(|_| {
                    let _ = listener.try_wait(|_| {});
                    CallbackProgression::Continue
                })
                .context("waiting for actors")?;
            self.idle += waited.elapsed();
            self.timer.lap(Stage::Wait);
            // Interrupt is any caught signal (a SIGCONT, say): the check above decides.
            if matches!(result, WaitSetRunResult::TerminationRequest) {
                break Stop::Signal;
            }
        };
        self.checkpoint()?;
        // Refusals and drops counted after the last update reach its row, not a second one.
        if let Some(last) = self.last_logged.take() {
            let row = self.counted_row(last);
            self.metrics.supersede_last(&row)?;
            self.metrics.status(&row)?;
        }
        self.metrics.flush()?;
        tracing::info!(policy_version = self.policy_version(), ?stop, "learner stopped");
        Ok(stop)
    }

    fn check_dead_nodes(&mut self) {
        Transport::deliver_history(&self.ports.weights);
        Transport::deliver_history(&self.ports.progress);
        let cleaned = self.transport.cleanup_dead_nodes();
        if cleaned > 0 {
            tracing::info!(cleaned, "removed the resources of dead processes");
        }
        // One listing of the nodes for both: each costs about 2.5 ms of CPU with 16 actors (the
        // "liveness" stage of the learner's stage log).
        let alive = self.transport.alive_nodes("actor-");
        self.actors_alive = alive.len();
        self.batcher.set_live_actors(alive.iter().filter_map(|name| protocol::transport::parse_actor_node_name(name)));
    }

    /// Move every received slice into the batcher (or refuse it).
    fn receive(&mut self) -> Result<()> {
        while let Some(sample) = self.ports.history.receive().context("receiving slices")? {
            let header = sample.user_header();
            match self.batcher.accept(header, sample.payload(), sample.origin().value()) {
                Ok(accepted) => {
                    if accepted == Accepted::Joined {
                        tracing::info!(
                            actor = header.actor_id,
                            slice_policy_version = header.policy_version,
                            policy_version = self.policy_version(),
                            "actor joined"
                        );
                    }
                    if let Some(log) = &mut self.loss_log {
                        log.record(header, sample.payload(), &self.layout).with_context(|| format!("writing {}", run_dir::LOSSES_CSV))?;
                    }
                }
                Err(e) => {
                    let refused = self.batcher.refused.total();
                    if refused.is_power_of_two() {
                        tracing::warn!(refused, actor = header.actor_id, reason = SliceError::REASONS[e.reason()], "refused a slice: {e}");
                    }
                }
            }
        }
        Ok(())
    }

    /// Train on every full batch available. Some(stop) once max_updates is reached.
    fn train_available(&mut self) -> Result<Option<Stop>> {
        let image = (self.config.playroom.image_height as i64, self.config.playroom.image_width as i64);
        let device = self.state.trainer.models.device();
        while let Some(slices) = self.batcher.take(self.config.training.batch_size) {
            let batch = to_batch(&slices, &self.layout, image, device);
            self.timer.lap(Stage::Batch);
            let trained = self.state.trainer.train_step(&batch);
            self.timer.lap(Stage::Train);
            let losses = match trained {
                Ok(losses) => losses,
                Err(skipped) => {
                    self.skipped(skipped);
                    self.publish_progress()?;
                    self.timer.lap(Stage::Credits);
                    continue;
                }
            };
            let c = &mut self.state.counters;
            c.policy_version += 1;
            c.slices_trained = c.slices_trained.saturating_add(slices.len() as u64);
            let version = c.policy_version;
            if version.is_multiple_of(self.config.training.broadcast_every) {
                self.broadcast()?;
            }
            self.timer.lap(Stage::Broadcast);
            self.publish_progress()?;
            self.timer.lap(Stage::Credits);
            self.log(&losses)?;
            self.timer.lap(Stage::Bookkeeping);
            if let Some(validator) = self.validator.as_ref().filter(|_| version.is_multiple_of(self.config.evaluation.validate_every)) {
                validator.run(&self.state.trainer.models, version, Some(&mut self.metrics))?;
            }
            self.timer.lap(Stage::Validation);
            let seconds = self.config.training.checkpoint_seconds;
            let due_by_time = seconds > 0 && self.last_checkpoint.elapsed() >= Duration::from_secs(seconds);
            if version.is_multiple_of(self.config.training.checkpoint_every) || due_by_time {
                self.checkpoint()?;
            }
            self.timer.lap(Stage::Checkpoint);
            self.timer.updated();
            self.timer.log_if_due(version);
            if self.config.training.max_updates.is_some_and(|m| version >= m) {
                return Ok(Some(Stop::MaxUpdates));
            }
            self.receive()?;
            self.timer.lap(Stage::Receive);
        }
        Ok(None)
    }

    /// Count an update that was not applied; log the first and then every power of two.
    fn skipped(&mut self, why: SkippedUpdate) {
        let c = &mut self.state.counters;
        c.updates_skipped = c.updates_skipped.saturating_add(1);
        if c.updates_skipped.is_power_of_two() {
            tracing::warn!(skipped = c.updates_skipped, policy_version = c.policy_version, "skipped an update: {why}");
        }
    }

    /// Weights that are not finite are never sent or saved. Updates with a non-finite loss or
    /// gradient are skipped, so this cannot happen short of a bug; if it does, the learner stops,
    /// and the launcher restarts it from its last checkpoint.
    fn ensure_finite_weights(&self, what: &str) -> Result<()> {
        let models = &self.state.trainer.models;
        anyhow::ensure!(
            models.all_finite(),
            "the weights after update {} are not finite: not {what} them; stopping so the run resumes from its last checkpoint",
            self.policy_version()
        );
        if let Some(name) = models.beyond_max_weight() {
            anyhow::bail!(
                "weight `{name}` after update {} is beyond ±{} (transport.max_weight), which actors refuse: not {what} them; stopping so the run resumes from its last checkpoint",
                self.policy_version(),
                models.max_weight
            );
        }
        Ok(())
    }

    fn broadcast(&mut self) -> Result<()> {
        self.ensure_finite_weights("broadcasting")?;
        let bytes = self.state.trainer.models.weights_to_bytes();
        Transport::publish_weights(&self.ports.weights, self.policy_version(), self.incarnation, &bytes).context("broadcasting weights")?;
        Ok(())
    }

    fn publish_progress(&mut self) -> Result<()> {
        let credits = self.batcher.credits();
        Transport::publish_progress(&self.ports.progress, self.policy_version(), self.incarnation, &credits)
            .context("publishing progress")?;
        self.ports.notify_progress();
        Ok(())
    }

    /// Bring the checkpoint's counters up to date with the batcher and the clock.
    fn sync_counters(&mut self) {
        let totals = self.batcher.totals;
        let refused = self.refused_before.plus(&self.batcher.refused);
        let wall_s = self.wall_s();
        let c = &mut self.state.counters;
        c.play = totals;
        c.slices_refused = self.refused_unattributed.saturating_add(refused.total());
        c.refused = refused.by_reason().map(|(r, n)| (r.to_string(), n)).collect();
        c.slices_dropped = self.dropped_before.saturating_add(self.batcher.dropped);
        c.wall_s = wall_s;
    }

    fn wall_s(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }

    /// `row` with the run's counts as they are now.
    fn counted_row(&mut self, row: Row) -> Row {
        self.sync_counters();
        let c = &self.state.counters;
        let refused = Refused(std::array::from_fn(|i| c.refused.get(SliceError::REASONS[i]).copied().unwrap_or(0)));
        Row {
            slices_refused: c.slices_refused,
            refused: refused.0,
            slices_dropped: c.slices_dropped,
            updates_skipped: c.updates_skipped,
            ..row
        }
    }

    fn log(&mut self, losses: &TrainLosses) -> Result<()> {
        let now = Instant::now();
        let totals = self.batcher.totals;
        let (then, then_version, then_totals) = self.last_row;
        let version = self.policy_version();
        let dt = now.duration_since(then).as_secs_f64().max(1e-9);
        let d_steps = totals.env_steps.saturating_sub(then_totals.env_steps);
        let share = |x: u64| if d_steps > 0 { x as f64 / d_steps as f64 } else { f64::NAN };
        let lags: Vec<u64> = self.batcher.last_versions.iter().map(|v| version.saturating_sub(1).saturating_sub(*v)).collect();
        let row = self.counted_row(Row {
            update: version,
            wall_s: self.wall_s(),
            loss_id: losses.id,
            loss_lf: losses.lf.unwrap_or(f64::NAN),
            loss_sm: losses.sm,
            id_accuracy: losses.id_accuracy,
            play_frequency: share(totals.play_steps.saturating_sub(then_totals.play_steps)),
            play2_frequency: share(totals.play2_steps.saturating_sub(then_totals.play2_steps)),
            mean_distance: if d_steps > 0 { (totals.distance_sum - then_totals.distance_sum) / d_steps as f64 } else { f64::NAN },
            env_steps: totals.env_steps,
            updates_per_s: version.saturating_sub(then_version) as f64 / dt,
            env_steps_per_s: d_steps as f64 / dt,
            policy_lag_mean: lags.iter().sum::<u64>() as f64 / lags.len().max(1) as f64,
            policy_lag_max: lags.iter().copied().max().unwrap_or(0),
            actors_alive: self.actors_alive as u64,
            idle_share: (self.idle.as_secs_f64() / dt).min(1.0),
            ..Row::default()
        });
        self.metrics.write(&row)?;
        self.last_row = (now, version, totals);
        self.idle = Duration::ZERO;
        if self.last_status.elapsed() >= Duration::from_millis(500) {
            self.metrics.status(&row)?;
            self.last_status = now;
        }
        self.last_logged = Some(row);
        Ok(())
    }

    fn checkpoint(&mut self) -> Result<()> {
        self.ensure_finite_weights("checkpointing")?;
        // Every update the checkpoint holds must have its row on disk: a crash after the
        // checkpoint would otherwise lose buffered rows that a resume does not write again.
        self.metrics.flush()?;
        self.sync_counters();
        // The totals only ever grow by checked differences, so this means a bug, not a message:
        // a resume would load it, so it is never written.
        let room_diagonal = f64::from(protocol::wire::SliceLimits::new(&self.config).distance);
        if let Some(why) = self.state.counters.play.impossible(room_diagonal) {
            anyhow::bail!(
                "the run's totals after update {} are impossible ({why}: {:?}): not checkpointing them; stopping so the run resumes from its last checkpoint",
                self.policy_version(),
                self.state.counters.play
            );
        }
        let state = self.state.trainer.state_to_bytes();
        let keep = self.config.training.keep_checkpoints;
        let path = checkpoint::save(&run_dir::checkpoints(&self.run_dir), &self.state.counters, &state, keep)?;
        self.last_checkpoint = Instant::now();
        tracing::debug!(path = %path.display(), "checkpoint written");
        Ok(())
    }
}
