//! Offscreen rendering of the playroom with wgpu: the agent's camera and a one-pass renderer whose
//! alpha channel is an exact object-id map.

pub mod camera;
pub mod renderer;

pub use camera::Camera;
pub use renderer::{DrawObject, RenderError, Renderer, RoomLooks};
