//! Weights through bytes: identical outputs after a round trip, clear refusals, PyTorch parity.

use tch::{Device, Kind, Tensor};

use super::{max_abs_diff, random_batch, smoke, snapshot};
use crate::weights::{self, WeightsError};
use crate::{Models, Trainer};
use protocol::config::{Fusion, Variant};

#[test]
fn weights_round_trip_gives_identical_outputs() {
    let _rng = super::rng_lock();
    let config = smoke(Variant::LfSp);
    tch::manual_seed(1);
    let source = Models::new(&config, Device::Cpu);
    tch::manual_seed(2);
    let mut copy = Models::new(&config, Device::Cpu);
    let frames = random_batch(&config, 2).frames.select(0, 0); // [3,H,W,3]
    let (a, b) = (source.encode(&frames), copy.encode(&frames));
    // The smoke profile fuses early, so the WM's per-frame output is the LF latent (wm_top).
    let top = |e: &crate::Encoding| e.wm_top.as_ref().expect("LF-SP carries wm_top").shallow_clone();
    assert!(max_abs_diff(&top(&a), &top(&b)) > 0.0, "differently seeded models differ");

    let bytes = source.weights_to_bytes();
    copy.load_weights(&bytes).expect("same variant and shapes load");
    let b = copy.encode(&frames);
    assert!(a.sm.equal(&b.sm) && top(&a).equal(&top(&b)));

    // The file is plain safetensors: names sorted, the header names variant and profile.
    let file = weights::from_bytes(&bytes).unwrap();
    let names: Vec<&String> = file.tensors.keys().collect();
    assert!(names.windows(2).all(|w| w[0] < w[1]));
    assert!(file.tensors.contains_key("wm.encoder.conv0.weight"));
    assert!(file.tensors.contains_key("lf.fc0.weight"));
    assert_eq!(file.meta("variant").unwrap(), "LF-SP");
    assert_eq!(file.meta("profile").unwrap(), "smoke");
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let mut offsets: Vec<(String, usize)> = header.tensors().into_iter().map(|(n, info)| (n, info.data_offsets.0)).collect();
    offsets.sort_by_key(|(_, o)| *o);
    assert!(offsets.windows(2).all(|w| w[0].0 < w[1].0), "data laid out in name order");
}

#[test]
fn weights_of_another_variant_or_shape_are_refused_by_name() {
    let _rng = super::rng_lock();
    tch::manual_seed(1);
    let id_sp = Models::new(&smoke(Variant::IdSp), Device::Cpu);
    let bytes = id_sp.weights_to_bytes();

    let mut id_rp = Models::new(&smoke(Variant::IdRp), Device::Cpu);
    let err = id_rp.load_weights(&bytes).unwrap_err();
    assert!(matches!(err, WeightsError::Variant { .. }), "{err}");
    assert!(err.to_string().contains("ID-SP") && err.to_string().contains("ID-RP"), "{err}");

    let mut wider = smoke(Variant::IdSp);
    wider.model.latent_dim = 24;
    let mut other = Models::new(&wider, Device::Cpu);
    let before = snapshot(&other, "");
    let err = other.load_weights(&bytes).unwrap_err();
    assert!(matches!(err, WeightsError::Architecture(_)), "{err}");
    assert!(err.to_string().contains("latent_dim: model 24, file 16"), "{err}");
    let unchanged = before.iter().zip(other.named_variables()).all(|((_, a), (_, b))| a.equal(&b));
    assert!(unchanged, "a refused load changes nothing");

    // A file whose header matches but one tensor has another shape, or one is missing.
    let mut tensors = id_sp.named_variables();
    let i = tensors.iter().position(|(n, _)| n == "sm.heads.weight").unwrap();
    tensors[i].1 = Tensor::zeros([3, 3], (Kind::Float, Device::Cpu));
    let mut models = Models::new(&smoke(Variant::IdSp), Device::Cpu);
    let err = models.load_weights(&weights::to_bytes(&tensors, id_sp.metadata("weights"))).unwrap_err();
    assert!(matches!(&err, WeightsError::Shape { name, .. } if name == "sm.heads.weight"), "{err}");
    let _ = tensors.remove(i);
    let err = models.load_weights(&weights::to_bytes(&tensors, id_sp.metadata("weights"))).unwrap_err();
    assert!(matches!(&err, WeightsError::MissingTensor(name) if name == "sm.heads.weight"), "{err}");

    let err = models.load_weights(b"not safetensors").unwrap_err();
    assert!(matches!(err, WeightsError::Format(_)), "{err}");
}

