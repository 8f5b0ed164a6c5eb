//! From the 16 shapes' collections to the five sets on disk: even shares per shape, transfer
//! splits cut in drawing order, each set shuffled with a seeded permutation.

use std::collections::BTreeMap;
use std::path::Path;

use protocol::Config;
use protocol::dataset::{self, DatasetError, IdSet, Labels, Manifest, SPLITS, SetKind, TransferSet, TransferSplit};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::collector::{Collected, presence_halves, shape_share, split_sizes};
use super::example::{Frame, IdExample};

/// How every set was drawn, for its manifest.
const GENERATOR: &str = "actor dataset: a uniform random policy in 16 one-object playrooms, one per shape, \
in episodes of evaluation.dataset_episode_steps steps that each start with a playroom reset; every other \
episode, while a play-state set is owed, the agent starts within 0.9·δ of the object facing it. Each set \
takes at most one example per evaluation.dataset_stride steps of an episode and an even share per shape; \
id_easy and presence only from plain starts. Windows never cross a scene reset. Transfer splits are cut \
in drawing order per shape (train first), then every set or split is shuffled with a seeded permutation.";

fn manifest(config: &Config, kind: SetKind, count: usize, splits: Vec<(String, usize)>) -> Manifest {
    let f = kind.frames_per_example();
    let mut files = BTreeMap::from([
        (dataset::FRAMES.to_string(), format!("u8 [N,{f},H,W,3]: RGB frames, row-major, top row first")),
        (dataset::TRUTH.to_string(), format!("protocol::GroundTruth [N,{f}] (#[repr(C)], little-endian): ground truth per frame")),
        (dataset::SCENES.to_string(), format!("u64 [N,{f}]: scene id per frame; (shape, scene) names one scene")),
    ]);
    let frames_where = if kind.is_id() { "" } else { "<split>/" };
    if !frames_where.is_empty() {
        files = files.into_iter().map(|(k, v)| (format!("{frames_where}{k}"), v)).collect();
    }
    match kind {
        SetKind::IdEasy | SetKind::IdHard => {
            files.insert(dataset::ACTIONS.into(), "f32 [N,2,A]: raw a_{t-1}, a_t".into());
            files.insert(dataset::MASKED_ACTIONS.into(), "f32 [N,2,A]: masked a_{t-1}, a_t (the ID target is thresh(masked a_t))".into());
        }
        SetKind::Presence => {
            files.insert(format!("<split>/{}", dataset::LABELS_U32), "u32 [N]: 1 object in view, 0 not a pixel of it shows".into());
        }
        SetKind::Localization => {
            files.insert(
                format!("<split>/{}", dataset::LABELS_F32),
                "f32 [N,2]: object pixel centroid (x right, y down, from the top-left)".into(),
            );
        }
        SetKind::Recognition => {
            files.insert(format!("<split>/{}", dataset::LABELS_U32), "u32 [N]: shape id 0..16".into());
        }
    }
    Manifest {
        format: dataset::FORMAT,
        kind,
        profile: config.profile.clone(),
        image_height: config.playroom.image_height,
        image_width: config.playroom.image_width,
        frames_per_example: f,
        action_dim: protocol::wire::ActionLayout::new(1).dim(),
        count,
        seed: config.evaluation.dataset_seed,
        splits,
        files,
        generator: GENERATOR.into(),
    }
}

/// A seeded permutation of 0..n, one stream per set and split.
fn permutation(seed: u64, salt: u64, n: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed ^ salt.wrapping_mul(0x9E37_79B9_7F4A_7C15)));
    order
}

fn id_set(config: &Config, kind: SetKind, examples: Vec<&IdExample>) -> IdSet {
    let order = permutation(config.evaluation.dataset_seed, kind as u64 + 1, examples.len());
    let mut set = IdSet {
        manifest: manifest(config, kind, examples.len(), vec![]),
        frames: Vec::new(),
        actions: Vec::new(),
        masked_actions: Vec::new(),
        truth: Vec::new(),
        scenes: Vec::new(),
    };
    for &i in &order {
        let e = examples[i];
        for f in &e.frames {
            set.frames.extend_from_slice(&f.pixels);
            set.truth.push(f.truth);
            set.scenes.push(f.scene);
        }
        for a in &e.actions {
            set.actions.extend_from_slice(&a.raw);
            set.masked_actions.extend_from_slice(&a.masked);
        }
    }
    set
}

