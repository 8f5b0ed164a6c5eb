//! `learner report`: the paper's Table 1 with our figures beside it, from run directories
//! that `learner launch`, `learner validate` and `learner probe` filled. Writes `report.md` (table,
//! figures, commands, config, machine, wall time) and `report.json` (one object per variant run).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Serialize;

use super::plot;
use crate::run_dir::{self, Table, col};

/// What `learner report` writes into its output directory, and where it expects `learner plot`'s
/// figures there.
pub const REPORT_MD: &str = "report.md";
pub const REPORT_JSON: &str = "report.json";
pub const FIGURES_DIR: &str = "figures";

pub mod attention;
pub mod matched;

/// Options of `learner report`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// A run directory to report on (repeatable, one per variant).
    #[arg(long = "run-dir", value_name = "DIR", required = true)]
    pub run_dirs: Vec<PathBuf>,
    /// Where report.md and report.json go; figures are expected under OUT/figures.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Training minutes per run, as asked of the reproduction.
    #[arg(long)]
    pub minutes: Option<f64>,
    /// Wall time of the whole reproduction, seconds.
    #[arg(long)]
    pub wall_s: Option<f64>,
    /// The command that produced the runs, quoted in the report.
    #[arg(long, default_value = "")]
    pub command: String,
}

/// One variant run, as report.json holds it (units as in Table 1; None where not measured).
#[derive(Debug, Clone, Default, Serialize)]
pub struct RunFigures {
    /// The run directory's name (e.g. `ID-SP-s1` in a campaign).
    pub name: String,
    pub variant: String,
    /// `training.seed`.
    pub seed: u64,
    pub minutes: Option<f64>,
    pub updates: u64,
    pub object_frequency: Option<f64>,
    pub v_fwd_acc_easy: Option<f64>,
    pub v_theta_acc_easy: Option<f64>,
    pub v_fwd_acc_hard: Option<f64>,
    pub v_theta_acc_hard: Option<f64>,
    pub f_acc_hard: Option<f64>,
    pub tau_acc_hard: Option<f64>,
    pub presence_error: Option<f64>,
    pub localization_px: Option<f64>,
    pub recognition_acc: Option<f64>,
    /// Time to object attention (see [`attention`]); None if the play share never held 5% over a
    /// 2,000-update window.
    pub attention: Option<attention::Attention>,
    /// For a self-model run with a random twin of the same seed among the report's runs (see
    /// [`random_twin`]): attention against the twin's play share, and the fade after it.
    pub attention_vs_twin: Option<attention::TwinAttention>,
    /// The updates of the validation rows the accuracies average (the last three evaluated).
    pub validated_at: Vec<u64>,
    /// (update, learner minutes, play share) per update, for comparisons at matched updates.
    #[serde(skip)]
    pub play: Vec<attention::Point>,
    /// (update, hard-set force accuracy, torque accuracy) per validation row, in update order.
    #[serde(skip)]
    pub validation: Vec<(u64, Option<f64>, Option<f64>)>,
}

/// The paper's Table 1 (1 object), columns IDRW-RP, IDRW-SP, ID-RP, ID-SP, LF-SP.
const PAPER_VARIANTS: [&str; 5] = ["IDRW-RP", "IDRW-SP", "ID-RP", "ID-SP", "LF-SP"];
const PAPER: [(&str, &str, [f64; 5]); 10] = [
    ("v_fwd acc, easy (%)", "v_fwd_acc_easy", [65.9, 56.0, 96.0, 95.3, 95.3]),
    ("v_θ acc, easy (%)", "v_theta_acc_easy", [82.9, 75.2, 98.7, 98.4, 98.5]),
    ("v_fwd acc, hard (%)", "v_fwd_acc_hard", [62.4, 69.2, 90.4, 95.9, 95.4]),
    ("v_θ acc, hard (%)", "v_theta_acc_hard", [79.0, 80.0, 95.5, 98.2, 98.1]),
    ("f acc, hard (%)", "f_acc_hard", [20.8, 33.1, 42.1, 51.1, 45.1]),
    ("τ acc, hard (%)", "tau_acc_hard", [20.9, 32.1, 41.3, 43.2, 43.2]),
    ("object frequency (%)", "object_frequency", [0.50, 47.9, 0.40, 61.1, 12.8]),
    ("presence error (%)", "presence_error", [4.0, 3.0, 0.92, 0.92, 0.60]),
    ("localisation error (px)", "localization_px", [15.04, 10.14, 5.94, 4.36, 5.94]),
    ("recognition acc (%)", "recognition_acc", [13.0, 21.99, 12.3, 28.5, 18.7]),
];

