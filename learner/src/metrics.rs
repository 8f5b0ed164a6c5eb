//! Metrics per update: `metrics.csv` (one row per update, a header naming every column), the same
//! scalars as TensorBoard events under `tb/`, and `status.json`, a small file the launcher reads for
//! its live status line.
//!
//! Each update appears once in metrics.csv: a resumed learner first drops the rows past its
//! checkpoint (it trains those updates again), and the refusals counted after the last update of
//! a run replace its last row rather than adding a second row for that update.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;
use protocol::wire::SliceError;

use crate::tfevents::EventWriter;

pub const CSV: &str = "metrics.csv";
/// The newest row as JSON, for the launcher's status line and the live page.
pub const STATUS_JSON: &str = "status.json";

/// One row of metrics.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Row {
    pub update: u64,
    pub wall_s: f64,
    pub loss_id: f64,
    pub loss_lf: f64,
    pub loss_sm: f64,
    pub id_accuracy: f64,
    /// Share of env steps (over all actors, since the previous row) with ≥ 1 / 2 actionable objects.
    pub play_frequency: f64,
    pub play2_frequency: f64,
    pub mean_distance: f64,
    pub env_steps: u64,
    pub updates_per_s: f64,
    pub env_steps_per_s: f64,
    /// policy_version now minus the version each slice of the batch was acted with.
    pub policy_lag_mean: f64,
    pub policy_lag_max: u64,
    /// Slices refused since the run began, all reasons; `refused` splits it by reason.
    pub slices_refused: u64,
    pub actors_alive: u64,
    /// Share of wall time since the previous row the learner spent waiting for data.
    pub idle_share: f64,
    /// Slices refused by reason, indexed like `SliceError::REASONS` (columns `refused_<reason>`).
    pub refused: [u64; SliceError::REASONS.len()],
    /// Slices dropped from full per-actor queues, since the run began.
    pub slices_dropped: u64,
    /// Updates skipped (loss or gradients not finite), since the run began.
    pub updates_skipped: u64,
}

/// Columns before the refusal reasons, and after them.
const HEAD: &[&str] = &[
    "update", "wall_s", "loss_id", "loss_lf", "loss_sm", "id_accuracy", "play_frequency", "play2_frequency",
    "mean_distance", "env_steps", "updates_per_s", "env_steps_per_s", "policy_lag_mean", "policy_lag_max",
    "slices_refused", "actors_alive", "idle_share",
];
const TAIL: &[&str] = &["slices_dropped", "updates_skipped"];

/// The columns the live page draws against `update` (`learner watch`).
pub const PAGE_CURVES: &[&str] = &[
    "loss_id", "loss_lf", "loss_sm", "play_frequency", "play2_frequency", "updates_per_s", "env_steps_per_s", "policy_lag_mean",
];

/// Every column of metrics.csv, in order.
pub fn columns() -> Vec<String> {
    let reasons = SliceError::REASONS.iter().map(|r| format!("refused_{r}"));
    HEAD.iter().map(|c| c.to_string()).chain(reasons).chain(TAIL.iter().map(|c| c.to_string())).collect()
}

impl Row {
    fn line(&self) -> String {
        let f = |v: f64| if v.is_finite() { format!("{v:.6}") } else { String::new() };
        let mut fields = vec![
            self.update.to_string(),
            format!("{:.3}", self.wall_s),
            f(self.loss_id),
            f(self.loss_lf),
            f(self.loss_sm),
            f(self.id_accuracy),
            f(self.play_frequency),
            f(self.play2_frequency),
            f(self.mean_distance),
            self.env_steps.to_string(),
            f(self.updates_per_s),
            f(self.env_steps_per_s),
            f(self.policy_lag_mean),
            self.policy_lag_max.to_string(),
            self.slices_refused.to_string(),
            self.actors_alive.to_string(),
            f(self.idle_share),
        ];
        fields.extend(self.refused.iter().map(u64::to_string));
        fields.extend([self.slices_dropped.to_string(), self.updates_skipped.to_string()]);
        fields.join(",") + "\n"
    }
}

pub struct Metrics {
    csv: BufWriter<File>,
    /// Bytes in metrics.csv, and where its last row starts (for `supersede_last`).
    len: u64,
    last_row_at: Option<u64>,
    tb: EventWriter,
    status_path: PathBuf,
    rows_since_flush: u32,
}

