//! Checkpoints: everything needed to resume (weights, Adam moments, policy_version, counters) in
//! one file, written to a temporary name, synced, then renamed — so a crash at any moment leaves the
//! previous checkpoint intact. A checksum guards against a truncated or damaged file; `newest`
//! skips such a file and falls back to the one before.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use protocol::wire::PlayStats;
use serde::{Deserialize, Serialize};

use crate::tfevents::crc32c;

const MAGIC: &[u8; 8] = b"PLAYCKPT";
const FORMAT: u32 = 1;

/// Counters that survive a restart. Fields added after the first checkpoints were written have
/// serde defaults, so every checkpoint written so far still loads.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    pub policy_version: u64,
    /// The run's play totals, written inline (`env_steps`, `play_steps`, ...) as they always were.
    #[serde(flatten)]
    pub play: PlayStats,
    pub slices_trained: u64,
    /// Slices refused, all reasons together.
    pub slices_refused: u64,
    pub variant: String,
    pub profile: String,
    /// Slices refused by reason (`protocol::wire::SliceError::REASONS`).
    #[serde(default)]
    pub refused: BTreeMap<String, u64>,
    /// Slices dropped from full per-actor queues.
    #[serde(default)]
    pub slices_dropped: u64,
    /// Updates skipped because their loss or gradients were not finite.
    #[serde(default)]
    pub updates_skipped: u64,
    /// Seconds of training before this checkpoint (summed over resumes), so `wall_s` continues.
    #[serde(default)]
    pub wall_s: f64,
}

impl Counters {
    /// JSON has no infinity or NaN (serde_json writes `null`, which then fails to load): such a
    /// value can only come from a bug, and must not cost the checkpoint. Clamped to the finite range.
    fn finite(&self) -> Counters {
        let clamp = |v: f64| if v.is_nan() { 0.0 } else { v.clamp(f64::MIN, f64::MAX) };
        let play = PlayStats { distance_sum: clamp(self.play.distance_sum), ..self.play };
        Counters { play, wall_s: clamp(self.wall_s), ..self.clone() }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("checkpoint I/O at {path}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not a valid checkpoint: {reason}")]
    Invalid { path: PathBuf, reason: String },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io { path: path.to_path_buf(), source }
}

pub fn file_name(policy_version: u64) -> String {
    format!("ckpt-{policy_version:010}.bin")
}

/// The policy_version a checkpoint file name carries (`ckpt-<version>.bin`).
pub fn version_of(path: &Path) -> Option<u64> {
    path.file_name()?.to_str()?.strip_prefix("ckpt-")?.strip_suffix(".bin")?.parse().ok()
}

/// Write a checkpoint atomically into `dir`, keeping the newest `keep` (0: all); returns its path.
pub fn save(dir: &Path, counters: &Counters, state: &[u8], keep: usize) -> Result<PathBuf, CheckpointError> {
    fs::create_dir_all(dir).map_err(io(dir))?;
    let counters = &counters.finite();
    let meta = serde_json::to_vec(counters).expect("counters serialise");
    // Every checkpoint written must load again: check the metadata reads back before writing.
    let back: Result<Counters, _> = serde_json::from_slice(&meta);
    if back.as_ref().ok() != Some(counters) {
        let reason = format!("its counters would not read back: {back:?}");
        return Err(CheckpointError::Invalid { path: dir.join(file_name(counters.policy_version)), reason });
    }
    let mut bytes = Vec::with_capacity(32 + meta.len() + state.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&FORMAT.to_le_bytes());
    bytes.extend_from_slice(&(meta.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&meta);
    bytes.extend_from_slice(&(state.len() as u64).to_le_bytes());
    bytes.extend_from_slice(state);
    let crc = crc32c(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());

    let path = dir.join(file_name(counters.policy_version));
    protocol::atomic::write(&path, &bytes).map_err(io(&path))?;
    if keep > 0 {
        for old in list(dir).into_iter().skip(keep) {
            let _ = fs::remove_file(old);
        }
    }
    Ok(path)
}

/// Checkpoint files in `dir`, newest first.
pub fn list(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("ckpt-") && n.ends_with(".bin")))
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files.reverse();
    files
}

/// Read and verify one checkpoint file.
pub fn load(path: &Path) -> Result<(Counters, Vec<u8>), CheckpointError> {
    let bytes = fs::read(path).map_err(io(path))?;
    let invalid = |reason: &str| CheckpointError::Invalid { path: path.to_path_buf(), reason: reason.to_string() };
    if bytes.len() < 8 + 4 + 8 + 8 + 4 || &bytes[..8] != MAGIC {
        return Err(invalid("wrong magic or too short"));
    }
    let (body, crc) = bytes.split_at(bytes.len() - 4);
    if crc32c(body) != u32::from_le_bytes(crc.try_into().unwrap()) {
        return Err(invalid("checksum mismatch (truncated or damaged)"));
    }
    let format = u32::from_le_bytes(body[8..12].try_into().unwrap());
    if format != FORMAT {
        return Err(invalid(&format!("format {format}, expected {FORMAT}")));
    }
    let meta_len = u64::from_le_bytes(body[12..20].try_into().unwrap()) as usize;
    let meta_end = 20 + meta_len;
    let counters: Counters = serde_json::from_slice(body.get(20..meta_end).ok_or_else(|| invalid("short metadata"))?)
        .map_err(|e| invalid(&format!("metadata: {e}")))?;
    let state_len = u64::from_le_bytes(body.get(meta_end..meta_end + 8).ok_or_else(|| invalid("short"))?.try_into().unwrap()) as usize;
    let state = body.get(meta_end + 8..meta_end + 8 + state_len).ok_or_else(|| invalid("short state"))?.to_vec();
    Ok((counters, state))
}

