use super::*;
use protocol::GroundTruth;

/// The smoke profile: 4 actors, batch 8 (2 slices per actor), gather 3, horizon 5, 16 actor slots.
fn config(sets: &[&str]) -> Config {
    protocol::testing::smoke(sets)
}

/// A slice as an honest actor sends it: contribution `c`, taken after (c + 1) × 3 env steps.
fn honest(actor: u32, incarnation: u64, c: u64) -> HistorySlice {
    let l = SliceLayout::new(&config(&[]));
    let steps = (c + 1) * 3;
    HistorySlice {
        header: SliceHeader {
            actor_id: actor,
            incarnation,
            contribution: c,
            env_steps: steps,
            play_steps: steps / 2,
            distance_sum: steps as f64 * 1.5,
            step: steps - 1,
            ..l.header()
        },
        actions: vec![0.5; 2 * l.action_dim],
        masked_actions: vec![0.0; 2 * l.action_dim],
        losses: vec![0.1; l.horizon],
        truth: [GroundTruth { n_objects: 1, mean_distance: 1.5, ..GroundTruth::default() }; 3],
        frames: vec![7; l.frames_len()],
    }
}

fn bytes(s: &HistorySlice) -> Vec<u8> {
    let l = SliceLayout::new(&config(&[]));
    let mut buf = vec![0; l.payload_len()];
    s.encode_into(&l, &mut buf);
    buf
}

/// The publisher id every test actor sends from (iceoryx2 gives each publisher its own).
const PUBLISHER: u128 = 7;

fn send(b: &mut Batcher, s: &HistorySlice) -> Result<Accepted, SliceError> {
    b.accept(&s.header, &bytes(s), PUBLISHER)
}

#[test]
fn batches_take_evenly_from_the_actors_with_data() {
    let mut b = Batcher::new(&config(&[]));
    for actor in [0, 3, 5] {
        for c in [0, 0, 1, 1] {
            send(&mut b, &honest(actor, 1, c)).unwrap();
        }
    }
    let batch = b.take(6).unwrap();
    let mut per_actor = [0; 8];
    batch.iter().for_each(|s| per_actor[s.header.actor_id as usize] += 1);
    assert_eq!(per_actor, [2, 0, 0, 2, 0, 2, 0, 0]);
    assert!(b.take(7).is_none(), "only 6 slices are left");
}

#[test]
fn malformed_slices_are_refused_and_counted_by_reason() {
    let mut b = Batcher::new(&config(&[]));
    let good = honest(1, 1, 0);
    let mut h = good.header;
    h.format_version = 99;
    assert!(b.accept(&h, &bytes(&good), PUBLISHER).is_err());
    assert!(b.accept(&good.header, &bytes(&good)[1..], PUBLISHER).is_err());
    let mut p = bytes(&good);
    p[0..4].copy_from_slice(&f32::NAN.to_ne_bytes());
    assert!(b.accept(&good.header, &p, PUBLISHER).is_err());
    assert!(send(&mut b, &honest(16, 1, 0)).is_err(), "actor id beyond the 16 slots");
    let [format_version, length, non_finite, actor_id, ..] = b.refused.0;
    assert_eq!((format_version, length, non_finite, actor_id), (1, 1, 1, 1));
    assert_eq!(b.queued(), 0, "nothing malformed is queued");
}

/// A way to spoil a slice or header that the batcher must refuse.
type Spoil<T> = Box<dyn Fn(&mut T)>;

#[test]
fn finite_but_absurd_values_are_refused() {
    let cases: Vec<(&str, Spoil<HistorySlice>)> = vec![
        ("actions", Box::new(|s| s.actions[3] = 3.4e38)),
        ("actions", Box::new(|s| s.actions[0] = -1.01)),
        ("masked_actions", Box::new(|s| s.masked_actions[1] = 2.0)),
        ("losses", Box::new(|s| s.losses[0] = -0.1)),
        ("losses", Box::new(|s| s.losses[4] = 1e6)),
        ("truth.agent_position", Box::new(|s| s.truth[0].agent_position = [1e4, 0.0])),
        ("truth.position", Box::new(|s| s.truth[1].objects[0].position = [0.0, -50.0, 0.0])),
        ("truth.mean_distance", Box::new(|s| s.truth[2].mean_distance = 1e9)),
        ("truth.counts", Box::new(|s| s.truth[0].n_actionable = 2)),
        ("truth.objects", Box::new(|s| s.truth[0].objects[0].shape_id = 99)),
    ];
    for (section, spoil) in cases {
        let mut b = Batcher::new(&config(&[]));
        let mut s = honest(2, 1, 0);
        spoil(&mut s);
        assert_eq!(send(&mut b, &s), Err(SliceError::OutOfRange { section }), "{section}");
        assert_eq!(b.refused.0[SliceError::OutOfRange { section }.reason()], 1);
    }
}

