//! Elastic-net linear probes in libtorch: multi-output least squares and multinomial
//! logistic regression, both with the penalty α(ρ‖W‖₁ + (1−ρ)/2‖W‖²) on the weights and none on the
//! intercept, solved by FISTA (proximal gradient with soft-thresholding and momentum).
//!
//! Objectives, with X standardised on the train split (sklearn's conventions, so α means the same):
//!
//! ```text
//! regression      1/(2N) ‖Y − XW − 1bᵀ‖²        + α(ρ‖W‖₁ + (1−ρ)/2 ‖W‖²)
//! classification  1/N Σₙ CE(softmax(xₙW + b), yₙ) + α(ρ‖W‖₁ + (1−ρ)/2 ‖W‖²)
//! ```
//!
//! The step is 1/L from a Lipschitz bound of the smooth part's gradient, so no line search is
//! needed: λ_max(XᵀX)/N (+ α(1−ρ)) for least squares, and half of λ_max([X 1]ᵀ[X 1])/N for the
//! softmax (Böhning's bound on its Hessian).
//!
//! The Gram matrix G = XᵀX/N [D,D] is formed once per design: λ_max is read off its spectrum, least
//! squares iterates on G (D²K per step instead of 2NDK), and the ridge path that screens layers
//! ([`Design::ridge`]) is closed form in G's eigenbasis.

use tch::{Kind, Tensor};

/// α and ρ of the penalty α(ρ‖W‖₁ + (1−ρ)/2 ‖W‖²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Penalty {
    pub alpha: f64,
    /// ρ ∈ [0, 1]: 1 is the lasso, 0 is ridge.
    pub l1_ratio: f64,
}

/// When FISTA stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solver {
    pub max_iter: usize,
    /// Stop when no weight moved by more than `tol` × max(1, the largest weight) in one step.
    pub tol: f64,
}

impl Default for Solver {
    fn default() -> Self {
        // Probe figures (accuracy, mean pixel error) settle long before the weights do.
        Solver { max_iter: 500, tol: 1e-4 }
    }
}

/// What a probe predicts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// Least squares on [N,K] real targets.
    Regression,
    /// Softmax cross-entropy on [N] class indices in 0..classes.
    Classification { classes: i64 },
}

/// Per-feature mean and standard deviation of the train split; constant features get scale 1, so
/// they become exact zeros rather than NaNs.
#[derive(Debug)]
pub struct Standardizer {
    mean: Tensor,
    scale: Tensor,
}

impl Standardizer {
    pub fn fit(x: &Tensor) -> Standardizer {
        let mean = x.mean_dim(0, false, x.kind()); // [D]
        let std = (x - &mean).square().mean_dim(0, false, x.kind()).sqrt(); // [D], population std
        let constant = std.le(1e-12);
        let scale = std.masked_fill(&constant, 1.0);
        Standardizer { mean, scale }
    }

    pub fn apply(&self, x: &Tensor) -> Tensor {
        (x - &self.mean) / &self.scale
    }
}

/// A train split, standardised, with its Gram matrix and that matrix's spectrum.
#[derive(Debug)]
pub struct Design {
    /// [N,D], contiguous.
    x: Tensor,
    standardizer: Standardizer,
    /// XᵀX/N [D,D] of the standardised X.
    gram: Tensor,
    /// G = Q diag(λ) Qᵀ: eigenvalues [D] ascending, eigenvectors [D,D].
    eigenvalues: Tensor,
    eigenvectors: Tensor,
    /// λ_max(XᵀX/N), with a margin for rounding: a step above 1/L can make FISTA diverge.
    curvature: f64,
}

/// A fitted probe: weights in the standardised feature space, plus that standardisation.
#[derive(Debug)]
pub struct LinearProbe {
    pub objective: Objective,
    /// [D,K]
    pub weight: Tensor,
    /// [K]
    pub bias: Tensor,
    pub iterations: usize,
    pub converged: bool,
}

