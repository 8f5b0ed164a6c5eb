//! Replacing a small file so that a reader or a crash never sees half of it: write a temporary
//! file beside it, then rename it over the old one (atomic within one file system).

use std::path::Path;

/// Write `bytes` to `path` through `.<name>.tmp` in the same directory and a rename.
pub fn write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}
