//! A tally of the curious policy's decisions by the kind of state they were made in, logged beside
//! the stage line. It answers what metrics.csv cannot: when play fades, does the self-model still
//! tell the candidates apart where an object is in view (σ's spread, and how many candidates
//! π ∝ exp(β σ) effectively chose among), or has it gone flat there (issue 15, item 6)?

use model::Decision;
use protocol::GroundTruth;

/// Where a decision was made, from the ground truth of o_t.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateKind {
    /// An object is actionable: in view and within δ of the agent.
    Play,
    /// An object is in view but farther than δ.
    ObjectInView,
    /// No object in view.
    NoObject,
}

impl StateKind {
    pub fn of(truth: &GroundTruth) -> StateKind {
        if truth.is_play_state() {
            StateKind::Play
        } else if truth.n_in_view >= 1 {
            StateKind::ObjectInView
        } else {
            StateKind::NoObject
        }
    }

    const ALL: [StateKind; 3] = [StateKind::Play, StateKind::ObjectInView, StateKind::NoObject];
}

#[derive(Debug, Default, Clone, Copy)]
struct Sums {
    n: u64,
    sigma: f64,
    spread: f64,
    effective: f64,
    /// σ of the chosen candidate above the mean: how much the choice exploited the spread.
    chosen_above_mean: f64,
}

/// The means since the last `take`, for each kind of state.
#[derive(Debug, Default)]
pub struct Decisions {
    sums: [Sums; 3],
}

/// Means over the decisions of one kind of state (None when there were none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Means {
    pub n: u64,
    pub sigma: f64,
    pub spread: f64,
    pub effective_candidates: f64,
    pub chosen_above_mean: f64,
}

impl Decisions {
    /// Count one decision; one with a non-finite σ (a self-model gone NaN, acted on uniformly)
    /// would poison the means and is left out.
    pub fn record(&mut self, kind: StateKind, d: &Decision) {
        if !(d.sigma_mean.is_finite() && d.sigma_spread.is_finite()) {
            return;
        }
        let s = &mut self.sums[kind as usize];
        s.n += 1;
        s.sigma += d.sigma_mean;
        s.spread += d.sigma_spread;
        s.effective += d.effective_candidates;
        s.chosen_above_mean += d.sigma_chosen - d.sigma_mean;
    }

    /// The means by kind of state, and start counting afresh.
    pub fn take(&mut self) -> [(StateKind, Option<Means>); 3] {
        let sums = std::mem::take(&mut self.sums);
        StateKind::ALL.map(|kind| {
            let s = sums[kind as usize];
            let n = s.n as f64;
            (kind, (s.n > 0).then(|| Means {
                n: s.n,
                sigma: s.sigma / n,
                spread: s.spread / n,
                effective_candidates: s.effective / n,
                chosen_above_mean: s.chosen_above_mean / n,
            }))
        })
    }

    /// One log line of the means since the last line (nothing when the policy made no decision,
    /// as under RP), then start counting afresh.
    pub fn log(&mut self, id: u32, policy_version: u64) {
        let [(_, play), (_, view), (_, none)] = self.take();
        if play.is_none() && view.is_none() && none.is_none() {
            return;
        }
        let r = |x: f64| (x * 1000.0).round() / 1000.0;
        let f = |m: Option<Means>| m.map_or((0, f64::NAN, f64::NAN, f64::NAN, f64::NAN), |m| {
            (m.n, r(m.sigma), r(m.spread), r(m.effective_candidates), r(m.chosen_above_mean))
        });
        let (play, view, none) = (f(play), f(view), f(none));
        tracing::info!(
            id, policy_version,
            play_n = play.0, play_sigma = play.1, play_spread = play.2, play_effective = play.3, play_chosen_gain = play.4,
            view_n = view.0, view_sigma = view.1, view_spread = view.2, view_effective = view.3, view_chosen_gain = view.4,
            none_n = none.0, none_sigma = none.1, none_spread = none.2, none_effective = none.3, none_chosen_gain = none.4,
            "policy decisions by state: mean σ, its spread over the candidates, effective candidates exp H(π)"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decision(sigma_mean: f64, spread: f64, effective: f64) -> Decision {
        Decision { sigma_chosen: sigma_mean + 0.5, sigma_mean, sigma_spread: spread, effective_candidates: effective }
    }

    #[test]
    fn means_are_kept_apart_by_kind_of_state_and_start_afresh() {
        let mut d = Decisions::default();
        d.record(StateKind::Play, &decision(10.0, 3.0, 20.0));
        d.record(StateKind::Play, &decision(12.0, 1.0, 40.0));
        d.record(StateKind::NoObject, &decision(1.0, 0.2, 900.0));
        d.record(StateKind::NoObject, &decision(f64::NAN, f64::NAN, 1000.0));
        let [(k0, play), (k1, view), (k2, none)] = d.take();
        assert_eq!((k0, k1, k2), (StateKind::Play, StateKind::ObjectInView, StateKind::NoObject));
        assert_eq!(play, Some(Means { n: 2, sigma: 11.0, spread: 2.0, effective_candidates: 30.0, chosen_above_mean: 0.5 }));
        assert_eq!(view, None);
        assert_eq!(none.map(|m| (m.n, m.effective_candidates)), Some((1, 900.0)), "the NaN decision is left out");
        assert!(d.take().iter().all(|(_, m)| m.is_none()), "take starts afresh");
    }

    #[test]
    fn the_kind_of_state_follows_the_ground_truth() {
        let mut truth = GroundTruth::default();
        assert_eq!(StateKind::of(&truth), StateKind::NoObject);
        truth.n_in_view = 1;
        assert_eq!(StateKind::of(&truth), StateKind::ObjectInView);
        truth.n_actionable = 1;
        assert_eq!(StateKind::of(&truth), StateKind::Play);
    }
}
