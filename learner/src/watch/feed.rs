//! The page's side of the iceoryx2 services: one thread that owns this process's node, keeps the
//! newest preview of every actor (and its trail) on the [`Board`], and computes the self-model's
//! maps for one actor when the page asks, with the newest weights the learner broadcast. Weights
//! are read only then, so a page nobody looks at costs the run next to nothing.

use std::collections::{BTreeMap, VecDeque};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use model::Models;
use model::maps::{FORWARD, SLOT0_FORCE_X, SLOT0_FORCE_Z, SelfPredMaps, YAW, cell_of};
use protocol::Config;
use protocol::transport::{PreviewSubscriber, Transport, WeightsSubscriber};
use protocol::wire::{FORMAT_VERSION, Preview, PreviewLayout};
use serde::Serialize;
use tch::Tensor;

/// How often the thread looks for new previews when the page asks nothing (previews arrive at
/// about 4 a second per actor; 20 looks a second keep the tiles smooth).
const POLL: Duration = Duration::from_millis(50);

/// What the page shows of one actor.
#[derive(Debug)]
pub struct ActorView {
    pub preview: Preview,
    pub received: Instant,
    /// Agent positions (x, z) of its recent previews, oldest first; cut at a new scene.
    pub trail: VecDeque<[f32; 2]>,
    /// Incarnations seen since the page started (a restarted actor is a new incarnation).
    pub incarnations: u32,
}

/// The newest preview of every actor, and what was refused.
#[derive(Debug, Default)]
pub struct Board {
    pub actors: BTreeMap<u32, ActorView>,
    pub received: u64,
    /// Previews that did not match this run's layout (a foreign or faulty publisher).
    pub refused: u64,
}

impl Board {
    fn update(&mut self, preview: Preview, trail_len: usize) {
        self.received += 1;
        let id = preview.header.actor_id;
        let position = preview.truth.agent_position;
        match self.actors.get_mut(&id) {
            Some(view) => {
                if view.preview.header.incarnation != preview.header.incarnation {
                    view.incarnations += 1;
                }
                if view.preview.header.scene_id != preview.header.scene_id || view.preview.header.incarnation != preview.header.incarnation
                {
                    view.trail.clear();
                }
                view.trail.push_back(position);
                while view.trail.len() > trail_len {
                    view.trail.pop_front();
                }
                view.preview = preview;
                view.received = Instant::now();
            }
            None => {
                let view = ActorView { preview, received: Instant::now(), trail: VecDeque::from([position]), incarnations: 1 };
                self.actors.insert(id, view);
            }
        }
    }
}

/// The page's question: the maps of this actor's current state.
pub struct MapRequest {
    pub actor: u32,
    pub reply: tokio::sync::oneshot::Sender<Result<MapsReply, String>>,
}

/// The maps of one state, as the page draws them.
#[derive(Debug, Serialize)]
pub struct MapsReply {
    pub actor: u32,
    pub step: u64,
    /// The weights the maps were computed with.
    pub policy_version: u64,
    pub maps: SelfPredMaps,
    /// σ's largest possible value, T · |C| (the colour scale's top).
    pub sigma_max: f32,
    /// The action the actor chose, as (row, column) cells of each map.
    pub chosen_ego: (usize, usize),
    pub chosen_push: (usize, usize),
    /// Whether an object was actionable: only then did a push reach anything.
    pub actionable: bool,
    /// The self-model chooses the actions (ID-SP, LF-SP, IDRW-SP); otherwise they are random.
    pub curious: bool,
}

