//! `learner campaign` as a session meets it: interrupted part-way, run again, it carries on — each
//! run resumed from its checkpoint, into new scenes — until every run has its updates.

use std::process::Stdio;
use std::time::Duration;

use crate::util::*;

const LONG: Duration = Duration::from_secs(300);

fn plan(dir: &std::path::Path) -> std::path::PathBuf {
    let path = dir.join("campaign.toml");
    let body = format!(
        "config = {:?}\nruns_dir = \"campaign\"\nset = [\"transport.service_prefix=\\\"it-campaign\\\"\"]\n\n\
         [[run]]\nname = \"A\"\nvariant = \"ID-SP\"\nseed = 0\nupdates = 150\n\n\
         [[run]]\nname = \"B\"\nvariant = \"ID-RP\"\nseed = 1\nupdates = 6\n",
        smoke_config()
    );
    std::fs::write(&path, body).unwrap();
    path
}

fn campaign(plan: &std::path::Path, extra: &[&str]) -> std::process::Command {
    let mut c = command("learner");
    c.arg("campaign").arg("--plan").arg(plan).arg("--skip-eval").args(extra).stdin(Stdio::null());
    c
}

fn newest_checkpoint(run: &std::path::Path) -> u64 {
    learner::checkpoint::list(&run.join("checkpoints")).first().and_then(|p| learner::checkpoint::version_of(p)).unwrap_or(0)
}

#[test]
fn an_interrupted_campaign_resumes_every_run_into_new_scenes_until_each_has_its_updates() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let plan = plan(dir.path());
    let (a, b) = (dir.path().join("campaign/A"), dir.path().join("campaign/B"));

    // Interrupted while training A, as a session's end would.
    let mut first = campaign(&plan, &[]).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    wait_for(LONG, "A to checkpoint part-way", || newest_checkpoint(&a) >= 5);
    signal(first.id(), "INT");
    assert!(wait_exit(&mut first, LONG).success(), "an interrupted campaign exits 0");
    let stopped_at = newest_checkpoint(&a);
    assert!((5..150).contains(&stopped_at), "A stopped part-way, at {stopped_at}");
    assert!(!b.exists(), "B had not started");

    // Run again: A goes on from its checkpoint, then B trains.
    let (code, out) = output(&mut campaign(&plan, &[]));
    assert_eq!(code, 0, "{out}");
    assert!(newest_checkpoint(&a) >= 150 && newest_checkpoint(&b) >= 6, "{out}");
    let updates = column(&metrics(&a), "update");
    assert!(updates.windows(2).all(|w| w[1] > w[0]), "A's metrics continue, never start over: {updates:?}");
    assert_eq!(updates.first(), Some(&1.0));

    // The resumed actors began where the run stood, in scenes of their own.
    let starts = log_events(&log(&a, "actor-0"), "first scene");
    assert_eq!(starts.len(), 2, "one start per session: {starts:?}");
    // An actor slow to start may first meet version 1 or 2 (the learner trains on the others'
    // slices meanwhile), so the first session is only bounded by the stop; the second must begin
    // at or past the checkpoint it resumed from.
    assert!(field(&starts[0], "policy_version") < stopped_at, "{starts:?}");
    assert!(field(&starts[1], "policy_version") >= stopped_at, "resumed from {stopped_at}: {starts:?}");
    assert_ne!(starts[0]["scene_seed"], starts[1]["scene_seed"], "a resumed actor must not replay its first scenes");

    let (code, status) = output(&mut campaign(&plan, &["--status"]));
    assert_eq!(code, 0);
    assert!(status.contains("150 / 150") && status.contains("6 / 6"), "{status}");
}

#[test]
fn a_plan_with_a_bad_run_is_refused_before_anything_starts() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("campaign.toml");
    std::fs::write(&path, format!("config = {:?}\nruns_dir = \"c\"\n[[run]]\nname = \"x\"\nvariant = \"ID-SP\"\nseed = 0\nupdates = 5\nset = [\"policy.beta=-1\"]\n", smoke_config())).unwrap();
    let (code, out) = output(&mut campaign(&path, &[]));
    assert_eq!(code, 2, "{out}");
    assert!(out.contains("run `x`") && out.contains("policy.beta"), "{out}");
    assert!(!dir.path().join("c").exists(), "nothing was written");
}

