//! One playroom: the room's physics, the agent, the renderer, the scene schedule, and the
//! step that turns an action into a masked action, a new frame and its ground truth.

use protocol::config::{PlayroomConfig, PushFrame, PushPoint};
use protocol::wire::ActionLayout;
use protocol::{GroundTruth, MAX_OBJECTS, ObjectTruth};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::{Mat4, Vec3};
use rapier3d::math::Pose;

use super::action;
use super::agent::{Agent, Move};
use super::room::Room;
use super::scene::Scene;
use super::shapes::{N_SHAPES, ShapeMesh};
use super::view::{ObjectView, object_views};
use crate::render::{Camera, DrawObject, RenderError, Renderer, RoomLooks};

/// Errors while building a playroom.
#[derive(Debug, thiserror::Error)]
pub enum PlayroomError {
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error("a shape's points span no volume, so it has no convex hull")]
    DegenerateHull,
    #[error("playroom.n_objects is {0}; a playroom holds 1 to {MAX_OBJECTS}")]
    TooManyObjects(usize),
    #[error("fixed shape {0} is not a shape id (0..{N_SHAPES})")]
    NoSuchShape(usize),
}

/// What one step did.
#[derive(Debug, Clone, PartialEq)]
pub struct StepResult {
    /// The action as it acted: clamped, empty slots and blocked ego-motion zeroed.
    pub masked_action: Vec<f32>,
    /// The step ended a scene, and the current frame is the first of a new one.
    pub new_scene: bool,
}

/// What a physics-only step did (see [`Playroom::step_physics`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicsStep {
    pub masked_action: Vec<f32>,
    /// The scene is over: its length is reached or an object left the room.
    pub scene_over: bool,
}

/// One simulated playroom with its own renderer.
pub struct Playroom {
    cfg: PlayroomConfig,
    rng: ChaCha8Rng,
    fixed_shape: Option<usize>,
    meshes: Vec<ShapeMesh>,
    renderer: Renderer,
    room: Room,
    agent: Agent,
    shapes: Vec<usize>,
    scene_id: u64,
    scene_step: u64,
    scene_length: u64,
    frame: Vec<u8>,
    views: Vec<ObjectView>,
    truth: GroundTruth,
}

impl Playroom {
    /// A playroom in its first scene (scene id 0). `fixed_shape`: every scene gets this shape
    /// (the per-shape experiment); otherwise shapes are drawn uniformly.
    pub fn new(cfg: &PlayroomConfig, seed: u64, fixed_shape: Option<usize>) -> Result<Playroom, PlayroomError> {
        if cfg.n_objects == 0 || cfg.n_objects > MAX_OBJECTS {
            return Err(PlayroomError::TooManyObjects(cfg.n_objects));
        }
        if let Some(s) = fixed_shape.filter(|&s| s >= N_SHAPES) {
            return Err(PlayroomError::NoSuchShape(s));
        }
        let meshes: Vec<ShapeMesh> = (0..N_SHAPES).map(ShapeMesh::new).collect();
        let looks = RoomLooks { room_size: cfg.room_size, wall_height: cfg.wall_height, wall_texture: cfg.wall_texture };
        let renderer = Renderer::new(cfg.image_width, cfg.image_height, looks, &meshes, cfg.n_objects, cfg.render_backend)?;
        let agent = Agent { x: 0.0, z: 0.0, yaw: 0.0 };
        let pixels = (cfg.image_width * cfg.image_height) as usize;
        let mut playroom = Playroom {
            room: Room::new(cfg, agent.centre(cfg)),
            cfg: cfg.clone(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            fixed_shape,
            meshes,
            renderer,
            agent,
            shapes: Vec::new(),
            scene_id: 0,
            scene_step: 0,
            scene_length: 0,
            frame: vec![0; pixels * 3],
            views: Vec::new(),
            truth: GroundTruth::default(),
        };
        playroom.start_scene()?;
        playroom.render();
        Ok(playroom)
    }

    /// Length of an action: 2 + 6 × n_objects.
    pub fn action_dim(&self) -> usize {
        ActionLayout::new(self.cfg.n_objects).dim()
    }

    /// The current observation: RGB u8, H×W×3, row-major, top row first.
    pub fn frame(&self) -> &[u8] {
        &self.frame
    }

    /// Ground truth of the current frame.
    pub fn ground_truth(&self) -> &GroundTruth {
        &self.truth
    }

    /// Scene counter: 0 for the first scene, +1 at each reset.
    pub fn scene_id(&self) -> u64 {
        self.scene_id
    }

    /// The configuration this playroom runs.
    pub fn config(&self) -> &PlayroomConfig {
        &self.cfg
    }

    /// Name of the wgpu adapter rendering this playroom.
    pub fn adapter_name(&self) -> String {
        let info = self.renderer.adapter();
        format!("{} ({:?})", info.name, info.backend)
    }

    /// One env step: act with `action`, render the new frame and its ground truth; reset after the
    /// step when the scene is over (then the frame is the new scene's first).
    pub fn step(&mut self, action: &[f32]) -> StepResult {
        let physics = self.step_physics(action);
        if physics.scene_over {
            self.reset();
        } else {
            self.render();
        }
        StepResult { masked_action: physics.masked_action, new_scene: physics.scene_over }
    }

    /// Draw scenes from `seed` from now on, beginning with a new first scene (scene id 0).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.scene_id = 0;
        self.start_scene().expect("shape hulls were built at construction");
        self.render();
    }

