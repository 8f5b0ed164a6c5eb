//! The actor's history: a ring of the most recent steps (the paper's "data buffer of
//! 250 timesteps") and the cutting of history slices from it.
//!
//! Entry s holds o_s with its ground truth, the world-model loss l_s (known once o_s exists and two
//! earlier frames of the same scene do), and — once the policy has acted on o_s — the action a_s and
//! its masked form. A slice at anchor t needs entries t−1 … t+T of one scene, all with losses from
//! t+1 on and actions at t−1 and t.

use std::collections::VecDeque;

use protocol::GroundTruth;
use protocol::wire::{HistorySlice, SLICE_FRAMES, SliceHeader, SliceLayout};
use rand::Rng;

#[derive(Debug, Clone)]
struct Entry {
    step: u64,
    scene_id: u64,
    frame: Vec<u8>,
    truth: GroundTruth,
    loss: Option<f32>,
    action: Option<Vec<f32>>,
    masked_action: Option<Vec<f32>>,
}

/// The newest observation in the history (`History::newest`).
#[derive(Debug, Clone, Copy)]
pub struct Newest<'a> {
    pub scene_id: u64,
    pub truth: &'a GroundTruth,
    /// o_{t−1}'s frame, when it is of the same scene.
    pub previous: Option<&'a [u8]>,
    pub frame: &'a [u8],
}

/// Ring buffer of the last `capacity` steps.
#[derive(Debug)]
pub struct History {
    capacity: usize,
    horizon: usize,
    entries: VecDeque<Entry>,
}

impl History {
    pub fn new(capacity: usize, horizon: usize) -> Self {
        assert!(capacity > horizon + 1, "a history must hold one slice window (T + 2 steps)");
        History { capacity, horizon, entries: VecDeque::with_capacity(capacity) }
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Record a new observation o_s (step numbers must increase by one).
    pub fn push_frame(&mut self, step: u64, scene_id: u64, frame: &[u8], truth: GroundTruth, loss: Option<f32>) {
        if let Some(last) = self.entries.back() {
            debug_assert_eq!(last.step + 1, step, "history steps must be consecutive");
        }
        if self.entries.len() == self.capacity {
            // Reuse the oldest frame buffer: no allocation per step once the ring is full.
            let mut buffer = self.entries.pop_front().expect("full ring").frame;
            buffer.clear();
            buffer.extend_from_slice(frame);
            self.entries.push_back(Entry { step, scene_id, frame: buffer, truth, loss, action: None, masked_action: None });
        } else {
            self.entries.push_back(Entry { step, scene_id, frame: frame.to_vec(), truth, loss, action: None, masked_action: None });
        }
    }

    /// Record the action the policy took on the newest observation, and its masked form.
    pub fn set_action(&mut self, action: &[f32], masked_action: &[f32]) {
        let last = self.entries.back_mut().expect("an action follows an observation");
        last.action = Some(action.to_vec());
        last.masked_action = Some(masked_action.to_vec());
    }

    /// The newest observation o_t, with the frame of o_{t−1} when it is of the same scene — what
    /// the live page shows of the state acted in.
    pub fn newest(&self) -> Option<Newest<'_>> {
        let last = self.entries.back()?;
        let previous = self.entries.len().checked_sub(2).map(|i| &self.entries[i]).filter(|e| e.scene_id == last.scene_id);
        Some(Newest { scene_id: last.scene_id, truth: &last.truth, previous: previous.map(|e| e.frame.as_slice()), frame: &last.frame })
    }

    /// Ring positions i (entry index) that can serve as anchor t.
    pub fn valid_anchors(&self) -> Vec<usize> {
        let t_max = self.horizon;
        let n = self.entries.len();
        if n < t_max + 2 {
            return Vec::new();
        }
        (1..n - t_max)
            .filter(|&i| {
                let scene = self.entries[i].scene_id;
                let window_ok = (i - 1..=i + t_max).all(|j| self.entries[j].scene_id == scene);
                let actions_ok = self.entries[i - 1].action.is_some() && self.entries[i].action.is_some();
                let losses_ok = (i + 1..=i + t_max).all(|j| self.entries[j].loss.is_some());
                window_ok && actions_ok && losses_ok
            })
            .collect()
    }

