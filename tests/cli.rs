//! The binaries' command lines: help texts, bad input named and refused with exit code 2, and a run
//! directory that already holds a run protected from being started over by accident.

use std::time::Duration;

use crate::util::*;

fn run(bin_name: &str, args: &[&str]) -> (i32, String) {
    let out = command(bin_name).args(args).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (out.status.code().unwrap_or(-1), text)
}

#[test]
fn help_describes_the_options() {
    let (code, text) = run("actor", &["run", "--help"]);
    assert_eq!(code, 0);
    assert!(text.contains("--config") && text.contains("--set") && text.contains("--id"), "{text}");
    let (code, text) = run("learner", &["run", "--help"]);
    assert_eq!(code, 0);
    assert!(text.contains("--resume") && text.contains("--fresh") && text.contains("--run-dir"), "{text}");
    let (code, text) = run("learner", &["launch", "--help"]);
    assert_eq!(code, 0);
    assert!(text.contains("--resume") && text.contains("--fresh"), "{text}");
    let launch = root().join("launch.sh");
    let out = std::process::Command::new(launch).arg("--help").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.contains("--actors") && text.contains("--updates") && text.contains("--fresh"), "{text}");
}

#[test]
fn a_bad_config_value_names_the_field_and_exits_2() {
    let cfg = smoke_config();
    let cfg = cfg.to_str().unwrap();
    for bin_name in ["actor", "learner"] {
        let (code, text) = run(bin_name, &["run", "--config", cfg, "--set", "training.batch_size=7"]);
        assert_eq!(code, 2, "{bin_name}: {text}");
        assert!(text.contains("training.batch_size") && text.contains("divisible"), "{bin_name}: {text}");
        let (code, text) = run(bin_name, &["run", "--config", cfg, "--set", "policy.bogus=1"]);
        assert_eq!(code, 2, "{bin_name}: {text}");
        assert!(text.contains("bogus"), "{text}");
        let (code, text) = run(bin_name, &["run", "--config", "/nonexistent.toml"]);
        assert_eq!(code, 2, "{text}");
        assert!(text.contains("/nonexistent.toml"), "{text}");
        let (code, _) = run(bin_name, &["run", "--no-such-flag"]);
        assert_eq!(code, 2);
    }
}

#[test]
fn launch_refuses_bad_flags_with_exit_2() {
    let launch = root().join("launch.sh");
    let cases: [(&[&str], &str); 7] = [
        (&["--actors", "zero"], "--actors"),
        (&["--bogus"], "--bogus"),
        (&["--config", "/nonexistent.toml"], "--config"),
        (&["--actors", "0"], "--listen"),
        (&["--listen", "--connect", "tcp/10.0.0.5:7447"], "exclude each other"),
        (&["--total-actors", "-3"], "--total-actors"),
        (&["--resume", "--fresh"], "--fresh"),
    ];
    for (args, named) in cases {
        let out = std::process::Command::new(&launch).args(args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(named), "{args:?} should name {named}: {stderr}");
    }
    // Every refusal above came after launch.sh's set-up build, run from this test's environment,
    // which holds the variables cargo sets for a test. The user's next build, from a shell without
    // them, must find nothing to do (it used to rebuild ring, rustls and zenoh: two minutes).
    let mut build = std::process::Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    build.current_dir(root()).args(["build", "--release", "--workspace", "--bins"]);
    for (name, _) in std::env::vars() {
        if name.starts_with("CARGO_MANIFEST_") || name.starts_with("CARGO_PKG_") || name == "CARGO_CRATE_NAME" || name == "OUT_DIR" {
            build.env_remove(name);
        }
    }
    let out = build.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && !stderr.contains("Compiling"), "the build after launch.sh's had work to do: {stderr}");
}

/// What a refusal must say: the directory and both ways on.
fn assert_refused(what: &str, code: i32, text: &str, run_dir: &std::path::Path) {
    assert_eq!(code, 2, "{what}: {text}");
    assert!(text.contains(&run_dir.display().to_string()), "{what} should name {}: {text}", run_dir.display());
    assert!(text.contains("--resume") && text.contains("--fresh"), "{what} should name --resume and --fresh: {text}");
}

#[test]
fn a_run_directory_that_holds_a_run_is_refused_and_left_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = dir.path().join("run");
    old_run(&run_dir);
    let before = snapshot(&run_dir);
    let ckpts_before = learner::checkpoint::list(&run_dir.join("checkpoints"));
    let cfg = smoke_config();
    let (cfg, rd) = (cfg.to_str().unwrap(), run_dir.to_str().unwrap());
    for sub in ["run", "launch"] {
        let (code, text) = run("learner", &[sub, "--config", cfg, "--run-dir", rd]);
        assert_refused(&format!("learner {sub}"), code, &text, &run_dir);
        // Only metrics rows and checkpoints make a run; here both are there, and both are said.
        assert!(text.contains("2 rows in metrics.csv") && text.contains("ckpt-0000000010.bin"), "{text}");
    }
    // The two ways on exclude each other.
    let (code, text) = run("learner", &["run", "--config", cfg, "--run-dir", rd, "--resume", "--fresh"]);
    assert!(code == 2 && text.contains("--fresh"), "{text}");
    assert_eq!(snapshot(&run_dir), before, "a refused start changed the run directory");
    assert_eq!(learner::checkpoint::list(&run_dir.join("checkpoints")), ckpts_before);
}

