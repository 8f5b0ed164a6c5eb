//! The rows of a run's tables — metrics.csv, validation.csv, losses.csv — and their columns, each
//! spelled once here. Writers turn a row into its cells (`cells`), readers go through
//! [`super::Table`] (by column name) or, for losses.csv, serde.

use serde::{Deserialize, Serialize};

use protocol::wire::SliceError;

use super::table::cell;

/// The columns readers look up by name (figures, report, the campaign's rate), spelled once: the
/// column lists below are made of them.
pub mod col {
    pub const UPDATE: &str = "update";
    pub const WALL_S: &str = "wall_s";
    pub const LOSS_ID: &str = "loss_id";
    pub const LOSS_LF: &str = "loss_lf";
    pub const PLAY_FREQUENCY: &str = "play_frequency";
    pub const PLAY2_FREQUENCY: &str = "play2_frequency";
    pub const MEAN_DISTANCE: &str = "mean_distance";
    pub const UPDATES_PER_S: &str = "updates_per_s";
    pub const ENV_STEPS_PER_S: &str = "env_steps_per_s";
    pub const EASY_LOSS: &str = "easy_loss";
    pub const HARD_LOSS: &str = "hard_loss";
    pub const V_FWD_ACC_EASY: &str = "v_fwd_acc_easy";
    pub const V_THETA_ACC_EASY: &str = "v_theta_acc_easy";
    pub const V_FWD_ACC_HARD: &str = "v_fwd_acc_hard";
    pub const V_THETA_ACC_HARD: &str = "v_theta_acc_hard";
    pub const F_ACC_HARD: &str = "f_acc_hard";
    pub const TAU_ACC_HARD: &str = "tau_acc_hard";
}

/// One row of metrics.csv: one learner update. Also the content of status.json (serde).
#[derive(Debug, Clone, Default, Serialize)]
pub struct MetricsRow {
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

/// Columns of metrics.csv before the refusal reasons, and after them.
const METRICS_HEAD: &[&str] = &[
    col::UPDATE,
    col::WALL_S,
    col::LOSS_ID,
    col::LOSS_LF,
    "loss_sm",
    "id_accuracy",
    col::PLAY_FREQUENCY,
    col::PLAY2_FREQUENCY,
    col::MEAN_DISTANCE,
    "env_steps",
    col::UPDATES_PER_S,
    col::ENV_STEPS_PER_S,
    "policy_lag_mean",
    "policy_lag_max",
    "slices_refused",
    "actors_alive",
    "idle_share",
];
const METRICS_TAIL: &[&str] = &["slices_dropped", "updates_skipped"];

/// The columns of metrics.csv the live page draws against `update` (`learner watch`).
pub const PAGE_CURVES: &[&str] = &[
    col::LOSS_ID,
    col::LOSS_LF,
    "loss_sm",
    col::PLAY_FREQUENCY,
    col::PLAY2_FREQUENCY,
    col::UPDATES_PER_S,
    col::ENV_STEPS_PER_S,
    "policy_lag_mean",
];

impl MetricsRow {
    /// Every column of metrics.csv, in order.
    pub fn columns() -> Vec<String> {
        let reasons = SliceError::REASONS.iter().map(|r| format!("refused_{r}"));
        METRICS_HEAD.iter().map(|c| c.to_string()).chain(reasons).chain(METRICS_TAIL.iter().map(|c| c.to_string())).collect()
    }

    /// The row's cells, in the order of [`MetricsRow::columns`].
    pub fn cells(&self) -> Vec<String> {
        let mut cells = vec![
            self.update.to_string(),
            format!("{:.3}", self.wall_s),
            cell(self.loss_id),
            cell(self.loss_lf),
            cell(self.loss_sm),
            cell(self.id_accuracy),
            cell(self.play_frequency),
            cell(self.play2_frequency),
            cell(self.mean_distance),
            self.env_steps.to_string(),
            cell(self.updates_per_s),
            cell(self.env_steps_per_s),
            cell(self.policy_lag_mean),
            self.policy_lag_max.to_string(),
            self.slices_refused.to_string(),
            self.actors_alive.to_string(),
            cell(self.idle_share),
        ];
        cells.extend(self.refused.iter().map(u64::to_string));
        cells.extend([self.slices_dropped.to_string(), self.updates_skipped.to_string()]);
        cells
    }
}

/// One row of validation.csv: the world model's ID loss and 3-class accuracy per action group on
/// the easy and hard validation sets, at one policy_version.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ValidationRow {
    pub update: u64,
    pub easy_loss: f64,
    pub hard_loss: f64,
    pub v_fwd_acc_easy: f64,
    pub v_theta_acc_easy: f64,
    pub v_fwd_acc_hard: f64,
    pub v_theta_acc_hard: f64,
    pub f_acc_hard: f64,
    pub tau_acc_hard: f64,
}

