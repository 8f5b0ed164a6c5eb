//! `learner plot`: the paper's training curves as PNGs, several runs per figure — WM training loss,
//! for LF-SP runs the latent-future loss (on a log axis), play-state frequency, for 2-object runs
//! the 2-object frequency and mean agent–object distance, and the easy/hard validation losses when
//! `validation.csv` exists. Like the paper's figures, each run is
//! a light unsmoothed curve under its moving average; several seeds of one variant are thin lines
//! (each seed's moving average) around their mean, drawn bold.
//!
//! Text is drawn with plotters' `ab_glyph` backend from the font of `protocol::font`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use plotters::prelude::*;
use protocol::Config;

use crate::run_dir::{self, Table, col};

/// The figures `learner plot` can draw, by file stem, in the order a report shows them.
pub const FIGURES: &[&str] =
    &["wm_loss", "lf_loss", "play_frequency", "validation_easy", "validation_hard", "play2_frequency", "mean_distance"];

/// The file of figure `name` (one of [`FIGURES`]) in the output directory.
pub fn figure_png(name: &str) -> String {
    debug_assert!(FIGURES.contains(&name), "{name} is not a figure of `learner plot`");
    format!("{name}.png")
}

/// Options of `learner plot`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlotArgs {
    /// A run directory (metrics.csv, config.toml, optionally validation.csv); repeat to compare runs.
    #[arg(long = "run-dir", value_name = "DIR", required = true)]
    pub run_dirs: Vec<PathBuf>,
    /// Where the PNGs go (created).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Moving-average window in rows (default: 1/50 of each curve's rows, at least 1).
    #[arg(long)]
    pub smooth: Option<usize>,
}

const FONT: &str = "sans-serif";
const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// The y axis of a figure. L_LF falls by two orders of magnitude over a run (0.08 to 0.0004 on
/// the cpu profile), so on a linear axis everything after its first few hundred updates is one
/// flat line at zero; its figure is drawn on log10 of the loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scale {
    Linear,
    Log10,
}

impl Scale {
    /// The curves as drawn: unchanged, or log10 of each positive value (a zero or negative value
    /// has no logarithm and is left out; a series left empty is dropped).
    fn apply(self, curves: Vec<Series>) -> Vec<Series> {
        match self {
            Scale::Linear => curves,
            Scale::Log10 => curves
                .into_iter()
                .map(|s| Series {
                    label: s.label,
                    points: s.points.into_iter().filter(|p| p.1 > 0.0).map(|(x, y)| (x, y.log10())).collect(),
                })
                .filter(|s| !s.points.is_empty())
                .collect(),
        }
    }
}

/// Register the font once per process (plotters keeps a `&'static` to its bytes).
fn register_font() -> Result<()> {
    protocol::font::register_with_plotters(FONT).map_err(anyhow::Error::msg)
}

/// One run's curves and how it is labelled.
struct Run {
    /// The variant (with its horizon where the runs drawn have several): runs of one label (its
    /// seeds) are drawn as one group.
    label: String,
    horizon: usize,
    n_objects: usize,
    metrics: Table,
    validation: Option<Table>,
}

/// One curve: (update, value) points with finite values.
struct Series {
    label: String,
    points: Vec<(f64, f64)>,
}

/// The curves of one variant: one run, or its seeds.
struct Group {
    label: String,
    members: Vec<Series>,
}

/// Curves grouped by label, in order of first appearance.
fn groups(curves: Vec<Series>) -> Vec<Group> {
    let mut out: Vec<Group> = Vec::new();
    for s in curves {
        match out.iter_mut().find(|g| g.label == s.label) {
            Some(g) => g.members.push(s),
            None => out.push(Group { label: s.label.clone(), members: vec![s] }),
        }
    }
    out
}

/// The mean of several smoothed curves at the updates every one of them has.
fn mean_curve(curves: &[Vec<(f64, f64)>]) -> Vec<(f64, f64)> {
    let mut at: std::collections::BTreeMap<i64, (f64, usize)> = std::collections::BTreeMap::new();
    for c in curves {
        for &(x, y) in c {
            let e = at.entry(x.round() as i64).or_insert((0.0, 0));
            (e.0, e.1) = (e.0 + y, e.1 + 1);
        }
    }
    at.into_iter().filter(|(_, (_, n))| *n == curves.len()).map(|(x, (sum, n))| (x as f64, sum / n as f64)).collect()
}

