//! For one task: screen every layer with a closed-form ridge probe, fit every α of the elastic net
//! on the best few, choose the best (layer, α) on val, report it on test, as the paper
//! does (the best model per agent chosen on validation, evaluated on test).

use std::time::Instant;

use model::Models;
use protocol::dataset::TransferSplit;
use serde::Serialize;
use tch::Tensor;

use super::elastic_net::{Design, LinearProbe, Penalty, Solver};
use super::features::{self, Layer};
use super::screen;
use super::task::{Targets, Task};

/// One layer: its ridge screen, and its best α on val if it was among the layers kept.
#[derive(Debug, Clone, Serialize)]
pub struct LayerResult {
    pub layer: String,
    pub dim: i64,
    /// Best val figure of the closed-form ridge screen (α of the grid as the ridge λ), and that α.
    pub screen_val: f64,
    pub screen_alpha: f64,
    /// The elastic-net α grid ran on this layer (it was among the best screened).
    pub probed: bool,
    /// The elastic net's best α and its val figure (probed layers only).
    pub alpha: Option<f64>,
    pub val: Option<f64>,
    /// The val figure of every α, in `probe_alphas` order (empty unless probed).
    pub val_per_alpha: Vec<f64>,
    /// Share of zero weights of the best α's probe.
    pub sparsity: Option<f64>,
    /// False if FISTA hit its iteration cap for some α.
    pub converged: Option<bool>,
    /// FISTA iterations over the α grid.
    pub iterations: usize,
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
            Some(rows) => {
                Tensor::from_slice(&rows.iter().flat_map(|&i| &split.frames[i * frame..(i + 1) * frame]).copied().collect::<Vec<u8>>())
            }
            None => Tensor::from_slice(&split.frames),
        }
        .view([-1, size[0], size[1], 3]);
        Ok(Split { frames, targets: task.targets(&split.labels, rows, device)? })
    }

    pub fn len(&self) -> i64 {
        self.frames.size()[0]
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Fit, select and test one task; `splits` are train, val, test. The elastic-net grid runs on the
/// `keep` best layers of the ridge screen (0: on every layer).
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    task: Task,
    models: &Models,
    layers: &[Layer],
    splits: &[Split; 3],
    alphas: &[f64],
    l1_ratio: f64,
    solver: Solver,
    keep: usize,
) -> TaskResult {
    let started = Instant::now();
    let batch = 256;
    let [train_f, val_f, test_f]: [Vec<Tensor>; 3] = std::array::from_fn(|k| features::extract(models, layers, &splits[k].frames, batch));
    tracing::info!(task = task.name(), seconds = started.elapsed().as_secs_f64(), "features extracted");

    let mut designs = Vec::with_capacity(layers.len());
    let mut screened = Vec::with_capacity(layers.len());
    for (train_x, val_x) in train_f.into_iter().zip(val_f) {
        let design = Design::new(&train_x);
        drop(train_x); // the design holds its standardised copy
        let val_x = design.standardise(&val_x);
        screened.push(screen::ridge(task, &design, &splits[0].targets, &val_x, &splits[1].targets, alphas));
        designs.push((design, val_x));
    }
    let kept = screen::keep_best(task, &screened.iter().map(|s| s.val).collect::<Vec<_>>(), keep);
    tracing::info!(
        task = task.name(),
        kept = ?kept.iter().map(|&l| layers[l].name.as_str()).collect::<Vec<_>>(),
        seconds = started.elapsed().as_secs_f64(),
        "layers screened"
    );

    // Largest α first, each fit warm-starting the next: the path is cheaper than cold fits.
    let mut order: Vec<usize> = (0..alphas.len()).collect();
    order.sort_by(|&a, &b| alphas[b].total_cmp(&alphas[a]));
    let mut results: Vec<LayerResult> = layers
        .iter()
        .zip(&screened)
        .map(|(layer, s)| LayerResult {
            layer: layer.name.clone(),
            dim: layer.dim,
            screen_val: s.val,
            screen_alpha: s.alpha,
            probed: false,
            alpha: None,
            val: None,
            val_per_alpha: Vec::new(),
            sparsity: None,
            converged: None,
            iterations: 0,
        })
        .collect();
    let mut best: Option<(usize, usize, f64, f64)> = None; // (layer, α index, val, test)
    for &l in &kept {
        let layer_started = Instant::now();
        let (design, val_x) = &designs[l];
        let test_x = design.standardise(&test_f[l]);
        let mut val_per_alpha = vec![f64::NAN; alphas.len()];
        let mut layer_best: Option<(usize, f64, f64)> = None; // (α index, val, sparsity)
        let (mut converged, mut iterations) = (true, 0);
        let mut warm: Option<LinearProbe> = None;
        for &a in &order {
            let probe = Task::fit(design, &splits[0].targets, Penalty { alpha: alphas[a], l1_ratio }, solver, warm.as_ref());
            converged &= probe.converged;
            iterations += probe.iterations;
            let val = task.figure(&probe, val_x, &splits[1].targets);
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
        tracing::debug!(task = task.name(), layer = %layers[l].name, alpha = alphas[a], val, iterations, seconds = layer_started.elapsed().as_secs_f64(), "layer probed");
        let r = &mut results[l];
        (r.probed, r.alpha, r.val, r.val_per_alpha) = (true, Some(alphas[a]), Some(val), val_per_alpha);
        (r.sparsity, r.converged, r.iterations) = (Some(sparsity), Some(converged), iterations);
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
