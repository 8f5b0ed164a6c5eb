//! A second publisher of credits on `progress` (a tool, or a bridge on the same host, republishing
//! the learner's own notices). An actor then finds two notices waiting at once; holding the first
//! while it received the second once ended an actor with ExceedsMaxBorrows (campaign run ID-SP-s1,
//! 2026-12-18). Now every actor reads them one at a time, takes the largest count, and the run goes on.

use std::time::{Duration, Instant};

use protocol::transport::Transport;

use super::{ACTORS, LONG, assert_no_crash, child_pids, run_config, start};
use crate::util::*;

#[test]
fn a_second_progress_publisher_ends_no_actor() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let prefix = "it-hostile-progress";
    let (launcher, pids) = start(&run, prefix, &[]);

    let config = run_config(prefix);
    let transport = Transport::open(&config, "hostile-progress").expect("a second progress publisher fits the service");
    let (subscriber, publisher) = (transport.progress_subscriber().unwrap(), transport.progress_publisher().unwrap());
    let (start, before) = (Instant::now(), metrics(&run).len());
    // The learner's newest notice, sent again many times a second: an actor that held one notice
    // while it received the next from the same publisher met a second loan and died.
    let (mut republished, mut newest) = (0u64, None);
    while start.elapsed() < Duration::from_secs(15) {
        while let Some(sample) = subscriber.receive().unwrap() {
            let (h, credits) = (*sample.user_header(), sample.payload().to_vec());
            drop(sample);
            // This subscriber receives our own copies too; only the learner's newer ones count.
            if newest.as_ref().is_none_or(|(v, _, _)| h.policy_version > *v) {
                newest = Some((h.policy_version, h.learner_incarnation, credits));
            }
        }
        if let Some((version, learner, credits)) = &newest {
            Transport::publish_progress(&publisher, *version, *learner, credits).unwrap();
            republished += 1;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    assert!(republished > 1000, "the learner's notices were republished ({republished})");
    wait_for(LONG, "20 more updates", || metrics(&run).len() >= before + 20);
    assert_no_crash(&run, ACTORS);
    assert_eq!(child_pids(launcher.0.id()), pids, "a process of the run died or was restarted");
}
