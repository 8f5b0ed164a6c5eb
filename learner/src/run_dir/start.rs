//! When a command may start training in a run directory.
//!
//! A directory that already holds a run — rows in `metrics.csv` or a checkpoint — is only continued
//! (`--resume`, with the run's config up to [`MAY_CHANGE_ON_RESUME`]) or replaced (`--fresh`, which
//! moves it aside and never deletes it). Starting a new run in it by accident would overwrite its
//! config.toml, append to its metrics.csv and prune its checkpoints. `learner run` and
//! `learner launch` both call [`prepare`] before they write the resolved config, so a refused
//! command changes nothing.

use std::collections::BTreeMap;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use protocol::Config;

use crate::checkpoint;

/// How a command starts in its run directory (`--resume`, `--fresh`, or neither).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// A new run: refused if the directory already holds one.
    New,
    /// Continue the run in the directory, with the same config (if it holds none, start it).
    Resume,
    /// Move whatever the directory holds aside, then start a new run.
    Fresh,
}

impl Start {
    /// From the two flags, which clap keeps from being given together.
    pub fn from_flags(resume: bool, fresh: bool) -> Start {
        match (resume, fresh) {
            (true, _) => Start::Resume,
            (false, true) => Start::Fresh,
            (false, false) => Start::New,
        }
    }
}

/// Config keys that may differ on `--resume`, because they change how long, where or with what
/// bookkeeping training runs, not what is trained — a resumed run stays the same experiment:
/// `training.max_updates` (a campaign resumes its runs with a later target), the thread counts and
/// devices (the machine, not the model), `evaluation.dataset_dir` (where this machine keeps the
/// validation sets) and `evaluation.record_losses` (whether per-slice losses are logged for
/// `learner calibrate`), and `transport.service_prefix` (the names of this machine's iceoryx2
/// services, e.g. two runs side by side), and the `[watch]` section (the live page). Every other
/// difference is refused with the list of keys.
pub const MAY_CHANGE_ON_RESUME: &[&str] = &[
    "training.max_updates",
    "training.threads",
    "policy.threads",
    "training.device",
    "policy.device",
    "evaluation.dataset_dir",
    "evaluation.record_losses",
    "transport.service_prefix",
    // How the processes ask the scheduler for the cores: speed only, nothing computed changes.
    "policy.nice",
    "policy.slice_ms",
    "training.slice_ms",
    // Which wgpu backend draws the frames: the same bytes either way (a test compares them).
    "playroom.render_backend",
    // The live page: what a run shows, not what it trains.
    "watch.enabled",
    "watch.address",
    "watch.port",
    "watch.preview_every",
    "watch.map_grid",
    "watch.trail",
];

/// One config value that differs between a run's config.toml and the config given now.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Difference {
    /// `section.key`.
    pub key: String,
    pub old: String,
    pub new: String,
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {} -> {}", self.key, self.old, self.new)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error(
        "run directory {} already holds a run ({what}); pass --resume to continue it, or --fresh to \
         start over (the old run is moved aside to {}.replaced-<UTC time>, not deleted)",
        dir.display(), dir.display()
    )]
    HoldsRun { dir: PathBuf, what: String },
    #[error(
        "--resume: the config differs from the one {} was trained with ({}), in:\n  {}\n\
         resume with the run's own config (--config {}), or start over with --fresh; only {} may \
         change on resume",
        dir.display(), path.display(), lines(differences), path.display(), MAY_CHANGE_ON_RESUME.join(", ")
    )]
    ConfigDiffers { dir: PathBuf, path: PathBuf, differences: Vec<Difference> },
    #[error("reading {}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{} is not a config this version can compare: {message}", path.display())]
    BadConfig { path: PathBuf, message: String },
    #[error("cannot move the run directory {} aside to {}", from.display(), to.display())]
    MoveAside { from: PathBuf, to: PathBuf, source: std::io::Error },
}

fn lines(differences: &[Difference]) -> String {
    differences.iter().map(Difference::to_string).collect::<Vec<_>>().join("\n  ")
}

