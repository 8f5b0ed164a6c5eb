use super::*;

fn smoke() -> Config {
    crate::testing::smoke(&[])
}

fn slice(layout: &SliceLayout) -> HistorySlice {
    let mut truth = [GroundTruth::default(); SLICE_FRAMES];
    truth[1].n_actionable = 1;
    truth[2].mean_distance = 1.5;
    HistorySlice {
        header: SliceHeader { actor_id: 3, step: 77, policy_version: 9, ..layout.header() },
        actions: (0..SLICE_ACTIONS * layout.action_dim).map(|i| i as f32 / 20.0 - 0.5).collect(),
        masked_actions: (0..SLICE_ACTIONS * layout.action_dim).map(|i| (i % 3) as f32 / 4.0).collect(),
        losses: (0..layout.horizon).map(|i| 0.1 * i as f32).collect(),
        truth,
        frames: (0..layout.frames_len()).map(|i| (i % 251) as u8).collect(),
    }
}

fn encode(s: &HistorySlice, layout: &SliceLayout) -> Vec<u8> {
    let mut buf = vec![0u8; layout.payload_len()];
    s.encode_into(layout, &mut buf);
    buf
}

#[test]
fn layout_follows_the_config() {
    let c = smoke();
    let l = SliceLayout::new(&c);
    assert_eq!(l.frame_bytes, 32 * 32 * 3);
    assert_eq!(l.action_dim, 8);
    assert_eq!(l.payload_len(), 2 * 2 * 8 * 4 + 5 * 4 + 3 * std::mem::size_of::<GroundTruth>() + 3 * 32 * 32 * 3);
}

#[test]
fn a_slice_round_trips() {
    let l = SliceLayout::new(&smoke());
    let s = slice(&l);
    let back = HistorySlice::decode(&s.header, &encode(&s, &l), &l, 16).unwrap();
    assert_eq!(back, s);
}

#[test]
fn wrong_format_version_is_refused() {
    let l = SliceLayout::new(&smoke());
    let mut s = slice(&l);
    s.header.format_version = FORMAT_VERSION + 1;
    let err = HistorySlice::decode(&s.header, &encode(&s, &l), &l, 16).unwrap_err();
    assert_eq!(err, SliceError::FormatVersion { got: FORMAT_VERSION + 1, expected: FORMAT_VERSION });
}

#[test]
fn wrong_lengths_are_refused() {
    let l = SliceLayout::new(&smoke());
    let s = slice(&l);
    let payload = encode(&s, &l);
    let mut h = s.header;
    h.losses_len += 4;
    assert!(matches!(HistorySlice::decode(&h, &payload, &l, 16), Err(SliceError::Length { section: "losses", .. })));
    assert!(matches!(
        HistorySlice::decode(&s.header, &payload[..payload.len() - 1], &l, 16),
        Err(SliceError::Length { section: "payload", .. })
    ));
    // A slice from a process with another image size: the header says so and is refused.
    let other = SliceLayout { frame_bytes: 64 * 64 * 3, ..l };
    let s2 = slice(&other);
    assert!(matches!(HistorySlice::decode(&s2.header, &encode(&s2, &other), &l, 16), Err(SliceError::Length { section: "frames", .. })));
}

#[test]
fn non_finite_values_are_refused() {
    let l = SliceLayout::new(&smoke());
    for field in ["actions", "masked_actions", "losses", "truth"] {
        let mut s = slice(&l);
        match field {
            "actions" => s.actions[3] = f32::NAN,
            "masked_actions" => s.masked_actions[0] = f32::INFINITY,
            "losses" => s.losses[4] = f32::NEG_INFINITY,
            _ => s.truth[0].mean_distance = f32::NAN,
        }
        let err = HistorySlice::decode(&s.header, &encode(&s, &l), &l, 16).unwrap_err();
        assert_eq!(err, SliceError::NonFinite { section: field });
    }
}

#[test]
fn actor_ids_beyond_capacity_are_refused() {
    let l = SliceLayout::new(&smoke());
    let mut s = slice(&l);
    s.header.actor_id = 16;
    assert!(matches!(HistorySlice::decode(&s.header, &encode(&s, &l), &l, 16), Err(SliceError::ActorId { .. })));
}