/// Share of play-state steps over the last tenth of the run's updates, in % — the state the agent
/// reached, as the paper's "object frequency" reports it at the end of training.
fn object_frequency(metrics: &Table) -> Option<f64> {
    let v = metrics.tail(metrics.len().div_ceil(10)).finite(col::PLAY_FREQUENCY);
    (!v.is_empty()).then(|| 100.0 * v.iter().sum::<f64>() / v.len() as f64)
}

/// The learner's time summed over its incarnations: `wall_s` restarts at 0 when a run resumes.
fn trained_minutes(metrics: &Table) -> Option<f64> {
    let walls = metrics.finite(col::WALL_S);
    let last = *walls.last()?;
    let before_restarts: f64 = walls.windows(2).filter(|w| w[1] < w[0]).map(|w| w[0]).sum();
    Some((before_restarts + last) / 60.0)
}

/// Validation cells average this many of the newest evaluated checkpoints.
pub const VALIDATION_ROWS: usize = 3;

/// Collect one run's figures from its directory.
pub fn run_figures(dir: &Path, minutes: Option<f64>) -> Result<RunFigures> {
    let config = protocol::Config::load(&run_dir::config_toml(dir), &[]).with_context(|| format!("reading {}", dir.display()))?;
    let metrics = Table::read_or_empty(&dir.join(run_dir::METRICS_CSV));
    let name = dir.file_name().map_or(String::new(), |n| n.to_string_lossy().into_owned());
    let mut f =
        RunFigures { name, variant: config.model.variant.to_string(), seed: config.training.seed, minutes, ..RunFigures::default() };
    if !metrics.is_empty() {
        f.minutes = trained_minutes(&metrics).or(minutes);
        f.updates = metrics.get(metrics.len() - 1, col::UPDATE).unwrap_or(0.0) as u64;
        f.object_frequency = object_frequency(&metrics);
        let rows = (0..metrics.len())
            .filter_map(|i| Some((metrics.get(i, col::UPDATE)? as u64, metrics.get(i, col::WALL_S)?, metrics.get(i, col::PLAY_FREQUENCY))));
        f.play = attention::points(rows);
        f.attention = attention::time_to_attention(&f.play);
    }
    // Validation: the mean of the last three evaluated checkpoints, accuracies in % — one
    // checkpoint alone swings hard-set force accuracy by ±7 points.
    let validation = Table::read_or_empty(&dir.join(run_dir::VALIDATION_CSV)).sorted_by(col::UPDATE);
    f.validation = (0..validation.len())
        .filter_map(|i| {
            Some((validation.get(i, col::UPDATE)? as u64, validation.get(i, col::F_ACC_HARD), validation.get(i, col::TAU_ACC_HARD)))
        })
        .collect();
    let last = validation.tail(VALIDATION_ROWS);
    f.validated_at = last.finite(col::UPDATE).into_iter().map(|u| u as u64).collect();
    let pct = |k: &str| {
        let v = last.finite(k);
        (!v.is_empty()).then(|| 100.0 * v.iter().sum::<f64>() / v.len() as f64)
    };
    f.v_fwd_acc_easy = pct(col::V_FWD_ACC_EASY);
    f.v_theta_acc_easy = pct(col::V_THETA_ACC_EASY);
    f.v_fwd_acc_hard = pct(col::V_FWD_ACC_HARD);
    f.v_theta_acc_hard = pct(col::V_THETA_ACC_HARD);
    f.f_acc_hard = pct(col::F_ACC_HARD);
    f.tau_acc_hard = pct(col::TAU_ACC_HARD);
    let probe_path = dir.join(run_dir::PROBE_JSON);
    if let Ok(text) = std::fs::read_to_string(&probe_path) {
        let probe: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}", probe_path.display()))?;
        for task in probe["tasks"].as_array().into_iter().flatten() {
            let test = task["test"].as_f64();
            match task["task"].as_str() {
                Some("presence") => f.presence_error = test,
                Some("localization") => f.localization_px = test,
                Some("recognition") => f.recognition_acc = test,
                _ => {}
            }
        }
    }
    Ok(f)
}

