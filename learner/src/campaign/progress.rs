//! Where each run of a campaign stands, read from its run directory alone (so it is right after a
//! crash, a restart or on a fresh clone): updates done from the newest checkpoint's name, the
//! update rate from metrics.csv, and whether the final evaluation matches the final checkpoint.

use std::path::{Path, PathBuf};

use super::plan::{LoadedPlan, RunPlan};
use crate::checkpoint;
use crate::run_dir;

/// One run's standing.
#[derive(Debug, Clone)]
pub struct RunState {
    pub name: String,
    pub dir: PathBuf,
    pub target: u64,
    /// Updates in the newest checkpoint (0 if none).
    pub done: u64,
    /// Updates per second over the run's training so far (metrics.csv), if it has trained.
    pub rate: Option<f64>,
    /// Its whole evaluation (probe, export, prune, report) finished at the newest checkpoint.
    pub evaluated: bool,
}

impl RunState {
    pub fn read(plan: &LoadedPlan, run: &RunPlan) -> RunState {
        let dir = plan.run_dir(run);
        let done = checkpoint::list(&run_dir::checkpoints(&dir)).first().and_then(|p| checkpoint::version_of(p)).unwrap_or(0);
        RunState {
            name: run.name.clone(),
            target: run.updates,
            done,
            rate: rate(&dir),
            evaluated: evaluated_at(&dir) == Some(done) && done > 0,
            dir,
        }
    }

    pub fn trained(&self) -> bool {
        self.done >= self.target
    }

    fn word(&self) -> &'static str {
        match (self.done, self.trained(), self.evaluated) {
            (0, _, _) => "not started",
            (_, false, _) => "partly trained (resumes)",
            (_, true, false) => "trained, to evaluate",
            (_, true, true) => "done",
        }
    }
}

/// The policy_version the run's last finished evaluation was made from.
fn evaluated_at(dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(dir.join(run_dir::EVALUATED_JSON)).ok()?;
    serde_json::from_str::<serde_json::Value>(&text).ok()?.get("policy_version")?.as_u64()
}

/// Record that the run's evaluation finished at `policy_version` (atomically: temp file, rename).
pub fn mark_evaluated(dir: &Path, policy_version: u64) -> std::io::Result<()> {
    let text = serde_json::json!({ "policy_version": policy_version }).to_string() + "\n";
    protocol::atomic::write(&dir.join(run_dir::EVALUATED_JSON), text.as_bytes())
}

/// Updates per second of training in `dir` (its last metrics row: update ÷ wall_s, which continues
/// across resumes).
fn rate(dir: &Path) -> Option<f64> {
    let metrics = run_dir::Table::read(&dir.join(run_dir::METRICS_CSV)).ok()?;
    let last = metrics.len().checked_sub(1)?;
    let (update, wall) = (metrics.get(last, run_dir::col::UPDATE)?, metrics.get(last, run_dir::col::WALL_S)?);
    (wall > 60.0 && update > 0.0).then_some(update / wall)
}

/// Minutes a final evaluation (live validation is already in the run; probe, export) is taken to cost.
const EVALUATION_MINUTES: f64 = 12.0;

/// The status table: every run, what is done and what is next, and an estimate of the time left.
pub fn table(states: &[RunState]) -> String {
    let mut out = String::new();
    let rates: Vec<f64> = states.iter().filter_map(|s| s.rate).collect();
    // Before any run has trained: the cpu profile's rate on this machine (notes/performance.md).
    let rate = if rates.is_empty() { 5.8 } else { rates.iter().sum::<f64>() / rates.len() as f64 };
    let left_updates: u64 = states.iter().map(|s| s.target.saturating_sub(s.done)).sum();
    let left_evals = states.iter().filter(|s| !s.evaluated).count() as f64;
    let hours = (left_updates as f64 / rate / 60.0 + left_evals * EVALUATION_MINUTES) / 60.0;
    let done = states.iter().filter(|s| s.trained() && s.evaluated).count();
    let total_done: u64 = states.iter().map(|s| s.done.min(s.target)).sum();
    let total: u64 = states.iter().map(|s| s.target).sum();
    out.push_str(&format!(
        "campaign: {done} of {} runs done; {total_done} of {total} updates; about {hours:.1} h left at {rate:.1} updates/s\n",
        states.len()
    ));
    let width = states.iter().map(|s| s.name.len()).max().unwrap_or(0);
    for s in states {
        let rate = s.rate.map_or(String::new(), |r| format!("{r:.2} updates/s"));
        let line = format!("  {:<width$} {:>7} / {:<7} {:<26} {rate}", s.name, s.done.min(s.target), s.target, s.word());
        out.push_str(line.trim_end());
        out.push('\n');
    }
    match states.iter().find(|s| !(s.trained() && s.evaluated)) {
        Some(next) => out.push_str(&format!("next: {} ({})\n", next.name, next.word())),
        None => out.push_str("next: nothing; every run is trained and evaluated\n"),
    }
    out
}
