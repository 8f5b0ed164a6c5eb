//! `actor selfpred`: self-prediction maps (SPEC §7, the paper's Figure 5) for a rollout of a trained
//! agent. Every step writes one PNG: the frame (a red border in a play state) beside the self-model's
//! score σ(a) — its expected loss bins summed over the horizon — for a grid of ego-motion actions
//! (forward speed down the rows, yaw rate across) and for a grid of pushes on the object in slot 0
//! (force x across, force z down; everything else zero). All maps of a rollout share one colour
//! scale, 0 to the largest σ the rollout saw (`--absolute`: to the largest possible, T·|C|), so
//! frames compare. The agent acts with its own policy meanwhile.

use std::path::PathBuf;

use anyhow::Context;
use image::{Rgb, RgbImage};
use serde::Serialize;
use shared::model::maps::SelfPredMaps;
use shared::model::{Encoding, Models, Policy};
use shared::ConfigArgs;
use tch::Tensor;

use crate::playroom::Playroom;

/// Options of `actor selfpred`.
#[derive(Debug, Clone, clap::Args)]
pub struct SelfPredArgs {
    /// The trained run's config (its DIR/config.toml).
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Weights to act and predict with (`learner export --run-dir DIR` writes DIR/weights.safetensors).
    #[arg(long, value_name = "FILE")]
    pub weights: PathBuf,
    /// Rollout length in steps.
    #[arg(long, default_value_t = 64)]
    pub steps: usize,
    /// Playroom seed (which scenes the rollout sees).
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Cells per side of each action grid.
    #[arg(long, default_value_t = 21)]
    pub grid: usize,
    /// Output folder for step_NNNN.png and maps.json.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Scale colours to the largest possible σ (T·|C|) instead of the rollout's largest.
    #[arg(long)]
    pub absolute: bool,
}

/// One step's frame and maps, kept until the colour scale is known.
struct Shot {
    frame: Vec<u8>,
    play_state: bool,
    ego: Vec<f32>,
    push: Vec<f32>,
}

/// Per-step summary written to maps.json.
#[derive(Debug, Serialize)]
struct StepMaps {
    step: usize,
    play_state: bool,
    ego_max: f32,
    ego_mean: f32,
    push_max: f32,
    push_mean: f32,
}

/// A perceptual black → purple → orange → yellow ramp for t in [0, 1].
fn colour(t: f32) -> Rgb<u8> {
    const STOPS: [[f32; 3]; 4] = [[0.0, 0.0, 0.02], [0.45, 0.1, 0.5], [0.95, 0.45, 0.1], [1.0, 1.0, 0.6]];
    let t = t.clamp(0.0, 1.0) * 3.0;
    let (i, f) = ((t as usize).min(2), t - (t as usize).min(2) as f32);
    let px = |k: usize| (255.0 * (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k]))) as u8;
    Rgb([px(0), px(1), px(2)])
}

/// Draw a g×g map of `scores` (scaled by `top`) into `canvas` at x0, cell `cell` pixels.
fn draw_map(canvas: &mut RgbImage, x0: u32, scores: &[f32], g: usize, cell: u32, top: f32) {
    for (i, &s) in scores.iter().enumerate() {
        let (r, c) = ((i / g) as u32, (i % g) as u32);
        for dy in 0..cell {
            for dx in 0..cell {
                canvas.put_pixel(x0 + c * cell + dx, r * cell + dy, colour(s / top));
            }
        }
    }
}