/// Every parameter's exact bits, by name.
fn bits(models: &Models) -> Vec<(String, Vec<u32>)> {
    models
        .named_variables()
        .into_iter()
        .map(|(n, t)| (n, Vec::<f32>::try_from(t.flatten(0, -1)).unwrap().into_iter().map(f32::to_bits).collect()))
        .collect()
}

/// What an actor is sent can be truncated, or NaN with the right shapes, or misshapen: each is
/// refused with an error that says why, and the model is left bit for bit as it was — no tensor
/// half-copied. The bad tensor sorts last, so a loader that copied while checking would have
/// overwritten every other one first.
#[test]
fn refused_weights_leave_the_model_bit_for_bit_unchanged() {
    let _rng = super::rng_lock();
    let config = smoke(Variant::LfSp);
    tch::manual_seed(1);
    let source = Models::new(&config, Device::Cpu);
    tch::manual_seed(2);
    let mut target = Models::new(&config, Device::Cpu);
    let before = bits(&target);
    assert_ne!(before, bits(&source), "differently seeded models differ");
    let good = source.weights_to_bytes();
    let tensors = source.named_variables();
    let last = tensors.last().unwrap().0.clone();
    let with_last = |t: Tensor| {
        let mut tensors: Vec<(String, Tensor)> = tensors.iter().map(|(n, t)| (n.clone(), t.detach().copy())).collect();
        tensors.last_mut().unwrap().1 = t;
        weights::to_bytes(&tensors, source.metadata("weights"))
    };
    let poisoned = |value: f64| {
        let t = tensors.last().unwrap().1.detach().copy();
        let _ = t.flatten(0, -1).get(0).fill_(value);
        with_last(t)
    };

    /// Whether the error is the right one, given the name of the bad tensor.
    type Expected = fn(&WeightsError, &str) -> bool;
    let refusals: Vec<(&str, Vec<u8>, Expected)> = vec![
        ("truncated", good[..good.len() / 2].to_vec(), |e, _| matches!(e, WeightsError::Format(_))),
        ("truncated by one byte", good[..good.len() - 1].to_vec(), |e, _| matches!(e, WeightsError::Format(_))),
        ("one NaN", poisoned(f64::NAN), |e, last| matches!(e, WeightsError::NonFinite { name } if name == last)),
        ("one −∞", poisoned(f64::NEG_INFINITY), |e, last| matches!(e, WeightsError::NonFinite { name } if name == last)),
        ("one finite 3e38", poisoned(3e38), |e, last| matches!(e, WeightsError::OutOfRange { name, .. } if name == last)),
        (
            "one −1001",
            poisoned(-1001.0),
            |e, last| matches!(e, WeightsError::OutOfRange { name, bound } if name == last && *bound == 1000.0),
        ),
        (
            "wrong shape",
            with_last(Tensor::zeros([2, 3], (Kind::Float, Device::Cpu))),
            |e, last| matches!(e, WeightsError::Shape { name, found, .. } if name == last && found == &[2, 3]),
        ),
    ];
    for (what, bytes, expected) in refusals {
        let err = target.load_weights(&bytes).expect_err(what);
        assert!(expected(&err, &last), "{what}: refused with the wrong error: {err}");
        assert!(bits(&target) == before, "{what}: a refused load changed the model");
    }
    let err = target.load_weights(&poisoned(f64::NAN)).unwrap_err();
    assert!(err.to_string().contains(&last) && err.to_string().contains("NaN"), "the reason names the tensor: {err}");

    // A weight at the bound is a weight training may have produced.
    target.load_weights(&poisoned(-1000.0)).expect("|w| = transport.max_weight loads");
    target.load_weights(&good).unwrap();
    assert!(source.beyond_max_weight().is_none());
    tch::no_grad(|| {
        let _ = target.named_variables()[0].1.flatten(0, -1).get(0).fill_(-1500.0);
    });
    assert_eq!(target.beyond_max_weight().as_deref(), Some(target.named_variables()[0].0.as_str()), "the learner would not broadcast it");

    // The same model still takes good weights, all of them.
    target.load_weights(&good).expect("good weights load after refusals");
    assert!(bits(&target) == bits(&source));
}

