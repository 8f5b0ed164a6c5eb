//! The running system with real processes: `learner launch` starting a learner and four
//! actors on the smoke profile, over real iceoryx2, then faults injected with kill -9.

use std::time::Duration;

use crate::util::*;

const LONG: Duration = Duration::from_secs(180);

/// No node or service of the run remains, and — when no other iceoryx2 user is on the machine to
/// confuse the count — no file in /dev/shm that was not there before.
fn check_nothing_left(prefix: &str, shm_before: &std::collections::BTreeSet<String>) {
    let left = protocol::transport::leftovers(prefix);
    assert!(left.is_empty(), "iceoryx2 resources of the run remain: {left:?}");
    if protocol::transport::registered_nodes() == 0 {
        let leaked: Vec<_> = shm_files().difference(shm_before).cloned().collect();
        assert!(leaked.is_empty(), "iceoryx2 files left in /dev/shm: {leaked:?}");
    } else {
        eprintln!("note: another iceoryx2 user is on this machine; /dev/shm was checked per run only");
    }
}

/// Stop a launcher with SIGTERM and check it leaves no process or iceoryx2 resource behind.
fn stop_and_check_clean(
    mut launcher: std::process::Child,
    prefix: &str,
    known_children: &[u32],
    shm_before: &std::collections::BTreeSet<String>,
) {
    let mut all: Vec<u32> = known_children.to_vec();
    all.extend(children(launcher.id()).into_iter().map(|(p, _)| p));
    signal(launcher.id(), "TERM");
    let status = wait_exit(&mut launcher, Duration::from_secs(60));
    assert!(status.success(), "launcher exited with {status}");
    for pid in all {
        assert!(!alive(pid), "child process {pid} outlived the launcher");
    }
    check_nothing_left(prefix, shm_before);
}

#[test]
fn four_actors_and_a_learner_train_until_max_updates_and_leave_nothing_behind() {
    let _serial = serial();
    let shm_before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    // A higher learning rate than the paper's so the smoke model's loss visibly falls in seconds.
    let mut launcher = launch(&run, "it-train", &["training.max_updates=200", "training.learning_rate=1e-3"]);
    let mut seen = Vec::new();
    wait_for(LONG, "4 actors and a learner", || {
        seen = children(launcher.id()).into_iter().map(|(p, _)| p).collect();
        seen.len() == 5
    });
    // Actors yield the cores to the learner (policy.nice = 10), the learner keeps the launcher's.
    let nice = |pid: u32| -> i64 {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        stat[stat.rfind(')').map_or(0, |i| i + 2)..].split_whitespace().nth(16).and_then(|n| n.parse().ok()).unwrap_or(i64::MIN)
    };
    let (learner, actors): (Vec<_>, Vec<_>) = children(launcher.id()).into_iter().partition(|(_, c)| c.contains("learner"));
    let base = nice(launcher.id());
    wait_for(LONG, "the actors to lower their priority", || actors.iter().all(|(p, _)| nice(*p) >= (base + 10).min(19)));
    assert!(learner.iter().all(|(p, _)| nice(*p) == base), "the learner runs at the launcher's priority");
    // The per-run check sees the run while it is up, so an empty answer after it means something.
    wait_for(LONG, "the run's iceoryx2 nodes", || protocol::transport::leftovers("it-train").iter().any(|l| l.starts_with("node")));
    let status = wait_exit(&mut launcher, LONG);
    assert!(status.success(), "launch exited with {status}; learner log:\n{}", log(&run, "learner"));

    let rows = metrics(&run);
    let updates = column(&rows, "update");
    assert_eq!(updates.len(), 200, "one metrics row per update");
    assert_eq!(updates.last().copied(), Some(200.0));
    let loss = column(&rows, "loss_id");
    let first: f64 = loss[..30].iter().sum::<f64>() / 30.0;
    let last: f64 = loss[loss.len() - 30..].iter().sum::<f64>() / 30.0;
    assert!(last < first - 0.02, "world-model loss did not fall: first 30 mean {first:.4}, last 30 mean {last:.4}");
    assert_eq!(column(&rows, "actors_alive").last().copied(), Some(4.0));
    assert!(column(&rows, "env_steps").last().unwrap() >= &(200.0 * 8.0 / 2.0 * 3.0 * 0.9), "env steps per update follow gather_per_batch");
    assert!(run.join("config.toml").exists() && run.join("tb").is_dir());
    assert!(!protocol::Config::load(&run.join("config.toml"), &[]).unwrap().transport.service_prefix.is_empty());

    for pid in seen {
        assert!(!alive(pid), "child {pid} outlived the launcher");
    }
    check_nothing_left("it-train", &shm_before);
}

