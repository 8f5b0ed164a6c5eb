//! The bridge between one host's iceoryx2 services and zenoh, so actors on other hosts feed a
//! learner unchanged (deploy/README.md). Each host runs one bridge:
//!
//! ```text
//!  actor host                                      learner host
//!  actors ─► iceoryx2 history ─► bridge ══ zenoh <prefix>/history ══► bridge ─► iceoryx2 history ─► learner
//!  actors ◄─ iceoryx2 weights ◄─ bridge ◄═ zenoh <prefix>/down/*  ═══ bridge ◄─ iceoryx2 weights  ◄─ learner
//!            iceoryx2 progress                                                  iceoryx2 progress
//!                                bridge ══ get <prefix>/latest/* ══► bridge (newest weights, credits, layout)
//! ```
//!
//! Every message is checked like local traffic before it is published (see [`envelope`]). Each
//! direction is one thread with its own iceoryx2 node, a loop as short as iceoryx2's examples.

pub mod actor_host;
pub mod envelope;
pub mod learner_host;
pub mod session;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use protocol::Config;
use zenoh::Wait;

pub use session::{Keys, Role};

/// One direction of a bridge: a loop over its own iceoryx2 node until `stop`.
pub type Direction = fn(&Config, &zenoh::Session, &Keys, &Counters, &AtomicBool) -> Result<()>;

/// What a bridge has carried and refused, shared by its threads.
#[derive(Debug, Default)]
pub struct Counters {
    pub slices: AtomicU64,
    pub weights: AtomicU64,
    pub progress: AtomicU64,
    pub refused: AtomicU64,
}

impl Counters {
    fn add(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// Count and log a refused message (the first, then every power of two, as the learner does).
    fn refuse(&self, what: &str, error: &dyn std::fmt::Display) {
        let n = self.refused.fetch_add(1, Ordering::Relaxed) + 1;
        if n.is_power_of_two() {
            tracing::warn!(refused = n, "refused a {what}: {error}");
        }
    }

    pub fn snapshot(&self) -> [u64; 4] {
        [&self.slices, &self.weights, &self.progress, &self.refused].map(|c| c.load(Ordering::Relaxed))
    }
}

/// The settings both sides of a run must share, sent by the learner host's bridge on request: an
/// actor host with another layout would publish slices the learner refuses, or miscount credits.
pub fn layout_of(config: &Config) -> serde_json::Value {
    let p = &config.playroom;
    serde_json::json!({
        "format_version": protocol::wire::FORMAT_VERSION,
        "image": format!("{}x{}", p.image_height, p.image_width),
        "action_dim": config.action_dim(),
        "horizon": config.policy.horizon,
        "variant": config.model.variant.name(),
        "training.actors": config.training.actors,
        "training.batch_size": config.training.batch_size,
        "transport.max_actors": config.transport.max_actors,
        "transport.max_in_flight": config.transport.max_in_flight,
    })
}

/// Run a bridge until `stop` is set or one of its directions fails. `endpoints` are where the
/// learner host listens or where an actor host connects.
pub fn run(config: &Config, role: Role, endpoints: &[String], stop: Arc<AtomicBool>) -> Result<Arc<Counters>> {
    anyhow::ensure!(!endpoints.is_empty(), "the bridge needs at least one endpoint (network.listen / network.connect)");
    check_endpoints(config, role, endpoints)?;
    refuse_a_loop(config, role)?;
    let zconfig = session::zenoh_config(&config.network, role, endpoints)?;
    let session = zenoh::open(zconfig).wait().map_err(|e| anyhow::anyhow!("opening the zenoh session on {endpoints:?}: {e}"))?;
    tracing::info!(?role, ?endpoints, prefix = %config.network.topic_prefix, zid = %session.zid(), "bridge up");
    let counters = Arc::new(Counters::default());
    let keys = Keys::new(&config.network.topic_prefix);
    let directions = match role {
        Role::Learner => learner_host::DIRECTIONS,
        Role::Actors => actor_host::DIRECTIONS,
    };
    let mut threads = Vec::new();
    for (name, direction) in directions {
        let (config, session, keys, counters, stop) = (config.clone(), session.clone(), keys.clone(), counters.clone(), stop.clone());
        let thread = std::thread::Builder::new().name(name.into()).spawn(move || direction(&config, &session, &keys, &counters, &stop));
        threads.push(thread.with_context(|| format!("starting {name}"))?);
    }
    let mut last_log = Instant::now();
    let mut outcome = Ok(());
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50));
        if threads.iter().any(|t| t.is_finished()) {
            break;
        }
        if last_log.elapsed() >= Duration::from_secs(30) {
            let [slices, weights, progress, refused] = counters.snapshot();
            tracing::info!(slices, weights, progress, refused, "bridge carried");
            last_log = Instant::now();
        }
    }
    stop.store(true, Ordering::Relaxed);
    for t in threads {
        let name = t.thread().name().unwrap_or("bridge").to_string();
        match t.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => outcome = outcome.and(Err(e.context(name))),
            Err(_) => outcome = outcome.and(Err(anyhow::anyhow!("{name} panicked"))),
        }
    }
    let _ = session.close().wait();
    outcome.map(|()| counters)
}

