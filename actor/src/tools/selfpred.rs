//! `actor selfpred`: self-prediction maps (the paper's Figure 5) for a rollout of a trained
//! agent. Every step writes one PNG: the frame (an orange border in a play state) beside the
//! self-model's score σ(a) — its expected loss bins summed over the horizon — for a grid of
//! ego-motion actions (forward speed down the rows from +1, yaw rate across from −1) and for a grid
//! of pushes on the object in slot 0 (force z down the rows, force x across; everything else zero),
//! each with its axes, a ring on the action the agent took, and one colour bar. All maps of a
//! rollout share the scale, 0 to the largest σ the rollout saw (`--absolute`: to the largest
//! possible, T·|C|), so frames compare. `figure5.png` is the paper's view of the rollout's last
//! scene: the room's plan with the agent's path and, every few steps, its ego-motion map drawn
//! around where it stood — each
//! action's dot where that action would take the agent in one second. The agent acts with its own
//! policy meanwhile.

use std::path::PathBuf;

use anyhow::{Context, Result};
use image::RgbImage;
use model::maps::{FORWARD, SLOT0_FORCE_X, SLOT0_FORCE_Z, SelfPredMaps, YAW, axis_value, cell_of};
use model::{Encoding, Policy};
use plotters::prelude::*;
use protocol::config::PlayroomConfig;
use protocol::{ConfigArgs, GroundTruth, run_dir};
use serde::Serialize;
use tch::Tensor;

use super::canvas::{self, Area, PlanView, drawn};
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
    /// Write figure5.png, maps.json and one step's maps (example.png: the first play state, else the
    /// last step) instead of a PNG per step (what a campaign keeps).
    #[arg(long)]
    pub figure5_only: bool,
}

/// One step's frame and maps, kept until the colour scale is known.
struct Shot {
    scene: u64,
    frame: Vec<u8>,
    truth: GroundTruth,
    action: Vec<f32>,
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

/// A perceptual black → purple → orange → yellow ramp for t in [0, 1] (the live page's too).
fn colour(t: f32) -> RGBColor {
    const STOPS: [[f32; 3]; 4] = [[0.0, 0.0, 0.02], [0.45, 0.1, 0.5], [0.95, 0.45, 0.1], [1.0, 1.0, 0.6]];
    let t = t.clamp(0.0, 1.0) * 3.0;
    let (i, f) = ((t as usize).min(2), t - (t as usize).min(2) as f32);
    let px = |k: usize| (255.0 * (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k]))) as u8;
    RGBColor(px(0), px(1), px(2))
}

/// Pixels of one map cell, and the figure's margins.
const CELL: i32 = 9;
const TOP: i32 = 24;
const LEFT: i32 = 44;

/// One g×g map at x0 with its axes and a ring on the chosen cell.
fn map(area: &Area, x0: i32, title: &str, scores: &[f32], g: usize, top: f32, chosen: (usize, usize), axes: (&str, &str)) -> Result<()> {
    let side = CELL * g as i32;
    for (i, &v) in scores.iter().enumerate() {
        let (r, c) = ((i / g) as i32, (i % g) as i32);
        let (x, y) = (x0 + c * CELL, TOP + r * CELL);
        drawn(area.draw(&Rectangle::new([(x, y), (x + CELL, y + CELL)], colour(v / top).filled())))?;
    }
    let ring = (x0 + chosen.1 as i32 * CELL + CELL / 2, TOP + chosen.0 as i32 * CELL + CELL / 2);
    drawn(area.draw(&Circle::new(ring, CELL, WHITE.stroke_width(2))))?;
    canvas::text(area, title, (x0, 4), 14, canvas::TEXT)?;
    canvas::text(area, "+1", (x0 - 20, TOP), 12, canvas::TEXT)?;
    canvas::text(area, "−1", (x0 - 20, TOP + side - 12), 12, canvas::TEXT)?;
    canvas::text(area, axes.0, (x0 - 40, TOP + side / 2 - 6), 12, canvas::TEXT)?;
    canvas::text(area, "−1", (x0, TOP + side + 3), 12, canvas::TEXT)?;
    canvas::text(area, "+1", (x0 + side - 14, TOP + side + 3), 12, canvas::TEXT)?;
    canvas::text(area, axes.1, (x0 + side / 2 - 24, TOP + side + 3), 12, canvas::TEXT)
}

/// A vertical colour bar at x0, 0 at the bottom and `top` at the top.
fn colour_bar(area: &Area, x0: i32, height: i32, top: f32) -> Result<()> {
    for y in 0..height {
        drawn(area.draw(&Rectangle::new([(x0, TOP + y), (x0 + 12, TOP + y + 1)], colour(1.0 - y as f32 / height as f32).filled())))?;
    }
    canvas::text(area, &format!("σ {top:.1}"), (x0 + 16, TOP), 12, canvas::TEXT)?;
    canvas::text(area, "0", (x0 + 16, TOP + height - 12), 12, canvas::TEXT)
}