/// Entry point of `actor selfpred`.
pub fn selfpred(args: &SelfPredArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.grid >= 2, "--grid must be at least 2, got {}", args.grid);
    let config = args.config.load()?;
    let p = &config.playroom;
    shared::model::init_torch(1);
    tch::manual_seed(args.seed as i64);
    let mut models = Models::new(&config, tch::Device::Cpu);
    let bytes = std::fs::read(&args.weights).with_context(|| format!("reading {}", args.weights.display()))?;
    models.load_weights(&bytes).with_context(|| format!("loading {}", args.weights.display()))?;
    let policy = Policy::new(&config);
    let mut playroom = Playroom::new(p, args.seed, None).context("building the playroom")?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;

    let g = args.grid;
    let (h, w) = (p.image_height, p.image_width);
    let encode = |playroom: &Playroom| models.encode(&Tensor::from_slice(playroom.frame()).view([1, h as i64, w as i64, 3]));
    let mut prev: Option<Encoding> = None;
    let mut cur = encode(&playroom);
    let mut shots = Vec::with_capacity(args.steps);
    for _ in 0..args.steps {
        if let Some(prev) = &prev {
            let maps = SelfPredMaps::compute(&models, prev, &cur, g);
            let play_state = playroom.ground_truth().is_play_state();
            shots.push(Shot { frame: playroom.frame().to_vec(), play_state, ego: maps.ego, push: maps.push });
        }
        let action = policy.act(&models, prev.as_ref(), &cur);
        let result = playroom.step(&action);
        prev = if result.new_scene { None } else { Some(cur) };
        cur = encode(&playroom);
    }

    let absolute = (config.policy.horizon * config.policy.loss_bins.len()) as f32;
    let seen = shots.iter().flat_map(|s| s.ego.iter().chain(&s.push)).copied().fold(0.0, f32::max);
    let top = if args.absolute { absolute } else { seen.max(1e-6) };
    let scale = (256 / h.max(w)).max(1);
    let cell = (256 / g as u32).max(2);
    let side = (h * scale).max(cell * g as u32);
    let mut summary = Vec::with_capacity(shots.len());
    for (step, shot) in shots.iter().enumerate() {
        let mut canvas = RgbImage::from_pixel(w * scale + 2 * (cell * g as u32) + 16, side, Rgb([255, 255, 255]));
        for y in 0..h * scale {
            for x in 0..w * scale {
                let i = (((y / scale) * w + x / scale) * 3) as usize;
                let f = &shot.frame;
                let border = shot.play_state && (x < 3 || y < 3 || x >= w * scale - 3 || y >= h * scale - 3);
                canvas.put_pixel(x, y, if border { Rgb([220, 20, 20]) } else { Rgb([f[i], f[i + 1], f[i + 2]]) });
            }
        }
        draw_map(&mut canvas, w * scale + 8, &shot.ego, g, cell, top);
        draw_map(&mut canvas, w * scale + 16 + cell * g as u32, &shot.push, g, cell, top);
        let path = args.out.join(format!("step_{step:04}.png"));
        canvas.save(&path).with_context(|| format!("writing {}", path.display()))?;
        let stats = |v: &[f32]| (v.iter().copied().fold(0.0, f32::max), v.iter().sum::<f32>() / v.len() as f32);
        let ((ego_max, ego_mean), (push_max, push_mean)) = (stats(&shot.ego), stats(&shot.push));
        summary.push(StepMaps { step, play_state: shot.play_state, ego_max, ego_mean, push_max, push_mean });
    }
    let maps = args.out.join("maps.json");
    std::fs::write(&maps, serde_json::to_string_pretty(&summary)?).with_context(|| format!("writing {}", maps.display()))?;
    println!(
        "{} steps -> {} (frame | σ over forward speed × yaw rate | σ over force x × force z on slot 0; colour scale 0..{top:.3})",
        summary.len(),
        args.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rollout_writes_one_map_per_step_with_two_frames_and_refuses_foreign_weights() {
        let smoke = std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/smoke.toml"));
        let config = shared::Config::load(&smoke, &[]).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let weights = dir.path().join("w.safetensors");
        std::fs::write(&weights, Models::new(&config, tch::Device::Cpu).weights_to_bytes()).unwrap();
        let args = SelfPredArgs {
            config: ConfigArgs { config: smoke.clone(), sets: vec![] },
            weights: weights.clone(),
            steps: 4,
            seed: 1,
            grid: 5,
            out: dir.path().join("maps"),
            absolute: false,
        };
        selfpred(&args).unwrap();
        let maps: Vec<serde_json::Value> = serde_json::from_slice(&std::fs::read(args.out.join("maps.json")).unwrap()).unwrap();
        // The first step has no o_{t−1}, so no map; scenes are long enough not to reset here.
        assert_eq!(maps.len(), 3);
        for m in &maps {
            let step = m["step"].as_u64().unwrap();
            let png = image::open(args.out.join(format!("step_{step:04}.png"))).unwrap();
            assert!(png.width() > png.height(), "frame and two maps side by side");
            assert!(m["ego_max"].as_f64().unwrap() >= m["ego_mean"].as_f64().unwrap());
        }
        // Weights of another variant are refused, naming it.
        let other = shared::Config::load(&smoke, &["model.variant=\"LF-SP\"".into()]).unwrap();
        std::fs::write(&weights, Models::new(&other, tch::Device::Cpu).weights_to_bytes()).unwrap();
        let e = selfpred(&args).unwrap_err();
        assert!(format!("{e:#}").contains("LF-SP"), "{e:#}");
    }

    #[test]
    fn colour_ramp_runs_dark_to_bright() {
        let lum = |c: Rgb<u8>| c.0.iter().map(|&v| v as u32).sum::<u32>();
        let samples: Vec<u32> = (0..=10).map(|i| lum(colour(i as f32 / 10.0))).collect();
        assert!(samples.windows(2).all(|w| w[0] <= w[1]), "{samples:?}");
        assert_eq!(colour(-1.0), colour(0.0));
        assert_eq!(colour(2.0), colour(1.0));
    }
}