/// The network rules of the config (a listener off loopback needs TLS or user/password, unless
/// `network.insecure`) hold for the endpoints this bridge opens, which a caller may pass from a
/// command line rather than from the config.
fn check_endpoints(config: &Config, role: Role, endpoints: &[String]) -> Result<()> {
    let mut opened = config.clone();
    match role {
        Role::Learner => opened.network.listen = endpoints.to_vec(),
        Role::Actors => opened.network.connect = endpoints.to_vec(),
    }
    protocol::config::validate(&opened)?;
    if role == Role::Learner && opened.network.insecure {
        opened.network.insecure = false;
        if protocol::config::validate(&opened).is_err() {
            tracing::warn!(?endpoints, "listening on the network without TLS or user/password (network.insecure = true)");
        }
    }
    Ok(())
}

/// A learner host's and an actor host's bridge on the same iceoryx2 services would carry every
/// slice round in a circle, two of one role would carry it twice; on one machine two "hosts" need
/// two `transport.service_prefix`es.
fn refuse_a_loop(config: &Config, role: Role) -> Result<()> {
    let probe = protocol::transport::Transport::open(config, &format!("check-{}", role.node_prefix()))?;
    // Any other bridge on these services: of the other role it closes a circle, of the same role
    // it sends every slice (or every weight) twice.
    let mut clash = probe.alive_nodes(Role::Actors.node_prefix());
    clash.extend(probe.alive_nodes(Role::Learner.node_prefix()));
    if role == Role::Actors {
        clash.extend(probe.alive_nodes("learner@"));
    }
    anyhow::ensure!(
        clash.is_empty(),
        "{} already run on this host's iceoryx2 services (transport.service_prefix = `{}`); {} \
         here would send slices round in a circle or twice. Give this host's processes another transport.service_prefix",
        clash.join(", "),
        if role == Role::Learner { "a learner host's bridge" } else { "an actor host's bridge" },
        config.transport.service_prefix
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Endpoints given to [`run`] directly are held to the same rules as the config's, and the
    /// refusal is a config error (exit code 2), before any iceoryx2 node or zenoh session opens.
    #[test]
    fn run_refuses_an_unsecured_listener_on_the_network() {
        let config = Config::default();
        let stop = Arc::new(AtomicBool::new(false));
        let err = run(&config, Role::Learner, &["tcp/0.0.0.0:7447".into()], stop).unwrap_err();
        assert!(err.chain().any(|e| e.downcast_ref::<protocol::ConfigError>().is_some()), "{err:#}");
        let msg = format!("{err:#}");
        assert!(msg.contains("network.listen") && msg.contains("tcp/0.0.0.0:7447 is not loopback"), "{msg}");
    }
}
