//! Targets and losses against values computed by hand, and the actor's per-step loss against the
//! learner's batch loss on the same window.

use tch::{Device, Kind, Tensor};

use super::{max_abs_diff, random_batch, smoke};
use crate::encoder::EncoderOptions;
use crate::{InverseDynamics, LatentFuture, Models, SelfModel, thresh_action, thresh_loss};
use protocol::config::{Fusion, LossScale, Variant};

fn i64s(t: &Tensor) -> Vec<i64> {
    Vec::<i64>::try_from(t.flatten(0, -1)).unwrap()
}

fn f64s(t: &Tensor) -> Vec<f64> {
    Vec::<f64>::try_from(t.to_kind(Kind::Double).flatten(0, -1)).unwrap()
}

/// −log softmax(logits)[class], by hand.
fn nll(logits: &[f64], class: usize) -> f64 {
    logits.iter().map(|l| l.exp()).sum::<f64>().ln() - logits[class]
}

#[test]
fn actions_threshold_at_plus_minus_a_tenth() {
    let _rng = super::rng_lock();
    let a = Tensor::from_slice(&[-0.1f32, 0.1, 0.100_000_1, -0.100_000_1, 0.0, -1.0, 1.0, 0.099_999_9]);
    assert_eq!(i64s(&thresh_action(&a)), [0, 1, 2, 0, 1, 0, 2, 1]);
}

#[test]
fn losses_threshold_strictly_above_each_bin() {
    let _rng = super::rng_lock();
    let l = Tensor::from_slice(&[0.28f32, 0.280_000_1, 0.44, 0.5, 0.0, 0.279_999_9]);
    assert_eq!(i64s(&thresh_loss(&l, &[0.28, 0.44])), [0, 1, 1, 2, 0, 0]);
    assert_eq!(i64s(&thresh_loss(&l, &[])), [0; 6]);
}

#[test]
fn batch_median_bins_follow_the_loss_scale() {
    let _rng = super::rng_lock();
    tch::manual_seed(3);
    let mut config = smoke(Variant::LfSp);
    config.policy.loss_bins = vec![1.5, 3.0];
    config.policy.loss_scale = LossScale::BatchMedian;
    let relative = Models::new(&config, Device::Cpu);
    let l = Tensor::from_slice(&[0.5f32, 0.1, 0.3, 0.2, 0.4]).view([1, 5]);
    let bins = relative.bins_for(&l);
    assert!((bins[0] - 0.45).abs() < 1e-6 && (bins[1] - 0.9).abs() < 1e-6, "C × median 0.3: {bins:?}");

    // The same batch with every recorded loss a hundredth: the self-model's targets, and so its
    // loss, are unchanged with batch_median bins and all "low" with absolute ones.
    let batch = random_batch(&config, 6);
    let small = crate::Batch {
        frames: batch.frames.shallow_clone(),
        actions: batch.actions.shallow_clone(),
        masked_actions: batch.masked_actions.shallow_clone(),
        losses: &batch.losses * 0.01,
    };
    let (a, b) = (relative.batch_losses(&batch).sm, relative.batch_losses(&small).sm);
    assert!(max_abs_diff(&a, &b) < 1e-6, "batch_median: L_Λ changed with the loss scale");
    config.policy.loss_bins = vec![0.3, 0.45];
    config.policy.loss_scale = LossScale::Absolute;
    let absolute = Models::new(&config, Device::Cpu);
    assert_eq!(absolute.bins_for(&l), vec![0.3, 0.45]);
    let targets = |batch: &crate::Batch| i64s(&thresh_loss(&batch.losses, &absolute.bins_for(&batch.losses)));
    assert!(targets(&batch).iter().any(|&c| c > 0), "some of the batch's losses are above 0.3");
    assert!(targets(&small).iter().all(|&c| c == 0), "a hundredth of them are all below it");
}

#[test]
fn id_loss_is_the_mean_cross_entropy_over_action_dimensions() {
    let _rng = super::rng_lock();
    // One example, two dimensions: a = (−0.5, 0.5) → classes (0, 2).
    let rows = [[1.0, 2.0, 3.0], [0.5, -1.0, 0.25]];
    let logits = Tensor::from_slice(&[1.0f32, 2.0, 3.0, 0.5, -1.0, 0.25]).view([1, 2, 3]);
    let action = Tensor::from_slice(&[-0.5f32, 0.5]).view([1, 2]);
    let expected = (nll(&rows[0], 0) + nll(&rows[1], 2)) / 2.0;
    let got = InverseDynamics::loss(&logits, &action).double_value(&[0]);
    assert!((got - expected).abs() < 1e-6, "L_ID {got}, by hand {expected}");
}

