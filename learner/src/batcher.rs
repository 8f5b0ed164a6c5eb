//! Slices from live actors → a batch, taken evenly from the actors that are alive.
//!
//! Every received slice is checked against this learner's layout and the physical limits of its
//! config, and against what the same actor sent before (counters only move forward, and no faster
//! than an actor can step); a refused one is counted by reason, never queued. A new incarnation of
//! an actor id takes over only once the old one is gone. Queued slices wait per actor, at most
//! `transport.max_queued_contributions` contributions each (older ones are dropped and counted); a
//! batch takes from the actors round-robin so it is as even as the live actors allow.

use std::collections::{HashSet, VecDeque};
use std::time::{Duration, Instant};

use model::Batch;
use protocol::Config;
use protocol::wire::credits::{self, Credit};
use protocol::wire::{HistorySlice, PlayStats, SLICE_ACTIONS, SLICE_FRAMES, SliceError, SliceHeader, SliceLayout, SliceLimits};
use tch::{Device, Tensor};

/// Faster than any playroom steps (the bare 64x64 playroom renders ~9k steps/s on one core): the
/// bound on how fast one actor's env-step counter may grow between two of its slices, and on how
/// far it can be when this learner first hears from it.
const MAX_ENV_STEPS_PER_S: f64 = 100_000.0;

/// How long an actor may have run before this learner started without a checkpoint saying so: a
/// learner restarted by the launcher comes back within seconds, while its actors go on stepping.
const RESTART_GRACE_S: f64 = 600.0;

/// One actor as the learner sees it.
#[derive(Debug, Default, Clone)]
struct ActorSlot {
    incarnation: u64,
    queue: VecDeque<HistorySlice>,
    /// Contributions of this incarnation that are done: every one numbered below is consumed or
    /// was lost on the way (a later one was consumed). What the actor's credits count from.
    done: u64,
    /// The newest contribution a slice was taken from, and how many of its slices were taken.
    taking: (u64, usize),
    /// The newest accepted header of this incarnation and when it arrived.
    last: Option<(SliceHeader, Instant)>,
    /// This incarnation was seen as a live process on this machine (a remote actor never is).
    local: bool,
    /// This incarnation's statistics already counted into `totals`.
    counted: PlayStats,
    /// The publisher (iceoryx2's unique id; a bridge for remote actors) this incarnation's slices
    /// come from: one writer per stream.
    publisher: u128,
}

/// Refused slices by reason, indexed like [`SliceError::REASONS`].
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Refused(pub [u64; SliceError::REASONS.len()]);

impl Refused {
    pub fn total(&self) -> u64 {
        self.0.iter().fold(0, |a, b| a.saturating_add(*b))
    }
    pub fn count(&mut self, e: &SliceError) {
        let n = &mut self.0[e.reason()];
        *n = n.saturating_add(1);
    }
    /// (reason, count) pairs, for metrics and checkpoints.
    pub fn by_reason(&self) -> impl Iterator<Item = (&'static str, u64)> + '_ {
        SliceError::REASONS.iter().copied().zip(self.0.iter().copied())
    }
    pub fn plus(&self, o: &Refused) -> Refused {
        Refused(std::array::from_fn(|i| self.0[i].saturating_add(o.0[i])))
    }
}

/// What accepting a slice did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accepted {
    Queued,
    /// The first slice of an actor incarnation this learner had not seen.
    Joined,
}

#[derive(Debug)]
pub struct Batcher {
    layout: SliceLayout,
    limits: SliceLimits,
    slices_per_actor: usize,
    max_queue: usize,
    takeover: Duration,
    slots: Vec<ActorSlot>,
    cursor: usize,
    /// (id, incarnation) of the actor processes alive on this machine, as of the last dead-node check.
    live: HashSet<(u32, u64)>,
    pub refused: Refused,
    /// Slices dropped from a full per-actor queue (oldest first).
    pub dropped: u64,
    /// Env-step statistics summed over every actor incarnation seen (monotone).
    pub totals: PlayStats,
    /// Policy versions of the slices in the last batch, for the policy-lag metric.
    pub last_versions: Vec<u64>,
    /// When this learner started, and the run's training seconds before it (from the checkpoint):
    /// together they bound how many steps an actor first heard from can have taken.
    started: Instant,
    run_s_before: f64,
}

