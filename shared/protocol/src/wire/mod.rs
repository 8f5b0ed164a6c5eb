//! The wire format between actors and the learner.
//!
//! A history slice travels as one iceoryx2 sample: a `#[repr(C)]` [`SliceHeader`] as the user header
//! and a byte payload laid out by [`SliceLayout`]. Floats come first so every section stays 4-byte
//! aligned; frames (u8) come last. Everything a receiver needs to check the payload (format version,
//! section lengths) is in the header, and [`HistorySlice::decode`] refuses anything that does not
//! match the receiver's own layout or holds non-finite values.

use std::mem::MaybeUninit;

use iceoryx2::prelude::ZeroCopySend;

use crate::{Config, GroundTruth};

mod action;
pub mod credits;
mod limits;
mod preview;
mod stats;
pub use action::ActionLayout;
pub use limits::{ACTION_TOLERANCE, SHAPES, SliceLimits};
pub use preview::{Preview, PreviewHeader, PreviewLayout};
pub use stats::PlayStats;

/// Bumped whenever the header or payload layout changes; slices of another version are refused.
pub const FORMAT_VERSION: u32 = 2;

/// Frames in a slice: o_{t−1}, o_t, o_{t+1}.
pub const SLICE_FRAMES: usize = 3;
/// Actions (raw and masked) in a slice: a_{t−1}, a_t.
pub const SLICE_ACTIONS: usize = 2;

/// Header of one history slice.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("playroom::SliceHeader")]
pub struct SliceHeader {
    pub format_version: u32,
    pub actor_id: u32,
    /// Random per actor process start, so the learner tells a restarted actor from its predecessor.
    pub incarnation: u64,
    pub scene_id: u64,
    /// The actor's env step at the anchor t.
    pub step: u64,
    /// The learner's update counter of the weights the actor acted with.
    pub policy_version: u64,
    /// Contribution counter of this incarnation (a contribution is `slices_per_actor` slices).
    pub contribution: u64,
    /// Payload section lengths in bytes.
    pub actions_len: u32,
    pub masked_actions_len: u32,
    pub losses_len: u32,
    pub truth_len: u32,
    pub frames_len: u32,
    pub _pad: u32,
    /// Actor statistics since it started (cumulative), for the learner's play-state metrics:
    /// env steps taken, steps with ≥ 1 and with 2 actionable objects, sum of mean agent–object distance.
    pub env_steps: u64,
    pub play_steps: u64,
    pub play2_steps: u64,
    pub distance_sum: f64,
}

impl SliceHeader {
    /// The checks that need only the header and the payload's length: format version, actor id,
    /// section lengths. The learner runs them as part of [`HistorySlice::decode`]; a bridge runs
    /// them before it forwards a slice, so a slice another host would refuse never travels.
    pub fn check(&self, payload_len: usize, layout: &SliceLayout, max_actors: usize) -> Result<(), SliceError> {
        if self.format_version != FORMAT_VERSION {
            return Err(SliceError::FormatVersion { got: self.format_version, expected: FORMAT_VERSION });
        }
        if self.actor_id as usize >= max_actors {
            return Err(SliceError::ActorId { got: self.actor_id, max: max_actors });
        }
        let check = |section, got: u32, expected: usize| {
            if got as usize == expected { Ok(()) } else { Err(SliceError::Length { section, got: got as usize, expected }) }
        };
        check("actions", self.actions_len, layout.actions_len())?;
        check("masked_actions", self.masked_actions_len, layout.actions_len())?;
        check("losses", self.losses_len, layout.losses_len())?;
        check("truth", self.truth_len, layout.truth_len())?;
        check("frames", self.frames_len, layout.frames_len())?;
        if payload_len != layout.payload_len() {
            return Err(SliceError::Length { section: "payload", got: payload_len, expected: layout.payload_len() });
        }
        Ok(())
    }
}

/// Byte layout of a slice payload for one config.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SliceLayout {
    pub frame_bytes: usize,
    pub action_dim: usize,
    pub horizon: usize,
}

