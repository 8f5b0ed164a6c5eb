//! Metrics per update: `metrics.csv` (one row per update, a header naming every column), the same
//! scalars as TensorBoard events under `tb/`, and `status.json`, a small file the launcher reads for
//! its live status line.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::tfevents::EventWriter;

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
    pub slices_refused: u64,
    pub actors_alive: u64,
    /// Share of wall time since the previous row the learner spent waiting for data.
    pub idle_share: f64,
}

const COLUMNS: &[&str] = &[
    "update", "wall_s", "loss_id", "loss_lf", "loss_sm", "id_accuracy", "play_frequency", "play2_frequency",
    "mean_distance", "env_steps", "updates_per_s", "env_steps_per_s", "policy_lag_mean", "policy_lag_max",
    "slices_refused", "actors_alive", "idle_share",
];

pub struct Metrics {
    csv: BufWriter<File>,
    tb: EventWriter,
    status_path: PathBuf,
    rows_since_flush: u32,
}

impl Metrics {
    /// Open (append to) the run directory's metrics; a resumed run continues the same CSV.
    pub fn open(run_dir: &Path) -> std::io::Result<Metrics> {
        std::fs::create_dir_all(run_dir)?;
        let path = run_dir.join("metrics.csv");
        let fresh = !path.exists() || std::fs::metadata(&path)?.len() == 0;
        let mut csv = BufWriter::new(std::fs::OpenOptions::new().create(true).append(true).open(&path)?);
        if fresh {
            writeln!(csv, "{}", COLUMNS.join(","))?;
        }
        Ok(Metrics { csv, tb: EventWriter::create(&run_dir.join("tb"))?, status_path: run_dir.join("status.json"), rows_since_flush: 0 })
    }

    pub fn write(&mut self, r: &Row) -> std::io::Result<()> {
        let f = |v: f64| if v.is_finite() { format!("{v:.6}") } else { String::new() };
        writeln!(
            self.csv,
            "{},{:.3},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.update, r.wall_s, f(r.loss_id), f(r.loss_lf), f(r.loss_sm), f(r.id_accuracy), f(r.play_frequency),
            f(r.play2_frequency), f(r.mean_distance), r.env_steps, f(r.updates_per_s), f(r.env_steps_per_s),
            f(r.policy_lag_mean), r.policy_lag_max, r.slices_refused, r.actors_alive, f(r.idle_share)
        )?;
        self.tb.scalars(
            r.update as i64,
            &[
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
                ("system/actors_alive", r.actors_alive as f64),
                ("system/idle_share", r.idle_share),
            ],
        )?;
        self.rows_since_flush += 1;
        if self.rows_since_flush >= 20 {
            self.flush()?;
        }
        Ok(())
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
        let tmp = self.status_path.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_vec(r).expect("row serialises"))?;
        std::fs::rename(&tmp, &self.status_path)
    }
}
