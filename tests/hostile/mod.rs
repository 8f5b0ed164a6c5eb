//! Hostile input against a running system: what a faulty or malicious process could publish on a
//! run's services. Each message must be refused and counted, and the run must go on as if it had
//! never been sent — no process exits, panics or restarts.
//!
//! - `slices`: absurd values, jumping counters, a second incarnation of a live actor, a flood.
//! - `weights`: bad blobs on the `weights` service, refused by every actor.
//! - `progress`: a second publisher of credits, whose notices actors meet two at a time.
//! - `streams`: a counter jump at a stream's start, a second writer in a live actor's stream.

mod progress;
mod slices;
mod streams;
mod weights;

use std::path::Path;

use crate::util::*;

/// How long a hostile test waits for anything a running smoke system does.
const LONG: std::time::Duration = std::time::Duration::from_secs(180);

/// The config of a smoke run started by `launch(.., prefix, &[])`, to open its services as one
/// more process.
fn run_config(prefix: &str) -> protocol::Config {
    protocol::Config::load(&smoke_config(), &[format!("transport.service_prefix=\"{prefix}\"")]).unwrap()
}

/// A `learner launch` that is stopped (SIGTERM, then SIGKILL after 60 s) when the test ends, passed
/// or failed: a failed assertion must not leave a run going on the same service prefix, where the
/// next attempt's run would meet its processes.
struct Launched(std::process::Child);

impl Drop for Launched {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = std::process::Command::new("kill").arg("-TERM").arg(self.0.id().to_string()).status();
            let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
            while matches!(self.0.try_wait(), Ok(None)) && std::time::Instant::now() < deadline {
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// A smoke run of a learner and `ACTORS` actors on its own service prefix, going: the launcher
/// (stopped when dropped) and its children's pids once 10 updates are done.
fn start(run: &Path, prefix: &str, sets: &[&str]) -> (Launched, Vec<u32>) {
    let launcher = Launched(launch(run, prefix, sets));
    wait_for(LONG, "10 updates", || metrics(run).len() >= 10);
    wait_for(LONG, "the learner and 4 actors", || child_pids(launcher.0.id()).len() == 1 + ACTORS as usize);
    let pids = child_pids(launcher.0.id());
    (launcher, pids)
}

/// Actors of a hostile test's run.
const ACTORS: u32 = 4;

/// The launcher's children (learner and actors) as sorted pids: unchanged means none died.
fn child_pids(launcher: u32) -> Vec<u32> {
    let mut pids: Vec<u32> = children(launcher).into_iter().map(|(p, _)| p).collect();
    pids.sort_unstable();
    pids
}

/// No process of the run panicked, failed or was restarted: each of its logs shows one start and
/// neither a panic nor an error exit (`exit_code` prints `error: …`; a restart appends to the log).
fn assert_no_crash(run: &Path, actors: u32) {
    for name in (0..actors).map(|k| format!("actor-{k}")).chain(["learner".to_string()]) {
        let text = log(run, &name);
        assert!(!text.contains("panicked"), "{name} panicked:\n{text}");
        assert!(!text.lines().any(|l| l.starts_with("error:")), "{name} exited with an error:\n{text}");
        if name != "learner" {
            assert_eq!(text.matches("actor starting").count(), 1, "{name} was restarted:\n{text}");
        }
    }
}
