//! Loss-bin calibration, by the supplement's rule: C should lie above almost all ego-motion losses,
//! below almost all object-play losses of a random-policy model after its first 10–30k steps.
//!
//! The data: with `evaluation.record_losses = true` the learner appends, for every slice it accepts,
//! the recorded world-model loss l_{t+1} (the loss on a_t, computed by the actor at acting time) and
//! whether o_t — the frame a_t acts on — is a play state, to `losses.csv` (`LossLog`). Anchors are
//! drawn at random, so one step can arrive in several slices; `learner calibrate` keeps each
//! (actor, incarnation, step) once, splits the losses into ego-motion steps and play steps, prints
//! both distributions and proposes c = the midpoint between the 95th percentile of ego-motion losses
//! and the 5th percentile of play losses — or says that they overlap.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use protocol::wire::{HistorySlice, SliceHeader, SliceLayout};
use serde::Serialize;

use crate::run_dir::{self, LossRow};

/// The paper's 2-object ID-SP bins {0.28, 0.44, 0.59} as multiples of their first: how |C| = 3 spreads.
pub const PAPER_SPREAD: [f64; 3] = [1.0, 0.44 / 0.28, 0.59 / 0.28];

/// `losses.csv` of a run directory, appended to (a resumed run continues it).
pub struct LossLog {
    csv: run_dir::Appender,
}

impl LossLog {
    pub fn open(dir: &Path) -> std::io::Result<LossLog> {
        std::fs::create_dir_all(dir)?;
        Ok(LossLog { csv: run_dir::Appender::open(&dir.join(run_dir::LOSSES_CSV), LossRow::COLUMNS)? })
    }

    /// One accepted slice: its l_{t+1} and whether o_t is a play state. A slice that does not decode
    /// is skipped (the batcher has refused and counted it already).
    pub fn record(&mut self, header: &SliceHeader, payload: &[u8], layout: &SliceLayout) -> std::io::Result<()> {
        let Ok(slice) = HistorySlice::decode(header, payload, layout, usize::MAX) else { return Ok(()) };
        let (Some(loss), play) = (slice.losses.first(), slice.truth[1].is_play_state()) else { return Ok(()) };
        let row = LossRow {
            actor: header.actor_id,
            incarnation: header.incarnation,
            step: header.step,
            policy_version: header.policy_version,
            loss: f64::from(*loss),
            play: u8::from(play),
        };
        self.csv.append(row.cells())
    }
}

/// Options of `learner calibrate`.
#[derive(Debug, Clone, clap::Args)]
pub struct CalibrateArgs {
    /// Run directory of a short ID-RP run made with `--set evaluation.record_losses=true`.
    #[arg(long, value_name = "DIR")]
    pub run_dir: PathBuf,
    /// Ignore slices acted with weights older than this policy_version (the rule looks at a model
    /// "after its first 10–30k steps"; at 48 env steps per update, 10k steps ≈ 200 updates).
    #[arg(long, default_value_t = 0)]
    pub min_policy_version: u64,
    /// Quantile of ego-motion losses C must lie above, and 1 − it of play losses it must lie below.
    #[arg(long, default_value_t = 0.05)]
    pub tail: f64,
    /// Also split the losses by policy_version into windows of this many updates and print, per
    /// window, the share of ego-motion and of play losses above the run's `policy.loss_bins`: does
    /// the high bin stay reachable as the world model learns? 0: off.
    #[arg(long, default_value_t = 0, value_name = "UPDATES")]
    pub windows: u64,
    /// Calibrate C for `policy.loss_scale = "batch_median"`: each loss over the median of the
    /// losses in its window of this many updates (about the span a training batch draws from:
    /// history_len steps per actor, 48 env steps per update, ~80 on the cpu profile). Writes
    /// calibration-batch-median.json.
    #[arg(long, value_name = "UPDATES")]
    pub relative: Option<u64>,
}

/// Quantiles of one distribution.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub count: usize,
    pub mean: f64,
    /// (q, value) for q in 0.05, 0.25, 0.5, 0.75, 0.95.
    pub quantiles: Vec<(f64, f64)>,
}

