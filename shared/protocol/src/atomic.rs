//! Files that a reader or a crash never sees half of: the resolved config, checkpoints, the
//! trimmed metrics, exports, videos and the live run's status files go through here. The bytes go
//! to `.<name>.tmp` beside the target, then a rename puts them in place (atomic within one file
//! system).
//!
//! Two strengths: [`write`] syncs the file before the rename, so after a crash the target holds
//! either the old or the new bytes, never an empty file — for what a run cannot do without (the
//! resolved config, checkpoints, metrics, exports). [`replace`] skips the sync, for small files
//! rewritten every second that only show where a live run stands (status.json, processes.json).

use std::io::Write;
use std::path::{Path, PathBuf};

/// The temporary name beside `path`: hidden, so listings of a run's files never show it.
pub fn temporary(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp"))
}

/// Durably replace `path` with `bytes`: temporary file, fsync, rename, fsync of the directory.
pub fn write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temporary(path);
    {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    sync_parent(path);
    Ok(())
}

/// Make a rename itself durable. Best effort: a directory that cannot be opened or synced (some
/// file systems) still holds the complete file.
fn sync_parent(path: &Path) {
    if let Some(dir) = path.parent().and_then(|d| std::fs::File::open(if d.as_os_str().is_empty() { Path::new(".") } else { d }).ok()) {
        let _ = dir.sync_all();
    }
}

/// Replace `path` with `bytes` without syncing (a crash may leave the old file or none).
pub fn replace(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temporary(path);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

/// Durably copy `from` to `to` (a checkpoint another run starts from).
pub fn copy(from: &Path, to: &Path) -> std::io::Result<()> {
    let tmp = temporary(to);
    std::fs::copy(from, &tmp)?;
    std::fs::File::open(&tmp)?.sync_all()?;
    std::fs::rename(&tmp, to)?;
    sync_parent(to);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_holds_the_new_bytes_and_no_temporary_file_is_left() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("status.json");
        for (put, bytes) in [(write as fn(&Path, &[u8]) -> std::io::Result<()>, b"old".as_slice()), (replace, b"new")] {
            put(&path, bytes).unwrap();
            assert_eq!(std::fs::read(&path).unwrap(), bytes);
        }
        let copied = dir.path().join("copy.json");
        copy(&path, &copied).unwrap();
        assert_eq!(std::fs::read(&copied).unwrap(), b"new");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 2, "only the targets: {names:?}");
        assert_eq!(temporary(&path), dir.path().join(".status.json.tmp"));
    }
}
