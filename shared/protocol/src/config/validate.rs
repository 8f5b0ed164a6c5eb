//! Consistency rules checked before anything starts. Each failure names the field and the rule.

use super::{Config, ConfigError};

type Check = Result<(), ConfigError>;

fn rule(ok: bool, field: &str, rule: impl FnOnce() -> String) -> Check {
    if ok { Ok(()) } else { Err(ConfigError::invalid(field, rule())) }
}

fn positive(value: f64, field: &str) -> Check {
    rule(value.is_finite() && value > 0.0, field, || format!("must be a positive number, got {value}"))
}

fn at_least(value: u64, min: u64, field: &str) -> Check {
    rule(value >= min, field, || format!("must be at least {min}, got {value}"))
}

fn device(value: &str, field: &str) -> Check {
    let ok = value == "cpu" || value == "cuda" || value.strip_prefix("cuda:").is_some_and(|n| n.parse::<usize>().is_ok());
    rule(ok, field, || format!("must be `cpu`, `cuda` or `cuda:N`, got `{value}`"))
}

fn increasing(values: &[f64], field: &str) -> Check {
    for (i, w) in values.windows(2).enumerate() {
        rule(w[0] < w[1], field, || {
            format!("must be strictly increasing, but entry {} ({}) is not below entry {} ({})", i, w[0], i + 1, w[1])
        })?;
    }
    Ok(())
}

/// Check every rule; the first broken one is returned.
pub fn validate(c: &Config) -> Check {
    playroom(c)?;
    model(c)?;
    policy(c)?;
    training(c)?;
    transport(c)?;
    evaluation(c)?;
    network(c)?;
    watch(c)
}

fn playroom(c: &Config) -> Check {
    let p = &c.playroom;
    rule(matches!(p.n_objects, 1 | 2), "playroom.n_objects", || format!("must be 1 or 2, got {}", p.n_objects))?;
    positive(p.room_size.into(), "playroom.room_size")?;
    positive(p.wall_height.into(), "playroom.wall_height")?;
    positive(p.agent_radius.into(), "playroom.agent_radius")?;
    rule(p.room_size > 4.0 * p.agent_radius, "playroom.room_size", || {
        format!("must exceed 4 × playroom.agent_radius ({}), got {}", 4.0 * p.agent_radius, p.room_size)
    })?;
    at_least(p.image_height.into(), 8, "playroom.image_height")?;
    at_least(p.image_width.into(), 8, "playroom.image_width")?;
    rule(p.camera_fov_deg > 0.0 && p.camera_fov_deg < 170.0, "playroom.camera_fov_deg", || {
        format!("must lie in (0, 170) degrees, got {}", p.camera_fov_deg)
    })?;
    rule(p.camera_pitch_deg.abs() < 89.0, "playroom.camera_pitch_deg", || {
        format!("must lie in (-89, 89) degrees, got {}", p.camera_pitch_deg)
    })?;
    positive(p.v_max.into(), "playroom.v_max")?;
    positive(p.omega_max_deg.into(), "playroom.omega_max_deg")?;
    positive(p.f_max.into(), "playroom.f_max")?;
    let w = p.wall_texture;
    rule(w.is_finite() && w >= 0.0, "playroom.wall_texture", || format!("must be 0 (flat walls) or a brick length in metres, got {w}"))?;
    positive(p.tau_max.into(), "playroom.tau_max")?;
    positive(p.delta.into(), "playroom.delta")?;
    at_least(p.min_visible_pixels.into(), 1, "playroom.min_visible_pixels")?;
    positive(p.step_seconds.into(), "playroom.step_seconds")?;
    at_least(p.substeps.into(), 1, "playroom.substeps")?;
    rule(p.friction >= 0.0, "playroom.friction", || format!("must be >= 0, got {}", p.friction))?;
    rule(p.object_linear_damping >= 0.0, "playroom.object_linear_damping", || format!("must be >= 0, got {}", p.object_linear_damping))?;
    rule(p.object_angular_damping >= 0.0, "playroom.object_angular_damping", || format!("must be >= 0, got {}", p.object_angular_damping))?;
    rule(p.scene_length_min < p.scene_length_max, "playroom.scene_length_min", || {
        format!("must be below playroom.scene_length_max ({}), got {}", p.scene_length_max, p.scene_length_min)
    })?;
    // A scene must hold at least one whole slice window, or no slice can ever be cut from it.
    let window = (c.policy.horizon + 2) as u64;
    rule(p.scene_length_min > window, "playroom.scene_length_min", || {
        format!("must exceed the slice window policy.horizon + 2 = {window}, got {}", p.scene_length_min)
    })
}

