//! The evaluation datasets on disk (docs/datasets.md): one definition of their format, used by the writer
//! (`actor dataset`) and by every reader (the learner's ID validation, the transfer probes).
//!
//! A set is a directory holding `manifest.json` ([`Manifest`]) and raw little-endian arrays
//! without headers; their shapes follow from the manifest:
//!
//! | file | type | shape | holds |
//! | --- | --- | --- | --- |
//! | `frames.u8` | u8 | [N, F, H, W, 3] | RGB frames, row-major, top row first |
//! | `actions.f32` | f32 | [N, 2, A] | raw a_{t−1}, a_t (ID sets only) |
//! | `masked_actions.f32` | f32 | [N, 2, A] | masked a_{t−1}, a_t (ID sets only) |
//! | `truth.pod` | [`GroundTruth`] | [N, F] | ground truth of each frame, `#[repr(C)]` bytes |
//! | `scenes.u64` | u64 | [N, F] | scene id of each frame; (shape, scene) names one scene |
//! | `labels.u32` | u32 | [N] | presence (0/1) or recognition (shape id 0..16) |
//! | `labels.f32` | f32 | [N, 2] | localisation: pixel centroid (x right, y down) |
//!
//! F = 3 for the ID sets (o_{t−1}, o_t, o_{t+1}) and 1 for the transfer sets. ID sets keep their
//! files in the set directory; transfer sets keep one subdirectory per split (`train/`, `val/`,
//! `test/`) under one manifest.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::ground_truth::GroundTruth;

// The arrays are the machine's bytes (bytemuck); every machine we run on is little-endian.
#[cfg(target_endian = "big")]
compile_error!("the dataset format is little-endian; this target is big-endian");

/// Version of this layout, in every manifest.
pub const FORMAT: u32 = 1;
pub const MANIFEST: &str = "manifest.json";
pub const FRAMES: &str = "frames.u8";
pub const ACTIONS: &str = "actions.f32";
pub const MASKED_ACTIONS: &str = "masked_actions.f32";
pub const TRUTH: &str = "truth.pod";
pub const SCENES: &str = "scenes.u64";
pub const LABELS_U32: &str = "labels.u32";
pub const LABELS_F32: &str = "labels.f32";
/// Names of the transfer splits, in order.
pub const SPLITS: [&str; 3] = ["train", "val", "test"];

/// The five sets and their directory names under `evaluation.dataset_dir`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SetKind {
    IdEasy,
    IdHard,
    Presence,
    Localization,
    Recognition,
}

impl SetKind {
    pub const ALL: [SetKind; 5] = [SetKind::IdEasy, SetKind::IdHard, SetKind::Presence, SetKind::Localization, SetKind::Recognition];

    pub fn dir_name(self) -> &'static str {
        match self {
            SetKind::IdEasy => "id_easy",
            SetKind::IdHard => "id_hard",
            SetKind::Presence => "presence",
            SetKind::Localization => "localization",
            SetKind::Recognition => "recognition",
        }
    }

    /// Frames per example: the ID window or one frame.
    pub fn frames_per_example(self) -> usize {
        if self.is_id() { 3 } else { 1 }
    }

    pub fn is_id(self) -> bool {
        matches!(self, SetKind::IdEasy | SetKind::IdHard)
    }
}

/// `manifest.json` of one set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: u32,
    pub kind: SetKind,
    pub profile: String,
    pub image_height: u32,
    pub image_width: u32,
    /// F: frames per example.
    pub frames_per_example: usize,
    pub action_dim: usize,
    /// Examples in the set, over all splits.
    pub count: usize,
    /// `evaluation.dataset_seed` it was generated from.
    pub seed: u64,
    /// Examples per split, in split order (`train`, `val`, `test`); empty for the ID sets.
    pub splits: Vec<(String, usize)>,
    /// File name → what it holds, for a reader without this code.
    pub files: BTreeMap<String, String>,
    /// How the examples were drawn.
    pub generator: String,
}

impl Manifest {
    fn frame_bytes(&self) -> usize {
        (self.image_height * self.image_width * 3) as usize
    }

    pub fn write(&self, dir: &Path) -> Result<(), DatasetError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join(MANIFEST);
        let text = serde_json::to_string_pretty(self).expect("a manifest serialises");
        std::fs::write(&path, text + "\n").map_err(io(&path))
    }

    pub fn load(dir: &Path) -> Result<Manifest, DatasetError> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let m: Manifest = serde_json::from_str(&text).map_err(|e| DatasetError::Manifest { path: path.clone(), reason: e.to_string() })?;
        if m.format != FORMAT {
            return Err(DatasetError::Manifest { path, reason: format!("format {}, this build reads {FORMAT}", m.format) });
        }
        Ok(m)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("dataset I/O at {path}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {reason}")]
    Manifest { path: PathBuf, reason: String },
    #[error("{path} holds {found} bytes, but the manifest implies {expected}")]
    Size { path: PathBuf, expected: usize, found: usize },
    #[error("{dir} is a {found:?} set, expected {expected}")]
    Kind { dir: PathBuf, found: SetKind, expected: &'static str },
    #[error("{dir} has no split `{split}`")]
    NoSplit { dir: PathBuf, split: String },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io { path: path.to_path_buf(), source }
}

