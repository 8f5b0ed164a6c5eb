//! Run directories outlive the code that wrote them: a run written by an earlier commit
//! (tests/fixtures/<name>, see its README) must still load and resume — its resolved config is
//! accepted as the same config, its newest checkpoint's counters and weights load, and training
//! continues from that update with metrics rows that follow the old ones.

use std::path::Path;

use crate::util::*;

/// Copy a committed fixture into a fresh directory (a test must never change the fixture).
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap().flatten() {
        let target = to.join(entry.file_name());
        if entry.path().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

#[test]
fn a_run_directory_written_by_an_earlier_commit_loads_and_resumes() {
    let _serial = serial();
    let fixture = root().join("tests/fixtures/run-1559eb2");
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    copy_dir(&fixture, &run);
    let (_, counters, _) = learner::checkpoint::newest(&run.join("checkpoints")).expect("the fixture's checkpoint loads");
    assert_eq!(counters.policy_version, 10);
    assert!(counters.play.env_steps > 0 && counters.slices_trained > 0, "its counters load: {counters:?}");
    let old_rows = column(&metrics(&run), "update");

    // Its own resolved config, as a user resumes it: any difference would be refused.
    let mut launch = command("learner");
    launch.arg("launch").arg("--config").arg(run.join("config.toml")).arg("--run-dir").arg(&run);
    launch.args(["--resume", "--no-watch", "--updates", "15"]);
    let out = launch.output().unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "resuming the fixture failed: {text}\nlearner log:\n{}", log(&run, "learner"));
    let resumed = log_events(&log(&run, "learner"), "resumed");
    assert_eq!(resumed.len(), 1, "{}", log(&run, "learner"));
    assert_eq!(field(&resumed[0], "policy_version"), 10);
    let updates = column(&metrics(&run), "update");
    assert_eq!(&updates[..old_rows.len()], &old_rows[..], "the old rows are kept");
    assert_eq!(updates[old_rows.len()..], (11..=15).map(f64::from).collect::<Vec<_>>()[..], "training went on from update 11");
    let (_, after, _) = learner::checkpoint::newest(&run.join("checkpoints")).unwrap();
    assert_eq!(after.policy_version, 15);
    assert!(after.play.env_steps > counters.play.env_steps, "the totals carried on from the checkpoint's");
}