/// What the rule proposes.
#[derive(Debug, Clone, Serialize)]
pub struct Proposal {
    /// The (1 − tail) quantile of ego-motion losses and the tail quantile of play losses.
    pub ego_upper: f64,
    pub play_lower: f64,
    pub separated: bool,
    /// |C| = 1: the midpoint; None when the distributions overlap.
    pub c1: Option<f64>,
    /// |C| = 3: c1 times the paper's 2-object spread.
    pub c3: Option<[f64; 3]>,
    /// The threshold that misclassifies the smallest share of ego-motion plus play losses: a hint
    /// for overlapping distributions, not a rule-based C.
    pub best_split: Option<f64>,
    pub note: String,
}

#[derive(Debug, Serialize)]
pub struct Calibration {
    pub run_dir: PathBuf,
    pub min_policy_version: u64,
    /// `--relative`: the window (updates) each loss was divided by the median of; losses are then
    /// in multiples of it, as C is under `policy.loss_scale = "batch_median"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relative: Option<u64>,
    pub tail: f64,
    pub ego_motion: Summary,
    pub play: Summary,
    pub proposal: Proposal,
    /// `--windows`: the losses over training against the run's loss bins.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub windows: Vec<Window>,
}

/// The losses of one window of policy_versions against the run's loss bins C.
#[derive(Debug, Clone, Serialize)]
pub struct Window {
    /// policy_versions [from, to).
    pub from: u64,
    pub to: u64,
    pub ego_count: usize,
    pub play_count: usize,
    pub ego_median: f64,
    pub play_median: f64,
    /// Per bin edge c of `policy.loss_bins`: the share of ego-motion losses above c.
    pub ego_above: Vec<f64>,
    /// Per bin edge c: the share of play losses above c.
    pub play_above: Vec<f64>,
}

/// Split recorded (policy_version, loss, play) steps into windows of `width` updates; windows
/// without a step are left out.
pub fn windows(records: &[Record], width: u64, bins: &[f64]) -> Vec<Window> {
    // NaN for a class without a step: "none above" would read as a measured 0%.
    let above = |v: &[f64], c: f64| if v.is_empty() { f64::NAN } else { v.iter().filter(|&&x| x > c).count() as f64 / v.len() as f64 };
    let mut by_window: std::collections::BTreeMap<u64, (Vec<f64>, Vec<f64>)> = Default::default();
    for r in records {
        let (ego, play) = by_window.entry(r.policy_version / width.max(1)).or_default();
        if r.play { play.push(r.loss) } else { ego.push(r.loss) }
    }
    by_window
        .into_iter()
        .map(|(k, (mut ego, mut play))| {
            let (from, to) = (k * width, (k + 1) * width);
            ego.sort_by(f64::total_cmp);
            play.sort_by(f64::total_cmp);
            Window {
                from,
                to,
                ego_count: ego.len(),
                play_count: play.len(),
                ego_median: quantile(&ego, 0.5),
                play_median: quantile(&play, 0.5),
                ego_above: bins.iter().map(|&c| above(&ego, c)).collect(),
                play_above: bins.iter().map(|&c| above(&play, c)).collect(),
            }
        })
        .collect()
}

fn windows_table(windows: &[Window], bins: &[f64]) -> String {
    let edges: Vec<String> = bins.iter().map(|c| format!("{c}")).collect();
    let mut s = format!(
        "losses over training against C = {{{}}} (share above each edge; play share of the recorded steps)\n{:>13} {:>7} {:>6} {:>9} {:>9}  {:<16} {:<16}\n",
        edges.join(", "),
        "updates",
        "steps",
        "play",
        "ego med",
        "play med",
        "ego > C",
        "play > C"
    );
    let pct =
        |v: &[f64]| v.iter().map(|x| if x.is_nan() { "-".into() } else { format!("{:.1}%", 100.0 * x) }).collect::<Vec<_>>().join(" ");
    for w in windows {
        let n = w.ego_count + w.play_count;
        s += &format!(
            "{:>6}-{:<6} {n:>7} {:>5.1}% {:>9.4} {:>9.4}  {:<16} {:<16}\n",
            w.from,
            w.to,
            100.0 * w.play_count as f64 / n as f64,
            w.ego_median,
            w.play_median,
            pct(&w.ego_above),
            pct(&w.play_above)
        );
    }
    s
}

/// Linear-interpolation quantile of sorted values.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