/// One step's figure: frame | ego-motion map | push map | colour bar.
fn step_figure(shot: &Shot, (h, w): (u32, u32), g: usize, top: f32) -> Result<RgbImage> {
    let scale = (192 / h.max(w)).max(1);
    let side = CELL * g as i32;
    let frame_side = (h.max(w) * scale) as i32;
    let (width, height) = ((frame_side + 2 * (LEFT + side) + 100) as u32, (TOP + side.max(frame_side) + 22) as u32);
    let mut buf = vec![0u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        drawn(root.fill(&canvas::BACKGROUND))?;
        if shot.truth.is_play_state() {
            drawn(root.draw(&Rectangle::new([(0, TOP - 3), (frame_side + 5, TOP + frame_side + 2)], canvas::PLAY.filled())))?;
        }
        canvas::text(&root, if shot.truth.is_play_state() { "camera · play state" } else { "camera" }, (2, 4), 14, canvas::TEXT)?;
        let g_cell = |a: f32, b: f32| cell_of(a, b, g);
        let x_ego = frame_side + LEFT + 8;
        map(&root, x_ego, "σ over ego-motion", &shot.ego, g, top, g_cell(shot.action[FORWARD], shot.action[YAW]), ("speed", "yaw rate"))?;
        let x_push = x_ego + side + LEFT;
        let pushed = g_cell(shot.action[SLOT0_FORCE_Z], shot.action[SLOT0_FORCE_X]);
        map(&root, x_push, "σ over pushes (slot 0)", &shot.push, g, top, pushed, ("force z", "force x"))?;
        colour_bar(&root, x_push + side + 14, side, top)?;
        drawn(root.present())?;
    }
    canvas::blit_scaled(&mut buf, width, &shot.frame, (h, w), scale, (2, TOP as u32));
    RgbImage::from_raw(width, height, buf).context("an RGB buffer of the figure's size")
}

/// The paper's Figure 5 view: the plan with the agent's path and, at every `every`-th step, its
/// ego-motion map around where it stood — the dot of action (v, ω) where that action would take
/// the agent in one second, coloured by σ.
fn figure5(shots: &[Shot], room: &PlayroomConfig, g: usize, top: f32, every: usize) -> Result<RgbImage> {
    // One scene: its objects are the ones drawn, and a reset would draw a jump across the room.
    let last_scene = shots.last().expect("a rollout of at least one mapped step").scene;
    let first = shots.iter().position(|s| s.scene == last_scene).unwrap_or(0);
    let shots = &shots[first..];
    let side = 640u32;
    let mut buf = vec![0u8; (side * (side + 30) * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (side, side + 30)).into_drawing_area();
        drawn(root.fill(&canvas::BACKGROUND))?;
        let path: Vec<[f32; 2]> = shots.iter().map(|s| s.truth.agent_position).collect();
        let plan = root.clone().shrink((0, 30), (side, side));
        let last = shots.last().expect("a rollout of at least one mapped step");
        canvas::plan(&plan, room, &PlanView { truth: &last.truth, trail: &path })?;
        let scale = (side as f32 - 16.0) / room.room_size;
        let half = room.room_size / 2.0;
        let at = |x: f32, z: f32| ((8.0 + (x + half) * scale) as i32, (8.0 + (z + half) * scale) as i32);
        for shot in shots.iter().step_by(every.max(1)) {
            let t = &shot.truth;
            for (i, &v) in shot.ego.iter().enumerate() {
                let (speed, turn) = (-axis_value(i / g, g) * room.v_max, axis_value(i % g, g) * room.omega_max_deg.to_radians());
                let heading = t.agent_yaw + turn / 2.0; // the mean heading of one second's turn
                let (x, z) = (t.agent_position[0] - heading.sin() * speed, t.agent_position[1] - heading.cos() * speed);
                drawn(plan.draw(&Circle::new(at(x, z), 2, colour(v / top).filled())))?;
            }
        }
        canvas::text(
            &root,
            &format!("ego-motion maps every {every} steps around the agent (dot: where (v, ω) leads in 1 s; colour: σ, 0..{top:.1})"),
            (6, 8),
            13,
            canvas::TEXT,
        )?;
        drawn(root.present())?;
    }
    RgbImage::from_raw(side, side + 30, buf).context("an RGB buffer of the figure's size")
}

