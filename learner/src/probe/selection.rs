//! For one task: fit every (layer, α) on train, choose the best on val, report it on test (SPEC §7:
//! "pick the best per agent on validation; report test").

use std::time::Instant;

use serde::Serialize;
use shared::dataset::TransferSplit;
use shared::model::Models;
use tch::Tensor;

use super::elastic_net::{Design, LinearProbe, Penalty, Solver};
use super::features::{self, Layer};
use super::task::{Targets, Task};

/// One layer's best α on val.
#[derive(Debug, Clone, Serialize)]
pub struct LayerResult {
    pub layer: String,
    pub dim: i64,
    pub alpha: f64,
    pub val: f64,
    /// The val figure of every α, in `probe_alphas` order.
    pub val_per_alpha: Vec<f64>,
    /// Share of zero weights of the best α's probe.
    pub sparsity: f64,
    /// False if FISTA hit its iteration cap for some α.
    pub converged: bool,
}

/// The probe chosen for one task.
#[derive(Debug, Clone, Serialize)]
pub struct TaskResult {
    pub task: String,
    pub figure: String,
    pub layer: String,
    pub alpha: f64,
    pub val: f64,
    pub test: f64,
    pub examples: [usize; 3],
    pub seconds: f64,
    pub layers: Vec<LayerResult>,
}

/// A split's frames as a host tensor [N,H,W,3] and targets, keeping `rows` if given.
pub struct Split {
    pub frames: Tensor,
    pub targets: Targets,
}

impl Split {
    pub fn new(task: Task, split: &TransferSplit, size: [i64; 2], rows: Option<&[usize]>, device: tch::Device) -> anyhow::Result<Split> {
        let frame = (size[0] * size[1] * 3) as usize;
        let frames = match rows {
            Some(rows) => Tensor::from_slice(&rows.iter().flat_map(|&i| &split.frames[i * frame..(i + 1) * frame]).copied().collect::<Vec<u8>>()),
            None => Tensor::from_slice(&split.frames),
        }
        .view([-1, size[0], size[1], 3]);
        Ok(Split { frames, targets: task.targets(&split.labels, rows, device)? })
    }

    pub fn len(&self) -> i64 {
        self.frames.size()[0]
    }
}

/// Fit, select and test one task; `splits` are train, val, test.
pub fn evaluate(
    task: Task,
    models: &Models,
    layers: &[Layer],
    splits: &[Split; 3],
    alphas: &[f64],
    l1_ratio: f64,
    solver: Solver,
) -> TaskResult {
    let started = Instant::now();
    let batch = 256;
    let features: Vec<Vec<Tensor>> = splits.iter().map(|s| features::extract(models, layers, &s.frames, batch)).collect();
    tracing::info!(task = task.name(), seconds = started.elapsed().as_secs_f64(), "features extracted");
    // Largest α first, each fit warm-starting the next: the path is cheaper than cold fits.
    let mut order: Vec<usize> = (0..alphas.len()).collect();
    order.sort_by(|&a, &b| alphas[b].total_cmp(&alphas[a]));

    let mut results = Vec::with_capacity(layers.len());
    let mut best: Option<(usize, usize, f64, f64)> = None; // (layer, α index, val, test)
    for (l, layer) in layers.iter().enumerate() {
        let design = Design::new(&features[0][l]);
        let (val_x, test_x) = (design.standardise(&features[1][l]), design.standardise(&features[2][l]));
        let mut val_per_alpha = vec![f64::NAN; alphas.len()];
        let mut layer_best: Option<(usize, f64, f64)> = None; // (α index, val, sparsity)
        let mut converged = true;
        let mut warm: Option<LinearProbe> = None;
        for &a in &order {
            let probe = Task::fit(&design, &splits[0].targets, Penalty { alpha: alphas[a], l1_ratio }, solver, warm.as_ref());
            converged &= probe.converged;
            let val = task.figure(&probe, &val_x, &splits[1].targets);
            val_per_alpha[a] = val;
            if layer_best.is_none_or(|(_, v, _)| task.better(val, v)) {
                layer_best = Some((a, val, probe.sparsity()));
                if best.is_none_or(|(_, _, v, _)| task.better(val, v)) {
                    best = Some((l, a, val, task.figure(&probe, &test_x, &splits[2].targets)));
                }
            }
            warm = Some(probe);
        }
        let (a, val, sparsity) = layer_best.expect("at least one α");
        tracing::debug!(task = task.name(), layer = %layer.name, alpha = alphas[a], val, "layer probed");
        results.push(LayerResult { layer: layer.name.clone(), dim: layer.dim, alpha: alphas[a], val, val_per_alpha, sparsity, converged });
    }
    let (l, a, val, test) = best.expect("at least one layer");
    TaskResult {
        task: task.name().into(),
        figure: task.figure_name().into(),
        layer: layers[l].name.clone(),
        alpha: alphas[a],
        val,
        test,
        examples: [splits[0].len() as usize, splits[1].len() as usize, splits[2].len() as usize],
        seconds: started.elapsed().as_secs_f64(),
        layers: results,
    }
}