    /// Cut `count` slices at anchors drawn uniformly from the valid range (with replacement, as the
    /// paper samples slices), or none if no anchor is valid yet.
    pub fn cut_slices(&self, count: usize, layout: &SliceLayout, header: SliceHeader, rng: &mut impl Rng) -> Vec<HistorySlice> {
        let anchors = self.valid_anchors();
        if anchors.is_empty() {
            return Vec::new();
        }
        (0..count).map(|_| self.slice_at(anchors[rng.random_range(0..anchors.len())], layout, header)).collect()
    }

    fn slice_at(&self, i: usize, layout: &SliceLayout, header: SliceHeader) -> HistorySlice {
        let e = &self.entries;
        let mut frames = Vec::with_capacity(layout.frames_len());
        let mut truth = [GroundTruth::default(); SLICE_FRAMES];
        for (k, j) in (i - 1..=i + 1).enumerate() {
            frames.extend_from_slice(&e[j].frame);
            truth[k] = e[j].truth;
        }
        let pair = |f: fn(&Entry) -> &Option<Vec<f32>>| -> Vec<f32> {
            [&e[i - 1], &e[i]].iter().flat_map(|x| f(x).as_ref().expect("checked anchor").iter().copied()).collect()
        };
        HistorySlice {
            header: SliceHeader { scene_id: e[i].scene_id, step: e[i].step, ..header },
            actions: pair(|x| &x.action),
            masked_actions: pair(|x| &x.masked_action),
            losses: (i + 1..=i + self.horizon).map(|j| e[j].loss.expect("checked anchor")).collect(),
            truth,
            frames,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn layout() -> SliceLayout {
        SliceLayout { frame_bytes: 4, action_dim: 2, horizon: 3 }
    }

    /// Fill a history whose step s has frame bytes [s; 4], action [s, -s], loss s/100 (from the
    /// third step of its scene on), scene changes at the given steps.
    fn history(steps: u64, scene_starts: &[u64], capacity: usize) -> History {
        let mut h = History::new(capacity, 3);
        let mut scene = 0;
        let mut scene_start = 0;
        for s in 0..steps {
            if scene_starts.contains(&s) {
                scene += 1;
                scene_start = s;
            }
            let loss = (s >= scene_start + 2).then_some(s as f32 / 100.0);
            h.push_frame(s, scene, &[s as u8; 4], GroundTruth::default(), loss);
            if s + 1 < steps {
                h.set_action(&[s as f32, -(s as f32)], &[s as f32, 0.0]);
            }
        }
        h
    }

    #[test]
    fn a_slice_holds_the_window_of_its_anchor() {
        let h = history(20, &[], 50);
        let s = h.slice_at(5, &layout(), layout().header());
        assert_eq!(s.header.step, 5);
        assert_eq!(s.frames, [[4u8; 4], [5; 4], [6; 4]].concat());
        assert_eq!(s.actions, vec![4.0, -4.0, 5.0, -5.0]);
        assert_eq!(s.masked_actions, vec![4.0, 0.0, 5.0, 0.0]);
        assert_eq!(s.losses, vec![0.06, 0.07, 0.08]);
    }

    #[test]
    fn anchors_never_span_a_scene_reset() {
        let h = history(30, &[10], 50);
        let anchors = h.valid_anchors();
        assert!(!anchors.is_empty());
        for i in anchors {
            let scene = h.entries[i].scene_id;
            assert!((i - 1..=i + 3).all(|j| h.entries[j].scene_id == scene), "anchor {i} spans a reset");
        }
        // First valid anchor in scene 2 (starts at step 10): t−1 = 10, so t = 11.
        assert!(h.valid_anchors().iter().any(|&i| h.entries[i].step == 11));
        assert!(!h.valid_anchors().iter().any(|&i| h.entries[i].step == 10));
        // Last anchor needs o_{t+T} and an action at t: step 29 has no action, so t + 3 <= 29.
        assert!(h.valid_anchors().iter().all(|&i| h.entries[i].step + 3 <= 29));
    }

    #[test]
    fn the_ring_keeps_only_the_last_capacity_steps() {
        let h = history(100, &[], 20);
        assert_eq!(h.len(), 20);
        assert_eq!(h.entries.front().unwrap().step, 80);
        assert_eq!(h.entries.front().unwrap().frame, vec![80u8; 4]);
    }

    #[test]
    fn no_slices_before_a_window_exists() {
        let h = history(4, &[], 20);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        assert!(h.cut_slices(2, &layout(), layout().header(), &mut rng).is_empty());
        let h = history(8, &[], 20);
        let slices = h.cut_slices(2, &layout(), layout().header(), &mut rng);
        assert_eq!(slices.len(), 2);
    }
}