fn summary(sorted: &[f64]) -> Summary {
    Summary {
        count: sorted.len(),
        mean: sorted.iter().sum::<f64>() / sorted.len().max(1) as f64,
        quantiles: [0.05, 0.25, 0.5, 0.75, 0.95].iter().map(|&q| (q, quantile(sorted, q))).collect(),
    }
}

/// The rule for C (module docs) on two loss samples (any order).
pub fn propose(ego: &[f64], play: &[f64], tail: f64) -> Proposal {
    let (mut ego, mut play) = (ego.to_vec(), play.to_vec());
    ego.sort_by(f64::total_cmp);
    play.sort_by(f64::total_cmp);
    let (ego_upper, play_lower) = (quantile(&ego, 1.0 - tail), quantile(&play, tail));
    let best_split = best_split(&ego, &play);
    if ego.is_empty() || play.is_empty() {
        let note = format!("no {} losses: record a longer run", if ego.is_empty() { "ego-motion" } else { "play" });
        return Proposal { ego_upper, play_lower, separated: false, c1: None, c3: None, best_split, note };
    }
    if ego_upper < play_lower {
        let c = 0.5 * (ego_upper + play_lower);
        let note = format!(
            "separated: {:.0}% of ego-motion losses lie below {ego_upper:.4} and {:.0}% of play losses above {play_lower:.4}; C = {{{c:.4}}}",
            100.0 * (1.0 - tail),
            100.0 * (1.0 - tail)
        );
        Proposal { ego_upper, play_lower, separated: true, c1: Some(c), c3: Some(PAPER_SPREAD.map(|k| k * c)), best_split, note }
    } else {
        let note = format!(
            "overlap: the {:.0}th percentile of ego-motion losses ({ego_upper:.4}) is not below the {:.0}th percentile of play losses ({play_lower:.4}); no C fits the rule",
            100.0 * (1.0 - tail),
            100.0 * tail
        );
        Proposal { ego_upper, play_lower, separated: false, c1: None, c3: None, best_split, note }
    }
}

/// argmin over thresholds c of (share of ego > c) + (share of play ≤ c), both sorted.
fn best_split(ego: &[f64], play: &[f64]) -> Option<f64> {
    if ego.is_empty() || play.is_empty() {
        return None;
    }
    let cost = |c: f64| {
        let ego_above = ego.len() - ego.partition_point(|&x| x <= c);
        let play_below = play.partition_point(|&x| x <= c);
        ego_above as f64 / ego.len() as f64 + play_below as f64 / play.len() as f64
    };
    ego.iter().chain(play).copied().min_by(|&a, &b| cost(a).total_cmp(&cost(b)))
}

/// One recorded step of `losses.csv`: l_{t+1}, whether o_t is a play state, the weights it acted with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Record {
    pub policy_version: u64,
    pub loss: f64,
    pub play: bool,
}

/// The losses of `losses.csv`: (ego-motion, play), each step once.
pub fn read_losses(path: &Path, min_policy_version: u64) -> Result<(Vec<f64>, Vec<f64>)> {
    Ok(split(&read_records(path, min_policy_version)?))
}

/// Every loss over the median of all losses in its window of `width` policy_versions (record
/// order kept): the unit of `policy.loss_scale = "batch_median"`.
pub fn relative(records: &[Record], width: u64) -> Vec<Record> {
    let key = |r: &Record| r.policy_version / width.max(1);
    let mut by_window: std::collections::BTreeMap<u64, Vec<f64>> = Default::default();
    for r in records {
        by_window.entry(key(r)).or_default().push(r.loss);
    }
    let medians: std::collections::BTreeMap<u64, f64> = by_window
        .into_iter()
        .map(|(k, mut v)| {
            v.sort_by(f64::total_cmp);
            (k, quantile(&v, 0.5))
        })
        .collect();
    // A window whose median loss is 0 has no scale to measure in: its losses are left out.
    records.iter().filter(|r| medians[&key(r)] > 0.0).map(|r| Record { loss: r.loss / medians[&key(r)], ..*r }).collect()
}

/// Losses of ego-motion steps and of play steps, in record order.
fn split<'a>(records: impl IntoIterator<Item = &'a Record>) -> (Vec<f64>, Vec<f64>) {
    let (mut ego, mut play) = (Vec::new(), Vec::new());
    for r in records {
        if r.play { play.push(r.loss) } else { ego.push(r.loss) }
    }
    (ego, play)
}