#[test]
fn a_trained_run_is_evaluated_once_and_keeps_only_its_newest_checkpoint() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let path = dir.path().join("campaign.toml");
    std::fs::write(
        &path,
        format!(
            "config = {:?}\nruns_dir = \"campaign\"\nset = [\"transport.service_prefix=\\\"it-campaign-eval\\\"\", \"evaluation.dataset_dir=\\\"{}\\\"\"]\n\
             [[run]]\nname = \"A\"\nvariant = \"ID-SP\"\nseed = 3\nupdates = 12\n",
            smoke_config(),
            data.display()
        ),
    )
    .unwrap();
    let (code, out) = output(&mut campaign_with_eval(&path));
    assert_eq!(code, 0, "{out}");
    let run = dir.path().join("campaign/A");
    assert!(data.join("id_easy/manifest.json").exists(), "the campaign made the held-out datasets:\n{out}");
    let probe: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("probe.json")).unwrap()).unwrap();
    assert!(probe["policy_version"].as_u64().unwrap() >= 12, "probed at the final checkpoint: {}", probe["policy_version"]);
    assert!(run.join("weights.safetensors").exists());
    assert_eq!(learner::checkpoint::list(&run.join("checkpoints")).len(), 1, "only the newest checkpoint is kept");
    let report = std::fs::read_to_string(dir.path().join("campaign/report.md")).unwrap();
    assert!(report.contains("A (ID-SP, seed 3)"), "{report}");
    assert!(dir.path().join("campaign/figures/wm_loss.png").exists());
    // A reader's view of the trained agent, linked from the report.
    for file in ["replay.gif", "selfpred/figure5.png", "selfpred/example.png"] {
        assert!(run.join(file).exists(), "{file} of the trained agent:\n{out}");
        assert!(report.contains(&format!("A/{file}")), "the report links {file}:\n{report}");
    }

    // Nothing is left to do: a second call trains and evaluates nothing.
    let (code, again) = output(&mut campaign_with_eval(&path));
    assert_eq!(code, 0, "{again}");
    assert!(!again.contains("==> training") && !again.contains("==> evaluating") && !again.contains("==> a video"), "{again}");
    assert!(again.contains("1 of 1 runs done"), "{again}");
}

fn campaign_with_eval(plan: &std::path::Path) -> std::process::Command {
    let mut c = command("learner");
    c.arg("campaign").arg("--plan").arg(plan).stdin(Stdio::null());
    c
}

#[test]
fn a_run_with_c_from_trains_with_the_c_its_twin_proposes_or_says_why_not() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("campaign.toml");
    // A wide δ, so the short twin meets play states as well as ego-motion ones.
    std::fs::write(
        &path,
        format!(
            "config = {:?}\nruns_dir = \"campaign\"\nset = [\"transport.service_prefix=\\\"it-campaign-c\\\"\"]\n\
             [[run]]\nname = \"twin\"\nvariant = \"ID-RP\"\nseed = 4\nupdates = 20\nset = [\"evaluation.record_losses=true\", \"playroom.delta=4.0\"]\n\
             [[run]]\nname = \"SP\"\nvariant = \"ID-SP\"\nseed = 0\nupdates = 4\nc_from = {{ run = \"twin\", min_policy_version = 5 }}\n",
            smoke_config()
        ),
    )
    .unwrap();
    let (code, out) = output(&mut campaign(&path, &[]));
    let twin = dir.path().join("campaign/twin");
    let (from, c) =
        learner::evaluation::calibrate::proposed_c(&twin).unwrap_or_else(|e| panic!("the campaign calibrates the twin: {e:#}\n{out}"));
    assert_eq!(from, 5, "read from the plan's min_policy_version on");
    match c {
        Some(c) => {
            assert_eq!(code, 0, "{out}");
            let config = protocol::Config::load(&dir.path().join("campaign/SP/config.toml"), &[]).unwrap();
            assert_eq!(config.policy.loss_bins, vec![c], "SP trains with its twin's C:\n{out}");
        }
        None => {
            assert_ne!(code, 0, "overlapping losses stop the campaign:\n{out}");
            assert!(out.contains("proposes no C") && out.contains("`twin`"), "{out}");
            assert!(!dir.path().join("campaign/SP").exists(), "SP never trains with another C");
            // A calibration that did separate (as one committed with the twin would be) is used as
            // it is on the next call: not made again, and SP trains with its C.
            let file = twin.join(learner::run_dir::CALIBRATION_JSON);
            let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
            json["proposal"]["c1"] = serde_json::json!(0.7);
            std::fs::write(&file, json.to_string()).unwrap();
            let (code, again) = output(&mut campaign(&path, &[]));
            assert_eq!(code, 0, "{again}");
            assert!(!again.contains("==> calibrating"), "{again}");
            let config = protocol::Config::load(&dir.path().join("campaign/SP/config.toml"), &[]).unwrap();
            assert_eq!(config.policy.loss_bins, vec![0.7], "{again}");
        }
    }
}

