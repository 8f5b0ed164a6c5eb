//! ID validation: the world model's loss and 3-class accuracy on the easy and hard ID
//! validation sets, every `evaluation.validate_every` updates and post hoc on checkpoints
//! (`learner validate`). Figures go to `validation.csv` in the run directory and to TensorBoard.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use model::{InverseDynamics, Models, thresh_action};
use protocol::dataset::{IdSet, SetKind};
use protocol::wire::ActionLayout;
use tch::{Kind, Tensor};

use crate::checkpoint;
use crate::metrics::Metrics;
use crate::run_dir::{self, Table, ValidationRow, col};

/// Examples per forward pass.
const BATCH: usize = 64;

/// Accuracy per action-dimension group: v_fwd (dim 0), v_θ (dim 1), force and torque (the mean
/// over their dimensions in every slot).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroupAccuracy {
    pub v_fwd: f64,
    pub v_theta: f64,
    pub force: f64,
    pub torque: f64,
}

/// Right predictions per action dimension, summed over batches.
#[derive(Debug, Clone, PartialEq)]
pub struct DimCounts {
    pub correct: Vec<u64>,
    pub examples: u64,
}

impl DimCounts {
    pub fn new(action_dim: usize) -> DimCounts {
        DimCounts { correct: vec![0; action_dim], examples: 0 }
    }

    /// Count, per dimension, where the argmax of `logits` [B,A,3] equals `classes` [B,A].
    pub fn add(&mut self, logits: &Tensor, classes: &Tensor) {
        let right = logits.argmax(-1, false).eq_tensor(classes).to_kind(Kind::Int64).sum_dim_intlist(0, false, Kind::Int64); // [A]
        let right: Vec<i64> = Vec::try_from(right.to_device(tch::Device::Cpu)).expect("an int64 vector");
        assert_eq!(right.len(), self.correct.len(), "logits of another action dimension");
        for (c, r) in self.correct.iter_mut().zip(right) {
            *c += r as u64;
        }
        self.examples += logits.size()[0] as u64;
    }

    /// Share right in dimension `i`.
    pub fn dim(&self, i: usize) -> f64 {
        self.correct[i] as f64 / self.examples.max(1) as f64
    }

    fn mean_over(&self, dims: impl Iterator<Item = usize>) -> f64 {
        let shares: Vec<f64> = dims.map(|i| self.dim(i)).collect();
        if shares.is_empty() { f64::NAN } else { shares.iter().sum::<f64>() / shares.len() as f64 }
    }

    /// The groups of the paper's Table 1: forward speed, yaw rate, and force and torque over every slot.
    pub fn groups(&self) -> GroupAccuracy {
        let layout = ActionLayout::of_dim(self.correct.len());
        GroupAccuracy {
            v_fwd: self.dim(ActionLayout::FORWARD),
            v_theta: self.dim(ActionLayout::YAW),
            force: self.mean_over(layout.force_entries()),
            torque: self.mean_over(layout.torque_entries()),
        }
    }
}

/// The model's figures on one ID set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetScores {
    /// Mean L_ID over the examples.
    pub loss: f64,
    pub accuracy: GroupAccuracy,
}

