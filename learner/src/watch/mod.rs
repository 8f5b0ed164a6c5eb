//! `learner watch`: the live page of a run (`http://127.0.0.1:8787` by default), a process of its
//! own that the launcher starts beside the learner and the actors and restarts if it dies. It
//! subscribes to the actors' previews and the learner's weights and reads the run directory's
//! files; it sends nothing to training, so killing it changes nothing there.
//!
//! - `feed`: the iceoryx2 side (previews onto a board; the self-model's maps on request)
//! - `server`: the HTTP side (the page, `/api/state`, `/api/maps`, `/api/curves`; the token)
//! - `curves`: metrics.csv read as it grows
//! - `page.html`: the page, served from the binary (nothing is fetched from the internet)

mod curves;
mod feed;
mod server;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result};
use protocol::ConfigArgs;
use protocol::config::{WATCH_TOKEN_ENV, WatchConfig};

/// Options of `learner watch`.
#[derive(Debug, Clone, clap::Args)]
pub struct WatchArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The run directory to show (metrics.csv, status.json, processes.json).
    #[arg(long, value_name = "DIR")]
    pub run_dir: PathBuf,
}

/// The access token from $PLAYROOM_WATCH_TOKEN, if one is set. A page that would listen beyond
/// this machine without one is refused (exit code 2): it would show the run to anyone.
pub fn access_token(watch: &WatchConfig) -> Result<Option<String>> {
    let token = std::env::var(WATCH_TOKEN_ENV).ok().filter(|t| !t.is_empty());
    if token.is_none() && !watch.loopback() {
        return Err(protocol::UsageError(format!(
            "watch.address = {} is not loopback: the page would show the run to anyone who reaches it; \
             set an access token in ${WATCH_TOKEN_ENV} (the page asks for it), listen on 127.0.0.1 and \
             use an SSH tunnel, or pass --no-watch",
            watch.address
        ))
        .into());
    }
    Ok(token)
}

/// Entry point of `learner watch`.
pub fn watch(args: &WatchArgs) -> Result<()> {
    let config = args.config.load()?;
    let token = access_token(&config.watch)?;
    model::init_torch(1);
    // Like an actor: the page never competes with the learner for a core.
    if let Err(e) = protocol::sched::lower_priority(config.policy.nice) {
        tracing::warn!("could not lower the page's priority: {e}");
    }
    let board = Arc::new(Mutex::new(feed::Board::default()));
    let (maps, requests) = std::sync::mpsc::channel();
    let feed_thread = {
        let (config, board) = (config.clone(), board.clone());
        // Without its feed the page would show nothing: end the process, and the launcher restarts it.
        std::thread::Builder::new().name("feed".into()).spawn(move || {
            if let Err(e) = feed::run(&config, &board, &requests) {
                tracing::error!("the page's feed stopped: {e:#}");
                std::process::exit(1);
            }
        })?
    };
    let app = Arc::new(server::App {
        token,
        board,
        maps: Mutex::new(maps),
        curves: Mutex::new(curves::Curves::new(&args.run_dir)),
        run_dir: args.run_dir.clone(),
        config: config.clone(),
        hosts: std::sync::OnceLock::new(),
    });
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let served = runtime.block_on(serve(&config.watch, &args.run_dir, app));
    let _ = std::fs::remove_file(args.run_dir.join(crate::run_dir::WATCH_URL));
    feed_thread.join().map_err(|_| anyhow::anyhow!("the page's feed thread panicked"))?;
    tracing::info!("the live page stopped");
    served
}

/// How long requests still being answered at a termination request may take before the page
/// drops them and stops. The launcher kills a page that has not stopped 5 s after its SIGTERM.
const SHUTDOWN_GRACE: std::time::Duration = std::time::Duration::from_secs(1);

async fn termination() {
    while !protocol::termination::requested() {
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
}

async fn serve(watch: &WatchConfig, run_dir: &std::path::Path, app: Arc<server::App>) -> Result<()> {
    let address = (watch.address.as_str(), watch.port);
    let listener = tokio::net::TcpListener::bind(address).await.with_context(|| {
        format!(
            "listening on {}:{} (watch.address, watch.port; another run's page? watch.port = 0 takes any free port)",
            watch.address, watch.port
        )
    })?;
    let port = listener.local_addr()?.port();
    let _ = app.hosts.set(server::own_hosts(&watch.address, port));
    let url = watch.url(port);
    protocol::atomic::replace(&run_dir.join(crate::run_dir::WATCH_URL), format!("{url}\n").as_bytes())
        .with_context(|| format!("writing {}", crate::run_dir::WATCH_URL))?;
    tracing::info!(%url, token = app.token.is_some(), "the live page is up");
    // axum's graceful shutdown waits for every open connection, and one that never finishes a
    // request (a browser's speculative preconnect, a slow client) would hold the page until the
    // launcher killed it: after the grace the rest are dropped.
    let serving = axum::serve(listener, server::router(app)).with_graceful_shutdown(termination());
    tokio::select! {
        served = serving.into_future() => served.context("serving the page"),
        () = async { termination().await; tokio::time::sleep(SHUTDOWN_GRACE).await } => {
            tracing::info!("dropped the connections still open at the stop");
            Ok(())
        }
    }
}
