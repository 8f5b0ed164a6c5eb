//! What a history slice may physically hold, beyond its layout: a finite but absurd value (an action
//! of 3.4e38, a position kilometres outside the room, a counter that jumps by 10^9) decodes cleanly
//! and, trained on, turns the world model's weights NaN two updates later. [`SliceLimits`] derives
//! the bounds from the receiver's own config; [`HistorySlice::check_values`] and
//! [`SliceHeader::check_counters`] refuse anything outside them with a [`SliceError`] naming the
//! section, so the learner counts it by reason.

use crate::{Config, GroundTruth, MAX_OBJECTS};

use super::{HistorySlice, SliceError, SliceHeader};

/// Actions are sampled in [−1, 1] and clamped there by the playroom; the tolerance only absorbs
/// rounding of an equivalent implementation.
pub const ACTION_TOLERANCE: f32 = 1e-3;

/// Positions may lie this far outside the room's walls (metres): an object that left the room ends
/// its scene at the next step, and the frame that shows it may still be sent.
const ROOM_MARGIN: f32 = 1.0;

/// Shapes an object can have (`room::playroom::shapes`).
pub const SHAPES: u32 = 16;

/// The bounds of one receiver's config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SliceLimits {
    /// Largest |action| component.
    pub action: f32,
    /// Largest recorded world-model loss (`transport.max_loss`).
    pub loss: f32,
    /// Positions: |x|, |z| ≤ `half_room`, y in [−ROOM_MARGIN, `max_height`].
    pub half_room: f32,
    pub max_height: f32,
    /// Largest agent–object distance the room allows (its diagonal, margins included).
    pub distance: f32,
    /// Frame size in pixels (centroids lie within, or are −1 for an object out of view).
    pub image: (f32, f32),
    pub n_objects: u32,
    /// Env steps an actor takes per contribution (`training.gather_per_batch`).
    pub gather: u64,
    /// Env steps an actor may take before its first contribution: until its history holds one
    /// slice window, cuts are empty and the step counter runs ahead of the contribution counter.
    pub startup_steps: u64,
}

impl SliceLimits {
    pub fn new(config: &Config) -> Self {
        let p = &config.playroom;
        let half_room = p.room_size / 2.0 + ROOM_MARGIN;
        // No ceiling: a pushed object may rise above the walls before it falls back or leaves.
        let max_height = p.wall_height + p.room_size;
        let t = &config.training;
        SliceLimits {
            action: 1.0 + ACTION_TOLERANCE,
            loss: config.transport.max_loss as f32,
            half_room,
            max_height,
            distance: ((2.0 * half_room).powi(2) * 2.0 + (max_height + ROOM_MARGIN).powi(2)).sqrt(),
            image: (p.image_width as f32, p.image_height as f32),
            n_objects: p.n_objects as u32,
            gather: t.gather_per_batch as u64,
            startup_steps: (t.history_len + config.policy.horizon + 3) as u64 + 2 * t.gather_per_batch as u64,
        }
    }

    fn position(&self, x: f32, y: f32, z: f32) -> bool {
        x.abs() <= self.half_room && z.abs() <= self.half_room && (-ROOM_MARGIN..=self.max_height).contains(&y)
    }

    fn truth(&self, g: &GroundTruth) -> Result<(), &'static str> {
        let counts_ok =
            g.n_objects <= self.n_objects.min(MAX_OBJECTS as u32) && g.n_in_view <= g.n_objects && g.n_actionable <= g.n_in_view;
        if !counts_ok {
            return Err("truth.counts");
        }
        if !(0.0..=self.distance).contains(&g.mean_distance) {
            return Err("truth.mean_distance");
        }
        if !self.position(g.agent_position[0], 0.0, g.agent_position[1]) {
            return Err("truth.agent_position");
        }
        let (w, h) = self.image;
        for o in &g.objects[..g.n_objects as usize] {
            let flags_ok = o.in_view <= 1 && o.actionable <= o.in_view && o.shape_id < SHAPES;
            if !flags_ok || o.visible_pixels as f32 > w * h {
                return Err("truth.objects");
            }
            if !(-1.0..=w).contains(&o.centroid[0]) || !(-1.0..=h).contains(&o.centroid[1]) {
                return Err("truth.centroid");
            }
            if !(0.0..=self.distance).contains(&o.distance) {
                return Err("truth.distance");
            }
            if !self.position(o.position[0], o.position[1], o.position[2]) {
                return Err("truth.position");
            }
        }
        Ok(())
    }
}

impl HistorySlice {
    /// Refuse values outside their physical range (the decode already refused non-finite ones).
    pub fn check_values(&self, limits: &SliceLimits) -> Result<(), SliceError> {
        let out = |section: &'static str| Err(SliceError::OutOfRange { section });
        if self.actions.iter().any(|a| a.abs() > limits.action) {
            return out("actions");
        }
        if self.masked_actions.iter().any(|a| a.abs() > limits.action) {
            return out("masked_actions");
        }
        if self.losses.iter().any(|&l| !(0.0..=limits.loss).contains(&l)) {
            return out("losses");
        }
        for g in &self.truth {
            limits.truth(g).or_else(out)?;
        }
        self.header.check_counters(limits)
    }
}

impl SliceHeader {
    /// The actor's cumulative counters must agree with each other and with how an actor counts:
    /// contribution k is published once the actor has taken at least (k + 1) × gather_per_batch
    /// env steps, the first one within its start-up steps. The batcher's per-actor checks bound
    /// how fast the counters of one incarnation may move.
    pub fn check_counters(&self, limits: &SliceLimits) -> Result<(), SliceError> {
        let bad = |detail: &'static str| Err(SliceError::Counters { detail });
        if self.play_steps > self.env_steps || self.play2_steps > self.play_steps {
            return bad("play steps exceed env steps");
        }
        if self.step > self.env_steps {
            return bad("anchor step beyond env steps");
        }
        if !(0.0..=self.env_steps as f64 * f64::from(limits.distance)).contains(&self.distance_sum) {
            return bad("distance sum outside [0, env steps x room diagonal]");
        }
        let Some(earliest) = self.contribution.checked_add(1).and_then(|c| c.checked_mul(limits.gather)) else {
            return bad("contribution number overflows");
        };
        if self.env_steps < earliest {
            return bad("fewer env steps than the contribution number needs");
        }
        // Later contributions can lag further (a scene that ends early empties a cut), so only
        // the first is bounded from above here; the batcher bounds how fast counters move.
        if self.contribution == 0 && self.env_steps - earliest > limits.startup_steps {
            return bad("a first contribution after more env steps than a start-up takes");
        }
        Ok(())
    }
}
