//! The plan of a campaign (`results/<profile>/campaign.toml`): which runs to train, each to a
//! number of updates, so a faster machine finishes sooner and every agent is compared at the same
//! training. The plan, the run directories and the report are the campaign's record.
//!
//! ```toml
//! config = "configs/cpu.toml"      # the profile every run starts from (from the repository root)
//! runs_dir = "campaign"            # run directories, next to the plan: campaign/<name>
//! set = []                         # overrides for every run
//!
//! [[run]]
//! name = "ID-SP-s0"
//! variant = "ID-SP"
//! seed = 0
//! updates = 15000
//! set = []                         # overrides for this run only
//! why = "the central pair, seed 0"
//!
//! [[run]]                          # C from an earlier run's losses (the supplement's rule)
//! name = "LF-SP-s0"
//! variant = "LF-SP"
//! seed = 0
//! updates = 15000
//! c_from = { run = "LF-SP-random-twin", min_policy_version = 1000 }
//! # or, C in batch medians: set = ["policy.loss_scale=\"batch_median\""] and
//! # c_from = { run = "LF-SP-random-twin", min_policy_version = 1000, relative = 80 }
//! # three bins, the rule's C times the paper's two-object spread: add `edges = 3`
//!
//! [[run]]                          # an earlier run trained on, in a directory of its own
//! name = "ID-SP-s0-40k"
//! variant = "ID-SP"
//! seed = 0
//! updates = 40000
//! continues = "ID-SP-s0"
//! table = false                    # its seed is in the table already, at 15,000
//! ```

use std::path::{Path, PathBuf};

use protocol::{Config, ConfigError};
use serde::Deserialize;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// The profile every run starts from, relative to the working directory (the repository root).
    pub config: PathBuf,
    /// Where the run directories go, relative to the plan file's folder.
    pub runs_dir: PathBuf,
    /// Overrides applied to every run, before the run's own.
    #[serde(default)]
    pub set: Vec<String>,
    /// Where `learner probe` reads its transfer sets, if not from each run's own
    /// `evaluation.dataset_dir`: the profile's one-object sets for runs trained with two objects,
    /// say, as the paper's "2 object training" row tests them on the one-object tasks. Made from
    /// the profile alone (without `set`) when missing, so they are the profile's own sets.
    #[serde(default)]
    pub probe_dataset_dir: Option<String>,
    #[serde(rename = "run", default)]
    pub runs: Vec<RunPlan>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunPlan {
    /// The run directory's name: letters, digits, `-`, `_`, `.`.
    pub name: String,
    /// ID-SP, LF-SP, ID-RP, IDRW-SP or IDRW-RP.
    pub variant: String,
    /// `training.seed`: the learner's initialisation and every actor's scenes.
    pub seed: u64,
    /// Train until the learner has done this many updates.
    pub updates: u64,
    #[serde(default)]
    pub set: Vec<String>,
    /// Why the run is in the plan.
    #[serde(default)]
    pub why: String,
    /// Whether the run is a Table 1 entry (default): false for diagnostic runs (a calibration twin,
    /// an experiment on one cause), which are trained and probed but kept out of the report's
    /// table, curves and matched comparison, so they are not averaged with the variant's seeds.
    #[serde(default = "yes")]
    pub table: bool,
    /// Train with C (`policy.loss_bins`) proposed by `learner calibrate` from an earlier run's
    /// recorded losses, which the campaign computes once that run is trained.
    #[serde(default)]
    pub c_from: Option<CFrom>,
    /// Train an earlier run of the plan (same variant and seed) further, in this run's directory:
    /// the campaign copies its final checkpoint, metrics and validation rows here and resumes, with
    /// its overrides and then this run's own. The earlier run stays at its target, and the
    /// continued one (the same seed again) stays out of the table (`table = false`), so the table
    /// keeps comparing every agent at matched training.
    #[serde(default)]
    pub continues: Option<String>,
}

