//! The learner's update: L_ID (+ L_LF) and L_Λ on a batch of slices,
//! the element-wise clip, one Adam step per parameter group.

use tch::{Device, Kind, Tensor};

use super::models::Models;
use super::optim::{self, Adam};
use super::self_model::SelfModel;
use super::targets::thresh_action;
use super::world_model::{InverseDynamics, LatentFuture};
use crate::weights::{self, WeightsError, WeightsFile};
use protocol::config::{Config, LossScale};

/// A batch of history slices at anchors t, on any device.
#[derive(Debug)]
pub struct Batch {
    /// o_{t−1}, o_t, o_{t+1}: [B,3,H,W,3] u8.
    pub frames: Tensor,
    /// Raw a_{t−1}, a_t: [B,2,A] f32.
    pub actions: Tensor,
    /// Masked a_{t−1}, a_t: [B,2,A] f32.
    pub masked_actions: Tensor,
    /// l_{t+1} … l_{t+T} as recorded by the actor: [B,T] f32.
    pub losses: Tensor,
}

/// Per-example losses of a batch (with autograd unless computed under `tch::no_grad`).
#[derive(Debug)]
pub struct BatchLosses {
    /// L_ID [B].
    pub id: Tensor,
    /// L_LF [B] (LF-SP only).
    pub lf: Option<Tensor>,
    /// L_Λ [B].
    pub sm: Tensor,
    /// ID logits [B,A,3], for accuracies.
    pub id_logits: Tensor,
}

/// Batch means of one update's losses, for metrics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainLosses {
    pub id: f64,
    pub lf: Option<f64>,
    pub sm: f64,
    /// Share of action dimensions whose 3-class ID prediction was right.
    pub id_accuracy: f64,
}

impl Models {
    /// The losses of a batch. The WM encoder runs once over the 3B frames, the SM encoder over the
    /// 2B frames it sees. The LF head sees detached latents, so L_LF reaches θ_LF only.
    pub fn batch_losses(&self, batch: &Batch) -> BatchLosses {
        let dev = self.device();
        let frames = batch.frames.to_device(dev); // [B,3,H,W,3]
        let b = frames.size()[0];
        let masked = batch.masked_actions.to_device(dev).to_kind(Kind::Float); // [B,2,A]
        let (a_prev, a_cur) = (masked.select(1, 0), masked.select(1, 1)); // [B,A]

        // World model on o_{t−1}, o_t, o_{t+1}. A frozen (IDRW) encoder's variables do not require
        // grad, so its pass records no graph while the head's does.
        let (id_logits, tops) = self.wm.id_forward(&frames, &a_prev, self.wm.lf.is_some()); // [B,A,3], [B,3,D]
        let id = InverseDynamics::loss(&id_logits, &a_cur); // [B]
        let lf = self.wm.lf.as_ref().map(|lf| {
            let top = tops.as_ref().expect("LF-SP asks for tops").detach(); // [B,3,D]
            let prediction = lf.forward(&top.select(1, 0), &top.select(1, 1), &a_prev, &a_cur); // [B,D]
            LatentFuture::loss(&prediction, &top.select(1, 2)) // [B]
        });

        // Self-model on o_{t−1}, o_t and the raw a_t, against the recorded losses.
        let seen = frames.narrow(1, 0, 2).flatten(0, 1); // [2B,H,W,3]
        let (_, zs) = self.sm.encoder.forward(&seen);
        let zs = zs.view([b, 2, -1]); // [B,2,Ls]
        let features = self.sm.features(&zs.select(1, 0), &zs.select(1, 1)); // [B,H]
        let action = batch.actions.to_device(dev).to_kind(Kind::Float).select(1, 1); // [B,A]
        let sm_logits = self.sm.forward(&features, &action); // [B,T,|C|+1]
        let losses = batch.losses.to_device(dev); // [B,T]
        let sm = SelfModel::loss(&sm_logits, &losses, &self.bins_for(&losses)); // [B]
        BatchLosses { id, lf, sm, id_logits }
    }

    /// The bin edges C for a batch's recorded losses [B,T]: `loss_bins` as they are, or for
    /// `batch_median` times the batch's median loss.
    pub fn bins_for(&self, losses: &Tensor) -> Vec<f64> {
        match self.loss_scale {
            LossScale::Absolute => self.loss_bins.clone(),
            LossScale::BatchMedian => {
                let median = losses.median().double_value(&[]);
                self.loss_bins.iter().map(|c| c * median).collect()
            }
        }
    }
}

/// Why an update was not applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SkippedUpdate {
    #[error("the batch's loss is not finite")]
    Loss,
    #[error("a gradient is not finite")]
    Gradients,
}

/// The learner's models and optimiser state.
pub struct Trainer {
    pub models: Models,
    optimiser: Adam,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer").field("models", &self.models).field("optimiser", &self.optimiser).finish()
    }
}

