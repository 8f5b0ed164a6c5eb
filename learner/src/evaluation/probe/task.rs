//! The three transfer tasks (object presence, localisation, 16-way recognition) and their figures in
//! the units of the paper's Table 1.

use protocol::dataset::{Labels, SetKind};
use tch::{Kind, Tensor};

use super::elastic_net::{Design, LinearProbe, Penalty, Solver};

/// Shapes in the playroom: the recognition classes.
pub const SHAPES: i64 = 16;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    /// Is an object in view? (balanced) — reported as error, %.
    Presence,
    /// The object's 2-D pixel centroid on play-state frames — mean Euclidean error, px.
    Localization,
    /// Which of the 16 shapes, on play-state frames — accuracy, %.
    Recognition,
}

/// A split's labels as tensors on the probe device.
#[derive(Debug)]
pub enum Targets {
    /// [N] i64 in 0..classes.
    Classes { labels: Tensor, classes: i64 },
    /// [N,2] f32 pixel centroids.
    Points(Tensor),
}

impl Task {
    pub const ALL: [Task; 3] = [Task::Presence, Task::Localization, Task::Recognition];

    pub fn name(self) -> &'static str {
        match self {
            Task::Presence => "presence",
            Task::Localization => "localization",
            Task::Recognition => "recognition",
        }
    }

    pub fn set(self) -> SetKind {
        match self {
            Task::Presence => SetKind::Presence,
            Task::Localization => SetKind::Localization,
            Task::Recognition => SetKind::Recognition,
        }
    }

    /// What the figure measures, as the paper's Table 1 labels it.
    pub fn figure_name(self) -> &'static str {
        match self {
            Task::Presence => "presence error (%)",
            Task::Localization => "localisation error (px)",
            Task::Recognition => "recognition acc (%)",
        }
    }

    /// Errors are minimised, the recognition accuracy maximised.
    pub fn better(self, a: f64, b: f64) -> bool {
        match self {
            Task::Recognition => a > b,
            _ => a < b,
        }
    }

    /// `labels` (selected rows `rows`, if given) as targets on `device`.
    pub fn targets(self, labels: &Labels, rows: Option<&[usize]>, device: tch::Device) -> anyhow::Result<Targets> {
        let pick = |n: usize| -> Vec<usize> { rows.map_or_else(|| (0..n).collect(), <[usize]>::to_vec) };
        match (self, labels) {
            (Task::Localization, Labels::Point(points)) => {
                let flat: Vec<f32> = pick(points.len()).into_iter().flat_map(|i| points[i]).collect();
                Ok(Targets::Points(Tensor::from_slice(&flat).view([-1, 2]).to_device(device)))
            }
            (Task::Presence | Task::Recognition, Labels::Class(classes)) => {
                let n_classes = if self == Task::Presence { 2 } else { SHAPES };
                let picked: Vec<i64> = pick(classes.len()).into_iter().map(|i| classes[i] as i64).collect();
                if let Some(bad) = picked.iter().find(|&&c| c < 0 || c >= n_classes) {
                    anyhow::bail!("{} label {bad} is outside 0..{n_classes}", self.name());
                }
                Ok(Targets::Classes { labels: Tensor::from_slice(&picked).to_device(device), classes: n_classes })
            }
            _ => anyhow::bail!("the {} set holds the wrong kind of labels", self.name()),
        }
    }

    pub fn fit(design: &Design, targets: &Targets, penalty: Penalty, solver: Solver, warm: Option<&LinearProbe>) -> LinearProbe {
        match targets {
            Targets::Classes { labels, classes } => design.fit_classifier(labels, *classes, penalty, solver, warm),
            Targets::Points(points) => design.fit_regression(points, penalty, solver, warm),
        }
    }

    /// The Table 1 figure of `probe` on standardised features `x_std`.
    pub fn figure(self, probe: &LinearProbe, x_std: &Tensor, targets: &Targets) -> f64 {
        match targets {
            Targets::Classes { labels, .. } => {
                let accuracy = probe.classify(x_std).eq_tensor(labels).to_kind(Kind::Double).mean(Kind::Double).double_value(&[]);
                match self {
                    Task::Presence => 100.0 * (1.0 - accuracy),
                    _ => 100.0 * accuracy,
                }
            }
            Targets::Points(points) => {
                let error = probe.predict(x_std).to_kind(Kind::Double) - points.to_kind(Kind::Double); // [N,2]
                error.square().sum_dim_intlist(-1, false, Kind::Double).sqrt().mean(Kind::Double).double_value(&[])
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_are_in_table_one_units() {
        let cpu = tch::Device::Cpu;
        // A probe that always predicts class 1 / the point (3, 4).
        let probe = |k: i64, bias: &[f32]| LinearProbe {
            objective: super::super::elastic_net::Objective::Regression,
            weight: Tensor::zeros([1, k], (Kind::Float, cpu)),
            bias: Tensor::from_slice(bias),
            iterations: 0,
            converged: true,
        };
        let x = Tensor::zeros([4, 1], (Kind::Float, cpu));
        let presence = Task::Presence.targets(&Labels::Class(vec![1, 1, 1, 0]), None, cpu).unwrap();
        assert!((Task::Presence.figure(&probe(2, &[0.0, 1.0]), &x, &presence) - 25.0).abs() < 1e-9);
        let shapes = Task::Recognition.targets(&Labels::Class(vec![1, 2, 3, 1]), None, cpu).unwrap();
        let mut bias = vec![0.0; 16];
        bias[1] = 1.0;
        assert!((Task::Recognition.figure(&probe(16, &bias), &x, &shapes) - 50.0).abs() < 1e-9);
        // Distances 5, 0, 5, 10 from (3, 4): mean 5 px.
        let points = Labels::Point(vec![[0.0, 0.0], [3.0, 4.0], [6.0, 8.0], [9.0, 12.0]]);
        let targets = Task::Localization.targets(&points, None, cpu).unwrap();
        assert!((Task::Localization.figure(&probe(2, &[3.0, 4.0]), &x, &targets) - 5.0).abs() < 1e-6);
        // Rows select; labels out of range are refused.
        let picked = Task::Presence.targets(&Labels::Class(vec![0, 1, 0]), Some(&[1]), cpu).unwrap();
        assert!(matches!(picked, Targets::Classes { labels, classes: 2 } if labels.size() == [1]));
        assert!(Task::Recognition.targets(&Labels::Class(vec![16]), None, cpu).is_err());
        assert!(Task::Localization.targets(&Labels::Class(vec![0]), None, cpu).is_err());
    }
}
