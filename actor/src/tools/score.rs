//! `actor score`: σ of given candidate actions in one state, as the curious policy scores them —
//! so another implementation of the policy (the Python agent of `playroom.agent`) can be checked
//! against ours on the same frames and candidates.

use std::path::PathBuf;

use anyhow::{Context, Result};
use model::score_candidates;
use protocol::ConfigArgs;
use tch::Tensor;

/// Options of `actor score`.
#[derive(Debug, Clone, clap::Args)]
pub struct ScoreArgs {
    /// The trained run's config (its DIR/config.toml).
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Weights (`learner export --run-dir DIR` writes DIR/weights.safetensors).
    #[arg(long, value_name = "FILE")]
    pub weights: PathBuf,
    /// The state: o_{t−1} then o_t, u8 RGB, 2 × height × width × 3 bytes.
    #[arg(long, value_name = "FILE")]
    pub frames: PathBuf,
    /// Candidate actions, K × action_dim little-endian f32.
    #[arg(long, value_name = "FILE")]
    pub candidates: PathBuf,
    /// Where σ of each candidate goes, K little-endian f32.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// Entry point of `actor score`.
pub fn score(args: &ScoreArgs) -> Result<()> {
    let config = args.config.load()?;
    let models = super::trained_models(&config, &args.weights, 0)?;
    let (h, w, a) = (config.playroom.image_height as i64, config.playroom.image_width as i64, config.action_dim() as i64);
    let frames = std::fs::read(&args.frames).with_context(|| format!("reading {}", args.frames.display()))?;
    anyhow::ensure!(
        frames.len() as i64 == 2 * h * w * 3,
        "{}: {} bytes, expected 2 frames of {h}x{w}x3",
        args.frames.display(),
        frames.len()
    );
    let raw = std::fs::read(&args.candidates).with_context(|| format!("reading {}", args.candidates.display()))?;
    anyhow::ensure!(!raw.is_empty() && raw.len() as i64 % (4 * a) == 0, "{}: not K x {a} f32", args.candidates.display());
    let values: Vec<f32> = raw.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    let candidates = Tensor::from_slice(&values).view([-1, a]); // [K,A]
    let frame = |i: usize| Tensor::from_slice(&frames[i * (h * w * 3) as usize..(i + 1) * (h * w * 3) as usize]).view([1, h, w, 3]);
    let (prev, cur) = (models.encode(&frame(0)), models.encode(&frame(1)));
    let sigma = Vec::<f32>::try_from(score_candidates(&models, &prev, &cur, &candidates)).context("σ as f32")?; // [K]
    let bytes: Vec<u8> = sigma.iter().flat_map(|s| s.to_le_bytes()).collect();
    std::fs::write(&args.out, bytes).with_context(|| format!("writing {}", args.out.display()))
}
