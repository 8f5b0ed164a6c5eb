//! `learner launch`: the supervisor behind `./launch.sh`. It starts one learner and N actors, each
//! its own process, shows a one-line live status, restarts an actor that dies (and the learner, with
//! `--resume`) unless it keeps dying at once, and on Ctrl-C or SIGTERM stops every child, reaps it,
//! and cleans up what iceoryx2 left behind — so no process or shared-memory segment outlives the
//! run. Children also die with a launcher that is killed outright (see `process`).

mod args;
mod process;
pub mod processes;

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use protocol::Config;
use tokio::signal::unix::{SignalKind, signal};

use crate::run_dir::{self, RunDirError, Start, col};
pub use args::{Host, LaunchArgs};
use process::{GIVE_UP_AFTER, Proc, QUICK_DEATH};

pub fn launch(args: &LaunchArgs) -> Result<()> {
    let mut config = args.load_config()?;
    // The page runs beside the learner; an actor host shows nothing of its own.
    config.watch.enabled &= !args.no_watch && args.connect.is_empty();
    if config.watch.enabled {
        crate::watch::access_token(&config.watch)?;
    }
    let host = args.host(&config)?;
    // `--listen E` / `--connect E` replace the config's endpoints for the bridge: hold them to the
    // config's network rules (a listener off loopback needs TLS or user/password) before anything
    // is written or started, with the exit code of a bad config.
    if let Some((role, endpoints)) = &host.bridge {
        let mut opened = config.clone();
        if *role == "learner" {
            opened.network.listen = endpoints.clone()
        } else {
            opened.network.connect = endpoints.clone()
        }
        protocol::config::validate(&opened)?;
    }
    let run_dir = args
        .run_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/{}-{}", config.profile, config.model.variant.name().to_lowercase())));
    let logs = run_dir::logs(&run_dir);
    // Before anything is written: a refused start leaves the directory as it was. With --fresh the
    // old run is moved aside here and the learner starts with neither flag in the emptied directory.
    if let Some(aside) =
        run_dir::prepare(&run_dir, &config, Start::from_flags(args.resume, args.fresh)).map_err(RunDirError::into_anyhow)?
    {
        eprintln!("playroom: moved the old run in {} aside to {}", run_dir.display(), aside.display());
    }
    let resolved = config.write_resolved(&run_dir)?;
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let plan = Plan {
        learner: args.connect.is_empty(),
        actor_ids: (host.first_actor..host.first_actor + host.local_actors).collect(),
        bridge: host.bridge,
        resume: args.resume,
    };
    // current_thread on the main thread, and it must stay so: children get their parent-death signal
    // when the thread that spawned them exits (process.rs), and the main thread lives as long as we do.
    // Before tokio's handlers: iceoryx2's one-time set-up (which protocol::termination runs first)
    // would otherwise replace them when clean_shared_memory opens a node at the end.
    protocol::termination::install().context("installing the SIGINT/SIGTERM handlers")?;
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(supervise(&config, &run_dir, &resolved, &logs, &plan))
}

