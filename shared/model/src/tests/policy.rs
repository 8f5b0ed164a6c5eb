//! The policy: batched scoring equals separate calls; choices follow π ∝ exp(β σ).

use tch::{Device, Kind, Tensor};

use super::{random_batch, smoke};
use crate::{Decision, Models, Policy, SelfModel, sample_boltzmann, score_candidates};
use protocol::config::Variant;

#[test]
fn batched_candidate_scores_equal_separate_calls() {
    let _rng = super::rng_lock();
    tch::manual_seed(6);
    let config = smoke(Variant::IdSp);
    let models = Models::new(&config, Device::Cpu);
    // Xavier leaves biases at zero; give them values so the split of the first layer is tested whole.
    tch::no_grad(|| {
        for (name, t) in models.sm_vs.variables() {
            if name.ends_with(".bias") {
                let _ = t.shallow_clone().uniform_(-0.5, 0.5);
            }
        }
    });
    let batch = random_batch(&config, 1);
    let (prev, cur) = (models.encode(&batch.frames.select(1, 0)), models.encode(&batch.frames.select(1, 1)));
    let candidates = Tensor::rand([16, config.action_dim() as i64], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
    let batched = score_candidates(&models, &prev, &cur, &candidates);
    assert_eq!(batched.size(), [16]);
    let features = tch::no_grad(|| models.sm.features(&prev.sm, &cur.sm));
    for k in 0..16 {
        let one = tch::no_grad(|| SelfModel::score(&models.sm.forward(&features, &candidates.narrow(0, k, 1))));
        let (a, b) = (batched.double_value(&[k]), one.double_value(&[0]));
        assert!((a - b).abs() < 1e-5, "candidate {k}: batched {a}, alone {b}");
    }
    assert!(batched.std(false).double_value(&[]) > 0.0, "scores depend on the action");
}

/// Make σ(a) = T·sigmoid(gain·relu(a_0)) by hand: every SM weight zero except one path from a_0
/// to the logit of bin 1 of every head.
fn controlled_self_model(models: &Models, gain: f64) {
    let vars = models.sm_vs.variables();
    let hidden = models.architecture.sm_hidden;
    tch::no_grad(|| {
        for t in vars.values() {
            let _ = t.shallow_clone().zero_();
        }
        let set = |name: &str, index: &[i64], value: f64| {
            let _ = vars[name].shallow_clone().get(index[0]).get(index[1]).fill_(value);
        };
        set("sm.act0.weight", &[0, hidden], 1.0); // h0 = relu(a_0)
        set("sm.act1.weight", &[0, 0], 1.0); // h1_0 = relu(h0_0)
        for head in 0..models.architecture.horizon {
            set("sm.heads.weight", &[head * 2 + 1, 0], gain); // logit(bin 1) = gain·h1_0
        }
    });
}

fn chi_square(counts: &[u64], probs: &[f64]) -> f64 {
    let n: u64 = counts.iter().sum();
    counts.iter().zip(probs).map(|(&c, &p)| (c as f64 - n as f64 * p).powi(2) / (n as f64 * p)).sum()
}

#[test]
fn choices_follow_the_boltzmann_distribution_of_the_scores() {
    let _rng = super::rng_lock();
    let mut config = smoke(Variant::IdSp);
    assert_eq!(config.policy.loss_bins.len(), 1);
    let models = Models::new(&config, Device::Cpu);
    controlled_self_model(&models, 1.5);
    let a0 = [-1.0f32, 0.0, 0.3, 0.6, 1.0];
    let a = config.action_dim();
    let candidates =
        Tensor::from_slice(&a0.iter().flat_map(|&x| std::iter::once(x).chain(std::iter::repeat_n(0.7, a - 1))).collect::<Vec<_>>())
            .view([a0.len() as i64, a as i64]);
    let t = config.policy.horizon as f64;
    let sigma: Vec<f64> = a0.iter().map(|&x| t / (1.0 + (-1.5 * (x.max(0.0) as f64)).exp())).collect();
    let frame = random_batch(&config, 1).frames.select(1, 0);
    let code = models.encode(&frame);

    // 16.27 is the 0.997 quantile of χ² with 4 degrees of freedom (5 candidates); the seed is fixed.
    for beta in [0.0, 1.0, 2.5] {
        config.policy.beta = beta;
        let policy = Policy::new(&config);
        let weights: Vec<f64> = sigma.iter().map(|s| (beta * s).exp()).collect();
        let z: f64 = weights.iter().sum();
        let probs: Vec<f64> = weights.iter().map(|w| w / z).collect();
        tch::manual_seed(7);
        let mut counts = vec![0u64; a0.len()];
        for _ in 0..10_000 {
            counts[policy.choose(&models, &code, &code, &candidates) as usize] += 1;
        }
        let stat = chi_square(&counts, &probs);
        assert!(stat < 16.27, "β = {beta}: counts {counts:?}, expected shares {probs:?}, χ² = {stat}");
    }
    // And the wrong distribution is rejected: at β = 2.5 the counts are far from uniform.
    config.policy.beta = 2.5;
    let policy = Policy::new(&config);
    let mut counts = vec![0u64; a0.len()];
    for _ in 0..10_000 {
        counts[policy.choose(&models, &code, &code, &candidates) as usize] += 1;
    }
    assert!(chi_square(&counts, &[0.2; 5]) > 100.0, "β = 2.5 must not look uniform: {counts:?}");
}

#[test]
fn acting_is_deterministic_under_a_seed_and_stays_in_range() {
    let _rng = super::rng_lock();
    for variant in [Variant::IdSp, Variant::IdRp] {
        let config = smoke(variant);
        tch::manual_seed(8);
        let models = Models::new(&config, Device::Cpu);
        let policy = Policy::new(&config);
        let frames = random_batch(&config, 1).frames.select(0, 0); // [3,H,W,3]
        let codes = models.encode(&frames);
        let (prev, cur) = (codes.row(0), codes.row(1));
        let run = |seed| {
            tch::manual_seed(seed);
            (0..5).map(|i| policy.act(&models, if i == 0 { None } else { Some(&prev) }, &cur)).collect::<Vec<_>>()
        };
        let (a, b) = (run(11), run(11));
        assert_eq!(a, b, "{variant}: same seed, same actions");
        assert_ne!(a, run(12), "{variant}: another seed, other actions");
        for action in &a {
            assert_eq!(action.len(), config.action_dim());
            assert!(action.iter().all(|x| (-1.0..=1.0).contains(x)), "{action:?}");
        }
    }
}

/// A self-model gone NaN or infinite must not take the actor down (multinomial panics on NaN
/// probabilities): the choice falls back to uniform over the candidates.
#[test]
fn non_finite_scores_give_a_uniform_choice_instead_of_a_panic() {
    let _rng = super::rng_lock();
    tch::manual_seed(9);
    let scores = Tensor::from_slice(&[0.1f32, f32::NAN, 0.3, 0.2, 5.0]);
    let mut counts = vec![0u64; 5];
    for _ in 0..10_000 {
        counts[sample_boltzmann(&scores, 2.5) as usize] += 1;
    }
    // 18.47 is the 0.999 quantile of χ² with 4 degrees of freedom; the seed is fixed. With the
    // finite scores followed instead, index 4 (σ = 5, β = 2.5) would take nearly every draw.
    assert!(chi_square(&counts, &[0.2; 5]) < 18.47, "NaN scores: counts {counts:?} are not uniform");
    for scores in [[f32::INFINITY, 0.0, 1.0], [f32::NAN; 3], [f32::NEG_INFINITY, f32::INFINITY, 0.0]] {
        let i = sample_boltzmann(&Tensor::from_slice(&scores), 1.0);
        assert!((0..3).contains(&i), "{scores:?}: index {i}");
    }

    // And through the policy: a NaN self-model still acts, within the action range.
    let config = smoke(Variant::IdSp);
    let models = Models::new(&config, Device::Cpu);
    tch::no_grad(|| {
        for t in models.sm_vs.variables().values() {
            let _ = t.shallow_clone().fill_(f64::NAN);
        }
    });
    let codes = models.encode(&random_batch(&config, 1).frames.select(0, 0));
    let action = Policy::new(&config).act(&models, Some(&codes.row(0)), &codes.row(1));
    assert_eq!(action.len(), config.action_dim());
    assert!(action.iter().all(|x| (-1.0..=1.0).contains(x)), "{action:?}");
}

/// A decision's summary: flat σ leaves all K candidates in play, a dominant one leaves one, and in
/// between exp(H(π)) is what the softmax of β σ gives.
#[test]
fn a_decision_says_how_many_candidates_the_policy_chose_among() {
    let flat = Decision::new(&[2.0; 8], 5.0, 3);
    assert_eq!((flat.sigma_chosen, flat.sigma_mean, flat.sigma_spread), (2.0, 2.0, 0.0));
    assert!((flat.effective_candidates - 8.0).abs() < 1e-9, "{flat:?}");

    let sigma = [0.0f32, 1.0, 3.0, 0.5];
    let beta = 1.5;
    let w: Vec<f64> = sigma.iter().map(|&s| (beta * f64::from(s)).exp()).collect();
    let z: f64 = w.iter().sum();
    let entropy: f64 = w.iter().map(|x| -(x / z) * (x / z).ln()).sum();
    let d = Decision::new(&sigma, beta, 2);
    assert_eq!((d.sigma_chosen, d.sigma_mean, d.sigma_spread), (3.0, 1.125, 3.0));
    assert!((d.effective_candidates - entropy.exp()).abs() < 1e-9, "{d:?} against {}", entropy.exp());

    // β σ of 1000 would overflow exp; the shift by the maximum keeps it finite.
    let sharp = Decision::new(&[0.0, 200.0, 0.0], 5.0, 1);
    assert!((sharp.effective_candidates - 1.0).abs() < 1e-9, "{sharp:?}");
}

/// `decide` reports a decision only when the self-model made it, and acts as `act` does.
#[test]
fn decide_reports_the_self_models_decisions_only() {
    let _rng = super::rng_lock();
    for variant in [Variant::IdSp, Variant::IdRp] {
        let config = smoke(variant);
        tch::manual_seed(10);
        let models = Models::new(&config, Device::Cpu);
        let policy = Policy::new(&config);
        let codes = models.encode(&random_batch(&config, 1).frames.select(0, 0)); // [3,H,W,3]
        let (prev, cur) = (codes.row(0), codes.row(1));
        assert!(policy.decide(&models, None, &cur).1.is_none(), "{variant}: no decision before two frames");
        tch::manual_seed(13);
        let (action, decision) = policy.decide(&models, Some(&prev), &cur);
        match (variant.uses_self_model_policy(), decision) {
            (true, Some(d)) => {
                // The draws of acting, replayed by hand in their order: K candidates, then one index.
                tch::manual_seed(13);
                let k = config.policy.candidates as i64;
                let candidates = Tensor::rand([k, config.action_dim() as i64], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
                let scores = score_candidates(&models, &prev, &cur, &candidates);
                let chosen = sample_boltzmann(&scores, config.policy.beta);
                assert_eq!(action, Vec::<f32>::try_from(candidates.get(chosen)).unwrap(), "{variant}: acting draws as before");
                assert_eq!(d.sigma_chosen, scores.double_value(&[chosen]), "{d:?}");
                assert!(d.effective_candidates >= 1.0 && d.effective_candidates <= k as f64, "{d:?}");
                assert!(d.sigma_spread >= 0.0 && d.sigma_mean.is_finite(), "{d:?}");
            }
            (false, None) => {}
            (sp, d) => panic!("{variant}: self-model policy {sp}, decision {d:?}"),
        }
    }
}