impl ValidationRow {
    pub const COLUMNS: &[&str] = &[
        col::UPDATE,
        col::EASY_LOSS,
        col::HARD_LOSS,
        col::V_FWD_ACC_EASY,
        col::V_THETA_ACC_EASY,
        col::V_FWD_ACC_HARD,
        col::V_THETA_ACC_HARD,
        col::F_ACC_HARD,
        col::TAU_ACC_HARD,
    ];

    /// The figures after `update`, in the order of [`ValidationRow::COLUMNS`].
    fn figures(&self) -> [f64; 8] {
        [
            self.easy_loss,
            self.hard_loss,
            self.v_fwd_acc_easy,
            self.v_theta_acc_easy,
            self.v_fwd_acc_hard,
            self.v_theta_acc_hard,
            self.f_acc_hard,
            self.tau_acc_hard,
        ]
    }

    /// The row's cells, in the order of [`ValidationRow::COLUMNS`].
    pub fn cells(&self) -> Vec<String> {
        std::iter::once(self.update.to_string()).chain(self.figures().into_iter().map(cell)).collect()
    }

    /// The figures as TensorBoard scalars, `validation/<column>`.
    pub fn scalars(&self) -> Vec<(String, f64)> {
        Self::COLUMNS[1..].iter().map(|c| format!("validation/{c}")).zip(self.figures()).collect()
    }
}

/// One row of losses.csv: one accepted slice's l_{t+1}, whether o_t is a play state, and the
/// weights it was acted with (`evaluation.record_losses`, read by `learner calibrate`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LossRow {
    pub actor: u32,
    pub incarnation: u64,
    pub step: u64,
    pub policy_version: u64,
    pub loss: f64,
    /// 1 if o_t is a play state, else 0.
    pub play: u8,
}

impl LossRow {
    pub const COLUMNS: &[&str] = &["actor", "incarnation", "step", "policy_version", "loss", "play"];

    /// The row's cells, in the order of [`LossRow::COLUMNS`]. The loss travels as f32 on the wire,
    /// so it is written as the shortest f32 that reads back exactly (an f64 of it would add digits
    /// that were never measured).
    pub fn cells(&self) -> [String; 6] {
        [
            self.actor.to_string(),
            self.incarnation.to_string(),
            self.step.to_string(),
            self.policy_version.to_string(),
            (self.loss as f32).to_string(),
            self.play.to_string(),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_row_has_a_cell_per_column() {
        assert_eq!(MetricsRow::default().cells().len(), MetricsRow::columns().len());
        assert_eq!(ValidationRow::default().cells().len(), ValidationRow::COLUMNS.len());
        assert_eq!(ValidationRow::default().scalars().len(), ValidationRow::COLUMNS.len() - 1);
        let loss = LossRow { actor: 3, incarnation: 9, step: 40, policy_version: 7, loss: 0.125, play: 1 };
        assert_eq!(loss.cells().join(","), "3,9,40,7,0.125,1");
        assert_eq!(LossRow { loss: f64::from(0.1f32), ..loss }.cells()[4], "0.1", "an f32 loss keeps its digits");
    }

    #[test]
    fn the_columns_users_read_keep_their_names() {
        // The names in committed run directories and in the README's description of them.
        assert_eq!(&MetricsRow::columns()[..3], ["update", "wall_s", "loss_id"]);
        assert!(MetricsRow::columns().contains(&"refused_out_of_range".to_string()));
        assert_eq!(
            ValidationRow::COLUMNS.join(","),
            "update,easy_loss,hard_loss,v_fwd_acc_easy,v_theta_acc_easy,v_fwd_acc_hard,v_theta_acc_hard,f_acc_hard,tau_acc_hard"
        );
        assert_eq!(LossRow::COLUMNS.join(","), "actor,incarnation,step,policy_version,loss,play");
        assert!(PAGE_CURVES.iter().all(|c| MetricsRow::columns().iter().any(|m| m == c)));
    }
}
