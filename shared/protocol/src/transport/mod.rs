//! The one place that opens iceoryx2 services. Every process opens every service through
//! [`Transport::open`], with sizes derived from the same config, so 16 actors fit and a process whose
//! config disagrees gets a clear error instead of a silent mismatch.
//!
//! Services, each named `<transport.service_prefix>/<name>`:
//! - `history` (pub-sub `[u8]` + [`SliceHeader`]): actors → learner, one sample per history slice;
//!   plus an event service of the same name on which actors notify after each contribution and
//!   which reports dead nodes.
//! - `weights` (pub-sub `[u8]` + [`WeightsHeader`], history 1): learner → actors, newest only, so an
//!   actor that (re)starts gets the current weights at once.
//! - `progress` (pub-sub `[u64]` + [`ProgressHeader`], history 1): learner → actors, consumed
//!   contributions per actor (backpressure credits); plus an event service to wake waiting actors.
//! - `preview` (pub-sub `[u8]` + [`PreviewHeader`]): actors → the live page (`learner watch`), the
//!   newest few per actor; overflow replaces the oldest, so a slow or dead page never holds an actor.

use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::AttributeVerifier;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::Config;
use crate::wire::{
    FORMAT_VERSION, HistorySlice, Preview, PreviewHeader, PreviewLayout, ProgressHeader, SliceHeader, SliceLayout, WeightsHeader,
};

mod ports;
pub use ports::{ActorPorts, LearnerPorts};

pub type Svc = ipc::Service;
pub type HistoryPublisher = Publisher<Svc, [u8], SliceHeader>;
pub type HistorySubscriber = Subscriber<Svc, [u8], SliceHeader>;
pub type WeightsPublisher = Publisher<Svc, [u8], WeightsHeader>;
pub type WeightsSubscriber = Subscriber<Svc, [u8], WeightsHeader>;
pub type ProgressPublisher = Publisher<Svc, [u64], ProgressHeader>;
pub type ProgressSubscriber = Subscriber<Svc, [u64], ProgressHeader>;
pub type PreviewPublisher = Publisher<Svc, [u8], PreviewHeader>;
pub type PreviewSubscriber = Subscriber<Svc, [u8], PreviewHeader>;

/// What a preview shows, borrowed from the actor: the ground truth of o_t, a_t, o_{t−1} if the
/// scene has one, and o_t.
#[derive(Debug, Clone, Copy)]
pub struct PreviewView<'a> {
    pub truth: &'a crate::GroundTruth,
    pub action: &'a [f32],
    pub previous: Option<&'a [u8]>,
    pub frame: &'a [u8],
}

/// Event ids on the `history` and `progress` event services.
pub const EVENT_DATA: usize = 1;
pub const EVENT_NOTIFIER_DEAD: usize = 2;

/// Ports beyond the configured actors: a restarted learner overlapping its dead predecessor, tools
/// such as a bridge or a monitor.
const SPARE_PORTS: usize = 4;

#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("iceoryx2 node `{name}`: {message}")]
    Node { name: String, message: String },
    #[error(
        "service `{service}` could not be opened: {message}. If another run with a different config \
         (image size, action_dim, horizon, transport.max_actors) is using the same \
         transport.service_prefix, stop it or choose another prefix"
    )]
    Service { service: String, message: String },
    #[error("port on `{service}`: {message}")]
    Port { service: String, message: String },
}

/// Sizes of every service, derived from the config alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sizes {
    pub max_actors: usize,
    pub max_nodes: usize,
    /// Per publisher→subscriber queue on `history`: every slice an actor may have in flight.
    pub history_buffer: usize,
    pub slice_payload: usize,
    pub progress_len: usize,
    pub preview_payload: usize,
}

impl Sizes {
    pub fn new(config: &Config) -> Self {
        let max_actors = config.transport.max_actors;
        Sizes {
            max_actors,
            max_nodes: max_actors + SPARE_PORTS + 2,
            history_buffer: config.transport.max_in_flight * config.slices_per_actor() + 1,
            slice_payload: SliceLayout::new(config).payload_len(),
            progress_len: crate::wire::credits::payload_len(max_actors),
            preview_payload: PreviewLayout::new(config).payload_len(),
        }
    }
}

