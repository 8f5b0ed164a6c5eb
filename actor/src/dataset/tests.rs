//! What a user of the datasets relies on: the split rules, one scene per window, every shape in
//! every set, balanced presence, play-state transfer frames, and the same bytes from the same seed.

use std::collections::BTreeSet;
use std::path::Path;

use protocol::dataset::{IdSet, Labels, SPLITS, SetKind, TransferSet};
use protocol::{Config, GroundTruth};

use super::example::{Acted, Frame, Window};
use crate::playroom::N_SHAPES;

/// The smoke profile; episodes longer than its scenes (64–128 steps), so scene resets happen
/// inside episodes and the window rule is exercised.
fn smoke(seed: u64) -> Config {
    protocol::testing::smoke(&[format!("evaluation.dataset_seed={seed}").as_str(), "evaluation.dataset_episode_steps=150"])
}

fn generated(seed: u64) -> (tempfile::TempDir, Config) {
    let dir = tempfile::tempdir().unwrap();
    let config = smoke(seed);
    super::generate(&config, dir.path(), 2).expect("datasets generate");
    (dir, config)
}

fn shapes_of(truth: &[GroundTruth]) -> BTreeSet<u32> {
    truth.iter().map(|t| t.objects[0].shape_id).collect()
}

#[test]
fn generated_sets_follow_the_split_rules() {
    let (dir, config) = generated(12345);
    let e = &config.evaluation;
    let all_shapes: BTreeSet<u32> = (0..N_SHAPES as u32).collect();

    for (kind, size, hard) in [(SetKind::IdEasy, e.val_easy, false), (SetKind::IdHard, e.val_hard, true)] {
        let set = IdSet::load(&dir.path().join(kind.dir_name())).unwrap();
        assert_eq!(set.len(), size, "{kind:?} size");
        assert_eq!(set.manifest.action_dim, 8);
        for i in 0..set.len() {
            let t = &set.truth[3 * i..3 * i + 3];
            assert_eq!(t[1].is_play_state(), hard, "{kind:?} example {i}: o_t play state must decide the split");
            let s = &set.scenes[3 * i..3 * i + 3];
            assert!(s[0] == s[1] && s[1] == s[2], "{kind:?} example {i} crosses a scene reset: scenes {s:?}");
            assert!(t.iter().all(|t| t.objects[0].shape_id == t_shape(t)), "one object per playroom");
        }
        assert_eq!(shapes_of(&set.truth), all_shapes, "{kind:?} holds every shape");
        // The raw action is the one chosen; the masked one never acts beyond it.
        assert!(set.actions.iter().all(|a| (-1.0..=1.0).contains(a)));
        assert!(set.masked_actions.iter().zip(&set.actions).all(|(m, a)| *m == 0.0 || m == a));
    }

    let sizes = [e.transfer_train, e.transfer_val, e.transfer_test];
    for (k, split) in SPLITS.iter().enumerate() {
        let (_, presence) = TransferSet::load(&dir.path().join("presence"), split).unwrap();
        let Labels::Class(labels) = &presence.labels else { panic!("presence labels are classes") };
        assert_eq!(labels.len(), sizes[k]);
        let present = labels.iter().filter(|&&l| l == 1).count();
        assert_eq!(present, sizes[k] / 2, "presence {split} is balanced");
        for (l, t) in labels.iter().zip(&presence.truth) {
            match l {
                1 => assert!(t.n_in_view >= 1),
                0 => assert_eq!(t.objects[0].visible_pixels, 0),
                other => panic!("presence label {other}"),
            }
        }
        assert_eq!(shapes_of(&presence.truth), all_shapes, "presence {split} holds every shape");

        let (_, localization) = TransferSet::load(&dir.path().join("localization"), split).unwrap();
        let Labels::Point(points) = &localization.labels else { panic!("localization labels are points") };
        assert_eq!(points.len(), sizes[k]);
        for (p, t) in points.iter().zip(&localization.truth) {
            assert!(t.is_play_state(), "localization frames are play states");
            assert_eq!(*p, t.objects[0].centroid);
            assert!(p[0] >= 0.0 && p[0] < config.playroom.image_width as f32);
        }

        let (_, recognition) = TransferSet::load(&dir.path().join("recognition"), split).unwrap();
        let Labels::Class(ids) = &recognition.labels else { panic!("recognition labels are classes") };
        assert!(recognition.truth.iter().all(GroundTruth::is_play_state), "recognition frames are play states");
        assert!(ids.iter().zip(&recognition.truth).all(|(id, t)| *id == t.objects[0].shape_id));
        assert_eq!(ids.iter().copied().collect::<BTreeSet<_>>(), all_shapes, "recognition {split} holds every shape");
    }
}

fn t_shape(t: &GroundTruth) -> u32 {
    t.objects[0].shape_id
}

fn all_bytes(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let name = path.strip_prefix(dir).unwrap().display().to_string();
                files.push((name, std::fs::read(&path).unwrap()));
            }
        }
    }
    files.sort();
    files
}

#[test]
fn the_same_seed_gives_the_same_bytes_and_another_seed_does_not() {
    let config = smoke(7);
    let (a, b, c) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    // Thread count must not matter either.
    super::generate(&config, a.path(), 1).unwrap();
    super::generate(&config, b.path(), 2).unwrap();
    super::generate(&smoke(8), c.path(), 2).unwrap();
    let (fa, fb, fc) = (all_bytes(a.path()), all_bytes(b.path()), all_bytes(c.path()));
    assert_eq!(fa.len(), 5 + 2 * 5 + 3 * 3 * 4, "every set's manifest and arrays are written");
    for ((na, ba), (nb, bb)) in fa.iter().zip(&fb) {
        assert_eq!(na, nb);
        assert!(ba == bb, "{na} differs between two runs with the same seed");
    }
    let frames = |f: &[(String, Vec<u8>)]| f.iter().find(|(n, _)| n == "id_hard/frames.u8").unwrap().1.clone();
    assert_ne!(frames(&fa), frames(&fc), "the seed changes the data");
}

fn frame(scene: u64, tag: u8) -> Frame {
    Frame { pixels: vec![tag], truth: GroundTruth::default(), scene }
}

fn acted(v: f32) -> Acted {
    Acted { raw: vec![v], masked: vec![v] }
}

#[test]
fn a_window_holds_the_last_three_frames_of_one_scene() {
    let mut w = Window::default();
    w.restart(frame(0, 0));
    assert!(w.example().is_none());
    w.push(acted(0.0), frame(0, 1));
    assert!(w.example().is_none(), "two frames are no window");
    w.push(acted(1.0), frame(0, 2));
    w.push(acted(2.0), frame(0, 3));
    let e = w.example().unwrap();
    assert_eq!(e.frames.iter().map(|f| f.pixels[0]).collect::<Vec<_>>(), [1, 2, 3]);
    // a_{t−1} moved o_{t−1} to o_t, a_t moved o_t to o_{t+1}.
    assert_eq!(e.actions.iter().map(|a| a.raw[0]).collect::<Vec<_>>(), [1.0, 2.0]);
    w.restart(frame(1, 4));
    w.push(acted(3.0), frame(1, 5));
    assert!(w.example().is_none(), "a reset starts the window over");
}