fn transfer_split(frames: Vec<&Frame>, kind: SetKind, order: &[usize]) -> TransferSplit {
    let mut split = TransferSplit { frames: Vec::new(), truth: Vec::new(), scenes: Vec::new(), labels: Labels::Class(Vec::new()) };
    let mut classes = Vec::new();
    let mut points = Vec::new();
    for &i in order {
        let f = frames[i];
        split.frames.extend_from_slice(&f.pixels);
        split.truth.push(f.truth);
        split.scenes.push(f.scene);
        let object = &f.truth.objects[0];
        match kind {
            SetKind::Presence => classes.push(u32::from(f.truth.n_in_view >= 1)),
            SetKind::Recognition => classes.push(object.shape_id),
            _ => points.push(object.centroid),
        }
    }
    split.labels = if kind == SetKind::Localization { Labels::Point(points) } else { Labels::Class(classes) };
    split
}

/// Cut one transfer set's splits from the shapes' frames: split k takes, from every shape, its
/// share of the split's size, in drawing order after the shares of the splits before it.
fn transfer_set(config: &Config, kind: SetKind, shapes: &[Collected]) -> TransferSet {
    let sizes = split_sizes(&config.evaluation);
    let sources: Vec<Vec<&[Frame]>> = shapes
        .iter()
        .map(|c| match kind {
            SetKind::Presence => vec![&c.absent[..], &c.present[..]],
            SetKind::Localization => vec![&c.localization[..]],
            _ => vec![&c.recognition[..]],
        })
        .collect();
    let mut cursors: Vec<Vec<usize>> = sources.iter().map(|s| vec![0; s.len()]).collect();
    let mut splits = Vec::new();
    for (k, &n) in sizes.iter().enumerate() {
        let parts: Vec<usize> = match kind {
            SetKind::Presence => {
                let (absent, present) = presence_halves(n);
                vec![absent, present]
            }
            _ => vec![n],
        };
        let mut frames: Vec<&Frame> = Vec::with_capacity(n);
        for (shape, source) in sources.iter().enumerate() {
            for (p, &part) in parts.iter().enumerate() {
                let take = shape_share(part, shape);
                let at = cursors[shape][p];
                frames.extend(source[p][at..at + take].iter());
                cursors[shape][p] += take;
            }
        }
        let salt = 16 * (kind as u64 + 1) + k as u64;
        let order = permutation(config.evaluation.dataset_seed, salt, frames.len());
        splits.push(transfer_split(frames, kind, &order));
    }
    let named = SPLITS.iter().zip(sizes).map(|(s, n)| (s.to_string(), n)).collect();
    TransferSet { manifest: manifest(config, kind, sizes.iter().sum(), named), splits }
}

/// Write the five sets into `out/<set>/`. `shapes[s]` is shape s's full collection.
pub fn write_sets(config: &Config, out: &Path, shapes: &[Collected]) -> Result<(), DatasetError> {
    let easy: Vec<&IdExample> = shapes.iter().flat_map(|c| &c.id_easy).collect();
    let hard: Vec<&IdExample> = shapes.iter().flat_map(|c| &c.id_hard).collect();
    id_set(config, SetKind::IdEasy, easy).write(&out.join(SetKind::IdEasy.dir_name()))?;
    id_set(config, SetKind::IdHard, hard).write(&out.join(SetKind::IdHard.dir_name()))?;
    for kind in [SetKind::Presence, SetKind::Localization, SetKind::Recognition] {
        transfer_set(config, kind, shapes).write(&out.join(kind.dir_name()))?;
    }
    Ok(())
}
