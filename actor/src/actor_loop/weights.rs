//! Which broadcast weights an actor takes: versions move forward within one learner incarnation,
//! and a new incarnation (a learner resumed from a checkpoint) is followed wherever it starts.

use protocol::wire::WeightsHeader;

/// Weights the actor is acting with, and the broadcasts it refused.
#[derive(Debug, Default)]
pub(super) struct WeightsState {
    pub policy_version: Option<u64>,
    /// The incarnation of the learner that broadcast the weights in use (once `policy_version` is set).
    pub learner_incarnation: u64,
    /// Broadcast blobs refused: of another format version, unreadable, or weights that do not fit
    /// this model or hold NaN/inf. Each left the weights in use as they were.
    pub refused: u64,
}

impl WeightsState {
    /// Whether weights broadcast with `header` should replace those in use: the first weights, any
    /// from another learner incarnation (a learner resumed from a checkpoint restarts at its older
    /// version, and its predecessor's versions mean nothing to it), or a higher version from the
    /// same incarnation. Anything else is a replay or a straggler and must not move the actor back.
    /// Only weights actually taken are recorded here, so a refused blob's version, however high,
    /// never blocks the good ones after it.
    pub fn should_take(&self, header: &WeightsHeader) -> bool {
        match self.policy_version {
            None => true,
            Some(in_use) => header.learner_incarnation != self.learner_incarnation || header.policy_version > in_use,
        }
    }

    /// Record that the weights broadcast with `header` are now in use.
    pub fn taken(&mut self, header: &WeightsHeader) {
        self.policy_version = Some(header.policy_version);
        self.learner_incarnation = header.learner_incarnation;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::wire::FORMAT_VERSION;

    fn header(learner_incarnation: u64, policy_version: u64) -> WeightsHeader {
        WeightsHeader { format_version: FORMAT_VERSION, _pad: 0, policy_version, learner_incarnation }
    }

    /// Take `h` if the rule says so, as `take_newest_weights` does for blobs that load.
    fn offer(state: &mut WeightsState, h: WeightsHeader) -> bool {
        let take = state.should_take(&h);
        if take {
            state.taken(&h);
        }
        take
    }

    #[test]
    fn weights_versions_only_move_forward_within_one_learner_incarnation() {
        let (a, b) = (0xa11ce, 0xb0b);
        let mut state = WeightsState::default();
        assert!(offer(&mut state, header(a, 5)), "the first weights are taken, whatever their version");
        assert!(!offer(&mut state, header(a, 5)), "the same version again (a history replay)");
        assert!(!offer(&mut state, header(a, 3)), "an older version of the same learner");
        assert!(offer(&mut state, header(a, 6)), "a newer version of the same learner");
        assert_eq!(state.policy_version, Some(6));

        // A learner resumed from a checkpoint comes back at an older version, as a new incarnation.
        assert!(offer(&mut state, header(b, 2)), "a new learner incarnation, at an older version");
        assert_eq!((state.policy_version, state.learner_incarnation), (Some(2), b));
        assert!(!offer(&mut state, header(b, 1)), "an older version of the new learner");

        // A refused blob (it did not load) is never recorded: its high version blocks nothing.
        assert!(state.should_take(&header(b, 1_000_000)));
        assert!(offer(&mut state, header(b, 3)), "the next good version after a refused one");
        assert_eq!(state.policy_version, Some(3));
    }
}