impl RunDirError {
    /// For a binary: refusals exit with 2 like a bad flag (see `protocol::exit_code`); failures to
    /// read or move a directory with 1.
    pub fn into_anyhow(self) -> anyhow::Error {
        match self {
            RunDirError::HoldsRun { .. } | RunDirError::ConfigDiffers { .. } => protocol::UsageError(self.to_string()).into(),
            other => other.into(),
        }
    }
}

/// Make `dir` ready for a command that trains in it; returns where an old run was moved (`Fresh`).
pub fn prepare(dir: &Path, config: &Config, mode: Start) -> Result<Option<PathBuf>, RunDirError> {
    match mode {
        Start::New => match holds_run(dir)? {
            Some(what) => Err(RunDirError::HoldsRun { dir: dir.to_path_buf(), what }),
            None => Ok(None),
        },
        Start::Resume => {
            let path = super::config_toml(dir);
            let old = match std::fs::read_to_string(&path) {
                Ok(text) => text,
                // Nothing to compare with: the learner starts the run (and says so).
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
                Err(source) => return Err(RunDirError::Read { path, source }),
            };
            let differences = config_differences(&old, config).map_err(|message| RunDirError::BadConfig { path: path.clone(), message })?;
            if differences.is_empty() { Ok(None) } else { Err(RunDirError::ConfigDiffers { dir: dir.to_path_buf(), path, differences }) }
        }
        Start::Fresh => move_aside(dir, SystemTime::now()),
    }
}