fn field(f: &RunFigures, key: &str) -> Option<f64> {
    match key {
        "v_fwd_acc_easy" => f.v_fwd_acc_easy,
        "v_theta_acc_easy" => f.v_theta_acc_easy,
        "v_fwd_acc_hard" => f.v_fwd_acc_hard,
        "v_theta_acc_hard" => f.v_theta_acc_hard,
        "f_acc_hard" => f.f_acc_hard,
        "tau_acc_hard" => f.tau_acc_hard,
        "object_frequency" => f.object_frequency,
        "presence_error" => f.presence_error,
        "localization_px" => f.localization_px,
        "recognition_acc" => f.recognition_acc,
        _ => None,
    }
}

/// One cell of ours: the value of a single run, or with several seeds their mean and range.
fn cell(values: &[f64]) -> String {
    match values {
        [] => "–".to_string(),
        [v] => format!("{v:.1}"),
        _ => {
            let mean = values.iter().sum::<f64>() / values.len() as f64;
            let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            format!("{mean:.1} ({lo:.1}–{hi:.1}, {} seeds)", values.len())
        }
    }
}

/// Table 1 as markdown: for each variant in the paper's order, the paper's figure and ours (every
/// run of the variant: one value, or the mean and range over its seeds).
pub fn table(runs: &[RunFigures]) -> String {
    let mut s = String::from("| task |");
    for v in PAPER_VARIANTS {
        let _ = write!(s, " {v} paper | {v} ours |");
    }
    s.push_str("\n| --- |");
    s.push_str(&" ---: | ---: |".repeat(PAPER_VARIANTS.len()));
    s.push('\n');
    fn of<'a>(runs: &'a [RunFigures], v: &'a str) -> impl Iterator<Item = &'a RunFigures> {
        runs.iter().filter(move |r| r.variant == v)
    }
    for (label, key, paper) in PAPER {
        let _ = write!(s, "| {label} |");
        for (i, v) in PAPER_VARIANTS.iter().enumerate() {
            let values: Vec<f64> = of(runs, v).filter_map(|r| field(r, key)).collect();
            let _ = write!(s, " {} | {} |", paper[i], cell(&values));
        }
        s.push('\n');
    }
    let _ = write!(s, "| updates trained |");
    for v in PAPER_VARIANTS {
        let u: Vec<String> = of(runs, v).map(|r| r.updates.to_string()).collect();
        let _ = write!(s, " | {} |", if u.is_empty() { "–".to_string() } else { u.join(", ") });
    }
    s.push('\n');
    s
}

/// Whether every curious run plays at least 3x as often as every random-policy run (ID-SP against
/// ID-RP, the seeds' worst cases against each other), as a sentence; None without both.
pub fn play_contrast(runs: &[RunFigures]) -> Option<String> {
    let freq = |v: &str| runs.iter().filter(|r| r.variant == v).filter_map(|r| r.object_frequency).collect::<Vec<f64>>();
    let (sp, rp) = (freq("ID-SP"), freq("ID-RP"));
    if sp.is_empty() || rp.is_empty() {
        return None;
    }
    let lowest_sp = sp.iter().copied().fold(f64::INFINITY, f64::min);
    let highest_rp = rp.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let yes = lowest_sp >= 3.0 * highest_rp;
    Some(format!(
        "Every ID-SP run plays at least 3× as often as every ID-RP run: **{}** (lowest ID-SP {lowest_sp:.1}% of {} runs, \
         highest ID-RP {highest_rp:.1}% of {}; ratio {:.1}).\n",
        if yes { "yes" } else { "no" },
        sp.len(),
        rp.len(),
        lowest_sp / highest_rp.max(1e-9)
    ))
}

fn machine() -> String {
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| t.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()))
        .unwrap_or_else(|| "unknown CPU".into());
    let mem_gib = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| t.lines().next().and_then(|l| l.split_whitespace().nth(1)).and_then(|k| k.parse::<f64>().ok()))
        .map_or(0.0, |kib| kib / 1024.0 / 1024.0);
    format!("{cpus} CPUs ({model}), {mem_gib:.0} GiB memory, no GPU used")
}