fn smoothed(s: &Series, window: Option<usize>) -> Vec<(f64, f64)> {
    let ys: Vec<f64> = s.points.iter().map(|p| p.1).collect();
    let smooth = moving_average(&ys, window.unwrap_or(ys.len() / 50).max(1));
    s.points.iter().map(|p| p.0).zip(smooth).collect()
}

fn series(label: &str, table: &Table, x: &str, y: &str) -> Option<Series> {
    let (xs, ys) = (table.column(x)?, table.column(y)?);
    let mut points: Vec<(f64, f64)> = xs.iter().zip(ys).filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (*a, *b)).collect();
    // Rows arrive out of order when checkpoints are evaluated after the fact (`learner validate`).
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    (!points.is_empty()).then(|| Series { label: label.to_string(), points })
}

/// Centred moving average over `window` points (shrinking at the ends).
pub fn moving_average(values: &[f64], window: usize) -> Vec<f64> {
    let half = window.max(1) / 2;
    let mut prefix = vec![0.0; values.len() + 1];
    for (i, v) in values.iter().enumerate() {
        prefix[i + 1] = prefix[i] + v;
    }
    (0..values.len())
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(half), (i + half + 1).min(values.len()));
            (prefix[hi] - prefix[lo]) / (hi - lo) as f64
        })
        .collect()
}

/// One PNG: every series light, its moving average bold, a legend of labels.
/// `window` None: 1/50 of each curve's points, so sparse validation curves are not flattened.
/// With `Scale::Log10` the curves hold log10 values (`Scale::apply`) and the ticks show the loss.
fn draw(path: &Path, title: &str, y_label: &str, scale: Scale, curves: &[Series], window: Option<usize>) -> Result<()> {
    let (mut x_max, mut y_min, mut y_max) = (1.0f64, f64::INFINITY, f64::NEG_INFINITY);
    for s in curves {
        for &(x, y) in &s.points {
            (x_max, y_min, y_max) = (x_max.max(x), y_min.min(y), y_max.max(y));
        }
    }
    if y_min == y_max {
        (y_min, y_max) = (y_min - 0.5, y_max + 0.5);
    }
    let pad = 0.05 * (y_max - y_min);
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    let fail = |e: String| anyhow::anyhow!("drawing {}: {e}", path.display());
    root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 28))
        .margin(16)
        .margin_right(40)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..x_max, (y_min - pad)..(y_max + pad))
        .map_err(|e| fail(e.to_string()))?;
    let x_ticks = |x: &f64| format!("{x:.0}");
    let log_ticks = |y: &f64| format!("{:.0e}", 10f64.powf(*y));
    let mut mesh = chart.configure_mesh();
    mesh.x_desc("update")
        .x_label_formatter(&x_ticks)
        .y_desc(y_label)
        .label_style((FONT, 18))
        .axis_desc_style((FONT, 20))
        .light_line_style(RGBColor(235, 235, 235));
    if scale == Scale::Log10 {
        mesh.y_label_formatter(&log_ticks);
    }
    mesh.draw().map_err(|e| fail(e.to_string()))?;
    for (i, g) in groups(curves.iter().map(|c| Series { label: c.label.clone(), points: c.points.clone() }).collect()).iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let (bold, label) = if let [only] = g.members.as_slice() {
            chart.draw_series(LineSeries::new(only.points.iter().copied(), color.mix(0.25))).map_err(|e| fail(e.to_string()))?;
            (smoothed(only, window), g.label.clone())
        } else {
            let each: Vec<Vec<(f64, f64)>> = g.members.iter().map(|m| smoothed(m, window)).collect();
            for c in &each {
                chart.draw_series(LineSeries::new(c.iter().copied(), color.mix(0.45).stroke_width(1))).map_err(|e| fail(e.to_string()))?;
            }
            (mean_curve(&each), format!("{} (mean of {} seeds)", g.label, g.members.len()))
        };
        chart
            .draw_series(LineSeries::new(bold, color.stroke_width(3)))
            .map_err(|e| fail(e.to_string()))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 18))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| fail(e.to_string()))?;
    root.present().map_err(|e| fail(e.to_string()))?;
    Ok(())
}