/// A process's node and the factories of every service, opened with the same sizes everywhere.
pub struct Transport {
    pub node: Node<Svc>,
    pub sizes: Sizes,
    prefix: String,
    history: publish_subscribe::PortFactory<Svc, [u8], SliceHeader>,
    history_events: event::PortFactory<Svc>,
    weights: publish_subscribe::PortFactory<Svc, [u8], WeightsHeader>,
    progress: publish_subscribe::PortFactory<Svc, [u64], ProgressHeader>,
    progress_events: event::PortFactory<Svc>,
    preview: publish_subscribe::PortFactory<Svc, [u8], PreviewHeader>,
}

impl std::fmt::Debug for Transport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Transport").field("prefix", &self.prefix).field("sizes", &self.sizes).finish()
    }
}

fn service_name(prefix: &str, name: &str) -> Result<ServiceName, TransportError> {
    let full = format!("{prefix}/{name}");
    full.as_str().try_into().map_err(|e| TransportError::Service { service: full.clone(), message: format!("invalid name: {e:?}") })
}

fn attributes(config: &Config) -> Vec<(&'static str, String)> {
    let p = &config.playroom;
    vec![
        ("format_version", FORMAT_VERSION.to_string()),
        ("image", format!("{}x{}", p.image_height, p.image_width)),
        ("action_dim", config.action_dim().to_string()),
        ("horizon", config.policy.horizon.to_string()),
        ("max_actors", config.transport.max_actors.to_string()),
    ]
}

/// iceoryx2's defaults, given explicitly: every process then agrees without a config file, and
/// none logs the "no config file was loaded" warning.
fn iceoryx_config() -> &'static iceoryx2::config::Config {
    static CONFIG: std::sync::OnceLock<iceoryx2::config::Config> = std::sync::OnceLock::new();
    CONFIG.get_or_init(iceoryx2::config::Config::default)
}

/// Remove iceoryx2's node-counter segment once no node of any process is left on this machine.
/// iceoryx2 keeps that one segment (`/dev/shm/iox2_*.global_mgmt`) on purpose; a stopped run should
/// leave nothing behind. Returns true if it removed it.
pub fn remove_idle_global_segment() -> bool {
    if registered_nodes() > 0 {
        return false;
    }
    let Ok(entries) = std::fs::read_dir("/dev/shm") else { return false };
    let mut removed = false;
    for e in entries.flatten() {
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.starts_with("iox2_") && name.ends_with(".global_mgmt") {
            removed |= std::fs::remove_file(e.path()).is_ok();
        }
    }
    removed
}

/// Nodes of any process registered with iceoryx2 on this machine, alive or dead.
pub fn registered_nodes() -> usize {
    let mut nodes = 0;
    let _ = Node::<Svc>::list(iceoryx_config(), |_| {
        nodes += 1;
        CallbackProgression::Continue
    });
    nodes
}

/// The node name of actor `id`'s process with `incarnation`: the learner reads both back
/// ([`parse_actor_node_name`] over [`Transport::alive_nodes`]) to tell whether an actor id's
/// previous incarnation is still alive.
pub fn actor_node_name(id: u32, incarnation: u64) -> String {
    format!("actor-{id}.{incarnation:016x}")
}

/// (id, incarnation) from a node name written by [`actor_node_name`] (with its `@prefix`).
pub fn parse_actor_node_name(name: &str) -> Option<(u32, u64)> {
    let (id, incarnation) = name.strip_prefix("actor-")?.split('@').next()?.split_once('.')?;
    Some((id.parse().ok()?, u64::from_str_radix(incarnation, 16).ok()?))
}

/// What of one run is still registered with iceoryx2 on this machine: its nodes (`*@prefix`,
/// alive or dead) and its services (`prefix/...`). Empty once every process of the run has stopped
/// and its resources are cleaned up — unlike a look at /dev/shm, this ignores other runs.
pub fn leftovers(prefix: &str) -> Vec<String> {
    use iceoryx2::service::Service as _;
    let mut out = Vec::new();
    let suffix = format!("@{prefix}");
    let _ = Node::<Svc>::list(iceoryx_config(), |state| {
        let details = match &state {
            NodeState::Alive(v) => v.details().clone(),
            NodeState::Dead(v) => v.details().clone(),
            _ => None,
        };
        if let Some(name) = details.map(|d| d.name().to_string()).filter(|n| n.ends_with(&suffix)) {
            out.push(format!("node {name}"));
        }
        CallbackProgression::Continue
    });
    let service_prefix = format!("{prefix}/");
    let _ = Svc::list(iceoryx_config(), |d| {
        let name = d.static_details.name().to_string();
        if name.starts_with(&service_prefix) {
            out.push(format!("service {name}"));
        }
        CallbackProgression::Continue
    });
    out
}

