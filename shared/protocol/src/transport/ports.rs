//! One bundle of ports per role, opened together, so that a role's loop names no iceoryx2 type:
//! the actor publishes slices and reads weights and credits, the learner the other way round.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;

use super::{HistoryPublisher, HistorySubscriber, ProgressPublisher, ProgressSubscriber, Svc, Transport, TransportError};
use super::{WeightsPublisher, WeightsSubscriber};

/// An actor's ports.
pub struct ActorPorts {
    pub history: HistoryPublisher,
    /// Wakes the learner after each contribution.
    history_notifier: Notifier<Svc>,
    pub weights: WeightsSubscriber,
    pub progress: ProgressSubscriber,
    /// Woken by the learner's progress notices (credits).
    progress_listener: Listener<Svc>,
}

impl ActorPorts {
    pub fn open(transport: &Transport) -> Result<ActorPorts, TransportError> {
        Ok(ActorPorts {
            history: transport.history_publisher()?,
            history_notifier: transport.history_notifier()?,
            weights: transport.weights_subscriber()?,
            progress: transport.progress_subscriber()?,
            progress_listener: transport.progress_listener()?,
        })
    }

    /// Tell the learner a contribution is waiting. A lost wake-up costs only latency (the learner
    /// also polls), so a failure is not an error.
    pub fn notify_history(&self) {
        let _ = self.history_notifier.notify();
    }

    /// Sleep until the learner publishes progress, or `timeout`; whichever comes first.
    pub fn wait_for_progress(&self, timeout: Duration) {
        let _ = self.progress_listener.timed_wait(|_| {}, timeout);
    }
}

/// The learner's ports (it waits on the history listener itself, in its WaitSet).
pub struct LearnerPorts {
    pub history: HistorySubscriber,
    pub weights: WeightsPublisher,
    pub progress: ProgressPublisher,
    /// Wakes actors waiting for credits.
    progress_notifier: Notifier<Svc>,
}

impl LearnerPorts {
    /// `weights_len`: the weight blob's size in bytes, which sizes the weights publisher.
    pub fn open(transport: &Transport, weights_len: usize) -> Result<LearnerPorts, TransportError> {
        Ok(LearnerPorts {
            history: transport.history_subscriber()?,
            weights: transport.weights_publisher(weights_len)?,
            progress: transport.progress_publisher()?,
            progress_notifier: transport.progress_notifier()?,
        })
    }

    /// Wake the actors waiting for credits; as with `notify_history`, a lost wake-up costs latency.
    pub fn notify_progress(&self) {
        let _ = self.progress_notifier.notify();
    }
}
