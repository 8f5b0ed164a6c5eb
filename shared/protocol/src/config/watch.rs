//! The `[watch]` section: the live page a run serves beside its learner and actors (`learner watch`).
//! Nothing here changes what is trained, so every key may differ on `--resume`.

use serde::{Deserialize, Serialize};

/// The environment variable that holds the page's access token. Never a config key: a run
/// directory's config.toml is committed and shared, a token must not be.
pub const WATCH_TOKEN_ENV: &str = "PLAYROOM_WATCH_TOKEN";

/// The live page: where it listens and how much the actors show it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchConfig {
    /// Start the page's process with the run (`learner launch --no-watch` turns it off for one run).
    pub enabled: bool,
    /// The address the page listens on. Loopback by default: the page shows the run to anyone who
    /// reaches it, so any other address needs an access token in $PLAYROOM_WATCH_TOKEN.
    pub address: String,
    /// TCP port (0: any free port; the page's process writes the URL it got into `watch.url`).
    pub port: u16,
    /// An actor publishes a preview (frames, ground truth, action) every this many env steps (ours:
    /// 5, about 4 previews a second per actor on the cpu profile: a smooth page at ~25 KB a preview,
    /// which costs an actor a few microseconds per step).
    pub preview_every: u64,
    /// Cells per side of the self-model maps the page draws (ours: 21, so the zero action is a
    /// cell of its own and one map costs a few milliseconds on one core).
    pub map_grid: usize,
    /// Positions of an agent's trail the page keeps per actor (ours: 200 previews, ~50 s).
    pub trail: usize,
}

impl Default for WatchConfig {
    fn default() -> Self {
        WatchConfig { enabled: true, address: "127.0.0.1".into(), port: 8787, preview_every: 5, map_grid: 21, trail: 200 }
    }
}

impl WatchConfig {
    /// Whether the page listens on this machine only (127.0.0.0/8, ::1 or `localhost`).
    pub fn loopback(&self) -> bool {
        self.address.eq_ignore_ascii_case("localhost")
            || self.address.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.to_canonical().is_loopback())
    }

    /// `http://address:port/` for people (IPv6 addresses in brackets).
    pub fn url(&self, port: u16) -> String {
        if self.address.contains(':') { format!("http://[{}]:{port}/", self.address) } else { format!("http://{}:{port}/", self.address) }
    }
}