/// Evaluate the ID world model on `set`, without autograd. Sets drawn with fewer object slots than
/// the model has (1-object sets, a 2-object model) get the missing slots' masked actions as zeros:
/// exactly what the playroom writes for a slot that holds no actionable object.
pub fn evaluate(models: &Models, set: &IdSet) -> SetScores {
    let m = &set.manifest;
    let (h, w) = (m.image_height as i64, m.image_width as i64);
    let (a_set, a_model) = (m.action_dim, models.architecture.action_dim as usize);
    assert!(a_set <= a_model, "an ID set of action_dim {a_set} cannot validate a model of {a_model}");
    let frame_len = 3 * (h * w * 3) as usize;
    let device = models.device();
    let mut counts = DimCounts::new(a_model);
    let mut loss_sum = 0.0;
    tch::no_grad(|| {
        for start in (0..set.len()).step_by(BATCH) {
            let b = BATCH.min(set.len() - start);
            let frames =
                Tensor::from_slice(&set.frames[start * frame_len..(start + b) * frame_len]).view([b as i64, 3, h, w, 3]).to_device(device); // [B,3,H,W,3]
            let masked = Tensor::from_slice(&set.masked_actions[start * 2 * a_set..(start + b) * 2 * a_set])
                .view([b as i64, 2, a_set as i64])
                .constant_pad_nd([0, (a_model - a_set) as i64])
                .to_device(device); // [B,2,A]
            let (a_prev, a_cur) = (masked.select(1, 0), masked.select(1, 1)); // [B,A]
            let (logits, _) = models.wm.id_forward(&frames, &a_prev, false); // [B,A,3]
            loss_sum += InverseDynamics::loss(&logits, &a_cur).sum(Kind::Double).double_value(&[]);
            counts.add(&logits, &thresh_action(&a_cur));
        }
    });
    SetScores { loss: loss_sum / set.len().max(1) as f64, accuracy: counts.groups() }
}

/// One validation: both sets' scores at one policy_version.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Validation {
    pub update: u64,
    pub easy: SetScores,
    pub hard: SetScores,
}

impl Validation {
    /// As a row of validation.csv.
    pub fn row(&self) -> ValidationRow {
        let (e, h) = (self.easy.accuracy, self.hard.accuracy);
        ValidationRow {
            update: self.update,
            easy_loss: self.easy.loss,
            hard_loss: self.hard.loss,
            v_fwd_acc_easy: e.v_fwd,
            v_theta_acc_easy: e.v_theta,
            v_fwd_acc_hard: h.v_fwd,
            v_theta_acc_hard: h.v_theta,
            f_acc_hard: h.force,
            tau_acc_hard: h.torque,
        }
    }
}

/// The ID validation sets of a run and where their figures go.
pub struct Validator {
    easy: IdSet,
    hard: IdSet,
    csv: PathBuf,
}

impl Validator {
    /// Load `<dataset_dir>/id_easy` and `id_hard`; figures go to `<run_dir>/validation.csv`.
    pub fn load(dataset_dir: &Path, run_dir: &Path) -> Result<Validator> {
        let load = |kind: SetKind| {
            let dir = dataset_dir.join(kind.dir_name());
            IdSet::load(&dir).with_context(|| format!("loading the ID validation set {}", dir.display()))
        };
        Ok(Validator { easy: load(SetKind::IdEasy)?, hard: load(SetKind::IdHard)?, csv: run_dir.join(run_dir::VALIDATION_CSV) })
    }

    /// As `load`, but a missing or unreadable set means no validation (warned once), not an error:
    /// a training run must not depend on the datasets having been generated.
    pub fn load_or_warn(dataset_dir: &Path, run_dir: &Path) -> Option<Validator> {
        match Validator::load(dataset_dir, run_dir) {
            Ok(v) => {
                tracing::info!(easy = v.easy.len(), hard = v.hard.len(), dir = %dataset_dir.display(), "ID validation sets loaded");
                Some(v)
            }
            Err(e) => {
                tracing::warn!("no ID validation this run ({e:#}); generate the sets with `actor dataset`");
                None
            }
        }
    }

    pub fn evaluate(&self, models: &Models, update: u64) -> Validation {
        Validation { update, easy: evaluate(models, &self.easy), hard: evaluate(models, &self.hard) }
    }

    /// Evaluate and write the figures: a `validation.csv` row and TensorBoard scalars.
    pub fn run(&self, models: &Models, update: u64, metrics: Option<&mut Metrics>) -> Result<Validation> {
        let started = std::time::Instant::now();
        let v = self.evaluate(models, update);
        self.append(&v).with_context(|| format!("writing {}", self.csv.display()))?;
        if let Some(metrics) = metrics {
            let scalars = v.row().scalars();
            let scalars: Vec<(&str, f64)> = scalars.iter().map(|(k, v)| (k.as_str(), *v)).collect();
            metrics.scalars(update, &scalars).context("writing validation scalars")?;
        }
        tracing::info!(
            update,
            easy_loss = v.easy.loss,
            hard_loss = v.hard.loss,
            f_acc_hard = v.hard.accuracy.force,
            tau_acc_hard = v.hard.accuracy.torque,
            seconds = started.elapsed().as_secs_f64(),
            "validation"
        );
        Ok(v)
    }

