//! Actors on other hosts (deploy/bridge): a learner "host" and two actor "hosts" on this machine,
//! each in its own network namespace (veth pairs, 10.213.x.y addresses of its own) and with its own
//! /dev/shm and /tmp/iceoryx2, so iceoryx2 cannot reach across and every slice, weight and credit
//! goes through zenoh, on a listener that admits only the run's user/password (a peer without
//! them gets nothing through and stops nobody). Needs root (network namespaces, mounts); without
//! it the test says so and skips, and `scripts/netns_test.sh` runs it by hand.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use crate::util::*;

const LONG: Duration = Duration::from_secs(240);

/// A network namespace with one veth end, deleted on drop (with whatever still runs in it).
struct Netns {
    name: String,
}

impl Netns {
    fn run(&self, args: &[&str]) {
        let ok = Command::new("ip").args(["-n", &self.name]).args(args).status().map(|s| s.success()).unwrap_or(false);
        assert!(ok, "ip -n {} {}", self.name, args.join(" "));
    }

    fn pids(&self) -> Vec<u32> {
        let out = Command::new("ip").args(["netns", "pids", &self.name]).output().expect("ip netns pids");
        String::from_utf8_lossy(&out.stdout).split_whitespace().filter_map(|p| p.parse().ok()).collect()
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        for pid in self.pids() {
            let _ = Command::new("kill").args(["-KILL", &pid.to_string()]).status();
        }
        let _ = Command::new("ip").args(["netns", "del", &self.name]).status();
    }
}

/// Root and iproute2 with namespace support, or the reason the test cannot run here.
fn namespaces_unavailable() -> Option<String> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Some("it needs root (CAP_NET_ADMIN for namespaces, CAP_SYS_ADMIN for private /dev/shm)".into());
    }
    let probe = format!("pr-probe-{}", std::process::id());
    let ok = Command::new("ip").args(["netns", "add", &probe]).status().map(|s| s.success()).unwrap_or(false);
    let _ = Command::new("ip").args(["netns", "del", &probe]).status();
    (!ok).then(|| "`ip netns add` failed (no iproute2, or no permission for network namespaces)".into())
}

/// The learner host `hub` and one actor host per `spokes` entry, each linked to the hub by its own
/// veth pair on 10.213.<i>.0/30 (hub .1, spoke .2).
fn topology(tag: &str, spokes: usize) -> (Netns, Vec<Netns>) {
    // Namespaces of an earlier run with this tag that was killed before its Drop ran.
    for name in std::iter::once(format!("pr-{tag}-l")).chain((1..=spokes).map(|i| format!("pr-{tag}-a{i}"))) {
        drop(Netns { name });
    }
    let hub = Netns { name: format!("pr-{tag}-l") };
    assert!(Command::new("ip").args(["netns", "add", &hub.name]).status().unwrap().success());
    hub.run(&["link", "set", "lo", "up"]);
    let mut hosts = Vec::new();
    for i in 1..=spokes {
        let host = Netns { name: format!("pr-{tag}-a{i}") };
        assert!(Command::new("ip").args(["netns", "add", &host.name]).status().unwrap().success());
        let (h, a) = (format!("pr{tag}l{i}"), format!("pr{tag}a{i}"));
        let ok = Command::new("ip")
            .args(["link", "add", &h, "netns", &hub.name, "type", "veth", "peer", "name", &a, "netns", &host.name])
            .status()
            .unwrap()
            .success();
        assert!(ok, "creating the veth pair {h} - {a}");
        hub.run(&["addr", "add", &format!("10.213.{i}.1/30"), "dev", &h]);
        hub.run(&["link", "set", &h, "up"]);
        host.run(&["addr", "add", &format!("10.213.{i}.2/30"), "dev", &a]);
        host.run(&["link", "set", &a, "up"]);
        host.run(&["link", "set", "lo", "up"]);
        hosts.push(host);
    }
    (hub, hosts)
}