fn model(c: &Config) -> Check {
    let m = &c.model;
    let n = m.encoder_channels.len();
    rule(n >= 2 && n.is_multiple_of(2), "model.encoder_channels", || {
        format!("must list an even number (≥ 2) of conv layers, one channel count each (paper: 12), got {n}")
    })?;
    for (i, &ch) in m.encoder_channels.iter().enumerate() {
        rule(ch > 0, "model.encoder_channels", || format!("entry {i} must be positive, got {ch}"))?;
    }
    if let Some(p) = m.max_pools {
        rule(p <= n / 2, "model.max_pools", || format!("must be at most half the conv layers ({}), got {p}", n / 2))?;
    }
    at_least(m.latent_dim.max(0) as u64, 1, "model.latent_dim")?;
    at_least(m.id_hidden.max(0) as u64, 1, "model.id_hidden")?;
    at_least(m.lf_hidden.max(0) as u64, 1, "model.lf_hidden")?;
    at_least(m.sm_hidden.max(0) as u64, 1, "model.sm_hidden")
}

fn policy(c: &Config) -> Check {
    let p = &c.policy;
    at_least(p.candidates as u64, 1, "policy.candidates")?;
    rule(p.horizon >= 1, "policy.horizon", || format!("T must be at least 1, got {}", p.horizon))?;
    rule(p.beta.is_finite() && p.beta >= 0.0, "policy.beta", || format!("must be a finite number ≥ 0, got {}", p.beta))?;
    rule(!p.loss_bins.is_empty(), "policy.loss_bins", || "must hold at least one threshold".into())?;
    for (i, &b) in p.loss_bins.iter().enumerate() {
        rule(b.is_finite() && b >= 0.0, "policy.loss_bins", || format!("entry {i} must be a finite loss ≥ 0, got {b}"))?;
    }
    increasing(&p.loss_bins, "policy.loss_bins")?;
    device(&p.device, "policy.device")?;
    at_least(p.threads as u64, 1, "policy.threads")?;
    rule((0..=19).contains(&p.nice), "policy.nice", || format!("must be a nice increment in 0..=19, got {}", p.nice))?;
    rule(p.slice_ms <= 100, "policy.slice_ms", || format!("must be 0 (the kernel's default) or 1..=100 ms, got {}", p.slice_ms))
}

fn training(c: &Config) -> Check {
    let t = &c.training;
    at_least(t.actors as u64, 1, "training.actors")?;
    at_least(t.batch_size as u64, 1, "training.batch_size")?;
    rule(t.batch_size.is_multiple_of(t.actors), "training.batch_size", || {
        format!("must be divisible by training.actors ({}) so every actor contributes equally, got {}", t.actors, t.batch_size)
    })?;
    at_least(t.gather_per_batch as u64, 1, "training.gather_per_batch")?;
    let window = c.policy.horizon + 2;
    rule(t.history_len > window, "training.history_len", || {
        format!("must exceed the slice window policy.horizon + 2 = {window}, got {}", t.history_len)
    })?;
    positive(t.learning_rate, "training.learning_rate")?;
    if let Some(lr) = t.self_model_learning_rate {
        positive(lr, "training.self_model_learning_rate")?;
    }
    positive(t.grad_clip, "training.grad_clip")?;
    at_least(t.checkpoint_every, 1, "training.checkpoint_every")?;
    at_least(t.broadcast_every, 1, "training.broadcast_every")?;
    rule(t.slice_ms <= 100, "training.slice_ms", || format!("must be 0 (the kernel's default) or 1..=100 ms, got {}", t.slice_ms))?;
    if let Some(u) = t.max_updates {
        at_least(u, 1, "training.max_updates")?;
    }
    device(&t.device, "training.device")?;
    at_least(t.threads as u64, 1, "training.threads")
}

fn transport(c: &Config) -> Check {
    let t = &c.transport;
    let name_ok = !t.service_prefix.is_empty() && t.service_prefix.chars().all(|ch| ch.is_ascii_alphanumeric() || "-_/".contains(ch));
    rule(name_ok, "transport.service_prefix", || {
        format!("must be non-empty ASCII letters, digits, '-', '_' or '/', got `{}`", t.service_prefix)
    })?;
    at_least(t.max_in_flight as u64, 1, "transport.max_in_flight")?;
    rule(t.max_actors >= c.training.actors, "transport.max_actors", || {
        format!("must be at least training.actors ({}), got {}", c.training.actors, t.max_actors)
    })?;
    at_least(t.dead_node_check_ms, 10, "transport.dead_node_check_ms")?;
    positive(t.max_weight, "transport.max_weight")?;
    at_least(t.credit_timeout_ms, 100, "transport.credit_timeout_ms")
}

