//! Time to object attention: how long a curious agent takes to start playing. From metrics.csv
//! alone, so every committed run gets it: the end of the first window of [`WINDOW`] updates whose
//! mean play-state share is at least [`THRESHOLD`] (a random policy plays 0.2–0.6% of the time
//! at the paper's push scale), in updates and in learner minutes, and whether every later window
//! stayed above it. Short windows mislead: a run once played 13% for 500 updates at minute 15 and
//! fell back to 1–3%.
//!
//! Where a random policy plays 5% or more (gentler pushes), a fixed threshold means nothing, so a
//! curious run with a random twin (same seed) is also measured against it ([`against_twin`]): the
//! first window at [`TWIN_RATIO`] × the twin's mean share, and the fade — the lowest window wholly
//! after attention over the mean share after it (play holds: ≥ 0.5).

use serde::Serialize;

/// Updates per window.
pub const WINDOW: u64 = 2000;
/// Mean play-state share a window must reach.
pub const THRESHOLD: f64 = 0.05;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Attention {
    /// The update that ends the first window at or above the threshold.
    pub updates: u64,
    /// Learner minutes from the start of the run to that update (summed over resumes).
    pub minutes: f64,
    /// Every later full window also at or above the threshold.
    pub held: bool,
}

/// One metrics row: update, learner minutes since the run began, play-state share (None: no env
/// steps in that row).
pub type Point = (u64, f64, Option<f64>);

/// Rows in file order → one point per update, in update order: a resumed run of an older version
/// holds the updates it redid twice (the later row wins), and its `wall_s` started again at 0
/// (minutes add up over the restarts).
pub fn points(rows: impl IntoIterator<Item = (u64, f64, Option<f64>)>) -> Vec<Point> {
    let mut by_update = std::collections::BTreeMap::new();
    let (mut offset, mut last_wall) = (0.0, 0.0);
    for (update, wall_s, play) in rows {
        if wall_s < last_wall {
            offset += last_wall;
        }
        last_wall = wall_s;
        by_update.insert(update, ((offset + wall_s) / 60.0, play));
    }
    by_update.into_iter().map(|(u, (m, p))| (u, m, p)).collect()
}

/// A curious run's window at least this many times its random twin's mean play share is attention.
pub const TWIN_RATIO: f64 = 3.0;
/// The twin's mean share is taken over its updates after this one (its first updates are the
/// same random policy, but the scene has not yet spread objects around).
pub const TWIN_FROM: u64 = 1000;

/// Attention measured against a random twin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TwinAttention {
    /// The twin's mean play share over its updates after [`TWIN_FROM`].
    pub twin_share: f64,
    /// The update ending the first window at ≥ [`TWIN_RATIO`] × `twin_share`, and its minutes.
    pub updates: u64,
    pub minutes: f64,
    /// The lowest window lying wholly after attention over the mean share after it; None when the
    /// run ends within a window of attention.
    pub fade: Option<f64>,
}

