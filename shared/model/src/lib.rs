//! The networks, in libtorch: encoders, the world model (ID, LF), the self-model, the policy, the
//! learner's update with its Adam optimiser, and their weights on the wire and on disk. Everything
//! without libtorch that the processes agree on (config, wire format, transport) is in `protocol`.
//!
//! Parameter names are paths (`wm.encoder.conv0.weight`, `lf.fc0.bias`, `sm.heads.weight`), so the
//! safetensors export (`weights.rs`) opens in PyTorch as it is.

mod encoder;
pub mod maps;
mod models;
mod optim;
mod policy;
mod self_model;
mod targets;
mod trainer;
pub mod weights;
mod world_model;

pub use encoder::{Encoder, EncoderOptions};
pub use models::{Architecture, Encoding, Models};
pub use optim::Adam;
pub use policy::{Decision, Policy, Scored, sample_boltzmann, score_candidates};
pub use self_model::SelfModel;
pub use targets::{thresh_action, thresh_loss};
pub use trainer::{Batch, BatchLosses, SkippedUpdate, TrainLosses, Trainer, all_finite};
pub use world_model::{InverseDynamics, LatentFuture, WorldModel};

/// Set libtorch's intra-op thread count for this process (actors: `policy.threads`, the learner:
/// `training.threads`) and keep freed memory in the process. Call once, early, before any tensor work.
///
/// Why the allocator: libtorch's CPU tensors come from malloc, and glibc serves every block above
/// 32 MiB with a fresh mmap and unmaps it on free, so each update page-faults its activations in
/// again (at the paper profile 40% of an update was kernel time). Serving all blocks from the heap
/// and never trimming it made one paper-profile update 1.6× faster; the cost is that the process
/// keeps its peak memory.
pub fn init_torch(threads: usize) {
    tch::set_num_threads(threads.max(1) as i32);
    keep_freed_memory();
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn keep_freed_memory() {
    unsafe extern "C" {
        fn mallopt(param: i32, value: i32) -> i32;
    }
    const M_TRIM_THRESHOLD: i32 = -1;
    const M_MMAP_MAX: i32 = -4;
    // SAFETY: mallopt only changes glibc malloc tuning parameters; it is safe to call at any time.
    unsafe {
        mallopt(M_MMAP_MAX, 0);
        mallopt(M_TRIM_THRESHOLD, i32::MAX);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn keep_freed_memory() {}

/// Parse a config device name: `cpu`, `cuda` (device 0) or `cuda:N`.
pub fn device(name: &str) -> tch::Device {
    match name {
        "cpu" => tch::Device::Cpu,
        "cuda" => tch::Device::Cuda(0),
        other => match other.strip_prefix("cuda:").and_then(|n| n.parse::<usize>().ok()) {
            Some(n) => tch::Device::Cuda(n),
            // Config validation rejects anything else before a model is built.
            None => panic!("unknown device `{other}`; expected cpu, cuda or cuda:N"),
        },
    }
}

#[cfg(test)]
mod tests;