/// The steps of `losses.csv`, each once, in file order. A run still writing (or one killed
/// mid-line) leaves an unterminated last line: not a row yet.
pub fn read_records(path: &Path, min_policy_version: u64) -> Result<Vec<Record>> {
    let (rows, header, bad) = run_dir::table::rows::<LossRow>(path)
        .with_context(|| format!("reading {} (record it with --set evaluation.record_losses=true)", path.display()))?;
    let columns = LossRow::COLUMNS.join(",");
    anyhow::ensure!(header.iter().eq(LossRow::COLUMNS.iter().copied()), "{} does not start with `{columns}`", path.display());
    if let Some(line) = bad.first() {
        anyhow::bail!("{} line {line}: not a `{columns}` row ({} such lines)", path.display(), bad.len());
    }
    let mut seen = HashSet::new();
    Ok(rows
        .into_iter()
        .filter(|r| r.policy_version >= min_policy_version && seen.insert((r.actor, r.incarnation, r.step)))
        .map(|r| Record { policy_version: r.policy_version, loss: r.loss, play: r.play != 0 })
        .collect())
}

/// Both distributions as one text histogram (shares of each, so unequal counts compare).
pub fn histogram(ego: &[f64], play: &[f64], bins: usize) -> String {
    let mut all: Vec<f64> = ego.iter().chain(play).copied().collect();
    all.sort_by(f64::total_cmp);
    if all.is_empty() {
        return "no losses\n".into();
    }
    // Up to the 99.5th percentile, so one outlier does not squash every bar into the first bin.
    let (lo, hi) = (all[0], quantile(&all, 0.995).max(all[0] + 1e-9));
    let width = (hi - lo) / bins as f64;
    let count = |v: &[f64]| {
        let mut c = vec![0usize; bins];
        for &x in v {
            c[(((x - lo) / width) as usize).min(bins - 1)] += 1;
        }
        c.into_iter().map(|k| k as f64 / v.len().max(1) as f64).collect::<Vec<_>>()
    };
    let (e, p) = (count(ego), count(play));
    let peak = e.iter().chain(&p).copied().fold(1e-12, f64::max);
    let bar = |share: f64| "#".repeat((30.0 * share / peak).round() as usize);
    let mut s = format!("{:>19}  {:<30} {:>6}  {:<30} {:>6}\n", "loss", "ego-motion", "", "play", "");
    for b in 0..bins {
        let from = lo + b as f64 * width;
        s += &format!(
            "{:>8.4}-{:<10.4} {:<30} {:>5.1}%  {:<30} {:>5.1}%\n",
            from,
            from + width,
            bar(e[b]),
            100.0 * e[b],
            bar(p[b]),
            100.0 * p[b]
        );
    }
    s
}