/// Where a run's C comes from: a random-policy twin that records its losses.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CFrom {
    /// An earlier run of the plan with `evaluation.record_losses = true`.
    pub run: String,
    /// Losses acted with weights older than this are left out (`learner calibrate
    /// --min-policy-version`: the rule reads a model "after its first 10–30k steps").
    pub min_policy_version: u64,
    /// For a run with `policy.loss_scale = "batch_median"`: calibrate on each loss over the median
    /// of its window of this many updates (`learner calibrate --relative`), and where ego-motion
    /// and play losses overlap, take C above all but 5% of the ego-motion losses.
    #[serde(default)]
    pub relative: Option<u64>,
    /// How many loss bins: 1 (C = the rule's threshold) or 3 (that threshold times the paper's
    /// two-object spread {0.28, 0.44, 0.59} / 0.28, for runs with two objects).
    #[serde(default = "one")]
    pub edges: usize,
}

fn one() -> usize {
    1
}

fn yes() -> bool {
    true
}

/// Keys the campaign sets for every run from the plan's own fields; a `set` may not change them.
const OWNED_KEYS: [&str; 4] = ["model.variant", "training.seed", "training.max_updates", "training.keep_checkpoints"];

#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("reading the plan {path}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("plan {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("plan {path}, run `{run}`: {message}")]
    Run { path: PathBuf, run: String, message: String },
    #[error("plan {path}, run `{run}`")]
    Config { path: PathBuf, run: String, source: ConfigError },
}

/// A loaded plan: where it lives, and each run's resolved config, checked before anything runs.
#[derive(Debug, Clone)]
pub struct LoadedPlan {
    pub path: PathBuf,
    pub plan: Plan,
    pub configs: Vec<Config>,
}

impl LoadedPlan {
    pub fn load(path: &Path) -> Result<LoadedPlan, PlanError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlanError::Read { path: path.into(), source })?;
        let plan: Plan = toml::from_str(&text).map_err(|e| PlanError::Parse { path: path.into(), message: e.to_string() })?;
        if plan.runs.is_empty() {
            return Err(PlanError::Parse { path: path.into(), message: "lists no [[run]]".into() });
        }
        let mut configs: Vec<Config> = Vec::new();
        for (i, run) in plan.runs.iter().enumerate() {
            let refuse = |message: String| PlanError::Run { path: path.into(), run: run.name.clone(), message };
            if run.name.is_empty() || !run.name.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)) || run.name.starts_with('.')
            {
                return Err(refuse("name must be letters, digits, '-', '_' or '.', not starting with '.'".into()));
            }
            if plan.runs[..i].iter().any(|r| r.name == run.name) {
                return Err(refuse("name is used by an earlier run".into()));
            }
            if run.updates == 0 {
                return Err(refuse("updates must be at least 1".into()));
            }
            if let Some(owned) =
                plan.set.iter().chain(&run.set).find(|a| OWNED_KEYS.iter().any(|k| a.split('=').next().map(str::trim) == Some(*k)))
            {
                return Err(refuse(format!("set `{owned}`: the campaign sets this from the run's variant, seed and updates")));
            }
            if let Some(from) = &run.c_from {
                let twin = plan.runs[..i].iter().position(|r| r.name == from.run);
                let Some(twin) = twin else { return Err(refuse(format!("c_from: `{}` is not an earlier run of the plan", from.run))) };
                if !configs[twin].evaluation.record_losses {
                    return Err(refuse(format!("c_from: `{}` does not record its losses (set evaluation.record_losses=true)", from.run)));
                }
                if let Some(set) = plan.set.iter().chain(&run.set).find(|a| a.split('=').next().map(str::trim) == Some("policy.loss_bins"))
                {
                    return Err(refuse(format!("set `{set}`: C comes from c_from")));
                }
            }
            if let Some(name) = &run.continues {
                let Some(source) = plan.runs[..i].iter().find(|r| &r.name == name) else {
                    return Err(refuse(format!("continues: `{name}` is not an earlier run of the plan")));
                };
                if (source.variant.as_str(), source.seed) != (run.variant.as_str(), run.seed) {
                    return Err(refuse(format!(
                        "continues: `{name}` is {} seed {}, this run {} seed {}; a continued run keeps its variant and seed",
                        source.variant, source.seed, run.variant, run.seed
                    )));
                }
                if run.updates <= source.updates {
                    return Err(refuse(format!("continues: updates ({}) must be more than `{name}`'s {}", run.updates, source.updates)));
                }
                if run.table {
                    return Err(refuse(format!(
                        "continues: set table = false (this run repeats `{name}`'s seed, which the table already holds)"
                    )));
                }
                if source.c_from.is_some() || run.c_from.is_some() {
                    return Err(refuse("continues: not with c_from (the continued run's C would have to be found again)".into()));
                }
            }
            // A c_from run is checked with the profile's C; it trains with the calibrated one.
            let config = Config::load(&plan.config, &plan.sets_for(run)).map_err(|source| PlanError::Config {
                path: path.into(),
                run: run.name.clone(),
                source,
            })?;
            if let Some(from) = &run.c_from {
                if from.relative == Some(0) {
                    return Err(refuse("c_from: relative must be at least 1 update".into()));
                }
                if ![1, 3].contains(&from.edges) {
                    return Err(refuse(format!("c_from: edges must be 1 or 3 (the paper's two-object spread), got {}", from.edges)));
                }
                let batch_median = config.policy.loss_scale == protocol::config::LossScale::BatchMedian;
                if from.relative.is_some() != batch_median {
                    return Err(refuse(if batch_median {
                        "c_from: this run measures C in batch medians (policy.loss_scale), so calibrate it that way: add `relative = <updates>`".into()
                    } else {
                        "c_from: `relative` calibrates C in batch medians; set policy.loss_scale=\"batch_median\" for this run too".into()
                    }));
                }
            }
            if let Err(source) = Config::load(&plan.config, &[plan.sets_for(run), plan.probe_sets()].concat()) {
                return Err(PlanError::Config { path: path.into(), run: run.name.clone(), source });
            }
            configs.push(config);
        }
        Ok(LoadedPlan { path: path.into(), plan, configs })
    }

    /// The run directory of `run`.
    pub fn run_dir(&self, run: &RunPlan) -> PathBuf {
        self.path.parent().unwrap_or(Path::new(".")).join(&self.plan.runs_dir).join(&run.name)
    }

    /// The run of this name.
    pub fn run(&self, name: &str) -> Option<&RunPlan> {
        self.plan.runs.iter().find(|r| r.name == name)
    }
}

