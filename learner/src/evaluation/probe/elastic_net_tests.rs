//! The solver against problems whose answers are known in closed form.

use tch::{Kind, Tensor};

use super::*;

const F64: (Kind, tch::Device) = (Kind::Double, tch::Device::Cpu);

fn tight() -> Solver {
    Solver { max_iter: 20_000, tol: 1e-10 }
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}

#[test]
fn ridge_matches_the_normal_equations() {
    tch::manual_seed(1);
    let (n, d, k) = (200, 12, 3);
    // Correlated, unequally scaled features with an offset, so standardisation matters.
    let mix = Tensor::randn([d, d], F64);
    let x = Tensor::randn([n, d], F64).matmul(&mix) * 3.0 + 5.0;
    let y = x.matmul(&Tensor::randn([d, k], F64)) + Tensor::randn([n, k], F64) * 0.5 + 2.0;
    let alpha = 0.3;
    let design = Design::new(&x);
    let probe = design.fit_regression(&y, Penalty { alpha, l1_ratio: 0.0 }, tight(), None);
    assert!(probe.converged, "FISTA did not converge in {} iterations", probe.iterations);

    // Closed form on the same standardised X: (XᵀX/N + αI) W = Xᵀ(Y − ȳ)/N, b = ȳ.
    let xs = design.standardise(&x);
    let y_mean = y.mean_dim(0, false, Kind::Double);
    let gram = xs.tr().matmul(&xs) / n as f64 + Tensor::eye(d, F64) * alpha;
    let rhs = xs.tr().matmul(&(&y - &y_mean)) / n as f64;
    let w = Tensor::linalg_solve(&gram, &rhs, true);
    assert!(max_abs_diff(&probe.weight, &w) < 1e-4, "weights differ by {}", max_abs_diff(&probe.weight, &w));
    assert!(max_abs_diff(&probe.bias, &y_mean) < 1e-4);
    let exact = xs.matmul(&w) + &y_mean;
    assert!(max_abs_diff(&probe.predict(&xs), &exact) < 1e-4);
}

#[test]
fn lasso_on_an_orthonormal_design_is_the_soft_threshold() {
    tch::manual_seed(2);
    let (n, d) = (400, 10);
    // Centred columns with XᵀX/N = I: standardisation leaves X as it is, and the lasso solution
    // is w_j = S(x_jᵀy/N, α) for each coordinate.
    let raw = Tensor::randn([n, d], F64);
    let centred = &raw - raw.mean_dim(0, true, Kind::Double);
    let (q, _) = Tensor::linalg_qr(&centred, "reduced");
    let x = q * (n as f64).sqrt();
    let truth = Tensor::from_slice(&[3.0, -2.0, 0.5, -0.3, 0.0, 1.0, 0.05, -0.05, 0.0, 4.0]).to_kind(Kind::Double);
    let y = (x.matmul(&truth) + Tensor::randn([n], F64) * 0.2).unsqueeze(1) + 1.5; // [N,1]
    let alpha = 0.4;
    let design = Design::new(&x);
    let xs = design.standardise(&x);
    assert!(max_abs_diff(&xs, &x) < 1e-9, "the orthonormal design should already be standardised");
    let probe = design.fit_regression(&y, Penalty { alpha, l1_ratio: 1.0 }, tight(), None);
    assert!(probe.converged);
    let y_mean = y.mean_dim(0, false, Kind::Double);
    let z = x.tr().matmul(&(&y - &y_mean)) / n as f64; // [D,1]
    let expected = z.sign() * (z.abs() - alpha).relu();
    assert!(max_abs_diff(&probe.weight, &expected) < 1e-6, "differs by {}", max_abs_diff(&probe.weight, &expected));
    // Exactly zero where |x_jᵀy/N| ≤ α, as the closed form says, and some are.
    let zeros = expected.eq(0.0);
    assert!(zeros.sum(Kind::Int64).int64_value(&[]) >= 3);
    assert_eq!(probe.weight.masked_select(&zeros).abs().max().double_value(&[]), 0.0);
}