    /// A new scene now.
    pub fn reset(&mut self) {
        self.scene_id += 1;
        // Shapes are checked at construction, so a failure here is a bug, not an input error.
        self.start_scene().expect("shape hulls were built at construction");
        self.render();
    }

    /// The physics half of a step, without rendering: the frame and ground truth stay those of the
    /// previous render, and slot assignment uses them (for benchmarks and for `step`).
    pub fn step_physics(&mut self, action: &[f32]) -> PhysicsStep {
        assert_eq!(action.len(), self.action_dim(), "action length must be 2 + 6 × n_objects");
        let a = action::clamp_action(action);
        let slots = self.slots();
        for (slot, &object) in slots.iter().enumerate() {
            let push = &a[ActionLayout::slot(slot)];
            let (f, t) = (&push[ActionLayout::FORCE], &push[ActionLayout::TORQUE]);
            let force = self.push_axes(Vec3::new(f[0], f[1], f[2])) * self.cfg.f_max;
            let torque = self.push_axes(Vec3::new(t[0], t[1], t[2])) * self.cfg.tau_max;
            let at = match self.cfg.push_point {
                PushPoint::Centre => None,
                PushPoint::Centroid => self.push_target(object),
            };
            self.room.set_push(object, force, torque, at);
        }
        let dt = self.cfg.step_seconds / self.cfg.substeps as f32;
        let speed = a[ActionLayout::FORWARD] * self.cfg.v_max;
        let yaw_rate = a[ActionLayout::YAW] * self.cfg.omega_max_deg.to_radians();
        let mut total = Move { commanded: 0.0, achieved: 0.0 };
        for _ in 0..self.cfg.substeps {
            let m = self.agent.advance(&self.cfg, speed, yaw_rate, dt);
            total.commanded += m.commanded;
            total.achieved += m.achieved;
            self.room.substep(self.agent.centre(&self.cfg));
        }
        self.room.clear_forces();
        self.scene_step += 1;
        let scene_over = self.scene_step >= self.scene_length || self.room.object_left();
        PhysicsStep { masked_action: action::masked_action(&a, slots.len(), total.blocked()), scene_over }
    }

    /// The render half of a step: draw the current state, read back the frame, update the ground
    /// truth.
    pub fn render(&mut self) {
        let objects: Vec<DrawObject> = (0..self.room.n_objects())
            .map(|i| {
                let pose = self.room.object_pose(i);
                DrawObject {
                    shape: self.shapes[i],
                    model: Mat4::from_rotation_translation(pose.rotation, pose.translation),
                    id: (i + 1) as u8,
                }
            })
            .collect();
        let rgba = self.renderer.render(self.camera().view_proj(), &objects);
        for (out, px) in self.frame.chunks_exact_mut(3).zip(rgba.chunks_exact(4)) {
            out.copy_from_slice(&px[..3]);
        }
        self.views = object_views(rgba, self.cfg.image_width, self.room.n_objects());
        self.truth = self.measure();
    }

    /// The agent's camera.
    pub fn camera(&self) -> Camera {
        Camera {
            eye: self.agent.centre(&self.cfg),
            forward: self.agent.forward(),
            pitch_deg: self.cfg.camera_pitch_deg,
            fov_y_deg: self.cfg.camera_fov_deg,
            aspect: self.cfg.image_width as f32 / self.cfg.image_height as f32,
            far: 2.0 * self.cfg.room_size,
        }
    }