impl Plan {
    /// Every override of `run`, in order: the campaign's own, the plan's, the run's.
    pub fn sets_for(&self, run: &RunPlan) -> Vec<String> {
        let mut sets = vec![
            format!("model.variant={}", toml_string(&run.variant)),
            format!("training.seed={}", run.seed),
            format!("training.max_updates={}", run.updates),
            // Two, so a resume can fall back one; the campaign keeps only the newest when a run is done.
            "training.keep_checkpoints=2".to_string(),
            // Its own services, so a stray process of another run can never feed this one.
            format!("transport.service_prefix={}", toml_string(&format!("playroom-campaign-{}", run.name))),
        ];
        sets.extend(self.set.iter().cloned());
        sets.extend(self.own_sets(run));
        sets
    }

    /// What `learner probe` is given on top of a run's config: the probe's sets, if the plan names
    /// them.
    pub fn probe_sets(&self) -> Vec<String> {
        self.probe_dataset_dir.iter().map(|d| format!("evaluation.dataset_dir={}", toml_string(d))).collect()
    }

    /// The run's own overrides, after those of the runs it continues (oldest first).
    fn own_sets(&self, run: &RunPlan) -> Vec<String> {
        let mut sets = match run.continues.as_deref().and_then(|name| self.runs.iter().find(|r| r.name == name)) {
            // The plan check makes the continued run an earlier one, so the chain ends.
            Some(source) => self.own_sets(source),
            None => Vec::new(),
        };
        sets.extend(run.set.iter().cloned());
        sets
    }
}

fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_plan(body: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("campaign.toml");
        let profile = protocol::testing::profile_path("smoke");
        std::fs::write(&path, format!("config = {profile:?}\nruns_dir = \"campaign\"\n{body}")).unwrap();
        (dir, path)
    }

    const RUN: &str = "[[run]]\nname = \"ID-SP-s1\"\nvariant = \"ID-SP\"\nseed = 1\nupdates = 20\n";
    const TWIN: &str = "[[run]]\nname = \"twin\"\nvariant = \"ID-RP\"\nseed = 4\nupdates = 5\n";

    #[test]
    fn a_plan_resolves_every_run_to_its_variant_seed_and_target() {
        let (dir, path) = write_plan(&format!(
            "{RUN}\n[[run]]\nname = \"ID-RP-s0\"\nvariant = \"ID-RP\"\nseed = 0\nupdates = 30\nset = [\"policy.beta=2.0\"]\n"
        ));
        let plan = LoadedPlan::load(&path).unwrap();
        assert_eq!(plan.configs.len(), 2);
        let (a, b) = (&plan.configs[0], &plan.configs[1]);
        assert_eq!((a.model.variant.name(), a.training.seed, a.training.max_updates), ("ID-SP", 1, Some(20)));
        assert_eq!((b.model.variant.name(), b.training.seed, b.training.max_updates, b.policy.beta), ("ID-RP", 0, Some(30), 2.0));
        assert_ne!(a.transport.service_prefix, b.transport.service_prefix, "each run has services of its own");
        assert_eq!(plan.run_dir(&plan.plan.runs[1]), dir.path().join("campaign/ID-RP-s0"));
    }

    #[test]
    fn a_plan_may_probe_every_run_on_sets_of_its_own() {
        let (_dir, path) = write_plan(&format!("set = [\"playroom.n_objects=2\"]\nprobe_dataset_dir = \"data/one-object\"\n{RUN}"));
        let plan = LoadedPlan::load(&path).unwrap();
        assert_eq!(plan.plan.probe_sets(), vec!["evaluation.dataset_dir=\"data/one-object\"".to_string()]);
        assert_eq!(plan.configs[0].playroom.n_objects, 2, "the runs train with the plan's set");
        let (_dir, path) = write_plan(RUN);
        assert!(LoadedPlan::load(&path).unwrap().plan.probe_sets().is_empty(), "without it, each run's own sets");
    }

    #[test]
    fn a_run_may_take_its_c_from_an_earlier_twin_that_records_its_losses() {
        let body = format!("{TWIN}set = [\"evaluation.record_losses=true\"]\n{RUN}c_from = {{ run = \"twin\", min_policy_version = 2 }}\n");
        let (_dir, path) = write_plan(&body);
        let plan = LoadedPlan::load(&path).unwrap();
        let from = plan.plan.runs[1].c_from.as_ref().unwrap();
        assert_eq!((from.run.as_str(), from.min_policy_version), ("twin", 2));
        assert!(plan.run("twin").is_some_and(|r| r.c_from.is_none()));
        assert_eq!(from.relative, None);
        // C in batch medians, calibrated on losses over their window's median.
        let body = format!(
            "{TWIN}set = [\"evaluation.record_losses=true\"]\n{RUN}c_from = {{ run = \"twin\", min_policy_version = 2, relative = 80 }}\nset = [\"policy.loss_scale=\\\"batch_median\\\"\"]\n"
        );
        let (_dir, path) = write_plan(&body);
        let plan = LoadedPlan::load(&path).unwrap();
        assert_eq!(plan.plan.runs[1].c_from.as_ref().unwrap().relative, Some(80));
        assert_eq!(plan.plan.runs[1].c_from.as_ref().unwrap().edges, 1, "one bin unless asked");
        // Three bins, for two objects.
        let body = format!(
            "{TWIN}set = [\"evaluation.record_losses=true\"]\n{RUN}c_from = {{ run = \"twin\", min_policy_version = 2, edges = 3 }}\n"
        );
        let (_dir, path) = write_plan(&body);
        assert_eq!(LoadedPlan::load(&path).unwrap().plan.runs[1].c_from.as_ref().unwrap().edges, 3);
    }

    const LONG: &str = "[[run]]\nname = \"long\"\nvariant = \"ID-SP\"\nseed = 1\nupdates = 40\ncontinues = \"ID-SP-s1\"\ntable = false\n";

    #[test]
    fn a_continued_run_trains_with_the_earlier_runs_overrides_then_its_own() {
        let body = format!(
            "{RUN}set = [\"policy.beta=2.0\", \"evaluation.record_losses=true\"]\n{LONG}set = [\"evaluation.record_losses=false\"]\n"
        );
        let (_dir, path) = write_plan(&body);
        let plan = LoadedPlan::load(&path).unwrap();
        let long = &plan.configs[1];
        assert_eq!(
            (long.training.seed, long.training.max_updates, long.policy.beta),
            (1, Some(40), 2.0),
            "the earlier run's overrides carry over"
        );
        assert!(!long.evaluation.record_losses, "and its own come after them");
        assert!(plan.configs[0].evaluation.record_losses);
        assert_eq!(plan.plan.runs[1].continues.as_deref(), Some("ID-SP-s1"));
    }

    #[test]
    fn a_bad_plan_names_what_is_wrong() {
        let cases = [
            ("", "no [[run]]"),
            (&format!("{RUN}{RUN}") as &str, "used by an earlier run"),
            ("[[run]]\nname = \"../x\"\nvariant = \"ID-SP\"\nseed = 0\nupdates = 1\n", "name must be"),
            ("[[run]]\nname = \"a\"\nvariant = \"ID-SP\"\nseed = 0\nupdates = 0\n", "updates must be at least 1"),
            ("[[run]]\nname = \"a\"\nvariant = \"XX-SP\"\nseed = 0\nupdates = 1\n", "model.variant"),
            ("[[run]]\nname = \"a\"\nvariant = \"ID-SP\"\nseed = 0\nupdates = 1\nset = [\"policy.beta=-1\"]\n", "policy.beta"),
            ("[[run]]\nname = \"a\"\nvariant = \"ID-SP\"\nseed = 0\nupdates = 1\nminutes = 3\n", "unknown field `minutes`"),
            (
                "[[run]]\nname = \"a\"\nvariant = \"ID-SP\"\nseed = 0\nupdates = 1\nset = [\"training.max_updates=9\"]\n",
                "the campaign sets this",
            ),
            (&format!("{RUN}c_from = {{ run = \"twin\", min_policy_version = 0 }}\n") as &str, "`twin` is not an earlier run"),
            (&format!("{TWIN}{RUN}c_from = {{ run = \"twin\", min_policy_version = 0 }}\n") as &str, "does not record its losses"),
            (
                &format!(
                    "{TWIN}set = [\"evaluation.record_losses=true\"]\n{RUN}c_from = {{ run = \"twin\", min_policy_version = 0 }}\nset = [\"policy.loss_bins=[0.5]\"]\n"
                ) as &str,
                "C comes from c_from",
            ),
            (&format!("{TWIN}{RUN}c_from = {{ run = \"twin\" }}\n") as &str, "min_policy_version"),
            (
                &format!(
                    "{TWIN}set = [\"evaluation.record_losses=true\"]\n{RUN}c_from = {{ run = \"twin\", min_policy_version = 0, relative = 80 }}\n"
                ) as &str,
                "set policy.loss_scale",
            ),
            (
                &format!(
                    "{TWIN}set = [\"evaluation.record_losses=true\"]\n{RUN}c_from = {{ run = \"twin\", min_policy_version = 0 }}\nset = [\"policy.loss_scale=\\\"batch_median\\\"\"]\n"
                ) as &str,
                "add `relative",
            ),
            (
                &format!(
                    "{TWIN}set = [\"evaluation.record_losses=true\"]\n{RUN}c_from = {{ run = \"twin\", min_policy_version = 0, edges = 2 }}\n"
                ) as &str,
                "edges must be 1 or 3",
            ),
            (&format!("{RUN}continues = \"later\"\n") as &str, "continues: `later` is not an earlier run"),
            (&format!("{RUN}{}", LONG.replace("seed = 1", "seed = 2")) as &str, "keeps its variant and seed"),
            (&format!("{RUN}{}", LONG.replace("updates = 40", "updates = 20")) as &str, "must be more than `ID-SP-s1`'s 20"),
            (
                &format!(
                    "{TWIN}set = [\"evaluation.record_losses=true\"]\n{RUN}c_from = {{ run = \"twin\", min_policy_version = 0 }}\n{LONG}"
                ) as &str,
                "not with c_from",
            ),
            (&format!("{RUN}{}", LONG.replace("table = false\n", "")) as &str, "set table = false"),
        ];
        for (body, expected) in cases {
            let (_dir, path) = write_plan(body);
            let err = format!("{:#}", anyhow::Error::new(LoadedPlan::load(&path).unwrap_err()));
            assert!(err.contains(expected), "{body:?}: {err}");
        }
    }
}
