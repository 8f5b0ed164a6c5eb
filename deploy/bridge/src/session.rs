//! The zenoh session of a bridge, built from `[network]`: peers with explicit endpoints only (no
//! multicast scouting, and no gossip unless `network.gossip`), so a bridge talks to exactly the
//! hosts it was told about.

use anyhow::{Context, Result};
use protocol::config::NetworkConfig;

/// Which side of the network a bridge sits on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Role {
    /// The learner's host: listens; carries slices in, weights and credits out.
    Learner,
    /// An actor host: connects; carries slices out, weights and credits in.
    Actors,
}

impl Role {
    /// Names of this role's iceoryx2 nodes start with this (`bridge-l-in@prefix`, ...).
    pub fn node_prefix(self) -> &'static str {
        match self {
            Role::Learner => "bridge-l",
            Role::Actors => "bridge-a",
        }
    }
}

/// The zenoh key expressions of one run.
#[derive(Debug, Clone)]
pub struct Keys {
    /// Slices, actor hosts → learner host.
    pub history: String,
    /// Weights and credits, learner host → actor hosts: `<prefix>/down/{weights,progress}`.
    pub down: String,
    pub weights: String,
    pub progress: String,
    /// The learner host's newest weights, credits and layout, on request.
    pub latest: String,
}

impl Keys {
    pub fn new(prefix: &str) -> Keys {
        Keys {
            history: format!("{prefix}/history"),
            down: format!("{prefix}/down/*"),
            weights: format!("{prefix}/down/weights"),
            progress: format!("{prefix}/down/progress"),
            latest: format!("{prefix}/latest"),
        }
    }
}

fn json(value: &impl serde::Serialize) -> String {
    serde_json::to_string(value).expect("strings and lists serialise")
}

/// The zenoh config of a bridge with `role`, listening on or connecting to `endpoints`.
pub fn zenoh_config(net: &NetworkConfig, role: Role, endpoints: &[String]) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let mut set = |key: &str, value: String| -> Result<()> {
        c.insert_json5(key, &value).map_err(|e| anyhow::anyhow!("zenoh config {key} = {value}: {e}"))
    };
    set("mode", json(&"peer"))?;
    set("scouting/multicast/enabled", "false".into())?;
    // zenoh gossips by default: peers would learn of (and connect to) peers nobody named here.
    set("scouting/gossip/enabled", json(&net.gossip))?;
    match role {
        Role::Learner => {
            set("listen/endpoints", json(&endpoints))?;
            set("connect/endpoints", "[]".into())?;
        }
        Role::Actors => {
            set("listen/endpoints", "[]".into())?;
            set("connect/endpoints", json(&endpoints))?;
            // Keep trying: the learner host may come up later, or restart; training resumes then.
            set("connect/exit_on_failure", "false".into())?;
            set("connect/timeout_ms", "-1".into())?;
        }
    }
    let file = |path: &str| -> Result<String> {
        anyhow::ensure!(std::path::Path::new(path).is_file(), "no such file: {path}");
        Ok(json(&path))
    };
    if !net.tls_root_ca.is_empty() {
        set("transport/link/tls/root_ca_certificate", file(&net.tls_root_ca)?)?;
    }
    if !net.tls_certificate.is_empty() || !net.tls_private_key.is_empty() {
        let side = if role == Role::Learner { "listen" } else { "connect" };
        set(&format!("transport/link/tls/{side}_certificate"), file(&net.tls_certificate).context("network.tls_certificate")?)?;
        set(&format!("transport/link/tls/{side}_private_key"), file(&net.tls_private_key).context("network.tls_private_key")?)?;
    }
    if net.tls_mutual {
        set("transport/link/tls/enable_mtls", "true".into())?;
    }
    if !net.auth_user.is_empty() {
        set("transport/auth/usrpwd/user", json(&net.auth_user))?;
        set("transport/auth/usrpwd/password", json(&net.auth_password))?;
    }
    if !net.auth_dictionary_file.is_empty() {
        set("transport/auth/usrpwd/dictionary_file", file(&net.auth_dictionary_file).context("network.auth_dictionary_file")?)?;
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_listens_on_loopback_only_and_scouts_nothing() {
        let net = NetworkConfig::default();
        assert!(net.listen.iter().all(|e| e.starts_with("tcp/127.")), "{:?}", net.listen);
        let c = zenoh_config(&net, Role::Learner, &net.listen).unwrap();
        let listen = c.get_json("listen/endpoints").unwrap();
        assert!(listen.contains("tcp/127.0.0.1:7447"), "{listen}");
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(c.get_json("scouting/gossip/enabled").unwrap(), "false");
    }

    #[test]
    fn gossip_is_off_unless_configured() {
        let endpoints = ["tcp/10.0.0.5:7447".to_string()];
        for role in [Role::Learner, Role::Actors] {
            let off = zenoh_config(&NetworkConfig::default(), role, &endpoints).unwrap();
            assert_eq!(off.get_json("scouting/gossip/enabled").unwrap(), "false", "{role:?}");
            let net = NetworkConfig { gossip: true, ..NetworkConfig::default() };
            let on = zenoh_config(&net, role, &endpoints).unwrap();
            assert_eq!(on.get_json("scouting/gossip/enabled").unwrap(), "true", "{role:?}");
            assert_eq!(on.get_json("scouting/multicast/enabled").unwrap(), "false", "{role:?}: gossip is not multicast");
        }
    }

    #[test]
    fn missing_tls_files_are_named() {
        let net = NetworkConfig { tls_root_ca: "/nonexistent/ca.pem".into(), ..NetworkConfig::default() };
        let err = zenoh_config(&net, Role::Actors, &["tls/10.0.0.1:7447".into()]).unwrap_err();
        assert!(format!("{err:#}").contains("/nonexistent/ca.pem"), "{err:#}");
    }
}
