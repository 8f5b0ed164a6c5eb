//! What one shape's playroom still owes each set, and the examples it has given so far.

use protocol::config::EvaluationConfig;
use protocol::dataset::SPLITS;

use super::example::{Frame, IdExample};

/// The sets, with presence split by label so each half can be filled on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bin {
    IdEasy = 0,
    IdHard,
    /// Presence, label 0: not a single pixel of the object shows.
    Absent,
    /// Presence, label 1: the object is in view.
    Present,
    Localization,
    Recognition,
}

const BINS: usize = 6;

/// Shape `shape`'s share of `n` examples spread evenly over 16 shapes (the first `n % 16` shapes
/// take one more).
pub fn shape_share(n: usize, shape: usize) -> usize {
    let shapes = crate::playroom::N_SHAPES;
    n / shapes + usize::from(shape < n % shapes)
}

/// Transfer split sizes in split order.
pub fn split_sizes(e: &EvaluationConfig) -> [usize; 3] {
    [e.transfer_train, e.transfer_val, e.transfer_test]
}

/// Presence examples of a split of `n`: (absent, present); the present half rounds down.
pub fn presence_halves(n: usize) -> (usize, usize) {
    (n - n / 2, n / 2)
}

/// Examples of one shape, per bin, in the order they were drawn.
#[derive(Debug, Default)]
pub struct Collected {
    pub id_easy: Vec<IdExample>,
    pub id_hard: Vec<IdExample>,
    pub absent: Vec<Frame>,
    pub present: Vec<Frame>,
    pub localization: Vec<Frame>,
    pub recognition: Vec<Frame>,
}

/// Fills one shape's quotas from the frames and windows its rollout offers.
#[derive(Debug)]
pub struct Collector {
    need: [usize; BINS],
    stride: u64,
    /// Episode step of each bin's last accepted example.
    last: [Option<u64>; BINS],
    pub collected: Collected,
}

impl Collector {
    pub fn new(e: &EvaluationConfig, shape: usize) -> Collector {
        let splits = split_sizes(e);
        let over_splits = |f: &dyn Fn(usize) -> usize| splits.iter().map(|&n| shape_share(f(n), shape)).sum::<usize>();
        debug_assert_eq!(splits.len(), SPLITS.len());
        let need = [
            shape_share(e.val_easy, shape),
            shape_share(e.val_hard, shape),
            over_splits(&|n| presence_halves(n).0),
            over_splits(&|n| presence_halves(n).1),
            over_splits(&|n| n),
            over_splits(&|n| n),
        ];
        Collector { need, stride: e.dataset_stride.max(1), last: [None; BINS], collected: Collected::default() }
    }

    /// Examples still owed, over all bins.
    pub fn remaining(&self) -> usize {
        self.need.iter().sum()
    }

    pub fn done(&self) -> bool {
        self.remaining() == 0
    }

    /// The next episode should start near the object: a near-start set is owed and either no
    /// plain-start set is, or it is a near turn (episodes alternate while both are owed).
    pub fn wants_near(&self, episode: u64) -> bool {
        let near = self.need[Bin::IdHard as usize] + self.need[Bin::Localization as usize] + self.need[Bin::Recognition as usize];
        let plain = self.need[Bin::IdEasy as usize] + self.need[Bin::Absent as usize] + self.need[Bin::Present as usize];
        near > 0 && (plain == 0 || episode % 2 == 1)
    }

    /// A new episode: strides count from its start.
    pub fn start_episode(&mut self) {
        self.last = [None; BINS];
    }

    /// Offer the newest frame (and the window ending at it, if the scene has one) at `step` of an
    /// episode. Easy windows and presence frames are taken from plain starts only, so their
    /// distribution is the random policy's own; play-state examples from either start.
    pub fn offer(&mut self, step: u64, near: bool, frame: &Frame, window: Option<IdExample>) {
        if let Some(w) = window {
            if w.is_hard() {
                if self.take(Bin::IdHard, step) {
                    self.collected.id_hard.push(w);
                }
            } else if !near && self.take(Bin::IdEasy, step) {
                self.collected.id_easy.push(w);
            }
        }
        let object = &frame.truth.objects[0];
        if !near {
            if frame.truth.n_in_view >= 1 && self.take(Bin::Present, step) {
                self.collected.present.push(frame.clone());
            } else if object.visible_pixels == 0 && self.take(Bin::Absent, step) {
                self.collected.absent.push(frame.clone());
            }
        }
        if frame.truth.is_play_state() {
            // Whichever of the two play-state sets owes more gets the frame.
            let bin = if self.need[Bin::Recognition as usize] > self.need[Bin::Localization as usize] {
                Bin::Recognition
            } else {
                Bin::Localization
            };
            if self.take(bin, step) {
                match bin {
                    Bin::Localization => self.collected.localization.push(frame.clone()),
                    _ => self.collected.recognition.push(frame.clone()),
                }
            }
        }
    }

    /// Claim one example for `bin` at `step` if it is owed and its stride has passed.
    fn take(&mut self, bin: Bin, step: u64) -> bool {
        let i = bin as usize;
        let ready = self.last[i].is_none_or(|l| step >= l + self.stride);
        if self.need[i] > 0 && ready {
            self.need[i] -= 1;
            self.last[i] = Some(step);
            true
        } else {
            false
        }
    }
}