impl Batcher {
    pub fn new(config: &Config) -> Self {
        let t = &config.transport;
        Batcher {
            layout: SliceLayout::new(config),
            limits: SliceLimits::new(config),
            slices_per_actor: config.slices_per_actor(),
            max_queue: t.max_queued_contributions.max(1) * config.slices_per_actor(),
            takeover: Duration::from_millis(t.takeover_ms),
            slots: vec![ActorSlot::default(); t.max_actors],
            cursor: 0,
            live: HashSet::new(),
            refused: Refused::default(),
            dropped: 0,
            totals: PlayStats::default(),
            last_versions: Vec::new(),
            started: Instant::now(),
            run_s_before: 0.0,
        }
    }

    /// Continue a run: its totals so far, and how long it has trained (`Counters::wall_s`), which
    /// bounds the counters of an actor that was running before this learner.
    pub fn resume(&mut self, totals: PlayStats, run_s_before: f64) {
        self.totals = totals;
        self.run_s_before = if run_s_before.is_finite() { run_s_before.max(0.0) } else { 0.0 };
    }

    /// The actor processes now alive on this machine, as (id, incarnation) from their node names
    /// (`protocol::transport::parse_actor_node_name` over `Transport::alive_nodes`).
    pub fn set_live_actors(&mut self, live: impl IntoIterator<Item = (u32, u64)>) {
        self.live = live.into_iter().collect();
        for (id, slot) in self.slots.iter_mut().enumerate() {
            slot.local |= self.live.contains(&(id as u32, slot.incarnation));
        }
    }

    /// Check and queue one received slice from `publisher` (iceoryx2's unique publisher id); a
    /// refused slice is counted by reason and dropped.
    pub fn accept(&mut self, header: &SliceHeader, payload: &[u8], publisher: u128) -> Result<Accepted, SliceError> {
        let result = self.check_and_queue(header, payload, publisher, Instant::now());
        if let Err(e) = &result {
            self.refused.count(e);
        }
        result
    }

    fn check_and_queue(&mut self, header: &SliceHeader, payload: &[u8], publisher: u128, now: Instant) -> Result<Accepted, SliceError> {
        let slice = HistorySlice::decode(header, payload, &self.layout, self.slots.len())?;
        slice.check_values(&self.limits)?;
        let id = header.actor_id;
        let (takeover, limits) = (self.takeover, self.limits);
        let run_s = self.run_s_before + now.duration_since(self.started).as_secs_f64();
        // The old incarnation is gone once the dead-node check no longer lists its process, or
        // (a remote actor, or a process that hangs) once it has been silent for `takeover_ms`.
        let old_alive = |slot: &ActorSlot, live: &HashSet<(u32, u64)>| {
            let silent = slot.last.is_none_or(|(_, at)| now.duration_since(at) >= takeover);
            let process_gone = slot.local && !live.contains(&(id, slot.incarnation));
            !silent && !process_gone
        };
        let slot = &mut self.slots[id as usize];
        let stats = PlayStats::of_header(header);
        let joined = slot.incarnation != header.incarnation;
        if joined {
            if slot.incarnation != 0 && old_alive(slot, &self.live) {
                return Err(SliceError::Takeover { actor: id });
            }
            // However it got here, an actor cannot have stepped more than the run has lasted allows.
            let allowed = limits.startup_steps as f64 + (run_s + RESTART_GRACE_S) * MAX_ENV_STEPS_PER_S;
            if header.env_steps as f64 > allowed {
                return Err(SliceError::Counters { detail: "first heard from after more env steps than the run has lasted" });
            }
            // A restarted actor: its predecessor's queued slices are still valid training data,
            // but its counters start again. One first seen past its first contribution was running
            // before this learner: its earlier steps were counted by the previous learner (they
            // are in the checkpoint) or never reached one, so counting starts from here.
            *slot = ActorSlot {
                incarnation: header.incarnation,
                local: self.live.contains(&(id, header.incarnation)),
                queue: std::mem::take(&mut slot.queue),
                counted: if header.contribution == 0 { PlayStats::default() } else { stats },
                ..ActorSlot::default()
            };
        } else if publisher != slot.publisher {
            // A second writer in a live actor's stream (it read the incarnation off the service),
            // or the same actor through a restarted bridge: only once the first has been silent
            // for takeover_ms does the stream change hands.
            if slot.last.is_some_and(|(_, at)| now.duration_since(at) < takeover) {
                return Err(SliceError::Takeover { actor: id });
            }
        }
        if !joined && let Some((last, at)) = slot.last {
            check_progress(&last, header, now.duration_since(at), &limits)?;
        }
        let delta = stats.minus(&slot.counted);
        self.totals.add(&delta);
        slot.counted = stats;
        slot.publisher = publisher;
        slot.last = Some((*header, now));
        slot.queue.push_back(slice);
        while slot.queue.len() > self.max_queue {
            slot.queue.pop_front();
            self.dropped = self.dropped.saturating_add(1);
        }
        Ok(if joined { Accepted::Joined } else { Accepted::Queued })
    }