#[test]
fn lf_loss_is_the_mean_squared_error_per_example() {
    let _rng = super::rng_lock();
    let prediction = Tensor::from_slice(&[1.0f32, 2.0, 0.0, 0.0]).view([2, 2]);
    let target = Tensor::from_slice(&[0.0f32, 0.0, 3.0, 4.0]).view([2, 2]);
    let got = f64s(&LatentFuture::loss(&prediction, &target));
    assert_eq!(got, [2.5, 12.5]);
}

#[test]
fn sm_loss_is_the_mean_cross_entropy_over_heads_of_the_loss_bins() {
    let _rng = super::rng_lock();
    // T = 2 heads, C = {0.28} → 2 bins; recorded losses 0.1 (bin 0) and 0.5 (bin 1).
    let rows = [[0.3, -0.2], [1.5, 0.5]];
    let logits = Tensor::from_slice(&[0.3f32, -0.2, 1.5, 0.5]).view([1, 2, 2]);
    let losses = Tensor::from_slice(&[0.1f32, 0.5]).view([1, 2]);
    let expected = (nll(&rows[0], 0) + nll(&rows[1], 1)) / 2.0;
    let got = SelfModel::loss(&logits, &losses, &[0.28]).double_value(&[0]);
    assert!((got - expected).abs() < 1e-6, "L_Λ {got}, by hand {expected}");
}

#[test]
fn score_is_the_expected_bin_index_summed_over_heads() {
    let _rng = super::rng_lock();
    // One candidate, T = 2, three bins.
    let rows: [[f64; 3]; 2] = [[0.0, 1.0, 2.0], [2.0, 0.0, -1.0]];
    let logits = Tensor::from_slice(&[0.0f32, 1.0, 2.0, 2.0, 0.0, -1.0]).view([1, 2, 3]);
    let expected: f64 = rows
        .iter()
        .map(|r| {
            let z: f64 = r.iter().map(|l| l.exp()).sum();
            r.iter().enumerate().map(|(c, l)| c as f64 * l.exp() / z).sum::<f64>()
        })
        .sum();
    let got = SelfModel::score(&logits).double_value(&[0]);
    assert!((got - expected).abs() < 1e-6, "σ {got}, by hand {expected}");
}

/// l_s from the actor's encodings equals the learner's per-example loss on the window
/// (o_{s−2}, o_{s−1}, o_s; a_{s−2}, a_{s−1}), for the ID and the LF world model, late and early
/// fusion.
#[test]
fn step_loss_equals_the_batch_loss_of_the_same_window() {
    let _rng = super::rng_lock();
    for (variant, fusion) in [Variant::IdSp, Variant::LfSp].into_iter().flat_map(|v| [(v, Fusion::Late), (v, Fusion::Early)]) {
        tch::manual_seed(3);
        let mut config = smoke(variant);
        config.model.id_fusion = fusion;
        let models = Models::new(&config, Device::Cpu);
        let batch = random_batch(&config, 1);
        let codes: Vec<_> = (0..3).map(|i| models.encode(&batch.frames.select(1, i))).collect();
        let row = |t: &Tensor, i: i64| Vec::<f32>::try_from(t.select(1, i).flatten(0, -1)).unwrap();
        let m = [row(&batch.masked_actions, 0), row(&batch.masked_actions, 1)];
        let step = models.step_loss([&codes[0], &codes[1], &codes[2]], [&m[0], &m[1]]);
        let losses = tch::no_grad(|| models.batch_losses(&batch));
        let expected = match variant {
            Variant::LfSp => losses.lf.expect("LF-SP has L_LF").double_value(&[0]),
            _ => losses.id.double_value(&[0]),
        };
        assert!((step as f64 - expected).abs() < 1e-5, "{variant} {fusion:?}: step loss {step}, batch loss {expected}");
        assert!(step > 0.0);
    }
}

