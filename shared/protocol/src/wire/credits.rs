//! The credits payload of the `progress` service (learner → actors): the one place that spells
//! its layout. Per actor id, in id order, two `u64`: the incarnation the learner serves in that
//! slot (0: none) and how many of that incarnation's contributions are done — consumed, or skipped
//! because a later one was consumed — by the actor's own numbering. The learner encodes it
//! (`Batcher::credits`), actors decode their own slot, the transport and the bridge size it.

/// One actor slot of the payload.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Credit {
    /// The actor process the learner counts for (the slice header's incarnation).
    pub incarnation: u64,
    /// Contributions of that incarnation done.
    pub done: u64,
}

/// `u64` words per actor slot.
const WORDS: usize = 2;

/// Payload length in `u64` words for a run of `max_actors` actors.
pub const fn payload_len(max_actors: usize) -> usize {
    WORDS * max_actors
}

/// The payload for these slots, one per actor id in id order.
pub fn encode(credits: impl IntoIterator<Item = Credit>) -> Vec<u64> {
    credits.into_iter().flat_map(|c| [c.incarnation, c.done]).collect()
}

/// Actor `id`'s slot, if the payload has one.
pub fn decode(payload: &[u64], id: u32) -> Option<Credit> {
    let i = WORDS * id as usize;
    match payload.get(i..i + WORDS)? {
        &[incarnation, done] => Some(Credit { incarnation, done }),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_slot_decodes_to_what_was_encoded_and_none_beyond() {
        let slots = [Credit { incarnation: 7, done: 3 }, Credit::default(), Credit { incarnation: 9, done: 1 }];
        let payload = encode(slots);
        assert_eq!(payload.len(), payload_len(3));
        for (id, slot) in slots.iter().enumerate() {
            assert_eq!(decode(&payload, id as u32), Some(*slot));
        }
        assert_eq!(decode(&payload, 3), None);
        assert_eq!(decode(&payload[..5], 2), None, "a short payload has no slot 2");
    }
}
