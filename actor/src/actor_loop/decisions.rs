//! A tally of the curious policy's decisions by the kind of state they were made in, logged beside
//! the stage line. It answers what metrics.csv cannot: when play fades, does the self-model still
//! tell the candidates apart where an object is in view (σ's spread, and how many candidates
//! π ∝ exp(β σ) effectively chose among), or has it gone flat there? And which actions does it
//! rate high: in play, does it choose gentler pushes than the candidates offer (a full push sends
//! the object out of reach); with an object in view, does it rate moves towards it above moves away?

use model::{Decision, Scored};
use protocol::GroundTruth;
use protocol::config::PlayroomConfig;
use protocol::wire::ActionLayout;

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
    /// Decisions with an object pushable (slot 0 filled): |f| of the chosen push and the mean |f|
    /// of the candidates, in units of f_max (0 to √3).
    push_n: u64,
    push_chosen: f64,
    push_candidates: f64,
    /// Decisions with an object in view whose candidates include moves towards it and away from
    /// it: mean σ of the moves that bring the agent nearer minus that of those that take it away.
    toward_n: u64,
    toward_minus_away: f64,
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
    /// Mean |f| (units of f_max) of the chosen push and of the candidates' (None without a push).
    pub push: Option<(f64, f64)>,
    /// Mean σ towards the object in view minus away from it (None without an object in view).
    pub toward_minus_away: Option<f64>,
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

    /// `record`, and which candidates the self-model rated high in the state `truth` (o_t) where
    /// `chosen` was taken.
    pub fn record_scored(&mut self, cfg: &PlayroomConfig, truth: &GroundTruth, scored: &Scored, chosen: &[f32]) {
        let d = &scored.decision;
        if !(d.sigma_mean.is_finite() && d.sigma_spread.is_finite()) {
            return;
        }
        let kind = StateKind::of(truth);
        self.record(kind, d);
        let s = &mut self.sums[kind as usize];
        if truth.n_actionable >= 1 {
            let k = scored.sigma.len();
            let candidates = (0..k).map(|j| push_size(scored.candidate(j))).sum::<f64>() / k as f64;
            s.push_n += 1;
            s.push_chosen += push_size(chosen);
            s.push_candidates += candidates;
        }
        if let Some(gap) = toward_minus_away(cfg, truth, scored) {
            s.toward_n += 1;
            s.toward_minus_away += gap;
        }
    }

    /// The means by kind of state, and start counting afresh.
    pub fn take(&mut self) -> [(StateKind, Option<Means>); 3] {
        let sums = std::mem::take(&mut self.sums);
        StateKind::ALL.map(|kind| {
            let s = sums[kind as usize];
            let n = s.n as f64;
            (
                kind,
                (s.n > 0).then(|| Means {
                    n: s.n,
                    sigma: s.sigma / n,
                    spread: s.spread / n,
                    effective_candidates: s.effective / n,
                    chosen_above_mean: s.chosen_above_mean / n,
                    push: (s.push_n > 0).then(|| (s.push_chosen / s.push_n as f64, s.push_candidates / s.push_n as f64)),
                    toward_minus_away: (s.toward_n > 0).then(|| s.toward_minus_away / s.toward_n as f64),
                }),
            )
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
        let f = |m: Option<Means>| {
            m.map_or((0, f64::NAN, f64::NAN, f64::NAN, f64::NAN), |m| {
                (m.n, r(m.sigma), r(m.spread), r(m.effective_candidates), r(m.chosen_above_mean))
            })
        };
        let push = play.and_then(|m| m.push).map_or((f64::NAN, f64::NAN), |(c, k)| (r(c), r(k)));
        let toward = |m: Option<Means>| m.and_then(|m| m.toward_minus_away).map_or(f64::NAN, r);
        let (play_toward, view_toward) = (toward(play), toward(view));
        let (play, view, none) = (f(play), f(view), f(none));
        tracing::info!(
            id,
            policy_version,
            play_n = play.0,
            play_sigma = play.1,
            play_spread = play.2,
            play_effective = play.3,
            play_chosen_gain = play.4,
            view_n = view.0,
            view_sigma = view.1,
            view_spread = view.2,
            view_effective = view.3,
            view_chosen_gain = view.4,
            none_n = none.0,
            none_sigma = none.1,
            none_spread = none.2,
            none_effective = none.3,
            none_chosen_gain = none.4,
            play_push_chosen = push.0,
            play_push_candidates = push.1,
            play_toward = play_toward,
            view_toward = view_toward,
            "policy decisions by state: mean σ, its spread over the candidates, effective candidates exp H(π)"
        );
    }
}

/// |f| of slot 0's push in units of f_max (its three entries each in [−1, 1]).
fn push_size(action: &[f32]) -> f64 {
    let f = &action[ActionLayout::slot(0)][ActionLayout::FORCE];
    f.iter().map(|&x| f64::from(x).powi(2)).sum::<f64>().sqrt()
}

/// Mean σ of the candidates whose ego-motion brings the agent nearer the nearest object in view
/// minus that of the candidates that take it farther, after one step (turn, then drive, as
/// `Agent::advance` does; walls ignored). None without an object in view, or when every candidate
/// goes one way.
fn toward_minus_away(cfg: &PlayroomConfig, truth: &GroundTruth, scored: &Scored) -> Option<f64> {
    let n = truth.n_objects as usize;
    let target = (0..n)
        .filter(|&i| truth.objects[i].in_view == 1)
        .min_by(|&a, &b| truth.objects[a].distance.total_cmp(&truth.objects[b].distance))?;
    let [x, z] = truth.agent_position;
    let p = truth.objects[target].position;
    let distance = |x: f32, z: f32| ((p[0] - x).powi(2) + (p[2] - z).powi(2)).sqrt();
    let now = distance(x, z);
    let (v, omega, dt) = (cfg.v_max, cfg.omega_max_deg.to_radians(), cfg.step_seconds);
    let (mut toward, mut away) = ((0.0, 0u32), (0.0, 0u32));
    for (k, &sigma) in scored.sigma.iter().enumerate() {
        let a = scored.candidate(k);
        let yaw = truth.agent_yaw + a[ActionLayout::YAW] * omega * dt;
        let step = a[ActionLayout::FORWARD] * v * dt;
        let change = distance(x - yaw.sin() * step, z - yaw.cos() * step) - now;
        let side = if change < 0.0 { &mut toward } else { &mut away };
        side.0 += f64::from(sigma);
        side.1 += 1;
    }
    (toward.1 > 0 && away.1 > 0).then(|| toward.0 / f64::from(toward.1) - away.0 / f64::from(away.1))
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
        assert_eq!(
            play,
            Some(Means {
                n: 2,
                sigma: 11.0,
                spread: 2.0,
                effective_candidates: 30.0,
                chosen_above_mean: 0.5,
                push: None,
                toward_minus_away: None
            })
        );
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

    fn scored(candidates: &[[f32; 8]], sigma: &[f32]) -> Scored {
        Scored {
            decision: Decision::new(sigma, 5.0, 0),
            candidates: candidates.iter().flatten().copied().collect(),
            sigma: sigma.to_vec(),
            action_dim: 8,
        }
    }

    #[test]
    fn the_self_models_preferences_are_read_from_its_candidates() {
        let cfg = protocol::testing::profile("cpu", &[]).playroom;
        // The agent at the origin facing −z, the object 1.5 m ahead: in view and actionable.
        let mut truth = GroundTruth { n_objects: 1, n_in_view: 1, n_actionable: 1, ..Default::default() };
        truth.objects[0].in_view = 1;
        truth.objects[0].actionable = 1;
        truth.objects[0].distance = 1.5;
        truth.objects[0].position = [0.0, 0.2, -1.5];
        let forward_gentle = [1.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0];
        let back_hard = [-1.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0];
        let s = scored(&[forward_gentle, back_hard], &[30.0, 10.0]);
        let mut d = Decisions::default();
        d.record_scored(&cfg, &truth, &s, &forward_gentle);
        let [(_, play), _, _] = d.take();
        let play = play.unwrap();
        let (chosen, candidates) = play.push.unwrap();
        assert!((chosen - 0.1).abs() < 1e-6 && (candidates - (0.1 + 3f64.sqrt()) / 2.0).abs() < 1e-6, "{play:?}");
        assert_eq!(play.toward_minus_away, Some(20.0), "forward is towards the object");

        // Out of reach and out of view: no push, and no object to move towards.
        truth.n_actionable = 0;
        truth.objects[0].actionable = 0;
        truth.n_in_view = 0;
        truth.objects[0].in_view = 0;
        d.record_scored(&cfg, &truth, &s, &back_hard);
        let [_, _, (_, none)] = d.take();
        let none = none.unwrap();
        assert_eq!((none.n, none.push, none.toward_minus_away), (1, None, None));
    }
}
