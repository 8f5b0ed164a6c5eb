//! Layer screening: a closed-form ridge probe ranks every layer on val, and only the best few get
//! the elastic-net α grid. FISTA on 26 layers × every α costs hours at the cpu profile's split
//! sizes; ridge in the Gram matrix's eigenbasis costs one D×D eigendecomposition per layer. The
//! classification tasks are screened with least squares on one-hot targets (the linear
//! discriminant): it ranks layers by how linearly separable the classes are, as the softmax probe
//! does, for a fraction of the cost.

use tch::{Kind, Tensor};

use super::elastic_net::Design;
use super::task::{Targets, Task};

/// The ridge screen of one layer: its best val figure over the α grid (α used as the ridge λ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Screened {
    pub alpha: f64,
    pub val: f64,
}

/// Screen one layer: ridge on `design` for every α, each scored on standardised `val_x`.
pub fn ridge(task: Task, design: &Design, train: &Targets, val_x: &Tensor, val: &Targets, alphas: &[f64]) -> Screened {
    let y = match train {
        Targets::Classes { labels, classes } => labels.one_hot(*classes).to_kind(Kind::Float), // [N,K]
        Targets::Points(points) => points.shallow_clone(),                                     // [N,2]
    };
    let probes = design.ridge(&y, alphas);
    let mut best: Option<Screened> = None;
    for (probe, &alpha) in probes.iter().zip(alphas) {
        let figure = task.figure(probe, val_x, val);
        if best.is_none_or(|b| task.better(figure, b.val) || b.val.is_nan()) {
            best = Some(Screened { alpha, val: figure });
        }
    }
    best.expect("at least one α")
}

/// Indices of the `keep` layers with the best screen figures, best first; `keep` = 0 keeps all.
/// A NaN figure ranks last.
pub fn keep_best(task: Task, figures: &[f64], keep: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..figures.len()).collect();
    order.sort_by(|&a, &b| {
        let (fa, fb) = (figures[a], figures[b]);
        match (fa.is_nan(), fb.is_nan()) {
            (true, true) => std::cmp::Ordering::Equal,
            (true, false) => std::cmp::Ordering::Greater,
            (false, true) => std::cmp::Ordering::Less,
            _ if task.better(fa, fb) => std::cmp::Ordering::Less,
            _ if task.better(fb, fa) => std::cmp::Ordering::Greater,
            _ => a.cmp(&b),
        }
    });
    if keep > 0 {
        order.truncate(keep);
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::dataset::Labels;

    const CPU: tch::Device = tch::Device::Cpu;

    /// Three layers of `n` rows: noise, features that carry `signal` [N,k] through `mix` [k,20]
    /// (the same for train and val), noise again.
    fn layers(signal: &Tensor, mix: &Tensor, n: i64) -> Vec<Tensor> {
        let noise = |d| Tensor::randn([n, d], (Kind::Float, CPU));
        let informative = signal.matmul(mix) + noise(20) * 0.3;
        vec![noise(30), informative, noise(10)]
    }

    fn screen_all(task: Task, train_x: &[Tensor], val_x: &[Tensor], train: &Targets, val: &Targets) -> Vec<f64> {
        let alphas = [1e-3, 1e-1, 10.0];
        train_x
            .iter()
            .zip(val_x)
            .map(|(tx, vx)| {
                let design = Design::new(tx);
                ridge(task, &design, train, &design.standardise(vx), val, &alphas).val
            })
            .collect()
    }

    #[test]
    fn the_screen_keeps_the_informative_layer_of_a_classification_task() {
        tch::manual_seed(5);
        let (n, classes) = (600, 4);
        let labels = |n: i64| Tensor::randint(classes, [n], (Kind::Int64, CPU));
        let (train_labels, val_labels) = (labels(n), labels(n));
        let as_targets = |l: &Tensor| {
            let v: Vec<i64> = Vec::try_from(l).unwrap();
            Task::Recognition.targets(&Labels::Class(v.iter().map(|&c| c as u32).collect()), None, CPU).unwrap()
        };
        let (train, val) = (as_targets(&train_labels), as_targets(&val_labels));
        let onehot = |l: &Tensor| l.one_hot(classes).to_kind(Kind::Float) * 3.0;
        let mix = Tensor::randn([classes, 20], (Kind::Float, CPU));
        let (train_x, val_x) = (layers(&onehot(&train_labels), &mix, n), layers(&onehot(&val_labels), &mix, n));
        let figures = screen_all(Task::Recognition, &train_x, &val_x, &train, &val);
        assert!(figures[1] > 90.0, "the informative layer scores {figures:?}");
        assert!(figures[0] < 40.0 && figures[2] < 40.0, "noise layers score {figures:?}");
        assert_eq!(keep_best(Task::Recognition, &figures, 1), [1]);
    }

    #[test]
    fn the_screen_keeps_the_informative_layer_of_a_regression_task() {
        tch::manual_seed(6);
        let n = 500;
        let points = |n| Tensor::rand([n, 2], (Kind::Float, CPU)) * 60.0;
        let (train_points, val_points) = (points(n), points(n));
        let as_targets = |p: &Tensor| {
            let v: Vec<f32> = Vec::try_from(p.flatten(0, -1)).unwrap();
            Task::Localization.targets(&Labels::Point(v.chunks(2).map(|c| [c[0], c[1]]).collect()), None, CPU).unwrap()
        };
        let (train, val) = (as_targets(&train_points), as_targets(&val_points));
        let mix = Tensor::randn([2, 20], (Kind::Float, CPU));
        let (train_x, val_x) = (layers(&train_points, &mix, n), layers(&val_points, &mix, n));
        let figures = screen_all(Task::Localization, &train_x, &val_x, &train, &val);
        assert!(figures[1] < 0.5 * figures[0].min(figures[2]), "errors {figures:?}");
        assert_eq!(keep_best(Task::Localization, &figures, 2)[0], 1);
    }

    #[test]
    fn keep_best_orders_by_the_task_and_puts_nan_last() {
        let figures = [5.0, f64::NAN, 1.0, 3.0];
        assert_eq!(keep_best(Task::Presence, &figures, 2), [2, 3]); // an error: lower is better
        assert_eq!(keep_best(Task::Recognition, &figures, 2), [0, 3]); // an accuracy: higher is better
        assert_eq!(keep_best(Task::Presence, &figures, 0), [2, 3, 0, 1]);
    }
}
