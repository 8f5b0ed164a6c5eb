//! `processes.json`, its one owner: what the launcher supervises and how each process fares,
//! rewritten every second for the live page (`learner watch`), which shows it beside the actors.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// One supervised process as the page shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessStatus {
    /// `learner`, `actor-K`, `bridge` or `watch`.
    pub name: String,
    pub alive: bool,
    pub restarts: u32,
    /// Not restarted any more: it kept dying right after it started.
    pub given_up: bool,
}

/// Replace the file atomically (a reader never sees half of it).
pub fn write(run_dir: &Path, processes: &[ProcessStatus]) -> std::io::Result<()> {
    protocol::atomic::replace(&run_dir.join(crate::run_dir::PROCESSES_JSON), &serde_json::to_vec(processes).expect("statuses serialise"))
}

/// The last list written, or none (no launcher, or an unreadable file).
pub fn read(run_dir: &Path) -> Vec<ProcessStatus> {
    std::fs::read(run_dir.join(crate::run_dir::PROCESSES_JSON)).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default()
}
