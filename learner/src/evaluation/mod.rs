//! Evaluation, apart from training: what is measured on a run's checkpoints and files after (or
//! beside) training — ID validation, the calibration of C, the transfer probes, weight export for
//! PyTorch and `actor selfpred`, training curves and Table 1. Nothing here is on the update path
//! except the live validation the learner runs every `evaluation.validate_every` updates.

pub mod calibrate;
pub mod export;
pub mod plot;
pub mod probe;
pub mod report;
pub mod validation;