#[test]
fn encoder_gives_every_layer_and_its_top_size_fits_every_profile_image() {
    let _rng = super::rng_lock();
    tch::manual_seed(0);
    // (h, w, max_pools, top): a cap of 4 pools keeps a 4×4 map of 64×64 frames.
    for (h, w, pools, top) in [(32, 32, None, 8), (64, 64, None, 8), (128, 170, None, 8 * 2 * 3), (64, 64, Some(4), 8 * 4 * 4)] {
        let vs = tch::nn::VarStore::new(Device::Cpu);
        let channels = [2, 2, 2, 2, 4, 4, 4, 4, 8, 8, 8, 8];
        let encoder = crate::Encoder::new(vs.root(), &channels, 5, h, w, EncoderOptions { max_pools: pools, ..Default::default() });
        assert_eq!(encoder.top_dim(), top, "{h}×{w}");
        let frames = Tensor::randint(256, [2, h, w, 3], (Kind::Uint8, Device::Cpu));
        let layers = encoder.forward_all(&frames);
        assert_eq!(layers.len(), 13);
        assert_eq!(layers[11].flatten(1, -1).size(), [2, top]);
        assert_eq!(layers[12].size(), [2, 5]);
        let (t, z) = encoder.forward(&frames);
        assert_eq!(max_abs_diff(&t, &layers[11].flatten(1, -1)), 0.0);
        assert_eq!(max_abs_diff(&z, &layers[12]), 0.0);
    }
}

/// The actor encodes one frame at a time and the learner a batch; libtorch runs the two on different
/// conv kernels (a lone input's small layers on im2col over the contiguous layout, the rest on
/// oneDNN over channels-last), which must give the same latents. Frames of the cpu profile (64×64)
/// and the smoke profile's (32×32), single frames and early-fusion windows.
#[test]
fn an_encoder_gives_a_frame_the_same_latent_alone_as_in_a_batch() {
    let _rng = super::rng_lock();
    tch::manual_seed(1);
    let channels = [8, 8, 8, 8, 16, 16, 16, 16, 32, 32, 32, 32];
    for (side, frames_in) in [(64, 1), (64, 3), (32, 1), (32, 3)] {
        let vs = tch::nn::VarStore::new(Device::Cpu);
        let options = EncoderOptions { frames_in, ..Default::default() };
        let encoder = crate::Encoder::new(vs.root(), &channels, 16, side, side, options);
        let batch = Tensor::randint(256, [3, frames_in, side, side, 3], (Kind::Uint8, Device::Cpu));
        let (top, latent) = tch::no_grad(|| encoder.forward(&batch));
        for i in 0..3 {
            let (top_alone, latent_alone) = tch::no_grad(|| encoder.forward(&batch.narrow(0, i, 1)));
            let diff = max_abs_diff(&latent_alone, &latent.narrow(0, i, 1)).max(max_abs_diff(&top_alone, &top.narrow(0, i, 1)));
            assert!(diff < 1e-5, "{side}×{side}, {frames_in} frames in, row {i}: alone and in a batch differ by {diff}");
        }
    }
}

/// The encoder's input: channel 3·frame + colour of each pixel, for windows and for single frames
/// (a still window), whatever the memory layout the conv stack gets.
#[test]
fn preprocess_puts_colour_c_of_frame_f_in_channel_3f_plus_c() {
    let (n, k, h, w) = (2i64, 3i64, 5i64, 4i64);
    let value = |i: i64, f: i64, y: i64, x: i64, c: i64| (((i * 3 + f) * 3 + c) * 7 + y * 2 + x) % 256;
    let pixels = || (0..h).flat_map(|y| (0..w).map(move |x| (y, x)));
    let mut bytes = Vec::new(); // [n,k,h,w,3], row-major
    for i in 0..n {
        for f in 0..k {
            for (y, x) in pixels() {
                bytes.extend((0..3).map(|c| value(i, f, y, x, c) as u8));
            }
        }
    }
    let windows = Tensor::from_slice(&bytes).view([n, k, h, w, 3]);
    let vs = tch::nn::VarStore::new(Device::Cpu);
    let encoder = crate::Encoder::new(vs.root(), &[4, 4], 8, h, w, EncoderOptions { frames_in: k, ..Default::default() });
    let x = encoder.preprocess(&windows);
    let still = encoder.preprocess(&windows.select(1, 1)); // frame 1 alone, as a still window
    assert_eq!(x.size(), [n, 3 * k, h, w]);
    for i in 0..n {
        for f in 0..k {
            for (y, xx) in pixels() {
                for c in 0..3 {
                    let got = x.double_value(&[i, 3 * f + c, y, xx]) * 255.0;
                    assert!((got - value(i, f, y, xx, c) as f64).abs() < 1e-3, "window {i}, frame {f}, ({y},{xx}), colour {c}: {got}");
                    let got = still.double_value(&[i, 3 * f + c, y, xx]) * 255.0;
                    assert!((got - value(i, 1, y, xx, c) as f64).abs() < 1e-3, "still window {i}, ({y},{xx}), colour {c}: {got}");
                }
            }
        }
    }
}