    /// Slices queued over all actors.
    pub fn queued(&self) -> usize {
        self.slots.iter().map(|s| s.queue.len()).sum()
    }

    /// Take `batch_size` slices, round-robin over the actors that have any, starting where the last
    /// batch stopped. None if fewer are queued.
    pub fn take(&mut self, batch_size: usize) -> Option<Vec<HistorySlice>> {
        if self.queued() < batch_size {
            return None;
        }
        let n = self.slots.len();
        let mut out = Vec::with_capacity(batch_size);
        while out.len() < batch_size {
            let slot = &mut self.slots[self.cursor];
            if let Some(slice) = slot.queue.pop_front() {
                if slice.header.incarnation == slot.incarnation {
                    let c = slice.header.contribution;
                    slot.taking = if c == slot.taking.0 { (c, slot.taking.1 + 1) } else { (c, 1) };
                    slot.done = slot.done.max(c);
                    if slot.taking.1 >= self.slices_per_actor {
                        slot.done = slot.done.max(c.saturating_add(1));
                    }
                }
                out.push(slice);
            }
            self.cursor = (self.cursor + 1) % n;
        }
        self.last_versions = out.iter().map(|s| s.header.policy_version).collect();
        Some(out)
    }

    /// Per actor id: (incarnation, contributions done), the credits payload of `progress`. Done
    /// counts by the actor's own contribution numbers, so a contribution lost between hosts is
    /// skipped as soon as a later one is consumed, and an actor's count can never run ahead.
    pub fn credits(&self) -> Vec<u64> {
        credits::encode(self.slots.iter().map(|s| Credit { incarnation: s.incarnation, done: s.done }))
    }
}

/// One incarnation's counters between two of its slices: never backwards, one set of counts per
/// contribution, and no faster than an actor can step in the time between them.
fn check_progress(last: &SliceHeader, new: &SliceHeader, elapsed: Duration, limits: &SliceLimits) -> Result<(), SliceError> {
    let bad = |detail: &'static str| Err(SliceError::Counters { detail });
    let (a, b) = (PlayStats::of_header(last), PlayStats::of_header(new));
    if new.contribution < last.contribution {
        return bad("contribution number moved backwards");
    }
    if b.went_back_from(&a) {
        return bad("counters moved backwards");
    }
    if new.contribution == last.contribution && b != a {
        return bad("one contribution with two sets of counters");
    }
    let allowed = limits.startup_steps as f64 + elapsed.as_secs_f64() * MAX_ENV_STEPS_PER_S;
    let grown = b.minus(&a);
    if grown.env_steps as f64 > allowed {
        return bad("env steps grew faster than an actor can step");
    }
    // Each slice's counts agree with each other, and so must what they add: the run's totals are
    // sums of these differences, so no stream can take them outside their physical range.
    if grown.play_steps > grown.env_steps || grown.play2_steps > grown.play_steps {
        return bad("play steps grew faster than env steps");
    }
    // f32 distances summed in f64: exact but for rounding at large sums.
    if grown.distance_sum > grown.env_steps as f64 * f64::from(limits.distance) * (1.0 + 1e-9) + 1e-6 {
        return bad("distance sum grew faster than env steps x room diagonal");
    }
    Ok(())
}

/// Stack slices into the model's batch tensors on `device`.
pub fn to_batch(slices: &[HistorySlice], layout: &SliceLayout, image: (i64, i64), device: Device) -> Batch {
    let b = slices.len() as i64;
    let (h, w) = image;
    let a = layout.action_dim as i64;
    // concat copies slice by slice (a memcpy each); a flat_map over 1.2 MB of bytes cost 2 ms an update.
    let frames: Vec<u8> = slices.iter().map(|s| s.frames.as_slice()).collect::<Vec<_>>().concat();
    let cat = |f: fn(&HistorySlice) -> &Vec<f32>| -> Vec<f32> { slices.iter().map(|s| f(s).as_slice()).collect::<Vec<_>>().concat() };
    Batch {
        frames: Tensor::from_slice(&frames).view([b, SLICE_FRAMES as i64, h, w, 3]).to_device(device),
        actions: Tensor::from_slice(&cat(|s| &s.actions)).view([b, SLICE_ACTIONS as i64, a]).to_device(device),
        masked_actions: Tensor::from_slice(&cat(|s| &s.masked_actions)).view([b, SLICE_ACTIONS as i64, a]).to_device(device),
        losses: Tensor::from_slice(&cat(|s| &s.losses)).view([b, layout.horizon as i64]).to_device(device),
    }
}

#[cfg(test)]
mod tests;
