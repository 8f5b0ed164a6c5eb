//! A random policy acting in one one-object playroom, in short episodes (the evaluation data
//! come from a random policy in 16 one-object playrooms, one per shape).

use protocol::config::PlayroomConfig;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::example::{Acted, Frame};
use crate::playroom::{Playroom, PlayroomError};

/// Nearest agent–object distance of a near start, metres: one agent radius plus the largest shape
/// reach (about 0.52 m) plus a margin, so the agent never starts inside the object.
const NEAR_MIN: f32 = 0.9;
/// Largest near-start distance as a share of δ, so the object starts actionable.
const NEAR_MAX_OF_DELTA: f32 = 0.9;
/// Heading jitter of a near start, radians (±20°; the horizontal field of view is ±30°).
const NEAR_YAW_JITTER: f32 = 0.35;
/// Distance kept from the walls at a near start beyond the agent radius, metres.
const WALL_MARGIN: f32 = 0.05;

/// One playroom with a fixed shape and the random policy acting in it.
pub struct Rollout {
    playroom: Playroom,
    rng: ChaCha8Rng,
    cfg: PlayroomConfig,
}

impl Rollout {
    /// `cfg` must hold one object.
    pub fn new(cfg: &PlayroomConfig, seed: u64, shape: usize) -> Result<Rollout, PlayroomError> {
        let playroom = Playroom::new(cfg, seed, Some(shape))?;
        // A separate stream from the playroom's, so the policy does not shift the scene draws.
        let rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_0fa0_11c7_da7a);
        Ok(Rollout { playroom, rng, cfg: cfg.clone() })
    }

    pub fn adapter_name(&self) -> String {
        self.playroom.adapter_name()
    }

    /// Begin an episode with a fresh scene (the playroom's own reset). With `near`, the agent is
    /// then put within δ of the object, facing it: a random policy alone reaches play states too
    /// rarely to fill the hard and play-state sets. Returns the episode's first frame.
    pub fn start_episode(&mut self, near: bool) -> Frame {
        self.playroom.reset();
        if near {
            self.place_near();
        }
        self.frame()
    }

    /// One step of the random policy: uniform over [−1, 1]^action_dim. `Some(frame)` is the new
    /// frame of the same scene; `None` means the step ended the scene (an object left the room or
    /// the scene's length ran out), and the episode is over.
    pub fn step(&mut self) -> (Acted, Option<Frame>) {
        let raw: Vec<f32> = (0..self.playroom.action_dim()).map(|_| self.rng.random_range(-1.0..=1.0)).collect();
        let result = self.playroom.step(&raw);
        let acted = Acted { raw, masked: result.masked_action };
        (acted, (!result.new_scene).then(|| self.frame()))
    }

    fn frame(&self) -> Frame {
        Frame { pixels: self.playroom.frame().to_vec(), truth: *self.playroom.ground_truth(), scene: self.playroom.scene_id() }
    }

    /// Put the agent at a random point NEAR_MIN..0.9 δ from the object, inside the room, facing the
    /// object up to a small jitter. Keeps the agent where it is when no such point is found.
    fn place_near(&mut self) {
        let [ox, _, oz] = self.playroom.ground_truth().objects[0].position;
        let limit = self.cfg.room_size / 2.0 - self.cfg.agent_radius - WALL_MARGIN;
        let far = (NEAR_MAX_OF_DELTA * self.cfg.delta).max(NEAR_MIN);
        for _ in 0..64 {
            let d = self.rng.random_range(NEAR_MIN..=far);
            let phi = self.rng.random_range(0.0..std::f32::consts::TAU);
            let (x, z) = (ox + d * phi.cos(), oz + d * phi.sin());
            if x.abs() <= limit && z.abs() <= limit {
                // forward = (−sin yaw, −cos yaw) must point from the agent to the object.
                let yaw = (-(ox - x)).atan2(-(oz - z)) + self.rng.random_range(-NEAR_YAW_JITTER..=NEAR_YAW_JITTER);
                self.playroom.place_agent(x, z, yaw);
                return;
            }
        }
    }
}