impl Trainer {
    /// Fresh models and Adam (`training.learning_rate`, `training.self_model_learning_rate` for the
    /// self-model, `training.grad_clip`); the frozen IDRW
    /// encoder gets no optimiser.
    pub fn new(config: &Config, device: Device) -> Trainer {
        let models = Models::new(config, device);
        let mut optimiser = Adam::new(models.param_groups(), config.training.learning_rate, config.training.grad_clip);
        if let Some(lr) = config.training.self_model_learning_rate {
            optimiser = optimiser.with_group_rate("sm", lr);
        }
        Trainer { models, optimiser }
    }

    /// Updates taken so far (restored by `load_state`).
    pub fn steps(&self) -> i64 {
        self.optimiser.steps()
    }

    /// One update. The three losses share no parameter, so one backward of their sum gives each
    /// group exactly its own loss's gradient. An update whose loss or gradients are not finite is
    /// skipped, never applied: one such step would make every weight and Adam moment NaN for good.
    pub fn train_step(&mut self, batch: &Batch) -> Result<TrainLosses, SkippedUpdate> {
        self.optimiser.zero_grad();
        let losses = self.models.batch_losses(batch);
        let id = losses.id.mean(Kind::Float);
        let sm = losses.sm.mean(Kind::Float);
        let lf = losses.lf.as_ref().map(|l| l.mean(Kind::Float));
        let values = TrainLosses {
            id: id.double_value(&[]),
            lf: lf.as_ref().map(|l| l.double_value(&[])),
            sm: sm.double_value(&[]),
            id_accuracy: tch::no_grad(|| {
                let target = thresh_action(&batch.masked_actions.to_device(self.models.device()).select(1, 1));
                losses.id_logits.argmax(-1, false).eq_tensor(&target).to_kind(Kind::Float).mean(Kind::Float).double_value(&[])
            }),
        };
        if ![values.id, values.sm, values.lf.unwrap_or(0.0)].iter().all(|v| v.is_finite()) {
            return Err(SkippedUpdate::Loss);
        }
        let total = match &lf {
            Some(lf) => &id + &sm + lf,
            None => &id + &sm,
        };
        total.backward();
        if !self.optimiser.gradients_finite() {
            self.optimiser.zero_grad();
            return Err(SkippedUpdate::Gradients);
        }
        self.optimiser.step();
        Ok(values)
    }

    /// Weights, Adam moments and step count as one safetensors file, for checkpoints.
    pub fn state_to_bytes(&self) -> Vec<u8> {
        let mut tensors = self.models.named_variables();
        let (moments, adam_meta) = self.optimiser.state();
        tensors.extend(moments);
        let mut metadata = self.models.metadata("trainer-state");
        metadata.extend(adam_meta);
        weights::to_bytes(&tensors, metadata)
    }

    /// Restore a state written by `state_to_bytes`. Everything is checked before the weights
    /// change; on an error nothing has changed.
    pub fn load_state(&mut self, bytes: &[u8]) -> Result<(), WeightsError> {
        let file = weights::from_bytes(bytes)?;
        self.models.check_header(&file)?;
        if file.meta("kind")? != "trainer-state" {
            return Err(WeightsError::Format("a weights file holds no optimiser state".into()));
        }
        // A checkpoint written before the learner guarded its updates may hold NaN weights or
        // moments; resuming from it would poison every update after it.
        if let Some((name, _)) = file.tensors.iter().find(|(_, t)| !all_finite(t)) {
            return Err(WeightsError::Format(format!("tensor `{name}` holds non-finite values")));
        }
        let (params, moments): (Vec<_>, Vec<_>) = file.tensors.into_iter().partition(|(name, _)| !name.starts_with(optim::PREFIX));
        let params = WeightsFile { metadata: file.metadata.clone(), tensors: params.into_iter().collect() };
        let moments = WeightsFile { metadata: file.metadata, tensors: moments.into_iter().collect() };
        // Shape checks of the weights first (a dry run into copies), then the moments, then commit.
        let vars = self.models.named_variables();
        let scratch: Vec<(String, Tensor)> = vars.iter().map(|(n, t)| (n.clone(), t.detach().copy())).collect();
        weights::copy_into(&scratch, &params, "")?;
        self.optimiser.load_state(&moments)?;
        weights::copy_into(&vars, &params, "")
    }
}

/// Every element finite. A sum in f64 is exact enough for this (a finite f32 tensor cannot overflow
/// it) and cheaper than materialising a boolean mask.
pub fn all_finite(t: &Tensor) -> bool {
    !t.defined() || t.numel() == 0 || t.sum(Kind::Double).double_value(&[]).is_finite()
}

impl Models {
    /// Every weight finite: the learner checks this before it broadcasts or checkpoints.
    pub fn all_finite(&self) -> bool {
        self.named_variables().iter().all(|(_, t)| all_finite(t))
    }

    /// The name of a weight beyond ±`max_weight`, if any: actors would refuse such a blob.
    pub fn beyond_max_weight(&self) -> Option<String> {
        let bound = f64::from(self.max_weight);
        self.named_variables().into_iter().find(|(_, t)| t.numel() > 0 && t.abs().max().double_value(&[]) > bound).map(|(n, _)| n)
    }
}
