//! One process the launcher supervises: started so that it dies with the launcher, reaped when it
//! exits, restarted, and given up on when it keeps dying right after it starts.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use tokio::process::{Child, Command};

/// A death this soon after a start counts towards a crash loop; a longer life resets the count.
pub(super) const QUICK_DEATH: Duration = Duration::from_secs(30);
/// Quick deaths in a row after which a process is not restarted any more: a crash loop, not bad luck.
pub(super) const GIVE_UP_AFTER: u32 = 5;

pub(super) struct Proc {
    pub name: String,
    pub args: Vec<String>,
    pub log: PathBuf,
    pub child: Option<Child>,
    pub restarts: u32,
    /// Deaths within [`QUICK_DEATH`] of a start, in a row.
    quick_deaths: u32,
    last_start: Instant,
    /// Not restarted any more (an actor in a crash loop).
    pub given_up: bool,
}

impl Proc {
    pub fn new(name: String, args: Vec<String>, log: PathBuf) -> Proc {
        Proc { name, args, log, child: None, restarts: 0, quick_deaths: 0, last_start: Instant::now(), given_up: false }
    }

    pub fn spawn(&mut self, exe: &Path) -> Result<()> {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)
            .with_context(|| format!("opening {}", self.log.display()))?;
        let launcher = std::process::id() as libc::pid_t;
        let mut command = Command::new(exe);
        command.args(&self.args).stdin(Stdio::null()).stdout(log.try_clone()?).stderr(log).kill_on_drop(true);
        // Children die with the launcher, even a SIGKILLed one that cannot stop them: the kernel sends
        // SIGTERM, on which actors stop and the learner writes its last checkpoint (iceoryx2's signal
        // handling). PR_SET_PDEATHSIG fires when the *thread* that forked exits, so children must be
        // spawned from a thread that lives as long as the launcher: `launch` runs a current_thread
        // runtime on the main thread for this reason. If the launcher died before prctl took effect,
        // the child has already been re-parented; it exits at once instead of training unsupervised.
        // SAFETY: the closure runs in the forked child before exec and calls only async-signal-safe
        // functions (prctl, getppid, _exit); it allocates nothing.
        unsafe {
            command.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong, 0, 0, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if libc::getppid() != launcher {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
        let child = command.spawn().with_context(|| format!("starting {} ({})", self.name, exe.display()))?;
        self.child = Some(child);
        self.last_start = Instant::now();
        Ok(())
    }

    pub fn pid(&self) -> Option<i32> {
        self.child.as_ref().and_then(|c| c.id()).map(|p| p as i32)
    }

    pub fn signal(&self, sig: i32) {
        if let Some(pid) = self.pid() {
            // SAFETY: kill(2) on a child we spawned and have not reaped; at worst it fails with ESRCH.
            unsafe {
                libc::kill(pid, sig);
            }
        }
    }

    /// Reap the child if it exited: iceoryx2 counts a child its parent has not waited on as alive, and
    /// never frees its slots.
    pub fn exited(&mut self) -> Option<std::process::ExitStatus> {
        let status = self.child.as_mut()?.try_wait().ok()??;
        self.child = None;
        Some(status)
    }

    /// Count a death; true once the process has died [`GIVE_UP_AFTER`] times in a row within
    /// [`QUICK_DEATH`] of its start, so restarting it again would only spin.
    pub fn keeps_dying(&mut self) -> bool {
        self.quick_deaths = if self.last_start.elapsed() < QUICK_DEATH { self.quick_deaths + 1 } else { 0 };
        self.quick_deaths >= GIVE_UP_AFTER
    }

    /// How it fares, for the live page.
    pub fn status(&self) -> super::processes::ProcessStatus {
        super::processes::ProcessStatus {
            name: self.name.clone(),
            alive: self.child.is_some(),
            restarts: self.restarts,
            given_up: self.given_up,
        }
    }

    /// Start it again after a death; a process that died right after starting waits a second first.
    pub async fn restart(&mut self, exe: &Path) -> Result<()> {
        self.restarts += 1;
        if self.last_start.elapsed() < Duration::from_secs(2) {
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
        self.spawn(exe)
    }
}
