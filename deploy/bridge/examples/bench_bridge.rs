//! Remote against local delivery: a history slice from an actor's loaned sample to a
//! learner's readable view, (a) through iceoryx2 on one host, as the product uses it, and (b)
//! through the bridges: actor host iceoryx2 → bridge → zenoh TCP over loopback → bridge → learner
//! host iceoryx2. Both bridges run in this process with their own service prefixes, so the two
//! "hosts" share nothing but the TCP connection. Latency with one slice in flight; throughput with
//! the window an actor's credits allow. The remote figure includes loopback TCP, not a real network.
//!
//! cargo run --release -p playroom-bridge --example bench_bridge -- [--config F]... [--json FILE]

#[path = "../../../shared/model/examples/common/measure.rs"]
mod measure;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use measure::{Figures, measure, sample_slice};
use protocol::Config;
use protocol::transport::Transport;
use protocol::wire::SliceLayout;
use serde_json::{Map, Value, json};

#[derive(Parser)]
struct Args {
    #[arg(long, default_values = ["configs/cpu.toml", "configs/paper.toml"])]
    config: Vec<PathBuf>,
    /// Slices timed per measurement (after 50 warm-up slices).
    #[arg(long, default_value_t = 1000)]
    messages: usize,
    /// Loopback TCP port of the learner-side bridge.
    #[arg(long, default_value_t = 17447)]
    port: u16,
    #[arg(long)]
    json: Option<PathBuf>,
}

fn host_config(path: &std::path::Path, host: &str, port: u16) -> anyhow::Result<Config> {
    let mut config = Config::load(path, &[])?;
    config.transport.service_prefix = format!("bench-{host}-{}", std::process::id());
    config.network.topic_prefix = format!("bench-{}", std::process::id());
    config.network.listen = vec![format!("tcp/127.0.0.1:{port}")];
    config.network.connect = config.network.listen.clone();
    Ok(config)
}

/// An actor on `from`'s host publishes; a learner on `to`'s host receives (the same host: local).
fn deliver(from: &Config, to: &Config, n: usize) -> anyhow::Result<Figures> {
    let layout = SliceLayout::new(from);
    let mut slice = sample_slice(from);
    let actor = Transport::open(from, "actor-0")?;
    let publisher = actor.history_publisher()?;
    let notifier = actor.history_notifier()?;
    let send = |i: u64| {
        slice.header.step = i;
        Transport::publish_slice(&publisher, &layout, &slice).expect("publish");
        let _ = notifier.notify();
    };
    let make_receive = || {
        let learner = Transport::open(to, "learner").expect("learner node");
        let subscriber = learner.history_subscriber().expect("subscriber");
        move |i: u64| loop {
            if let Some(sample) = subscriber.receive().expect("receive") {
                assert_eq!(sample.user_header().step, i, "slices arrive in order, none lost");
                std::hint::black_box(sample.payload()[layout.payload_len() - 1]);
                let _ = &learner;
                break;
            }
            std::hint::spin_loop();
        }
    };
    // The window an actor's credits allow: max_in_flight contributions of slices_per_actor slices.
    let window = (from.transport.max_in_flight * from.slices_per_actor()) as u64;
    Ok(measure(n, window, send, make_receive))
}

fn main() -> anyhow::Result<()> {
    protocol::logging::init();
    let args = Args::parse();
    let mut out = Map::new();
    for path in &args.config {
        let actor_host = host_config(path, "a", args.port)?;
        let learner_host = host_config(path, "l", args.port)?;
        let profile = actor_host.profile.clone();
        let local = deliver(&actor_host, &actor_host, args.messages)?;

        let stop = Arc::new(AtomicBool::new(false));
        let bridges: Vec<_> = [(learner_host.clone(), bridge::Role::Learner), (actor_host.clone(), bridge::Role::Actors)]
            .into_iter()
            .map(|(config, role)| {
                let stop = stop.clone();
                let endpoints = if role == bridge::Role::Learner { config.network.listen.clone() } else { config.network.connect.clone() };
                std::thread::spawn(move || bridge::run(&config, role, &endpoints, stop))
            })
            .collect();
        // Let the bridges open their ports and zenoh connect before timing.
        std::thread::sleep(Duration::from_secs(2));
        let remote = deliver(&actor_host, &learner_host, args.messages);
        stop.store(true, Ordering::Relaxed);
        for b in bridges {
            b.join().map_err(|_| anyhow::anyhow!("a bridge panicked"))?.context("bridge")?;
        }
        let remote = remote?;
        let bytes = SliceLayout::new(&actor_host).payload_len();
        println!("profile {profile}: slice {bytes} bytes");
        println!("  local (iceoryx2)           p50 {:8.1} µs  p99 {:8.1} µs  {:8.0} slices/s", local.p50_us, local.p99_us, local.per_s);
        println!("  remote (bridge+zenoh TCP)  p50 {:8.1} µs  p99 {:8.1} µs  {:8.0} slices/s", remote.p50_us, remote.p99_us, remote.per_s);
        println!(
            "  added latency p50 {:.1} µs ({:.1}x local); remote throughput {:.2} of local, {:.1} MB/s",
            remote.p50_us - local.p50_us,
            remote.p50_us / local.p50_us,
            remote.per_s / local.per_s,
            remote.per_s * bytes as f64 / 1e6
        );
        for (way, f) in [("local", local), ("remote", remote)] {
            out.insert(format!("bridge_{way}_p50_us_slice_{profile}"), json!(f.p50_us));
            out.insert(format!("bridge_{way}_p99_us_slice_{profile}"), json!(f.p99_us));
            out.insert(format!("bridge_{way}_slices_per_s_{profile}"), json!(f.per_s));
        }
        out.insert(format!("bridge_added_latency_us_p50_{profile}"), json!(remote.p50_us - local.p50_us));
        out.insert(format!("bridge_throughput_vs_local_{profile}"), json!(remote.per_s / local.per_s));
        out.insert(format!("bridge_remote_mb_per_s_{profile}"), json!(remote.per_s * bytes as f64 / 1e6));
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&Value::Object(out))?).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