#[test]
fn a_continued_run_starts_where_the_earlier_one_ended_and_leaves_it_as_it_was() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("campaign.toml");
    std::fs::write(
        &path,
        format!(
            "config = {:?}\nruns_dir = \"campaign\"\nset = [\"transport.service_prefix=\\\"it-campaign-long\\\"\"]\n\
             [[run]]\nname = \"A\"\nvariant = \"ID-RP\"\nseed = 2\nupdates = 6\nset = [\"policy.beta=2.0\"]\n\
             [[run]]\nname = \"A-long\"\nvariant = \"ID-RP\"\nseed = 2\nupdates = 14\ncontinues = \"A\"\ntable = false\n",
            smoke_config()
        ),
    )
    .unwrap();
    let (code, out) = output(&mut campaign(&path, &[]));
    assert_eq!(code, 0, "{out}");
    let (a, long) = (dir.path().join("campaign/A"), dir.path().join("campaign/A-long"));
    assert_eq!(newest_checkpoint(&a), 6, "the earlier run stays at its target:\n{out}");
    assert!(newest_checkpoint(&long) >= 14, "{out}");

    assert_eq!(column(&metrics(&a), "update").last(), Some(&6.0), "and its rows are its own");

    let resumed: Vec<_> = log_events(&log(&long, "learner"), "resumed").into_iter().filter(|e| e.contains_key("checkpoint")).collect();
    assert_eq!(resumed.len(), 1, "the continued run resumed, it did not start over: {resumed:?}\n{out}");
    assert_eq!(field(&resumed[0], "policy_version"), 6, "{resumed:?}");
    let updates = column(&metrics(&long), "update");
    assert_eq!(updates.first(), Some(&1.0), "its curves hold the earlier run's rows");
    assert!(updates.windows(2).all(|w| w[1] > w[0]) && updates.last() >= Some(&14.0), "{updates:?}");
    let config = protocol::Config::load(&long.join("config.toml"), &[]).unwrap();
    assert_eq!((config.policy.beta, config.training.max_updates), (2.0, Some(14)), "the earlier run's overrides carry over");
}

#[test]
fn a_failed_evaluation_does_not_hold_up_the_runs_after_it_and_is_retried() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let header = format!(
        "config = {:?}\nruns_dir = \"campaign\"\nset = [\"transport.service_prefix=\\\"it-campaign-fail\\\"\", \"evaluation.dataset_dir=\\\"{}\\\"\"]\n\
         [[run]]\nname = \"A\"\nvariant = \"ID-RP\"\nseed = 5\nupdates = 6\n",
        smoke_config(),
        data.display()
    );
    let path = dir.path().join("campaign.toml");
    // A first plan of A alone, trained without evaluation, makes the held-out datasets.
    std::fs::write(&path, &header).unwrap();
    let (code, out) = output(&mut campaign(&path, &[]));
    assert_eq!(code, 0, "{out}");

    // The probe's training split goes missing: A's evaluation fails, B still trains.
    let (split, aside) = (data.join("presence/train"), data.join("presence/train.aside"));
    std::fs::rename(&split, &aside).unwrap();
    std::fs::write(&path, format!("{header}[[run]]\nname = \"B\"\nvariant = \"ID-RP\"\nseed = 6\nupdates = 6\n")).unwrap();
    let (code, out) = output(&mut campaign_with_eval(&path));
    assert_ne!(code, 0, "a failed evaluation is not a success:\n{out}");
    assert!(out.contains("==> evaluating A failed") && out.contains("going on with the next run"), "{out}");
    assert_eq!(newest_checkpoint(&dir.path().join("campaign/B")), 6, "B trained after A's evaluation failed:\n{out}");
    assert!(out.contains("evaluation failed for 2 run(s)") && out.contains("A: ") && out.contains("B: "), "{out}");

    // With the split back, the next call evaluates both and trains nothing.
    std::fs::rename(&aside, &split).unwrap();
    let (code, again) = output(&mut campaign_with_eval(&path));
    assert_eq!(code, 0, "{again}");
    assert!(!again.contains("==> training") && again.contains("==> evaluating A") && again.contains("==> evaluating B"), "{again}");
    assert!(again.contains("2 of 2 runs done"), "{again}");
}
