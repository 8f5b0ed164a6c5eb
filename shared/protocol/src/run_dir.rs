//! The names of everything a run directory holds, spelled here and nowhere else. The learner's
//! `run_dir` module owns the rows of its tables and the rules for starting in one; the actor's
//! tools (`actor selfpred`) write some of these files too, so the names live in this torch-free
//! crate that both link.
//!
//! ```text
//! <run dir>/
//!   config.toml           the resolved profile the run trains with (`Config::write_resolved`)
//!   metrics.csv           one row per learner update
//!   status.json           the newest metrics row, for the launcher's status line and the live page
//!   validation.csv        ID validation on the easy and hard sets, one row per evaluated checkpoint
//!   losses.csv            per-slice world-model losses (`evaluation.record_losses`), for calibration
//!   calibration.json      the C that `learner calibrate` proposes
//!   probe.json            object presence / position / category probes (`learner probe`)
//!   weights.safetensors   the newest weights, exported for the PyTorch scripts
//!   processes.json        the launcher's view of its processes
//!   watch.url             where the live page of the run listens
//!   evaluated.json        the policy_version a campaign's evaluation finished at
//!   replay.gif            a trained agent's video (`actor replay`)
//!   checkpoints/          ckpt-<policy_version>.bin (named by the learner's checkpoint module,
//!                         which owns their format)
//!   logs/                 learner.log, actor-<id>.log, watch.log, bridge.log
//!   tb/                   TensorBoard events
//!   selfpred/             figure5.png, maps.json, example.png, step_NNNN.png (`actor selfpred`)
//! ```

/// The resolved config: what the run trains with, every default filled in.
pub const CONFIG_TOML: &str = "config.toml";
pub const METRICS_CSV: &str = "metrics.csv";
pub const STATUS_JSON: &str = "status.json";
pub const VALIDATION_CSV: &str = "validation.csv";
pub const LOSSES_CSV: &str = "losses.csv";
pub const CALIBRATION_JSON: &str = "calibration.json";
/// `learner calibrate --relative`: the same, on losses over their window's median (C for
/// `policy.loss_scale = "batch_median"`), kept apart so the campaign's `c_from` never reads it.
pub const CALIBRATION_RELATIVE_JSON: &str = "calibration-batch-median.json";
pub const PROBE_JSON: &str = "probe.json";
pub const WEIGHTS_SAFETENSORS: &str = "weights.safetensors";
pub const PROCESSES_JSON: &str = "processes.json";
/// The URL the live page got (one line), written once it listens: with `watch.port = 0` the only
/// way to learn the port. The launcher prints it.
pub const WATCH_URL: &str = "watch.url";
/// What a campaign's evaluation writes last, naming the checkpoint it evaluated: a step that failed
/// or was interrupted before it leaves the run to evaluate again. Committed with the run.
pub const EVALUATED_JSON: &str = "evaluated.json";
pub const REPLAY_GIF: &str = "replay.gif";
pub const CHECKPOINTS_DIR: &str = "checkpoints";
pub const LOGS_DIR: &str = "logs";
pub const TB_DIR: &str = "tb";

/// A trained agent's self-prediction maps (`actor selfpred --out <run dir>/selfpred`).
pub const SELFPRED_DIR: &str = "selfpred";
/// The paper's Figure 5: the rollout's last frame beside its two maps.
pub const SELFPRED_FIGURE5_PNG: &str = "figure5.png";
pub const SELFPRED_MAPS_JSON: &str = "maps.json";
/// One step's maps, the first play state (else the last step).
pub const SELFPRED_EXAMPLE_PNG: &str = "example.png";

/// One step's maps in `selfpred/`: `step_0016.png`.
pub fn selfpred_step_png(step: usize) -> String {
    format!("step_{step:04}.png")
}

/// A process's log in `logs/`: `learner.log`, `actor-3.log`.
pub fn log_file(process: &str) -> String {
    format!("{process}.log")
}