/// Without autograd the encoder pools with three `maximum`s; that must be libtorch's pool bit for
/// bit, ties (ReLU's zeros) included and NaN where it has NaN, in both layouts, with libtorch's own
/// pool on odd sides and small maps. Under autograd it stays libtorch's pool: a tie's gradient goes
/// to one input.
#[test]
fn the_encoders_pool_is_libtorchs_bit_for_bit_and_its_gradient_under_autograd() {
    let _rng = super::rng_lock();
    tch::manual_seed(2);
    // Bits, with every NaN as one pattern (which NaN a max returns is the vector unit's choice).
    let bits = |t: &Tensor| {
        let values = Vec::<f32>::try_from(t.contiguous().flatten(0, -1)).unwrap();
        values.iter().map(|v| if v.is_nan() { f32::NAN.to_bits() } else { v.to_bits() }).collect::<Vec<_>>()
    };
    let stock = |x: &Tensor| x.max_pool2d([2, 2], [2, 2], [0, 0], [1, 1], true);
    for size in [[1, 8, 64, 64], [3, 16, 32, 32], [2, 8, 16, 16], [1, 4, 17, 16], [1, 16, 8, 8]] {
        let x = Tensor::randn(size, (Kind::Float, Device::Cpu)).relu(); // about half zeros: ties
        let _ = x.narrow(1, 0, 1).narrow(2, 2, 1).narrow(3, 3, 1).fill_(f64::NAN);
        let channels_last = x.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2]);
        for x in [&x, &channels_last] {
            let pooled = tch::no_grad(|| crate::encoder::max_pool_2x2(x));
            assert_eq!(pooled.size(), stock(x).size(), "{size:?}");
            assert!(bits(&pooled) == bits(&stock(x)), "{size:?}: the pool differs from libtorch's");
        }
    }
    let zeros = Tensor::zeros([1, 2, 16, 16], (Kind::Float, Device::Cpu)).set_requires_grad(true);
    crate::encoder::max_pool_2x2(&zeros).sum(Kind::Float).backward();
    let grad = zeros.grad();
    assert_eq!(grad.max().double_value(&[]), 1.0, "each window's gradient goes to one input");
    assert_eq!(grad.sum(Kind::Float).double_value(&[]), 2.0 * 8.0 * 8.0);
}

/// Early fusion compares frames: the ID logits change when the window's frames are reordered,
/// and a single frame enters as a still window (the same as passing it three times).
#[test]
fn early_fusion_sees_the_window_and_single_frames_as_still_windows() {
    let _rng = super::rng_lock();
    tch::manual_seed(5);
    let mut config = smoke(Variant::IdSp);
    config.model.id_fusion = Fusion::Early;
    let models = Models::new(&config, Device::Cpu);
    let batch = random_batch(&config, 2);
    let a_prev = batch.masked_actions.select(1, 0);
    let (forward, _) = tch::no_grad(|| models.wm.id_forward(&batch.frames, &a_prev, false));
    let reversed = batch.frames.flip([1]);
    let (backward, _) = tch::no_grad(|| models.wm.id_forward(&reversed, &a_prev, false));
    assert!(max_abs_diff(&forward, &backward) > 1e-6, "frame order must matter");
    let frame = batch.frames.select(1, 0); // [B,H,W,3]
    let still = frame.unsqueeze(1).repeat([1, 3, 1, 1, 1]); // [B,3,H,W,3]
    let (single, _) = tch::no_grad(|| models.wm.encoder.forward(&frame));
    let (stacked, _) = tch::no_grad(|| models.wm.encoder.forward(&still));
    assert!(single.equal(&stacked));
    assert!(models.encode(&frame).wm.is_none(), "early fusion has no per-frame ID latent");
}
