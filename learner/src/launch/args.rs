//! The flags of `learner launch`, which is what `./launch.sh` runs: this clap definition owns every
//! one of them (launch.sh only sets up and hands them over), and [`LaunchArgs::resolve`] turns the
//! host-level ones (`--actors`, `--total-actors`, `--updates`) into config overrides and this host's
//! share of the actors. Bad input is a usage error: it names the flag and exits with code 2.

use std::path::PathBuf;

use protocol::{Config, ConfigArgs, UsageError};

/// What `./launch.sh --help` prints below the options.
const AFTER_HELP: &str = "\
Hosts: one host runs everything by default. For actors on other hosts, the learner host runs
  ./launch.sh --actors N --total-actors T --listen [ENDPOINT]
and each actor host
  ./launch.sh --actors N --total-actors T --first-actor K --connect ENDPOINT
(zenoh bridges carry the slices; deploy/README.md). Every host of a run must use the same profile and
--set values; an actor host whose config does not match the learner host's is told which fields
differ and stops.

While it runs, one status line shows updates, env steps/s, play-state frequency and actors alive.
An actor that dies is restarted, unless it died 5 times in a row within 30 s of starting (then it
is named with its log; if every actor is, the run stops). Ctrl-C or SIGTERM stops every process and
removes their shared-memory segments; if the launcher is killed outright, its processes stop too.
The live page shows every actor's camera and a plan of its room, the self-model's maps of a chosen
actor, the curves and the processes; it is read-only, and killing it does not disturb training.
Logs: <run-dir>/logs/{learner,actor-K,watch}.log.";

/// Options of `learner launch` (and so of `./launch.sh`).
#[derive(Debug, Clone, clap::Args)]
#[command(after_help = AFTER_HELP, override_usage = "./launch.sh [OPTIONS]\n       learner launch [OPTIONS]")]
pub struct LaunchArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Where the resolved config, metrics, checkpoints and logs go (default: runs/<profile>-<variant>).
    #[arg(long, value_name = "DIR")]
    pub run_dir: Option<PathBuf>,
    /// Continue from the newest checkpoint in the run directory (its config must match, except
    /// --updates, threads, devices and evaluation settings).
    #[arg(long)]
    pub resume: bool,
    /// Start over in a run directory that already holds a run: move it aside to
    /// <run-dir>.replaced-<UTC time> (nothing is deleted). A directory that holds a run (metrics
    /// rows or checkpoints) is refused without --resume or --fresh.
    #[arg(long, conflicts_with = "resume")]
    pub fresh: bool,
    /// Actor processes to start on this host (default: training.actors of the config, 16 in
    /// cpu/paper); also the run's total unless --total-actors is given.
    #[arg(long, value_name = "N", value_parser = whole_number)]
    pub actors: Option<usize>,
    /// Actors of the whole run across hosts (training.actors; every host says the same).
    #[arg(long, value_name = "T", value_parser = positive_integer, allow_hyphen_values = true)]
    pub total_actors: Option<u64>,
    /// Actor processes on this host, the run's total staying training.actors (what --actors means
    /// beside --total-actors or --connect).
    #[arg(long, value_name = "N", hide = true, conflicts_with = "actors")]
    pub local_actors: Option<usize>,
    /// This host's actors take ids K..K+N-1; hosts of one run take disjoint ranges.
    #[arg(long, value_name = "K", default_value = "0", value_parser = whole_number)]
    pub first_actor: usize,
    /// Learner host: also open zenoh endpoints for actor hosts (none given: network.listen of the
    /// config, tcp/127.0.0.1:7447, loopback only).
    #[arg(long, value_name = "ENDPOINT", num_args = 0..)]
    pub listen: Option<Vec<String>>,
    /// Actor host: start no learner; carry this host's actors to the learner host at ENDPOINT,
    /// e.g. tcp/10.0.0.5:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Stop after U learner updates (default: run until Ctrl-C).
    #[arg(long, value_name = "U", value_parser = positive_integer, allow_hyphen_values = true)]
    pub updates: Option<u64>,
    /// Start no live page (by default the run is shown at http://127.0.0.1:8787; [watch] in the
    /// config; another address needs a token in PLAYROOM_WATCH_TOKEN).
    #[arg(long)]
    pub no_watch: bool,
}

/// `--actors`, `--first-actor`: digits only (no sign, no spaces), as a person types a count.
fn whole_number(s: &str) -> Result<usize, String> {
    if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) {
        return Err(format!("must be a whole number, got '{s}'"));
    }
    s.parse().map_err(|e| format!("'{s}': {e}"))
}

/// `--total-actors`, `--updates`: a whole number from 1, without leading zeros or a sign.
fn positive_integer(s: &str) -> Result<u64, String> {
    if s.starts_with('0') || whole_number(s).is_err() {
        return Err(format!("must be a positive integer, got '{s}'"));
    }
    s.parse().map_err(|e| format!("'{s}': {e}"))
}

/// This host's part of a run, from the flags and the loaded config.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Host {
    /// Actor processes to start here.
    pub local_actors: usize,
    pub first_actor: usize,
    /// Role (`learner` / `actors`) and zenoh endpoints of this host's bridge, if it needs one.
    pub bridge: Option<(&'static str, Vec<String>)>,
}