/// G = Q diag(λ) Qᵀ of the symmetric gram, in f64 and returned in G's kind. In f32 LAPACK's
/// divide-and-conquer eigh failed to converge on real features (ID-SP-s0-three-bins' presence
/// probe at 15,000 updates: dead units leave many eigenvalues repeated at 0), which ended the
/// campaign. Should f64 fail too, G + εI is decomposed instead, with ε growing from 1e-12 of G's
/// mean diagonal: it has G's eigenvectors and G's eigenvalues plus ε, so subtracting ε gives back
/// G's decomposition.
fn eigh(gram: &Tensor) -> (Tensor, Tensor) {
    let g = gram.to_kind(Kind::Double);
    let d = g.size()[0];
    let scale = if d == 0 { 1.0 } else { g.diagonal(0, 0, 1).mean(Kind::Double).double_value(&[]).abs().max(1e-30) };
    let mut last = None;
    for epsilon in [0.0, 1e-12, 1e-9, 1e-6].map(|e| e * scale) {
        let shifted = if epsilon == 0.0 { g.shallow_clone() } else { &g + Tensor::eye(d, (Kind::Double, g.device())) * epsilon };
        // eigh reads one triangle; rounding can make the two differ, so it is told which.
        match shifted.f_linalg_eigh("L") {
            Ok((values, vectors)) => return ((values - epsilon).to_kind(gram.kind()), vectors.to_kind(gram.kind())),
            Err(e) => {
                tracing::warn!(epsilon, error = %e.to_string().lines().next().unwrap_or(""), "eigh of the probe's gram did not converge");
                last = Some(e);
            }
        }
    }
    panic!("eigh of the probe's {d}×{d} gram failed even shifted by 1e-6 of its mean diagonal: {}", last.expect("an attempt failed"))
}

impl Design {
    /// Standardise `x` [N,D] (f32 or f64) on itself.
    pub fn new(x: &Tensor) -> Design {
        let standardizer = Standardizer::fit(x);
        let x = standardizer.apply(x).contiguous();
        let (n, d) = (x.size()[0], x.size()[1]);
        let gram = if n == 0 { Tensor::zeros([d, d], (x.kind(), x.device())) } else { x.tr().matmul(&x) / n as f64 }; // [D,D]
        let (eigenvalues, eigenvectors) = eigh(&gram); // [D], [D,D]
        let top = if d == 0 { 0.0 } else { eigenvalues.max().double_value(&[]) };
        let curvature = if top > 1e-30 { top * 1.01 } else { 1.0 };
        Design { x, standardizer, gram, eigenvalues, eigenvectors, curvature }
    }

    pub fn rows(&self) -> i64 {
        self.x.size()[0]
    }

    /// Standardise new data (val, test) with the train split's statistics.
    pub fn standardise(&self, x: &Tensor) -> Tensor {
        self.standardizer.apply(x)
    }

    /// Least squares on `y` [N,K]. `warm` (a fit at a nearby α) only changes the starting point.
    pub fn fit_regression(&self, y: &Tensor, penalty: Penalty, solver: Solver, warm: Option<&LinearProbe>) -> LinearProbe {
        let n = self.rows() as f64;
        let y = y.to_kind(self.x.kind());
        // X is centred, so the intercept decouples: it is the target mean whatever W is.
        let bias = y.mean_dim(0, false, y.kind()); // [K]
        let yc = &y - &bias; // [N,K]
        let xty = self.x.tr().matmul(&yc) / n; // [D,K]
        let l2 = penalty.alpha * (1.0 - penalty.l1_ratio);
        let lipschitz = self.curvature + l2;
        let gram = &self.gram;
        let grad = |w: &Tensor, _b: &Tensor| {
            let gw = gram.matmul(w) - &xty + w * l2; // [D,K]
            (gw, None)
        };
        let start = warm.map(|p| p.weight.shallow_clone()).unwrap_or_else(|| xty.zeros_like());
        let (weight, bias, iterations, converged) = fista(start, bias, grad, lipschitz, penalty, solver);
        LinearProbe { objective: Objective::Regression, weight, bias, iterations, converged }
    }

    /// Ridge least squares on `y` [N,K] for every λ in `lambdas`, in closed form:
    /// W(λ) = Q diag(1/(λᵢ+λ)) Qᵀ XᵀY/N. It is the elastic net at ρ = 0, and cheap enough to rank
    /// every layer before the full α grid runs on the best few.
    pub fn ridge(&self, y: &Tensor, lambdas: &[f64]) -> Vec<LinearProbe> {
        let n = self.rows().max(1) as f64;
        let y = y.to_kind(self.x.kind());
        let bias = y.mean_dim(0, false, y.kind()); // [K]
        let projected = self.eigenvectors.tr().matmul(&(self.x.tr().matmul(&(&y - &bias)) / n)); // [D,K]
        lambdas
            .iter()
            .map(|&lambda| {
                let shrink = (&self.eigenvalues + lambda).reciprocal().unsqueeze(1); // [D,1]
                let weight = self.eigenvectors.matmul(&(&projected * shrink)); // [D,K]
                LinearProbe { objective: Objective::Regression, weight, bias: bias.shallow_clone(), iterations: 0, converged: true }
            })
            .collect()
    }