/// Gaussian blobs around well-separated centres in 6-D; labels 0..classes. Drawn from a seeded
/// generator of its own: torch's global one is shared with tests on other threads, which made the
/// data (and this test) depend on the order the test threads ran in.
fn blobs(classes: i64, per_class: i64, seed: i64) -> (Tensor, Tensor) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed as u64);
    let mut normal = |n: i64| -> Tensor {
        let v: Vec<f64> = (0..n)
            .map(|_| {
                let (u1, u2): (f64, f64) = (rng.random_range(f64::EPSILON..1.0), rng.random());
                (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            })
            .collect();
        Tensor::from_slice(&v)
    };
    let centres = normal(classes * 6).view([classes, 6]) * 6.0;
    let labels = Tensor::arange(classes, (Kind::Int64, tch::Device::Cpu)).repeat_interleave_self_int(per_class, 0, None);
    let x = centres.index_select(0, &labels) + normal(classes * per_class * 6).view([classes * per_class, 6]);
    (x.to_kind(Kind::Float), labels)
}

fn accuracy(probe: &LinearProbe, design: &Design, x: &Tensor, labels: &Tensor) -> f64 {
    probe.classify(&design.standardise(x)).eq_tensor(labels).to_kind(Kind::Float).mean(Kind::Float).double_value(&[])
}

#[test]
fn separable_classes_are_learned_and_a_large_alpha_zeroes_the_weights() {
    for classes in [2, 3] {
        let (x, labels) = blobs(classes, 150, 10 + classes);
        // Held-out points from the same centres (same seed, more draws).
        let (x_all, labels_all) = blobs(classes, 300, 10 + classes);
        let design = Design::new(&x);
        let small = Penalty { alpha: 1e-3, l1_ratio: 0.5 };
        let probe = design.fit_classifier(&labels, classes, small, Solver::default(), None);
        let train_acc = accuracy(&probe, &design, &x, &labels);
        let all_acc = accuracy(&probe, &design, &x_all, &labels_all);
        assert!(train_acc > 0.97, "{classes} classes: train accuracy {train_acc}");
        assert!(all_acc > 0.95, "{classes} classes: accuracy {all_acc}");

        let large = Penalty { alpha: 10.0, l1_ratio: 0.5 };
        let shrunk = design.fit_classifier(&labels, classes, large, Solver::default(), Some(&probe));
        assert_eq!(shrunk.weight.abs().max().double_value(&[]), 0.0, "{classes} classes: α = 10 left weights");
        assert_eq!(shrunk.sparsity(), 1.0);
        // With W = 0 only the intercept is left: balanced classes give equal logits, so chance level.
        let chance = accuracy(&shrunk, &design, &x, &labels);
        assert!(chance < 1.0 / classes as f64 + 0.05, "{classes} classes: accuracy {chance} without weights");
    }
}

#[test]
fn regression_weights_shrink_to_zero_under_a_large_alpha() {
    tch::manual_seed(4);
    let x = Tensor::randn([100, 5], F64);
    let y = x.matmul(&Tensor::randn([5, 2], F64));
    let design = Design::new(&x);
    let probe = design.fit_regression(&y, Penalty { alpha: 100.0, l1_ratio: 0.5 }, Solver::default(), None);
    assert_eq!(probe.weight.abs().max().double_value(&[]), 0.0);
    assert!(max_abs_diff(&probe.bias, &y.mean_dim(0, false, Kind::Double)) < 1e-12);
}

/// The gram of real features is rank-deficient (dead units, fewer rows than dimensions); its
/// decomposition must still rebuild it, in its own kind, with no eigenvalue meaningfully below 0.
#[test]
fn a_rank_deficient_gram_decomposes_into_itself() {
    tch::manual_seed(4);
    let (n, d) = (40, 96);
    let f32 = (Kind::Float, tch::Device::Cpu);
    // 40 rows in 96 dimensions, half the columns dead, the rest repeating each other in pairs.
    let base = Tensor::randn([n, d / 4], f32);
    let x = Tensor::cat(&[&base, &base, &Tensor::zeros([n, d / 2], f32)], 1);
    let gram = x.tr().matmul(&x) / n as f64;
    let (values, vectors) = super::eigh(&gram);
    assert_eq!((values.kind(), vectors.kind()), (Kind::Float, Kind::Float));
    let rebuilt = vectors.matmul(&values.diag(0)).matmul(&vectors.tr());
    let scale = gram.abs().max().double_value(&[]);
    assert!(max_abs_diff(&rebuilt, &gram) < 1e-5 * scale, "Q diag(λ) Qᵀ differs from G by {}", max_abs_diff(&rebuilt, &gram));
    assert!(values.min().double_value(&[]) > -1e-5 * scale, "{values:?}");
}
