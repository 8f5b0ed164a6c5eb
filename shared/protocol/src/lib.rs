//! What every Playroom process agrees on, without libtorch: the configuration, ground truth, the
//! wire format and transport, the dataset files, and the small services every binary uses (logging,
//! progress, scheduling, termination), and the names of the files in a run directory. The bridge
//! links only this; the networks are in `model`.

pub mod atomic;
pub mod config;
pub mod dataset;
pub mod font;
pub mod ground_truth;
pub mod logging;
pub mod progress;
pub mod run_dir;
pub mod sched;
pub mod termination;
#[doc(hidden)]
pub mod testing;
pub mod transport;
pub mod wire;

pub use config::{Config, ConfigArgs, ConfigError, Variant};
pub use ground_truth::{GroundTruth, MAX_OBJECTS, ObjectTruth, SHAPE_NAMES};

/// A command refused because of how it was called, beyond its config's values — e.g. a run
/// directory that already holds a run. Like a bad flag, it is the caller's to fix: exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Map a binary's result to its exit status: 0 on success, 2 for a configuration error or a
/// [`UsageError`] (like a bad flag), 1 for anything else. The error and its context chain are logged first.
pub fn exit_code(result: anyhow::Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            let config_error = err.chain().any(|e| e.is::<ConfigError>() || e.is::<UsageError>());
            std::process::ExitCode::from(if config_error { ConfigError::EXIT_CODE as u8 } else { 1 })
        }
    }
}