/// Links to each run's video and Figure 5 view (`learner campaign` makes them), relative to the
/// report when the run lives under it.
fn views_section(out: &Path, run_dirs: &[PathBuf]) -> String {
    let link = |path: PathBuf| path.strip_prefix(out).map_or_else(|_| path.display().to_string(), |p| p.display().to_string());
    let mut lines = Vec::new();
    for dir in run_dirs {
        let name = dir.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let (gif, fig5) = (dir.join(run_dir::REPLAY_GIF), dir.join(run_dir::SELFPRED_DIR).join(run_dir::SELFPRED_FIGURE5_PNG));
        let mut parts = Vec::new();
        if gif.exists() {
            parts.push(format!("[video]({})", link(gif)));
        }
        if fig5.exists() {
            parts.push(format!("[Figure 5 view]({})", link(fig5)));
        }
        let example = dir.join(run_dir::SELFPRED_DIR).join(run_dir::SELFPRED_EXAMPLE_PNG);
        if example.exists() {
            parts.push(format!("[one step's maps]({})", link(example)));
        }
        if !parts.is_empty() {
            lines.push(format!("- {name}: {}", parts.join(" · ")));
        }
    }
    if lines.is_empty() {
        return String::new();
    }
    format!(
        "## The trained agents\n\nEach agent with its final weights in a seeded room: a video (camera beside a plan of the room, the play \
         state and σ of the action taken in the caption), its ego-motion maps drawn around it along its path (the paper's Figure 5), and \
         one step's maps with their axes, the colour scale and the action taken ringed.\n\n{}\n\n",
        lines.join("\n")
    )
}

/// The random-policy variant a self-model variant is judged against: the same world model with a
/// random policy (LF-SP has no LF-RP; its world model trains on what ID-RP's does).
pub fn random_twin(variant: &str) -> Option<&'static str> {
    match variant {
        "ID-SP" | "LF-SP" => Some("ID-RP"),
        "IDRW-SP" => Some("IDRW-RP"),
        _ => None,
    }
}

/// Fill `attention_vs_twin` of every self-model run whose twin (same seed) is among `runs`.
fn attend_against_twins(runs: &mut [RunFigures]) {
    let shares: Vec<Option<f64>> = runs.iter().map(|r| attention::twin_share(&r.play)).collect();
    for i in 0..runs.len() {
        let Some(twin) = random_twin(&runs[i].variant) else { continue };
        let found = runs.iter().zip(&shares).find(|(t, _)| t.variant == twin && t.seed == runs[i].seed);
        if let Some((_, &Some(share))) = found {
            runs[i].attention_vs_twin = attention::against_twin(&runs[i].play, share);
        }
    }
}

pub fn report(args: &ReportArgs) -> Result<()> {
    let mut runs: Vec<RunFigures> = args.run_dirs.iter().map(|d| run_figures(d, args.minutes)).collect::<Result<_>>()?;
    attend_against_twins(&mut runs);
    std::fs::create_dir_all(&args.out)?;
    std::fs::write(args.out.join(REPORT_JSON), serde_json::to_string_pretty(&runs)? + "\n")?;

    let mut md = String::from("# Reproduction of Table 1\n\n");
    let _ = writeln!(md, "Machine: {}.", machine());
    if let Some(w) = args.wall_s {
        let _ = writeln!(md, "Wall time of the whole reproduction: {:.0} minutes.", w / 60.0);
    }
    let trained: Vec<String> =
        runs.iter().filter_map(|r| r.minutes.map(|m| format!("{} {m:.1} min ({} updates)", run_label(r), r.updates))).collect();
    if !trained.is_empty() {
        let _ = writeln!(md, "Learner time per run, as measured from its metrics: {}.", trained.join(", "));
    } else if let Some(m) = args.minutes {
        let _ = writeln!(md, "Each variant trained for {m} minutes.");
    }
    md.push_str("\nAccuracies: the mean of the last three evaluated checkpoints on the ID validation sets; object frequency is the ");
    md.push_str("share of play-state steps over the last tenth of training; transfer figures are test-set figures of ");
    md.push_str("the best (layer, α) per task chosen on validation. `–`: not measured.\n\n");
    md.push_str("With several seeds of a variant a cell shows their mean and range.\n\n");
    md.push_str(&table(&runs));
    if let Some(contrast) = play_contrast(&runs) {
        md.push('\n');
        md.push_str(&contrast);
    }
    md.push_str(&attention_section(&runs));
    md.push_str(&matched::section(&runs));
    md.push_str("\n## Figures\n\n");
    for &name in plot::FIGURES {
        let png = plot::figure_png(name);
        if args.out.join(FIGURES_DIR).join(&png).exists() {
            let _ = writeln!(md, "![{name}]({FIGURES_DIR}/{png})\n");
        }
    }
    for r in &runs {
        let dir = format!("{FIGURES_DIR}/selfpred-{}", r.variant);
        if args.out.join(&dir).join(run_dir::SELFPRED_MAPS_JSON).exists() {
            let _ =
                writeln!(md, "Self-prediction maps of {} (frame | σ over forward speed × yaw rate | σ over pushes): `{dir}/`\n", r.variant);
            let _ = writeln!(md, "![selfpred {}]({dir}/{})\n", r.variant, run_dir::selfpred_step_png(16));
        }
    }
    md.push_str(&views_section(&args.out, &args.run_dirs));
    md.push_str("## How it was made\n\n```sh\n");
    md.push_str(&args.command);
    md.push_str("\n```\n\n");
    if let Some(dir) = args.run_dirs.first() {
        let config = std::fs::read_to_string(run_dir::config_toml(dir)).unwrap_or_default();
        md.push_str(
            "The config of the first run (each run's own is its `config.toml`; they differ in `model.variant`, \
             `training.seed`, the overrides of their plan or command and the service prefix):\n\n```toml\n",
        );
        md.push_str(&config);
        md.push_str("```\n");
    }
    std::fs::write(args.out.join(REPORT_MD), md)?;
    print!("{}", attention_section(&runs));
    Ok(())
}

