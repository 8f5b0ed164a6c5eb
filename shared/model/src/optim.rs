//! Adam (Kingma & Ba; PyTorch's form, no weight decay) over parameter groups, with the authors'
//! element-wise gradient clip, written over plain tensors so its state (moments and step count)
//! goes into checkpoints and a restarted learner resumes exactly.

use std::collections::HashMap;

use tch::Tensor;

use crate::weights::{self, WeightsError, WeightsFile};

/// Name prefix of optimiser tensors in a trainer-state file: `optim.m.<param>`, `optim.v.<param>`.
pub const PREFIX: &str = "optim.";

struct Slot {
    name: String,
    param: Tensor,
    m: Tensor,
    v: Tensor,
}

pub struct Adam {
    pub learning_rate: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Each gradient element is clamped to ±grad_clip before the update (authors' code).
    pub grad_clip: f64,
    groups: Vec<(&'static str, Vec<Slot>)>,
    /// Groups with a learning rate of their own (the rest use `learning_rate`).
    group_rates: HashMap<&'static str, f64>,
    step: i64,
}

impl std::fmt::Debug for Adam {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let groups: Vec<(&str, usize)> = self.groups.iter().map(|(n, s)| (*n, s.len())).collect();
        f.debug_struct("Adam").field("step", &self.step).field("groups", &groups).finish()
    }
}

impl Adam {
    pub fn new(groups: Vec<(&'static str, Vec<(String, Tensor)>)>, learning_rate: f64, grad_clip: f64) -> Adam {
        let groups = groups
            .into_iter()
            .map(|(group, params)| {
                let slots =
                    params.into_iter().map(|(name, param)| Slot { name, m: param.zeros_like(), v: param.zeros_like(), param }).collect();
                (group, slots)
            })
            .collect();
        Adam { learning_rate, beta1: 0.9, beta2: 0.999, eps: 1e-8, grad_clip, groups, group_rates: HashMap::new(), step: 0 }
    }

    /// Give the parameter group `group` its own learning rate.
    pub fn with_group_rate(mut self, group: &'static str, learning_rate: f64) -> Adam {
        self.group_rates.insert(group, learning_rate);
        self
    }

    /// Updates taken so far.
    pub fn steps(&self) -> i64 {
        self.step
    }

    pub fn zero_grad(&mut self) {
        for slot in self.groups.iter_mut().flat_map(|(_, s)| s.iter_mut()) {
            slot.param.zero_grad();
        }
    }

    /// Whether every gradient is finite (the clip below would keep a NaN).
    pub fn gradients_finite(&self) -> bool {
        self.groups.iter().flat_map(|(_, s)| s.iter()).all(|slot| super::trainer::all_finite(&slot.param.grad()))
    }

    /// Clip every gradient element-wise, then one Adam step on every parameter with a gradient.
    pub fn step(&mut self) {
        self.step += 1;
        let t = self.step as i32;
        let (b1, b2) = (self.beta1, self.beta2);
        let bc1 = 1.0 - b1.powi(t);
        let inv_sqrt_bc2 = 1.0 / (1.0 - b2.powi(t)).sqrt();
        let clip = self.grad_clip;
        tch::no_grad(|| {
            for (group, slots) in self.groups.iter_mut() {
                let step_size = self.group_rates.get(group).copied().unwrap_or(self.learning_rate) / bc1;
                for slot in slots.iter_mut() {
                    let mut g = slot.param.grad();
                    if !g.defined() {
                        continue;
                    }
                    let _ = g.clamp_(-clip, clip);
                    let _ = slot.m.lerp_(&g, 1.0 - b1); // m ← β1·m + (1−β1)·g
                    let _ = slot.v.lerp_(&g.square(), 1.0 - b2); // v ← β2·v + (1−β2)·g²
                    // p ← p − lr/bc1 · m / (√v/√bc2 + ε), reusing one buffer.
                    let mut update = slot.v.sqrt();
                    let _ =
                        update.g_mul_scalar_(inv_sqrt_bc2).g_add_scalar_(self.eps).reciprocal_().g_mul_(&slot.m).g_mul_scalar_(-step_size);
                    let _ = slot.param.g_add_(&update);
                }
            }
        });
    }

    /// The moments as named tensors (`optim.m.<param>`, `optim.v.<param>`) and the step count as
    /// metadata, for a trainer-state file.
    pub fn state(&self) -> (Vec<(String, Tensor)>, HashMap<String, String>) {
        let mut tensors = Vec::new();
        for slot in self.groups.iter().flat_map(|(_, s)| s.iter()) {
            tensors.push((format!("{PREFIX}m.{}", slot.name), slot.m.shallow_clone()));
            tensors.push((format!("{PREFIX}v.{}", slot.name), slot.v.shallow_clone()));
        }
        (tensors, HashMap::from([("adam_step".to_string(), self.step.to_string())]))
    }

    /// Restore moments and step count from a trainer-state file (its names must match ours).
    pub fn load_state(&mut self, file: &WeightsFile) -> Result<(), WeightsError> {
        let step: i64 = file.meta("adam_step")?.parse().map_err(|e| WeightsError::Format(format!("adam_step is not an integer: {e}")))?;
        let targets: Vec<(String, Tensor)> = self
            .groups
            .iter()
            .flat_map(|(_, s)| s.iter())
            .flat_map(|s| [(format!("m.{}", s.name), s.m.shallow_clone()), (format!("v.{}", s.name), s.v.shallow_clone())])
            .collect();
        weights::copy_into(&targets, file, PREFIX)?;
        self.step = step;
        Ok(())
    }
}