#[test]
fn counters_that_contradict_each_other_or_jump_are_refused() {
    let spoiled: Vec<Spoil<SliceHeader>> = vec![
        Box::new(|h| h.play_steps = h.env_steps + 1),
        Box::new(|h| h.distance_sum = 1e300),
        Box::new(|h| h.contribution = u64::MAX),
        Box::new(|h| h.env_steps = 1_000_000_000),
    ];
    for spoil in spoiled {
        let mut b = Batcher::new(&config(&[]));
        let mut s = honest(2, 1, 0);
        spoil(&mut s.header);
        assert!(matches!(send(&mut b, &s), Err(SliceError::Counters { .. })), "{:?}", s.header);
    }
    // Within one incarnation: backwards, or 10^9 steps further a moment later.
    let mut b = Batcher::new(&config(&[]));
    send(&mut b, &honest(2, 1, 5)).unwrap();
    assert!(matches!(send(&mut b, &honest(2, 1, 4)), Err(SliceError::Counters { .. })), "backwards");
    let mut jump = honest(2, 1, 400_000_000);
    jump.header.step = 10;
    assert!(matches!(send(&mut b, &jump), Err(SliceError::Counters { .. })), "a jump of 1.2e9 env steps");
    send(&mut b, &honest(2, 1, 6)).unwrap();
    // A first sighting past contribution 0 counts from there: only 5 -> 6 is counted.
    assert_eq!(b.totals.env_steps, 3);
}

#[test]
fn a_live_actor_cannot_be_taken_over() {
    let mut b = Batcher::new(&config(&[]));
    let t0 = Instant::now();
    b.set_live_actors([(2, 7)]);
    b.check_and_queue(&honest(2, 7, 0).header, &bytes(&honest(2, 7, 0)), PUBLISHER, t0).unwrap();
    let spoof = honest(2, 666, 0);
    let later = t0 + Duration::from_secs(1);
    assert_eq!(b.check_and_queue(&spoof.header, &bytes(&spoof), PUBLISHER, later), Err(SliceError::Takeover { actor: 2 }));
    assert_eq!(&b.credits()[4..6], &[7, 0], "the live actor keeps its credits");
    // Its process is gone (dead-node check): the new incarnation takes over at once.
    b.set_live_actors([]);
    assert_eq!(b.check_and_queue(&spoof.header, &bytes(&spoof), PUBLISHER, later), Ok(Accepted::Joined));
    assert_eq!(&b.credits()[4..6], &[666, 0]);
}

#[test]
fn a_silent_remote_actor_is_taken_over_after_the_timeout() {
    let mut b = Batcher::new(&config(&[]));
    let t0 = Instant::now();
    let (old, new) = (honest(3, 1, 0), honest(3, 2, 0));
    b.check_and_queue(&old.header, &bytes(&old), PUBLISHER, t0).unwrap();
    let soon = t0 + Duration::from_secs(2);
    assert_eq!(b.check_and_queue(&new.header, &bytes(&new), PUBLISHER, soon), Err(SliceError::Takeover { actor: 3 }));
    let after = t0 + Duration::from_millis(config(&[]).transport.takeover_ms + 1);
    assert_eq!(b.check_and_queue(&new.header, &bytes(&new), PUBLISHER, after), Ok(Accepted::Joined));
}

#[test]
fn queues_are_bounded_and_drops_counted() {
    let mut b = Batcher::new(&config(&[]));
    // max_queued_contributions = 4 in the default, 2 slices each: 8 queued at most.
    for c in 0..10 {
        send(&mut b, &honest(1, 1, c)).unwrap();
        send(&mut b, &honest(1, 1, c)).unwrap();
    }
    assert_eq!(b.queued(), 8);
    assert_eq!(b.dropped, 12);
    let batch = b.take(8).unwrap();
    assert!(batch.iter().all(|s| s.header.contribution >= 6), "the newest are kept");
}

#[test]
fn credits_and_statistics_follow_incarnations() {
    let mut b = Batcher::new(&config(&[]));
    let t0 = Instant::now();
    for c in [0, 0, 1, 1] {
        let s = honest(2, 7, c);
        b.check_and_queue(&s.header, &bytes(&s), PUBLISHER, t0).unwrap();
    }
    b.take(4).unwrap();
    assert_eq!(&b.credits()[4..6], &[7, 2], "4 slices = 2 contributions consumed");
    assert_eq!(b.totals.env_steps, 6);
    // The actor restarts (its old process is gone): counters start again, totals keep growing.
    let s = honest(2, 8, 0);
    b.check_and_queue(&s.header, &bytes(&s), PUBLISHER, t0 + Duration::from_secs(60)).unwrap();
    assert_eq!(&b.credits()[4..6], &[8, 0]);
    assert_eq!(b.totals.env_steps, 9);
    assert_eq!(b.totals.play_steps, 3 + 1);
}