/// `learner launch ...` inside `ns`, with a /dev/shm and /tmp/iceoryx2 of its own (a host).
fn launch_on(ns: &Netns, run_dir: &Path, args: &[String]) -> Child {
    let c = command("learner");
    let program = c.get_program().to_owned();
    let envs: Vec<_> = c.get_envs().map(|(k, v)| (k.to_owned(), v.map(|v| v.to_owned()))).collect();
    let mut cmd = Command::new("ip");
    cmd.current_dir(root()).args(["netns", "exec", &ns.name, "unshare", "--mount", "--propagation", "private", "sh", "-c"]);
    cmd.arg(
        "mount -t tmpfs playroom-shm /dev/shm && mkdir -p /tmp/iceoryx2 && mount -t tmpfs playroom-iox /tmp/iceoryx2 && exec \"$0\" \"$@\"",
    );
    cmd.arg(program).arg("launch").arg("--config").arg(smoke_config()).arg("--run-dir").arg(run_dir).args(args);
    for (k, v) in envs {
        if let Some(v) = v {
            cmd.env(k, v);
        }
    }
    cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::null()).spawn().expect("spawn a host's launcher")
}

/// An intruder in `ns`: a real actor host's bridge with the run's layout (`sets`) but none of its
/// credentials, connecting to `endpoint`. It runs on this machine's /dev/shm, not a host's private
/// one, so the test can hand it slices on its iceoryx2 services; its log goes to `log`.
fn intruder_on(ns: &Netns, endpoint: &str, sets: &[String], log: &Path) -> Child {
    let c = command("bridge");
    let mut cmd = Command::new("ip");
    cmd.current_dir(root()).args(["netns", "exec", &ns.name]).arg(c.get_program());
    cmd.arg("--config").arg(smoke_config()).args(["--role", "actors", "--endpoint", endpoint]);
    for s in sets {
        cmd.args(["--set", s]);
    }
    for (k, v) in c.get_envs() {
        if let Some(v) = v {
            cmd.env(k, v);
        }
    }
    let log = std::fs::File::create(log).expect("the intruder's log");
    cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(log).spawn().expect("spawn the intruder's bridge")
}

fn slices_refused(run: &Path) -> f64 {
    column(&metrics(run), "slices_refused").last().copied().expect("metrics.csv has rows")
}

fn joined(run: &Path, actor: u64) -> usize {
    log_events(&log(run, "learner"), "actor joined").iter().filter(|e| field(e, "actor") == actor).count()
}

