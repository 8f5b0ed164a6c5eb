//! The one typed configuration of a run: a TOML profile (`configs/*.toml`), plus `--set` overrides,
//! validated before anything starts.
//!
//! Every section denies unknown fields, so a typo is an error that names the field. Missing fields
//! take the paper's values (`Default`), so a profile only has to say where it differs; the shipped
//! profiles nevertheless spell out the numbers a reader would look for.

mod choices;
mod overrides;
mod sections;
mod validate;
mod watch;

use std::path::{Path, PathBuf};

pub use choices::*;
pub use overrides::apply_override;
pub use sections::*;
pub use validate::validate;
pub use watch::{WATCH_TOKEN_ENV, WatchConfig};

use serde::{Deserialize, Serialize};

/// Everything one run needs, one section per component.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The profile's name, e.g. `cpu`; written into run directories and weight headers.
    pub profile: String,
    pub playroom: PlayroomConfig,
    pub model: ModelConfig,
    pub policy: PolicyConfig,
    pub training: TrainingConfig,
    pub transport: TransportConfig,
    pub evaluation: EvaluationConfig,
    pub network: NetworkConfig,
    pub watch: WatchConfig,
}

/// What can go wrong while loading a config. Every variant names the file, key or field involved.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("config {origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("--set {assignment}: {reason}")]
    Override { assignment: String, reason: String },
    #[error("invalid config: {field}: {rule}")]
    Invalid { field: String, rule: String },
    #[error("cannot write resolved config to {path}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl ConfigError {
    /// The exit status a binary uses for this error: 2, like a bad command-line flag.
    pub const EXIT_CODE: i32 = 2;

    pub(crate) fn invalid(field: impl Into<String>, rule: impl Into<String>) -> Self {
        ConfigError::Invalid { field: field.into(), rule: rule.into() }
    }
}

impl Config {
    /// Parse a profile from TOML text, apply `section.key=value` overrides in order, validate.
    pub fn from_toml_str(text: &str, origin: &str, sets: &[String]) -> Result<Self, ConfigError> {
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| ConfigError::Parse { origin: origin.to_string(), message: e.to_string() })?;
        for assignment in sets {
            apply_override(&mut table, assignment)?;
        }
        let config: Config = Config::deserialize(toml::Value::Table(table)).map_err(|e| {
            let origin = if sets.is_empty() { origin.to_string() } else { format!("{origin} (after --set {})", sets.join(", --set ")) };
            ConfigError::Parse { origin, message: e.to_string().trim_end().to_string() }
        })?;
        validate(&config)?;
        Ok(config)
    }

    /// Load a profile file, apply overrides, validate.
    pub fn load(path: &Path, sets: &[String]) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.to_path_buf(), source })?;
        Self::from_toml_str(&text, &path.display().to_string(), sets)
    }

    /// The config as TOML, exactly as resolved (overrides applied, defaults filled in).
    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).expect("a validated Config always serialises")
    }

    /// Write the resolved config as [`crate::run_dir::CONFIG_TOML`] into a run directory (created if missing), through a
    /// temporary file and a rename so a crash never leaves half a file.
    pub fn write_resolved(&self, run_dir: &Path) -> Result<PathBuf, ConfigError> {
        let path = run_dir.join(crate::run_dir::CONFIG_TOML);
        let write = || -> std::io::Result<()> {
            std::fs::create_dir_all(run_dir)?;
            crate::atomic::write(&path, self.to_toml_string().as_bytes())
        };
        write().map_err(|source| ConfigError::Write { path: path.clone(), source })?;
        Ok(path)
    }

    /// The action vector of this playroom: one object slot per object.
    pub fn action_layout(&self) -> crate::wire::ActionLayout {
        crate::wire::ActionLayout::new(self.playroom.n_objects)
    }

    /// Number of action dimensions: ego-motion (2) plus force and torque (6) per object slot.
    pub fn action_dim(&self) -> usize {
        self.action_layout().dim()
    }

    /// Slices each actor contributes per batch (`batch_size / actors`: 32 / 16 = 2 in the paper).
    pub fn slices_per_actor(&self) -> usize {
        self.training.batch_size / self.training.actors
    }
}

/// The `--config FILE` and `--set section.key=value` options every binary takes.
#[derive(Debug, Clone, clap::Args)]
pub struct ConfigArgs {
    /// Profile to run (TOML). The default is the cpu profile.
    #[arg(long, value_name = "FILE", default_value = "configs/cpu.toml", env = "PLAYROOM_CONFIG")]
    pub config: PathBuf,
    /// Override one value of the profile, e.g. `--set policy.beta=2.0`; repeatable, applied in order.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub sets: Vec<String>,
}

impl ConfigArgs {
    pub fn load(&self) -> Result<Config, ConfigError> {
        Config::load(&self.config, &self.sets)
    }
}

#[cfg(test)]
mod tests;
