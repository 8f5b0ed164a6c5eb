//! The launcher as its user meets it when things go wrong: killed outright, its actors
//! unable to start, an old run in the way — and the files it leaves, the user's only.

use std::io::Read;
use std::os::unix::process::CommandExt;
use std::process::Stdio;
use std::time::{Duration, Instant};

use crate::util::*;

const LONG: Duration = Duration::from_secs(180);

/// Spawn with stderr captured by a thread (read to the end when the launcher exits).
fn spawn_capturing(c: &mut std::process::Command) -> (std::process::Child, std::thread::JoinHandle<String>) {
    let mut child = c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("spawn learner launch");
    let mut stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = stderr.read_to_string(&mut text);
        text
    });
    (child, reader)
}

#[test]
fn killing_the_launcher_outright_stops_every_process_of_the_run() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let prefix = "it-launcher-kill";
    let mut launcher = launch(&run, prefix, &[]);
    let mut pids = Vec::new();
    wait_for(LONG, "4 actors and a learner", || {
        pids = children(launcher.id()).into_iter().map(|(p, _)| p).collect::<Vec<_>>();
        pids.len() == 5
    });
    // Training, so every child is past its start-up when the launcher goes.
    wait_for(LONG, "5 updates", || metrics(&run).len() >= 5);
    signal(launcher.id(), "KILL");
    let _ = launcher.wait();

    let killed = Instant::now();
    let mut alive_now: Vec<u32> = pids.clone();
    while !alive_now.is_empty() && killed.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(200));
        alive_now.retain(|p| alive(*p));
    }
    // Leave nothing for the next test before failing.
    for p in &alive_now {
        signal(*p, "KILL");
    }
    assert!(alive_now.is_empty(), "processes {alive_now:?} of the run outlived a SIGKILLed launcher by 30 s (of {pids:?})");
    // They were stopped, not killed: the learner wrote its last checkpoint on the way out.
    let learner = log(&run, "learner");
    assert!(learner.contains("learner stopped"), "the learner did not stop cleanly:\n{learner}");
    let left = protocol::transport::leftovers(prefix);
    assert!(left.is_empty(), "iceoryx2 resources of the run remain: {left:?}");
}

#[test]
fn an_interrupt_while_the_processes_start_stops_the_run() {
    // What a campaign stopped just as a run begins does: SIGINT to a launcher still spawning.
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let prefix = "it-launcher-early-int";
    let mut launcher = launch(&run, prefix, &[]);
    let start = Instant::now();
    // The first child exists once the launcher's handlers are in (they go in before any spawn).
    while children(launcher.id()).is_empty() {
        assert!(start.elapsed() < LONG, "the launcher started no process");
        std::thread::sleep(Duration::from_millis(2));
    }
    signal(launcher.id(), "INT");
    let status = wait_exit(&mut launcher, Duration::from_secs(90));
    let left = protocol::transport::leftovers(prefix);
    assert!(status.success(), "a launcher interrupted while starting exited with {status}");
    assert!(left.is_empty(), "iceoryx2 resources of the run remain: {left:?}");
}

#[test]
fn actors_that_keep_dying_at_start_are_given_up_and_the_run_stops() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let mut c = launch_command(&run, "it-launcher-crash-loop", &[]);
    // No graphics driver, as on a machine without mesa: the Vulkan loader and the EGL loader (wgpu
    // falls back to GL) each pointed at a driver list that is not there. Every actor fails to open
    // its renderer, while the learner, which renders nothing, starts as usual. Children inherit both.
    c.env("VK_ICD_FILENAMES", "/nonexistent.json").env("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent.json");
    let started = Instant::now();
    let (mut launcher, stderr) = spawn_capturing(&mut c);
    let status = wait_exit(&mut launcher, LONG);
    let text = stderr.join().unwrap();
    assert!(!status.success(), "the launcher exited with {status} although no actor could start:\n{text}");
    for k in 0..4 {
        let log_file = run.join("logs").join(format!("actor-{k}.log"));
        let line = text
            .lines()
            .find(|l| l.contains(&format!("gave up on actor-{k}:")))
            .unwrap_or_else(|| panic!("no line gives up on actor-{k}:\n{text}"));
        assert!(line.contains("exit status") && line.contains(&log_file.display().to_string()), "names the status and the log: {line}");
        let actor_log = std::fs::read_to_string(&log_file).unwrap();
        assert!(actor_log.contains("no wgpu adapter"), "actor-{k} failed for another reason than its renderer:\n{actor_log}");
    }
    assert!(text.contains("every actor of this host kept dying"), "says why the run stopped:\n{text}");
    // The learner was not the cause: started once, then stopped by the launcher.
    let learner = log(&run, "learner");
    assert_eq!(learner.matches("learner starting").count(), 1, "the learner was restarted:\n{learner}");
    assert!(learner.contains("learner stopped"), "the learner was not stopped cleanly:\n{learner}");
    eprintln!("the launcher gave up after {:.0} s", started.elapsed().as_secs_f64());
}

#[test]
fn a_fresh_launch_moves_the_old_run_aside_and_writes_owner_only_files() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    old_run(&run);
    let before = snapshot(&run);
    let mut c = launch_command(&run, "it-launcher-fresh", &["training.max_updates=20", "training.checkpoint_every=5"]);
    c.arg("--fresh");
    // The umask most users have, so the modes below are the launcher's doing.
    // SAFETY: umask(2) in the child before exec; async-signal-safe.
    unsafe {
        c.pre_exec(|| {
            libc::umask(0o022);
            Ok(())
        });
    }
    let (mut launcher, stderr) = spawn_capturing(&mut c);
    let status = wait_exit(&mut launcher, LONG);
    let text = stderr.join().unwrap();
    assert!(status.success(), "launch --fresh exited with {status}:\n{text}\nlearner log:\n{}", log(&run, "learner"));

    let aside = moved_aside(dir.path());
    assert_eq!(aside.len(), 1, "one copy moved aside: {aside:?}");
    assert!(text.contains(&format!("aside to {}", aside[0].display())), "says where the old run went:\n{text}");
    assert_eq!(snapshot(&aside[0]), before, "the old run moved aside is intact");
    assert_eq!(column(&metrics(&run), "update"), (1..=20).map(f64::from).collect::<Vec<_>>(), "a new run from update 1");

    assert_eq!(mode(&run), 0o700, "run directory");
    let checkpoints = learner::checkpoint::list(&run.join("checkpoints"));
    assert!(!checkpoints.is_empty());
    let mut files = vec![run.join("metrics.csv"), run.join("config.toml"), run.join("logs/learner.log"), run.join("logs/actor-0.log")];
    files.extend(checkpoints);
    for f in files {
        assert_eq!(mode(&f), 0o600, "{}", f.display());
    }
    assert_eq!(mode(&run.join("checkpoints")), 0o700);
}

#[test]
fn playroom_umask_chooses_another_mask() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let mut learner = command("learner")
        .args(["run", "--config"])
        .arg(smoke_config())
        .arg("--run-dir")
        .arg(&run)
        .args(["--set", "transport.service_prefix=\"it-umask\""])
        .env("PLAYROOM_UMASK", "022")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // metrics.csv is opened once the learner is on iceoryx2, which stops it cleanly on SIGTERM.
    wait_for(LONG, "the learner's metrics.csv", || run.join("metrics.csv").exists());
    signal(learner.id(), "TERM");
    wait_exit(&mut learner, Duration::from_secs(60));
    assert_eq!(mode(&run), 0o755);
    assert_eq!(mode(&run.join("config.toml")), 0o644);
    assert_eq!(mode(&run.join("metrics.csv")), 0o644);
}