#[test]
fn resuming_with_a_different_config_is_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = dir.path().join("run");
    old_run(&run_dir);
    let before = snapshot(&run_dir);
    let cfg = smoke_config();
    let (cfg, rd) = (cfg.to_str().unwrap(), run_dir.to_str().unwrap());
    for sub in ["run", "launch"] {
        let (code, text) = run(
            "learner",
            &[sub, "--config", cfg, "--run-dir", rd, "--resume", "--set", "model.variant=ID-RP", "--set", "policy.beta=2.5"],
        );
        assert_eq!(code, 2, "learner {sub}: {text}");
        assert!(text.contains("model.variant: \"ID-SP\" -> \"ID-RP\""), "learner {sub} should name model.variant: {text}");
        assert!(text.contains("policy.beta: ") && text.contains("-> 2.5"), "learner {sub} should name policy.beta: {text}");
        assert!(!text.contains("max_updates:"), "only differing fields are listed: {text}");
    }
    assert_eq!(snapshot(&run_dir), before, "a refused resume changed the run directory");
}

#[test]
fn a_fresh_start_moves_the_old_run_aside_intact() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run_dir = dir.path().join("run");
    old_run(&run_dir);
    let before = snapshot(&run_dir);
    let mut learner = command("learner")
        .args(["run", "--fresh", "--config"])
        .arg(smoke_config())
        .arg("--run-dir")
        .arg(&run_dir)
        .args(["--set", "transport.service_prefix=\"it-cli-fresh\""])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // metrics.csv is opened once the learner is on iceoryx2 (and stops cleanly on SIGTERM).
    wait_for(Duration::from_secs(120), "the new run's metrics.csv", || run_dir.join("metrics.csv").exists() && run_dir.join("tb").exists());
    signal(learner.id(), "TERM");
    wait_exit(&mut learner, Duration::from_secs(60));
    let mut text = String::new();
    std::io::Read::read_to_string(&mut learner.stderr.take().unwrap(), &mut text).unwrap();

    let aside = moved_aside(dir.path());
    assert_eq!(aside.len(), 1, "one copy moved aside: {aside:?}");
    assert!(text.contains(&format!("aside to {}", aside[0].display())), "says where the old run went: {text}");
    assert_eq!(snapshot(&aside[0]), before, "the old run moved aside is intact");
    assert!(metrics(&run_dir).is_empty(), "the new run starts without the old rows");
}

#[test]
fn a_bad_playroom_umask_is_refused_with_exit_2() {
    let (code, text) = output(command("learner").args(["--version"]).env("PLAYROOM_UMASK", "rw-r--r--"));
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("PLAYROOM_UMASK") && text.contains("rw-r--r--"), "{text}");
}

/// A failure names what failed and why, once: an error either says what it wraps or passes it on
/// for the binary's `{:#}` to print, never both.
#[test]
fn an_unreadable_file_is_named_with_its_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing_run = dir.path().join("run");
    let missing_plan = dir.path().join("plan.toml");
    for args in [vec!["validate", "--run-dir", missing_run.to_str().unwrap()], vec!["campaign", "--plan", missing_plan.to_str().unwrap()]] {
        let (code, text) = run("learner", &args);
        assert_eq!(code, 2, "{args:?}: {text}");
        assert!(text.contains(dir.path().to_str().unwrap()), "names the file: {text}");
        assert_eq!(text.matches("No such file or directory").count(), 1, "says why once: {text}");
    }
    // A plan whose run has a bad config value: the refusal carries the config's own words.
    let plan = dir.path().join("bad.toml");
    std::fs::write(
        &plan,
        format!(
            "config = {:?}\nruns_dir = \"c\"\n[[run]]\nname = \"a\"\nvariant = \"ID-SP\"\nseed = 0\nupdates = 1\nset = [\"policy.beta=-1\"]\n",
            smoke_config()
        ),
    )
    .unwrap();
    let (code, text) = run("learner", &["campaign", "--plan", plan.to_str().unwrap()]);
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("run `a`") && text.contains("policy.beta"), "{text}");
}

/// A set-up short of disk refuses before the step, naming what it needs and what is free, and
/// leaves no half-made venv (a full disk used to end pip half-way with only its own OSError).
#[test]
#[ignore = "needs root: unshare --mount (scripts/test.sh runs it when root)"]
fn set_up_without_room_for_the_venv_says_so_before_starting_it() {
    let private_mounts = std::process::Command::new("unshare").args(["--mount", "true"]).status().is_ok_and(|s| s.success());
    assert!(private_mounts, "unshare --mount failed: this test needs root to mount its small disk");
    let dir = tempfile::tempdir().unwrap();
    let small = dir.path().display().to_string();
    let setup = root().join("scripts/setup.sh").display().to_string();
    // A 64 MB tmpfs, private to this mount namespace, holds a copy of the script as its clone.
    let script = format!(
        "mount -t tmpfs -o size=64m tmpfs {small} && mkdir {small}/scripts && cp {setup} {small}/scripts/ \
         && {{ {small}/scripts/setup.sh --no-build; echo \"exit=$?\"; ls -A {small}; }}"
    );
    let (code, text) = output(std::process::Command::new("unshare").args(["--mount", "--propagation", "private", "sh", "-c", &script]));
    assert_eq!(code, 0, "the small disk was not set up: {text}");
    assert!(text.contains("exit=1"), "set-up did not fail: {text}");
    assert!(text.contains("Python venv") && text.contains("needs about 9 GB free") && text.contains("which has 0 GB"), "{text}");
    assert!(!text.contains(".venv") && !text.contains("creating .venv"), "set-up started the venv it had no room for: {text}");
}
