//! For the workspace's unit tests: the profiles of this source tree, loaded the one way every test
//! loads them. (A binary has no use for it: it reads the profile its user names.)

use std::path::PathBuf;

use crate::Config;

/// `configs/<name>.toml` of the source tree this crate was built from.
pub fn profile_path(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs")).join(format!("{name}.toml"))
}

/// The profile `name` (`smoke`, `cpu`, `paper`) with `sets` applied like `--set` flags; panics
/// with the reason if it does not load.
pub fn profile(name: &str, sets: &[&str]) -> Config {
    let path = profile_path(name);
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Config::load(&path, &sets).unwrap_or_else(|e| panic!("the {name} profile with {sets:?} does not load: {e}"))
}

/// The smoke profile (tiny frames, 4 actors, batch 8): what unit tests train and act with.
pub fn smoke(sets: &[&str]) -> Config {
    profile("smoke", sets)
}