    fn append(&self, v: &Validation) -> std::io::Result<()> {
        let mut table = run_dir::Appender::open(&self.csv, ValidationRow::COLUMNS)?;
        table.append(v.row().cells())?;
        table.flush()
    }
}

/// Drop the rows of `run_dir`'s validation.csv past update `through` (a resumed learner validates
/// those updates again). A run without the file gets none.
pub fn keep_rows_through(run_dir: &Path, through: u64) -> std::io::Result<()> {
    let path = run_dir.join(run_dir::VALIDATION_CSV);
    if !path.exists() {
        return Ok(());
    }
    let header: Vec<String> = ValidationRow::COLUMNS.iter().map(|c| c.to_string()).collect();
    run_dir::keep_rows_through(&path, through, &header).map(|_| ())
}

/// Options of `learner validate`.
#[derive(Debug, Clone, clap::Args)]
pub struct ValidateArgs {
    /// The run (rows are appended to its validation.csv); default: every checkpoint not yet in
    /// validation.csv, oldest first.
    #[command(flatten)]
    pub run: crate::EvalArgs,
}

pub fn validate(args: &ValidateArgs) -> Result<Vec<Validation>> {
    let config = args.run.load_config()?;
    model::init_torch(config.training.threads);
    let validator = Validator::load(Path::new(&config.evaluation.dataset_dir), &args.run.run_dir)?;
    let files: Vec<PathBuf> = match &args.run.checkpoint {
        Some(file) => vec![file.clone()],
        None => {
            let all: Vec<PathBuf> = checkpoint::list(&run_dir::checkpoints(&args.run.run_dir)).into_iter().rev().collect();
            anyhow::ensure!(!all.is_empty(), "no checkpoints in {}", run_dir::checkpoints(&args.run.run_dir).display());
            // Updates the live validation (or an earlier `validate`) already wrote are skipped.
            let done = validated_updates(&args.run.run_dir.join(run_dir::VALIDATION_CSV));
            all.into_iter().filter(|f| checkpoint::version_of(f).is_none_or(|v| !done.contains(&v))).collect()
        }
    };
    let mut trainer = model::Trainer::new(&config, model::device(&config.training.device));
    let mut rows = Vec::with_capacity(files.len());
    let progress = protocol::progress::Progress::new("validation", files.len() as u64, "checkpoints");
    for path in files {
        let (counters, state) = checkpoint::load(&path)?;
        trainer.load_state(&state).with_context(|| format!("loading {}", path.display()))?;
        let v = validator.run(&trainer.models, counters.policy_version, None)?;
        println!(
            "{}: update {} easy loss {:.4} hard loss {:.4} | easy v_fwd {:.3} v_θ {:.3} | hard v_fwd {:.3} v_θ {:.3} f {:.3} τ {:.3}",
            path.display(),
            v.update,
            v.easy.loss,
            v.hard.loss,
            v.easy.accuracy.v_fwd,
            v.easy.accuracy.v_theta,
            v.hard.accuracy.v_fwd,
            v.hard.accuracy.v_theta,
            v.hard.accuracy.force,
            v.hard.accuracy.torque
        );
        rows.push(v);
        progress.inc(1);
    }
    progress.finish();
    Ok(rows)
}