#[test]
fn a_killed_actor_is_restarted_and_rejoins_with_current_weights() {
    let _serial = serial();
    let shm_before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let launcher = launch(&run, "it-kill-actor", &[]);
    wait_for(LONG, "30 updates", || metrics(&run).len() >= 30);
    let victim = child_matching(launcher.id(), &["actor", "--id 1"]).expect("actor 1 is running");
    let before = metrics(&run).len();
    signal(victim, "KILL");

    // The launcher notices, reaps and restarts it; the learner keeps training meanwhile.
    let mut restarted = 0;
    wait_for(LONG, "actor 1 restarted", || {
        restarted = child_matching(launcher.id(), &["actor", "--id 1"]).unwrap_or(victim);
        restarted != victim
    });
    let mut joined = Vec::new();
    wait_for(LONG, "the restarted actor's slices", || {
        joined = log_events(&log(&run, "learner"), "actor joined").into_iter().filter(|e| field(e, "actor") == 1).collect();
        joined.len() >= 2
    });
    wait_for(LONG, "training to continue", || metrics(&run).len() >= before + 40);
    let rejoin = joined.last().unwrap();
    let (slice_version, learner_version) = (field(rejoin, "slice_policy_version"), field(rejoin, "policy_version"));
    assert!(slice_version >= before as u64, "the restarted actor acted with stale weights v{slice_version} (training was at {before})");
    assert!(learner_version - slice_version <= 3, "rejoined with v{slice_version} while the learner was at v{learner_version}");
    stop_and_check_clean(launcher, "it-kill-actor", &[victim, restarted], &shm_before);
}

#[test]
fn a_killed_learner_resumes_from_its_checkpoint_and_actors_carry_on() {
    let _serial = serial();
    let shm_before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let launcher = launch(&run, "it-kill-learner", &["training.checkpoint_every=5"]);
    wait_for(LONG, "40 updates", || metrics(&run).len() >= 40);
    let learner = child_matching(launcher.id(), &["learner", " run "]).expect("learner is running");
    let actors: Vec<u32> = children(launcher.id()).into_iter().filter(|(_, c)| c.contains("actor")).map(|(p, _)| p).collect();
    signal(learner, "KILL");
    let killed_at = column(&metrics(&run), "update").last().copied().unwrap() as u64;

    let mut resumed = Vec::new();
    wait_for(LONG, "the learner to resume", || {
        resumed = log_events(&log(&run, "learner"), "resumed");
        !resumed.is_empty()
    });
    let from = field(&resumed[0], "policy_version");
    assert!(from <= killed_at && from + 5 >= killed_at, "resumed from v{from}, killed at v{killed_at} with checkpoints every 5");
    wait_for(LONG, "training past the checkpoint", || column(&metrics(&run), "update").last().is_some_and(|&u| u as u64 >= from + 20));
    let updates = column(&metrics(&run), "update");
    let after_restart = &updates[updates.iter().rposition(|&u| u as u64 == from + 1).expect("a row for the first resumed update")..];
    assert!(after_restart.windows(2).all(|w| w[1] == w[0] + 1.0), "policy_version continues from the checkpoint without gaps");
    for pid in &actors {
        assert!(alive(*pid), "actor {pid} died instead of waiting for the learner");
    }
    stop_and_check_clean(launcher, "it-kill-learner", &[learner], &shm_before);
}