/// What makes `dir` hold a run, if it does: data rows in metrics.csv or checkpoint files. A
/// config.toml or logs/ alone is not a run: the launcher writes those before its learner starts.
pub fn holds_run(dir: &Path) -> Result<Option<String>, RunDirError> {
    let mut what = Vec::new();
    let metrics = dir.join(super::METRICS_CSV);
    match std::fs::File::open(&metrics) {
        Ok(f) => {
            let mut rows = 0usize;
            // Bytes, not lines: a torn last row must not make the directory unreadable.
            for line in std::io::BufReader::new(f).split(b'\n').skip(1) {
                let line = line.map_err(|source| RunDirError::Read { path: metrics.clone(), source })?;
                rows += usize::from(!line.iter().all(u8::is_ascii_whitespace));
            }
            if rows > 0 {
                what.push(format!("{} in metrics.csv", count(rows, "row")));
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(source) => return Err(RunDirError::Read { path: metrics, source }),
    }
    let checkpoints = checkpoint::list(&super::checkpoints(dir));
    if let Some(newest) = checkpoints.first() {
        let name = newest.file_name().unwrap_or_default().to_string_lossy();
        what.push(format!("{}, the newest {name}", count(checkpoints.len(), "checkpoint")));
    }
    Ok((!what.is_empty()).then(|| what.join(", ")))
}

fn count(n: usize, thing: &str) -> String {
    format!("{n} {thing}{}", if n == 1 { "" } else { "s" })
}

/// The keys whose values differ between a run's resolved config (TOML text) and `new`, leaving out
/// [`MAY_CHANGE_ON_RESUME`]. A key the old file lacks (a field added since) counts as its default,
/// which is what that run trained with.
pub fn config_differences(old_toml: &str, new: &Config) -> Result<Vec<Difference>, String> {
    let parse = |text: &str| toml::from_str::<toml::Table>(text).map_err(|e| e.to_string().trim_end().to_string());
    let old = flatten(&parse(old_toml)?);
    let new = flatten(&parse(&new.to_toml_string())?);
    let default = flatten(&parse(&Config::default().to_toml_string())?);
    let keys: std::collections::BTreeSet<&String> = old.keys().chain(new.keys()).collect();
    let show = |v: Option<&toml::Value>| v.map_or_else(|| "(unset)".to_string(), toml::Value::to_string);
    Ok(keys
        .into_iter()
        .filter(|k| !MAY_CHANGE_ON_RESUME.contains(&k.as_str()))
        .filter_map(|k| {
            let was = old.get(k).or_else(|| default.get(k));
            let is = new.get(k);
            (was != is).then(|| Difference { key: k.clone(), old: show(was), new: show(is) })
        })
        .collect())
}

/// `section.key` → value, for every non-table value (arrays compare whole).
fn flatten(table: &toml::Table) -> BTreeMap<String, toml::Value> {
    fn walk(prefix: &str, table: &toml::Table, out: &mut BTreeMap<String, toml::Value>) {
        for (k, v) in table {
            let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            match v {
                toml::Value::Table(t) => walk(&key, t, out),
                other => {
                    out.insert(key, other.clone());
                }
            }
        }
    }
    let mut out = BTreeMap::new();
    walk("", table, &mut out);
    out
}

/// Move a non-empty `dir` to the sibling `<dir>.replaced-<UTC time>` (never delete it).
fn move_aside(dir: &Path, now: SystemTime) -> Result<Option<PathBuf>, RunDirError> {
    let empty = match std::fs::read_dir(dir) {
        Ok(mut entries) => entries.next().is_none(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => return Err(RunDirError::Read { path: dir.to_path_buf(), source }),
    };
    if empty {
        return Ok(None);
    }
    let name = dir.file_name().ok_or_else(|| RunDirError::MoveAside {
        from: dir.to_path_buf(),
        to: PathBuf::new(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "name the run directory by a path that ends in its name"),
    })?;
    let base = format!("{}.replaced-{}", name.to_string_lossy(), utc_stamp(now));
    // Two replacements within a second get their own names.
    let to = (1..)
        .map(|n| dir.with_file_name(if n == 1 { base.clone() } else { format!("{base}-{n}") }))
        .find(|p| !p.exists())
        .expect("an unused name");
    std::fs::rename(dir, &to).map_err(|source| RunDirError::MoveAside { from: dir.to_path_buf(), to: to.clone(), source })?;
    Ok(Some(to))
}

/// `YYYYMMDDTHHMMSSZ` (UTC), sortable and free of characters a shell or file system minds.
fn utc_stamp(t: SystemTime) -> String {
    let secs = t.duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}{month:02}{day:02}T{:02}{:02}{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn smoke(sets: &[&str]) -> Config {
        protocol::testing::smoke(sets)
    }

    #[test]
    fn the_same_config_has_no_differences() {
        let c = smoke(&[]);
        assert_eq!(config_differences(&c.to_toml_string(), &c).unwrap(), vec![]);
    }

    #[test]
    fn differences_name_the_key_and_both_values() {
        let old = smoke(&[]).to_toml_string();
        let d = config_differences(&old, &smoke(&["model.variant=ID-RP", "policy.beta=2.5"])).unwrap();
        let keys: Vec<&str> = d.iter().map(|d| d.key.as_str()).collect();
        assert_eq!(keys, ["model.variant", "policy.beta"], "{d:?}");
        assert!(d[0].to_string().starts_with("model.variant: ") && d[0].to_string().ends_with("-> \"ID-RP\""), "{}", d[0]);
        assert_eq!(d[1].new, "2.5");
    }

    #[test]
    fn keys_that_do_not_change_what_is_trained_may_differ() {
        let old = smoke(&[]).to_toml_string();
        let new = smoke(&[
            "training.max_updates=12345",
            "training.threads=2",
            "policy.threads=2",
            "evaluation.dataset_dir=\"elsewhere\"",
            "evaluation.record_losses=true",
        ]);
        assert_eq!(config_differences(&old, &new).unwrap(), vec![]);
    }

    #[test]
    fn a_key_the_old_file_lacks_counts_as_its_default() {
        // The smoke profile's 32-pixel frames differ from the default (the paper's 128).
        let c = smoke(&[]);
        let mut table: toml::Table = toml::from_str(&c.to_toml_string()).unwrap();
        table["playroom"].as_table_mut().unwrap().remove("image_height");
        let d = config_differences(&toml::to_string(&table).unwrap(), &c).unwrap();
        let default = Config::default().playroom.image_height.to_string();
        assert_eq!(d, vec![Difference { key: "playroom.image_height".into(), old: default, new: "32".into() }]);
        // Lacking a key whose value is the default is no difference.
        let mut table: toml::Table = toml::from_str(&c.to_toml_string()).unwrap();
        let c = smoke(&[&format!("playroom.image_height={}", Config::default().playroom.image_height)]);
        table["playroom"].as_table_mut().unwrap().remove("image_height");
        assert_eq!(config_differences(&toml::to_string(&table).unwrap(), &c).unwrap(), vec![]);
        // A key the new config no longer has is a difference too.
        table.insert("extra".into(), toml::Value::Integer(1));
        let d = config_differences(&toml::to_string(&table).unwrap(), &c).unwrap();
        assert_eq!(d, vec![Difference { key: "extra".into(), old: "1".into(), new: "(unset)".into() }]);
    }

    #[test]
    fn config_and_logs_alone_are_not_a_run_but_rows_or_checkpoints_are() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        let c = smoke(&[]);
        c.write_resolved(run).unwrap();
        std::fs::create_dir_all(run.join("logs")).unwrap();
        std::fs::write(run.join("logs/learner.log"), "starting\n").unwrap();
        std::fs::write(run.join("metrics.csv"), "update,wall_s\n").unwrap();
        assert_eq!(holds_run(run).unwrap(), None);
        assert!(prepare(run, &c, Start::New).is_ok());

        std::fs::write(run.join("metrics.csv"), "update,wall_s\n1,0.5\n2,1.0\n").unwrap();
        assert_eq!(holds_run(run).unwrap().as_deref(), Some("2 rows in metrics.csv"));
        let err = prepare(run, &c, Start::New).unwrap_err();
        assert!(matches!(err, RunDirError::HoldsRun { .. }), "{err}");
        let text = err.to_string();
        assert!(text.contains(&run.display().to_string()) && text.contains("--resume") && text.contains("--fresh"), "{text}");

        std::fs::write(run.join("metrics.csv"), "update,wall_s\n").unwrap();
        checkpoint::save(&run.join("checkpoints"), &checkpoint::Counters::default(), b"state", 3).unwrap();
        assert!(holds_run(run).unwrap().unwrap().contains("1 checkpoint, the newest ckpt-0000000000.bin"));
    }

    #[test]
    fn resume_refuses_a_different_config_and_accepts_the_same() {
        let dir = tempfile::tempdir().unwrap();
        let c = smoke(&[]);
        assert_eq!(prepare(dir.path(), &c, Start::Resume).unwrap(), None, "nothing to compare with");
        c.write_resolved(dir.path()).unwrap();
        assert_eq!(prepare(dir.path(), &c, Start::Resume).unwrap(), None);
        let err = prepare(dir.path(), &smoke(&["model.variant=ID-RP"]), Start::Resume).unwrap_err();
        assert!(matches!(&err, RunDirError::ConfigDiffers { differences, .. } if differences.len() == 1), "{err}");
        assert!(err.to_string().contains("\n  model.variant: \"ID-SP\" -> \"ID-RP\"\n"), "{err}");
        assert!(err.into_anyhow().chain().any(|e| e.is::<protocol::UsageError>()), "a refusal exits with 2");
    }

    #[test]
    fn fresh_moves_the_directory_aside_intact() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        assert_eq!(move_aside(&run, SystemTime::now()).unwrap(), None, "no directory, nothing to move");
        std::fs::create_dir_all(run.join("checkpoints")).unwrap();
        std::fs::write(run.join("metrics.csv"), "update\n1\n").unwrap();
        let t = SystemTime::UNIX_EPOCH + Duration::from_secs(1_765_790_130);
        let aside = move_aside(&run, t).unwrap().unwrap();
        assert_eq!(aside, dir.path().join("run.replaced-20251215T091530Z"));
        assert!(!run.exists());
        assert_eq!(std::fs::read_to_string(aside.join("metrics.csv")).unwrap(), "update\n1\n");
        std::fs::create_dir_all(&run).unwrap();
        std::fs::write(run.join("metrics.csv"), "update\n1\n").unwrap();
        assert_eq!(move_aside(&run, t).unwrap().unwrap(), dir.path().join("run.replaced-20251215T091530Z-2"));
    }

    #[test]
    fn utc_stamps_are_calendar_dates() {
        assert_eq!(utc_stamp(SystemTime::UNIX_EPOCH), "19700101T000000Z");
        assert_eq!(utc_stamp(SystemTime::UNIX_EPOCH + Duration::from_secs(951_782_400)), "20000229T000000Z");
    }
}
