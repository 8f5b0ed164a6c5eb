//! An ID dataset example: the window (`crate::window`) of three rendered frames with their ground
//! truth and the two actions between them.

use protocol::GroundTruth;

pub use crate::window::{Acted, Window};

/// One rendered frame with what is true of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// RGB u8, H×W×3.
    pub pixels: Vec<u8>,
    pub truth: GroundTruth,
    /// The playroom's scene id when the frame was rendered.
    pub scene: u64,
}

/// o_{t−1}, o_t, o_{t+1} and a_{t−1}, a_t, all of one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct IdExample {
    pub frames: [Frame; 3],
    pub actions: [Acted; 2],
}

impl IdExample {
    /// The ID validation split: hard when the object is in a play state on o_t, the frame a_t was
    /// chosen on.
    pub fn is_hard(&self) -> bool {
        self.frames[1].truth.is_play_state()
    }
}

impl Window<Frame> {
    /// The window ending at the newest frame, once the scene has three frames.
    pub fn example(&self) -> Option<IdExample> {
        let (frames, actions) = self.full()?;
        Some(IdExample { frames: frames.map(Frame::clone), actions: actions.map(Acted::clone) })
    }
}
