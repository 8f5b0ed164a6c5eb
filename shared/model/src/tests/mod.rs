//! Tests of the models at the smoke profile (32×32 frames, a tiny encoder).

mod losses;
mod policy;
mod training;
mod weights;

use tch::{Device, Kind, Tensor};

use super::Batch;
use protocol::config::{Config, Variant};

/// tch's CPU generator is one per process and the test harness runs tests on many threads, so
/// every test that draws random numbers holds this lock; seeded tests would not repeat otherwise.
pub(super) fn rng_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

pub(super) fn smoke(variant: Variant) -> Config {
    let mut config = protocol::testing::smoke(&[]);
    config.model.variant = variant;
    config
}

/// A random batch of `b` slices for `config`, from tch's RNG. About a third of the masked action
/// entries are zeroed, as empty slots would be.
pub(super) fn random_batch(config: &Config, b: i64) -> Batch {
    let (h, w) = (config.playroom.image_height as i64, config.playroom.image_width as i64);
    let a = config.action_dim() as i64;
    let t = config.policy.horizon as i64;
    let actions = Tensor::rand([b, 2, a], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
    let keep = Tensor::rand([b, 2, a], (Kind::Float, Device::Cpu)).gt(0.33).to_kind(Kind::Float);
    Batch {
        frames: Tensor::randint(256, [b, 3, h, w, 3], (Kind::Uint8, Device::Cpu)),
        masked_actions: &actions * keep,
        actions,
        losses: Tensor::rand([b, t], (Kind::Float, Device::Cpu)) * 0.6,
    }
}

/// A deep copy of every named variable of a store group whose name starts with `prefix`.
pub(super) fn snapshot(models: &super::Models, prefix: &str) -> Vec<(String, Tensor)> {
    models.named_variables().into_iter().filter(|(n, _)| n.starts_with(prefix)).map(|(n, t)| (n, t.detach().copy())).collect()
}

pub(super) fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}
