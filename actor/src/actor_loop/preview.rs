//! What this actor shows the live page (`learner watch`): every `watch.preview_every` steps, the
//! state the policy acted in and what it chose, on the `preview` service. Best effort: a preview
//! that cannot be sent is dropped and counted, never a reason to stop acting, and none is made
//! when the run has no page (`watch.enabled = false`).

use protocol::Config;
use protocol::transport::{PreviewPublisher, PreviewView, Transport};
use protocol::wire::{Preview, PreviewHeader, PreviewLayout};

pub struct Previews {
    publisher: Option<PreviewPublisher>,
    layout: PreviewLayout,
    every: u64,
    id: u32,
    incarnation: u64,
    /// Previews that could not be sent (logged at the first and every power of two).
    failed: u64,
}

impl Previews {
    pub fn new(transport: &Transport, config: &Config, id: u32, incarnation: u64) -> Previews {
        let publisher = config
            .watch
            .enabled
            .then(|| transport.preview_publisher())
            .and_then(|p| p.map_err(|e| tracing::warn!(id, "no previews for the live page: {e}")).ok());
        Previews { publisher, layout: PreviewLayout::new(config), every: config.watch.preview_every, id, incarnation, failed: 0 }
    }

    /// Whether env step `step` gets a preview.
    pub fn due(&self, step: u64) -> bool {
        self.publisher.is_some() && step.is_multiple_of(self.every)
    }

    /// Send one preview of step `step` (σ of the chosen action, None when the policy acted at random).
    pub fn publish(&mut self, step: u64, scene_id: u64, policy_version: u64, sigma: Option<f64>, view: PreviewView<'_>) {
        let Some(publisher) = &self.publisher else { return };
        let header = PreviewHeader {
            actor_id: self.id,
            incarnation: self.incarnation,
            step,
            scene_id,
            policy_version,
            sigma_chosen: sigma.map_or(f32::NAN, |s| s as f32),
            has_previous: u32::from(view.previous.is_some()),
            ..Preview::header(&self.layout)
        };
        if let Err(e) = Transport::publish_preview(publisher, &self.layout, header, view) {
            self.failed += 1;
            if self.failed.is_power_of_two() {
                tracing::warn!(id = self.id, failed = self.failed, "a preview for the live page was not sent: {e}");
            }
        }
    }
}