impl LaunchArgs {
    /// The config overrides the host-level flags stand for, applied after the user's `--set`s
    /// (so the flags win): `--total-actors` (or `--actors` on a single host) is training.actors,
    /// `--updates` is training.max_updates.
    pub fn overrides(&self) -> Result<Vec<String>, UsageError> {
        let mut sets = Vec::new();
        if let Some(total) = self.total_actors {
            sets.push(format!("training.actors={total}"));
        } else if let Some(n) = self.actors.filter(|_| self.connect.is_empty()) {
            if n == 0 {
                let why = if self.listen.is_none() {
                    "only makes sense on a learner host (--listen)"
                } else {
                    "on a learner host needs --total-actors"
                };
                return Err(UsageError(format!("--actors 0 {why}")));
            }
            sets.push(format!("training.actors={n}"));
        }
        if let Some(u) = self.updates {
            sets.push(format!("training.max_updates={u}"));
        }
        Ok(sets)
    }

    /// The profile with the user's `--set`s and then [`Self::overrides`]; a missing file is named
    /// as the flag's.
    pub fn load_config(&self) -> anyhow::Result<Config> {
        let path = &self.config.config;
        if !path.is_file() {
            return Err(UsageError(format!("--config: no such file '{}'", path.display())).into());
        }
        let mut sets = self.config.sets.clone();
        sets.extend(self.overrides()?);
        Ok(Config::load(path, &sets)?)
    }

    /// How many actors this host starts, from which id, and its bridge; checked against the run's
    /// total before anything is written.
    pub fn host(&self, config: &Config) -> Result<Host, UsageError> {
        if !self.connect.is_empty() && self.listen.is_some() {
            return Err(UsageError("--listen (learner host) and --connect (actor host) exclude each other".into()));
        }
        let local = self.local_actors.or(self.actors).unwrap_or(config.training.actors);
        // Ids beyond the run's total would overlap another host's range (or exceed the services).
        if self.first_actor.saturating_add(local) > config.training.actors {
            return Err(UsageError(format!(
                "--first-actor {} with {local} actors needs ids up to {}, but the run has training.actors = {} \
                 (every host gives the same --total-actors and its own range of ids)",
                self.first_actor,
                (self.first_actor + local).saturating_sub(1),
                config.training.actors
            )));
        }
        if local == 0 && self.listen.is_none() {
            return Err(UsageError("no actors to start: --actors 0 needs --listen (a learner host)".into()));
        }
        let bridge = if !self.connect.is_empty() {
            Some(("actors", self.connect.clone()))
        } else {
            self.listen.as_ref().map(|l| ("learner", if l.is_empty() { config.network.listen.clone() } else { l.clone() }))
        };
        Ok(Host { local_actors: local, first_actor: self.first_actor, bridge })
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        launch: LaunchArgs,
    }

    fn parse(args: &[&str]) -> Result<LaunchArgs, clap::Error> {
        Cli::try_parse_from(std::iter::once("launch").chain(args.iter().copied())).map(|c| c.launch)
    }

    #[test]
    fn counts_are_digits_only() {
        for bad in ["zero", "+5", "-1", " 3", ""] {
            assert!(parse(&["--actors", bad]).is_err(), "--actors {bad:?}");
        }
        for bad in ["0", "007", "+5", "-3", "1.5"] {
            assert!(parse(&["--updates", bad]).is_err(), "--updates {bad:?}");
            assert!(parse(&["--total-actors", bad]).is_err(), "--total-actors {bad:?}");
        }
        let args = parse(&["--actors", "0", "--updates", "120", "--total-actors", "32"]).unwrap();
        assert_eq!((args.actors, args.updates, args.total_actors), (Some(0), Some(120), Some(32)));
    }

    #[test]
    fn a_refused_value_names_its_flag() {
        let err = parse(&["--total-actors", "-3"]).unwrap_err().to_string();
        assert!(err.contains("--total-actors") && err.contains("-3"), "{err}");
        assert_eq!(parse(&["--resume", "--fresh"]).unwrap_err().exit_code(), 2);
    }

    #[test]
    fn host_level_flags_become_overrides_after_the_users() {
        let single = parse(&["--actors", "4", "--updates", "100"]).unwrap();
        assert_eq!(single.overrides().unwrap(), ["training.actors=4", "training.max_updates=100"]);
        // Beside --total-actors or --connect, --actors is this host's share, not the run's total.
        let learner_host = parse(&["--actors", "2", "--total-actors", "8", "--listen"]).unwrap();
        assert_eq!(learner_host.overrides().unwrap(), ["training.actors=8"]);
        let actor_host = parse(&["--actors", "2", "--connect", "tcp/10.0.0.5:7447"]).unwrap();
        assert!(actor_host.overrides().unwrap().is_empty());
        let err = parse(&["--actors", "0"]).unwrap().overrides().unwrap_err().0;
        assert!(err.contains("--listen"), "{err}");
        let err = parse(&["--actors", "0", "--listen"]).unwrap().overrides().unwrap_err().0;
        assert!(err.contains("--total-actors"), "{err}");
    }
}
