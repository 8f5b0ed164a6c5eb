//! Helpers for the integration tests: locating binaries, run directories, child processes, metrics.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// A release binary built by scripts/setup.sh; panics with instructions when it is missing.
pub fn bin(name: &str) -> PathBuf {
    let path = root().join("target/release").join(name);
    assert!(
        path.exists(),
        "{} is missing: these tests run the real binaries; build them with scripts/setup.sh \
         (or run the suite with scripts/test.sh, which does)",
        path.display()
    );
    path
}

pub fn smoke_config() -> PathBuf {
    root().join("configs/smoke.toml")
}

/// Tests that start processes on iceoryx2 run one at a time: they inspect /dev/shm and process
/// trees, which parallel runs would confuse.
pub fn serial() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// A command with the environment the scripts give processes (lavapipe on the calling thread).
pub fn command(bin_name: &str) -> Command {
    let mut c = Command::new(bin(bin_name));
    c.current_dir(root()).env("LP_NUM_THREADS", "0").env("RUST_LOG", "info");
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        let dir = std::env::temp_dir().join("playroom-xdg-tests");
        let _ = std::fs::create_dir_all(&dir);
        c.env("XDG_RUNTIME_DIR", dir);
    }
    c
}

/// `learner launch` on the smoke profile with its own service prefix, run dir and overrides.
pub fn launch(run_dir: &Path, prefix: &str, sets: &[&str]) -> Child {
    launch_command(run_dir, prefix, sets).stdout(Stdio::null()).stderr(Stdio::null()).spawn().expect("spawn learner launch")
}

/// The command [`launch`] runs, for tests that add flags, environment or pipes.
pub fn launch_command(run_dir: &Path, prefix: &str, sets: &[&str]) -> Command {
    let mut c = command("learner");
    c.arg("launch").arg("--config").arg(smoke_config()).arg("--run-dir").arg(run_dir);
    c.args(["--set", &format!("transport.service_prefix=\"{prefix}\"")]);
    for s in sets {
        c.args(["--set", s]);
    }
    c.stdin(Stdio::null());
    c
}

/// Poll `cond` every 100 ms until it holds or `timeout` passes.
pub fn wait_for(timeout: Duration, what: &str, mut cond: impl FnMut() -> bool) {
    let start = Instant::now();
    while !cond() {
        assert!(start.elapsed() < timeout, "timed out after {timeout:?} waiting for {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Wait for a child to exit, killing it after `timeout`.
pub fn wait_exit(child: &mut Child, timeout: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            panic!("process {} did not exit within {timeout:?}", child.id());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The copies of `run` a fresh launch moved aside in `dir` (`run.replaced-<time>`).
pub fn moved_aside(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("run.replaced-"))
        .collect()
}

/// Send a signal with kill(1).
pub fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill").arg(format!("-{sig}")).arg(pid.to_string()).status().unwrap().success();
    assert!(ok, "kill -{sig} {pid} failed");
}

/// Direct children of `pid`, with their command lines, from /proc.
pub fn children(pid: u32) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(child) = entry.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else { continue };
        // Fields after the parenthesised command name: state ppid ...
        let after = &stat[stat.rfind(')').map_or(0, |i| i + 2)..];
        let ppid: u32 = after.split_whitespace().nth(1).and_then(|p| p.parse().ok()).unwrap_or(0);
        if ppid == pid {
            let cmdline = std::fs::read(entry.path().join("cmdline")).unwrap_or_default();
            out.push((child, String::from_utf8_lossy(&cmdline).replace('\0', " ")));
        }
    }
    out
}

/// The pid of the child whose command line contains every needle.
pub fn child_matching(pid: u32, needles: &[&str]) -> Option<u32> {
    children(pid).into_iter().find(|(_, cmd)| needles.iter().all(|n| cmd.contains(n))).map(|(p, _)| p)
}

/// Whether a process exists (and is not a zombie).
pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).map(|s| !s[s.rfind(')').map_or(0, |i| i + 2)..].starts_with('Z')).unwrap_or(false)
}

/// The complete rows of a run's metrics.csv (none while the file is missing), read as the
/// learner's own tools read it.
pub fn metrics(run_dir: &Path) -> learner::run_dir::Table {
    learner::run_dir::Table::read_or_empty(&run_dir.join(learner::run_dir::METRICS_CSV))
}

/// The finite values of a column, in row order (none if the table lacks the column).
pub fn column(rows: &learner::run_dir::Table, name: &str) -> Vec<f64> {
    rows.finite(name)
}

/// iceoryx2 files in /dev/shm.
pub fn shm_files() -> std::collections::BTreeSet<String> {
    std::fs::read_dir("/dev/shm")
        .map(|rd| rd.flatten().map(|e| e.file_name().to_string_lossy().to_string()).filter(|n| n.starts_with("iox2")).collect())
        .unwrap_or_default()
}

pub fn log(run_dir: &Path, name: &str) -> String {
    std::fs::read_to_string(run_dir.join("logs").join(format!("{name}.log"))).unwrap_or_default()
}

/// Lines of a log that carry `message`, as maps of their `key=value` fields.
pub fn log_events(text: &str, message: &str) -> Vec<std::collections::HashMap<String, String>> {
    text.lines()
        .filter(|l| l.contains(message))
        .map(|l| l.split_whitespace().filter_map(|w| w.split_once('=')).map(|(k, v)| (k.to_string(), v.to_string())).collect())
        .collect()
}

pub fn field(e: &std::collections::HashMap<String, String>, k: &str) -> u64 {
    e.get(k).and_then(|v| v.parse().ok()).unwrap_or_else(|| panic!("no numeric field {k} in {e:?}"))
}

/// A run directory as a finished run leaves it, made without training: the smoke profile's
/// resolved config, metrics rows, two checkpoints and a log. Returns the config it holds.
pub fn old_run(run_dir: &Path) -> protocol::Config {
    let config = protocol::Config::load(&smoke_config(), &[]).unwrap();
    config.write_resolved(run_dir).unwrap();
    std::fs::write(run_dir.join("metrics.csv"), "update,wall_s,loss_id\n1,0.500,2.1\n2,1.000,2.0\n").unwrap();
    for v in [5, 10] {
        let counters =
            learner::checkpoint::Counters { policy_version: v, variant: "ID-SP".into(), profile: "smoke".into(), ..Default::default() };
        learner::checkpoint::save(&run_dir.join("checkpoints"), &counters, format!("weights {v}").as_bytes(), 3).unwrap();
    }
    std::fs::create_dir_all(run_dir.join("logs")).unwrap();
    std::fs::write(run_dir.join("logs/learner.log"), "the old run's log\n").unwrap();
    config
}

/// Every file under `dir` (relative path → bytes), to show a directory was left as it was.
pub fn snapshot(dir: &Path) -> std::collections::BTreeMap<PathBuf, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut std::collections::BTreeMap<PathBuf, Vec<u8>>) {
        for entry in std::fs::read_dir(dir).unwrap().flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(root, &path, out);
            } else {
                out.insert(path.strip_prefix(root).unwrap().to_path_buf(), std::fs::read(&path).unwrap());
            }
        }
    }
    let mut out = std::collections::BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// Permission bits of a file or directory.
pub fn mode(path: &Path) -> u32 {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).permissions().mode() & 0o777
}

/// Run a command to its end; its exit code and stdout + stderr.
pub fn output(c: &mut Command) -> (i32, String) {
    let out = c.output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr))
}
