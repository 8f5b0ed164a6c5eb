//! `actor dataset`: the evaluation datasets (docs/datasets.md), drawn with a random policy in 16 one-object
//! playrooms, one per shape, and written under `evaluation.dataset_dir` (or `--out`).
//!
//! # Sets
//!
//! - `id_easy/`, `id_hard/` (`evaluation.val_easy` / `val_hard` examples): what the ID world model
//!   sees, the window o_{t−1}, o_t, o_{t+1} with raw and masked a_{t−1}, a_t, all within one scene.
//!   Hard: o_t, the frame a_t was chosen on, is a play state (`n_actionable ≥ 1`); easy: the rest.
//! - `presence/`: single frames, half with the object in view (label 1), half with not a single
//!   pixel of it showing (label 0; frames with a few pixels, below `min_visible_pixels`, are left out
//!   so the label is never in doubt).
//! - `localization/`: play-state frames, label the object's pixel centroid (x, y).
//! - `recognition/`: play-state frames, label the shape id 0..16.
//!
//! Each transfer set has `train/`, `val/`, `test/` of `evaluation.transfer_train` / `transfer_val`
//! / `transfer_test` examples.
//!
//! # How examples are drawn
//!
//! Every set takes an even share from each of the 16 shapes. Each shape's playroom (seeded from
//! `evaluation.dataset_seed` and the shape) runs episodes of `evaluation.dataset_episode_steps`
//! random-policy steps (uniform over [−1, 1]^8), each opened by a playroom reset. A random policy
//! rarely comes within δ of the object, so while a play-state set (hard, localisation,
//! recognition) is owed, every other episode starts with the agent put 0.9 m to 0.9·δ from the
//! object and facing it (±20°); from there, too, only the random policy acts. Easy and presence
//! examples come from plain starts only. A set takes at most one example per
//! `evaluation.dataset_stride` steps of an episode. Transfer splits are cut per shape in drawing
//! order (train, then val, then test, so they share few scenes); every set and split is then
//! shuffled with a seeded permutation. Same seed and config on the same machine: identical bytes.
//!
//! # Format
//!
//! `manifest.json` ([`protocol::dataset::Manifest`]: profile, image size, action_dim, count, seed,
//! split sizes, what each file holds) and raw little-endian arrays without headers:
//! `frames.u8` [N,F,H,W,3] (F = 3 for ID sets, 1 for transfer sets), `actions.f32` and
//! `masked_actions.f32` [N,2,A] (ID sets), `truth.pod` [N,F] of `protocol::GroundTruth` as its
//! `#[repr(C)]` bytes, `scenes.u64` [N,F], and the labels `labels.u32` [N] (presence,
//! recognition) or `labels.f32` [N,2] (localisation). Transfer sets keep the arrays in one
//! subdirectory per split. Readers: [`protocol::dataset::IdSet::load`],
//! [`protocol::dataset::TransferSet::load`]. See also docs/datasets.md.

mod collector;
mod example;
mod rollout;
mod writer;

#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use protocol::{Config, ConfigArgs};

pub use collector::{Collected, Collector};
pub use example::{Acted, Frame, IdExample, Window};
pub use rollout::Rollout;

use crate::playroom::{N_SHAPES, SHAPE_NAMES};

/// Options of `actor dataset`.
#[derive(Debug, Clone, clap::Args)]
pub struct DatasetArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Output folder (default: evaluation.dataset_dir); each set goes into a subfolder.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Playrooms run at once (one per thread); the bytes do not depend on it.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

/// Entry point of `actor dataset`.
pub fn dataset(args: &DatasetArgs) -> anyhow::Result<()> {
    let config = args.config.load()?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from(&config.evaluation.dataset_dir));
    let started = Instant::now();
    generate(&config, &out, args.threads)?;
    println!("wrote the evaluation datasets to {} in {:.1} s", out.display(), started.elapsed().as_secs_f64());
    Ok(())
}

/// Draw every set and write it under `out`.
pub fn generate(config: &Config, out: &Path, threads: usize) -> anyhow::Result<()> {
    let threads = threads.clamp(1, N_SHAPES);
    let owed: usize = (0..N_SHAPES).map(|s| Collector::new(&config.evaluation, s).remaining()).sum();
    let progress = protocol::progress::Progress::new("datasets", owed as u64, "examples");
    let shapes: Vec<Collected> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|w| {
                let progress = progress.clone();
                scope.spawn(move || {
                    (w..N_SHAPES)
                        .step_by(threads)
                        .map(|s| Ok((s, collect_shape(config, s, &progress)?)))
                        .collect::<anyhow::Result<Vec<_>>>()
                })
            })
            .collect();
        let mut all: Vec<(usize, Collected)> = Vec::with_capacity(N_SHAPES);
        for worker in workers {
            all.extend(worker.join().expect("a dataset worker panicked")?);
        }
        all.sort_by_key(|(s, _)| *s);
        anyhow::Ok(all.into_iter().map(|(_, c)| c).collect())
    })?;
    progress.finish();
    writer::write_sets(config, out, &shapes).with_context(|| format!("writing datasets to {}", out.display()))
}

/// Seed of shape `shape`'s playroom.
fn shape_seed(seed: u64, shape: usize) -> u64 {
    seed ^ (shape as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// Run shape `shape`'s playroom until it has given every set its share.
fn collect_shape(config: &Config, shape: usize, progress: &protocol::progress::Progress) -> anyhow::Result<Collected> {
    let mut cfg = config.playroom.clone();
    cfg.n_objects = 1;
    let e = &config.evaluation;
    let mut rollout =
        Rollout::new(&cfg, shape_seed(e.dataset_seed, shape), shape).with_context(|| format!("building the playroom of shape {shape}"))?;
    let mut collector = Collector::new(e, shape);
    let owed = collector.remaining();
    // A generous bound, so a playroom that cannot reach a set fails instead of running forever.
    let max_steps = 20_000 + 2_000 * owed as u64;
    let (mut steps, mut episode, mut window) = (0u64, 0u64, Window::default());
    while !collector.done() {
        let owed_before = collector.remaining();
        let near = collector.wants_near(episode);
        collector.start_episode();
        let first = rollout.start_episode(near);
        collector.offer(0, near, &first, None);
        window.restart(first);
        for step in 1..=e.dataset_episode_steps {
            let (acted, next) = rollout.step();
            steps += 1;
            let Some(frame) = next else { break };
            window.push(acted, frame.clone());
            collector.offer(step, near, &frame, window.example());
            if collector.done() {
                break;
            }
        }
        episode += 1;
        progress.inc((owed_before - collector.remaining()) as u64);
        anyhow::ensure!(
            steps <= max_steps,
            "shape {shape} ({}): {} of {owed} examples still owed after {steps} steps",
            SHAPE_NAMES[shape],
            collector.remaining()
        );
    }
    tracing::info!(shape, name = SHAPE_NAMES[shape], steps, episodes = episode, examples = owed, "dataset: shape done");
    Ok(collector.collected)
}