impl Transport {
    /// Create this process's node (named e.g. `actor-3` or `learner`) and open every service.
    /// Opening also removes the resources of processes that died without cleaning up.
    /// The node is named `<node_name>@<service_prefix>`, so runs that share a machine count only
    /// their own processes.
    pub fn open(config: &Config, node_name: &str) -> Result<Transport, TransportError> {
        let full_name = format!("{node_name}@{}", config.transport.service_prefix);
        let node_err = |message: String| TransportError::Node { name: full_name.clone(), message };
        let name: NodeName = full_name.as_str().try_into().map_err(|e| node_err(format!("invalid name: {e:?}")))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(iceoryx_config())
            // Termination is judged by crate::termination alone: iceoryx2's own check reads a slot
            // that a later signal overwrites (see there).
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| node_err(format!("{e:?}")))?;
        crate::termination::install().map_err(|e| node_err(format!("installing the SIGINT/SIGTERM handlers: {e}")))?;
        let sizes = Sizes::new(config);
        let prefix = config.transport.service_prefix.clone();

        // The layout the payloads follow is stored with the service; an opener with another layout
        // fails with IncompatibleAttributes rather than exchanging slices it would refuse.
        // open_or_create defines the required attributes when it creates the service.
        let mut verify = AttributeVerifier::new();
        for (key, value) in attributes(config) {
            let (k, v) = (key.try_into().expect("short key"), value.as_str().try_into().expect("short value"));
            verify = verify.require(&k, &v).expect("few attributes");
        }