/// Entry point of `actor selfpred`.
pub fn selfpred(args: &SelfPredArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.grid >= 2, "--grid must be at least 2, got {}", args.grid);
    let config = args.config.load()?;
    let p = &config.playroom;
    canvas::register_font()?;
    let models = super::trained_models(&config, &args.weights, args.seed)?;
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
        let (action, _) = policy.decide(&models, prev.as_ref(), &cur);
        if let Some(prev) = &prev {
            let maps = SelfPredMaps::compute(&models, prev, &cur, g);
            let (frame, truth) = (playroom.frame().to_vec(), *playroom.ground_truth());
            shots.push(Shot { scene: playroom.scene_id(), frame, truth, action: action.clone(), ego: maps.ego, push: maps.push });
        }
        let result = playroom.step(&action);
        prev = if result.new_scene { None } else { Some(cur) };
        cur = encode(&playroom);
    }
    anyhow::ensure!(!shots.is_empty(), "--steps {} gave no step with an o_{{t−1}} to map", args.steps);

    let absolute = (config.policy.horizon * config.policy.loss_bins.len()) as f32;
    let seen = shots.iter().flat_map(|s| s.ego.iter().chain(&s.push)).copied().fold(0.0, f32::max);
    let top = if args.absolute { absolute } else { seen.max(1e-6) };
    let mut summary = Vec::with_capacity(shots.len());
    for (step, shot) in shots.iter().enumerate() {
        if !args.figure5_only {
            let path = args.out.join(run_dir::selfpred_step_png(step));
            step_figure(shot, (h, w), g, top)?.save(&path).with_context(|| format!("writing {}", path.display()))?;
        }
        let stats = |v: &[f32]| (v.iter().copied().fold(0.0, f32::max), v.iter().sum::<f32>() / v.len() as f32);
        let ((ego_max, ego_mean), (push_max, push_mean)) = (stats(&shot.ego), stats(&shot.push));
        summary.push(StepMaps { step, play_state: shot.truth.is_play_state(), ego_max, ego_mean, push_max, push_mean });
    }
    if args.figure5_only {
        // One step's maps all the same, for a reader: the first play state if there is one.
        let example = shots.iter().find(|s| s.truth.is_play_state()).unwrap_or(&shots[shots.len() - 1]);
        let path = args.out.join(run_dir::SELFPRED_EXAMPLE_PNG);
        step_figure(example, (h, w), g, top)?.save(&path).with_context(|| format!("writing {}", path.display()))?;
    }
    let every = (shots.len() / 8).max(1);
    let fig5 = args.out.join(run_dir::SELFPRED_FIGURE5_PNG);
    figure5(&shots, p, g, top, every)?.save(&fig5).with_context(|| format!("writing {}", fig5.display()))?;
    let maps = args.out.join(run_dir::SELFPRED_MAPS_JSON);
    protocol::atomic::write(&maps, serde_json::to_string_pretty(&summary)?.as_bytes())
        .with_context(|| format!("writing {}", maps.display()))?;
    println!(
        "{} steps -> {} (frame | σ over forward speed × yaw rate | σ over force z × force x on slot 0; colour scale 0..{top:.3}) and {}",
        summary.len(),
        args.out.display(),
        fig5.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::Models;

    #[test]
    fn a_rollout_writes_one_map_per_step_with_two_frames_and_refuses_foreign_weights() {
        let smoke = protocol::testing::profile_path("smoke");
        let config = protocol::testing::smoke(&[]);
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
            figure5_only: false,
        };
        selfpred(&args).unwrap();
        let maps: Vec<serde_json::Value> = serde_json::from_slice(&std::fs::read(args.out.join("maps.json")).unwrap()).unwrap();
        // The first step has no o_{t−1}, so no map; scenes are long enough not to reset here.
        assert_eq!(maps.len(), 3);
        for m in &maps {
            let step = m["step"].as_u64().unwrap();
            let png = image::open(args.out.join(format!("step_{step:04}.png"))).unwrap();
            assert!(png.width() > png.height(), "frame, two maps and a colour bar side by side");
            assert!(m["ego_max"].as_f64().unwrap() >= m["ego_mean"].as_f64().unwrap());
        }
        let fig5 = image::open(args.out.join("figure5.png")).unwrap();
        assert!(fig5.width() >= 600, "the Figure 5 view of the rollout");
        // Weights of another variant are refused, naming it.
        let other = protocol::testing::smoke(&["model.variant=\"LF-SP\""]);
        std::fs::write(&weights, Models::new(&other, tch::Device::Cpu).weights_to_bytes()).unwrap();
        let e = selfpred(&args).unwrap_err();
        assert!(format!("{e:#}").contains("LF-SP"), "{e:#}");
    }

    #[test]
    fn colour_ramp_runs_dark_to_bright() {
        let lum = |c: RGBColor| c.0 as u32 + c.1 as u32 + c.2 as u32;
        let samples: Vec<u32> = (0..=10).map(|i| lum(colour(i as f32 / 10.0))).collect();
        assert!(samples.windows(2).all(|w| w[0] <= w[1]), "{samples:?}");
        assert_eq!(colour(-1.0), colour(0.0));
        assert_eq!(colour(2.0), colour(1.0));
    }
}
