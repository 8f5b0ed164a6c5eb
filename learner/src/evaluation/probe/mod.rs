//! Transfer probes: elastic-net linear read-outs of every layer of both encoders on the
//! transfer sets, the best (layer, α) per task chosen on val, reported on test in the units of the
//! paper's Table 1. `learner probe` writes `probe.json` into the run directory and prints a table.
//!
//! Every layer is first screened with a closed-form ridge probe on val; the elastic-net α grid
//! runs on the `--screen-keep` best layers per task (default 3), which is what makes a cpu-size
//! probe take minutes rather than hours. `--screen-keep 0` runs the grid on every layer.

pub mod elastic_net;
pub mod features;
pub mod screen;
pub mod selection;
pub mod task;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use model::Trainer;
use protocol::dataset::{SPLITS, TransferSet};
use rand::SeedableRng;
use serde::Serialize;

use crate::checkpoint;
use elastic_net::Solver;
use features::Layer;
use selection::{Split, TaskResult};
use task::Task;

/// Options of `learner probe`.
#[derive(Debug, Clone, clap::Args)]
pub struct ProbeArgs {
    /// The run (probe.json is written into its directory); default checkpoint: the newest valid one.
    #[command(flatten)]
    pub run: crate::EvalArgs,
    /// Probe the freshly initialised models instead of a checkpoint (a random-weights baseline).
    #[arg(long, conflicts_with = "checkpoint")]
    pub untrained: bool,
    /// Use at most N examples of each split (a seeded random subset), for quick runs.
    #[arg(long, value_name = "N")]
    pub max_examples: Option<usize>,
    /// Fit on at most N train examples (a seeded random subset; val and test stay whole). The
    /// default keeps a cpu-size probe within ~10 minutes on a loaded 2-core machine: encoding the
    /// frames costs ~5 ms each there, and the softmax fits grow with N. 0: the whole train split.
    #[arg(long, value_name = "N", default_value_t = 4000)]
    pub train_examples: usize,
    /// Run the elastic-net α grid on the N layers per task that a ridge screen ranks best on val
    /// (0: on every layer, hours at the cpu profile's split sizes).
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub screen_keep: usize,
    /// libtorch threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// What `probe.json` holds.
#[derive(Debug, Serialize)]
pub struct ProbeReport {
    pub run_dir: PathBuf,
    pub checkpoint: Option<PathBuf>,
    pub policy_version: Option<u64>,
    pub variant: String,
    pub profile: String,
    pub dataset_dir: String,
    pub alphas: Vec<f64>,
    pub l1_ratio: f64,
    pub max_examples: Option<usize>,
    /// Cap on the train examples the probes were fitted on (0: none).
    pub train_examples: usize,
    /// Layers per task that got the elastic-net α grid after the ridge screen (0: all).
    pub screen_keep: usize,
    /// Every probed layer with its pooling.
    pub layers: Vec<Layer>,
    pub tasks: Vec<TaskResult>,
    pub seconds: f64,
}

/// Entry point of `learner probe`.
pub fn probe(args: &ProbeArgs) -> Result<ProbeReport> {
    let started = Instant::now();
    let config = args.run.load_config()?;
    let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    model::init_torch(threads);
    tch::manual_seed(config.training.seed as i64);
    let device = model::device(&config.training.device);
    let mut trainer = Trainer::new(&config, device);
    let (checkpoint, policy_version) = if args.untrained {
        (None, None)
    } else {
        let (path, counters, state) = match &args.run.checkpoint {
            Some(path) => {
                let (c, s) = checkpoint::load(path)?;
                (path.clone(), c, s)
            }
            None => checkpoint::newest(&crate::run_dir::checkpoints(&args.run.run_dir)).with_context(|| {
                format!(
                    "no valid checkpoint in {} (use --checkpoint or --untrained)",
                    crate::run_dir::checkpoints(&args.run.run_dir).display()
                )
            })?,
        };
        trainer.load_state(&state).with_context(|| format!("loading {}", path.display()))?;
        tracing::info!(checkpoint = %path.display(), policy_version = counters.policy_version, "probing");
        (Some(path), Some(counters.policy_version))
    };
    let models = &trainer.models;

    let e = &config.evaluation;
    let layers = features::layers(models, e.probe_pool);
    for l in layers.iter().filter(|l| l.pooled_further) {
        tracing::warn!(layer = %l.name, pooled = ?l.pooled, dim = l.dim, "pooled below probe_pool to stay under {} dims", features::MAX_DIM);
    }
    let size = [config.playroom.image_height as i64, config.playroom.image_width as i64];
    let mut tasks = Vec::new();
    let progress = protocol::progress::Progress::new("probes", Task::ALL.len() as u64, "tasks");
    for task in Task::ALL {
        progress.note(task.name());
        let dir = Path::new(&e.dataset_dir).join(task.set().dir_name());
        let mut splits = Vec::with_capacity(3);
        for (k, name) in SPLITS.iter().enumerate() {
            let (manifest, split) = TransferSet::load(&dir, name).with_context(|| format!("reading the {} set", task.name()))?;
            anyhow::ensure!(
                [manifest.image_height as i64, manifest.image_width as i64] == size,
                "{} holds {}×{} frames, the model takes {}×{}",
                dir.display(),
                manifest.image_height,
                manifest.image_width,
                size[0],
                size[1]
            );
            let train_cap = (k == 0 && args.train_examples > 0).then_some(args.train_examples);
            let cap = [args.max_examples, train_cap].into_iter().flatten().min();
            let rows = cap.filter(|&m| m < split.len()).map(|m| subsample(split.len(), m, e.dataset_seed + k as u64));
            splits.push(Split::new(task, &split, size, rows.as_deref(), device)?);
        }
        let splits: [Split; 3] = splits.try_into().map_err(|_| anyhow::anyhow!("three splits"))?;
        let result =
            selection::evaluate(task, models, &layers, &splits, &e.probe_alphas, e.probe_l1_ratio, Solver::default(), args.screen_keep);
        tracing::info!(task = task.name(), layer = %result.layer, alpha = result.alpha, val = result.val, test = result.test, seconds = result.seconds, "task probed");
        tasks.push(result);
        progress.inc(1);
    }
    progress.finish();

    let report = ProbeReport {
        run_dir: args.run.run_dir.clone(),
        checkpoint,
        policy_version,
        variant: config.model.variant.to_string(),
        profile: config.profile.clone(),
        dataset_dir: e.dataset_dir.clone(),
        alphas: e.probe_alphas.clone(),
        l1_ratio: e.probe_l1_ratio,
        max_examples: args.max_examples,
        train_examples: args.train_examples,
        screen_keep: args.screen_keep,
        layers,
        tasks,
        seconds: started.elapsed().as_secs_f64(),
    };
    let path = args.run.run_dir.join(crate::run_dir::PROBE_JSON);
    std::fs::create_dir_all(&args.run.run_dir).with_context(|| format!("creating {}", args.run.run_dir.display()))?;
    protocol::atomic::write(&path, (serde_json::to_string_pretty(&report)? + "\n").as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    println!("{}", table(&report));
    println!("wrote {}", path.display());
    Ok(report)
}

/// `m` of `n` row indices, sorted, the same for the same seed.
fn subsample(n: usize, m: usize, seed: u64) -> Vec<usize> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut rows = rand::seq::index::sample(&mut rng, n, m).into_vec();
    rows.sort_unstable();
    rows
}

/// The report as a text table: the chosen probe per task, then every layer's val figure.
pub fn table(r: &ProbeReport) -> String {
    let mut s = format!(
        "{} ({}), {}\n{:<26} {:>10} {:>9} {:>9} {:>9}\n",
        r.variant,
        r.profile,
        r.checkpoint.as_ref().map_or("untrained".to_string(), |p| format!("checkpoint {}", p.display())),
        "task",
        "layer",
        "alpha",
        "val",
        "test"
    );
    for t in &r.tasks {
        s += &format!("{:<26} {:>10} {:>9.0e} {:>9.2} {:>9.2}\n", t.figure, t.layer, t.alpha, t.val, t.test);
    }
    s += &format!(
        "\nval figure per layer: ridge screen (best α) | elastic net (best α) where its grid ran{}\n{:<10}",
        if r.max_examples.is_some() { ", subsampled" } else { "" },
        "layer"
    );
    for t in &r.tasks {
        s += &format!(" {:>21}", t.task);
    }
    for (i, l) in r.layers.iter().enumerate() {
        s += &format!("\n{:<10}", l.name);
        for t in &r.tasks {
            let layer = &t.layers[i];
            let net = layer.val.map_or(String::new(), |v| format!("| {v:.2}"));
            s += &format!(" {:>11.2} {:<9}", layer.screen_val, net);
        }
        if l.pooled_further {
            s += &format!("  (pooled to {}×{})", l.pooled[0], l.pooled[1]);
        }
    }
    s
}