/// The `update` column of an existing validation.csv.
fn validated_updates(csv: &Path) -> std::collections::HashSet<u64> {
    let table = Table::read_or_empty(csv);
    table.finite(col::UPDATE).into_iter().map(|u| u as u64).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Logits [B,A,3] whose argmax is `picks` [B][A].
    fn logits_picking(picks: &[Vec<i64>]) -> Tensor {
        let flat: Vec<i64> = picks.iter().flatten().copied().collect();
        let (b, a) = (picks.len() as i64, picks[0].len() as i64);
        Tensor::from_slice(&flat).view([b, a]).one_hot(3).to_kind(Kind::Float) * 5.0 - 1.0
    }

    #[test]
    fn group_accuracies_count_the_argmax_per_dimension() {
        // Two examples of one slot: v_fwd right twice, v_θ once, force 4 of 6, torque 0 of 6.
        let target = [vec![2, 0, 1, 1, 1, 0, 0, 0], vec![1, 2, 0, 2, 1, 1, 1, 1]];
        let picks = vec![vec![2, 0, 1, 0, 1, 2, 2, 2], vec![1, 1, 0, 2, 0, 2, 2, 2]];
        let mut counts = DimCounts::new(8);
        counts.add(&logits_picking(&picks), &Tensor::from_slice(&target.concat()).view([2, 8]));
        let g = counts.groups();
        assert_eq!((g.v_fwd, g.v_theta), (1.0, 0.5));
        assert!((g.force - 4.0 / 6.0).abs() < 1e-12, "force {}", g.force);
        assert_eq!(g.torque, 0.0);
    }

    #[test]
    fn counts_add_up_over_batches_and_slots() {
        // Two slots (A = 14): force dims 2..5 and 8..11, torque 5..8 and 11..14.
        let mut counts = DimCounts::new(14);
        let target = Tensor::zeros([1, 14], (Kind::Int64, tch::Device::Cpu));
        let mut right_force_slot0 = vec![0i64; 14];
        right_force_slot0[8..14].fill(1); // slot 1 all wrong, slot 0 all right
        counts.add(&logits_picking(&[right_force_slot0.clone()]), &target);
        counts.add(&logits_picking(&[vec![1; 14]]), &target); // everything wrong
        assert_eq!(counts.examples, 2);
        let g = counts.groups();
        assert_eq!((g.v_fwd, g.v_theta), (0.5, 0.5));
        assert_eq!(g.force, 0.25, "slot 0 right once of two, slot 1 never");
        assert_eq!(g.torque, 0.25);
    }

    fn smoke() -> protocol::Config {
        protocol::testing::smoke(&[])
    }

    /// A smoke-sized ID set of `n` examples with arbitrary pixels and actions.
    fn synthetic(config: &protocol::Config, kind: SetKind, n: usize) -> IdSet {
        let (h, w) = (config.playroom.image_height, config.playroom.image_width);
        let mut manifest = empty(kind).manifest;
        (manifest.image_height, manifest.image_width, manifest.count) = (h, w, n);
        let pixels = n * 3 * (h * w * 3) as usize;
        let actions: Vec<f32> = (0..n * 16).map(|i| ((i * 37 % 101) as f32 / 50.0 - 1.0) * (i % 3 != 0) as u8 as f32).collect();
        IdSet {
            manifest,
            frames: (0..pixels).map(|i| (i * 31 % 251) as u8).collect(),
            masked_actions: actions.clone(),
            actions,
            truth: vec![Default::default(); n * 3],
            scenes: vec![0; n * 3],
        }
    }

    #[test]
    fn the_validation_loss_is_the_training_loss_on_the_same_examples() {
        let config = smoke();
        tch::manual_seed(3);
        let models = Models::new(&config, tch::Device::Cpu);
        let set = synthetic(&config, SetKind::IdHard, 70); // more than one batch of 64
        let scores = evaluate(&models, &set);
        let (h, w) = (config.playroom.image_height as i64, config.playroom.image_width as i64);
        let batch = model::Batch {
            frames: Tensor::from_slice(&set.frames).view([70, 3, h, w, 3]),
            actions: Tensor::from_slice(&set.actions).view([70, 2, 8]),
            masked_actions: Tensor::from_slice(&set.masked_actions).view([70, 2, 8]),
            losses: Tensor::zeros([70, config.policy.horizon as i64], (Kind::Float, tch::Device::Cpu)),
        };
        let losses = tch::no_grad(|| models.batch_losses(&batch));
        let expected = losses.id.mean(Kind::Double).double_value(&[]);
        assert!((scores.loss - expected).abs() < 1e-5, "validation {} vs training {expected}", scores.loss);
        let mut counts = DimCounts::new(8);
        counts.add(&losses.id_logits, &thresh_action(&batch.masked_actions.select(1, 1)));
        assert_eq!(scores.accuracy, counts.groups());
    }

    #[test]
    fn validate_appends_a_row_per_checkpoint_oldest_first() {
        let (run, data) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let set = format!("evaluation.dataset_dir={}", data.path().display());
        let config = protocol::Config::from_toml_str(&smoke().to_toml_string(), "smoke", &[set]).unwrap();
        config.write_resolved(run.path()).unwrap();
        for kind in [SetKind::IdEasy, SetKind::IdHard] {
            synthetic(&config, kind, 5).write(&data.path().join(kind.dir_name())).unwrap();
        }
        let trainer = model::Trainer::new(&config, tch::Device::Cpu);
        for version in [20, 10] {
            let counters = checkpoint::Counters { policy_version: version, ..Default::default() };
            checkpoint::save(&run_dir::checkpoints(run.path()), &counters, &trainer.state_to_bytes(), 0).unwrap();
        }
        let eval = crate::EvalArgs { run_dir: run.path().to_path_buf(), checkpoint: None, config: None, sets: vec![] };
        let args = ValidateArgs { run: eval };
        let rows = validate(&args).unwrap();
        assert_eq!(rows.iter().map(|r| r.update).collect::<Vec<_>>(), [10, 20]);
        assert_eq!(rows[0].easy, rows[1].easy, "the same weights score the same");
        let table = Table::read(&run.path().join(run_dir::VALIDATION_CSV)).unwrap();
        assert_eq!(table.column(col::UPDATE).unwrap(), [10.0, 20.0]);
        // A second pass finds both updates in the CSV and evaluates nothing again.
        save_more(&run, &trainer, 30);
        let again = validate(&args).unwrap();
        assert_eq!(again.iter().map(|r| r.update).collect::<Vec<_>>(), [30], "only the new checkpoint");
    }

    fn save_more(run: &tempfile::TempDir, trainer: &model::Trainer, version: u64) {
        let counters = checkpoint::Counters { policy_version: version, ..Default::default() };
        checkpoint::save(&run_dir::checkpoints(run.path()), &counters, &trainer.state_to_bytes(), 0).unwrap();
    }

    fn empty(kind: SetKind) -> IdSet {
        IdSet {
            manifest: protocol::dataset::Manifest {
                format: protocol::dataset::FORMAT,
                kind,
                profile: "t".into(),
                image_height: 1,
                image_width: 1,
                frames_per_example: 3,
                action_dim: 8,
                count: 0,
                seed: 0,
                splits: vec![],
                files: Default::default(),
                generator: String::new(),
            },
            frames: vec![],
            actions: vec![],
            masked_actions: vec![],
            truth: vec![],
            scenes: vec![],
        }
    }

    #[test]
    fn a_csv_row_per_validation_under_one_header() {
        let dir = tempfile::tempdir().unwrap();
        let v = Validator { easy: empty(SetKind::IdEasy), hard: empty(SetKind::IdHard), csv: dir.path().join(run_dir::VALIDATION_CSV) };
        let scores = SetScores { loss: 0.5, accuracy: GroupAccuracy { v_fwd: 1.0, v_theta: 0.75, force: 0.5, torque: f64::NAN } };
        v.append(&Validation { update: 10, easy: scores, hard: scores }).unwrap();
        v.append(&Validation { update: 20, easy: scores, hard: scores }).unwrap();
        let text = std::fs::read_to_string(dir.path().join(run_dir::VALIDATION_CSV)).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], ValidationRow::COLUMNS.join(","));
        assert_eq!(lines[1], "10,0.500000,0.500000,1.000000,0.750000,1.000000,0.750000,0.500000,");
        assert!(lines[2].starts_with("20,"));
        assert_eq!(lines.len(), 3);
    }
}
