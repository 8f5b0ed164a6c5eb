//! The runs compared at matched training: each at the largest update every one of them reached, so
//! a run trained longer is not read as a better agent. Play share over the last tenth before that
//! update; hard-set force and torque accuracy as the mean of the last three validation rows at or
//! before it (as the table does at each run's end).

use std::fmt::Write as _;

use super::{RunFigures, VALIDATION_ROWS};

/// Mean play share (%) over updates (u − u/10, u].
fn play_before(run: &RunFigures, u: u64) -> Option<f64> {
    let from = u - u / 10;
    let v: Vec<f64> = run.play.iter().filter(|p| p.0 > from && p.0 <= u).filter_map(|p| p.2).collect();
    (!v.is_empty()).then(|| 100.0 * v.iter().sum::<f64>() / v.len() as f64)
}

/// Mean (%) of the last three validation rows at or before `u`, of force (`torque` false) or torque.
fn accuracy_before(run: &RunFigures, u: u64, torque: bool) -> Option<f64> {
    let rows: Vec<_> = run.validation.iter().filter(|r| r.0 <= u).collect();
    let last: Vec<f64> = rows[rows.len().saturating_sub(VALIDATION_ROWS)..].iter().filter_map(|r| if torque { r.2 } else { r.1 }).collect();
    (!last.is_empty()).then(|| 100.0 * last.iter().sum::<f64>() / last.len() as f64)
}

/// The section, or nothing with fewer than two trained runs.
pub fn section(runs: &[RunFigures]) -> String {
    let trained: Vec<&RunFigures> = runs.iter().filter(|r| r.updates > 0).collect();
    let Some(u) = trained.iter().map(|r| r.updates).min().filter(|_| trained.len() >= 2) else { return String::new() };
    let mut s = format!("\n## At matched training: every run at update {u}\n\n");
    s.push_str("| run | variant | seed | play-state share, last tenth (%) | f acc, hard (%) | τ acc, hard (%) |\n");
    s.push_str("| --- | --- | ---: | ---: | ---: | ---: |\n");
    let show = |x: Option<f64>| x.map_or("–".to_string(), |v| format!("{v:.1}"));
    for r in trained {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            r.name,
            r.variant,
            r.seed,
            show(play_before(r, u)),
            show(accuracy_before(r, u, false)),
            show(accuracy_before(r, u, true))
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_are_compared_at_the_update_all_of_them_reached() {
        let run = |name: &str, updates: u64, play: f64| RunFigures {
            name: name.into(),
            variant: "ID-SP".into(),
            updates,
            play: (1..=updates).map(|u| (u, u as f64 / 100.0, Some(if u <= 1000 { play } else { 0.9 }))).collect(),
            validation: (1..=updates / 250).map(|k| (250 * k, Some(if 250 * k <= 1000 { 0.2 } else { 0.8 }), None)).collect(),
            ..Default::default()
        };
        let s = section(&[run("short", 1000, 0.1), run("long", 3000, 0.3)]);
        assert!(s.contains("update 1000"), "{s}");
        assert!(s.contains("| long | ID-SP | 0 | 30.0 | 20.0 | – |"), "the long run is read at 1000, not at its end:\n{s}");
        assert_eq!(section(&[run("alone", 1000, 0.1)]), "");
    }
}
