//! What an actor shows the live page (`learner watch`): every `watch.preview_every` env steps, the
//! state it acted in and what it did — o_{t−1} and o_t, the ground truth of o_t, a_t and σ(a_t).
//! One iceoryx2 sample per preview: a `#[repr(C)]` [`PreviewHeader`] and a byte payload laid out by
//! [`PreviewLayout`] (floats first, frames last, like a history slice). The page refuses and counts
//! anything that does not match its own layout; nothing of this reaches training.

use iceoryx2::prelude::ZeroCopySend;

use super::{FORMAT_VERSION, SliceError, put_bytes, put_f32s};
use crate::{Config, GroundTruth};

/// Header of one preview.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
#[type_name("playroom::PreviewHeader")]
pub struct PreviewHeader {
    pub format_version: u32,
    pub actor_id: u32,
    pub incarnation: u64,
    /// The actor's env step t of the state shown.
    pub step: u64,
    pub scene_id: u64,
    /// The learner's update counter of the weights the actor acted with.
    pub policy_version: u64,
    /// σ of the chosen action (NaN when the policy acted at random: RP, or a scene's first step).
    pub sigma_chosen: f32,
    /// 1 when the payload's first frame is o_{t−1} of the same scene (0: a scene's first step).
    pub has_previous: u32,
    pub truth_len: u32,
    pub action_len: u32,
    pub frames_len: u32,
    pub _pad: u32,
}

/// Byte layout of a preview payload for one config.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PreviewLayout {
    pub frame_bytes: usize,
    pub action_dim: usize,
}

impl PreviewLayout {
    pub fn new(config: &Config) -> Self {
        let p = &config.playroom;
        PreviewLayout { frame_bytes: p.image_height as usize * p.image_width as usize * 3, action_dim: config.action_dim() }
    }
    pub fn truth_len(&self) -> usize {
        std::mem::size_of::<GroundTruth>()
    }
    pub fn action_len(&self) -> usize {
        self.action_dim * 4
    }
    /// o_{t−1} (zeros when there is none) and o_t.
    pub fn frames_len(&self) -> usize {
        2 * self.frame_bytes
    }
    pub fn payload_len(&self) -> usize {
        self.truth_len() + self.action_len() + self.frames_len()
    }
}

/// One preview, owned: what the page keeps of each actor.
#[derive(Debug, Clone, PartialEq)]
pub struct Preview {
    pub header: PreviewHeader,
    pub truth: GroundTruth,
    /// a_t as chosen, [action_dim].
    pub action: Vec<f32>,
    /// o_{t−1} (when `header.has_previous`) then o_t: RGB u8, [2 × H × W × 3].
    pub frames: Vec<u8>,
}

impl Preview {
    /// Write the payload of a preview into `dst` (exactly `layout.payload_len()` bytes).
    pub fn write_payload(
        layout: &PreviewLayout,
        truth: &GroundTruth,
        action: &[f32],
        previous: Option<&[u8]>,
        frame: &[u8],
        dst: &mut [std::mem::MaybeUninit<u8>],
    ) {
        assert_eq!(dst.len(), layout.payload_len(), "destination must hold exactly one preview payload");
        let (t, rest) = dst.split_at_mut(layout.truth_len());
        let (a, rest) = rest.split_at_mut(layout.action_len());
        let (prev, cur) = rest.split_at_mut(layout.frame_bytes);
        put_bytes(t, bytemuck::bytes_of(truth));
        put_f32s(a, action);
        match previous {
            Some(p) => put_bytes(prev, p),
            None => put_bytes(prev, &vec![0; layout.frame_bytes]),
        }
        put_bytes(cur, frame);
    }

    /// A header with this actor's fields and the layout's section lengths.
    pub fn header(layout: &PreviewLayout) -> PreviewHeader {
        PreviewHeader {
            format_version: FORMAT_VERSION,
            truth_len: layout.truth_len() as u32,
            action_len: layout.action_len() as u32,
            frames_len: layout.frames_len() as u32,
            ..PreviewHeader::default()
        }
    }