    /// A push's (x, y, z) in world axes: as given (`push_frame = "world"`), or read as (right, up,
    /// ahead) of the agent.
    fn push_axes(&self, v: Vec3) -> Vec3 {
        match self.cfg.push_frame {
            PushFrame::World => v,
            PushFrame::Agent => {
                let ahead = self.agent.forward();
                let right = Vec3::new(-ahead.z, 0.0, ahead.x);
                right * v.x + Vec3::Y * v.y + ahead * v.z
            }
        }
    }

    /// The point of object `i`'s surface the camera sees at its pixel centroid in the current
    /// frame (None when it shows no pixel or the ray misses its hull, as it can for a concave view).
    #[doc(hidden)]
    pub fn push_target(&self, i: usize) -> Option<Vec3> {
        let centroid = self.views.get(i).filter(|v| v.pixels > 0)?.centroid;
        let (origin, dir) = self.camera().ray_through(centroid, self.cfg.image_width, self.cfg.image_height);
        self.room.surface_point(i, origin, dir)
    }

    /// Actionable objects of the current frame in slot order.
    fn slots(&self) -> Vec<usize> {
        let actionable: Vec<(usize, [f32; 2])> =
            (0..self.views.len()).filter(|&i| self.truth.objects[i].actionable == 1).map(|i| (i, self.views[i].centroid)).collect();
        action::assign_slots(&actionable)
    }

    fn start_scene(&mut self) -> Result<(), PlayroomError> {
        let scene = Scene::draw(&self.cfg, &mut self.rng, self.fixed_shape, &self.meshes);
        self.agent = scene.agent;
        self.room = Room::new(&self.cfg, self.agent.centre(&self.cfg));
        for (&shape, &pose) in scene.shapes.iter().zip(&scene.object_poses) {
            self.room.add_object(&self.cfg, &self.meshes[shape], pose)?;
        }
        self.shapes = scene.shapes;
        self.scene_step = 0;
        self.scene_length = scene.length;
        Ok(())
    }

    fn measure(&self) -> GroundTruth {
        let eye = self.agent.centre(&self.cfg);
        let mut truth = GroundTruth {
            n_objects: self.room.n_objects() as u32,
            agent_position: [self.agent.x, self.agent.z],
            agent_yaw: self.agent.yaw,
            ..Default::default()
        };
        for (i, view) in self.views.iter().enumerate() {
            let com = self.room.object_centre_of_mass(i);
            let distance = com.distance(eye);
            let in_view = view.pixels >= self.cfg.min_visible_pixels;
            let actionable = in_view && distance <= self.cfg.delta;
            truth.objects[i] = ObjectTruth {
                shape_id: self.shapes[i] as u32,
                visible_pixels: view.pixels,
                in_view: in_view as u32,
                actionable: actionable as u32,
                centroid: view.centroid,
                distance,
                position: com.to_array(),
            };
            truth.n_in_view += in_view as u32;
            truth.n_actionable += actionable as u32;
            truth.mean_distance += distance / self.views.len() as f32;
        }
        truth
    }

    // ---- Test and tool helpers: put things where a test or a picture needs them. ----

    /// Put the agent at (x, z) facing `yaw`, then re-render.
    #[doc(hidden)]
    pub fn place_agent(&mut self, x: f32, z: f32, yaw: f32) {
        self.agent = Agent { x, z, yaw };
        self.room.set_agent(self.agent.centre(&self.cfg));
        self.render();
    }

    /// Put object `i` at `pose`, at rest, then re-render.
    #[doc(hidden)]
    pub fn place_object(&mut self, i: usize, pose: Pose) {
        self.room.set_object_pose(i, pose);
        self.render();
    }

    /// Put object `i` at rest on the floor `distance` metres straight ahead of the agent.
    #[doc(hidden)]
    pub fn place_object_ahead(&mut self, i: usize, distance: f32) {
        let at = self.agent.centre(&self.cfg) + self.agent.forward() * distance;
        let lift = self.meshes[self.shapes[i]].half_extents().y;
        self.place_object(i, Pose::from_translation(Vec3::new(at.x, lift + 0.001, at.z)));
    }

    /// The agent's pose.
    #[doc(hidden)]
    pub fn agent(&self) -> Agent {
        self.agent
    }

    /// Object `i`'s pose and linear and angular velocity.
    #[doc(hidden)]
    pub fn object_state(&self, i: usize) -> (Pose, Vec3, Vec3) {
        (self.room.object_pose(i), self.room.object_linvel(i), self.room.object_angvel(i))
    }

    /// Make the current scene last `length` steps (counted from its start).
    #[doc(hidden)]
    pub fn set_scene_length(&mut self, length: u64) {
        self.scene_length = length;
    }
}