fn write_array<T: bytemuck::Pod>(dir: &Path, name: &str, data: &[T]) -> Result<(), DatasetError> {
    let path = dir.join(name);
    std::fs::write(&path, bytemuck::cast_slice::<T, u8>(data)).map_err(io(&path))
}

/// Read `name` as `count` items of `T`, refusing a file of any other size.
fn read_array<T: bytemuck::Pod>(dir: &Path, name: &str, count: usize) -> Result<Vec<T>, DatasetError> {
    let path = dir.join(name);
    let bytes = std::fs::read(&path).map_err(io(&path))?;
    let expected = count * size_of::<T>();
    if bytes.len() != expected {
        return Err(DatasetError::Size { path, expected, found: bytes.len() });
    }
    // Copies into aligned storage: a Vec<u8> need not be aligned for f32 or GroundTruth.
    let mut items = vec![T::zeroed(); count];
    bytemuck::cast_slice_mut::<T, u8>(&mut items).copy_from_slice(&bytes);
    Ok(items)
}

/// An ID validation set (`id_easy` or `id_hard`): windows o_{t−1}, o_t, o_{t+1} with a_{t−1}, a_t.
#[derive(Debug, Clone, PartialEq)]
pub struct IdSet {
    pub manifest: Manifest,
    /// [N,3,H,W,3]
    pub frames: Vec<u8>,
    /// [N,2,A]
    pub actions: Vec<f32>,
    /// [N,2,A]
    pub masked_actions: Vec<f32>,
    /// [N,3]
    pub truth: Vec<GroundTruth>,
    /// [N,3]
    pub scenes: Vec<u64>,
}

impl IdSet {
    pub fn len(&self) -> usize {
        self.manifest.count
    }

    pub fn is_empty(&self) -> bool {
        self.manifest.count == 0
    }

    /// Write the manifest and arrays into `dir` (created).
    pub fn write(&self, dir: &Path) -> Result<(), DatasetError> {
        self.manifest.write(dir)?;
        write_array(dir, FRAMES, &self.frames)?;
        write_array(dir, ACTIONS, &self.actions)?;
        write_array(dir, MASKED_ACTIONS, &self.masked_actions)?;
        write_array(dir, TRUTH, &self.truth)?;
        write_array(dir, SCENES, &self.scenes)
    }

    pub fn load(dir: &Path) -> Result<IdSet, DatasetError> {
        let manifest = Manifest::load(dir)?;
        if !manifest.kind.is_id() {
            return Err(DatasetError::Kind { dir: dir.to_path_buf(), found: manifest.kind, expected: "ID" });
        }
        let (n, f, a) = (manifest.count, manifest.frames_per_example, manifest.action_dim);
        Ok(IdSet {
            frames: read_array(dir, FRAMES, n * f * manifest.frame_bytes())?,
            actions: read_array(dir, ACTIONS, n * 2 * a)?,
            masked_actions: read_array(dir, MASKED_ACTIONS, n * 2 * a)?,
            truth: read_array(dir, TRUTH, n * f)?,
            scenes: read_array(dir, SCENES, n * f)?,
            manifest,
        })
    }
}

/// What a transfer example is labelled with.
#[derive(Debug, Clone, PartialEq)]
pub enum Labels {
    /// Presence 0/1, or the recognition shape id. [N]
    Class(Vec<u32>),
    /// The localisation pixel centroid (x, y). [N]
    Point(Vec<[f32; 2]>),
}

