//! `actor replay`: a video of a trained agent acting with its own policy in a seeded room — its
//! camera (scaled up, crisp) beside a plan of the room, and a caption with the play state and σ of
//! the action it chose — as an animated GIF. `learner campaign` makes one per trained agent and
//! the report links them, so a reader sees whether an agent seeks objects or wanders.

use std::collections::VecDeque;
use std::path::PathBuf;

use anyhow::{Context, Result};
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbImage};
use model::{Encoding, Policy};
use plotters::prelude::*;
use protocol::ConfigArgs;
use tch::Tensor;

use super::canvas::{self, PlanView};
use crate::playroom::Playroom;

/// Options of `actor replay`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The trained run's config (its DIR/config.toml).
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Weights to act with (`learner export --run-dir DIR` writes DIR/weights.safetensors).
    #[arg(long, value_name = "FILE")]
    pub weights: PathBuf,
    /// Env steps to act.
    #[arg(long, default_value_t = 300)]
    pub steps: usize,
    /// Keep one frame in this many (the video plays at the room's own speed either way).
    #[arg(long, default_value_t = 3)]
    pub every: usize,
    /// Playroom seed (which scene the agent starts in; the same seed gives the same video).
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// The GIF to write.
    #[arg(long, value_name = "FILE.gif")]
    pub out: PathBuf,
    /// What the caption calls the weights, e.g. `ID-SP-s1, update 15000` (default: their file name).
    #[arg(long)]
    pub label: Option<String>,
}

/// Each frame's pixels: the camera at 3× and a plan of the same side, over a two-line caption.
const SCALE_MIN_SIDE: u32 = 192;
const CAPTION: u32 = 40;

/// Entry point of `actor replay`. Prints the play-state share of the rollout.
pub fn replay(args: &ReplayArgs) -> Result<()> {
    anyhow::ensure!(args.steps > 0 && args.every > 0, "--steps and --every must be positive");
    anyhow::ensure!(args.out.extension().is_some_and(|e| e == "gif"), "--out must name a .gif file, got {}", args.out.display());
    let config = args.config.load()?;
    canvas::register_font()?;
    let models = super::trained_models(&config, &args.weights, args.seed)?;
    let label =
        args.label.clone().unwrap_or_else(|| args.weights.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned()));
    let policy = Policy::new(&config);
    let p = &config.playroom;
    let mut playroom = Playroom::new(p, args.seed, None).context("building the playroom")?;
    let (h, w) = (p.image_height, p.image_width);
    let scale = SCALE_MIN_SIDE.div_ceil(h.max(w)).max(1);
    let side = (h.max(w) * scale).max(SCALE_MIN_SIDE);
    let (width, height) = (2 * side + 12, side + CAPTION);

    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    // Encoded in memory and written once, so a failed write is an error, not a truncated GIF.
    let mut bytes_out: Vec<u8> = Vec::new();
    let mut gif = GifEncoder::new_with_speed(&mut bytes_out, 10);
    gif.set_repeat(Repeat::Infinite)?;
    let delay = Delay::from_numer_denom_ms((1000.0 * p.step_seconds * args.every as f32) as u32, 1);

    let encode = |playroom: &Playroom| models.encode(&Tensor::from_slice(playroom.frame()).view([1, h as i64, w as i64, 3]));
    let (mut prev, mut cur): (Option<Encoding>, Encoding) = (None, encode(&playroom));
    let mut trail: VecDeque<[f32; 2]> = VecDeque::new();
    let sigma_max = (config.policy.horizon * config.policy.loss_bins.len()) as f64;
    let mut play_steps = 0;
    for step in 0..args.steps {
        let truth = *playroom.ground_truth();
        trail.push_back(truth.agent_position);
        if trail.len() > 300 {
            trail.pop_front();
        }
        let (action, decision) = policy.decide(&models, prev.as_ref(), &cur);
        play_steps += usize::from(truth.is_play_state());
        if step % args.every == 0 {
            let sigma = match decision {
                Some(d) => format!("σ of the action taken {:.1} of {sigma_max:.0}", d.sigma_chosen),
                None if config.model.variant.uses_self_model_policy() => "a scene's first step: a random action".into(),
                None => "random policy".into(),
            };
            let state = if truth.is_play_state() {
                "play state"
            } else if truth.n_in_view > 0 {
                "object in view"
            } else {
                "no object in view"
            };
            let title = format!("{} · {label} · step {step}", config.model.variant);
            let picture = compose(
                &playroom,
                &config.playroom,
                &truth,
                trail.make_contiguous(),
                (width, height, side, scale),
                &title,
                &format!("{state} · {sigma}"),
            )?;
            let rgba = image::DynamicImage::ImageRgb8(picture).into_rgba8();
            gif.encode_frame(Frame::from_parts(rgba, 0, 0, delay)).context("encoding a GIF frame")?;
        }
        let result = playroom.step(&action);
        if result.new_scene {
            trail.clear();
        }
        prev = if result.new_scene { None } else { Some(cur) };
        cur = encode(&playroom);
    }
    drop(gif);
    protocol::atomic::write(&args.out, &bytes_out).with_context(|| format!("writing {}", args.out.display()))?;
    println!(
        "{} steps of {} -> {} (play state {:.1}% of the steps)",
        args.steps,
        config.model.variant,
        args.out.display(),
        100.0 * play_steps as f64 / args.steps as f64
    );
    Ok(())
}