/// The exported weights, loaded into the PyTorch mirror of the network (scripts/check_weights.py),
/// give the same WM encoder output and the same learner losses.
#[test]
fn exported_weights_match_pytorch() {
    // Both fusions: the paper's per-frame ID encoder and ours over stacked windows.
    for fusion in [Fusion::Late, Fusion::Early] {
        exported_weights_match_pytorch_with(fusion);
    }
}

fn exported_weights_match_pytorch_with(fusion: Fusion) {
    let _rng = super::rng_lock();
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let python = root.join(".venv/bin/python");
    if !python.exists() {
        // In CI (`CI` set, as .ci/run does) a missing venv is a failure, so "N passed" counts only
        // what ran; scripts/setup.sh makes it.
        assert!(std::env::var_os("CI").is_none(), "{} is missing (scripts/setup.sh makes it)", python.display());
        eprintln!("SKIPPED exported_weights_match_pytorch: {} is missing", python.display());
        return;
    }
    tch::manual_seed(3);
    let mut config = smoke(Variant::LfSp);
    config.model.id_fusion = fusion;
    let mut trainer = Trainer::new(&config, Device::Cpu);
    let models = &trainer.models;
    let frames = random_batch(&config, 2).frames.select(1, 0); // [2,H,W,3]
    let (top, latent) = tch::no_grad(|| models.wm.encoder.forward(&frames));
    let out = Tensor::cat(&[top, latent], 1); // [2,D+L]
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("weights.safetensors"), models.weights_to_bytes()).unwrap();
    std::fs::write(dir.path().join("input.bin"), Vec::<u8>::try_from(frames.flatten(0, -1)).unwrap()).unwrap();
    let out: Vec<f32> = Vec::try_from(out.flatten(0, -1)).unwrap();
    std::fs::write(dir.path().join("output.bin"), bytemuck::cast_slice::<f32, u8>(&out)).unwrap();
    // The whole network too: the learner's losses on a batch, in both.
    let batch = random_batch(&config, 3);
    let losses = tch::no_grad(|| models.batch_losses(&batch));
    let mean = |t: &Tensor| t.mean(Kind::Float).double_value(&[]);
    let summary = serde_json::json!({
        "batch": 3,
        "bins": config.policy.loss_bins,
        "id": mean(&losses.id),
        "lf": mean(losses.lf.as_ref().unwrap()),
        "sm": mean(&losses.sm),
        "lr": config.training.learning_rate,
        "clip": config.training.grad_clip,
        "steps": 2,
    });
    std::fs::write(dir.path().join("batch.json"), summary.to_string()).unwrap();
    let write_f32 = |name: &str, t: &Tensor| {
        let v: Vec<f32> = Vec::try_from(t.flatten(0, -1)).unwrap();
        std::fs::write(dir.path().join(name), bytemuck::cast_slice::<f32, u8>(&v)).unwrap();
    };
    std::fs::write(dir.path().join("batch_frames.bin"), Vec::<u8>::try_from(batch.frames.flatten(0, -1)).unwrap()).unwrap();
    write_f32("batch_actions.bin", &batch.actions);
    write_f32("batch_masked.bin", &batch.masked_actions);
    write_f32("batch_losses.bin", &batch.losses);

    // And two updates on that batch: Adam and the clip as PyTorch's, parameter groups as the paper's.
    for _ in 0..2 {
        trainer.train_step(&batch).unwrap();
    }
    std::fs::write(dir.path().join("after_steps.safetensors"), trainer.models.weights_to_bytes()).unwrap();

    let status = std::process::Command::new(&python)
        .arg(root.join("scripts/check_weights.py"))
        .arg(dir.path())
        .arg("--frames")
        .arg("2")
        .output()
        .expect("python runs");
    let report = format!("{}{}", String::from_utf8_lossy(&status.stdout), String::from_utf8_lossy(&status.stderr));
    assert!(status.status.success(), "PyTorch disagrees ({fusion:?} fusion):\n{report}");
    assert!(report.contains("max |diff|") && report.contains("L_lf") && report.contains("after 2 updates"), "{report}");
    println!("{report}");
}