/// Which processes this host runs.
struct Plan {
    learner: bool,
    actor_ids: Vec<usize>,
    /// Role (`learner` / `actors`) and zenoh endpoints of this host's bridge.
    bridge: Option<(&'static str, Vec<String>)>,
    resume: bool,
}

fn sibling(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating this executable")?;
    let path = exe.with_file_name(name);
    anyhow::ensure!(path.exists(), "{} not found next to {}; run scripts/setup.sh", name, exe.display());
    Ok(path)
}

async fn supervise(config: &Config, run_dir: &Path, resolved: &Path, logs: &Path, plan: &Plan) -> Result<()> {
    let learner_exe = std::env::current_exe()?;
    let actor_exe = sibling("actor")?;
    let bridge_exe = if plan.bridge.is_some() { Some(sibling("bridge")?) } else { None };
    let url_file = run_dir.join(run_dir::WATCH_URL);
    let _ = std::fs::remove_file(&url_file); // an earlier run's page; this one writes its own
    let mut printed_url = String::new();
    let cfg = resolved.display().to_string();
    let proc = |name: String, args: Vec<String>| Proc::new(name.clone(), args, logs.join(run_dir::log_file(&name)));
    let mut learner = plan.learner.then(|| {
        let mut args = vec!["run".into(), "--config".into(), cfg.clone(), "--run-dir".into(), run_dir.display().to_string()];
        if plan.resume {
            args.push("--resume".into());
        }
        proc("learner".into(), args)
    });
    let mut bridge = plan.bridge.as_ref().map(|(role, endpoints)| {
        let mut args = vec!["--config".into(), cfg.clone(), "--role".into(), role.to_string()];
        for e in endpoints {
            args.extend(["--endpoint".into(), e.clone()]);
        }
        proc("bridge".into(), args)
    });
    let mut watch = config.watch.enabled.then(|| {
        proc("watch".into(), vec!["watch".into(), "--config".into(), cfg.clone(), "--run-dir".into(), run_dir.display().to_string()])
    });
    let mut actors: Vec<Proc> = plan
        .actor_ids
        .iter()
        .map(|k| proc(format!("actor-{k}"), vec!["run".into(), "--config".into(), cfg.clone(), "--id".into(), k.to_string()]))
        .collect();
    if let Some(l) = &mut learner {
        l.spawn(&learner_exe)?;
    }
    if let (Some(b), Some(exe)) = (&mut bridge, &bridge_exe) {
        b.spawn(exe)?;
    }
    for a in &mut actors {
        a.spawn(&actor_exe)?;
    }
    if let Some(w) = &mut watch {
        // The page is for people: if it cannot start, training starts all the same.
        if let Err(e) = w.spawn(&learner_exe) {
            eprintln!("playroom: the live page did not start: {e:#}");
            w.given_up = true;
        }
    }
    let host = match (&learner, &plan.bridge) {
        (Some(_), Some((_, e))) => format!("and a learner, a bridge listening on {}", e.join(", ")),
        (Some(_), None) => "and a learner".into(),
        (None, Some((_, e))) => format!("and a bridge to the learner at {}", e.join(", ")),
        (None, None) => unreachable!("an actor host always has a bridge"),
    };
    eprintln!(
        "playroom: {} actors {host} ({} {}), run dir {}, logs in {}",
        actors.len(),
        config.profile,
        config.model.variant,
        run_dir.display(),
        logs.display()
    );

    let mut sigterm = signal(SignalKind::terminate())?;
    let mut sigint = signal(SignalKind::interrupt())?;
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    let tty = std::io::stderr().is_terminal();
    // On a terminal a run with a target of updates gets a bar with the time left (a campaign's runs).
    let bar = config
        .training
        .max_updates
        .filter(|_| tty && learner.is_some())
        .map(|u| protocol::progress::Progress::new("training", u, "updates"));
    let mut last_plain = Instant::now();
    let outcome: Result<()> = 'run: loop {
        tokio::select! {
            _ = sigterm.recv() => break Ok(()),
            _ = sigint.recv() => break Ok(()),
            _ = tick.tick() => {}
        }
        // A SIGINT or SIGTERM that came while the processes were starting, before tokio's streams
        // above existed, is in the flag `termination::install` set up before anything started.
        if protocol::termination::requested() {
            break Ok(());
        }
        // The learner: done when it reached max_updates; resumed from its checkpoint if it crashed.
        if let Some(learner) = &mut learner
            && let Some(status) = learner.exited()
        {
            if status.success() {
                eprintln!("\nplayroom: the learner finished");
                break Ok(());
            }
            if !learner.args.iter().any(|a| a == "--resume") {
                learner.args.push("--resume".into());
            }
            if let Err(e) = restart(learner, &learner_exe, status).await {
                break Err(e);
            }
        }
        // The bridge holds no state of its own: a restart reconnects and catches up.
        if let (Some(b), Some(exe)) = (&mut bridge, &bridge_exe)
            && let Some(status) = b.exited()
            && let Err(e) = restart(b, exe, status).await
        {
            break Err(e);
        }
        for a in actors.iter_mut().filter(|a| !a.given_up) {
            if let Some(status) = a.exited() {
                if a.keeps_dying() {
                    // Restarting it for ever would hide the cause and spin; the others train on.
                    a.given_up = true;
                    eprintln!(
                        "\nplayroom: gave up on {}: it died {GIVE_UP_AFTER} times in a row within {} s of starting, \
                         the last time with {status}; see {}",
                        a.name,
                        QUICK_DEATH.as_secs(),
                        a.log.display()
                    );
                    continue;
                }
                tracing::warn!(actor = %a.name, %status, restarts = a.restarts + 1, "an actor died; restarting it");
                if let Err(e) = a.restart(&actor_exe).await {
                    break 'run Err(e);
                }
            }
        }
        // The page is for people: one that keeps dying (say its port is taken) is given up on with
        // its log named, and training goes on as if it had never started.
        if let Some(w) = watch.as_mut().filter(|w| !w.given_up)
            && let Some(status) = w.exited()
        {
            let _ = std::fs::remove_file(&url_file); // killed, it could not remove its own
            if w.keeps_dying() {
                w.given_up = true;
                eprintln!(
                    "\nplayroom: gave up on the live page: it died {GIVE_UP_AFTER} times in a row ({status}); see {}",
                    w.log.display()
                );
            } else {
                tracing::warn!(%status, restarts = w.restarts + 1, "the live page died; restarting it");
                if let Err(e) = w.restart(&learner_exe).await {
                    eprintln!("\nplayroom: gave up on the live page: restarting it failed: {e:#}");
                    w.given_up = true;
                }
            }
        }
        if let Some(url) = std::fs::read_to_string(&url_file).ok().map(|u| u.trim().to_string()).filter(|u| *u != printed_url) {
            eprintln!("\nplayroom: watch the run at {url}");
            printed_url = url;
        }
        if watch.is_some() {
            let all = learner.iter().chain(&bridge).chain(&actors).chain(&watch);
            let _ = processes::write(run_dir, &all.map(Proc::status).collect::<Vec<_>>());
        }
        if !actors.is_empty() && actors.iter().all(|a| a.given_up) {
            break Err(anyhow::anyhow!(
                "every actor of this host kept dying right after it started (see the lines above and the \
                 actor logs in {}), so the run was stopped",
                logs.display()
            ));
        }
        let alive = actors.iter().filter(|a| a.child.is_some()).count();
        let restarts: u32 = actors.iter().map(|a| a.restarts).sum();
        let line = match &bridge {
            Some(b) if learner.is_none() => StatusLine::text(format!(
                "actor host: actors {alive}/{} alive, {restarts} restarts | bridge {}, {} restarts",
                actors.len(),
                if b.child.is_some() { "up" } else { "down" },
                b.restarts
            )),
            _ => status_line(run_dir, alive, actors.len(), restarts),
        };
        if let Some(bar) = &bar {
            bar.set(line.update);
            bar.note(&line.text);
        } else if tty {
            eprint!("\r\x1b[2K{}", line.text);
            let _ = std::io::stderr().flush();
        } else if last_plain.elapsed() >= Duration::from_secs(30) {
            eprintln!("{}", line.text);
            last_plain = Instant::now();
        }
    };
    if let Some(bar) = &bar {
        bar.finish();
    }
    eprintln!();
    if let Some(w) = &mut watch {
        w.signal(libc::SIGTERM);
        stop_within(std::slice::from_mut(w), Duration::from_secs(5)).await;
        let _ = std::fs::remove_file(&url_file); // a page killed after its grace could not
    }
    shutdown(learner.as_mut(), bridge.as_mut(), &mut actors).await;
    clean_shared_memory(config);
    eprintln!("playroom: stopped; run dir {}", run_dir.display());
    outcome
}