impl Metrics {
    /// Open the run directory's metrics, keeping the rows of updates up to `keep_through` (the
    /// checkpoint a resumed learner starts from; 0 for a fresh start). Returns them with the
    /// `wall_s` of the last row kept, so a resumed run's clock continues.
    pub fn open(run_dir: &Path, keep_through: u64) -> std::io::Result<(Metrics, Option<f64>)> {
        std::fs::create_dir_all(run_dir)?;
        let path = run_dir.join(CSV);
        let last_wall_s = keep_rows_through(&path, keep_through, &columns())?;
        let len = std::fs::metadata(&path)?.len();
        let csv = BufWriter::new(std::fs::OpenOptions::new().append(true).open(&path)?);
        let metrics = Metrics {
            csv,
            len,
            last_row_at: None,
            tb: EventWriter::create(&run_dir.join("tb"))?,
            status_path: run_dir.join(STATUS_JSON),
            rows_since_flush: 0,
        };
        Ok((metrics, last_wall_s))
    }

    pub fn write(&mut self, r: &Row) -> std::io::Result<()> {
        let line = r.line();
        self.csv.write_all(line.as_bytes())?;
        self.last_row_at = Some(self.len);
        self.len += line.len() as u64;
        let mut scalars = vec![
            ("loss/id", r.loss_id),
            ("loss/lf", r.loss_lf),
            ("loss/sm", r.loss_sm),
            ("accuracy/id", r.id_accuracy),
            ("play/frequency", r.play_frequency),
            ("play/frequency_2", r.play2_frequency),
            ("play/mean_distance", r.mean_distance),
            ("speed/updates_per_s", r.updates_per_s),
            ("speed/env_steps_per_s", r.env_steps_per_s),
            ("system/policy_lag_mean", r.policy_lag_mean),
            ("system/slices_refused", r.slices_refused as f64),
            ("system/slices_dropped", r.slices_dropped as f64),
            ("system/updates_skipped", r.updates_skipped as f64),
            ("system/actors_alive", r.actors_alive as f64),
            ("system/idle_share", r.idle_share),
        ];
        let reasons: Vec<String> = SliceError::REASONS.iter().map(|r| format!("refused/{r}")).collect();
        scalars.extend(reasons.iter().map(String::as_str).zip(r.refused.iter().map(|&n| n as f64)));
        self.tb.scalars(r.update as i64, &scalars)?;
        self.rows_since_flush += 1;
        if self.rows_since_flush >= 20 {
            self.flush()?;
        }
        Ok(())
    }

    /// Replace the last row written by this process with `r` (the same update, with counts that
    /// moved after it: refusals while the learner stopped). Nothing to replace: nothing happens.
    pub fn supersede_last(&mut self, r: &Row) -> std::io::Result<()> {
        let Some(at) = self.last_row_at else { return Ok(()) };
        self.csv.flush()?;
        self.csv.get_ref().set_len(at)?;
        self.len = at;
        self.last_row_at = None;
        self.write(r)
    }

    /// Extra scalars (validation), to TensorBoard only.
    pub fn scalars(&mut self, update: u64, values: &[(&str, f64)]) -> std::io::Result<()> {
        self.tb.scalars(update as i64, values)
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.rows_since_flush = 0;
        self.csv.flush()?;
        self.tb.flush()
    }

    /// Replace status.json atomically with the given row (the launcher's live status).
    pub fn status(&self, r: &Row) -> std::io::Result<()> {
        protocol::atomic::replace(&self.status_path, &serde_json::to_vec(r).expect("row serialises"))
    }
}

