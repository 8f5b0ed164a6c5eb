//! The window of one scene's last three frames and the two actions between them — what the
//! policy acts on (o_{t−1}, o_t), what a step's world-model loss needs (o_{t−1}, o_t, o_{t+1},
//! a_{t−1}, a_t), and what an ID dataset example holds. `F` is what a frame is to its user: the
//! actor loop keeps encodings, the dataset collector pixels with their ground truth.

use std::collections::VecDeque;

/// An action as chosen and as it acted (empty slots zeroed).
#[derive(Debug, Clone, PartialEq)]
pub struct Acted {
    pub raw: Vec<f32>,
    pub masked: Vec<f32>,
}

/// At most three frames and two actions, all of one scene.
#[derive(Debug)]
pub struct Window<F> {
    frames: VecDeque<F>,
    actions: VecDeque<Acted>,
}

impl<F> Default for Window<F> {
    fn default() -> Self {
        Window { frames: VecDeque::new(), actions: VecDeque::new() }
    }
}

impl<F> Window<F> {
    /// Forget everything (a scene ended): no window reaches back past a scene's first frame.
    pub fn clear(&mut self) {
        self.frames.clear();
        self.actions.clear();
    }

    /// `first` opens a new scene.
    pub fn restart(&mut self, first: F) {
        self.clear();
        self.observed(first);
    }

    /// The newest frame.
    pub fn observed(&mut self, frame: F) {
        self.frames.push_back(frame);
        if self.frames.len() > 3 {
            self.frames.pop_front();
        }
    }

    /// The action taken on the newest frame.
    pub fn acted(&mut self, acted: Acted) {
        self.actions.push_back(acted);
        if self.actions.len() > 2 {
            self.actions.pop_front();
        }
    }

    /// `acted` moved the playroom from the newest frame to `next`, in the same scene.
    pub fn push(&mut self, acted: Acted, next: F) {
        self.acted(acted);
        self.observed(next);
    }

    /// The newest frame (o_t) and the one before it in this scene (o_{t−1}), if any.
    pub fn newest(&self) -> Option<(Option<&F>, &F)> {
        let n = self.frames.len();
        Some((n.checked_sub(2).map(|i| &self.frames[i]), self.frames.back()?))
    }

    /// o_{t−1}, o_t, o_{t+1} and a_{t−1}, a_t, once the scene has three frames.
    pub fn full(&self) -> Option<([&F; 3], [&Acted; 2])> {
        let (f, a) = (&self.frames, &self.actions);
        (f.len() == 3 && a.len() == 2).then(|| ([&f[0], &f[1], &f[2]], [&a[0], &a[1]]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn acted(v: f32) -> Acted {
        Acted { raw: vec![v], masked: vec![v] }
    }

    #[test]
    fn the_window_slides_over_three_frames_and_never_crosses_a_scene() {
        let mut w = Window::default();
        w.restart(0);
        assert_eq!(w.newest(), Some((None, &0)));
        w.push(acted(0.0), 1);
        assert!(w.full().is_none(), "two frames are not a window");
        w.push(acted(1.0), 2);
        w.push(acted(2.0), 3);
        let (frames, actions) = w.full().unwrap();
        assert_eq!(frames, [&1, &2, &3]);
        assert_eq!(actions.map(|a| a.raw[0]), [1.0, 2.0]);
        assert_eq!(w.newest(), Some((Some(&2), &3)));
        w.restart(10);
        assert!(w.full().is_none() && w.newest() == Some((None, &10)), "a new scene starts over");
    }
}
