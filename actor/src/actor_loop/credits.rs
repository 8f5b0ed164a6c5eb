//! The actor's side of the credit protocol (backpressure): an actor may have at most
//! `transport.max_in_flight` contributions that the learner has not yet counted as done. The
//! learner's `progress` notices carry, per actor id, the incarnation it serves and how many of its
//! contributions are done (`protocol::wire::credits`); this file keeps where the actor stands.

use std::time::Instant;

use protocol::wire::credits;

/// Where the actor stands with the learner's credits.
#[derive(Debug, Default)]
pub(super) struct Credits {
    /// The learner incarnation the counts below are from.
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

impl Credits {
    /// Take in one progress notice of learner incarnation `learner`, for actor `id` of process
    /// `incarnation`, which has published `contributions` so far. Every notice counts, not only
    /// the last received: with two publishers the last to arrive is not the newest, and within one
    /// learner the count only grows.
    pub fn notice(&mut self, learner: u64, payload: &[u64], id: u32, incarnation: u64, contributions: u64) {
        if learner != self.learner {
            // A new learner: whatever the old one had not consumed died with it.
            *self = Credits { learner, offset: contributions, consumed: 0, changed: Some(Instant::now()) };
        }
        let Some(slot) = credits::decode(payload, id) else { return };
        // More done than we ever sent would free every credit at once: not from our learner.
        if slot.incarnation == incarnation && slot.done > self.consumed && slot.done <= contributions {
            self.consumed = slot.done;
            self.changed = Some(Instant::now());
        }
    }

    /// Contributions published and not yet done or given up.
    pub fn in_flight(&self, contributions: u64) -> u64 {
        contributions.saturating_sub(self.offset.max(self.consumed))
    }

    /// When the learner's counts last moved (None before the first notice).
    pub fn changed(&self) -> Option<Instant> {
        self.changed
    }

    /// Give up every contribution in flight (after a long silence: lost between hosts).
    pub fn write_off(&mut self, contributions: u64) {
        self.offset = contributions;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::wire::credits::{Credit, encode};

    fn payload(slot1: Credit) -> Vec<u64> {
        encode([Credit::default(), slot1])
    }

    #[test]
    fn only_our_incarnations_plausible_counts_free_credits() {
        let (learner, me) = (0x1ea, 0xac7);
        let mut c = Credits::default();
        c.notice(learner, &payload(Credit { incarnation: me, done: 0 }), 1, me, 4);
        assert_eq!(c.in_flight(4), 0, "a new learner gives up what its predecessor held");
        c.notice(learner, &payload(Credit { incarnation: me, done: 0 }), 1, me, 7);
        assert_eq!(c.in_flight(7), 3);
        c.notice(learner, &payload(Credit { incarnation: me, done: 6 }), 1, me, 7);
        assert_eq!(c.in_flight(7), 1);
        c.notice(learner, &payload(Credit { incarnation: 0xbad, done: 7 }), 1, me, 7);
        assert_eq!(c.in_flight(7), 1, "another process's count frees nothing");
        c.notice(learner, &payload(Credit { incarnation: me, done: 99 }), 1, me, 7);
        assert_eq!(c.in_flight(7), 1, "more done than ever sent is not from our learner");
        c.notice(learner, &payload(Credit { incarnation: me, done: 5 }), 1, me, 7);
        assert_eq!(c.in_flight(7), 1, "a straggler's lower count moves nothing back");
        c.write_off(7);
        assert_eq!(c.in_flight(7), 0);
    }
}