impl SliceLayout {
    pub fn new(config: &Config) -> Self {
        let p = &config.playroom;
        SliceLayout {
            frame_bytes: p.image_height as usize * p.image_width as usize * 3,
            action_dim: config.action_dim(),
            horizon: config.policy.horizon,
        }
    }
    pub fn actions_len(&self) -> usize {
        SLICE_ACTIONS * self.action_dim * 4
    }
    pub fn losses_len(&self) -> usize {
        self.horizon * 4
    }
    pub fn truth_len(&self) -> usize {
        SLICE_FRAMES * std::mem::size_of::<GroundTruth>()
    }
    pub fn frames_len(&self) -> usize {
        SLICE_FRAMES * self.frame_bytes
    }
    /// Total payload bytes of one slice.
    pub fn payload_len(&self) -> usize {
        2 * self.actions_len() + self.losses_len() + self.truth_len() + self.frames_len()
    }
    /// A header with this layout's section lengths filled in.
    pub fn header(&self) -> SliceHeader {
        SliceHeader {
            format_version: FORMAT_VERSION,
            actions_len: self.actions_len() as u32,
            masked_actions_len: self.actions_len() as u32,
            losses_len: self.losses_len() as u32,
            truth_len: self.truth_len() as u32,
            frames_len: self.frames_len() as u32,
            ..SliceHeader::default()
        }
    }
}