    /// Check a received preview against this process's layout and decode it.
    pub fn decode(header: &PreviewHeader, payload: &[u8], layout: &PreviewLayout, max_actors: usize) -> Result<Preview, SliceError> {
        if header.format_version != FORMAT_VERSION {
            return Err(SliceError::FormatVersion { got: header.format_version, expected: FORMAT_VERSION });
        }
        if header.actor_id as usize >= max_actors {
            return Err(SliceError::ActorId { got: header.actor_id, max: max_actors });
        }
        for (section, got, expected) in [
            ("truth", header.truth_len as usize, layout.truth_len()),
            ("action", header.action_len as usize, layout.action_len()),
            ("frames", header.frames_len as usize, layout.frames_len()),
            ("payload", payload.len(), layout.payload_len()),
        ] {
            if got != expected {
                return Err(SliceError::Length { section, got, expected });
            }
        }
        let (t, rest) = payload.split_at(layout.truth_len());
        let (a, frames) = rest.split_at(layout.action_len());
        let truth: GroundTruth = bytemuck::pod_read_unaligned(t);
        let finite = truth.agent_position.iter().chain([&truth.agent_yaw, &truth.mean_distance]).all(|v| v.is_finite())
            && truth.objects.iter().all(|o| o.position.iter().chain(&o.centroid).all(|v| v.is_finite()));
        if !finite {
            return Err(SliceError::NonFinite { section: "truth" });
        }
        let action = super::get_f32s(a, "action")?;
        if truth.n_objects as usize > crate::ground_truth::MAX_OBJECTS || truth.objects.iter().any(|o| o.shape_id >= super::SHAPES) {
            return Err(SliceError::OutOfRange { section: "truth" });
        }
        Ok(Preview { header: *header, truth, action, frames: frames.to_vec() })
    }

    /// o_t, RGB u8 [H × W × 3].
    pub fn frame(&self) -> &[u8] {
        &self.frames[self.frames.len() / 2..]
    }

    /// o_{t−1} of the same scene, if the actor had one.
    pub fn previous(&self) -> Option<&[u8]> {
        (self.header.has_previous == 1).then(|| &self.frames[..self.frames.len() / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn smoke() -> Config {
        crate::testing::smoke(&[])
    }

    fn encode(layout: &PreviewLayout, truth: &GroundTruth, action: &[f32], prev: Option<&[u8]>, frame: &[u8]) -> Vec<u8> {
        let mut buf = vec![std::mem::MaybeUninit::new(0u8); layout.payload_len()];
        Preview::write_payload(layout, truth, action, prev, frame, &mut buf);
        // SAFETY: every byte was initialised above.
        buf.into_iter().map(|b| unsafe { b.assume_init() }).collect()
    }

    #[test]
    fn a_preview_decodes_into_what_was_written() {
        let config = smoke();
        let layout = PreviewLayout::new(&config);
        let truth = GroundTruth { n_objects: 1, agent_position: [1.0, -2.0], agent_yaw: 0.5, ..GroundTruth::default() };
        let action: Vec<f32> = (0..layout.action_dim).map(|i| i as f32 / 10.0).collect();
        let (prev, frame) = (vec![7u8; layout.frame_bytes], vec![9u8; layout.frame_bytes]);
        let payload = encode(&layout, &truth, &action, Some(&prev), &frame);
        let header = PreviewHeader { actor_id: 3, has_previous: 1, sigma_chosen: 2.5, ..Preview::header(&layout) };
        let p = Preview::decode(&header, &payload, &layout, 4).unwrap();
        assert_eq!((p.truth, p.action.clone(), p.frame(), p.previous()), (truth, action, &frame[..], Some(&prev[..])));
        let no_prev = encode(&layout, &truth, &p.action, None, &frame);
        let first = Preview::decode(&PreviewHeader { has_previous: 0, ..header }, &no_prev, &layout, 4).unwrap();
        assert_eq!(first.previous(), None);
    }

    #[test]
    fn a_malformed_preview_is_refused_by_reason() {
        let config = smoke();
        let layout = PreviewLayout::new(&config);
        let truth = GroundTruth::default();
        let action = vec![0.0; layout.action_dim];
        let frame = vec![0u8; layout.frame_bytes];
        let payload = encode(&layout, &truth, &action, None, &frame);
        let good = Preview::header(&layout);
        let refuse = |h: PreviewHeader, p: &[u8]| Preview::decode(&h, p, &layout, 4).unwrap_err().reason();
        assert_eq!(refuse(PreviewHeader { format_version: 99, ..good }, &payload), 0);
        assert_eq!(refuse(good, &payload[1..]), 1);
        assert_eq!(refuse(PreviewHeader { actor_id: 4, ..good }, &payload), 3);
        let mut nan = payload.clone();
        nan[layout.truth_len()..][..4].copy_from_slice(&f32::NAN.to_ne_bytes());
        assert_eq!(refuse(good, &nan), 2);
        let bad_shape = GroundTruth { objects: [crate::ground_truth::ObjectTruth { shape_id: 99, ..Default::default() }; 2], ..truth };
        assert_eq!(refuse(good, &encode(&layout, &bad_shape, &action, None, &frame)), 4);
    }
}
