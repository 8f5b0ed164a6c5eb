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

use protocol::wire::SliceError;

use crate::run_dir::{self, MetricsRow, table};
use crate::tfevents::EventWriter;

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
        let path = run_dir.join(run_dir::METRICS_CSV);
        let last_wall_s = table::keep_rows_through(&path, keep_through, &MetricsRow::columns())?;
        let len = std::fs::metadata(&path)?.len();
        let csv = BufWriter::new(std::fs::OpenOptions::new().append(true).open(&path)?);
        let metrics = Metrics {
            csv,
            len,
            last_row_at: None,
            tb: EventWriter::create(&run_dir.join(run_dir::TB_DIR))?,
            status_path: run_dir.join(run_dir::STATUS_JSON),
            rows_since_flush: 0,
        };
        Ok((metrics, last_wall_s))
    }

    pub fn write(&mut self, r: &MetricsRow) -> std::io::Result<()> {
        let line = table::line(r.cells());
        self.csv.write_all(&line)?;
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
    pub fn supersede_last(&mut self, r: &MetricsRow) -> std::io::Result<()> {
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
    pub fn status(&self, r: &MetricsRow) -> std::io::Result<()> {
        protocol::atomic::replace(&self.status_path, &serde_json::to_vec(r).expect("row serialises"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The header and the rows of a CSV, as text.
    fn rows(path: &Path) -> Vec<Vec<String>> {
        let (header, records) = table::records(path).unwrap();
        std::iter::once(&header).chain(&records).map(|r| r.iter().map(str::to_string).collect()).collect()
    }

    const CSV: &str = run_dir::METRICS_CSV;

    #[test]
    fn a_resume_keeps_the_rows_up_to_its_checkpoint_and_the_clock_continues() {
        let dir = tempfile::tempdir().unwrap();
        {
            let (mut m, _) = Metrics::open(dir.path(), 0).unwrap();
            for u in 1..=10 {
                m.write(&MetricsRow { update: u, wall_s: u as f64 * 2.0, ..MetricsRow::default() }).unwrap();
            }
            m.flush().unwrap();
        }
        // The learner crashed at update 10 and resumes from its checkpoint at 6.
        let (mut m, wall) = Metrics::open(dir.path(), 6).unwrap();
        assert_eq!(wall, Some(12.0));
        m.write(&MetricsRow { update: 7, wall_s: 14.5, ..MetricsRow::default() }).unwrap();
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
        assert_eq!(rows[0], MetricsRow::columns());
        assert_eq!(rows.len(), 3, "the header and two whole rows (the third was cut short)");
        let col = |name: &str| MetricsRow::columns().iter().position(|c| c == name).unwrap();
        assert_eq!((rows[2][col("loss_id")].as_str(), rows[2][col("slices_refused")].as_str()), ("1.0", "3"));
        assert_eq!(rows[2][col("refused_counters")], "");
        assert_eq!(wall, Some(1.0));
    }

    #[test]
    fn the_last_row_can_be_superseded() {
        let dir = tempfile::tempdir().unwrap();
        let (mut m, _) = Metrics::open(dir.path(), 0).unwrap();
        m.write(&MetricsRow { update: 1, ..MetricsRow::default() }).unwrap();
        m.write(&MetricsRow { update: 2, slices_refused: 1, ..MetricsRow::default() }).unwrap();
        let mut refused = [0; SliceError::REASONS.len()];
        refused[4] = 5;
        m.supersede_last(&MetricsRow { update: 2, slices_refused: 6, refused, ..MetricsRow::default() }).unwrap();
        m.flush().unwrap();
        let rows = rows(&dir.path().join(CSV));
        assert_eq!(rows.len(), 3);
        let col = |name: &str| MetricsRow::columns().iter().position(|c| c == name).unwrap();
        assert_eq!((rows[2][0].as_str(), rows[2][col("slices_refused")].as_str()), ("2", "6"));
        assert_eq!(rows[2][col("refused_out_of_range")], "5");
    }
}