/// One frame of the video: camera | plan, caption below.
fn compose(
    playroom: &Playroom,
    room: &protocol::config::PlayroomConfig,
    truth: &protocol::GroundTruth,
    trail: &[[f32; 2]],
    (width, height, side, scale): (u32, u32, u32, u32),
    title: &str,
    caption: &str,
) -> Result<RgbImage> {
    let mut buf = vec![0u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        canvas::drawn(root.fill(&canvas::BACKGROUND))?;
        let colour = if truth.is_play_state() { canvas::PLAY } else { canvas::TEXT };
        canvas::text(&root, title, (4, side as i32 + 4), 14, canvas::TEXT)?;
        canvas::text(&root, caption, (4, side as i32 + 21), 14, colour)?;
        canvas::drawn(root.present())?;
    }
    let (h, w) = (room.image_height, room.image_width);
    canvas::blit_scaled(&mut buf, width, playroom.frame(), (h, w), scale, (0, 0));
    let plan = canvas::plan_pixels(side, room, &PlanView { truth, trail })?;
    canvas::blit_scaled(&mut buf, width, &plan, (side, side), 1, (side + 12, 0));
    RgbImage::from_raw(width, height, buf).context("an RGB buffer of the frame's size")
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::Models;

    #[test]
    fn a_replay_writes_a_gif_of_every_kept_step_and_refuses_another_extension() {
        let smoke = protocol::testing::profile_path("smoke");
        let config = protocol::testing::smoke(&[]);
        let dir = tempfile::tempdir().unwrap();
        let weights = dir.path().join("w.safetensors");
        std::fs::write(&weights, Models::new(&config, tch::Device::Cpu).weights_to_bytes()).unwrap();
        let mut args = ReplayArgs {
            config: ConfigArgs { config: smoke, sets: vec![] },
            weights,
            steps: 6,
            every: 2,
            seed: 1,
            out: dir.path().join("videos/agent.gif"),
            label: None,
        };
        replay(&args).unwrap();
        let file = std::fs::File::open(&args.out).unwrap();
        let decoder = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(file)).unwrap();
        let frames = image::AnimationDecoder::into_frames(decoder).collect_frames().unwrap();
        assert_eq!(frames.len(), 3, "steps 0, 2 and 4");
        let (w, h) = frames[0].buffer().dimensions();
        assert!(w > 2 * h - 2 * CAPTION, "camera and plan side by side: {w}×{h}");
        args.out = dir.path().join("agent.mp4");
        assert!(format!("{:#}", replay(&args).unwrap_err()).contains(".gif"));
    }
}
