//! A run directory: the one owner of the files a run writes. The names are
//! [`protocol::run_dir`]'s (the actor's tools write some of them too, re-exported here); the rows
//! of the tables and their columns are in [`rows`], reading and writing them through the `csv`
//! crate in [`table`], and when a command may start training in a directory in [`start`]. No other
//! module spells a file or a column name, except `checkpoint`, which names its own files with their
//! format; whole-file writes go through `protocol::atomic`.

pub mod rows;
pub mod start;
pub mod table;

use std::path::{Path, PathBuf};

pub use protocol::run_dir::*;
pub use rows::{LossRow, MetricsRow, PAGE_CURVES, ValidationRow, col};
pub use start::{Difference, MAY_CHANGE_ON_RESUME, RunDirError, Start, config_differences, holds_run, prepare};
pub use table::{Appender, Table, keep_rows_through};

/// `<dir>/checkpoints`.
pub fn checkpoints(dir: &Path) -> PathBuf {
    dir.join(CHECKPOINTS_DIR)
}

/// `<dir>/logs`.
pub fn logs(dir: &Path) -> PathBuf {
    dir.join(LOGS_DIR)
}

/// `<dir>/config.toml`, the resolved config the run trains with.
pub fn config_toml(dir: &Path) -> PathBuf {
    dir.join(CONFIG_TOML)
}
