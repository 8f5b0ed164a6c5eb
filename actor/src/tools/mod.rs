//! Tools for people: look at the playroom (`snapshot`, `shapes`), at what a trained agent expects
//! (`selfpred`, `score`) and does (`replay`), and time it (`bench`); `canvas` draws for them.

pub mod bench;
pub mod canvas;
pub mod replay;
pub mod score;
pub mod selfpred;
pub mod shapes;
pub mod snapshot;
pub mod step_bench;

/// A trained agent's models, for the tools that act with one (`selfpred`, `replay`): one libtorch
/// thread, tch seeded with `seed` (the policy's draws), the weights loaded all or nothing.
pub fn trained_models(config: &protocol::Config, weights: &std::path::Path, seed: u64) -> anyhow::Result<model::Models> {
    use anyhow::Context;
    model::init_torch(1);
    tch::manual_seed(seed as i64);
    let mut models = model::Models::new(config, tch::Device::Cpu);
    let bytes = std::fs::read(weights).with_context(|| format!("reading {}", weights.display()))?;
    models.load_weights(&bytes).with_context(|| format!("loading {}", weights.display()))?;
    Ok(models)
}
