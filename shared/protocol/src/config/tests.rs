use super::*;

/// The profile's TOML text (these tests parse it themselves).
fn profile(name: &str) -> String {
    let path = crate::testing::profile_path(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn load(text: &str, sets: &[&str]) -> Result<Config, ConfigError> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Config::from_toml_str(text, "test.toml", &sets)
}

/// The error message of a load that must fail.
fn error(text: &str, sets: &[&str]) -> String {
    match load(text, sets) {
        Ok(_) => panic!("expected {sets:?} to be refused"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn shipped_profiles_parse_and_validate() {
    for name in ["cpu", "paper", "smoke"] {
        let c = load(&profile(name), &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(c.profile, name);
        assert_eq!(c.model.encoder_channels.len(), 12, "{name}: the paper's encoder has 12 conv layers");
    }
    let cpu = load(&profile("cpu"), &[]).unwrap();
    assert_eq!((cpu.playroom.image_height, cpu.playroom.image_width), (64, 64));
    assert_eq!(cpu.playroom.room_size, 5.0);
    assert_eq!(cpu.training.actors, 16);
    assert_eq!(cpu.slices_per_actor(), 2);
    assert_eq!(cpu.action_dim(), 8);
}

#[test]
fn missing_fields_take_the_papers_defaults() {
    let c = load("profile = \"bare\"", &[]).unwrap();
    assert_eq!(c.training.batch_size, 32);
    assert_eq!(c.training.learning_rate, 1e-4);
    assert_eq!(c.training.gather_per_batch, 3);
    assert_eq!(c.training.history_len, 250);
    assert_eq!(c.policy.candidates, 1000);
    assert_eq!(c.playroom.delta, 2.0);
    assert_eq!(c.policy.loss_bins, vec![0.28]);
}

#[test]
fn unknown_fields_are_refused_by_name() {
    let msg = error("[policy]\nbetta = 2.0", &[]);
    assert!(msg.contains("betta"), "{msg}");
    let msg = error("[polcy]\nbeta = 2.0", &[]);
    assert!(msg.contains("polcy"), "{msg}");
}

#[test]
fn wrong_types_name_the_field() {
    let msg = error("[policy]\nhorizon = \"five\"", &[]);
    assert!(msg.contains("horizon"), "{msg}");
}

#[test]
fn unknown_variant_is_refused() {
    let msg = error("[model]\nvariant = \"XX-SP\"", &[]);
    assert!(msg.contains("XX-SP") || msg.contains("variant"), "{msg}");
}

#[test]
fn unknown_render_backend_is_refused_by_name() {
    let msg = error("", &["playroom.render_backend=\"metal\""]);
    assert!(msg.contains("render_backend") && msg.contains("metal"), "{msg}");
}

#[test]
fn the_room_as_the_authors_built_it_is_a_setting_and_bad_values_are_named() {
    let c =
        load(&profile("cpu"), &["playroom.push_frame=\"agent\"", "playroom.push_point=\"centroid\"", "playroom.wall_texture=0.4"]).unwrap();
    assert_eq!((c.playroom.push_frame, c.playroom.push_point, c.playroom.wall_texture), (PushFrame::Agent, PushPoint::Centroid, 0.4));
    let d = load(&profile("cpu"), &[]).unwrap();
    assert_eq!((d.playroom.push_frame, d.playroom.push_point, d.playroom.wall_texture), (PushFrame::World, PushPoint::Centre, 0.0));
    let msg = error("", &["playroom.push_frame=\"object\""]);
    assert!(msg.contains("push_frame") && msg.contains("object"), "{msg}");
    let msg = error("", &["playroom.wall_texture=-1"]);
    assert!(msg.contains("playroom.wall_texture"), "{msg}");
    let msg = error("", &["training.self_model_learning_rate=0"]);
    assert!(msg.contains("training.self_model_learning_rate"), "{msg}");
}

#[test]
fn the_unit_of_c_is_the_papers_unless_asked_and_a_bad_one_is_named() {
    assert_eq!(load(&profile("cpu"), &[]).unwrap().policy.loss_scale, LossScale::Absolute);
    let c = load(&profile("cpu"), &["policy.loss_scale=\"batch_median\""]).unwrap();
    assert_eq!(c.policy.loss_scale, LossScale::BatchMedian);
    let msg = error("", &["policy.loss_scale=\"median\""]);
    assert!(msg.contains("loss_scale") && msg.contains("median"), "{msg}");
}

#[test]
fn overrides_apply_in_order_and_parse_toml_values() {
    let c = load(&profile("cpu"), &["policy.beta=2.5", "policy.loss_bins=[0.1, 0.2]", "model.variant=LF-SP", "policy.beta=3"]).unwrap();
    assert_eq!(c.policy.beta, 3.0);
    assert_eq!(c.policy.loss_bins, vec![0.1, 0.2]);
    assert_eq!(c.model.variant, Variant::LfSp);
    let c = load(&profile("cpu"), &["training.max_updates=7", "playroom.fixed_shape_per_actor=true"]).unwrap();
    assert_eq!(c.training.max_updates, Some(7));
    assert!(c.playroom.fixed_shape_per_actor);
}

#[test]
fn bad_overrides_are_refused_with_the_assignment() {
    let msg = error(&profile("cpu"), &["policy.beta"]);
    assert!(msg.contains("--set policy.beta") && msg.contains("section.key=value"), "{msg}");
    let msg = error(&profile("cpu"), &["policy.bta=1"]);
    assert!(msg.contains("bta"), "{msg}");
    let msg = error(&profile("cpu"), &["policy=1"]);
    assert!(msg.contains("section"), "{msg}");
    let msg = error(&profile("cpu"), &["policy..beta=1"]);
    assert!(msg.contains("dotted"), "{msg}");
    let msg = error(&profile("cpu"), &["policy.beta.x=1"]);
    assert!(msg.contains("not a section"), "{msg}");
}

/// Each validation rule, with the field it names and the rule it states.
#[test]
fn validation_rules_name_field_and_rule() {
    let cases: &[(&str, &str, &str)] = &[
        ("training.batch_size=30", "training.batch_size", "divisible by training.actors (16)"),
        ("policy.horizon=0", "policy.horizon", "T must be at least 1"),
        ("policy.loss_bins=[0.44, 0.28]", "policy.loss_bins", "strictly increasing"),
        ("policy.loss_bins=[0.28, 0.28]", "policy.loss_bins", "strictly increasing"),
        ("policy.loss_bins=[]", "policy.loss_bins", "at least one threshold"),
        ("policy.loss_bins=[-0.1]", "policy.loss_bins", "finite loss"),
        ("policy.beta=-1.0", "policy.beta", "≥ 0"),
        ("policy.beta=nan", "policy.beta", "finite"),
        ("policy.candidates=0", "policy.candidates", "at least 1"),
        ("policy.device=\"tpu\"", "policy.device", "`cpu`, `cuda` or `cuda:N`"),
        ("training.device=\"cuda:x\"", "training.device", "`cpu`, `cuda` or `cuda:N`"),
        ("policy.threads=0", "policy.threads", "at least 1"),
        ("policy.nice=20", "policy.nice", "0..=19"),
        ("policy.nice=-5", "policy.nice", "0..=19"),
        ("policy.slice_ms=101", "policy.slice_ms", "1..=100"),
        ("training.slice_ms=500", "training.slice_ms", "1..=100"),
        ("playroom.n_objects=3", "playroom.n_objects", "1 or 2"),
        ("watch.address=\"my-laptop\"", "watch.address", "an IP address or `localhost`"),
        ("watch.preview_every=0", "watch.preview_every", "at least 1"),
        ("watch.map_grid=1", "watch.map_grid", "2 to 101 cells"),
        ("watch.trail=0", "watch.trail", "at least 1"),
        ("playroom.room_size=0.0", "playroom.room_size", "positive"),
        ("playroom.room_size=1.0", "playroom.room_size", "4 × playroom.agent_radius"),
        ("playroom.image_height=4", "playroom.image_height", "at least 8"),
        ("playroom.camera_fov_deg=180.0", "playroom.camera_fov_deg", "(0, 170)"),
        ("playroom.camera_pitch_deg=-90.0", "playroom.camera_pitch_deg", "(-89, 89)"),
        ("playroom.delta=0.0", "playroom.delta", "positive"),
        ("playroom.substeps=0", "playroom.substeps", "at least 1"),
        ("playroom.scene_length_max=8192", "playroom.scene_length_min", "below playroom.scene_length_max"),
        ("playroom.scene_length_min=5", "playroom.scene_length_min", "slice window"),
        ("model.encoder_channels=[16, 16, 16]", "model.encoder_channels", "even number"),
        ("model.encoder_channels=[16, 0]", "model.encoder_channels", "entry 1 must be positive"),
        ("model.latent_dim=0", "model.latent_dim", "at least 1"),
        ("model.max_pools=7", "model.max_pools", "at most half the conv layers (6)"),
        ("training.actors=0", "training.actors", "at least 1"),
        ("transport.credit_timeout_ms=5", "transport.credit_timeout_ms", "at least 100"),
        ("network.topic_prefix=\"/playroom\"", "network.topic_prefix", "inner '/'"),
        ("network.listen=[\"udp/0.0.0.0:7447\"]", "network.listen", "`tcp/HOST:PORT`"),
        ("network.connect=[\"tcp/10.0.0.5\"]", "network.connect", "`tcp/HOST:PORT`"),
        ("network.connect=[\"tls/10.0.0.5:7447\"]", "network.tls_root_ca", "CA certificate"),
        ("network.listen=[\"tcp/0.0.0.0:7447\"]", "network.listen", "tcp/0.0.0.0:7447 is not loopback"),
        ("network.listen=[\"tls/0.0.0.0:7447\"]", "network.listen", "needs TLS (network.tls_certificate"),
        ("network.auth_password=\"pw\"", "network.auth_user", "a user is needed"),
        ("network.refresh_ms=1", "network.refresh_ms", "at least 10"),
        ("training.history_len=6", "training.history_len", "slice window"),
        ("training.learning_rate=0.0", "training.learning_rate", "positive"),
        ("training.grad_clip=-1.0", "training.grad_clip", "positive"),
        ("training.max_updates=0", "training.max_updates", "at least 1"),
        ("transport.service_prefix=\"a b\"", "transport.service_prefix", "ASCII"),
        ("transport.max_actors=8", "transport.max_actors", "at least training.actors"),
        ("transport.max_in_flight=0", "transport.max_in_flight", "at least 1"),
        ("evaluation.probe_alphas=[0.1, 0.01]", "evaluation.probe_alphas", "strictly increasing"),
        ("evaluation.probe_l1_ratio=1.5", "evaluation.probe_l1_ratio", "[0, 1]"),
        ("evaluation.val_hard=0", "evaluation.val_hard", "at least 1"),
    ];
    let cpu = profile("cpu");
    for (set, field, rule) in cases {
        let msg = error(&cpu, &[set]);
        assert!(
            msg.starts_with(&format!("invalid config: {field}: ")) && msg.contains(rule),
            "--set {set}: expected field `{field}` and rule `{rule}`, got: {msg}"
        );
    }
}

/// A listener off loopback is refused unless it checks who connects (TLS on its endpoint, or a
/// user/password dictionary) or the user opted out with network.insecure.
#[test]
fn a_listener_on_the_network_needs_tls_or_a_password_unless_insecure() {
    let cpu = profile("cpu");
    let refused = |sets: &[&str]| {
        let msg = error(&cpu, sets);
        assert!(
            msg.starts_with("invalid config: network.listen: ")
                && msg.contains("is not loopback")
                && msg.contains("network.insecure = true"),
            "{sets:?}: {msg}"
        );
        msg
    };
    refused(&["network.listen=[\"tcp/10.0.0.5:7447\"]"]);
    refused(&["network.listen=[\"tcp/[::]:7447\"]"]);
    // Looks like loopback by prefix, resolves anywhere.
    refused(&["network.listen=[\"tcp/127.0.0.1.nip.io:7447\"]"]);
    // Certificates secure tls/ endpoints only; a plain tcp/ one beside them is still open.
    let tls = [
        "network.tls_root_ca=/etc/playroom/ca.pem",
        "network.tls_certificate=/etc/playroom/server.pem",
        "network.tls_private_key=/etc/playroom/server.key",
    ];
    let msg = refused(&[&["network.listen=[\"tls/0.0.0.0:7447\", \"tcp/0.0.0.0:7448\"]"], &tls[..]].concat());
    assert!(msg.contains("tcp/0.0.0.0:7448") && !msg.contains("tls/0.0.0.0:7447"), "{msg}");
    // A certificate without its key is no TLS listener.
    refused(&["network.listen=[\"tls/0.0.0.0:7447\"]", tls[0], tls[1]]);
    refused(&["network.listen=[\"tcp/0.0.0.0:7447\"]", "network.auth_user=actor-host", "network.auth_password=pw"]);

    let accepted = |sets: &[&str]| load(&cpu, sets).unwrap_or_else(|e| panic!("{sets:?}: {e}"));
    accepted(&[&["network.listen=[\"tls/0.0.0.0:7447\"]"], &tls[..]].concat());
    accepted(&["network.listen=[\"tcp/0.0.0.0:7447\"]", "network.auth_dictionary_file=/etc/playroom/users.txt"]);
    let c = accepted(&["network.listen=[\"tcp/0.0.0.0:7447\", \"tcp/10.0.0.5:7448\"]", "network.insecure=true"]);
    assert!(c.network.insecure);
    for e in [
        "tcp/127.0.0.1:7447",
        "tcp/127.1.2.3:7447",
        "tcp/[::1]:7447",
        "tcp/localhost:7447",
        "tcp/127.0.0.1:7447#iface=lo",
        "tcp/[::ffff:127.0.0.1]:7447",
    ] {
        accepted(&[&format!("network.listen=[\"{e}\"]")]);
    }
    for e in ["tls/127.0.0.1:7447", "tls/[::1]:7447", "tls/localhost:7447"] {
        accepted(&[&format!("network.listen=[\"{e}\"]"), tls[0]]);
    }
    // The rule is the listener's: connecting anywhere is an actor host's business.
    accepted(&["network.connect=[\"tcp/10.0.0.5:7447\"]"]);
    // Off unless asked for.
    let c = accepted(&[]);
    assert!(!c.network.insecure && !c.network.gossip, "{:?}", c.network);
}

#[test]
fn resolved_config_round_trips_through_the_run_directory() {
    let dir = tempfile::tempdir().unwrap();
    let c = load(&profile("smoke"), &["policy.beta=4.0"]).unwrap();
    let path = c.write_resolved(&dir.path().join("run")).unwrap();
    let back = Config::load(&path, &[]).unwrap();
    assert_eq!(back, c);
    assert_eq!(back.policy.beta, 4.0);
}

#[test]
fn missing_file_names_the_path() {
    let err = Config::load(std::path::Path::new("/nonexistent/x.toml"), &[]).unwrap_err();
    assert!(err.to_string().contains("/nonexistent/x.toml"), "{err}");
}