/// Entry point of `learner calibrate`.
pub fn calibrate(args: &CalibrateArgs) -> Result<Calibration> {
    anyhow::ensure!(args.tail > 0.0 && args.tail < 0.5, "--tail must lie in (0, 0.5)");
    anyhow::ensure!(args.relative != Some(0), "--relative must be at least 1 update");
    let mut records = read_records(&args.run_dir.join(run_dir::LOSSES_CSV), args.min_policy_version)?;
    if let Some(width) = args.relative {
        records = relative(&records, width);
        println!("losses over the median of their {width}-update window (C for policy.loss_scale = \"batch_median\")");
    }
    let (mut ego, mut play) = split(&records);
    ego.sort_by(f64::total_cmp);
    play.sort_by(f64::total_cmp);
    let proposal = propose(&ego, &play, args.tail);
    let (bins, windows) = if args.windows > 0 {
        let config = run_dir::config_toml(&args.run_dir);
        let bins = protocol::Config::load(&config, &[])
            .with_context(|| format!("reading the run's loss bins from {}", config.display()))?
            .policy
            .loss_bins;
        let windows = windows(&records, args.windows, &bins);
        (bins, windows)
    } else {
        (Vec::new(), Vec::new())
    };
    let calibration = Calibration {
        run_dir: args.run_dir.clone(),
        min_policy_version: args.min_policy_version,
        relative: args.relative,
        tail: args.tail,
        ego_motion: summary(&ego),
        play: summary(&play),
        proposal,
        windows,
    };
    println!("{}", histogram(&ego, &play, 20));
    for (name, s) in [("ego-motion", &calibration.ego_motion), ("play", &calibration.play)] {
        let q: Vec<String> = s.quantiles.iter().map(|(q, v)| format!("q{:02.0} {v:.4}", 100.0 * q)).collect();
        println!("{name:<11} n {:>7}  mean {:.4}  {}", s.count, s.mean, q.join("  "));
    }
    let p = &calibration.proposal;
    println!("{}", p.note);
    if let Some(c3) = p.c3 {
        println!("|C| = 3 (the paper's 2-object spread): {{{:.4}, {:.4}, {:.4}}}", c3[0], c3[1], c3[2]);
    }
    if let Some(b) = p.best_split {
        println!("fewest misclassified at c = {b:.4} (a hint, not the rule)");
    }
    if !calibration.windows.is_empty() {
        print!("{}", windows_table(&calibration.windows, &bins));
    }
    let path = args.run_dir.join(if args.relative.is_some() { run_dir::CALIBRATION_RELATIVE_JSON } else { run_dir::CALIBRATION_JSON });
    // Atomic: the campaign reads it back (`proposed_c`) to train the next run with.
    protocol::atomic::write(&path, (serde_json::to_string_pretty(&calibration)? + "\n").as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    println!("wrote {}", path.display());
    Ok(calibration)
}

/// The C a run's calibration proposes (|C| = 1, the rule's midpoint), and the policy_version it
/// read the losses from; `Ok((_, None))` when the two distributions overlap. Read as loose JSON:
/// the windows may hold NaN, which serde_json writes as null.
pub fn proposed_c(run_dir: &Path) -> Result<(u64, Option<f64>)> {
    let (from, proposal) = read_proposal(&run_dir.join(run_dir::CALIBRATION_JSON))?;
    Ok((from, proposal["c1"].as_f64()))
}

/// The C a relative calibration (`--relative`, in multiples of the window median) proposes: the
/// rule's midpoint, or where ego-motion and play losses overlap (as a latent-future model's do) the
/// half of the rule that can hold — above all but `tail` of the ego-motion losses.
pub fn proposed_relative_c(run_dir: &Path, width: u64) -> Result<(u64, f64)> {
    let path = run_dir.join(run_dir::CALIBRATION_RELATIVE_JSON);
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let made_with: Option<u64> = serde_json::from_str::<serde_json::Value>(&text).ok().and_then(|j| j["relative"].as_u64());
    anyhow::ensure!(made_with == Some(width), "{} was made with windows of {made_with:?} updates, not {width}", path.display());
    let (from, proposal) = read_proposal(&path)?;
    let c = proposal["c1"].as_f64().or(proposal["ego_upper"].as_f64());
    Ok((from, c.with_context(|| format!("{}: no ego-motion losses to place C above", path.display()))?))
}

fn read_proposal(path: &Path) -> Result<(u64, serde_json::Value)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut json: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let min_policy_version = json["min_policy_version"].as_u64().with_context(|| format!("{}: no min_policy_version", path.display()))?;
    Ok((min_policy_version, json["proposal"].take()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> String {
        LossRow::COLUMNS.join(",")
    }

    fn spread(from: f64, to: f64, n: usize) -> Vec<f64> {
        (0..n).map(|i| from + (to - from) * i as f64 / (n - 1) as f64).collect()
    }

    #[test]
    fn separated_losses_give_the_midpoint_between_the_quantiles() {
        // Ego-motion 0.00..0.20 (q95 = 0.19), play 0.40..1.00 (q05 = 0.43), shuffled order.
        let mut ego = spread(0.0, 0.2, 101);
        ego.reverse();
        let play = spread(0.4, 1.0, 101);
        let p = propose(&ego, &play, 0.05);
        assert!(p.separated, "{}", p.note);
        assert!((p.ego_upper - 0.19).abs() < 1e-12 && (p.play_lower - 0.43).abs() < 1e-12);
        let c = p.c1.unwrap();
        assert!((c - 0.31).abs() < 1e-12, "c = {c}");
        let c3 = p.c3.unwrap();
        assert!(c3[0] == c && c3[0] < c3[1] && c3[1] < c3[2]);
        assert!((c3[2] / c3[0] - 0.59 / 0.28).abs() < 1e-12);
    }

    #[test]
    fn overlapping_losses_are_reported_as_such() {
        let ego = spread(0.0, 0.6, 200);
        let play = spread(0.3, 1.0, 200);
        let p = propose(&ego, &play, 0.05);
        assert!(!p.separated);
        assert_eq!(p.c1, None);
        assert!(p.note.starts_with("overlap"), "{}", p.note);
        // The hint still lies between the two bulks.
        let b = p.best_split.unwrap();
        assert!((0.3..=0.6).contains(&b), "{b}");
        // No play losses at all: no proposal either.
        assert_eq!(propose(&ego, &[], 0.05).c1, None);
    }

    #[test]
    fn recorded_losses_are_read_once_per_step_and_split_by_play_state() {
        let dir = tempfile::tempdir().unwrap();
        let csv = format!("{}\n0,7,10,1,0.1,0\n0,7,10,1,0.1,0\n1,9,10,1,0.9,1\n0,7,11,0,0.5,1\n0,8,10,3,0.2,0\n", header());
        std::fs::write(dir.path().join(run_dir::LOSSES_CSV), csv).unwrap();
        let (ego, play) = read_losses(&dir.path().join(run_dir::LOSSES_CSV), 1).unwrap();
        // The duplicate (0,7,10) counts once; (0,7,11) is older than policy_version 1; a new
        // incarnation 8 of actor 0 is a different step.
        assert_eq!(ego, vec![0.1, 0.2]);
        assert_eq!(play, vec![0.9]);
        let args = CalibrateArgs { run_dir: dir.path().to_path_buf(), min_policy_version: 0, tail: 0.05, windows: 0, relative: None };
        let c = calibrate(&args).unwrap();
        assert_eq!((c.ego_motion.count, c.play.count), (2, 2));
        assert!(dir.path().join(run_dir::CALIBRATION_JSON).exists());
        // A relative calibration leaves the absolute one (which `c_from` reads) alone.
        let before = std::fs::read(dir.path().join(run_dir::CALIBRATION_JSON)).unwrap();
        calibrate(&CalibrateArgs { relative: Some(2), ..args }).unwrap();
        assert!(dir.path().join(run_dir::CALIBRATION_RELATIVE_JSON).exists());
        assert_eq!(std::fs::read(dir.path().join(run_dir::CALIBRATION_JSON)).unwrap(), before);
    }

    #[test]
    fn relative_losses_are_multiples_of_their_windows_median() {
        let r = |policy_version, loss, play| Record { policy_version, loss, play };
        // Window 0-9: median 0.2; window 10-19: the same losses at a tenth of the scale.
        let records = [r(0, 0.1, false), r(5, 0.2, false), r(9, 0.8, true), r(10, 0.01, false), r(12, 0.02, false), r(19, 0.08, true)];
        let rel: Vec<f64> = relative(&records, 10).iter().map(|r| r.loss).collect();
        for (got, want) in rel.iter().zip([0.5, 1.0, 4.0, 0.5, 1.0, 4.0]) {
            assert!((got - want).abs() < 1e-12, "{rel:?}");
        }
        assert_eq!(
            relative(&records, 10).iter().map(|r| (r.policy_version, r.play)).collect::<Vec<_>>(),
            records.iter().map(|r| (r.policy_version, r.play)).collect::<Vec<_>>()
        );
    }

    #[test]
    fn windows_split_losses_by_policy_version_and_count_the_shares_above_each_bin() {
        let r = |policy_version, loss, play| Record { policy_version, loss, play };
        let records = [r(0, 0.5, false), r(9, 0.1, false), r(3, 0.4, true), r(25, 0.3, true), r(27, 0.05, false)];
        let w = windows(&records, 10, &[0.2, 0.45]);
        // Versions 10-19 hold nothing, so no row for them.
        assert_eq!(w.iter().map(|w| (w.from, w.to)).collect::<Vec<_>>(), vec![(0, 10), (20, 30)]);
        assert_eq!((w[0].ego_count, w[0].play_count), (2, 1));
        assert_eq!(w[0].ego_above, vec![0.5, 0.5]);
        assert_eq!(w[0].play_above, vec![1.0, 0.0]);
        assert_eq!((w[1].ego_above[0], w[1].play_above[0]), (0.0, 1.0));
        assert!((w[0].ego_median - 0.3).abs() < 1e-12);
        assert!(windows(&[], 10, &[0.2]).is_empty());
        // A window with one class only: the other's share is unknown, not 0%.
        let only_ego = windows(&[r(4, 0.5, false)], 10, &[0.2]);
        assert_eq!(only_ego[0].ego_above, vec![1.0]);
        assert!(only_ego[0].play_above[0].is_nan() && only_ego[0].play_median.is_nan());
    }

    #[test]
    fn windows_take_the_bins_from_the_runs_config_and_reach_the_json() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::copy(protocol::testing::profile_path("smoke"), run_dir::config_toml(dir.path())).unwrap();
        let bins = protocol::testing::smoke(&[]).policy.loss_bins;
        let csv = format!("{}\n0,7,10,1,0.1,0\n1,9,10,1,0.9,1\n0,7,11,12,0.2,0\n", header());
        std::fs::write(dir.path().join(run_dir::LOSSES_CSV), csv).unwrap();
        let args = CalibrateArgs { run_dir: dir.path().to_path_buf(), min_policy_version: 0, tail: 0.05, windows: 10, relative: None };
        let c = calibrate(&args).unwrap();
        assert_eq!(c.windows.iter().map(|w| (w.from, w.ego_count, w.play_count)).collect::<Vec<_>>(), vec![(0, 1, 1), (10, 1, 0)]);
        assert!(c.windows.iter().all(|w| w.ego_above.len() == bins.len()));
        let json: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.path().join(run_dir::CALIBRATION_JSON)).unwrap()).unwrap();
        assert_eq!(json["windows"].as_array().map(Vec::len), Some(2));
    }

    #[test]
    fn a_run_still_writing_its_losses_can_be_calibrated() {
        let dir = tempfile::tempdir().unwrap();
        let csv = format!("{}\n0,7,10,1,0.1,0\n1,9,10,1,0.9,1\n0,7,12,", header());
        std::fs::write(dir.path().join(run_dir::LOSSES_CSV), csv).unwrap();
        let (ego, play) = read_losses(&dir.path().join(run_dir::LOSSES_CSV), 0).unwrap();
        assert_eq!((ego, play), (vec![0.1], vec![0.9]));
        // A malformed complete line is still an error that names the line.
        std::fs::write(dir.path().join(run_dir::LOSSES_CSV), format!("{}\n0,7,10,x,0.1,0\n", header())).unwrap();
        let e = read_losses(&dir.path().join(run_dir::LOSSES_CSV), 0).unwrap_err();
        assert!(format!("{e:#}").contains("line 2"), "{e:#}");
    }

    #[test]
    fn the_proposed_c_is_read_back_from_what_calibrate_wrote() {
        // The calibration the campaign's ID twin committed: C = 1.94 from policy_version 1,000 on.
        let twin = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../results/cpu/campaign/ID-RP-random-twin"));
        let (from, c) = proposed_c(twin).unwrap();
        assert_eq!(from, 1000);
        assert!((c.unwrap() - 1.94).abs() < 0.005, "{c:?}");
        // Overlapping distributions propose nothing: c1 is written as null and read back as None.
        let dir = tempfile::tempdir().unwrap();
        let csv = format!("{}\n0,7,10,1,0.5,0\n0,7,11,1,0.4,1\n0,7,12,1,0.6,0\n0,7,13,1,0.3,1\n", header());
        std::fs::write(dir.path().join(run_dir::LOSSES_CSV), csv).unwrap();
        let args = CalibrateArgs { run_dir: dir.path().into(), min_policy_version: 0, tail: 0.05, windows: 0, relative: None };
        assert!(calibrate(&args).unwrap().proposal.c1.is_none());
        assert_eq!(proposed_c(dir.path()).unwrap(), (0, None));
        assert!(format!("{:#}", proposed_c(&dir.path().join("nowhere")).unwrap_err()).contains(run_dir::CALIBRATION_JSON));
        // Relative: overlapping too, so C is placed above 95% of the ego-motion losses (over
        // their window's median 0.45: 0.5 / 0.45 and 0.6 / 0.45, q95 by interpolation).
        calibrate(&CalibrateArgs { relative: Some(10), ..args }).unwrap();
        let (from, c) = proposed_relative_c(dir.path(), 10).unwrap();
        assert!(proposed_relative_c(dir.path(), 80).is_err(), "a calibration of another window is not reused");
        assert_eq!(from, 0);
        assert!((c - (0.5 + 0.95 * 0.1) / 0.45).abs() < 1e-9, "{c}");
    }
}
