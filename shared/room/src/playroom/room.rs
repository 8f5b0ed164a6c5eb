//! The rapier world of one scene: the static room (floor and four walls), the agent's body and the
//! objects. Rebuilt from scratch at every reset, so a scene's trajectory depends only on the scene
//! draw and the actions (rapier is deterministic for one insertion order and step sequence).

use protocol::config::PlayroomConfig;
use rapier3d::prelude::*;

use super::PlayroomError;
use super::shapes::ShapeMesh;

/// Thickness of the floor slab and of the walls: thick enough that no pushed object tunnels
/// through in one 1/60 s substep at the speeds f_max can give.
const SLAB: f32 = 0.5;

/// The physical state of one scene.
pub struct Room {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    params: IntegrationParameters,
    agent: RigidBodyHandle,
    objects: Vec<RigidBodyHandle>,
    half_size: f32,
}

impl Room {
    /// An empty room with the agent's body at `agent` (its centre) and no objects.
    pub fn new(cfg: &PlayroomConfig, agent: Vector) -> Room {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let half = cfg.room_size / 2.0;
        let fixed = bodies.insert(RigidBodyBuilder::fixed());
        let floor = ColliderBuilder::cuboid(half + SLAB, SLAB / 2.0, half + SLAB)
            .translation(Vector::new(0.0, -SLAB / 2.0, 0.0))
            .friction(cfg.friction);
        colliders.insert_with_parent(floor, fixed, &mut bodies);
        let h = cfg.wall_height / 2.0;
        let walls = [
            (Vector::new(half + SLAB / 2.0, h, 0.0), Vector::new(SLAB / 2.0, h, half + SLAB)),
            (Vector::new(-half - SLAB / 2.0, h, 0.0), Vector::new(SLAB / 2.0, h, half + SLAB)),
            (Vector::new(0.0, h, half + SLAB / 2.0), Vector::new(half + SLAB, h, SLAB / 2.0)),
            (Vector::new(0.0, h, -half - SLAB / 2.0), Vector::new(half + SLAB, h, SLAB / 2.0)),
        ];
        for (centre, e) in walls {
            let wall = ColliderBuilder::cuboid(e.x, e.y, e.z).translation(centre).friction(cfg.friction);
            colliders.insert_with_parent(wall, fixed, &mut bodies);
        }
        // The agent is moved by position (walls are handled analytically, see `Agent::advance`);
        // as a kinematic body it still pushes objects it drives into, and objects bounce off it.
        let agent = bodies.insert(RigidBodyBuilder::kinematic_position_based().translation(agent));
        colliders.insert_with_parent(ColliderBuilder::ball(cfg.agent_radius).friction(cfg.friction), agent, &mut bodies);
        let params = IntegrationParameters { dt: cfg.step_seconds / cfg.substeps as f32, ..Default::default() };
        Room {
            bodies,
            colliders,
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            params,
            agent,
            objects: Vec::new(),
            half_size: half,
        }
    }

    /// Add a dynamic object with `mesh`'s hull as collider, mass 1 kg (paper), at `pose`.
    pub fn add_object(&mut self, cfg: &PlayroomConfig, mesh: &ShapeMesh, pose: Pose) -> Result<(), PlayroomError> {
        let collider = ColliderBuilder::convex_hull(&mesh.points).ok_or(PlayroomError::DegenerateHull)?.mass(1.0).friction(cfg.friction);
        let body = RigidBodyBuilder::dynamic()
            .pose(pose)
            .linear_damping(cfg.object_linear_damping)
            .angular_damping(cfg.object_angular_damping)
            .ccd_enabled(true)
            .build();
        let handle = self.bodies.insert(body);
        self.colliders.insert_with_parent(collider, handle, &mut self.bodies);
        self.objects.push(handle);
        Ok(())
    }

    /// Number of objects.
    pub fn n_objects(&self) -> usize {
        self.objects.len()
    }

    /// Pose of object `i`.
    pub fn object_pose(&self, i: usize) -> Pose {
        *self.bodies[self.objects[i]].position()
    }

    /// World centre of mass of object `i` (what "the object's distance" measures to).
    pub fn object_centre_of_mass(&self, i: usize) -> Vector {
        self.bodies[self.objects[i]].center_of_mass()
    }

    /// Teleport object `i` to `pose` at rest (tests and tools).
    pub fn set_object_pose(&mut self, i: usize, pose: Pose) {
        let body = &mut self.bodies[self.objects[i]];
        body.set_position(pose, true);
        body.set_linvel(Vector::ZERO, true);
        body.set_angvel(Vector::ZERO, true);
    }

    /// Linear velocity of object `i`.
    pub fn object_linvel(&self, i: usize) -> Vector {
        self.bodies[self.objects[i]].linvel()
    }

    /// Angular velocity of object `i`.
    pub fn object_angvel(&self, i: usize) -> Vector {
        self.bodies[self.objects[i]].angvel()
    }

    /// Set the force and torque acting on object `i` until the next `clear_forces`; the force acts
    /// at the world point `at` (None: at the centre of mass).
    pub fn set_push(&mut self, i: usize, force: Vector, torque: Vector, at: Option<Vector>) {
        let body = &mut self.bodies[self.objects[i]];
        body.reset_forces(false);
        body.reset_torques(false);
        match at {
            Some(point) => body.add_force_at_point(force, point, true),
            None => body.add_force(force, true),
        }
        body.add_torque(torque, true);
    }

    /// Where the ray from `origin` along the unit `dir` first meets object `i`'s surface, if it does.
    pub fn surface_point(&self, i: usize, origin: Vector, dir: Vector) -> Option<Vector> {
        let body = &self.bodies[self.objects[i]];
        let collider = &self.colliders[*body.colliders().first()?];
        // From the body's pose, not the collider's: rapier moves colliders to a teleported body
        // only at the next physics step.
        let pose = *body.position() * collider.position_wrt_parent().copied().unwrap_or_default();
        let ray = Ray::new(origin, dir);
        let toi = collider.shape().cast_ray(&pose, &ray, f32::MAX, true)?;
        Some(origin + dir * toi)
    }

    /// Remove all pushes (forces persist in rapier until reset).
    pub fn clear_forces(&mut self) {
        for &h in &self.objects {
            let body = &mut self.bodies[h];
            body.reset_forces(false);
            body.reset_torques(false);
        }
    }

    /// Teleport the agent's body (tests and resets).
    pub fn set_agent(&mut self, centre: Vector) {
        self.bodies[self.agent].set_translation(centre, true);
    }

    /// Advance one substep with the agent's body moving to `agent_next` during it.
    pub fn substep(&mut self, agent_next: Vector) {
        self.bodies[self.agent].set_next_kinematic_translation(agent_next);
        self.pipeline.step(
            Vector::new(0.0, -9.81, 0.0),
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    /// Whether some object has left the room: outside the walls' inner faces or below the floor.
    pub fn object_left(&self) -> bool {
        self.objects.iter().any(|&h| {
            let p = self.bodies[h].translation();
            p.x.abs() > self.half_size || p.z.abs() > self.half_size || p.y < 0.0
        })
    }
}
