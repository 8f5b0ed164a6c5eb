//! Weights through bytes: identical outputs after a round trip, clear refusals, PyTorch parity.

use tch::{Device, Kind, Tensor};

use super::{max_abs_diff, random_batch, smoke, snapshot};
use crate::config::Variant;
use crate::model::Models;
use crate::weights::{self, WeightsError};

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
    assert!(max_abs_diff(&a.wm, &b.wm) > 0.0, "differently seeded models differ");

    let bytes = source.weights_to_bytes();
    copy.load_weights(&bytes).expect("same variant and shapes load");
    let b = copy.encode(&frames);
    assert!(a.wm.equal(&b.wm) && a.sm.equal(&b.sm) && a.wm_top.unwrap().equal(&b.wm_top.unwrap()));

    // The file is plain safetensors: names sorted, the header names variant and profile.
    let file = weights::from_bytes(&bytes).unwrap();
    let names: Vec<&String> = file.tensors.keys().collect();
    assert!(names.windows(2).all(|w| w[0] < w[1]));
    assert!(file.tensors.contains_key("wm.encoder.conv0.weight"));
    assert!(file.tensors.contains_key("lf.fc0.weight"));
    assert_eq!(file.meta("variant").unwrap(), "LF-SP");
    assert_eq!(file.meta("profile").unwrap(), "smoke");
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let mut offsets: Vec<(String, usize)> =
        header.tensors().into_iter().map(|(n, info)| (n, info.data_offsets.0)).collect();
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

/// The exported WM encoder, rebuilt in PyTorch by scripts/check_weights.py, gives the same output.
#[test]
fn exported_encoder_matches_pytorch() {
    let _rng = super::rng_lock();
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let python = root.join(".venv/bin/python");
    if !python.exists() {
        eprintln!("SKIPPED exported_encoder_matches_pytorch: {} is missing", python.display());
        return;
    }
    tch::manual_seed(3);
    let config = smoke(Variant::IdSp);
    let models = Models::new(&config, Device::Cpu);
    let frames = random_batch(&config, 2).frames.select(1, 0); // [2,H,W,3]
    let (top, latent) = tch::no_grad(|| models.wm.encoder.forward(&frames));
    let out = Tensor::cat(&[top, latent], 1); // [2,D+L]
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("weights.safetensors"), models.weights_to_bytes()).unwrap();
    std::fs::write(dir.path().join("input.bin"), Vec::<u8>::try_from(frames.flatten(0, -1)).unwrap()).unwrap();
    let out: Vec<f32> = Vec::try_from(out.flatten(0, -1)).unwrap();
    std::fs::write(dir.path().join("output.bin"), bytemuck::cast_slice::<f32, u8>(&out)).unwrap();
    let status = std::process::Command::new(&python)
        .arg(root.join("scripts/check_weights.py"))
        .arg(dir.path())
        .arg("--frames")
        .arg("2")
        .output()
        .expect("python runs");
    let report = format!("{}{}", String::from_utf8_lossy(&status.stdout), String::from_utf8_lossy(&status.stderr));
    assert!(status.status.success(), "PyTorch disagrees:\n{report}");
    assert!(report.contains("max |diff|"), "{report}");
}