#[test]
fn a_contribution_lost_in_transit_is_skipped_once_a_later_one_is_consumed() {
    // 2 slices per contribution; contribution 1 never arrives (a bridge died with it).
    let mut b = Batcher::new(&config(&[]));
    for c in [0, 0, 2] {
        send(&mut b, &honest(1, 5, c)).unwrap();
    }
    b.take(2).unwrap();
    assert_eq!(&b.credits()[2..4], &[5, 1], "contribution 0 done");
    b.take(1).unwrap();
    assert_eq!(&b.credits()[2..4], &[5, 2], "half of 2 taken: 0 and the lost 1 are done, 2 is not");
    send(&mut b, &honest(1, 5, 2)).unwrap();
    b.take(1).unwrap();
    assert_eq!(&b.credits()[2..4], &[5, 3], "all of 2 taken");
}

#[test]
fn a_batch_has_the_models_shapes() {
    let c = config(&[]);
    let mut b = Batcher::new(&c);
    for a in 0..4 {
        send(&mut b, &honest(a, 1, 0)).unwrap();
    }
    let slices = b.take(4).unwrap();
    let batch = to_batch(&slices, &SliceLayout::new(&c), (32, 32), Device::Cpu);
    assert_eq!(batch.frames.size(), vec![4, 3, 32, 32, 3]);
    assert_eq!(batch.actions.size(), vec![4, 2, 8]);
    assert_eq!(batch.masked_actions.size(), vec![4, 2, 8]);
    assert_eq!(batch.losses.size(), vec![4, 5]);
    assert_eq!(batch.losses.double_value(&[0, 1]), f64::from(0.1f32));
}

#[test]
fn a_counter_jump_is_refused_and_cannot_move_the_totals_out_of_range() {
    let mut b = Batcher::new(&config(&[]));
    // A stream first heard from at contribution 10^6 with env steps near u64::MAX.
    let mut jump = honest(1, 3, 1_000_000);
    jump.header.env_steps = u64::MAX - 10;
    jump.header.step = 5;
    assert!(matches!(send(&mut b, &jump), Err(SliceError::Counters { .. })));
    // One first heard from past its first contribution, within what the run allows (an actor
    // that was running before this learner): its earlier counts are not the run's to add.
    let late = honest(2, 4, 1000);
    send(&mut b, &late).unwrap();
    assert_eq!(b.totals, PlayStats::default());
    // Then play steps or distance that grow faster than env steps are refused.
    let mut play = honest(2, 4, 1001);
    play.header.play_steps = late.header.play_steps + 4;
    assert!(matches!(send(&mut b, &play), Err(SliceError::Counters { detail }) if detail.contains("play steps grew")));
    let mut far = honest(2, 4, 1001);
    far.header.distance_sum = late.header.distance_sum + 3.0 * 1000.0;
    assert!(matches!(send(&mut b, &far), Err(SliceError::Counters { detail }) if detail.contains("distance sum grew")));
    send(&mut b, &honest(2, 4, 1001)).unwrap();
    assert_eq!((b.totals.env_steps, b.totals.play_steps), (3, 2));
    assert!(b.totals.distance_sum <= 3.0 * f64::from(SliceLimits::new(&config(&[])).distance));
    // A resumed run allows for how long it has trained: the same jump an hour later is still
    // beyond what an actor can step, a long-running actor's counters are not.
    let mut resumed = Batcher::new(&config(&[]));
    resumed.resume(PlayStats::default(), 3600.0);
    assert!(matches!(send(&mut resumed, &jump), Err(SliceError::Counters { .. })));
    let mut long_running = honest(1, 3, 50_000_000);
    long_running.header.step = 5;
    send(&mut resumed, &long_running).unwrap();
}

#[test]
fn a_second_writer_in_a_live_stream_is_refused_as_a_takeover() {
    let mut b = Batcher::new(&config(&[]));
    let t0 = Instant::now();
    let real = |c| honest(1, 9, c);
    b.check_and_queue(&real(0).header, &bytes(&real(0)), PUBLISHER, t0).unwrap();
    // Another publisher that read actor 1's incarnation sends its next contribution first.
    let soon = t0 + Duration::from_millis(10);
    assert_eq!(b.check_and_queue(&real(1).header, &bytes(&real(1)), 99, soon), Err(SliceError::Takeover { actor: 1 }));
    assert_eq!(b.check_and_queue(&real(1).header, &bytes(&real(1)), PUBLISHER, soon), Ok(Accepted::Queued), "the real one is trained on");
    // The same actor through a restarted bridge (a new publisher) once the old one went silent.
    let later = soon + Duration::from_millis(config(&[]).transport.takeover_ms + 1);
    assert_eq!(b.check_and_queue(&real(2).header, &bytes(&real(2)), 42, later), Ok(Accepted::Queued));
    assert_eq!(b.check_and_queue(&real(3).header, &bytes(&real(3)), PUBLISHER, later), Err(SliceError::Takeover { actor: 1 }));
}
