//! `actor snapshot`: run a random policy for a few steps and write every frame as a PNG plus the
//! actions and ground truth as JSON, to look at what the agent sees.

use std::path::{Path, PathBuf};

use anyhow::Context;
use protocol::{ConfigArgs, GroundTruth};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::playroom::Playroom;

/// Options of `actor snapshot`.
#[derive(Debug, Clone, clap::Args)]
pub struct SnapshotArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Seed of the playroom (and of the random policy).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Steps to run; one frame is written per step.
    #[arg(long, default_value_t = 32)]
    pub steps: usize,
    /// Output folder (created).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// One line of `ground_truth.json`: frame `step` (`frame_{step:05}.png`), the action chosen on it,
/// the masked action that step produced, and the frame's ground truth.
#[derive(Debug, serde::Serialize)]
struct Entry {
    step: usize,
    scene_id: u64,
    action: Vec<f32>,
    masked_action: Vec<f32>,
    ground_truth: GroundTruth,
}

/// Entry point of `actor snapshot`.
pub fn snapshot(args: &SnapshotArgs) -> anyhow::Result<()> {
    let config = args.config.load()?;
    let mut playroom = Playroom::new(&config.playroom, args.seed, None).context("building the playroom")?;
    tracing::info!(adapter = %playroom.adapter_name(), "snapshot");
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    // A separate stream from the playroom's, so the policy does not shift the scene draws.
    let mut policy = ChaCha8Rng::seed_from_u64(args.seed ^ 0x5eed_0fa0_11c7);
    let mut entries = Vec::with_capacity(args.steps);
    for step in 0..args.steps {
        let path = args.out.join(format!("frame_{step:05}.png"));
        save_rgb(&path, playroom.frame(), config.playroom.image_width, config.playroom.image_height)?;
        let (scene_id, ground_truth) = (playroom.scene_id(), *playroom.ground_truth());
        let action: Vec<f32> = (0..playroom.action_dim()).map(|_| policy.random_range(-1.0..=1.0)).collect();
        let result = playroom.step(&action);
        entries.push(Entry { step, scene_id, action, masked_action: result.masked_action, ground_truth });
    }
    let json = args.out.join("ground_truth.json");
    let text = serde_json::to_string_pretty(&entries)?;
    std::fs::write(&json, text).with_context(|| format!("writing {}", json.display()))?;
    println!("wrote {} frames and {} to {}", args.steps, json.display(), args.out.display());
    Ok(())
}

/// Write an RGB u8 image as PNG.
pub fn save_rgb(path: &Path, rgb: &[u8], width: u32, height: u32) -> anyhow::Result<()> {
    let image = image::RgbImage::from_raw(width, height, rgb.to_vec()).context("frame size mismatch")?;
    image.save(path).with_context(|| format!("writing {}", path.display()))
}