fn evaluation(c: &Config) -> Check {
    let e = &c.evaluation;
    at_least(e.validate_every, 1, "evaluation.validate_every")?;
    for (v, f) in [
        (e.val_easy, "evaluation.val_easy"),
        (e.val_hard, "evaluation.val_hard"),
        (e.transfer_train, "evaluation.transfer_train"),
        (e.transfer_val, "evaluation.transfer_val"),
        (e.transfer_test, "evaluation.transfer_test"),
        (e.probe_pool, "evaluation.probe_pool"),
        (e.dataset_episode_steps as usize, "evaluation.dataset_episode_steps"),
        (e.dataset_stride as usize, "evaluation.dataset_stride"),
    ] {
        at_least(v as u64, 1, f)?;
    }
    rule(!e.probe_alphas.is_empty(), "evaluation.probe_alphas", || "must hold at least one value".into())?;
    for (i, &a) in e.probe_alphas.iter().enumerate() {
        rule(a.is_finite() && a > 0.0, "evaluation.probe_alphas", || format!("entry {i} must be positive, got {a}"))?;
    }
    increasing(&e.probe_alphas, "evaluation.probe_alphas")?;
    rule((0.0..=1.0).contains(&e.probe_l1_ratio), "evaluation.probe_l1_ratio", || format!("must lie in [0, 1], got {}", e.probe_l1_ratio))
}

fn network(c: &Config) -> Check {
    let n = &c.network;
    let prefix_ok = !n.topic_prefix.is_empty()
        && !n.topic_prefix.starts_with('/')
        && !n.topic_prefix.ends_with('/')
        && n.topic_prefix.chars().all(|ch| ch.is_ascii_alphanumeric() || "-_/".contains(ch));
    rule(prefix_ok, "network.topic_prefix", || format!("must be ASCII letters, digits, '-', '_' or inner '/', got `{}`", n.topic_prefix))?;
    for (list, field) in [(&n.listen, "network.listen"), (&n.connect, "network.connect")] {
        for e in list.iter() {
            let ok = e.split_once('/').is_some_and(|(proto, addr)| matches!(proto, "tcp" | "tls") && addr.contains(':'));
            rule(ok, field, || format!("endpoints look like `tcp/HOST:PORT` or `tls/HOST:PORT`, got `{e}`"))?;
        }
    }
    // Whoever reaches an open listener could feed the learner slices and read its weights, so off
    // loopback a listener must check who connects: TLS on that endpoint (its certificate), or
    // zenoh's user/password (a dictionary file makes the listener refuse unknown users).
    for e in &n.listen {
        let tls = e.starts_with("tls/") && !n.tls_certificate.is_empty() && !n.tls_private_key.is_empty();
        let secured = loopback(e) || tls || !n.auth_dictionary_file.is_empty() || n.insecure;
        rule(secured, "network.listen", || {
            format!(
                "{e} is not loopback: a listener on the network needs TLS (network.tls_certificate, \
                 network.tls_private_key on a tls/ endpoint) or user/password (network.auth_dictionary_file); \
                 set network.insecure = true to opt out"
            )
        })?;
    }
    let tls = n.listen.iter().chain(&n.connect).any(|e| e.starts_with("tls/"));
    rule(!tls || !n.tls_root_ca.is_empty(), "network.tls_root_ca", || "a tls/ endpoint needs the CA certificate".into())?;
    rule(n.auth_password.is_empty() || !n.auth_user.is_empty(), "network.auth_user", || {
        "network.auth_password is set, so a user is needed too".into()
    })?;
    at_least(n.refresh_ms, 10, "network.refresh_ms")
}

fn watch(c: &Config) -> Check {
    let w = &c.watch;
    rule(w.address.eq_ignore_ascii_case("localhost") || w.address.parse::<std::net::IpAddr>().is_ok(), "watch.address", || {
        format!("must be an IP address or `localhost`, got `{}`", w.address)
    })?;
    at_least(w.preview_every, 1, "watch.preview_every")?;
    rule((2..=101).contains(&w.map_grid), "watch.map_grid", || format!("must be 2 to 101 cells, got {}", w.map_grid))?;
    at_least(w.trail as u64, 1, "watch.trail")
}

/// Whether a zenoh endpoint (`tcp/HOST:PORT` or `tls/HOST:PORT`, possibly followed by `?metadata`
/// or `#config`) reaches this machine only: 127.0.0.0/8, ::1 (also IPv4-mapped) or `localhost`.
/// Anything else, `0.0.0.0` and `[::]` included, is on the network.
fn loopback(endpoint: &str) -> bool {
    let address = endpoint.split(['?', '#']).next().unwrap_or_default();
    let Some((host, _port)) = address.split_once('/').and_then(|(_, a)| a.rsplit_once(':')) else {
        return false;
    };
    let host = host.strip_prefix('[').and_then(|h| h.strip_suffix(']')).unwrap_or(host);
    host.eq_ignore_ascii_case("localhost") || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.to_canonical().is_loopback())
}