/// Restart the learner or the bridge after it died; give up on one that keeps dying at once (the
/// run cannot go on without it).
async fn restart(p: &mut Proc, exe: &Path, status: std::process::ExitStatus) -> Result<()> {
    if p.keeps_dying() {
        anyhow::bail!(
            "the {} keeps dying ({GIVE_UP_AFTER} times in a row within {} s of starting, the last time with {status}); see {}",
            p.name,
            QUICK_DEATH.as_secs(),
            p.log.display()
        );
    }
    tracing::warn!(process = %p.name, %status, restarts = p.restarts + 1, "died; restarting it");
    p.restart(exe).await
}

/// The live status: one line of text, and the learner's update it shows.
struct StatusLine {
    text: String,
    update: u64,
}

impl StatusLine {
    fn text(text: String) -> StatusLine {
        StatusLine { text, update: 0 }
    }
}

fn status_line(run_dir: &Path, alive: usize, total: usize, restarts: u32) -> StatusLine {
    let status: Option<serde_json::Value> =
        std::fs::read(run_dir.join(run_dir::STATUS_JSON)).ok().and_then(|b| serde_json::from_slice(&b).ok());
    let get = |k: &str| status.as_ref().and_then(|s| s.get(k)).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    let text = format!(
        "updates {:.0} | {:.2} upd/s | {:.0} env steps/s | play {:.1}% | loss_id {:.3} | actors {alive}/{total} alive, {restarts} restarts",
        get(col::UPDATE),
        get(col::UPDATES_PER_S),
        get(col::ENV_STEPS_PER_S),
        100.0 * get(col::PLAY_FREQUENCY),
        get(col::LOSS_ID)
    );
    let update = get(col::UPDATE);
    StatusLine { text, update: if update.is_finite() { update as u64 } else { 0 } }
}

