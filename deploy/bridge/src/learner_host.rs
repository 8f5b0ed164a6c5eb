//! The learner host's bridge: slices from zenoh into iceoryx2 `history`, the learner's weights and
//! credits from iceoryx2 out to zenoh, and the newest of each for actor hosts that ask.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result};
use protocol::Config;
use protocol::transport::{HistoryPublisher, Transport};
use protocol::wire::SliceLayout;
use zenoh::bytes::ZBytes;
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

use crate::{Counters, Direction, Keys, envelope, layout_of};

/// This host's two directions, each a thread of its own.
pub const DIRECTIONS: [(&str, Direction); 2] = [("slices-in", slices_in), ("weights-out", weights_out)];

/// zenoh `<prefix>/history` → iceoryx2 `history`. One publisher per remote actor id: each then has
/// the queue on the learner's subscriber that a local actor's publisher has, sized for exactly
/// one actor's contributions in flight.
fn slices_in(config: &Config, session: &Session, keys: &Keys, counters: &Counters, stop: &AtomicBool) -> Result<()> {
    let transport = Transport::open(config, "bridge-l-in")?;
    let notifier = transport.history_notifier()?;
    let layout = SliceLayout::new(config);
    let mut publishers: HashMap<u32, HistoryPublisher> = HashMap::new();
    let subscriber =
        session.declare_subscriber(&keys.history).wait().map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.history))?;

    while !stop.load(Ordering::Relaxed) {
        let Some(sample) = subscriber.recv_timeout(Duration::from_millis(100)).map_err(|e| anyhow::anyhow!("{e}"))? else {
            continue;
        };
        let bytes = sample.payload().to_bytes();
        let (header, payload) = match envelope::open_slice(&bytes, &layout, config.transport.max_actors) {
            Ok(opened) => opened,
            Err(e) => {
                counters.refuse("slice", &e);
                continue;
            }
        };
        let publisher = match publishers.entry(header.actor_id) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => {
                tracing::info!(actor = header.actor_id, "a remote actor joined");
                e.insert(transport.history_publisher()?)
            }
        };
        let mut out = publisher.loan_slice_uninit(payload.len()).context("loaning a slice sample")?;
        *out.user_header_mut() = header;
        out.write_from_slice(payload).send().context("publishing a remote slice")?;
        let _ = notifier.notify();
        Counters::add(&counters.slices);
    }
    Ok(())
}

/// iceoryx2 `weights` and `progress` → zenoh `<prefix>/down/*`, woken by the learner's progress
/// event; the newest of each is kept to answer `<prefix>/latest/*`.
fn weights_out(config: &Config, session: &Session, keys: &Keys, counters: &Counters, stop: &AtomicBool) -> Result<()> {
    let transport = Transport::open(config, "bridge-l-out")?;
    let weights = transport.weights_subscriber()?;
    let progress = transport.progress_subscriber()?;
    let listener = transport.progress_listener()?;
    fn zerr(what: &'static str) -> impl Fn(zenoh::Error) -> anyhow::Error {
        move |e| anyhow::anyhow!("{what}: {e}")
    }
    // Weights may drop under congestion (the next update brings newer ones); credits must not.
    let weights_pub =
        session.declare_publisher(&keys.weights).congestion_control(CongestionControl::Drop).wait().map_err(zerr("weights publisher"))?;
    let progress_pub = session
        .declare_publisher(&keys.progress)
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(zerr("progress publisher"))?;
    let queryable = session.declare_queryable(format!("{}/*", keys.latest)).wait().map_err(zerr("latest queryable"))?;
    let layout = layout_of(config).to_string();
    // The newest weights (with their policy version) and credits, for actor hosts that ask.
    let (mut latest_weights, mut latest_progress): (Option<(u64, ZBytes)>, Option<ZBytes>) = (None, None);
    // Both services queue one sample per subscriber (newest wins), so one receive drains each.
    let rx = |e: iceoryx2::port::ReceiveError| anyhow::anyhow!("receiving from the learner: {e:?}");

    while !stop.load(Ordering::Relaxed) {
        let _ = listener.timed_wait(|_| {}, Duration::from_millis(20));
        if let Some(sample) = weights.receive().map_err(rx)? {
            let msg = ZBytes::from(envelope::encode(sample.user_header(), sample.payload()));
            weights_pub.put(msg.clone()).wait().map_err(zerr("sending weights"))?;
            latest_weights = Some((sample.user_header().policy_version, msg));
            Counters::add(&counters.weights);
        }
        if let Some(sample) = progress.receive().map_err(rx)? {
            let msg = ZBytes::from(envelope::encode(sample.user_header(), bytemuck::cast_slice(sample.payload())));
            progress_pub.put(msg.clone()).wait().map_err(zerr("sending progress"))?;
            latest_progress = Some(msg);
            Counters::add(&counters.progress);
        }
        while let Ok(Some(query)) = queryable.try_recv() {
            // `?v=N`: the asker holds weights of version N already; a blob is megabytes.
            let has: Option<u64> = query.parameters().get("v").and_then(|v| v.parse().ok());
            let weights = latest_weights.as_ref().filter(|(v, _)| Some(*v) != has).map(|(_, w)| w.clone());
            let replies = [("layout", Some(ZBytes::from(layout.clone()))), ("weights", weights), ("progress", latest_progress.clone())];
            for (name, msg) in replies {
                if let Some(msg) = msg {
                    let key = format!("{}/{name}", keys.latest);
                    if let Err(e) = query.reply(&key, msg).wait() {
                        tracing::warn!("answering {key}: {e}");
                    }
                }
            }
        }
    }
    Ok(())
}
