//! An actor host's bridge: this host's slices out to zenoh, the learner's weights and credits in
//! from zenoh to iceoryx2 — where this host's actors find them exactly as if the learner were local.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use protocol::Config;
use protocol::transport::{ProgressPublisher, Transport, WeightsPublisher};
use protocol::wire::SliceLayout;
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

use crate::{Counters, Direction, Keys, envelope, layout_of};

/// This host's two directions, each a thread of its own.
pub const DIRECTIONS: [(&str, Direction); 2] = [("slices-out", slices_out), ("weights-in", weights_in)];

/// iceoryx2 `history` → zenoh `<prefix>/history`, woken by the actors' history event. There is no
/// learner on this host, so this thread also removes what dead actors left behind.
fn slices_out(config: &Config, session: &Session, keys: &Keys, counters: &Counters, stop: &AtomicBool) -> Result<()> {
    let transport = Transport::open(config, "bridge-a-out")?;
    let subscriber = transport.history_subscriber()?;
    let listener = transport.history_listener()?;
    let layout = SliceLayout::new(config);
    let publisher = session
        .declare_publisher(&keys.history)
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.history))?;
    let check_every = Duration::from_millis(config.transport.dead_node_check_ms);
    let mut last_check = Instant::now();

    while !stop.load(Ordering::Relaxed) {
        let _ = listener.timed_wait(|_| {}, Duration::from_millis(100));
        while let Some(sample) = subscriber.receive().map_err(|e| anyhow::anyhow!("receiving slices: {e:?}"))? {
            let header = sample.user_header();
            if let Err(e) = header.check(sample.payload().len(), &layout, config.transport.max_actors) {
                counters.refuse("slice", &e);
                continue;
            }
            publisher.put(envelope::encode(header, sample.payload())).wait().map_err(|e| anyhow::anyhow!("sending a slice: {e}"))?;
            if counters.slices.fetch_add(1, Ordering::Relaxed) == 0 {
                tracing::info!(actor = header.actor_id, "first slice forwarded");
            }
        }
        if last_check.elapsed() >= check_every {
            let cleaned = transport.cleanup_dead_nodes();
            if cleaned > 0 {
                tracing::info!(cleaned, "removed the resources of dead processes");
            }
            last_check = Instant::now();
        }
    }
    Ok(())
}

/// This host's weights and progress publishers, standing in for the learner's.
struct Downlink {
    transport: Transport,
    weights: Option<WeightsPublisher>,
    progress: ProgressPublisher,
    notifier: iceoryx2::port::notifier::Notifier<protocol::transport::Svc>,
    last_version: Option<u64>,
    learner_incarnation: Option<u64>,
    expected_layout: serde_json::Value,
    /// Nothing is published before the learner host's layout was seen to match (and again after
    /// the learner restarts, possibly with another config).
    layout_checked: bool,
    /// Ask `latest/*` at the next turn: layout unknown, a new learner, or weights fell behind.
    ask: bool,
}

/// Credits this many updates ahead of our weights mean broadcasts were dropped: ask for the newest.
const WEIGHTS_BEHIND: u64 = 20;