/// SIGTERM to everyone (actors first, so the learner's final checkpoint sees no new slices). Each
/// group gets its own grace period — actors 10 s, then the learner 30 s for its last checkpoint,
/// then the bridge — before SIGKILL; a shared deadline let slow-stopping actors use up the learner's
/// time. Every child is reaped.
async fn shutdown(learner: Option<&mut Proc>, bridge: Option<&mut Proc>, actors: &mut [Proc]) {
    for a in actors.iter() {
        a.signal(libc::SIGTERM);
    }
    if let Some(l) = &learner {
        l.signal(libc::SIGTERM);
    }
    stop_within(actors, Duration::from_secs(10)).await;
    if let Some(l) = learner {
        stop_within(std::slice::from_mut(l), Duration::from_secs(30)).await;
    }
    if let Some(b) = bridge {
        b.signal(libc::SIGTERM);
        stop_within(std::slice::from_mut(b), Duration::from_secs(10)).await;
    }
}

async fn stop_within(procs: &mut [Proc], grace: Duration) {
    let deadline = Instant::now() + grace;
    for p in procs.iter_mut() {
        if let Some(child) = p.child.as_mut() {
            let left = deadline.saturating_duration_since(Instant::now());
            if tokio::time::timeout(left, child.wait()).await.is_err() {
                tracing::warn!(process = %p.name, "did not stop within {} s; killing it", grace.as_secs());
                let _ = child.kill().await;
            }
            p.child = None;
        }
    }
}

/// Remove the resources of any of our processes that died without cleaning up (kill -9).
fn clean_shared_memory(config: &Config) {
    match protocol::transport::Transport::open(config, "launcher") {
        Ok(t) => {
            let cleaned = t.cleanup_dead_nodes();
            if cleaned > 0 {
                tracing::info!(cleaned, "removed stale iceoryx2 resources");
            }
        }
        Err(e) => tracing::warn!("could not check for stale iceoryx2 resources: {e}"),
    }
    protocol::transport::remove_idle_global_segment();
}
