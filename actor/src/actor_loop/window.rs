//! The acting window: encodings of the last three frames of the current scene and the two actions
//! between them — what the policy acts on (o_{t−1}, o_t) and what the world-model loss of a step
//! needs (o_{t−1}, o_t, o_{t+1}, a_{t−1}, a_t).

use std::collections::VecDeque;

use model::{Encoding, Models};

/// At most three encodings and two (raw, masked) actions, all of one scene.
#[derive(Debug, Default)]
pub struct Window {
    pub codes: VecDeque<Encoding>,
    actions: VecDeque<(Vec<f32>, Vec<f32>)>,
}

impl Window {
    /// The newest frame's encoding.
    pub fn observed(&mut self, code: Encoding) {
        self.codes.push_back(code);
        if self.codes.len() > 3 {
            self.codes.pop_front();
        }
    }

    /// An action moved the playroom to the next frame; a scene that ended starts the window over.
    pub fn acted(&mut self, raw: Vec<f32>, masked: Vec<f32>, scene_over: bool) {
        if scene_over {
            self.codes.clear();
            self.actions.clear();
            return;
        }
        self.actions.push_back((raw, masked));
        if self.actions.len() > 2 {
            self.actions.pop_front();
        }
    }

    /// The world-model loss l_{t+1} of the newest step, once the scene has three frames.
    pub fn loss(&self, models: &Models) -> Option<f32> {
        let (c, a) = (&self.codes, &self.actions);
        (c.len() == 3 && a.len() == 2).then(|| {
            let raw = [a[0].0.as_slice(), a[1].0.as_slice()];
            let masked = [a[0].1.as_slice(), a[1].1.as_slice()];
            models.step_loss([&c[0], &c[1], &c[2]], raw, masked)
        })
    }
}