/// Read a run directory; its legend label is the config's variant.
fn read_run(dir: &Path) -> Result<Run> {
    let config = Config::load(&run_dir::config_toml(dir), &[]).with_context(|| format!("reading the config of run {}", dir.display()))?;
    // The table's errors name its path.
    let read = |path: PathBuf| Table::read(&path).map_err(anyhow::Error::from);
    let validation_path = dir.join(run_dir::VALIDATION_CSV);
    Ok(Run {
        label: config.model.variant.to_string(),
        horizon: config.policy.horizon,
        n_objects: config.playroom.n_objects,
        metrics: read(dir.join(run_dir::METRICS_CSV))?,
        validation: if validation_path.exists() { Some(read(validation_path)?) } else { None },
    })
}

/// A variant drawn at more than one horizon (ID-SP at T = 5 and T = 40, as the two-object runs
/// compare) gets the horizon in its label, so its horizons are separate groups.
fn label_horizons(runs: &mut [Run]) {
    let variants: Vec<String> = runs.iter().map(|r| r.label.clone()).collect();
    for (i, variant) in variants.iter().enumerate() {
        let several = runs.iter().zip(&variants).any(|(r, v)| v == variant && r.horizon != runs[i].horizon);
        if several {
            runs[i].label = format!("{variant}, T = {}", runs[i].horizon);
        }
    }
}

