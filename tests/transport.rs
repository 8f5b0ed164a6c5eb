//! The iceoryx2 services as `protocol::transport` opens them: 16 actors fit, slices and weights
//! arrive intact, and a process with a disagreeing config gets a clear error.

use protocol::transport::Transport;
use protocol::wire::{HistorySlice, SliceLayout};
use protocol::{Config, GroundTruth};

use crate::util::*;

fn config(prefix: &str, sets: &[&str]) -> Config {
    let mut all = vec![format!("transport.service_prefix=\"{prefix}\"")];
    all.extend(sets.iter().map(|s| s.to_string()));
    Config::load(&root().join("configs/cpu.toml"), &all).unwrap()
}

#[test]
fn sixteen_actors_publish_to_one_learner() {
    let _serial = serial();
    let c = config("it-transport-16", &[]);
    let learner = Transport::open(&c, "learner").unwrap();
    let subscriber = learner.history_subscriber().unwrap();
    let layout = SliceLayout::new(&c);
    let actors: Vec<Transport> = (0..16).map(|k| Transport::open(&c, &format!("actor-{k}")).unwrap()).collect();
    let publishers: Vec<_> = actors.iter().map(|a| a.history_publisher().unwrap()).collect();
    assert_eq!(learner.history_publishers(), 16);
    assert_eq!(learner.alive_nodes("actor-").len(), 16);
    for (k, p) in publishers.iter().enumerate() {
        let slice = HistorySlice {
            header: protocol::wire::SliceHeader { actor_id: k as u32, step: 100 + k as u64, ..layout.header() },
            actions: vec![0.25; 2 * layout.action_dim],
            masked_actions: vec![0.0; 2 * layout.action_dim],
            losses: vec![0.5; layout.horizon],
            truth: [GroundTruth::default(); 3],
            frames: vec![k as u8; layout.frames_len()],
        };
        protocol::transport::Transport::publish_slice(p, &layout, &slice).unwrap();
    }
    let mut seen = vec![false; 16];
    while let Some(sample) = subscriber.receive().unwrap() {
        let s = HistorySlice::decode(sample.user_header(), sample.payload(), &layout, 64).unwrap();
        assert!(s.frames.iter().all(|&b| b == s.header.actor_id as u8), "payload of actor {} intact", s.header.actor_id);
        seen[s.header.actor_id as usize] = true;
    }
    assert!(seen.iter().all(|&s| s), "every actor's slice arrived: {seen:?}");
}

#[test]
fn a_process_with_another_layout_is_refused_clearly() {
    let _serial = serial();
    let _learner = Transport::open(&config("it-transport-mismatch", &[]), "learner").unwrap();
    let other = config("it-transport-mismatch", &["playroom.image_height=32", "playroom.image_width=32"]);
    let err = Transport::open(&other, "actor-0").unwrap_err().to_string();
    assert!(err.contains("it-transport-mismatch/history") && err.contains("IncompatibleAttributes"), "{err}");
    assert!(err.contains("another run with a different config"), "{err}");
}

#[test]
fn runs_with_different_prefixes_count_only_their_own_actors() {
    let _serial = serial();
    let a = Transport::open(&config("it-transport-a", &[]), "learner").unwrap();
    let _a1 = Transport::open(&config("it-transport-a", &[]), "actor-0").unwrap();
    let _b1 = Transport::open(&config("it-transport-b", &[]), "actor-0").unwrap();
    let _b2 = Transport::open(&config("it-transport-b", &[]), "actor-1").unwrap();
    assert_eq!(a.alive_nodes("actor-"), vec!["actor-0@it-transport-a".to_string()]);
}