/// A termination request is kept when another signal follows at once (GNU `timeout` and shells send
/// SIGCONT right after a group's SIGINT), and a SIGCONT alone stops nothing.
#[test]
fn a_termination_request_survives_the_signal_after_it_and_sigcont_alone_stops_nothing() {
    let _serial = serial();
    let shm_before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let launcher = launch(&run, "it-signals", &[]);
    wait_for(LONG, "10 updates", || metrics(&run).len() >= 10);
    let actor = child_matching(launcher.id(), &["actor", "--id 2"]).expect("actor 2 is running");
    let learner = child_matching(launcher.id(), &["learner", " run "]).expect("learner is running");
    // Stopped, the actor holds SIGTERM pending; SIGCONT resumes it with both pending, and the kernel
    // delivers the lower number first: SIGTERM (15), then SIGCONT (18) — which iceoryx2's one signal
    // slot kept instead (protocol::termination). Without the stop the order is up to the scheduler.
    // SAFETY: kill(2) on a process of this test's run; at worst it fails with ESRCH.
    unsafe {
        libc::kill(actor as i32, libc::SIGSTOP);
        libc::kill(actor as i32, libc::SIGTERM);
        libc::kill(actor as i32, libc::SIGCONT);
    }
    wait_for(Duration::from_secs(30), "actor 2 to stop on SIGTERM then SIGCONT", || !alive(actor));
    // Its own last line: a clean stop, not the launcher's kill.
    assert!(log(&run, "actor-2").contains("actor stopped"), "actor 2 did not stop on its own:\n{}", log(&run, "actor-2"));

    signal(learner, "CONT");
    let before = metrics(&run).len();
    wait_for(LONG, "training to go on after a SIGCONT", || metrics(&run).len() >= before + 10);
    assert!(alive(learner), "a SIGCONT stopped the learner");
    stop_and_check_clean(launcher, "it-signals", &[actor, learner], &shm_before);
}

#[test]
fn malformed_slices_are_refused_counted_and_never_trained_on() {
    let _serial = serial();
    let shm_before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let prefix = "it-malformed";
    let launcher = launch(&run, prefix, &[]);
    wait_for(LONG, "10 updates", || metrics(&run).len() >= 10);

    let set = format!("transport.service_prefix=\"{prefix}\"");
    let config = protocol::Config::load(&smoke_config(), &[set]).unwrap();
    {
        let transport = protocol::transport::Transport::open(&config, "malformed-publisher").unwrap();
        let publisher = transport.history_publisher().unwrap();
        let notifier = transport.history_notifier().unwrap();
        let layout = protocol::wire::SliceLayout::new(&config);
        let good = || {
            let mut sample = publisher.loan_slice(layout.payload_len()).unwrap();
            *sample.user_header_mut() = protocol::wire::SliceHeader { actor_id: 2, incarnation: 99, ..layout.header() };
            sample
        };
        let mut wrong_version = good();
        wrong_version.user_header_mut().format_version += 1;
        wrong_version.send().unwrap();
        let mut wrong_length = good();
        wrong_length.user_header_mut().frames_len -= 1;
        wrong_length.send().unwrap();
        let mut nan = good();
        nan.payload_mut()[..4].copy_from_slice(&f32::NAN.to_ne_bytes());
        nan.send().unwrap();
        notifier.notify().unwrap();
        let refused_before = column(&metrics(&run), "slices_refused").last().copied().unwrap();
        wait_for(LONG, "3 refused slices in the metrics", || {
            column(&metrics(&run), "slices_refused").last().is_some_and(|&r| r >= refused_before + 3.0)
        });
    }
    let n = metrics(&run).len();
    wait_for(LONG, "training to continue", || metrics(&run).len() >= n + 10);
    let rows = metrics(&run);
    let losses = column(&rows, "loss_id");
    // A non-finite loss is written as an empty cell, which `column` skips: count the cells too.
    assert_eq!(losses.len(), rows.len(), "a row without a finite loss: a refused NaN slice reached a model");
    assert!(losses.iter().all(|l| l.is_finite()), "a refused NaN slice reached a model");
    stop_and_check_clean(launcher, prefix, &[], &shm_before);
}
