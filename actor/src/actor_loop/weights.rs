//! Which broadcast weights an actor takes: versions move forward within one learner incarnation,
//! and a new incarnation (a learner resumed from a checkpoint) is followed wherever it starts.
//! The learner's progress notices announce its policy_version: a blob of that incarnation further
//! ahead than [`AHEAD`] cannot be the learner's, and an actor that took one before any notice
//! came back to the announced versions.

use protocol::wire::WeightsHeader;

/// How far above the newest announced policy_version a broadcast may be: the learner broadcasts an
/// update's weights just before the notice that announces it, and an actor may read them in either
/// order (a handful, for notices that arrive late).
pub const AHEAD: u64 = 16;

/// What to do with a broadcast blob.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offer {
    Take,
    /// No newer than the weights in use (a replay or a straggler): not a fault.
    Ignore,
    /// A version the learner has not announced: refused and counted.
    Refuse(&'static str),
}

/// Weights the actor is acting with, and the broadcasts it refused.
#[derive(Debug, Default)]
pub(super) struct WeightsState {
    pub policy_version: Option<u64>,
    /// The incarnation of the learner that broadcast the weights in use (once `policy_version` is set).
    pub learner_incarnation: u64,
    /// Broadcast blobs refused: of another format version, unreadable, or weights that do not fit
    /// this model or hold NaN/inf. Each left the weights in use as they were.
    pub refused: u64,
    /// The newest (learner incarnation, policy_version) a progress notice announced.
    announced: Option<(u64, u64)>,
}

impl WeightsState {
    /// Whether weights broadcast with `header` should replace those in use: the first weights, any
    /// from another learner incarnation (a learner resumed from a checkpoint restarts at its older
    /// version, and its predecessor's versions mean nothing to it), or a higher version from the
    /// same incarnation — but never one more than [`AHEAD`] above what that incarnation announced.
    /// Anything else is a replay or a straggler and must not move the actor back, unless the
    /// weights in use are themselves beyond what was announced (taken before the first notice).
    /// Only weights actually taken are recorded here, so a refused blob's version, however high,
    /// never blocks the good ones after it.
    pub fn offer(&self, header: &WeightsHeader) -> Offer {
        let bound = self.announced.filter(|(learner, _)| *learner == header.learner_incarnation).map(|(_, v)| v.saturating_add(AHEAD));
        if bound.is_some_and(|b| header.policy_version > b) {
            return Offer::Refuse("a policy_version its learner has not announced");
        }
        let take = match self.policy_version {
            None => true,
            Some(in_use) => {
                header.learner_incarnation != self.learner_incarnation
                    || header.policy_version > in_use
                    || (self.learner_incarnation == header.learner_incarnation && bound.is_some_and(|b| in_use > b))
            }
        };
        if take { Offer::Take } else { Offer::Ignore }
    }

    /// A progress notice of learner incarnation `learner` at `policy_version`.
    pub fn announce(&mut self, learner: u64, policy_version: u64) {
        self.announced = match self.announced {
            Some((l, v)) if l == learner => Some((l, v.max(policy_version))),
            _ => Some((learner, policy_version)),
        };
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
        let take = state.offer(&h) == Offer::Take;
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
        assert_eq!(state.offer(&header(b, 1_000_000)), Offer::Take);
        assert!(offer(&mut state, header(b, 3)), "the next good version after a refused one");
        assert_eq!(state.policy_version, Some(3));
    }

    #[test]
    fn a_version_from_the_future_is_refused_and_the_announced_ones_win_back() {
        let (a, b) = (0xa11ce, 0xb0b);
        let mut state = WeightsState::default();
        // Before any notice a far-future blob under the learner's incarnation is taken...
        assert!(offer(&mut state, header(a, 1_000_000)));
        // ...and once the learner announces where it is, its own weights replace it.
        state.announce(a, 40);
        assert!(offer(&mut state, header(a, 41)), "back to the learner's weights");
        assert_eq!(state.policy_version, Some(41));
        assert_eq!(state.offer(&header(a, 1_000_000)), Offer::Refuse("a policy_version its learner has not announced"));
        assert_eq!(state.offer(&header(a, 40 + AHEAD)), Offer::Take, "a broadcast just ahead of its notice");
        assert_eq!(state.offer(&header(a, 41 + AHEAD)), Offer::Refuse("a policy_version its learner has not announced"));
        assert_eq!(state.offer(&header(a, 41)), Offer::Ignore, "a replay is not a fault");
        state.announce(a, 30);
        assert_eq!(state.offer(&header(a, 40 + AHEAD)), Offer::Take, "an older notice does not lower the bound");
        // A resumed learner (a new incarnation) is followed from its first notice on.
        state.announce(b, 7);
        assert!(offer(&mut state, header(b, 8)));
        assert_eq!(state.offer(&header(b, 8 + 1 + AHEAD)), Offer::Refuse("a policy_version its learner has not announced"));
    }
}
