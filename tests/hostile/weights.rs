//! Bad blobs on the `weights` service: a NaN blob of the right shapes, a truncated blob,
//! random bytes. Before, these made actors exit or panic in the Boltzmann sampling; now every actor
//! refuses each one, acts on with the weights it has, and the run goes on.

use std::path::Path;

use model::Models;
use protocol::transport::Transport;
use tch::Device;

use super::{ACTORS, LONG, assert_no_crash, child_pids, run_config, start};
use crate::util::*;

/// An incarnation no learner has: actors take it for a new learner's, so nothing spares a blob the checks.
const HOSTILE_INCARNATION: u64 = 0x4057_11e0_0bad_b10b;
/// Far above the learner's, so no blob is ignored as old.
const VERSION: u64 = 1_000_000;
/// A version its learner will never reach in a test.
const FUTURE: u64 = 1_000_000_000;

/// The log line in which actor `k` refused `version`, if any (refusals are logged rate-limited:
/// the 1st, 2nd, 4th… of each actor).
fn refusal(run: &Path, k: u32, version: u64) -> Option<String> {
    let field = format!("policy_version={version}");
    log(run, &format!("actor-{k}"))
        .lines()
        .find(|l| l.contains("refused broadcast weights") && l.split_whitespace().any(|w| w == field))
        .map(str::to_string)
}

/// Wait until every actor has logged its refusal of `version`, which says `reason`.
fn wait_for_refusals(run: &Path, version: u64, reason: &str) {
    wait_for(LONG, &format!("every actor to refuse v{version}"), || (0..ACTORS).all(|k| refusal(run, k, version).is_some()));
    for k in 0..ACTORS {
        let line = refusal(run, k, version).unwrap();
        assert!(line.contains(reason), "actor-{k} refused v{version} without saying why (`{reason}`): {line}");
    }
}

#[test]
fn bad_weight_blobs_are_refused_by_every_actor_and_the_run_goes_on() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let prefix = "it-hostile-weights";
    let (mut launcher, pids) = start(&run, prefix, &[]);

    // Blobs built from real weights of this run's shapes: the NaN one passes every check but the last.
    let config = run_config(prefix);
    let models = Models::new(&config, Device::Cpu);
    let intact = models.weights_to_bytes();
    tch::no_grad(|| {
        let (_, t) = models.named_variables().into_iter().find(|(n, _)| n == "sm.heads.weight").expect("an SP variant");
        let _ = t.shallow_clone().fill_(f64::NAN);
    });
    let nan = models.weights_to_bytes();
    assert_eq!(nan.len(), intact.len());
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let random: Vec<u8> = (0..intact.len())
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect();

    let refused_slices = column(&metrics(&run), "slices_refused").last().copied().unwrap();
    let before = metrics(&run).len();
    {
        let transport = Transport::open(&config, "hostile-weights").expect("a second weights publisher fits the service");
        let publisher = transport.weights_publisher(intact.len()).unwrap();
        let send = |version: u64, blob: &[u8]| {
            let reached = Transport::publish_weights(&publisher, version, HOSTILE_INCARNATION, blob).unwrap();
            assert_eq!(reached, ACTORS as usize, "v{version} reached every actor");
        };
        // One at a time: the weights queue keeps only the newest sample per publisher.
        send(VERSION, &nan);
        wait_for_refusals(&run, VERSION, "tensor `sm.heads.weight` holds a NaN or infinite value");
        send(VERSION + 1, &intact[..intact.len() / 2]);
        wait_for_refusals(&run, VERSION + 1, "not a safetensors weights file");
        // The third refusal is not logged (rate limit); it stays queued until taken, and the
        // actors' stop lines count it.
        send(VERSION + 2, &random);
        let n = metrics(&run).len();
        wait_for(LONG, "20 more updates", || metrics(&run).len() >= n + 20);
    }

    // The logs first: they say why, where a changed pid only says that.
    assert_no_crash(&run, ACTORS);
    assert_eq!(child_pids(launcher.0.id()), pids, "a process of the run died or was restarted");
    let rows = metrics(&run);
    for i in 0..rows.len() {
        assert!(rows.get(i, "loss_id").is_some() && rows.get(i, "loss_sm").is_some(), "update {}: a loss is not finite", i + 1);
    }
    let alive = column(&rows.tail(rows.len() - before), "actors_alive");
    assert!(alive.len() >= 20 && alive.iter().all(|&a| a == f64::from(ACTORS)), "actors_alive after the blobs: {alive:?}");
    // Actors acting with NaN weights would send NaN losses, which the learner refuses.
    assert_eq!(column(&rows, "slices_refused").last().copied(), Some(refused_slices), "actors sent slices the learner refused");
    // And they kept taking the learner's own broadcasts: no refused version blocked them.
    let lag = column(&rows.tail(5), "policy_lag_max");
    assert!(lag.iter().all(|&l| l <= 5.0), "actors fell behind the learner's weights: policy_lag_max {lag:?}");

    signal(launcher.0.id(), "TERM");
    let status = wait_exit(&mut launcher.0, std::time::Duration::from_secs(60));
    assert!(status.success(), "launcher exited with {status}");
    for k in 0..ACTORS {
        let stopped = log_events(&log(&run, &format!("actor-{k}")), "actor stopped");
        assert_eq!(stopped.len(), 1, "actor-{k} stopped once:\n{}", log(&run, &format!("actor-{k}")));
        assert_eq!(field(&stopped[0], "weights_refused"), 3, "actor-{k} refused every bad blob");
    }
    let left = protocol::transport::leftovers(prefix);
    assert!(left.is_empty(), "iceoryx2 resources of the run remain: {left:?}");
}

