//! `actor bench`: single-threaded steps per second of one playroom for physics only, render only
//! (including the readback) and both, for a profile; how often a random policy meets an object;
//! the full actor step stage by stage (policy T = the profile's and T = 40); and with `--cold`, that
//! step on a cache flushed every turn.

use std::time::Instant;

use anyhow::Context;
use protocol::ConfigArgs;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::step_bench;
use crate::actor_loop::episodes::{Ending, Episodes};
use crate::playroom::Playroom;
use crate::stages::Stages;

/// Options of `actor bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Steps timed per measurement.
    #[arg(long, default_value_t = 2000)]
    pub steps: usize,
    /// Full actor steps timed per stage breakdown (0: skip the breakdown).
    #[arg(long, default_value_t = 300)]
    pub actor_steps: usize,
    /// Also time the profile's step with the last-level cache flushed every turn
    /// (`training.gather_per_batch` steps), alternated with warm runs, as the running system sees it.
    #[arg(long)]
    pub cold: bool,
    /// The random policy's occupancy (10 × --steps env steps) is measured over this many scenes of
    /// equal length, each a fresh room, so its play share comes with a spread over rooms.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(1..))]
    pub scenes: u64,
    /// Also write the figures as one flat JSON object (keys end in the profile's name).
    #[arg(long)]
    pub json: Option<std::path::PathBuf>,
}