#[test]
#[ignore = "needs root: scripts/netns_test.sh (scripts/test.sh runs it when root)"]
fn two_actor_hosts_train_a_learner_host_through_zenoh_and_survive_a_killed_actor_and_bridge() {
    if let Some(why) = namespaces_unavailable() {
        panic!("{why}; run scripts/netns_test.sh as root");
    }
    let _serial = serial();
    let tag = format!("{}", std::process::id() % 10_000);
    let (hub, hosts) = topology(&tag, 2);
    let dir = tempfile::tempdir().unwrap();
    let common =
        ["--set".to_string(), "training.actors=2".to_string(), "--set".to_string(), "transport.service_prefix=\"it-net\"".to_string()];
    // The learner host listens on its veth addresses, so it must check who connects: only the
    // users of its dictionary file may (a listener off loopback without it is refused).
    let users = dir.path().join("users.txt");
    std::fs::write(&users, "actor-host:netns-s3cret\n").unwrap();
    let learner_run = dir.path().join("learner");
    let mut learner_args =
        vec!["--local-actors".into(), "0".into(), "--listen".into(), "tcp/10.213.1.1:7447".into(), "tcp/10.213.2.1:7447".into()];
    learner_args.extend(common.clone());
    learner_args.extend(["--set".into(), format!("network.auth_dictionary_file=\"{}\"", users.display())]);
    let mut launchers = vec![launch_on(&hub, &learner_run, &learner_args)];
    let host_runs: Vec<_> = (0..2).map(|i| dir.path().join(format!("host{i}"))).collect();
    for (i, host) in hosts.iter().enumerate() {
        let mut args = vec!["--local-actors".into(), "1".into(), "--first-actor".into(), i.to_string()];
        args.extend(["--connect".into(), format!("tcp/10.213.{}.1:7447", i + 1)]);
        args.extend(common.clone());
        args.extend(["--set", "network.auth_user=\"actor-host\"", "--set", "network.auth_password=\"netns-s3cret\""].map(String::from));
        launchers.push(launch_on(host, &host_runs[i], &args));
    }

    // Both remote actors feed the learner; nothing of theirs is local to it.
    wait_for(LONG, "30 updates from the remote actors", || metrics(&learner_run).len() >= 30);
    wait_for(LONG, "both remote actors' slices", || joined(&learner_run, 0) >= 1 && joined(&learner_run, 1) >= 1);
    assert!(log(&learner_run, "bridge").contains("a remote actor joined"), "the learner host's bridge carried no slices");

    // An intruder without credentials in host 1's namespace dials the learner host's endpoint with
    // the run's layout and is handed well-formed slices of an actor id no host of this run has.
    // Without the dictionary file it would be served the learner's weights, and its slices would
    // reach the learner (that actor joined, or slices refused). Its link is refused instead, and
    // it keeps retrying while host 1, on the same address, trains on undisturbed.
    let intruder_sets = ["training.actors=2".to_string(), format!("transport.service_prefix=\"it-net-intruder-{tag}\"")];
    let intruder_config = protocol::Config::load(&smoke_config(), &intruder_sets).expect("the intruder's config");
    let intruder_log = dir.path().join("intruder.log");
    let mut intruder = intruder_on(&hosts[1], "tcp/10.213.2.1:7447", &intruder_sets, &intruder_log);
    let layout = protocol::wire::SliceLayout::new(&intruder_config);
    let stranger = intruder_config.training.actors as u64;
    let fake = slice_of(&layout, protocol::wire::SliceHeader { actor_id: stranger as u32, incarnation: 0xbad, ..layout.header() });
    let local = protocol::transport::Transport::open(&intruder_config, &format!("actor-{stranger}")).unwrap();
    let (publisher, notifier) = (local.history_publisher().unwrap(), local.history_notifier().unwrap());
    let refused = slices_refused(&learner_run);
    let host1_bridge = child_matching(launchers[2].id(), &["bridge", "--role actors"]).expect("host 1's bridge is running");
    let (before, knocking) = (metrics(&learner_run).len(), std::time::Instant::now());
    wait_for(LONG, "20 updates while the intruder retries", || {
        protocol::transport::Transport::publish_slice(&publisher, &layout, &fake).expect("handing the intruder a slice");
        let _ = notifier.notify();
        metrics(&learner_run).len() >= before + 20 && knocking.elapsed() >= Duration::from_secs(10)
    });
    assert!(
        intruder.try_wait().unwrap().is_none(),
        "the intruder's bridge died, so it tested nothing: {}",
        std::fs::read_to_string(&intruder_log).unwrap_or_default()
    );
    signal(intruder.id(), "TERM");
    assert!(wait_exit(&mut intruder, Duration::from_secs(30)).success(), "the intruder's bridge failed to stop");
    let intruder_text = std::fs::read_to_string(&intruder_log).unwrap();
    let stopped = log_events(&intruder_text, "bridge stopped");
    assert_eq!(stopped.len(), 1, "the intruder's bridge logged no counters: {intruder_text}");
    assert!(field(&stopped[0], "slices") > 0, "the intruder was handed no slices, so the refusal was not its link's: {intruder_text}");
    assert_eq!(
        (field(&stopped[0], "weights"), field(&stopped[0], "progress")),
        (0, 0),
        "the intruder received weights or credits: {intruder_text}"
    );
    assert!(!intruder_text.contains("layout matches"), "the intruder got the learner host's layout: {intruder_text}");
    assert_eq!(slices_refused(&learner_run), refused, "the intruder's slices reached the learner");
    assert_eq!(joined(&learner_run, stranger), 0, "the intruder's slices reached the learner");
    assert_eq!(
        child_matching(launchers[2].id(), &["bridge", "--role actors"]),
        Some(host1_bridge),
        "host 1's bridge restarted beside the intruder"
    );
    drop((publisher, notifier, local));

    // Kill host 0's actor: its launcher restarts it, the new incarnation rejoins, training goes on.
    let victim = child_matching(launchers[1].id(), &["actor", "--id 0"]).expect("host 0's actor is running");
    let before = metrics(&learner_run).len();
    signal(victim, "KILL");
    wait_for(LONG, "host 0's actor to rejoin", || joined(&learner_run, 0) >= 2);
    wait_for(LONG, "training to continue after the kill", || metrics(&learner_run).len() >= before + 30);

    // Stop host 0, so that from here on every update needs host 1's slices. Then kill host 1's
    // bridge: restarted, it reconnects, its actor writes off the contributions that died with the
    // old bridge (transport.credit_timeout_ms), and training goes on through it alone.
    signal(launchers[1].id(), "TERM");
    assert!(wait_exit(&mut launchers[1], Duration::from_secs(60)).success(), "host 0's launcher failed to stop");
    let bridge = child_matching(launchers[2].id(), &["bridge", "--role actors"]).expect("host 1's bridge is running");
    signal(bridge, "KILL");
    wait_for(LONG, "host 1's bridge to restart", || {
        child_matching(launchers[2].id(), &["bridge", "--role actors"]).is_some_and(|b| b != bridge)
    });
    let before = metrics(&learner_run).len();
    wait_for(LONG, "training to continue through host 1's new bridge", || metrics(&learner_run).len() >= before + 20);

    for i in [0, 2] {
        signal(launchers[i].id(), "TERM");
    }
    for i in [0, 2] {
        assert!(wait_exit(&mut launchers[i], Duration::from_secs(60)).success(), "a host's launcher failed");
    }
    for ns in std::iter::once(&hub).chain(&hosts) {
        assert!(ns.pids().is_empty(), "processes left in {}: {:?}", ns.name, ns.pids());
    }
}

