//! What travels over zenoh: one iceoryx2 sample as `MAGIC | header | payload`, the header being the
//! same `#[repr(C)]` struct the local services carry. A bridge checks every message it receives
//! the way the local receiver would (format version, section lengths, actor id) before it publishes
//! it, so a message another host would refuse is refused, counted and never forwarded.

use bytemuck::Pod;
use protocol::wire::{FORMAT_VERSION, ProgressHeader, SliceError, SliceHeader, SliceLayout, WeightsHeader};

/// First bytes of every bridge message; a bump means an incompatible envelope.
pub const MAGIC: [u8; 4] = *b"PRB1";

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvelopeError {
    #[error("not a Playroom bridge message (first bytes {0:?})")]
    Magic(Vec<u8>),
    #[error("a {got}-byte message is shorter than its {need}-byte header")]
    Short { got: usize, need: usize },
    #[error("format version {got}, this host speaks {expected}")]
    FormatVersion { got: u32, expected: u32 },
    #[error(transparent)]
    Slice(#[from] SliceError),
    #[error("progress payload of {got} bytes, expected {expected} ({actors} actors × 2 u64)")]
    Progress { got: usize, expected: usize, actors: usize },
    #[error("empty weights payload")]
    EmptyWeights,
}

/// `MAGIC | header | payload` in one buffer.
pub fn encode<H: Pod>(header: &H, payload: &[u8]) -> Vec<u8> {
    let header = bytemuck::bytes_of(header);
    let mut out = Vec::with_capacity(MAGIC.len() + header.len() + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(header);
    out.extend_from_slice(payload);
    out
}

/// The header (copied out: zenoh buffers carry no alignment promise) and the payload bytes.
pub fn split<H: Pod>(bytes: &[u8]) -> Result<(H, &[u8]), EnvelopeError> {
    let need = MAGIC.len() + size_of::<H>();
    if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
        return Err(EnvelopeError::Magic(bytes[..bytes.len().min(MAGIC.len())].to_vec()));
    }
    if bytes.len() < need {
        return Err(EnvelopeError::Short { got: bytes.len(), need });
    }
    Ok((bytemuck::pod_read_unaligned(&bytes[MAGIC.len()..need]), &bytes[need..]))
}

/// A history slice, checked as the learner checks it (everything but the payload's values, which
/// the learner still checks when it decodes).
pub fn open_slice<'a>(bytes: &'a [u8], layout: &SliceLayout, max_actors: usize) -> Result<(SliceHeader, &'a [u8]), EnvelopeError> {
    let (header, payload) = split::<SliceHeader>(bytes)?;
    header.check(payload.len(), layout, max_actors)?;
    Ok((header, payload))
}

/// A weight broadcast; the safetensors bytes are checked by each actor when it loads them.
pub fn open_weights(bytes: &[u8]) -> Result<(WeightsHeader, &[u8]), EnvelopeError> {
    let (header, payload) = split::<WeightsHeader>(bytes)?;
    version(header.format_version)?;
    if payload.is_empty() {
        return Err(EnvelopeError::EmptyWeights);
    }
    Ok((header, payload))
}

/// A progress notice: per actor id, (incarnation, contributions consumed).
pub fn open_progress(bytes: &[u8], max_actors: usize) -> Result<(ProgressHeader, Vec<u64>), EnvelopeError> {
    let (header, payload) = split::<ProgressHeader>(bytes)?;
    version(header.format_version)?;
    let expected = protocol::wire::credits::payload_len(max_actors) * size_of::<u64>();
    if payload.len() != expected {
        return Err(EnvelopeError::Progress { got: payload.len(), expected, actors: max_actors });
    }
    Ok((header, payload.chunks_exact(8).map(|c| u64::from_ne_bytes(c.try_into().expect("8 bytes"))).collect()))
}

fn version(got: u32) -> Result<(), EnvelopeError> {
    if got == FORMAT_VERSION { Ok(()) } else { Err(EnvelopeError::FormatVersion { got, expected: FORMAT_VERSION }) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout() -> SliceLayout {
        SliceLayout { frame_bytes: 8 * 8 * 3, action_dim: 8, horizon: 5 }
    }

    fn slice() -> (SliceHeader, Vec<u8>) {
        let layout = layout();
        let header = SliceHeader { actor_id: 3, incarnation: 7, ..layout.header() };
        (header, (0..layout.payload_len()).map(|i| i as u8).collect())
    }

    #[test]
    fn a_slice_survives_the_round_trip() {
        let (header, payload) = slice();
        let bytes = encode(&header, &payload);
        let (h, p) = open_slice(&bytes, &layout(), 64).unwrap();
        assert_eq!((h, p), (header, &payload[..]));
    }

    #[test]
    fn what_the_learner_would_refuse_is_refused() {
        let (header, payload) = slice();
        let old = SliceHeader { format_version: FORMAT_VERSION + 1, ..header };
        assert!(matches!(open_slice(&encode(&old, &payload), &layout(), 64), Err(EnvelopeError::Slice(SliceError::FormatVersion { .. }))));
        let short = &payload[..payload.len() - 1];
        assert!(matches!(open_slice(&encode(&header, short), &layout(), 64), Err(EnvelopeError::Slice(SliceError::Length { .. }))));
        let other = SliceLayout { horizon: 4, ..layout() };
        assert!(open_slice(&encode(&header, &payload), &other, 64).is_err(), "another host's layout");
        assert!(matches!(open_slice(&encode(&header, &payload), &layout(), 3), Err(EnvelopeError::Slice(SliceError::ActorId { .. }))));
        let bytes = encode(&header, &payload);
        assert!(matches!(open_slice(&bytes[..10], &layout(), 64), Err(EnvelopeError::Short { .. })));
        assert!(matches!(open_slice(b"GET / HTTP/1.1", &layout(), 64), Err(EnvelopeError::Magic(_))));
    }

    #[test]
    fn progress_and_weights_are_checked() {
        let header = ProgressHeader { format_version: FORMAT_VERSION, _pad: 0, policy_version: 9, learner_incarnation: 1 };
        let credits: Vec<u64> = (0..8).collect();
        let (h, c) = open_progress(&encode(&header, bytemuck::cast_slice(&credits)), 4).unwrap();
        assert_eq!((h, c), (header, credits.clone()));
        assert!(matches!(open_progress(&encode(&header, bytemuck::cast_slice(&credits)), 5), Err(EnvelopeError::Progress { .. })));
        let w = WeightsHeader { format_version: FORMAT_VERSION, _pad: 0, policy_version: 9, learner_incarnation: 1 };
        assert_eq!(open_weights(&encode(&w, b"st")).unwrap(), (w, &b"st"[..]));
        assert_eq!(open_weights(&encode(&w, b"")), Err(EnvelopeError::EmptyWeights));
        let bad = WeightsHeader { format_version: 0, ..w };
        assert!(matches!(open_weights(&encode(&bad, b"st")), Err(EnvelopeError::FormatVersion { .. })));
    }
}
