//! `actor bench`: single-threaded steps per second of one playroom for physics only, render only
//! (including the readback) and both, for a profile.

use std::time::Instant;

use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shared::ConfigArgs;

use crate::playroom::Playroom;

/// Options of `actor bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Steps timed per measurement.
    #[arg(long, default_value_t = 2000)]
    pub steps: usize,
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
    println!("profile {} ({}x{}, {} object(s), {} substeps), adapter {}", config.profile, p.image_width,
        p.image_height, p.n_objects, p.substeps, playroom.adapter_name());
    println!("{:<28} {:>12} {:>12}", "", "steps/s", "ms/step");
    for (name, r) in [("physics only", physics), ("render only (incl. readback)", render), ("physics + render", both)] {
        println!("{name:<28} {r:>12.0} {:>12.3}", 1000.0 / r);
    }
    Ok(())
}

fn rate(steps: usize, f: impl FnOnce()) -> f64 {
    let start = Instant::now();
    f();
    steps as f64 / start.elapsed().as_secs_f64()
}