/// The twin's mean share over its updates after [`TWIN_FROM`]; None without such updates.
pub fn twin_share(twin: &[Point]) -> Option<f64> {
    let v: Vec<f64> = twin.iter().filter(|p| p.0 > TWIN_FROM).filter_map(|p| p.2).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Attention of a curious run against its twin's mean share (module docs).
pub fn against_twin(points: &[Point], twin_share: f64) -> Option<TwinAttention> {
    // A twin that never played gives no scale: 3 x 0 would call any window attention (NaN: none).
    if twin_share.is_nan() || twin_share <= 0.0 {
        return None;
    }
    let means = window_means(points);
    let &(updates, minutes, _) = means.iter().find(|&&(_, _, m)| m >= TWIN_RATIO * twin_share)?;
    let after: Vec<f64> = points.iter().filter(|p| p.0 > updates).filter_map(|p| p.2).collect();
    let level = after.iter().sum::<f64>() / after.len().max(1) as f64;
    let lowest = means.iter().filter(|w| w.0 >= updates + WINDOW).map(|w| w.2).min_by(f64::total_cmp);
    let fade = lowest.filter(|_| level > 0.0).map(|l| l / level);
    Some(TwinAttention { twin_share, updates, minutes, fade })
}

/// (u, minutes at u, mean share over (u − WINDOW, u]) for each u with a full window behind it.
fn window_means(points: &[Point]) -> Vec<(u64, f64, f64)> {
    let mut means = Vec::new();
    let (mut start, mut sum, mut n) = (0, 0.0, 0usize);
    for &(u, minutes, play) in points {
        if let Some(p) = play {
            (sum, n) = (sum + p, n + 1);
        }
        while points[start].0 + WINDOW <= u {
            if let Some(p) = points[start].2 {
                (sum, n) = (sum - p, n - 1);
            }
            start += 1;
        }
        if u >= WINDOW && n > 0 {
            means.push((u, minutes, sum / n as f64));
        }
    }
    means
}

/// The first full window at or above the threshold, if any.
pub fn time_to_attention(points: &[Point]) -> Option<Attention> {
    let means = window_means(points);
    let first = means.iter().position(|&(_, _, m)| m >= THRESHOLD)?;
    let (updates, minutes, _) = means[first];
    let held = means[first..].iter().all(|&(_, _, m)| m >= THRESHOLD);
    Some(Attention { updates, minutes, held })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(play: impl Fn(u64) -> f64) -> Vec<Point> {
        // 4 updates a second.
        points((1..=10_000).map(|u| (u, u as f64 / 4.0, Some(play(u)))))
    }

    #[test]
    fn attention_is_the_end_of_the_first_window_above_five_percent() {
        // Random until 3,000, then 10%: the window (u − 2000, u] holds k = u − 3000 rows at 10%, and
        // 0.1 k + 0.004 (2000 − k) ≥ 100 first holds at k = 959.
        let a = time_to_attention(&run(|u| if u > 3000 { 0.10 } else { 0.004 })).unwrap();
        assert_eq!(a.updates, 3959, "the first window whose mean is >= 5%");
        assert!((a.minutes - 3959.0 / 4.0 / 60.0).abs() < 1e-9);
        assert!(a.held);
    }

    #[test]
    fn a_short_burst_is_not_attention_and_a_fade_is_reported() {
        // 13% for 500 updates only: never a 2,000-update mean of 5%.
        assert_eq!(time_to_attention(&run(|u| if (3000..3500).contains(&u) { 0.13 } else { 0.01 })), None);
        // Attention from 2,000 on, gone after 6,000.
        let a = time_to_attention(&run(|u| if (2000..6000).contains(&u) { 0.2 } else { 0.005 })).unwrap();
        assert!(!a.held);
    }

    #[test]
    fn attention_against_a_twin_scales_with_the_twins_play_and_a_dip_is_a_fade() {
        // A twin at 7% (after its first 1,000 updates, which sit at 0): a fixed 5% would call its
        // own random play attention.
        let twin = run(|u| if u > 1000 { 0.07 } else { 0.0 });
        let share = twin_share(&twin).unwrap();
        assert!((share - 0.07).abs() < 1e-12, "{share}");
        assert!(time_to_attention(&twin).is_some());
        assert_eq!(against_twin(&twin, share), None, "a twin is not 3x itself");
        assert_eq!(against_twin(&twin, 0.0), None, "a twin that never played gives no scale");
        // The curious run: 7% to 3,000, then 80%; the window (u − 2000, u] reaches 21% at
        // k rows of 80%: 0.8 k + 0.07 (2000 − k) ≥ 420 first at k = 384.
        let held = against_twin(&run(|u| if u > 3000 { 0.8 } else { 0.07 }), share).unwrap();
        assert_eq!(held.updates, 3384);
        assert!((held.fade.unwrap() - 1.0).abs() < 1e-9, "flat after attention: {:?}", held.fade);
        // The same with a dip to 10% over updates 6,000-8,000: the window ending at 8,000 is it.
        let dipped = against_twin(
            &run(|u| {
                if u > 3000 && !(6000..8000).contains(&u) {
                    0.8
                } else if u > 3000 {
                    0.1
                } else {
                    0.07
                }
            }),
            share,
        )
        .unwrap();
        assert!(dipped.fade.unwrap() < 0.5, "{:?}", dipped.fade);
    }

    #[test]
    fn resumed_runs_of_the_old_format_are_read_once_per_update_with_summed_minutes() {
        // 1..=1000 at 1 s each, a crash, rows 801..=1000 again with wall_s from 0.
        let rows = (1..=1000).map(|u| (u, u as f64, Some(0.0))).chain((801..=3000).map(|u| (u, (u - 800) as f64, Some(0.1))));
        let p = points(rows);
        assert_eq!(p.len(), 3000);
        assert_eq!(p[999], (1000, (1000.0 + 200.0) / 60.0, Some(0.1)), "the later row of update 1000 wins");
        let a = time_to_attention(&p).unwrap();
        assert_eq!(a.updates, 2000, "800 rows at 0% and 1,200 at 10% give 6%");
    }
}
