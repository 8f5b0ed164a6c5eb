//! The named choices of a `Config` (a TOML string each): how pushes act, what C is measured in,
//! how weights start, which renderer back end, where the world model fuses its frames.

use serde::{Deserialize, Serialize};

/// The axes of a push (`playroom.push_frame`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PushFrame {
    /// x, y, z of the room: the same push means the same whichever way the agent faces.
    #[default]
    World,
    /// x to the agent's right, y up, z along its heading (away from the agent).
    Agent,
}

/// Where a push's force acts (`playroom.push_point`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PushPoint {
    /// The centre of mass: a force only translates, a torque only turns.
    #[default]
    Centre,
    /// The surface point the camera sees at the object's pixel centroid (the centre of mass when
    /// that ray misses the object): a force off the centre also turns it.
    Centroid,
}

/// What the self-model's loss bins C are measured in (`policy.loss_scale`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LossScale {
    /// The paper's: C in the world model's own loss units.
    #[default]
    Absolute,
    /// C in multiples of the median of the recorded losses in each training batch, so the bins
    /// follow a world-model loss whose scale falls as it learns (L_LF fell from 0.016 to 0.0006
    /// over 15,000 updates here, below a fixed C everywhere after update ~2,000). A batch draws from
    /// the last ~80 updates' worth of steps, so its median is a running scale with no state to keep.
    BatchMedian,
}

/// The distribution of fresh conv weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ConvInit {
    /// Glorot uniform, the paper's ("Xavier initialisation").
    #[default]
    Xavier,
    /// He uniform for ReLU (fan-in, gain √2).
    Kaiming,
}

/// The wgpu backend of the playroom's renderer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum RenderBackend {
    /// Vulkan: a GPU's driver, or lavapipe on a CPU.
    #[default]
    Vulkan,
    /// OpenGL (ES) through EGL: a GPU's driver, or llvmpipe on a CPU.
    Gl,
}

/// Where the ID world model brings its three frames together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Fusion {
    /// The paper's: each frame through the encoder alone, the latents concatenated.
    #[default]
    Late,
    /// Ours: o_{t−1}, o_t, o_{t+1} stacked as 9 input channels of one encoder, so the first conv
    /// layers can compare pixels across frames; single frames (probes, LF latents) enter as a
    /// still window (the frame three times).
    Early,
}
