//! The update: separate parameter groups, the frozen IDRW encoder, learning, exact resumption.

use tch::{Device, Tensor};

use super::{random_batch, smoke, snapshot};
use crate::{Models, Trainer};
use protocol::config::Variant;

fn grads_vanish(group: &[(String, Tensor)]) -> Result<(), String> {
    for (name, t) in group {
        let g = t.grad();
        if g.defined() && g.abs().max().double_value(&[]) != 0.0 {
            return Err(name.clone());
        }
    }
    Ok(())
}

fn some_grad(group: &[(String, Tensor)]) -> bool {
    group.iter().any(|(_, t)| t.grad().defined() && t.grad().abs().max().double_value(&[]) > 0.0)
}

fn group<'a>(groups: &'a [(&'static str, Vec<(String, Tensor)>)], name: &str) -> &'a [(String, Tensor)] {
    &groups.iter().find(|(n, _)| *n == name).expect("group exists").1
}

#[test]
fn lf_loss_reaches_only_lf_parameters_and_id_loss_only_wm_parameters() {
    let _rng = super::rng_lock();
    tch::manual_seed(1);
    let config = smoke(Variant::LfSp);
    let models = Models::new(&config, Device::Cpu);
    let groups = models.param_groups();
    let batch = random_batch(&config, 4);

    models.batch_losses(&batch).lf.unwrap().mean(tch::Kind::Float).backward();
    assert!(some_grad(group(&groups, "lf")), "L_LF moves θ_LF");
    if let Err(name) = grads_vanish(group(&groups, "wm")) {
        panic!("L_LF reached the ID parameter {name}");
    }
    grads_vanish(group(&groups, "sm")).expect("L_LF reaches no SM parameter");

    for (_, t) in groups.iter().flat_map(|(_, g)| g.iter()) {
        t.shallow_clone().zero_grad();
    }
    models.batch_losses(&batch).id.mean(tch::Kind::Float).backward();
    assert!(some_grad(group(&groups, "wm")), "L_ID moves θ_ID");
    if let Err(name) = grads_vanish(group(&groups, "lf")) {
        panic!("L_ID reached the LF parameter {name}");
    }
    grads_vanish(group(&groups, "sm")).expect("L_ID reaches no SM parameter");
}

#[test]
fn frozen_encoder_stays_bit_identical_while_its_heads_learn() {
    let _rng = super::rng_lock();
    for variant in [Variant::IdrwSp, Variant::IdSp] {
        tch::manual_seed(2);
        let mut config = smoke(variant);
        config.training.learning_rate = 1e-3;
        let mut trainer = Trainer::new(&config, Device::Cpu);
        let encoder = snapshot(&trainer.models, "wm.encoder.");
        let heads = snapshot(&trainer.models, "wm.id.");
        for _ in 0..20 {
            trainer.train_step(&random_batch(&config, 4)).unwrap();
        }
        let encoder_after = snapshot(&trainer.models, "wm.encoder.");
        let heads_after = snapshot(&trainer.models, "wm.id.");
        let same = |a: &[(String, Tensor)], b: &[(String, Tensor)]| a.iter().zip(b).all(|((_, x), (_, y))| x.equal(y));
        assert!(!same(&heads, &heads_after), "{variant}: the ID heads learn");
        assert_eq!(same(&encoder, &encoder_after), variant.frozen_encoder(), "{variant}: encoder frozen iff IDRW");
    }
}

/// `training.self_model_learning_rate` moves the self-model at its own rate and leaves the world
/// model's at `learning_rate`: Adam's first steps move each parameter by about its group's rate.
#[test]
fn the_self_model_can_learn_at_a_rate_of_its_own() {
    let _rng = super::rng_lock();
    let moved = |sm_rate: Option<f64>| {
        tch::manual_seed(6);
        let mut config = smoke(Variant::IdSp);
        config.training.learning_rate = 1e-3;
        config.training.self_model_learning_rate = sm_rate;
        let mut trainer = Trainer::new(&config, Device::Cpu);
        let (sm, wm) = (snapshot(&trainer.models, "sm."), snapshot(&trainer.models, "wm.id."));
        trainer.train_step(&random_batch(&config, 4)).unwrap();
        let largest = |before: &[(String, Tensor)], prefix: &str| {
            let after = snapshot(&trainer.models, prefix);
            before.iter().zip(&after).map(|((_, x), (_, y))| (y - x).abs().max().double_value(&[])).fold(0.0, f64::max)
        };
        (largest(&sm, "sm."), largest(&wm, "wm.id."))
    };
    let (sm_same, wm_same) = moved(None);
    let (sm_slow, wm_slow) = moved(Some(1e-5));
    // Adam's first step moves a parameter by lr · g/|g| (clipped): at most lr, and lr for most.
    assert!((5e-4..=1.01e-3).contains(&sm_same), "self-model moved {sm_same} at the shared rate");
    assert!((5e-6..=1.01e-5).contains(&sm_slow), "self-model moved {sm_slow} at its own rate 1e-5");
    assert_eq!(wm_same, wm_slow, "the world model's rate is not the self-model's");
}

#[test]
fn training_on_a_fixed_batch_reduces_every_loss() {
    let _rng = super::rng_lock();
    for variant in [Variant::IdSp, Variant::LfSp] {
        tch::manual_seed(4);
        let mut config = smoke(variant);
        config.training.learning_rate = 1e-3;
        let mut trainer = Trainer::new(&config, Device::Cpu);
        let batch = random_batch(&config, 8);
        let lf_init = snapshot(&trainer.models, "lf.");
        let first = trainer.train_step(&batch).unwrap();
        let mut last = first;
        for _ in 0..150 {
            last = trainer.train_step(&batch).unwrap();
        }
        assert!(last.id < 0.5 * first.id, "{variant}: L_ID {} → {}", first.id, last.id);
        assert!(last.sm < 0.5 * first.sm, "{variant}: L_Λ {} → {}", first.sm, last.sm);
        assert!(last.id_accuracy > first.id_accuracy, "{variant}: ID accuracy {} → {}", first.id_accuracy, last.id_accuracy);
        if variant.has_latent_future() {
            // L_LF's target, the ID encoder's top layer, moves (and grows) as L_ID trains it, so
            // compare the trained LF head with its initial weights on the final encoder instead.
            let lf_loss = |t: &Trainer| tch::no_grad(|| t.models.batch_losses(&batch).lf.unwrap().mean(tch::Kind::Float).double_value(&[]));
            let trained = lf_loss(&trainer);
            tch::no_grad(|| {
                let now = trainer.models.named_variables();
                for ((_, var), (_, init)) in now.iter().filter(|(n, _)| n.starts_with("lf.")).zip(&lf_init) {
                    var.shallow_clone().copy_(init);
                }
            });
            let untrained = lf_loss(&trainer);
            assert!(trained < 0.5 * untrained, "{variant}: L_LF {untrained} untrained, {trained} trained");
        }
        assert_eq!(first.lf.is_some(), variant == Variant::LfSp);
        assert_eq!(trainer.steps(), 151);
    }
}

/// A trainer restored from `state_to_bytes` takes exactly the step the original takes.
#[test]
fn trainer_state_round_trip_resumes_training_exactly() {
    let _rng = super::rng_lock();
    tch::manual_seed(5);
    let config = smoke(Variant::LfSp);
    let mut original = Trainer::new(&config, Device::Cpu);
    for _ in 0..3 {
        original.train_step(&random_batch(&config, 4)).unwrap();
    }
    let state = original.state_to_bytes();
    tch::manual_seed(99);
    let mut restored = Trainer::new(&config, Device::Cpu);
    restored.load_state(&state).expect("own state loads");
    assert_eq!(restored.steps(), 3);

    let batch = random_batch(&config, 4);
    let a = original.train_step(&batch).unwrap();
    let b = restored.train_step(&batch).unwrap();
    assert_eq!(a, b);
    for ((name, x), (_, y)) in original.models.named_variables().iter().zip(restored.models.named_variables()) {
        assert!(x.equal(&y), "{name} differs after one more step");
    }
    // Plain weights hold no optimiser state.
    let err = restored.load_state(&original.models.weights_to_bytes()).unwrap_err();
    assert!(err.to_string().contains("optimiser"), "{err}");
}

#[test]
fn an_update_with_a_non_finite_loss_is_skipped_and_changes_nothing() {
    let _rng = super::rng_lock();
    tch::manual_seed(4);
    let config = smoke(Variant::IdSp);
    let mut trainer = Trainer::new(&config, Device::Cpu);
    let before = snapshot(&trainer.models, "");
    let steps = trainer.steps();
    // What one absurd slice did before the learner checked values: actions of ±3.4e38 in a batch.
    let mut batch = random_batch(&config, 4);
    batch.masked_actions = batch.masked_actions.ones_like() * 3.4e38;
    batch.actions = batch.actions.ones_like() * 3.4e38;
    let skipped = trainer.train_step(&batch).expect_err("a non-finite update must be skipped");
    assert!(matches!(skipped, crate::SkippedUpdate::Loss | crate::SkippedUpdate::Gradients), "{skipped:?}");
    assert_eq!(trainer.steps(), steps, "Adam took no step");
    for ((name, a), (_, b)) in snapshot(&trainer.models, "").iter().zip(&before) {
        assert!(a.equal(b), "{name} changed");
    }
    assert!(trainer.models.all_finite());
    // And the next honest batch trains as usual.
    trainer.train_step(&random_batch(&config, 4)).expect("an honest update");
    assert!(trainer.models.all_finite());
}