/// A run as the report names it: its directory, and the variant when the name does not say it.
fn run_label(r: &RunFigures) -> String {
    if r.name.is_empty() || r.name == r.variant { r.variant.clone() } else { format!("{} ({})", r.name, r.variant) }
}

/// One line per run: when it began to attend to objects, and whether it kept on.
fn attention_section(runs: &[RunFigures]) -> String {
    let mut s = format!(
        "\nTime to object attention, learner minutes from the start. Against a fixed share: the end of the first \
         {}-update window whose mean play-state share is at least {:.0}% (a random policy at the paper's push scale: \
         0.2–0.6%). Against the random twin (same seed), where there is one: the first such window at {:.0}× the \
         twin's mean share after its first {} updates, and the fade — the lowest window wholly after attention over \
         the mean share after it (play holds at ≥ 0.5).\n\n",
        attention::WINDOW,
        100.0 * attention::THRESHOLD,
        attention::TWIN_RATIO,
        attention::TWIN_FROM
    );
    for r in runs {
        let mut line = match r.attention {
            Some(a) => format!(
                "{:.1} min, {} updates; {}",
                a.minutes,
                a.updates,
                if a.held { "stayed at or above it to the end" } else { "fell below it later" }
            ),
            None => format!("not reached in {} updates", r.updates),
        };
        if let (Some(twin), Some(a)) = (random_twin(&r.variant), r.attention_vs_twin) {
            let fade = a.fade.map_or("no full window after it".into(), |f| format!("fade {f:.2}"));
            let _ = write!(
                line,
                "; against {twin} seed {} ({:.1}%): {:.1} min, {} updates, {fade}",
                r.seed,
                100.0 * a.twin_share,
                a.minutes,
                a.updates
            );
        }
        let _ = writeln!(s, "- {} ({}, seed {}): {line}", r.name, r.variant, r.seed);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_puts_our_figures_beside_the_papers() {
        let runs = vec![RunFigures { variant: "ID-SP".into(), updates: 10, object_frequency: Some(42.04), ..Default::default() }];
        let t = table(&runs);
        let row = t.lines().find(|l| l.starts_with("| object frequency")).unwrap();
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        // task, then (paper, ours) for IDRW-RP, IDRW-SP, ID-RP, ID-SP, LF-SP.
        assert_eq!(cells[8], "61.1");
        assert_eq!(cells[9], "42.0");
        assert_eq!(cells[3], "–", "IDRW-RP was not run");
    }

    #[test]
    fn a_curious_run_is_timed_against_its_twin_of_the_same_seed_only() {
        let play = |f: fn(u64) -> f64| attention::points((1..=6000).map(|u| (u, u as f64, Some(f(u)))));
        let run = |variant: &str, seed, p: Vec<attention::Point>| RunFigures {
            variant: variant.into(),
            seed,
            updates: 6000,
            attention: attention::time_to_attention(&p),
            play: p,
            ..Default::default()
        };
        let mut runs = vec![
            run("ID-SP", 0, play(|u| if u > 2000 { 0.6 } else { 0.07 })),
            run("ID-RP", 0, play(|_| 0.07)),
            run("ID-SP", 1, play(|_| 0.6)),
            run("LF-SP", 0, play(|_| 0.1)),
        ];
        attend_against_twins(&mut runs);
        let a = runs[0].attention_vs_twin.expect("ID-SP seed 0 has ID-RP seed 0");
        assert!((a.twin_share - 0.07).abs() < 1e-12 && a.updates > 2000 && a.updates < 3000, "{a:?}");
        assert!(runs[0].attention.unwrap().updates <= 2000, "the fixed 5% already counts the twin-level play");
        assert_eq!(runs[1].attention_vs_twin, None, "a random run has no twin");
        assert_eq!(runs[2].attention_vs_twin, None, "no ID-RP of seed 1");
        assert_eq!(runs[3].attention_vs_twin, None, "LF-SP's twin is ID-RP; 10% is under 3x its 7%");
        assert!(attention_section(&runs).contains("against ID-RP seed 0 (7.0%)"));
    }

    #[test]
    fn seeds_of_a_variant_share_a_cell_as_mean_and_range() {
        let run = |variant: &str, freq: f64| RunFigures {
            variant: variant.into(),
            updates: 15000,
            object_frequency: Some(freq),
            ..Default::default()
        };
        let runs = vec![run("ID-SP", 10.0), run("ID-SP", 20.0), run("ID-SP", 30.0), run("ID-RP", 0.5), run("ID-RP", 4.0)];
        let t = table(&runs);
        let row = t.lines().find(|l| l.starts_with("| object frequency")).unwrap();
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        assert_eq!(cells[9], "20.0 (10.0–30.0, 3 seeds)");
        assert_eq!(cells[7], "2.2 (0.5–4.0, 2 seeds)");
        let contrast = play_contrast(&runs).unwrap();
        assert!(
            contrast.contains("**no**") && contrast.contains("lowest ID-SP 10.0%") && contrast.contains("highest ID-RP 4.0%"),
            "{contrast}"
        );
        let runs = vec![run("ID-SP", 13.0), run("ID-RP", 4.0)];
        assert!(play_contrast(&runs).unwrap().contains("**yes**"));
        assert_eq!(play_contrast(&runs[..1]), None);
    }

    #[test]
    fn validation_cells_average_the_last_three_checkpoints() {
        let dir = tempfile::tempdir().unwrap();
        protocol::testing::smoke(&[]).write_resolved(dir.path()).unwrap();
        let mut csv = run_dir::Appender::open(&dir.path().join(run_dir::VALIDATION_CSV), run_dir::ValidationRow::COLUMNS).unwrap();
        for (update, f_acc_hard) in [(1000, 0.9), (4000, 0.4), (2000, 0.1), (3000, 0.1)] {
            csv.append(run_dir::ValidationRow { update, f_acc_hard, ..Default::default() }.cells()).unwrap();
        }
        csv.flush().unwrap();
        let f = run_figures(dir.path(), None).unwrap();
        assert_eq!(f.validated_at, vec![2000, 3000, 4000]);
        assert!((f.f_acc_hard.unwrap() - 20.0).abs() < 1e-9, "{:?}", f.f_acc_hard);
    }

    #[test]
    fn object_frequency_is_the_tail_mean_in_percent() {
        let play = (0..20).map(|i| if i < 18 { 0.0 } else { 0.5 }).collect();
        assert_eq!(object_frequency(&Table::from_columns([(col::PLAY_FREQUENCY, play)])), Some(50.0));
    }

    #[test]
    fn trained_minutes_add_up_over_a_resume() {
        let walls = Table::from_columns([(col::WALL_S, vec![60.0, 1800.0, 3600.0, 5.0, 600.0])]);
        assert_eq!(trained_minutes(&walls), Some(70.0));
        assert_eq!(trained_minutes(&Table::default()), None);
    }
}