impl Downlink {
    fn handle(&mut self, name: &str, bytes: &[u8], config: &Config, counters: &Counters) -> Result<()> {
        if name != "layout" && !self.layout_checked {
            return Ok(());
        }
        match name {
            "weights" => match envelope::open_weights(bytes) {
                Ok((header, payload)) if self.last_version != Some(header.policy_version) => {
                    if self.weights.is_none() {
                        self.weights = Some(self.transport.weights_publisher(payload.len())?);
                    }
                    let publisher = self.weights.as_ref().expect("created above");
                    let mut sample = publisher.loan_slice_uninit(payload.len()).context("loaning a weights sample")?;
                    *sample.user_header_mut() = header;
                    sample.write_from_slice(payload).send().context("publishing weights")?;
                    Transport::deliver_history(publisher);
                    self.last_version = Some(header.policy_version);
                    Counters::add(&counters.weights);
                }
                Ok(_) => {}
                Err(e) => counters.refuse("weight broadcast", &e),
            },
            "progress" => match envelope::open_progress(bytes, config.transport.max_actors) {
                Ok((header, _)) if self.learner_incarnation.is_some_and(|l| l != header.learner_incarnation) => {
                    tracing::info!("a new learner on the learner host; checking its layout again");
                    self.learner_incarnation = None;
                    self.layout_checked = false;
                    self.ask = true;
                }
                Ok((header, credits)) => {
                    self.learner_incarnation = Some(header.learner_incarnation);
                    if header.policy_version > self.last_version.unwrap_or(0) + WEIGHTS_BEHIND {
                        self.ask = true;
                    }
                    let mut sample = self.progress.loan_slice_uninit(credits.len()).context("loaning a progress sample")?;
                    *sample.user_header_mut() = header;
                    sample.write_from_slice(&credits).send().context("publishing progress")?;
                    let _ = self.notifier.notify();
                    Counters::add(&counters.progress);
                }
                Err(e) => counters.refuse("progress notice", &e),
            },
            "layout" => {
                let theirs: serde_json::Value = serde_json::from_slice(bytes).context("the learner host's layout")?;
                let differ: Vec<String> = self
                    .expected_layout
                    .as_object()
                    .expect("layout_of is an object")
                    .iter()
                    .filter(|(k, v)| theirs.get(k.as_str()) != Some(v))
                    .map(|(k, v)| format!("{k}: here {v}, learner host {}", theirs.get(k.as_str()).unwrap_or(&serde_json::Value::Null)))
                    .collect();
                anyhow::ensure!(differ.is_empty(), "this host's config does not match the learner host's: {}", differ.join("; "));
                if !self.layout_checked {
                    tracing::info!("the learner host's layout matches this host's");
                }
                self.layout_checked = true;
            }
            _ => {}
        }
        Ok(())
    }
}

/// zenoh `<prefix>/down/*` → iceoryx2 `weights` and `progress`. After `network.refresh_ms` of
/// silence (at start, after a restart or an outage) it asks for `<prefix>/latest/*`.
fn weights_in(config: &Config, session: &Session, keys: &Keys, counters: &Counters, stop: &AtomicBool) -> Result<()> {
    let transport = Transport::open(config, "bridge-a-in")?;
    let mut down = Downlink {
        progress: transport.progress_publisher()?,
        notifier: transport.progress_notifier()?,
        transport,
        weights: None,
        last_version: None,
        learner_incarnation: None,
        expected_layout: layout_of(config),
        layout_checked: false,
        ask: true,
    };
    let subscriber = session.declare_subscriber(&keys.down).wait().map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.down))?;
    let refresh = Duration::from_millis(config.network.refresh_ms);
    let check_every = Duration::from_millis(config.transport.dead_node_check_ms);
    let (mut heard, mut last_check) = (None::<Instant>, Instant::now());
    let name_of = |key: &str| key.rsplit('/').next().unwrap_or("").to_string();

    while !stop.load(Ordering::Relaxed) {
        if down.ask || heard.is_none_or(|t| t.elapsed() >= refresh) {
            let have = down.last_version.map(|v| format!("?v={v}")).unwrap_or_default();
            let replies = session
                .get(format!("{}/*{have}", keys.latest))
                .timeout(refresh)
                .wait()
                .map_err(|e| anyhow::anyhow!("asking {}/*: {e}", keys.latest))?;
            let mut answers = Vec::new();
            while let Ok(reply) = replies.recv() {
                if let Ok(sample) = reply.result() {
                    answers.push((name_of(sample.key_expr().as_str()), sample.payload().to_bytes().into_owned()));
                }
            }
            // The layout first: weights and credits wait for it (replies come in any order).
            answers.sort_by_key(|(name, _)| name != "layout");
            down.ask = !answers.iter().any(|(name, _)| name == "layout");
            for (name, bytes) in answers {
                down.handle(&name, &bytes, config, counters)?;
            }
            heard = Some(Instant::now());
        }
        if let Some(sample) = subscriber.recv_timeout(Duration::from_millis(50)).map_err(|e| anyhow::anyhow!("{e}"))? {
            down.handle(&name_of(sample.key_expr().as_str()), &sample.payload().to_bytes(), config, counters)?;
            heard = Some(Instant::now());
        }
        // Actors that (re)started since the last send get the newest weights and credits.
        if last_check.elapsed() >= check_every {
            if let Some(w) = &down.weights {
                Transport::deliver_history(w);
            }
            Transport::deliver_history(&down.progress);
            last_check = Instant::now();
        }
    }
    Ok(())
}
