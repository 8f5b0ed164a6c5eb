//! Hostile slices on the `history` service: finite but absurd values, counters that jump
//! or wrap, a second publisher posing as a live actor, a flood from one actor id. Before, one slice
//! of ±3.4e38 actions turned every weight NaN two updates later. Now each is refused and counted
//! by reason (or, for the flood, dropped and counted), training numbers stay finite, the actors
//! stay alive, and a learner killed afterwards resumes where it was.

use std::time::Duration;

use protocol::transport::{HistoryPublisher, Transport};
use protocol::wire::{HistorySlice, SliceHeader, SliceLayout};
use protocol::{Config, GroundTruth};

use super::{LONG, assert_no_crash, child_pids, run_config};
use crate::util::*;

const ACTORS: u32 = 4;
/// The hostile publisher's own incarnation for the ids it claims.
const INCARNATION: u64 = 0x0bad_5eed_0bad_5eed;

/// A slice an honest actor `actor` could send as its contribution `c` (in range, counters agreeing).
pub(super) fn plausible(layout: &SliceLayout, actor: u32, c: u64) -> HistorySlice {
    let steps = (c + 1) * 3;
    HistorySlice {
        header: SliceHeader {
            actor_id: actor,
            incarnation: INCARNATION,
            contribution: c,
            env_steps: steps,
            step: steps - 1,
            ..layout.header()
        },
        actions: vec![0.25; 2 * layout.action_dim],
        masked_actions: vec![0.0; 2 * layout.action_dim],
        losses: vec![0.1; layout.horizon],
        truth: [GroundTruth::default(); 3],
        frames: vec![90; layout.frames_len()],
    }
}

/// The cases of the issue, each a slice and the `refused_<reason>` column that must count it.
fn cases(layout: &SliceLayout) -> Vec<(&'static str, HistorySlice)> {
    let with = |f: &dyn Fn(&mut HistorySlice)| {
        let mut s = plausible(layout, 9, 0);
        f(&mut s);
        s
    };
    vec![
        ("out_of_range", with(&|s| s.actions.iter_mut().for_each(|a| *a = if *a > 0.0 { 3.4e38 } else { -3.4e38 }))),
        ("out_of_range", with(&|s| s.losses[0] = 3.0e38)),
        ("out_of_range", with(&|s| s.truth[1].agent_position = [4.0e6, -4.0e6])),
        // 10^9 env steps further than the same stream's slice a moment before.
        ("counters", with(&|s| (s.header.env_steps, s.header.contribution) = (3_000_000_000, 999_999_999))),
        ("counters", with(&|s| s.header.contribution = u64::MAX)),
        ("counters", with(&|s| s.header.play_steps = s.header.env_steps * 2)),
        ("counters", with(&|s| s.header.distance_sum = f64::MAX)),
        // Actor 1 is alive: a second incarnation of it must not take over its credits.
        ("takeover", {
            let mut s = plausible(layout, 1, 0);
            s.header.incarnation = INCARNATION ^ 1;
            s
        }),
    ]
}

fn publish(publisher: &HistoryPublisher, layout: &SliceLayout, slice: &HistorySlice) {
    Transport::publish_slice(publisher, layout, slice).expect("publishing a slice");
}

fn last(run: &std::path::Path, column: &str) -> f64 {
    column_values(run, column).last().copied().unwrap_or(0.0)
}

pub(super) fn column_values(run: &std::path::Path, name: &str) -> Vec<f64> {
    column(&metrics(run), name)
}