        let svc_err = |service: &str, e: &dyn std::fmt::Debug| TransportError::Service {
            service: format!("{prefix}/{service}"),
            message: format!("{e:?}"),
        };
        let history = node
            .service_builder(&service_name(&prefix, "history")?)
            .publish_subscribe::<[u8]>()
            .user_header::<SliceHeader>()
            .payload_alignment(Alignment::new(8).expect("power of two"))
            .max_publishers(sizes.max_actors + SPARE_PORTS)
            .max_subscribers(SPARE_PORTS)
            .max_nodes(sizes.max_nodes)
            .subscriber_max_buffer_size(sizes.history_buffer)
            .subscriber_max_borrowed_samples(2)
            .history_size(0)
            // Training data is never overwritten; actors use DiscardData so a full or dead learner
            // never blocks them (RetryUntilDelivered would: a kill -9'd learner's connection stays open
            // until dead-node cleanup), and credits keep the queues from filling.
            .enable_safe_overflow(false)
            .open_or_create_with_attributes(&verify)
            .map_err(|e| svc_err("history", &e))?;
        let history_events = Self::events(&node, &prefix, "history", &sizes)?;
        let weights = node
            .service_builder(&service_name(&prefix, "weights")?)
            .publish_subscribe::<[u8]>()
            .user_header::<WeightsHeader>()
            .payload_alignment(Alignment::new(8).expect("power of two"))
            .max_publishers(SPARE_PORTS)
            .max_subscribers(sizes.max_actors + SPARE_PORTS)
            .max_nodes(sizes.max_nodes)
            .subscriber_max_buffer_size(1)
            .subscriber_max_borrowed_samples(1)
            .history_size(1)
            .enable_safe_overflow(true)
            .open_or_create_with_attributes(&verify)
            .map_err(|e| svc_err("weights", &e))?;
        let progress = node
            .service_builder(&service_name(&prefix, "progress")?)
            .publish_subscribe::<[u64]>()
            .user_header::<ProgressHeader>()
            .max_publishers(SPARE_PORTS)
            .max_subscribers(sizes.max_actors + SPARE_PORTS)
            .max_nodes(sizes.max_nodes)
            .subscriber_max_buffer_size(1)
            .subscriber_max_borrowed_samples(1)
            .history_size(1)
            .enable_safe_overflow(true)
            .open_or_create_with_attributes(&verify)
            .map_err(|e| svc_err("progress", &e))?;
        let progress_events = Self::events(&node, &prefix, "progress", &sizes)?;
        let preview = node
            .service_builder(&service_name(&prefix, "preview")?)
            .publish_subscribe::<[u8]>()
            .user_header::<PreviewHeader>()
            .payload_alignment(Alignment::new(8).expect("power of two"))
            .max_publishers(sizes.max_actors + SPARE_PORTS)
            .max_subscribers(SPARE_PORTS)
            .max_nodes(sizes.max_nodes)
            .subscriber_max_buffer_size(2)
            .subscriber_max_borrowed_samples(1)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create_with_attributes(&verify)
            .map_err(|e| svc_err("preview", &e))?;
        Ok(Transport { node, sizes, prefix, history, history_events, weights, progress, progress_events, preview })
    }

    fn events(node: &Node<Svc>, prefix: &str, name: &str, sizes: &Sizes) -> Result<event::PortFactory<Svc>, TransportError> {
        node.service_builder(&service_name(prefix, name)?)
            .event()
            .max_notifiers(sizes.max_actors + SPARE_PORTS)
            .max_listeners(sizes.max_actors + SPARE_PORTS)
            .max_nodes(sizes.max_nodes)
            .notifier_dead_event(EventId::new(EVENT_NOTIFIER_DEAD))
            .open_or_create()
            .map_err(|e| TransportError::Service { service: format!("{prefix}/{name} (event)"), message: format!("{e:?}") })
    }

    fn port_err(&self, service: &str, e: &dyn std::fmt::Debug) -> TransportError {
        TransportError::Port { service: format!("{}/{service}", self.prefix), message: format!("{e:?}") }
    }

    /// An actor's slice publisher: one slice per sample; drops rather than blocks when the learner's
    /// queue is full or the learner is gone.
    pub fn history_publisher(&self) -> Result<HistoryPublisher, TransportError> {
        self.history
            .publisher_builder()
            .initial_max_slice_len(self.sizes.slice_payload)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(2)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| self.port_err("history", &e))
    }

    pub fn history_subscriber(&self) -> Result<HistorySubscriber, TransportError> {
        self.history.subscriber_builder().create().map_err(|e| self.port_err("history", &e))
    }

    pub fn history_notifier(&self) -> Result<Notifier<Svc>, TransportError> {
        self.notifier_on(&self.history_events, "history")
    }

    pub fn history_listener(&self) -> Result<Listener<Svc>, TransportError> {
        self.listener_on(&self.history_events, "history")
    }

    fn notifier_on(&self, events: &event::PortFactory<Svc>, name: &str) -> Result<Notifier<Svc>, TransportError> {
        events
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_DATA))
            .create()
            .map_err(|e| self.port_err(&format!("{name} (event)"), &e))
    }

    fn listener_on(&self, events: &event::PortFactory<Svc>, name: &str) -> Result<Listener<Svc>, TransportError> {
        events.listener_builder().create().map_err(|e| self.port_err(&format!("{name} (event)"), &e))
    }

    /// The learner's weight publisher, sized for blobs of `max_len` bytes. Preallocation is capped:
    /// subscribers copy weights out at once, so a handful of chunks suffices (iceoryx2's default,
    /// a chunk per subscriber buffer and borrow slot, would take gigabytes of /dev/shm for 20 MB weights).
    pub fn weights_publisher(&self, max_len: usize) -> Result<WeightsPublisher, TransportError> {
        self.weights
            .publisher_builder()
            .initial_max_slice_len(max_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(1)
            .override_sample_preallocation(|_| 4)
            .create()
            .map_err(|e| self.port_err("weights", &e))
    }

    pub fn weights_subscriber(&self) -> Result<WeightsSubscriber, TransportError> {
        self.weights.subscriber_builder().create().map_err(|e| self.port_err("weights", &e))
    }

    pub fn progress_publisher(&self) -> Result<ProgressPublisher, TransportError> {
        self.progress
            .publisher_builder()
            .initial_max_slice_len(self.sizes.progress_len)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| self.port_err("progress", &e))
    }

    pub fn progress_subscriber(&self) -> Result<ProgressSubscriber, TransportError> {
        self.progress.subscriber_builder().create().map_err(|e| self.port_err("progress", &e))
    }

    pub fn progress_notifier(&self) -> Result<Notifier<Svc>, TransportError> {
        self.notifier_on(&self.progress_events, "progress")
    }

    pub fn progress_listener(&self) -> Result<Listener<Svc>, TransportError> {
        self.listener_on(&self.progress_events, "progress")
    }

    /// An actor's preview publisher for the live page: one loan at a time, and a full page queue
    /// loses its oldest preview instead of making the actor wait.
    pub fn preview_publisher(&self) -> Result<PreviewPublisher, TransportError> {
        self.preview
            .publisher_builder()
            .initial_max_slice_len(self.sizes.preview_payload)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| self.port_err("preview", &e))
    }

    pub fn preview_subscriber(&self) -> Result<PreviewSubscriber, TransportError> {
        self.preview.subscriber_builder().create().map_err(|e| self.port_err("preview", &e))
    }

    /// Publishers currently registered on `history` (alive actors, after dead-node cleanup).
    pub fn history_publishers(&self) -> usize {
        self.history.dynamic_config().number_of_publishers()
    }

    /// Remove what processes that died without cleaning up left behind, and report how many.
    pub fn cleanup_dead_nodes(&self) -> usize {
        self.node.try_cleanup_dead_nodes().cleanups as usize
    }

    /// Names of this run's alive nodes on this machine whose role starts with `role` (e.g. `actor-`).
    pub fn alive_nodes(&self, role: &str) -> Vec<String> {
        let suffix = format!("@{}", self.prefix);
        let mut names = Vec::new();
        let _ = Node::<Svc>::list(self.node.config(), |state| {
            if let NodeState::Alive(view) = state
                && let Some(details) = view.details().as_ref()
            {
                let name = details.name().to_string();
                if name.starts_with(role) && name.ends_with(&suffix) {
                    names.push(name);
                }
            }
            CallbackProgression::Continue
        });
        names
    }

    /// Write one slice straight into a loaned shared-memory sample and send it: the actor's path,
    /// and the one the transport benchmarks time.
    pub fn publish_slice(publisher: &HistoryPublisher, layout: &SliceLayout, slice: &HistorySlice) -> Result<usize, TransportError> {
        let err = |e: &dyn std::fmt::Debug| TransportError::Port { service: "history".into(), message: format!("{e:?}") };
        let mut sample = publisher.loan_slice_uninit(layout.payload_len()).map_err(|e| err(&e))?;
        *sample.user_header_mut() = slice.header;
        slice.write_payload(layout, sample.payload_mut());
        // SAFETY: write_payload initialised every byte of the payload (it asserts the length).
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| err(&e))
    }

    /// Write one preview straight into a loaned sample and send it (an actor's path to the page).
    pub fn publish_preview(
        publisher: &PreviewPublisher,
        layout: &PreviewLayout,
        header: PreviewHeader,
        view: PreviewView<'_>,
    ) -> Result<usize, TransportError> {
        let err = |e: &dyn std::fmt::Debug| TransportError::Port { service: "preview".into(), message: format!("{e:?}") };
        let mut sample = publisher.loan_slice_uninit(layout.payload_len()).map_err(|e| err(&e))?;
        *sample.user_header_mut() = header;
        Preview::write_payload(layout, view.truth, view.action, view.previous, view.frame, sample.payload_mut());
        // SAFETY: write_payload initialised every byte of the payload (it asserts the length).
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| err(&e))
    }

    /// Broadcast a weight blob (the learner's path, and the one the benchmarks time). An
    /// uninitialised loan written once: a zeroed one would write the blob's bytes twice.
    pub fn publish_weights(
        publisher: &WeightsPublisher,
        policy_version: u64,
        learner_incarnation: u64,
        blob: &[u8],
    ) -> Result<usize, TransportError> {
        let err = |e: &dyn std::fmt::Debug| TransportError::Port { service: "weights".into(), message: format!("{e:?}") };
        let mut sample = publisher.loan_slice_uninit(blob.len()).map_err(|e| err(&e))?;
        *sample.user_header_mut() = WeightsHeader { format_version: FORMAT_VERSION, _pad: 0, policy_version, learner_incarnation };
        sample.write_from_slice(blob).send().map_err(|e| err(&e))
    }

    /// Publish the learner's progress notice: its policy_version and incarnation, and per actor id
    /// (incarnation, contributions done) — the credits (the learner's path, and the step bench's).
    pub fn publish_progress(
        publisher: &ProgressPublisher,
        policy_version: u64,
        learner_incarnation: u64,
        credits: &[u64],
    ) -> Result<usize, TransportError> {
        let err = |e: &dyn std::fmt::Debug| TransportError::Port { service: "progress".into(), message: format!("{e:?}") };
        let mut sample = publisher.loan_slice(credits.len()).map_err(|e| err(&e))?;
        *sample.user_header_mut() = ProgressHeader { format_version: FORMAT_VERSION, _pad: 0, policy_version, learner_incarnation };
        sample.payload_mut().copy_from_slice(credits);
        sample.send().map_err(|e| err(&e))
    }

    /// Let publishers with history (weights, progress) reach subscribers that appeared since their
    /// last send; a restarted actor otherwise waits for the next update.
    pub fn deliver_history(publisher: &impl iceoryx2::port::update_connections::UpdateConnections) {
        let _ = publisher.update_connections();
    }

    /// True once SIGTERM or SIGINT has been received ([`crate::termination`]).
    pub fn termination_requested(&self) -> bool {
        crate::termination::requested()
    }
}
