//! Per-step ground truth of a playroom. Used for metrics and datasets only, never as a model
//! input. Plain-old-data (`bytemuck::Pod`, no padding) so it travels inside a history slice as bytes.

use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

/// Object slots a playroom can hold (the paper's rooms have 1 or 2 objects).
pub const MAX_OBJECTS: usize = 2;

/// The 16 shapes' names, indexed by `ObjectTruth::shape_id` (meshes: `room::playroom::shapes`).
pub const SHAPE_NAMES: [&str; 16] = [
    "sphere",
    "ellipsoid",
    "mentos",
    "capsule",
    "cube",
    "cuboid",
    "rectangular stick",
    "pyramid",
    "cone",
    "flat cone",
    "asymmetric cone",
    "spear",
    "cylinder",
    "disk",
    "round stick",
    "arrow",
];

/// What is true of one object at one step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[repr(C)]
pub struct ObjectTruth {
    /// Index into the 16 shapes (`room::playroom::shapes`).
    pub shape_id: u32,
    /// Pixels of the frame that show this object (from the object-id pass).
    pub visible_pixels: u32,
    /// 1 when `visible_pixels >= min_visible_pixels`.
    pub in_view: u32,
    /// 1 when in view and within δ of the agent: forces of its slot reach it.
    pub actionable: u32,
    /// Mean pixel (x, y) of the visible pixels, x to the right and y down from the top-left corner;
    /// (-1, -1) when no pixel shows.
    pub centroid: [f32; 2],
    /// Distance from the agent's centre to the object's centre of mass, metres.
    pub distance: f32,
    /// Object position in world coordinates (x, y up, z), metres.
    pub position: [f32; 3],
}

/// What is true of the playroom at one step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[repr(C)]
pub struct GroundTruth {
    /// Objects in the room (the first `n_objects` entries of `objects` are meaningful).
    pub n_objects: u32,
    /// Objects in view.
    pub n_in_view: u32,
    /// Objects actionable: in view and within δ (a play state when ≥ 1).
    pub n_actionable: u32,
    /// Mean agent–object distance over the room's objects, metres.
    pub mean_distance: f32,
    /// Agent position on the floor (x, z), metres, and heading (yaw, radians).
    pub agent_position: [f32; 2],
    pub agent_yaw: f32,
    pub objects: [ObjectTruth; MAX_OBJECTS],
}

impl GroundTruth {
    /// A play state: at least one object is actionable (in view and within δ of the agent).
    pub fn is_play_state(&self) -> bool {
        self.n_actionable >= 1
    }
}