/// `learner launch --listen E` and `bridge --endpoint E` replace the config's endpoints; an
/// unsecured E off loopback is refused as a bad config value would be (exit code 2), before the
/// run directory is written or any process starts.
#[test]
fn an_unsecured_listener_on_the_network_is_refused_before_anything_starts() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run_dir = dir.path().join("run");
    let prefix = format!("transport.service_prefix=\"it-net-refused-{}\"", std::process::id());
    let launch = command("learner")
        .arg("launch")
        .arg("--config")
        .arg(smoke_config())
        .arg("--run-dir")
        .arg(&run_dir)
        .args(["--set", &prefix, "--local-actors", "0", "--listen", "tcp/0.0.0.0:7447"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn learner launch");
    let bridge = command("bridge")
        .arg("--config")
        .arg(smoke_config())
        .args(["--set", &prefix, "--role", "learner", "--endpoint", "tcp/127.0.0.1:7447", "--endpoint", "tcp/0.0.0.0:7447"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn bridge");
    for (name, mut child) in [("learner launch", launch), ("bridge", bridge)] {
        let code = wait_exit(&mut child, Duration::from_secs(30)).code();
        let mut stderr = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
        assert_eq!(code, Some(2), "{name}: {stderr}");
        assert!(
            stderr.contains("network.listen: tcp/0.0.0.0:7447 is not loopback") && stderr.contains("network.insecure"),
            "{name}: {stderr}"
        );
    }
    assert!(!run_dir.exists(), "learner launch wrote {} before refusing", run_dir.display());
}

/// A self-signed CA and a server certificate for 127.0.0.1, made with the openssl CLI.
fn make_certs(dir: &Path) -> Option<()> {
    let run = |args: &[&str]| {
        Command::new("openssl")
            .current_dir(dir)
            .args(args)
            .stderr(Stdio::null())
            .stdout(Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false)
    };
    std::fs::write(dir.join("san.cnf"), "subjectAltName=IP:127.0.0.1\n").ok()?;
    let ok = run(&[
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
        "-subj",
        "/CN=playroom-test-ca",
        "-days",
        "2",
    ]) && run(&["req", "-newkey", "rsa:2048", "-nodes", "-keyout", "server.key", "-out", "server.csr", "-subj", "/CN=127.0.0.1"])
        && run(&[
            "x509",
            "-req",
            "-in",
            "server.csr",
            "-CA",
            "ca.pem",
            "-CAkey",
            "ca.key",
            "-CAcreateserial",
            "-out",
            "server.pem",
            "-days",
            "2",
            "-extfile",
            "san.cnf",
        ]);
    ok.then_some(())
}

/// The smoke profile as one "host" of a bridged run: its own iceoryx2 prefix, a shared topic.
fn bridged_host(host: &str, tag: &str, edit: impl FnOnce(&mut protocol::config::NetworkConfig)) -> protocol::Config {
    let mut c = protocol::Config::load(&smoke_config(), &[]).expect("smoke profile");
    c.transport.service_prefix = format!("it-tls-{host}-{tag}");
    c.network.topic_prefix = format!("it-tls-{tag}");
    edit(&mut c.network);
    protocol::config::validate(&c).expect("valid network config");
    c
}

/// A well-formed slice with `header` (zero actions and losses, every frame byte 7).
fn slice_of(layout: &protocol::wire::SliceLayout, header: protocol::wire::SliceHeader) -> protocol::wire::HistorySlice {
    protocol::wire::HistorySlice {
        header,
        actions: vec![0.0; layout.actions_len() / 4],
        masked_actions: vec![0.0; layout.actions_len() / 4],
        losses: vec![0.0; layout.losses_len() / 4],
        truth: Default::default(),
        frames: vec![7; layout.frames_len()],
    }
}

/// Publish slices as actor 0 on `from` until `to`'s subscriber holds one, or `within` passes.
fn slice_arrives(from: &protocol::Config, to: &protocol::Config, within: Duration) -> bool {
    use protocol::transport::Transport;
    let layout = protocol::wire::SliceLayout::new(from);
    let actor = Transport::open(from, "actor-0").unwrap();
    let (publisher, notifier) = (actor.history_publisher().unwrap(), actor.history_notifier().unwrap());
    let learner = Transport::open(to, "learner").unwrap();
    let subscriber = learner.history_subscriber().unwrap();
    let slice = slice_of(&layout, layout.header());
    let start = std::time::Instant::now();
    while start.elapsed() < within {
        Transport::publish_slice(&publisher, &layout, &slice).unwrap();
        let _ = notifier.notify();
        std::thread::sleep(Duration::from_millis(200));
        if let Some(sample) = subscriber.receive().unwrap() {
            return sample.payload().iter().rev().take(16).all(|&b| b == 7);
        }
    }
    false
}

#[test]
fn a_slice_crosses_a_tls_link_with_a_password_and_a_wrong_password_gets_nothing_through() {
    let dir = tempfile::tempdir().unwrap();
    assert!(make_certs(dir.path()).is_some(), "the openssl CLI is missing or failed (scripts/setup.sh installs it)");
    let _serial = serial();
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let endpoint = format!("tls/127.0.0.1:{port}");
    let path = |f: &str| dir.path().join(f).display().to_string();
    std::fs::write(dir.path().join("users.txt"), "actor-host:s3cret\n").unwrap();
    let tag = std::process::id().to_string();
    let learner = bridged_host("l", &tag, |n| {
        n.listen = vec![endpoint.clone()];
        n.tls_root_ca = path("ca.pem");
        n.tls_certificate = path("server.pem");
        n.tls_private_key = path("server.key");
        n.auth_dictionary_file = path("users.txt");
    });
    let actors = |host: &str, password: &str| {
        bridged_host(host, &tag, |n| {
            n.connect = vec![endpoint.clone()];
            n.tls_root_ca = path("ca.pem");
            n.auth_user = "actor-host".into();
            n.auth_password = password.into();
        })
    };
    let spawn = |config: protocol::Config, role: bridge::Role, stop: std::sync::Arc<std::sync::atomic::AtomicBool>| {
        let endpoints = vec![endpoint.clone()];
        std::thread::spawn(move || bridge::run(&config, role, &endpoints, stop))
    };
    let stop_all = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let learner_bridge = spawn(learner.clone(), bridge::Role::Learner, stop_all.clone());

    let good = actors("a", "s3cret");
    let stop_good = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let good_bridge = spawn(good.clone(), bridge::Role::Actors, stop_good.clone());
    assert!(slice_arrives(&good, &learner, Duration::from_secs(30)), "no slice crossed the TLS link with the right password");
    stop_good.store(true, std::sync::atomic::Ordering::Relaxed);
    good_bridge.join().unwrap().expect("the actor host's bridge ran cleanly");

    let bad = actors("b", "wrong");
    let stop_bad = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let bad_bridge = spawn(bad.clone(), bridge::Role::Actors, stop_bad.clone());
    assert!(!slice_arrives(&bad, &learner, Duration::from_secs(4)), "a slice crossed with a wrong password");
    stop_bad.store(true, std::sync::atomic::Ordering::Relaxed);
    let carried = bad_bridge.join().unwrap().expect("the refused host's bridge itself ran cleanly");
    assert!(carried.snapshot()[0] > 0, "the refused host's bridge was handed slices, so the refusal was the link's");
    stop_all.store(true, std::sync::atomic::Ordering::Relaxed);
    learner_bridge.join().unwrap().expect("the learner host's bridge ran cleanly");
}