impl Labels {
    pub fn len(&self) -> usize {
        match self {
            Labels::Class(v) => v.len(),
            Labels::Point(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One split of a transfer set: single frames with labels.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferSplit {
    /// [N,1,H,W,3]
    pub frames: Vec<u8>,
    /// [N]
    pub truth: Vec<GroundTruth>,
    /// [N]
    pub scenes: Vec<u64>,
    pub labels: Labels,
}

impl TransferSplit {
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
}

/// A transfer set (presence, localisation or recognition): one manifest, three splits.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferSet {
    pub manifest: Manifest,
    /// In the manifest's split order.
    pub splits: Vec<TransferSplit>,
}

impl TransferSet {
    /// Write the manifest into `dir` and each split into `dir/<split>/`.
    pub fn write(&self, dir: &Path) -> Result<(), DatasetError> {
        self.manifest.write(dir)?;
        for ((name, _), split) in self.manifest.splits.iter().zip(&self.splits) {
            let sub = dir.join(name);
            std::fs::create_dir_all(&sub).map_err(io(&sub))?;
            write_array(&sub, FRAMES, &split.frames)?;
            write_array(&sub, TRUTH, &split.truth)?;
            write_array(&sub, SCENES, &split.scenes)?;
            match &split.labels {
                Labels::Class(v) => write_array(&sub, LABELS_U32, v)?,
                Labels::Point(v) => write_array(&sub, LABELS_F32, v)?,
            }
        }
        Ok(())
    }

    /// Load one split (`train`, `val` or `test`) of the set in `dir`, with its manifest.
    pub fn load(dir: &Path, split: &str) -> Result<(Manifest, TransferSplit), DatasetError> {
        let manifest = Manifest::load(dir)?;
        if manifest.kind.is_id() {
            return Err(DatasetError::Kind { dir: dir.to_path_buf(), found: manifest.kind, expected: "transfer" });
        }
        let n = manifest
            .splits
            .iter()
            .find(|(name, _)| name == split)
            .map(|(_, n)| *n)
            .ok_or_else(|| DatasetError::NoSplit { dir: dir.to_path_buf(), split: split.to_string() })?;
        let sub = dir.join(split);
        let labels = match manifest.kind {
            SetKind::Localization => Labels::Point(read_array(&sub, LABELS_F32, n)?),
            _ => Labels::Class(read_array(&sub, LABELS_U32, n)?),
        };
        let split = TransferSplit {
            frames: read_array(&sub, FRAMES, n * manifest.frame_bytes())?,
            truth: read_array(&sub, TRUTH, n)?,
            scenes: read_array(&sub, SCENES, n)?,
            labels,
        };
        Ok((manifest, split))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(kind: SetKind, count: usize, splits: Vec<(String, usize)>) -> Manifest {
        Manifest {
            format: FORMAT,
            kind,
            profile: "test".into(),
            image_height: 2,
            image_width: 3,
            frames_per_example: kind.frames_per_example(),
            action_dim: 8,
            count,
            seed: 7,
            splits,
            files: BTreeMap::new(),
            generator: "by hand".into(),
        }
    }

    fn truth(i: usize) -> GroundTruth {
        let mut t = GroundTruth { n_objects: 1, n_actionable: (i % 2) as u32, mean_distance: i as f32 * 0.5, ..Default::default() };
        t.objects[0].shape_id = i as u32 % 16;
        t.objects[0].centroid = [i as f32, -(i as f32)];
        t
    }

    #[test]
    fn an_id_set_reads_back_exactly_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let n = 3;
        let set = IdSet {
            manifest: manifest(SetKind::IdHard, n, vec![]),
            frames: (0..n * 3 * 18).map(|i| i as u8).collect(),
            actions: (0..n * 16).map(|i| i as f32 * 0.1 - 1.0).collect(),
            masked_actions: (0..n * 16).map(|i| -(i as f32) * 0.01).collect(),
            truth: (0..n * 3).map(truth).collect(),
            scenes: (0..n * 3).map(|i| i as u64 / 3).collect(),
        };
        set.write(dir.path()).unwrap();
        assert_eq!(IdSet::load(dir.path()).unwrap(), set);
        // A transfer reader refuses it rather than misreading it.
        assert!(matches!(TransferSet::load(dir.path(), "train"), Err(DatasetError::Kind { .. })));
    }

    #[test]
    fn a_truncated_array_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let set = IdSet {
            manifest: manifest(SetKind::IdEasy, 1, vec![]),
            frames: vec![1; 54],
            actions: vec![0.5; 16],
            masked_actions: vec![0.0; 16],
            truth: vec![truth(0); 3],
            scenes: vec![0; 3],
        };
        set.write(dir.path()).unwrap();
        std::fs::write(dir.path().join(ACTIONS), [0u8; 60]).unwrap();
        assert!(matches!(IdSet::load(dir.path()), Err(DatasetError::Size { expected: 64, found: 60, .. })));
    }

    #[test]
    fn every_transfer_split_reads_back_with_its_labels() {
        let dir = tempfile::tempdir().unwrap();
        let sizes = [2usize, 1, 1];
        let splits: Vec<(String, usize)> = SPLITS.iter().zip(sizes).map(|(s, n)| (s.to_string(), n)).collect();
        let split = |n: usize, k: usize| TransferSplit {
            frames: (0..n * 18).map(|i| (i + k) as u8).collect(),
            truth: (0..n).map(|i| truth(i + k)).collect(),
            scenes: (0..n).map(|i| (i + k) as u64).collect(),
            labels: Labels::Point((0..n).map(|i| [i as f32 + 0.25, k as f32]).collect()),
        };
        let set = TransferSet {
            manifest: manifest(SetKind::Localization, 4, splits),
            splits: sizes.iter().enumerate().map(|(k, &n)| split(n, k)).collect(),
        };
        set.write(dir.path()).unwrap();
        for (k, name) in SPLITS.iter().enumerate() {
            let (m, got) = TransferSet::load(dir.path(), name).unwrap();
            assert_eq!(m, set.manifest);
            assert_eq!(got, set.splits[k], "split {name}");
        }
        assert!(matches!(TransferSet::load(dir.path(), "holdout"), Err(DatasetError::NoSplit { .. })));
    }
}
