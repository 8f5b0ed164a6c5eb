//! Model speed on one thread, per profile: a policy decision (K candidates, T = 5 and 40, with the
//! encode of one frame), the actor's per-step world-model loss, and one learner update at the
//! profile's batch size — the same update in PyTorch (scripts/bench_pytorch.py) beside it.
//!
//! cargo run --release -p playroom-model --example bench_models -- --config configs/cpu.toml --config configs/paper.toml

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use model::{self, Batch, Models, Policy, Trainer};
use protocol::Config;
use tch::{Device, Kind, Tensor};

#[derive(Parser)]
struct Args {
    /// Profiles to measure (repeatable).
    #[arg(long, default_values = ["configs/cpu.toml", "configs/paper.toml"])]
    config: Vec<PathBuf>,
    /// `--set` overrides applied to every profile, e.g. model.variant=LF-SP.
    #[arg(long = "set")]
    sets: Vec<String>,
    /// Timed learner updates per profile (after one warm-up).
    #[arg(long, default_value_t = 3)]
    updates: usize,
    /// Skip the PyTorch comparison.
    #[arg(long)]
    no_pytorch: bool,
    /// Also write the figures as one flat JSON object (keys end in the profile's name).
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Median milliseconds of `runs` calls after one warm-up.
fn time_ms(runs: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut ms: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    ms[ms.len() / 2]
}

fn frames(config: &Config, n: i64) -> Tensor {
    let (h, w) = (config.playroom.image_height as i64, config.playroom.image_width as i64);
    Tensor::randint(256, [n, h, w, 3], (Kind::Uint8, Device::Cpu))
}

fn decision_ms(config: &Config) -> f64 {
    let models = Models::new(config, Device::Cpu);
    let policy = Policy::new(config);
    let prev = models.encode(&frames(config, 1));
    let frame = frames(config, 1);
    time_ms(10, || {
        let cur = models.encode(&frame);
        std::hint::black_box(policy.act(&models, Some(&prev), &cur));
    })
}

fn step_loss_ms(config: &Config) -> (f64, f64) {
    let models = Models::new(config, Device::Cpu);
    let codes: Vec<_> = (0..3).map(|_| models.encode(&frames(config, 1))).collect();
    let a = vec![0.3f32; config.action_dim()];
    let loss = time_ms(50, || {
        std::hint::black_box(models.step_loss([&codes[0], &codes[1], &codes[2]], [&a, &a]));
    });
    let frame = frames(config, 1);
    let encode = time_ms(10, || {
        std::hint::black_box(models.encode(&frame));
    });
    (loss, encode)
}

fn update_ms(config: &Config, updates: usize) -> f64 {
    let mut trainer = Trainer::new(config, Device::Cpu);
    let b = config.training.batch_size as i64;
    let (a, t) = (config.action_dim() as i64, config.policy.horizon as i64);
    let actions = Tensor::rand([b, 2, a], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
    let batch = Batch {
        frames: frames(config, 3 * b).view([b, 3, config.playroom.image_height as i64, config.playroom.image_width as i64, 3]),
        masked_actions: &actions * Tensor::rand([b, 2, a], (Kind::Float, Device::Cpu)).gt(0.33).to_kind(Kind::Float),
        actions,
        losses: Tensor::rand([b, t], (Kind::Float, Device::Cpu)) * 0.6,
    };
    time_ms(updates, || {
        std::hint::black_box(trainer.train_step(&batch).expect("a finite update"));
    })
}

/// How the PyTorch update is run beside ours.
#[derive(Clone, Copy, PartialEq)]
enum PyTorchRun {
    /// Stock PyTorch: contiguous (NCHW) activations, its own malloc setting.
    Stock,
    /// With the allocator setting `init_torch` gives ours.
    SameMalloc,
    /// With channels-last activations, as our encoder lays them out.
    ChannelsLast,
}

fn pytorch_ms(config: &Config, updates: usize, run: PyTorchRun) -> anyhow::Result<f64> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let arch = serde_json::to_string(&model::Architecture::from_config(config))?;
    let bins: Vec<String> = config.policy.loss_bins.iter().map(f64::to_string).collect();
    let mut command = std::process::Command::new(root.join(".venv/bin/python"));
    command.arg(root.join("scripts/bench_pytorch.py"));
    if run == PyTorchRun::ChannelsLast {
        command.arg("--channels-last");
    }
    if run == PyTorchRun::SameMalloc {
        command.env("MALLOC_MMAP_MAX_", "0").env("MALLOC_TRIM_THRESHOLD_", i32::MAX.to_string());
    }
    let out = command
        .args(["--arch", &arch, "--variant", config.model.variant.name(), "--bins", &bins.join(",")])
        .args(["--batch", &config.training.batch_size.to_string(), "--threads", "1", "--iters", &updates.to_string()])
        .args(["--lr", &config.training.learning_rate.to_string(), "--clip", &config.training.grad_clip.to_string()])
        .env("OMP_NUM_THREADS", "1")
        .output()
        .context("running scripts/bench_pytorch.py with .venv/bin/python")?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    anyhow::ensure!(out.status.success(), "bench_pytorch.py failed: {}{}", stdout, String::from_utf8_lossy(&out.stderr));
    let ms =
        stdout.split_whitespace().find_map(|w| w.strip_prefix("ms_per_update=")).context("no ms_per_update in bench_pytorch.py output")?;
    Ok(ms.parse()?)
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    model::init_torch(1);
    tch::manual_seed(0);
    let mut out = serde_json::Map::new();
    for path in &args.config {
        let mut config = Config::load(path, &args.sets)?;
        let (h, w) = (config.playroom.image_height, config.playroom.image_width);
        println!(
            "== {} ({}): {h}x{w}, channels {:?}, latent {}, variant {}, K = {}, batch {}, threads {}",
            config.profile,
            path.display(),
            config.model.encoder_channels,
            config.model.latent_dim,
            config.model.variant,
            config.policy.candidates,
            config.training.batch_size,
            tch::get_num_threads()
        );
        let name = config.profile.clone();
        let mut put = |key: &str, value: f64| {
            out.insert(format!("{key}_{name}"), serde_json::json!(value));
        };
        for horizon in [5, 40] {
            config.policy.horizon = horizon;
            let ms = decision_ms(&config);
            println!("policy decision (encode 1 frame + K = {} candidates), T = {horizon:>2}: {ms:8.2} ms", config.policy.candidates);
            put(&format!("decision_ms_t{horizon}"), ms);
        }
        config.policy.horizon = 5;
        let (loss, encode) = step_loss_ms(&config);
        // Late fusion reuses the cached per-frame latents; early fusion runs the WM once on the window.
        println!("actor per-step WM loss ({:?} fusion):                      {loss:8.3} ms", config.model.id_fusion);
        println!("  (encoding one frame, counted in the decision above):     {encode:8.2} ms");
        put("step_loss_ms", loss);
        put("encode_ms", encode);
        let ours = update_ms(&config, args.updates);
        put("learner_update_ms", ours);
        println!("learner update, batch {} (ours, tch):                      {ours:8.1} ms", config.training.batch_size);
        if !args.no_pytorch {
            let runs = || -> anyhow::Result<[f64; 3]> {
                let ms = |run| pytorch_ms(&config, args.updates, run);
                Ok([ms(PyTorchRun::Stock)?, ms(PyTorchRun::SameMalloc)?, ms(PyTorchRun::ChannelsLast)?])
            };
            match runs() {
                Ok([stock, tuned, channels_last]) => {
                    let b = config.training.batch_size;
                    println!("learner update, batch {b} (PyTorch, stock malloc):          {stock:8.1} ms");
                    println!("learner update, batch {b} (PyTorch, our malloc setting):    {tuned:8.1} ms");
                    println!("learner update, batch {b} (PyTorch, channels-last):         {channels_last:8.1} ms");
                    println!("ratio ours / PyTorch stock:                                 {:8.3}", ours / stock);
                    println!("ratio ours / PyTorch with our malloc setting:               {:8.3}", ours / tuned);
                    println!("ratio ours / PyTorch with channels-last:                    {:8.3}", ours / channels_last);
                    put("pytorch_update_ms", stock);
                    put("pytorch_update_ms_same_malloc", tuned);
                    put("pytorch_update_ms_channels_last", channels_last);
                    put("learner_ratio_vs_pytorch", ours / stock);
                    put("learner_ratio_vs_pytorch_same_malloc", ours / tuned);
                    put("learner_ratio_vs_pytorch_channels_last", ours / channels_last);
                }
                Err(e) => println!("PyTorch comparison unavailable: {e:#}"),
            }
        }
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&serde_json::Value::Object(out))?)?;
    }
    Ok(())
}
