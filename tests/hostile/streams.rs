//! Hostile streams on the `history` service that each slice's own checks cannot see: a stream first
//! heard from with counters no actor can have reached, followed by slices at their per-slice
//! bounds; and a second writer that reads a live actor's incarnation off the service and sends its
//! next contribution first. Before, the first left play_frequency at 0 and mean_distance outside the
//! room for good (and every checkpoint held play_steps = u64::MAX), and the second was trained on
//! while the real contribution was refused.

use std::time::{Duration, Instant};

use protocol::transport::Transport;
use protocol::wire::{HistorySlice, SliceLayout, SliceLimits};

use super::slices::plausible;
use super::{ACTORS, LONG, assert_no_crash, child_pids, run_config, start};
use crate::util::*;

fn last(run: &std::path::Path, column: &str) -> f64 {
    super::slices::column_values(run, column).last().copied().unwrap_or(0.0)
}

#[test]
fn a_counter_jump_leaves_the_metrics_and_the_checkpoints_in_range() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let prefix = "it-hostile-jump";
    let (launcher, pids) = start(&run, prefix, &["training.checkpoint_every=5"]);

    let config = run_config(prefix);
    let (layout, limits) = (SliceLayout::new(&config), SliceLimits::new(&config));
    let transport = Transport::open(&config, "hostile-jump").unwrap();
    let (publisher, notifier) = (transport.history_publisher().unwrap(), transport.history_notifier().unwrap());
    let send = |slice: &HistorySlice| {
        Transport::publish_slice(&publisher, &layout, slice).unwrap();
        notifier.notify().unwrap();
        std::thread::sleep(Duration::from_millis(250));
    };
    // Each slice agrees with itself: play steps and distance at their per-slice bounds.
    let at_bounds = |actor, c: u64, env_steps: u64| {
        let mut s = plausible(&layout, actor, c);
        s.header.env_steps = env_steps;
        s.header.play_steps = env_steps;
        s.header.play2_steps = 0;
        s.header.distance_sum = env_steps as f64 * f64::from(limits.distance) * 0.999;
        s
    };
    let refused = last(&run, "refused_counters");
    // A stream first heard from at contribution 10^6 with env steps near u64::MAX, then on at its
    // per-slice bounds: each slice alone is in range, the play steps it adds are not.
    let mut jump = plausible(&layout, 11, 1_000_000);
    jump.header.env_steps = u64::MAX / 2;
    send(&jump);
    for k in 1..5 {
        send(&at_bounds(11, 1_000_000 + k, u64::MAX / 2 + 3 * k));
    }
    // One first heard from late in its life (as an actor running before a resumed learner may be),
    // honestly, and then at its per-slice bounds: more play than steps since the last slice.
    send(&plausible(&layout, 12, 1000));
    for k in 1..=5 {
        send(&at_bounds(12, 1000 + k, 3 * (1001 + k)));
    }
    wait_for(LONG, "10 counter refusals", || last(&run, "refused_counters") >= refused + 10.0);
    drop((publisher, notifier, transport));
    let n = metrics(&run).len();
    wait_for(LONG, "20 more updates and a checkpoint", || metrics(&run).len() >= n + 20);

    let rows = metrics(&run);
    let diagonal = f64::from(limits.distance);
    let play = column(&rows, "play_frequency");
    assert!(play.iter().all(|p| (0.0..=1.0).contains(p)), "a play share outside [0, 1]: {play:?}");
    let distance = column(&rows, "mean_distance");
    assert!(distance.iter().all(|d| (0.0..=diagonal).contains(d)), "a mean distance outside the room: {distance:?}");
    let steps = column(&rows, "env_steps");
    assert!(steps.windows(2).all(|w| w[1] >= w[0] && w[1] - w[0] < 10_000.0), "env_steps jumped: {steps:?}");
    let (_, counters, _) = learner::checkpoint::newest(&run.join("checkpoints")).expect("a checkpoint");
    assert_eq!(counters.play.impossible(diagonal), None, "the checkpoint's totals: {:?}", counters.play);
    assert!(counters.play.env_steps < 1_000_000, "the checkpoint's env steps: {:?}", counters.play);
    assert_no_crash(&run, ACTORS);
    assert_eq!(child_pids(launcher.0.id()), pids, "a process of the run died or was restarted");
}

#[test]
fn a_second_writer_in_a_live_actors_stream_is_refused_and_the_real_one_trained_on() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let prefix = "it-hostile-writer";
    let (launcher, pids) = start(&run, prefix, &[]);

    let config = run_config(prefix);
    let layout = SliceLayout::new(&config);
    let transport = Transport::open(&config, "hostile-writer").unwrap();
    let subscriber = transport.history_subscriber().unwrap();
    let (publisher, notifier) = (transport.history_publisher().unwrap(), transport.history_notifier().unwrap());
    let (takeovers, counters) = (last(&run, "refused_takeover"), last(&run, "refused_counters"));
    // Read actor 1's newest slice off the service and send its next contribution before it does,
    // with counters an honest actor would send: five times.
    let mut sent = 0;
    let start = Instant::now();
    while sent < 5 && start.elapsed() < LONG {
        let mut newest: Option<HistorySlice> = None;
        while let Some(sample) = subscriber.receive().unwrap() {
            let header = *sample.user_header();
            if header.actor_id == 1 && newest.as_ref().is_none_or(|s| header.contribution > s.header.contribution) {
                newest = HistorySlice::decode(&header, sample.payload(), &layout, config.transport.max_actors).ok();
            }
        }
        if let Some(real) = newest {
            let mut next = real.clone();
            let h = &mut next.header;
            h.contribution += 1;
            h.env_steps += config.training.gather_per_batch as u64;
            h.step += config.training.gather_per_batch as u64;
            Transport::publish_slice(&publisher, &layout, &next).unwrap();
            notifier.notify().unwrap();
            sent += 1;
            std::thread::sleep(Duration::from_millis(500));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(sent, 5, "actor 1's slices were read off the service");
    wait_for(LONG, "5 takeover refusals", || last(&run, "refused_takeover") >= takeovers + 5.0);
    drop((publisher, notifier, subscriber, transport));
    let n = metrics(&run).len();
    wait_for(LONG, "20 more updates", || metrics(&run).len() >= n + 20);
    // Had an intruder's slice been taken, actor 1's own contribution would have been refused as one
    // contribution with two sets of counters.
    assert_eq!(last(&run, "refused_counters"), counters, "the real actor's contributions were refused");
    let alive = column(&metrics(&run).tail(10), "actors_alive");
    assert!(alive.iter().all(|&a| a == f64::from(ACTORS)), "actors_alive: {alive:?}");
    assert_no_crash(&run, ACTORS);
    assert_eq!(child_pids(launcher.0.id()), pids, "a process of the run died or was restarted");
}
