//! A scene: what a reset draws. Objects uniformly from the 16 shapes (or the fixed one),
//! placed uniformly in the room at random orientations just above the floor; the agent placed
//! uniformly, upright, facing a random direction, clear of the objects; a length uniform in
//! [scene_length_min, scene_length_max).

use protocol::config::PlayroomConfig;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::{Quat, Vec3};
use rapier3d::math::Pose;

use super::agent::Agent;
use super::shapes::{N_SHAPES, ShapeMesh};

/// Clearance between an object's drop point and the walls, metres: more than the largest half
/// extent of any shape (0.3 m), so no object starts inside a wall.
const WALL_CLEARANCE: f32 = 0.4;
/// Height of an object's centre above its lowest possible point at the drop, metres: "just above
/// the floor", whatever the random orientation.
const DROP_GAP: f32 = 0.05;
/// Distance kept between the centres of any two objects, or an object and the agent, beyond the
/// agent radius, metres.
const SEPARATION: f32 = 0.7;

/// One scene's draw.
#[derive(Debug, Clone)]
pub struct Scene {
    pub shapes: Vec<usize>,
    pub object_poses: Vec<Pose>,
    pub agent: Agent,
    /// Steps before the next reset.
    pub length: u64,
}

impl Scene {
    /// Draw a scene. `meshes` are the 16 shapes (for their sizes).
    pub fn draw(cfg: &PlayroomConfig, rng: &mut ChaCha8Rng, fixed_shape: Option<usize>, meshes: &[ShapeMesh]) -> Scene {
        let half = cfg.room_size / 2.0;
        let mut shapes = Vec::with_capacity(cfg.n_objects);
        let mut object_poses: Vec<Pose> = Vec::with_capacity(cfg.n_objects);
        for _ in 0..cfg.n_objects {
            let shape = fixed_shape.unwrap_or_else(|| rng.random_range(0..N_SHAPES));
            let rotation = random_rotation(rng);
            let reach = meshes[shape].half_extents().length();
            let span = (half - WALL_CLEARANCE).max(0.0);
            let at = loop {
                let p = Vec3::new(rng.random_range(-span..=span), reach + DROP_GAP, rng.random_range(-span..=span));
                let clear = object_poses.iter().all(|q| flat_distance(q.translation, p) > SEPARATION);
                if clear {
                    break p;
                }
            };
            shapes.push(shape);
            object_poses.push(Pose::from_parts(at, rotation));
        }
        let limit = half - cfg.agent_radius;
        let agent = loop {
            let agent = Agent {
                x: rng.random_range(-limit..=limit),
                z: rng.random_range(-limit..=limit),
                yaw: rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
            };
            let centre = agent.centre(cfg);
            let clear = object_poses.iter().all(|q| flat_distance(q.translation, centre) > cfg.agent_radius + SEPARATION);
            if clear {
                break agent;
            }
        };
        let length = rng.random_range(cfg.scene_length_min..cfg.scene_length_max);
        Scene { shapes, object_poses, agent, length }
    }
}

fn flat_distance(a: Vec3, b: Vec3) -> f32 {
    ((a.x - b.x).powi(2) + (a.z - b.z).powi(2)).sqrt()
}

/// A uniformly distributed rotation (Shoemake's method).
fn random_rotation(rng: &mut ChaCha8Rng) -> Quat {
    let (u1, u2, u3): (f32, f32, f32) = (rng.random(), rng.random(), rng.random());
    let tau = std::f32::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    Quat::from_xyzw(a * (tau * u2).sin(), a * (tau * u2).cos(), b * (tau * u3).sin(), b * (tau * u3).cos()).normalize()
}