/// Rewrite the CSV at `path` (first column `update`) with only the rows of updates up to
/// `through`, under `header` (columns the old file lacks are left empty, so a run directory of an
/// older version gains the new columns; columns it has that `header` lacks are dropped). The file
/// is replaced atomically. Returns the `wall_s` of the last row kept, if the file has that column.
/// A missing file is created with the header alone.
pub fn keep_rows_through(path: &Path, through: u64, header: &[String]) -> std::io::Result<Option<f64>> {
    let invalid = |e: csv::Error| std::io::Error::new(std::io::ErrorKind::InvalidData, format!("{}: {e}", path.display()));
    let mut kept: Vec<Vec<String>> = Vec::new();
    if path.exists() {
        let mut reader = csv::ReaderBuilder::new().flexible(true).from_path(path).map_err(invalid)?;
        let old: Vec<String> = reader.headers().map_err(invalid)?.iter().map(str::to_string).collect();
        let index: Vec<Option<usize>> = header.iter().map(|c| old.iter().position(|o| o == c)).collect();
        for record in reader.records() {
            // A row cut short by a crash mid-write has too few fields or an unparsable update.
            let Ok(record) = record else { continue };
            if record.len() != old.len() {
                continue;
            }
            let Some(update) = record.get(0).and_then(|u| u.parse::<u64>().ok()) else { continue };
            if update <= through {
                kept.push(index.iter().map(|i| i.and_then(|i| record.get(i)).unwrap_or("").to_string()).collect());
            }
        }
    }
    let wall = header.iter().position(|c| c == "wall_s");
    let last_wall_s = wall.and_then(|w| kept.last()?.get(w)?.parse().ok());
    let mut writer = csv::Writer::from_writer(Vec::new());
    writer.write_record(header).map_err(invalid)?;
    for row in &kept {
        writer.write_record(row).map_err(invalid)?;
    }
    let bytes = writer.into_inner().map_err(|e| std::io::Error::other(e.to_string()))?;
    protocol::atomic::write(path, &bytes)?;
    Ok(last_wall_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(path: &Path) -> Vec<Vec<String>> {
        let text = std::fs::read_to_string(path).unwrap();
        text.lines().map(|l| l.split(',').map(str::to_string).collect()).collect()
    }

    #[test]
    fn a_resume_keeps_the_rows_up_to_its_checkpoint_and_the_clock_continues() {
        let dir = tempfile::tempdir().unwrap();
        {
            let (mut m, _) = Metrics::open(dir.path(), 0).unwrap();
            for u in 1..=10 {
                m.write(&Row { update: u, wall_s: u as f64 * 2.0, ..Row::default() }).unwrap();
            }
            m.flush().unwrap();
        }
        // The learner crashed at update 10 and resumes from its checkpoint at 6.
        let (mut m, wall) = Metrics::open(dir.path(), 6).unwrap();
        assert_eq!(wall, Some(12.0));
        m.write(&Row { update: 7, wall_s: 14.5, ..Row::default() }).unwrap();
        m.flush().unwrap();
        let updates: Vec<String> = rows(&dir.path().join(CSV)).iter().skip(1).map(|r| r[0].clone()).collect();
        assert_eq!(updates, ["1", "2", "3", "4", "5", "6", "7"], "each update once");
    }

    #[test]
    fn an_older_file_gains_the_new_columns() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(CSV), "update,wall_s,loss_id,slices_refused\n1,0.5,1.1,0\n2,1.0,1.0,3\n3,1.5,0.9\n").unwrap();
        let (m, wall) = Metrics::open(dir.path(), 100).unwrap();
        drop(m);
        let rows = rows(&dir.path().join(CSV));
        assert_eq!(rows[0], columns());
        assert_eq!(rows.len(), 3, "the header and two whole rows (the third was cut short)");
        let col = |name: &str| columns().iter().position(|c| c == name).unwrap();
        assert_eq!((rows[2][col("loss_id")].as_str(), rows[2][col("slices_refused")].as_str()), ("1.0", "3"));
        assert_eq!(rows[2][col("refused_counters")], "");
        assert_eq!(wall, Some(1.0));
    }

    #[test]
    fn the_last_row_can_be_superseded() {
        let dir = tempfile::tempdir().unwrap();
        let (mut m, _) = Metrics::open(dir.path(), 0).unwrap();
        m.write(&Row { update: 1, ..Row::default() }).unwrap();
        m.write(&Row { update: 2, slices_refused: 1, ..Row::default() }).unwrap();
        let mut refused = [0; SliceError::REASONS.len()];
        refused[4] = 5;
        m.supersede_last(&Row { update: 2, slices_refused: 6, refused, ..Row::default() }).unwrap();
        m.flush().unwrap();
        let rows = rows(&dir.path().join(CSV));
        assert_eq!(rows.len(), 3);
        let col = |name: &str| columns().iter().position(|c| c == name).unwrap();
        assert_eq!((rows[2][0].as_str(), rows[2][col("slices_refused")].as_str()), ("2", "6"));
        assert_eq!(rows[2][col("refused_out_of_range")], "5");
    }
}