    /// Multinomial logistic regression on `labels` [N] (i64, in 0..classes).
    pub fn fit_classifier(
        &self,
        labels: &Tensor,
        classes: i64,
        penalty: Penalty,
        solver: Solver,
        warm: Option<&LinearProbe>,
    ) -> LinearProbe {
        let n = self.rows() as f64;
        let kind = self.x.kind();
        let onehot = labels.to_kind(Kind::Int64).one_hot(classes).to_kind(kind); // [N,K]
        let l2 = penalty.alpha * (1.0 - penalty.l1_ratio);
        // The ones column is orthogonal to centred X, so λ_max([X 1]ᵀ[X 1]/N) = max(λ_max, 1).
        let lipschitz = 0.5 * self.curvature.max(1.0) + l2;
        let x = &self.x;
        let grad = |w: &Tensor, b: &Tensor| {
            let residual = (x.matmul(w) + b).softmax(-1, kind) - &onehot; // [N,K]
            let gw = x.tr().matmul(&residual) / n + w * l2; // [D,K]
            (gw, Some(residual.mean_dim(0, false, kind))) // [K]
        };
        let (w0, b0) = match warm {
            Some(p) => (p.weight.shallow_clone(), p.bias.shallow_clone()),
            None => (Tensor::zeros([x.size()[1], classes], (kind, x.device())), Tensor::zeros([classes], (kind, x.device()))),
        };
        let (weight, bias, iterations, converged) = fista(w0, b0, grad, lipschitz, penalty, solver);
        LinearProbe { objective: Objective::Classification { classes }, weight, bias, iterations, converged }
    }
}

impl LinearProbe {
    /// Regression values or class logits [N,K] for standardised features [N,D].
    pub fn predict(&self, x_std: &Tensor) -> Tensor {
        x_std.to_kind(self.weight.kind()).matmul(&self.weight) + &self.bias
    }

    /// Predicted classes [N] (classification probes).
    pub fn classify(&self, x_std: &Tensor) -> Tensor {
        self.predict(x_std).argmax(-1, false)
    }

    /// Share of weights that are exactly zero (how much the L1 part pruned).
    pub fn sparsity(&self) -> f64 {
        self.weight.eq(0.0).to_kind(Kind::Float).mean(Kind::Float).double_value(&[])
    }
}

/// Soft-thresholding, the proximal map of τ‖·‖₁.
fn soft_threshold(v: &Tensor, tau: f64) -> Tensor {
    v.sign() * (v.abs() - tau).relu()
}

/// FISTA with gradient-based adaptive restart (O'Donoghue & Candès 2015), which keeps the
/// accelerated rate and removes the ripples momentum causes on strongly convex problems.
/// `grad(W, b)` returns ∇_W of the smooth part and, if the intercept is a free variable, ∇_b.
fn fista(
    w0: Tensor,
    b0: Tensor,
    grad: impl Fn(&Tensor, &Tensor) -> (Tensor, Option<Tensor>),
    lipschitz: f64,
    penalty: Penalty,
    solver: Solver,
) -> (Tensor, Tensor, usize, bool) {
    let step = 1.0 / lipschitz;
    let threshold = penalty.alpha * penalty.l1_ratio * step;
    let (mut w, mut b) = (w0, b0);
    let (mut zw, mut zb) = (w.shallow_clone(), b.shallow_clone());
    let mut t = 1.0f64;
    for k in 1..=solver.max_iter {
        let (gw, gb) = grad(&zw, &zb);
        let w_next = soft_threshold(&(&zw - gw * step), threshold);
        let b_next = match &gb {
            Some(gb) => &zb - gb * step,
            None => zb.shallow_clone(),
        };
        let dw = &w_next - &w;
        // One host sync per step: [largest move, largest weight, largest intercept move, momentum·step].
        let stats = Tensor::stack(
            &[
                dw.abs().max().to_kind(Kind::Double),
                w_next.abs().max().to_kind(Kind::Double),
                (&b_next - &b).abs().max().to_kind(Kind::Double),
                ((&zw - &w_next) * &dw).sum(Kind::Double),
            ],
            0,
        );
        let stats = Vec::<f64>::try_from(&stats).expect("four f64 scalars");
        if stats[0].max(stats[2]) <= solver.tol * stats[1].max(1.0) {
            return (w_next, b_next, k, true);
        }
        // Restart when the momentum points uphill: ⟨z − w_next, w_next − w⟩ > 0.
        let uphill = stats[3] > 0.0;
        if uphill {
            t = 1.0;
            (zw, zb) = (w_next.shallow_clone(), b_next.shallow_clone());
        } else {
            let t_next = (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0;
            let momentum = (t - 1.0) / t_next;
            zw = &w_next + &dw * momentum;
            zb = &b_next + (&b_next - &b) * momentum;
            t = t_next;
        }
        (w, b) = (w_next, b_next);
    }
    (w, b, solver.max_iter, false)
}

#[cfg(test)]
#[path = "elastic_net_tests.rs"]
mod tests;