/// A blob from the future under the learner's own incarnation (read off the weights service), and
/// a finite blob no training produces (every weight 3e38). Before, every actor took the first and
/// ignored the learner's real broadcasts from then on, with policy lag reading 0; the second made
/// most slices non-finite. Now both are refused and the actors go on acting with the learner's.
#[test]
fn a_blob_from_the_future_or_beyond_any_trained_weight_is_refused_and_actors_follow_the_learner() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let prefix = "it-hostile-future";
    let (launcher, pids) = start(&run, prefix, &[]);

    let config = run_config(prefix);
    let transport = Transport::open(&config, "hostile-future").unwrap();
    // The learner's incarnation and newest version, from the weights service's last sample.
    let learner_now = || {
        let subscriber = transport.weights_subscriber().unwrap();
        let mut found = None;
        wait_for(LONG, "the learner's broadcast", || {
            if let Some(sample) = subscriber.receive().unwrap() {
                found = Some((sample.user_header().learner_incarnation, sample.user_header().policy_version));
            }
            found.is_some()
        });
        found.unwrap()
    };
    let (learner, _) = learner_now();
    let models = Models::new(&config, Device::Cpu);
    let intact = models.weights_to_bytes();
    tch::no_grad(|| {
        for (_, t) in models.named_variables() {
            let _ = t.shallow_clone().fill_(3e38);
        }
    });
    let huge = models.weights_to_bytes();
    let refused_slices = column(&metrics(&run), "slices_refused").last().copied().unwrap();
    {
        let publisher = transport.weights_publisher(intact.len()).unwrap();
        assert_eq!(Transport::publish_weights(&publisher, FUTURE, learner, &intact).unwrap(), ACTORS as usize);
        wait_for_refusals(&run, FUTURE, "a policy_version its learner has not announced");
        // Just ahead of the learner, where a real broadcast would be taken.
        let version = learner_now().1 + 4;
        assert_eq!(Transport::publish_weights(&publisher, version, learner, &huge).unwrap(), ACTORS as usize);
        wait_for_refusals(&run, version, "beyond ±1000");
    }
    // The slices actors send from now on carry the learner's versions, not the future one.
    let subscriber = transport.history_subscriber().unwrap();
    let n = metrics(&run).len();
    wait_for(LONG, "20 more updates", || metrics(&run).len() >= n + 20);
    let mut seen = 0;
    while let Some(sample) = subscriber.receive().unwrap() {
        let version = sample.user_header().policy_version;
        assert!(version < FUTURE, "an actor acts with the blob from the future (policy_version {version})");
        seen += 1;
    }
    assert!(seen > 0, "slices were read after the blobs");
    let rows = metrics(&run);
    assert_eq!(column(&rows, "slices_refused").last().copied(), Some(refused_slices), "actors sent slices the learner refused");
    let lag = column(&rows.tail(10), "policy_lag_max");
    assert!(lag.iter().all(|&l| l <= 5.0), "actors fell behind the learner's weights: {lag:?}");
    assert_no_crash(&run, ACTORS);
    assert_eq!(child_pids(launcher.0.id()), pids, "a process of the run died or was restarted");
}