/// Why a received slice was refused. The learner counts these; none reaches a model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SliceError {
    #[error("format version {got}, expected {expected}")]
    FormatVersion { got: u32, expected: u32 },
    #[error("section {section} is {got} bytes, expected {expected}")]
    Length { section: &'static str, got: usize, expected: usize },
    #[error("section {section} holds a non-finite value")]
    NonFinite { section: &'static str },
    #[error("actor id {got} is outside the service's capacity of {max} actors")]
    ActorId { got: u32, max: usize },
    #[error("section {section} holds a value outside its physical range")]
    OutOfRange { section: &'static str },
    #[error("header counters are implausible: {detail}")]
    Counters { detail: &'static str },
    #[error("actor {actor} is alive as another incarnation; a new one takes over once it is gone")]
    Takeover { actor: u32 },
}

impl SliceError {
    /// The reasons a learner counts refusals by, in the order of metrics.csv's `refused_*` columns.
    pub const REASONS: [&'static str; 7] = ["format_version", "length", "non_finite", "actor_id", "out_of_range", "counters", "takeover"];

    /// This error's index in [`SliceError::REASONS`].
    pub fn reason(&self) -> usize {
        match self {
            SliceError::FormatVersion { .. } => 0,
            SliceError::Length { .. } => 1,
            SliceError::NonFinite { .. } => 2,
            SliceError::ActorId { .. } => 3,
            SliceError::OutOfRange { .. } => 4,
            SliceError::Counters { .. } => 5,
            SliceError::Takeover { .. } => 6,
        }
    }
}

/// One history slice at anchor t, owned.
#[derive(Debug, Clone, PartialEq)]
pub struct HistorySlice {
    pub header: SliceHeader,
    /// a_{t−1}, a_t as chosen, [2 × action_dim].
    pub actions: Vec<f32>,
    /// The same actions as the playroom applied them (empty slots and blocked ego-motion zeroed).
    pub masked_actions: Vec<f32>,
    /// World-model losses l_{t+1} … l_{t+T} recorded at acting time, [T].
    pub losses: Vec<f32>,
    /// Ground truth of o_{t−1}, o_t, o_{t+1}.
    pub truth: [GroundTruth; SLICE_FRAMES],
    /// o_{t−1}, o_t, o_{t+1}: RGB u8, [3 × H × W × 3].
    pub frames: Vec<u8>,
}

fn put_f32s(dst: &mut [MaybeUninit<u8>], values: &[f32]) {
    put_bytes(dst, bytemuck::cast_slice(values));
}

/// Copy `src` into uninitialised `dst` of the same length (`write_copy_of_slice` needs Rust 1.93).
fn put_bytes(dst: &mut [MaybeUninit<u8>], src: &[u8]) {
    assert_eq!(dst.len(), src.len(), "section length");
    // SAFETY: both are valid for src.len() bytes, distinct borrows cannot overlap, and
    // MaybeUninit<u8> has the layout of u8.
    unsafe { std::ptr::copy_nonoverlapping(src.as_ptr(), dst.as_mut_ptr().cast::<u8>(), src.len()) };
}

fn get_f32s(src: &[u8], section: &'static str) -> Result<Vec<f32>, SliceError> {
    let values: Vec<f32> = src.chunks_exact(4).map(|c| f32::from_ne_bytes(c.try_into().unwrap())).collect();
    if values.iter().all(|v| v.is_finite()) { Ok(values) } else { Err(SliceError::NonFinite { section }) }
}

impl HistorySlice {
    /// Write the payload into `dst` (exactly `layout.payload_len()` bytes).
    pub fn encode_into(&self, layout: &SliceLayout, dst: &mut [u8]) {
        // SAFETY: MaybeUninit<u8> has the layout of u8, and write_payload stores only initialised
        // bytes, so `dst` stays initialised.
        let dst = unsafe { &mut *(dst as *mut [u8] as *mut [MaybeUninit<u8>]) };
        self.write_payload(layout, dst);
    }

    /// Write the payload into uninitialised memory, e.g. a sample loaned with `loan_slice_uninit`:
    /// one pass of section copies. (A zero-initialised loan wrote every byte twice, and the memset
    /// was the largest cost of a slice delivery after the copy itself.)
    pub fn write_payload(&self, layout: &SliceLayout, dst: &mut [MaybeUninit<u8>]) {
        assert_eq!(dst.len(), layout.payload_len(), "destination must hold exactly one slice payload");
        assert_eq!(
            (self.actions.len(), self.masked_actions.len(), self.losses.len(), self.frames.len()),
            (layout.actions_len() / 4, layout.actions_len() / 4, layout.losses_len() / 4, layout.frames_len()),
            "slice sections must match the layout"
        );
        let (actions, rest) = dst.split_at_mut(layout.actions_len());
        let (masked, rest) = rest.split_at_mut(layout.actions_len());
        let (losses, rest) = rest.split_at_mut(layout.losses_len());
        let (truth, frames) = rest.split_at_mut(layout.truth_len());
        put_f32s(actions, &self.actions);
        put_f32s(masked, &self.masked_actions);
        put_f32s(losses, &self.losses);
        put_bytes(truth, bytemuck::cast_slice(&self.truth));
        put_bytes(frames, &self.frames);
    }

    /// Check a received header and payload against this process's layout and decode them.
    pub fn decode(header: &SliceHeader, payload: &[u8], layout: &SliceLayout, max_actors: usize) -> Result<HistorySlice, SliceError> {
        header.check(payload.len(), layout, max_actors)?;
        let (actions, rest) = payload.split_at(layout.actions_len());
        let (masked, rest) = rest.split_at(layout.actions_len());
        let (losses, rest) = rest.split_at(layout.losses_len());
        let (truth_bytes, frames) = rest.split_at(layout.truth_len());
        let mut truth = [GroundTruth::default(); SLICE_FRAMES];
        bytemuck::cast_slice_mut::<GroundTruth, u8>(&mut truth).copy_from_slice(truth_bytes);
        let truth_finite = truth.iter().all(|g| {
            g.mean_distance.is_finite() && g.objects.iter().all(|o| o.distance.is_finite() && o.centroid.iter().all(|c| c.is_finite()))
        });
        if !truth_finite {
            return Err(SliceError::NonFinite { section: "truth" });
        }
        if !header.distance_sum.is_finite() {
            return Err(SliceError::NonFinite { section: "header.distance_sum" });
        }
        Ok(HistorySlice {
            header: *header,
            actions: get_f32s(actions, "actions")?,
            masked_actions: get_f32s(masked, "masked_actions")?,
            losses: get_f32s(losses, "losses")?,
            truth,
            frames: frames.to_vec(),
        })
    }
}

/// Header of a weight broadcast; the payload is the safetensors bytes of `Models::weights_to_bytes`.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("playroom::WeightsHeader")]
pub struct WeightsHeader {
    pub format_version: u32,
    pub _pad: u32,
    pub policy_version: u64,
    /// The broadcasting learner's incarnation (as in [`ProgressHeader`]): within one incarnation an
    /// actor only takes weights whose version moves forward; a new learner (resumed from a
    /// checkpoint, possibly at an older version) starts the count again.
    pub learner_incarnation: u64,
}

/// Header of the learner's progress notice. Its `[u64]` payload holds, per actor id, the incarnation
/// the learner last saw and how many of that incarnation's contributions it has consumed — the
/// credits that bound each actor's contributions in flight.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("playroom::ProgressHeader")]
pub struct ProgressHeader {
    pub format_version: u32,
    pub _pad: u32,
    pub policy_version: u64,
    /// Random per learner process start: a new value tells actors that the contributions they had
    /// in flight died with the previous learner.
    pub learner_incarnation: u64,
}

#[cfg(test)]
mod tests;