/// Entry point of `actor bench`.
pub fn bench(args: &BenchArgs) -> anyhow::Result<()> {
    let config = args.config.load()?;
    let p = &config.playroom;
    let mut playroom = Playroom::new(p, 0, None).context("building the playroom")?;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let actions: Vec<Vec<f32>> =
        (0..args.steps).map(|_| (0..playroom.action_dim()).map(|_| rng.random_range(-1.0..=1.0)).collect()).collect();
    // Warm up: shader compilation and first-use allocations are not what an actor pays per step.
    for a in actions.iter().take(100) {
        playroom.step(a);
    }
    let physics = rate(args.steps, || {
        for a in &actions {
            if playroom.step_physics(a).scene_over {
                playroom.reset();
            }
        }
    });
    let render = rate(args.steps, || {
        for _ in 0..args.steps {
            playroom.render();
        }
    });
    let both = rate(args.steps, || {
        for a in &actions {
            playroom.step(a);
        }
    });
    println!(
        "profile {} ({}x{}, {} object(s), {} substeps), adapter {}",
        config.profile,
        p.image_width,
        p.image_height,
        p.n_objects,
        p.substeps,
        playroom.adapter_name()
    );
    println!("{:<28} {:>12} {:>12}", "", "steps/s", "ms/step");
    for (name, r) in [("physics only", physics), ("render only (incl. readback)", render), ("physics + render", both)] {
        println!("{name:<28} {r:>12.0} {:>12.3}", 1000.0 / r);
    }
    let (in_view, play) = occupancy(&mut playroom, &mut rng, 10 * args.steps, args.scenes as usize);
    let name = &config.profile;
    let mut out = serde_json::Map::new();
    let mut put = |key: &str, value: f64| {
        out.insert(format!("{key}_{name}"), serde_json::json!(value));
    };
    put("physics_steps_per_s", physics);
    put("render_steps_per_s", render);
    put("env_steps_per_s", both);
    put("random_policy_in_view_share", in_view);
    put("random_policy_play_share", play);
    if args.actor_steps > 0 {
        // The targets are stated for T = 5; T = 40 is what the cpu profile trains with (and gathering needs).
        // The profile's own T first (the unsuffixed keys, what its runs step at), then the other
        // of the paper's two horizons (keys `_t5` / `_t40`).
        let own = config.policy.horizon;
        let others = [5, 40].into_iter().filter(|&t| t != own);
        for horizon in std::iter::once(own).chain(others) {
            let mut c = config.clone();
            c.policy.horizon = horizon;
            let stages = step_bench::run(&c, args.actor_steps, 0)?;
            println!("full actor step, K = {}, T = {horizon}, one thread: {:.0} steps/s", c.policy.candidates, stages.steps_per_s());
            for (stage, ms) in stages.rows() {
                println!("  {stage:<26} {ms:>8.3} ms {:>6.1}%", 100.0 * ms / (1e3 * stages.total / stages.steps as f64));
            }
            println!(
                "  neural-network share {:.1}%, overhead (history, publish) {:.1}%",
                100.0 * stages.network() / stages.total,
                100.0 * stages.overhead() / stages.total
            );
            let suffix = if horizon == own { String::new() } else { format!("_t{horizon}") };
            put(&format!("actor_steps_per_s{suffix}"), stages.steps_per_s());
            put(&format!("actor_network_share{suffix}"), stages.network() / stages.total);
            put(&format!("actor_overhead_share{suffix}"), stages.overhead() / stages.total);
            for (stage, ms) in stages.rows() {
                let key: String = stage.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect();
                let key = key.split('_').filter(|p| !p.is_empty()).collect::<Vec<_>>().join("_");
                put(&format!("actor_ms_{key}{suffix}"), ms);
            }
        }
    }
    if args.cold && args.actor_steps > 0 {
        let (warm, cold) = cold_against_warm(&config, args.actor_steps)?;
        put("actor_steps_per_s_cold", cold);
        put("actor_step_cold_vs_warm", warm / cold);
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&serde_json::Value::Object(out))?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Steps/s of the profile's step warm and with a cold last-level cache every turn, each the mean of
/// two runs alternated warm, cold, cold, warm (the host's speed drifts between seconds). The ratio
/// is what a turn's refill costs when nothing of the actor survived in the cache.
fn cold_against_warm(config: &protocol::Config, steps: usize) -> anyhow::Result<(f64, f64)> {
    let turn = config.training.gather_per_batch;
    let (mut warm, mut cold) = (Vec::new(), Vec::new());
    for flush in [0, turn, turn, 0] {
        let stages = step_bench::run(config, steps, flush)?;
        if flush == 0 { &mut warm } else { &mut cold }.push(stages);
    }
    let rate = |runs: &[Stages]| runs.iter().map(Stages::steps_per_s).sum::<f64>() / runs.len() as f64;
    let stage_ms = |runs: &[Stages], i: usize| runs.iter().map(|s| s.rows()[i].1).sum::<f64>() / runs.len() as f64;
    let (w, c) = (rate(&warm), rate(&cold));
    println!(
        "the same step, last-level cache flushed every {turn} steps (one turn): {c:.0} steps/s against {w:.0} warm, {:.3}x the CPU",
        w / c
    );
    for (i, (stage, _)) in warm[0].rows().into_iter().enumerate() {
        println!("  {stage:<26} {:>8.3} ms warm {:>8.3} ms cold", stage_ms(&warm, i), stage_ms(&cold, i));
    }
    Ok((w, c))
}

/// How often a random policy sees an object and is in a play state: the baseline the SP variants'
/// play frequency is compared with, and the first thing room size, speeds and pushes change.
/// `scenes` fresh rooms of equal length share the steps, so the play share's spread over rooms is
/// seen; play episodes are tallied as a running actor tallies them. Returns the shares of steps
/// with an object in view and in a play state.
fn occupancy(playroom: &mut Playroom, rng: &mut ChaCha8Rng, steps: usize, scenes: usize) -> (f64, f64) {
    let (mut in_view, mut near, mut play, mut distance) = (0usize, 0usize, 0usize, 0.0f64);
    // In view by agent–object distance, 0.5 m bins up to 3 m: how often a near object is seen.
    let mut by_distance = [[0usize; 2]; 6];
    let cfg = playroom.config().clone();
    let per_scene = (steps / scenes).max(1);
    let steps = per_scene * scenes;
    let mut episodes = Episodes::default();
    let mut scene_play = Vec::with_capacity(scenes);
    for _ in 0..scenes {
        playroom.reset();
        playroom.set_scene_length(per_scene as u64);
        let mut played = 0usize;
        for _ in 0..per_scene {
            let before = *playroom.ground_truth();
            let a: Vec<f32> = (0..playroom.action_dim()).map(|_| rng.random_range(-1.0..=1.0)).collect();
            let new_scene = playroom.step(&a).new_scene;
            let truth = *playroom.ground_truth();
            episodes.step(&cfg, &before, &truth, new_scene);
            if new_scene {
                // The scene ended early (an object left the room): the rest of its steps count in
                // the next room, which is as fresh as the loop's own.
                playroom.set_scene_length(per_scene as u64);
            }
            in_view += (truth.n_in_view > 0) as usize;
            play += (truth.n_actionable > 0) as usize;
            played += (truth.n_actionable > 0) as usize;
            near += truth.objects[..truth.n_objects as usize].iter().any(|o| o.distance <= cfg.delta) as usize;
            for o in &truth.objects[..truth.n_objects as usize] {
                let bin = &mut by_distance[((o.distance / 0.5) as usize).min(5)];
                bin[0] += 1;
                bin[1] += o.in_view as usize;
            }
            distance += truth.mean_distance as f64;
        }
        scene_play.push(100.0 * played as f64 / per_scene as f64);
    }
    let pct = |n: usize| 100.0 * n as f64 / steps as f64;
    println!(
        "random policy, {steps} steps in {scenes} scenes of {per_scene}: an object in view {:.2}%, within δ {:.2}%, play states {:.2}%, mean object distance {:.2} m",
        pct(in_view),
        pct(near),
        pct(play),
        distance / steps as f64
    );
    let mean = scene_play.iter().sum::<f64>() / scenes as f64;
    let sd = (scene_play.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / (scenes.max(2) - 1) as f64).sqrt();
    scene_play.sort_by(f64::total_cmp);
    let at = |q: f64| scene_play[((q * (scenes - 1) as f64).round() as usize).min(scenes - 1)];
    println!(
        "  play share over the {scenes} scenes: mean {mean:.2}%, standard error {:.2}%, 10th–90th percentile {:.2}–{:.2}%",
        sd / (scenes as f64).sqrt(),
        at(0.1),
        at(0.9)
    );
    let bins: Vec<String> = by_distance
        .iter()
        .enumerate()
        .filter(|(_, b)| b[0] > 0)
        .map(|(i, b)| {
            format!(
                "{:.1}–{}: {:.1}%",
                0.5 * i as f64,
                if i == 5 { "∞".to_string() } else { format!("{:.1}", 0.5 * (i + 1) as f64) },
                100.0 * b[1] as f64 / b[0] as f64
            )
        })
        .collect();
    println!("  object in view by distance (m): {}", bins.join(", "));
    let t = episodes.take();
    if t.episodes > 0 {
        let share = |e: Ending| 100.0 * t.by_ending[e as usize] as f64 / t.episodes as f64;
        println!(
            "  play episodes: {}, mean length {:.2} steps, longest {}; ended by scene end {:.1}%, object thrown up {:.1}%, out of reach {:.1}%, agent turned away {:.1}%, out of view {:.1}%; the object within 0.5 m of a wall in {:.1}% of play steps; facing a wall < 1 m {:.1}% of steps ({:.1}% with no object in view)",
            t.episodes,
            t.play_steps as f64 / t.episodes as f64,
            t.longest,
            share(Ending::SceneEnd),
            share(Ending::Airborne),
            share(Ending::OutOfReach),
            share(Ending::TurnedAway),
            share(Ending::OutOfView),
            100.0 * t.play_at_wall as f64 / t.play_steps.max(1) as f64,
            100.0 * t.facing_wall as f64 / t.steps as f64,
            100.0 * t.facing_wall_alone as f64 / t.steps as f64
        );
    }
    (in_view as f64 / steps as f64, play as f64 / steps as f64)
}

fn rate(steps: usize, f: impl FnOnce()) -> f64 {
    let start = Instant::now();
    f();
    steps as f64 / start.elapsed().as_secs_f64()
}
