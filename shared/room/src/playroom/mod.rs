//! The playroom environment: a rapier3d room with the agent and 1–2 objects, seen through
//! the agent's wgpu-rendered camera.

pub mod action;
pub mod agent;
#[allow(clippy::module_inception)]
mod playroom;
pub mod room;
pub mod scene;
pub mod shapes;
pub mod view;

#[cfg(test)]
mod tests;

pub use agent::Agent;
pub use playroom::{PhysicsStep, Playroom, PlayroomError, StepResult};
pub use shapes::{N_SHAPES, SHAPE_NAMES, ShapeMesh};