/// Run until termination is requested: previews onto the board, map requests answered.
pub fn run(config: &Config, board: &Arc<Mutex<Board>>, requests: &Receiver<MapRequest>) -> Result<()> {
    let transport = Transport::open(config, "watch").context("opening iceoryx2 services")?;
    let previews = transport.preview_subscriber()?;
    let weights = transport.weights_subscriber()?;
    let layout = PreviewLayout::new(config);
    let mut maps = Maps { config, models: Models::new(config, tch::Device::Cpu), loaded: None, weights };
    while !transport.termination_requested() {
        drain(&previews, &layout, config, board)?;
        match requests.recv_timeout(POLL) {
            Ok(request) => {
                drain(&previews, &layout, config, board)?;
                let preview = board.lock().expect("board lock").actors.get(&request.actor).map(|v| v.preview.clone());
                let reply = match preview {
                    Some(p) => maps.of(&p),
                    None => Err(format!("no preview from actor {} yet", request.actor)),
                };
                let _ = request.reply.send(reply);
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
    Ok(())
}

fn drain(previews: &PreviewSubscriber, layout: &PreviewLayout, config: &Config, board: &Mutex<Board>) -> Result<()> {
    while let Some(sample) = previews.receive().context("receiving previews")? {
        let decoded = Preview::decode(sample.user_header(), sample.payload(), layout, config.transport.max_actors);
        let mut board = board.lock().expect("board lock");
        match decoded {
            Ok(p) => board.update(p, config.watch.trail),
            Err(e) => {
                board.refused += 1;
                if board.refused.is_power_of_two() {
                    tracing::warn!(refused = board.refused, "refused a preview: {e}");
                }
            }
        }
    }
    Ok(())
}

/// The models the maps are computed with, and the weights in them.
struct Maps<'a> {
    config: &'a Config,
    models: Models,
    /// (learner incarnation, policy_version) of the weights loaded.
    loaded: Option<(u64, u64)>,
    weights: WeightsSubscriber,
}

impl Maps<'_> {
    /// Load the newest broadcast, if it is not the one loaded already.
    fn take_newest_weights(&mut self) -> Result<(), String> {
        while let Some(sample) = self.weights.receive().map_err(|e| format!("receiving weights: {e:?}"))? {
            let h = *sample.user_header();
            if h.format_version != FORMAT_VERSION || self.loaded == Some((h.learner_incarnation, h.policy_version)) {
                continue;
            }
            match self.models.load_weights(sample.payload()) {
                Ok(()) => self.loaded = Some((h.learner_incarnation, h.policy_version)),
                Err(e) => tracing::warn!(policy_version = h.policy_version, "refused a weight broadcast: {e}"),
            }
        }
        Ok(())
    }

    fn of(&mut self, preview: &Preview) -> Result<MapsReply, String> {
        self.take_newest_weights()?;
        let Some((_, policy_version)) = self.loaded else { return Err("no weights from the learner yet".into()) };
        let previous = preview.previous().ok_or("the actor's state is a scene's first step (no o_{t−1} yet)")?;
        let p = &self.config.playroom;
        let encode =
            |frame: &[u8]| self.models.encode(&Tensor::from_slice(frame).view([1, p.image_height as i64, p.image_width as i64, 3]));
        let (prev, cur) = (encode(previous), encode(preview.frame()));
        let g = self.config.watch.map_grid;
        let a = &preview.action;
        Ok(MapsReply {
            actor: preview.header.actor_id,
            step: preview.header.step,
            policy_version,
            maps: SelfPredMaps::compute(&self.models, &prev, &cur, g),
            sigma_max: (self.config.policy.horizon * self.config.policy.loss_bins.len()) as f32,
            chosen_ego: cell_of(a[FORWARD], a[YAW], g),
            chosen_push: cell_of(a[SLOT0_FORCE_Z], a[SLOT0_FORCE_X], g),
            actionable: preview.truth.n_actionable >= 1,
            curious: self.config.model.variant.uses_self_model_policy(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::GroundTruth;
    use protocol::wire::PreviewHeader;

    fn preview(id: u32, incarnation: u64, scene_id: u64, x: f32) -> Preview {
        let header = PreviewHeader { actor_id: id, incarnation, scene_id, ..PreviewHeader::default() };
        Preview { header, truth: GroundTruth { agent_position: [x, 0.0], ..GroundTruth::default() }, action: vec![], frames: vec![] }
    }

    #[test]
    fn the_board_keeps_each_actors_newest_preview_and_a_trail_of_its_scene() {
        let mut board = Board::default();
        for i in 0..5 {
            board.update(preview(2, 7, 1, i as f32), 3);
        }
        let v = &board.actors[&2];
        assert_eq!(v.trail.iter().map(|p| p[0]).collect::<Vec<_>>(), [2.0, 3.0, 4.0], "the trail keeps the newest 3");
        assert_eq!(v.preview.truth.agent_position[0], 4.0);
        board.update(preview(2, 7, 2, 9.0), 3);
        assert_eq!(board.actors[&2].trail.len(), 1, "a new scene starts a new trail");
        board.update(preview(2, 8, 2, 9.0), 3);
        assert_eq!(board.actors[&2].incarnations, 2, "a restarted actor counts as a new incarnation");
        board.update(preview(0, 1, 1, 0.0), 3);
        assert_eq!((board.actors.len(), board.received), (2, 8));
    }
}