/// The newest valid checkpoint in `dir`, skipping (with a warning) any that fail verification.
pub fn newest(dir: &Path) -> Option<(PathBuf, Counters, Vec<u8>)> {
    for path in list(dir) {
        match load(&path) {
            Ok((c, s)) => return Some((path, c, s)),
            Err(e) => tracing::warn!("skipping checkpoint: {:#}", anyhow::Error::new(e)),
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counters(v: u64) -> Counters {
        Counters {
            policy_version: v,
            play: PlayStats { env_steps: 48 * v, ..Default::default() },
            variant: "ID-SP".into(),
            ..Counters::default()
        }
    }

    #[test]
    fn file_names_carry_the_policy_version() {
        assert_eq!(version_of(Path::new(&format!("/x/{}", file_name(1234)))), Some(1234));
        assert_eq!(version_of(Path::new("/x/.ckpt-0000000001.bin.tmp")), None);
    }

    #[test]
    fn save_then_load_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = save(dir.path(), &counters(5), b"state bytes", 3).unwrap();
        let (c, s) = load(&path).unwrap();
        assert_eq!(c, counters(5));
        assert_eq!(s, b"state bytes");
    }

    #[test]
    fn newest_skips_a_damaged_file_and_old_ones_are_pruned() {
        let dir = tempfile::tempdir().unwrap();
        for v in 1..=5 {
            save(dir.path(), &counters(v), &[v as u8; 100], 3).unwrap();
        }
        assert_eq!(list(dir.path()).len(), 3);
        // Damage the newest: truncate it, as a crash during a non-atomic write would.
        let newest_path = dir.path().join(file_name(5));
        let bytes = fs::read(&newest_path).unwrap();
        fs::write(&newest_path, &bytes[..bytes.len() / 2]).unwrap();
        let (path, c, s) = newest(dir.path()).unwrap();
        assert_eq!(path, dir.path().join(file_name(4)));
        assert_eq!(c.policy_version, 4);
        assert_eq!(s, vec![4u8; 100]);
        // A flipped byte is caught by the checksum.
        let p4 = dir.path().join(file_name(4));
        let mut bytes = fs::read(&p4).unwrap();
        bytes[40] ^= 1;
        fs::write(&p4, bytes).unwrap();
        assert!(matches!(load(&p4), Err(CheckpointError::Invalid { .. })));
    }

    #[test]
    fn extreme_counters_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let extreme = Counters {
            policy_version: u64::MAX,
            play: PlayStats { env_steps: u64::MAX, play_steps: u64::MAX, play2_steps: u64::MAX, distance_sum: f64::MAX },
            slices_trained: u64::MAX,
            slices_refused: u64::MAX,
            refused: BTreeMap::from([("counters".to_string(), u64::MAX)]),
            slices_dropped: u64::MAX,
            updates_skipped: u64::MAX,
            wall_s: f64::MIN_POSITIVE,
            ..counters(1)
        };
        let path = save(dir.path(), &extreme, b"s", 0).unwrap();
        assert_eq!(load(&path).unwrap().0, extreme);
        // Non-finite values (the sum of two slices' distances overflowed, once) are clamped.
        let play = PlayStats { distance_sum: f64::INFINITY, ..Default::default() };
        let inf = Counters { policy_version: 2, play, wall_s: f64::NAN, ..counters(2) };
        let (back, _) = load(&save(dir.path(), &inf, b"s", 0).unwrap()).unwrap();
        assert_eq!((back.play.distance_sum, back.wall_s), (f64::MAX, 0.0));
    }

    #[test]
    fn a_checkpoint_of_the_first_format_still_loads() {
        // Counters as checkpoints held them before refusals by reason, drops, skips and wall_s.
        let old = br#"{"policy_version":7,"env_steps":336,"play_steps":3,"play2_steps":0,"distance_sum":840.5,"slices_trained":224,"slices_refused":2,"variant":"ID-SP","profile":"cpu"}"#;
        let c: Counters = serde_json::from_slice(old).unwrap();
        assert_eq!((c.policy_version, c.slices_refused, c.wall_s, c.refused.len()), (7, 2, 0.0, 0));
    }

    #[test]
    fn no_temporary_files_are_left_behind() {
        let dir = tempfile::tempdir().unwrap();
        save(dir.path(), &counters(1), b"x", 3).unwrap();
        save(dir.path(), &counters(2), b"y", 0).unwrap();
        save(dir.path(), &counters(3), b"z", 0).unwrap();
        save(dir.path(), &counters(4), b"w", 0).unwrap();
        assert_eq!(list(dir.path()).len(), 4, "keep = 0 keeps every checkpoint");
        let names: Vec<_> = fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert!(names.iter().all(|n| n.to_string_lossy().starts_with("ckpt-")), "{names:?}");
    }
}