/// Entry point of `learner plot`; returns the PNGs written.
pub fn plot(args: &PlotArgs) -> Result<Vec<PathBuf>> {
    register_font()?;
    // Runs of one variant share a colour and a legend entry: their seeds around their mean.
    let mut runs: Vec<Run> = args.run_dirs.iter().map(|d| read_run(d)).collect::<Result<_>>()?;
    label_horizons(&mut runs);
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;

    let mut figures: Vec<(&str, &str, &str, Scale, Vec<Series>)> = Vec::new();
    let metric = |column: &str, two_objects: bool| -> Vec<Series> {
        runs.iter().filter(|r| !two_objects || r.n_objects == 2).filter_map(|r| series(&r.label, &r.metrics, col::UPDATE, column)).collect()
    };
    figures.push(("wm_loss", "World-model training loss (L_ID)", "loss", Scale::Linear, metric(col::LOSS_ID, false)));
    figures.push(("lf_loss", "Latent-future training loss (L_LF)", "loss (log scale)", Scale::Log10, metric(col::LOSS_LF, false)));
    figures.push((
        "play_frequency",
        "Play-state frequency (>= 1 object actionable)",
        "share of steps",
        Scale::Linear,
        metric(col::PLAY_FREQUENCY, false),
    ));
    figures.push((
        "play2_frequency",
        "2-object frequency (2 objects actionable)",
        "share of steps",
        Scale::Linear,
        metric(col::PLAY2_FREQUENCY, true),
    ));
    figures.push(("mean_distance", "Mean agent-object distance", "metres", Scale::Linear, metric(col::MEAN_DISTANCE, true)));
    for set in ["easy", "hard"] {
        let mut curves = Vec::new();
        for r in &runs {
            let Some(v) = &r.validation else { continue };
            for column in v.matching(&["loss", set]) {
                let label = if column.contains("lf") { format!("{} ({column})", r.label) } else { r.label.clone() };
                curves.extend(series(&label, v, col::UPDATE, &column));
            }
        }
        let (name, title) = if set == "easy" {
            ("validation_easy", "ID validation loss, easy set")
        } else {
            ("validation_hard", "ID validation loss, hard set")
        };
        figures.push((name, title, "loss", Scale::Linear, curves));
    }

    let mut written = Vec::new();
    for (name, title, y_label, scale, curves) in figures {
        let curves = scale.apply(curves);
        if curves.is_empty() {
            tracing::debug!(figure = name, "no data; skipped");
            continue;
        }
        let path = args.out.join(figure_png(name));
        draw(&path, title, y_label, scale, &curves, args.smooth)?;
        println!("wrote {}", path.display());
        written.push(path);
    }
    anyhow::ensure!(!written.is_empty(), "no curves to draw in {:?}", args.run_dirs);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn make_run(root: &Path, name: &str, variant: &str, n_objects: usize, loss_scale: f64) -> PathBuf {
        let dir = root.join(name);
        let sets = [format!("model.variant=\"{variant}\""), format!("playroom.n_objects={n_objects}")];
        protocol::testing::smoke(&[sets[0].as_str(), sets[1].as_str()]).write_resolved(&dir).unwrap();
        let header = [col::UPDATE, col::WALL_S, col::LOSS_ID, col::LOSS_LF, col::PLAY_FREQUENCY, col::PLAY2_FREQUENCY, col::MEAN_DISTANCE];
        let mut csv = run_dir::Appender::open(&dir.join(run_dir::METRICS_CSV), &header).unwrap();
        for u in 1..=300 {
            let noise = ((u * 7919) % 13) as f64 / 13.0 - 0.5;
            let loss = loss_scale * (1.0 + 2.0 / (1.0 + u as f64 / 30.0)) + 0.1 * noise;
            // A NaN is an empty cell, as the learner writes a non-finite value.
            let play = if u % 50 == 0 { f64::NAN } else { 0.1 + 0.001 * u as f64 + 0.05 * noise };
            let values = [u as f64, u as f64 * 0.1, loss, f64::NAN, play, 0.02 + 0.01 * noise, 2.0 - 0.003 * u as f64];
            csv.append(values.map(run_dir::table::cell)).unwrap();
        }
        csv.flush().unwrap();
        dir
    }

    fn is_nonblank_png(path: &Path) -> bool {
        let bytes = std::fs::read(path).unwrap();
        // The PNG signature, and more than a blank image compresses to.
        bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 10_000
    }

    #[test]
    fn a_variant_at_two_horizons_is_labelled_by_horizon_and_one_at_one_horizon_is_not() {
        let run = |label: &str, horizon| Run { label: label.into(), horizon, n_objects: 2, metrics: Table::default(), validation: None };
        let mut runs = vec![run("ID-SP", 40), run("ID-SP", 5), run("ID-SP", 40), run("LF-SP", 40)];
        label_horizons(&mut runs);
        let labels: Vec<&str> = runs.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(labels, ["ID-SP, T = 40", "ID-SP, T = 5", "ID-SP, T = 40", "LF-SP"]);
    }

    #[test]
    fn a_series_runs_in_update_order_whatever_the_row_order() {
        let table = Table::from_columns([(col::UPDATE, vec![1000.0, 3000.0, 2000.0]), (col::EASY_LOSS, vec![0.5, 0.3, 0.4])]);
        let s = series("x", &table, col::UPDATE, col::EASY_LOSS).unwrap();
        assert_eq!(s.points, vec![(1000.0, 0.5), (2000.0, 0.4), (3000.0, 0.3)]);
    }

    #[test]
    fn curves_of_two_runs_become_pngs() {
        let root = tempfile::tempdir().unwrap();
        let a = make_run(root.path(), "a", "ID-SP", 2, 0.5);
        let b = make_run(root.path(), "b", "ID-RP", 1, 0.4);
        let mut validation = run_dir::Appender::open(&b.join(run_dir::VALIDATION_CSV), run_dir::ValidationRow::COLUMNS).unwrap();
        for (update, easy_loss, hard_loss) in [(100, 0.6, 0.9), (200, 0.5, 0.8), (300, 0.45, 0.7)] {
            validation.append(run_dir::ValidationRow { update, easy_loss, hard_loss, ..Default::default() }.cells()).unwrap();
        }
        validation.flush().unwrap();
        let out = root.path().join("plots");
        let written = plot(&PlotArgs { run_dirs: vec![a, b], out: out.clone(), smooth: None }).unwrap();
        let names: Vec<String> = written.iter().map(|p| p.file_name().unwrap().to_string_lossy().into()).collect();
        // No loss_lf values anywhere → no LF figure; 2-object figures from run a only.
        assert_eq!(
            names,
            ["wm_loss.png", "play_frequency.png", "play2_frequency.png", "mean_distance.png", "validation_easy.png", "validation_hard.png"]
        );
        for p in &written {
            assert!(is_nonblank_png(p), "{} is empty or blank", p.display());
        }
    }

    #[test]
    fn seeds_of_a_variant_are_one_group_drawn_around_their_mean() {
        let curve =
            |label: &str, ys: &[f64]| Series { label: label.into(), points: ys.iter().enumerate().map(|(i, &y)| (i as f64, y)).collect() };
        let g = groups(vec![curve("ID-SP", &[1.0, 2.0]), curve("ID-RP", &[0.0]), curve("ID-SP", &[3.0, 4.0, 5.0])]);
        assert_eq!(g.iter().map(|g| (g.label.as_str(), g.members.len())).collect::<Vec<_>>(), [("ID-SP", 2), ("ID-RP", 1)]);
        let mean = mean_curve(&[g[0].members[0].points.clone(), g[0].members[1].points.clone()]);
        assert_eq!(mean, vec![(0.0, 2.0), (1.0, 3.0)], "only the updates both seeds have");
        let root = tempfile::tempdir().unwrap();
        let seeds: Vec<PathBuf> = (0..3).map(|k| make_run(root.path(), &format!("s{k}"), "ID-SP", 1, 0.4 + 0.05 * k as f64)).collect();
        let written = plot(&PlotArgs { run_dirs: seeds, out: root.path().join("plots"), smooth: None }).unwrap();
        assert!(written.iter().all(|p| is_nonblank_png(p)));
    }

    #[test]
    fn a_log_scale_takes_log10_and_leaves_out_what_has_none() {
        let s =
            |label: &str, ys: &[f64]| Series { label: label.into(), points: ys.iter().enumerate().map(|(i, &y)| (i as f64, y)).collect() };
        let drawn = Scale::Log10.apply(vec![s("LF-SP", &[0.1, 0.0, 0.001, -1.0]), s("empty", &[0.0])]);
        assert_eq!(drawn.len(), 1, "a series with no positive value is dropped");
        let ys: Vec<f64> = drawn[0].points.iter().map(|p| p.1).collect();
        assert_eq!(drawn[0].points.iter().map(|p| p.0).collect::<Vec<_>>(), [0.0, 2.0]);
        assert!((ys[0] + 1.0).abs() < 1e-12 && (ys[1] + 3.0).abs() < 1e-12, "{ys:?}");
        assert_eq!(Scale::Linear.apply(vec![s("ID-SP", &[0.0, -1.0])])[0].points.len(), 2);
    }

    #[test]
    fn an_lf_run_gets_a_figure_of_its_own_loss() {
        let root = tempfile::tempdir().unwrap();
        let dir = make_run(root.path(), "lf", "LF-SP", 1, 0.3);
        // L_LF from 10 down to 1e-4 over the run, as on the cpu profile, with a zero row.
        std::fs::remove_file(dir.join(run_dir::METRICS_CSV)).unwrap();
        let header = [col::UPDATE, col::WALL_S, col::LOSS_ID, col::LOSS_LF, col::PLAY_FREQUENCY];
        let mut csv = run_dir::Appender::open(&dir.join(run_dir::METRICS_CSV), &header).unwrap();
        for u in 1..=300 {
            let lf = if u == 150 { 0.0 } else { 10f64.powf(1.0 - 5.0 * u as f64 / 300.0) };
            csv.append([u as f64, u as f64 * 0.1, 0.3, lf, 0.01].map(run_dir::table::cell)).unwrap();
        }
        csv.flush().unwrap();
        let written = plot(&PlotArgs { run_dirs: vec![dir], out: root.path().join("plots"), smooth: None }).unwrap();
        let lf = written.iter().find(|p| p.ends_with("lf_loss.png")).expect("an lf_loss figure");
        assert!(is_nonblank_png(lf));
    }

    #[test]
    fn the_moving_average_smooths_and_keeps_the_length() {
        let v = [0.0, 10.0, 0.0, 10.0, 0.0];
        let m = moving_average(&v, 3);
        assert_eq!(m.len(), 5);
        assert_eq!(m[0], 5.0);
        assert!((m[2] - 20.0 / 3.0).abs() < 1e-12);
        assert_eq!(moving_average(&v, 1), v.to_vec());
    }
}