#[test]
fn absurd_slices_are_refused_by_reason_and_training_stays_finite_and_resumes() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let prefix = "it-hostile-slices";
    let launcher = launch(&run, prefix, &["training.checkpoint_every=5"]);
    wait_for(LONG, "10 updates", || metrics(&run).len() >= 10);
    let pids = child_pids(launcher.id());
    assert_eq!(pids.len(), ACTORS as usize + 1, "a learner and {ACTORS} actors");

    let config: Config = run_config(prefix);
    let layout = SliceLayout::new(&config);
    let transport = Transport::open(&config, "hostile-slices").unwrap();
    let publisher = transport.history_publisher().unwrap();
    let notifier = transport.history_notifier().unwrap();
    let cases = cases(&layout);
    let before: Vec<f64> = cases.iter().map(|(reason, _)| last(&run, &format!("refused_{reason}"))).collect();
    // Actor id 9's stream starts honestly, so a later jump is measured against it.
    // The learner's subscriber buffer is small (credits bound honest actors) and discards the
    // oldest sample when full: give the learner time to take each one.
    let send = |slice: &HistorySlice| {
        publish(&publisher, &layout, slice);
        notifier.notify().unwrap();
        std::thread::sleep(Duration::from_millis(250));
    };
    send(&plausible(&layout, 9, 0));
    for (_, slice) in &cases {
        send(slice);
    }
    let mut expected: std::collections::BTreeMap<&str, f64> = Default::default();
    for ((reason, _), b) in cases.iter().zip(&before) {
        *expected.entry(reason).or_insert(*b) += 1.0;
    }
    for (reason, want) in &expected {
        let col = format!("refused_{reason}");
        wait_for(LONG, &format!("{col} to reach {want}"), || last(&run, &col) >= *want);
    }

    // A flood from one (plausible) actor id: the learner queues a bounded number and drops the rest.
    for c in 0..2_000 {
        publish(&publisher, &layout, &plausible(&layout, 10, c));
        if c % 4 == 3 {
            notifier.notify().unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    notifier.notify().unwrap();
    wait_for(LONG, "dropped slices in the metrics", || last(&run, "slices_dropped") > 0.0);
    drop((publisher, notifier, transport));

    let n = metrics(&run).len();
    wait_for(LONG, "training to go on", || metrics(&run).len() >= n + 20);
    let rows = metrics(&run);
    // (mean_distance and the play shares are empty in a row with no new env steps: nothing to average.)
    for col in ["loss_id", "loss_sm", "id_accuracy"] {
        let values = column(&rows, col);
        assert_eq!(values.len(), rows.len(), "every row has a finite {col}");
        assert!(values.iter().all(|v| v.is_finite()), "{col} is not finite in some row");
    }
    let steps = column(&rows, "env_steps");
    assert!(steps.windows(2).all(|w| w[1] >= w[0] && w[1] - w[0] < 10_000.0), "env_steps jumped: {steps:?}");
    assert!(column(&rows, "play_frequency").iter().all(|p| (0.0..=1.0).contains(p)), "a play share outside [0, 1]");
    assert_eq!(last(&run, "updates_skipped"), 0.0, "no update needed skipping: the absurd slices never reached one");
    assert_eq!(child_pids(launcher.id()), pids, "no learner or actor died");
    assert_no_crash(&run, ACTORS);

    // Kill the learner: it resumes from its newest checkpoint (which loads), and each update
    // appears once in metrics.csv while wall_s goes on.
    let learner = child_matching(launcher.id(), &["learner", " run "]).expect("learner is running");
    signal(learner, "KILL");
    wait_for(LONG, "the learner to resume", || !log_events(&log(&run, "learner"), "resumed").is_empty());
    let from = field(&log_events(&log(&run, "learner"), "resumed")[0], "policy_version");
    wait_for(LONG, "training past the checkpoint", || last(&run, "update") as u64 >= from + 10);
    let rows = metrics(&run);
    let updates = column(&rows, "update");
    let errors: Vec<String> = log(&run, "learner")
        .lines()
        .filter(|l| l.contains("ERROR") || l.contains("error") || l.contains("resumed"))
        .map(str::to_string)
        .collect();
    assert!(updates.windows(2).all(|w| w[1] == w[0] + 1.0), "each update once, in order: {updates:?}\nlearner log:\n{}", errors.join("\n"));
    let wall = column(&rows, "wall_s");
    assert!(wall.windows(2).all(|w| w[1] >= w[0]), "wall_s went back after the resume: {wall:?}");
    assert!(last(&run, "refused_counters") >= expected["counters"], "refusals survive the resume");
    let mut launcher = launcher;
    signal(launcher.id(), "TERM");
    assert!(wait_exit(&mut launcher, Duration::from_secs(60)).success());
}
