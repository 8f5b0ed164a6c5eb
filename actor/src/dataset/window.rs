//! The ID window: the last three frames of the current scene and the two actions between them.

use std::collections::VecDeque;

use protocol::GroundTruth;

/// One rendered frame with what is true of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// RGB u8, H×W×3.
    pub pixels: Vec<u8>,
    pub truth: GroundTruth,
    /// The playroom's scene id when the frame was rendered.
    pub scene: u64,
}

/// An action as chosen and as it acted.
#[derive(Debug, Clone, PartialEq)]
pub struct Acted {
    pub raw: Vec<f32>,
    pub masked: Vec<f32>,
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

/// The frames and actions since the scene began, at most one window's worth.
#[derive(Debug, Default)]
pub struct Window {
    frames: VecDeque<Frame>,
    actions: VecDeque<Acted>,
}

impl Window {
    /// Forget everything: `first` opens a new scene, so no window reaches back past it.
    pub fn restart(&mut self, first: Frame) {
        self.frames.clear();
        self.actions.clear();
        self.frames.push_back(first);
    }

    /// `acted` moved the playroom from the newest frame to `next`, in the same scene.
    pub fn push(&mut self, acted: Acted, next: Frame) {
        debug_assert_eq!(self.frames.back().map(|f| f.scene), Some(next.scene), "push crosses a scene");
        self.frames.push_back(next);
        self.actions.push_back(acted);
        if self.frames.len() > 3 {
            self.frames.pop_front();
            self.actions.pop_front();
        }
    }

    /// The window ending at the newest frame, once the scene has three frames.
    pub fn example(&self) -> Option<IdExample> {
        if self.frames.len() < 3 {
            return None;
        }
        let f = |i: usize| self.frames[i].clone();
        let a = |i: usize| self.actions[i].clone();
        Some(IdExample { frames: [f(0), f(1), f(2)], actions: [a(0), a(1)] })
    }
}
