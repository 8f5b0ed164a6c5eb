//! The play statistics every process counts the same way: an actor sums them over its steps and
//! reports them in each slice header, the learner totals them over actors for metrics.csv, and a
//! checkpoint keeps the totals across a restart. One type, so no field is copied by hand.

use serde::{Deserialize, Serialize};

use crate::GroundTruth;

use super::SliceHeader;

/// Cumulative counts since an actor started (in a header) or since the run started (totals).
#[derive(Debug, Default, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlayStats {
    pub env_steps: u64,
    /// Steps in a play state: at least one object actionable (in view and within reach).
    pub play_steps: u64,
    /// Steps with at least two objects actionable.
    pub play2_steps: u64,
    /// Sum over steps of the mean agent–object distance (metres).
    pub distance_sum: f64,
}

impl PlayStats {
    /// Count one env step that ended in `truth`.
    pub fn count(&mut self, truth: &GroundTruth) {
        self.env_steps += 1;
        self.play_steps += u64::from(truth.n_actionable >= 1);
        self.play2_steps += u64::from(truth.n_actionable >= 2);
        self.distance_sum += f64::from(truth.mean_distance);
    }

    /// The counts a slice header reports.
    pub fn of_header(h: &SliceHeader) -> PlayStats {
        PlayStats { env_steps: h.env_steps, play_steps: h.play_steps, play2_steps: h.play2_steps, distance_sum: h.distance_sum }
    }

    /// Write these counts into a slice header.
    pub fn into_header(self, h: SliceHeader) -> SliceHeader {
        SliceHeader {
            env_steps: self.env_steps,
            play_steps: self.play_steps,
            play2_steps: self.play2_steps,
            distance_sum: self.distance_sum,
            ..h
        }
    }

    /// What was counted since `earlier` (never negative).
    pub fn minus(&self, earlier: &PlayStats) -> PlayStats {
        PlayStats {
            env_steps: self.env_steps.saturating_sub(earlier.env_steps),
            play_steps: self.play_steps.saturating_sub(earlier.play_steps),
            play2_steps: self.play2_steps.saturating_sub(earlier.play2_steps),
            distance_sum: (self.distance_sum - earlier.distance_sum).max(0.0),
        }
    }

    pub fn add(&mut self, o: &PlayStats) {
        self.env_steps = self.env_steps.saturating_add(o.env_steps);
        self.play_steps = self.play_steps.saturating_add(o.play_steps);
        self.play2_steps = self.play2_steps.saturating_add(o.play2_steps);
        self.distance_sum += o.distance_sum;
    }

    /// Why these totals cannot be physical, if they cannot: more play steps than steps, or a mean
    /// agent–object distance beyond the room's diagonal `max_distance` (metres).
    pub fn impossible(&self, max_distance: f64) -> Option<&'static str> {
        if self.play_steps > self.env_steps || self.play2_steps > self.play_steps {
            return Some("more play steps than env steps");
        }
        if !(0.0..=self.env_steps as f64 * max_distance * (1.0 + 1e-9) + 1e-6).contains(&self.distance_sum) {
            return Some("a distance sum outside [0, env steps x room diagonal]");
        }
        None
    }

    /// Whether any count is below `earlier`'s: cumulative counts of one actor never go back.
    pub fn went_back_from(&self, earlier: &PlayStats) -> bool {
        self.env_steps < earlier.env_steps
            || self.play_steps < earlier.play_steps
            || self.play2_steps < earlier.play2_steps
            || self.distance_sum < earlier.distance_sum
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_survive_a_header_and_differences_never_go_negative() {
        let mut s = PlayStats::default();
        let truth = GroundTruth { n_actionable: 2, mean_distance: 1.5, ..Default::default() };
        s.count(&truth);
        s.count(&GroundTruth { mean_distance: 0.5, ..Default::default() });
        assert_eq!(s, PlayStats { env_steps: 2, play_steps: 1, play2_steps: 1, distance_sum: 2.0 });
        assert_eq!(PlayStats::of_header(&s.into_header(SliceHeader::default())), s);
        let later = PlayStats { env_steps: 5, ..s };
        assert_eq!(later.minus(&s), PlayStats { env_steps: 3, ..Default::default() });
        assert_eq!(s.minus(&later).env_steps, 0);
        assert!(s.went_back_from(&later) && !later.went_back_from(&s));
        assert_eq!(s.impossible(1.5), None);
        assert!(PlayStats { play_steps: 3, ..s }.impossible(1.5).is_some());
        assert!(s.impossible(0.9).is_some(), "a mean distance of 1 m in a room whose diagonal is 0.9 m");
        assert!(PlayStats { distance_sum: f64::NAN, ..s }.impossible(1.5).is_some());
    }
}
