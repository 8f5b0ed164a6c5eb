//! Probe features: every layer of both encoders (the WM's and the SM's), each conv map average-pooled
//! to at most `evaluation.probe_pool`² cells and flattened, plus the FC latent (the pooling is
//! ours; the paper does not say how it fed large conv layers).

use model::Models;
use tch::{Kind, Tensor};

/// Above this many dimensions a layer is pooled further: the solver's cost grows with D, and the
/// paper-profile maps would otherwise give 96·4·4 = 1536 but the first layers of a wide encoder more.
pub const MAX_DIM: i64 = 4096;

/// One probed layer and how it is reduced.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Layer {
    /// `wm.conv0` … `wm.conv11`, `wm.fc`, then the same for `sm`.
    pub name: String,
    /// Channels and spatial size of the activation map; (latent_dim, 1, 1) for the FC layer.
    pub channels: i64,
    pub map: [i64; 2],
    /// Cells after average pooling (equal to `map` for the FC layer).
    pub pooled: [i64; 2],
    /// Pooled further than `probe_pool` to stay under `MAX_DIM`.
    pub pooled_further: bool,
    pub dim: i64,
}

/// The pooled grid for a C×h×w map: at most `pool` per side, then smaller until C·h'·w' ≤ MAX_DIM.
fn pooled_size(channels: i64, map: [i64; 2], pool: i64) -> ([i64; 2], bool) {
    let mut cells = [map[0].min(pool), map[1].min(pool)];
    let mut further = false;
    while channels * cells[0] * cells[1] > MAX_DIM && (cells[0] > 1 || cells[1] > 1) {
        cells = [(cells[0] - 1).max(1), (cells[1] - 1).max(1)];
        further = true;
    }
    (cells, further)
}

/// The layers of both encoders, with shapes read off one black frame.
pub fn layers(models: &Models, pool: usize) -> Vec<Layer> {
    let a = &models.architecture;
    let frame = Tensor::zeros([1, a.image_height, a.image_width, 3], (Kind::Uint8, models.device()));
    let mut out = Vec::new();
    for (prefix, encoder) in [("wm", &models.wm.encoder), ("sm", &models.sm.encoder)] {
        let maps = tch::no_grad(|| encoder.forward_all(&frame));
        let last = maps.len() - 1;
        for (i, t) in maps.iter().enumerate() {
            let size = t.size();
            let layer = if i == last {
                Layer { name: format!("{prefix}.fc"), channels: size[1], map: [1, 1], pooled: [1, 1], pooled_further: false, dim: size[1] }
            } else {
                let (channels, map) = (size[1], [size[2], size[3]]);
                let (pooled, pooled_further) = pooled_size(channels, map, pool as i64);
                let dim = channels * pooled[0] * pooled[1];
                Layer { name: format!("{prefix}.conv{i}"), channels, map, pooled, pooled_further, dim }
            };
            out.push(layer);
        }
    }
    out
}

/// Features of `frames` ([N,H,W,3] u8, host memory) for every layer in `layers` order: one f32
/// tensor [N, dim] per layer, on the models' device. Encodes `batch` frames at a time, without autograd.
pub fn extract(models: &Models, layers: &[Layer], frames: &Tensor, batch: i64) -> Vec<Tensor> {
    let n = frames.size()[0];
    let mut chunks: Vec<Vec<Tensor>> = (0..layers.len()).map(|_| Vec::new()).collect();
    tch::no_grad(|| {
        for start in (0..n).step_by(batch.max(1) as usize) {
            let b = frames.narrow(0, start, batch.min(n - start)).to_device(models.device()); // [b,H,W,3]
            let maps = models.wm.encoder.forward_all(&b).into_iter().chain(models.sm.encoder.forward_all(&b));
            for ((map, layer), out) in maps.zip(layers).zip(chunks.iter_mut()) {
                let flat = if map.dim() == 4 {
                    map.adaptive_avg_pool2d(layer.pooled).flatten(1, -1) // [b,C·h'·w']
                } else {
                    map // [b,latent]
                };
                out.push(flat.to_kind(Kind::Float));
            }
        }
    });
    chunks
        .into_iter()
        .map(|c| if c.is_empty() { Tensor::zeros([0, 0], (Kind::Float, models.device())) } else { Tensor::cat(&c, 0) })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::Config;

    fn smoke() -> Config {
        protocol::testing::smoke(&[])
    }

    #[test]
    fn every_layer_of_both_encoders_has_its_pooled_size() {
        let config = smoke();
        tch::manual_seed(0);
        let models = Models::new(&config, tch::Device::Cpu);
        let layers = layers(&models, config.evaluation.probe_pool);
        let channels = &config.model.encoder_channels;
        assert_eq!(layers.len(), 2 * (channels.len() + 1));
        assert_eq!(layers[0].name, "wm.conv0");
        assert_eq!(layers[12].name, "wm.fc");
        assert_eq!(layers[13].name, "sm.conv0");
        assert_eq!(layers[25].name, "sm.fc");
        // 32×32 frames; a pool after every other layer: 32,16,16,8,8,4,4,2,2,1,1 → sides per layer.
        let sides = [32, 16, 16, 8, 8, 4, 4, 2, 2, 1, 1, 1];
        let pool = config.evaluation.probe_pool as i64;
        for half in [0, 13] {
            for (i, &side) in sides.iter().enumerate() {
                let l = &layers[half + i];
                assert_eq!(l.map, [side, side], "{}", l.name);
                assert_eq!(l.pooled, [side.min(pool); 2], "{}", l.name);
                assert_eq!(l.dim, channels[i] * side.min(pool).pow(2), "{}", l.name);
            }
            assert_eq!(layers[half + 12].dim, config.model.latent_dim);
        }

        // The extracted features have exactly those widths, one row per frame.
        let frames = Tensor::randint(256, [5, 32, 32, 3], (Kind::Uint8, tch::Device::Cpu));
        let features = extract(&models, &layers, &frames, 2);
        for (f, l) in features.iter().zip(&layers) {
            assert_eq!(f.size(), [5, l.dim], "{}", l.name);
            assert_eq!(f.kind(), Kind::Float);
        }
        // Batching does not change them.
        let whole = extract(&models, &layers, &frames, 5);
        for (a, b) in features.iter().zip(&whole) {
            assert!((a - b).abs().max().double_value(&[]) < 1e-5);
        }
    }

    #[test]
    fn wide_maps_are_pooled_below_the_cap() {
        assert_eq!(pooled_size(96, [32, 40], 4), ([4, 4], false));
        let (cells, further) = pooled_size(512, [16, 16], 4);
        assert!(further && 512 * cells[0] * cells[1] <= MAX_DIM, "{cells:?}");
        assert_eq!(pooled_size(8, [2, 3], 4), ([2, 3], false));
    }
}
