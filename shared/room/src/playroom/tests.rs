//! Playroom behaviour a user relies on: physics stays in the room, forces reach only actionable
//! objects, the masked action says what happened, frames are deterministic and show what the
//! ground truth says.

use std::f32::consts::{FRAC_PI_2, PI};

use protocol::config::PlayroomConfig;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::{Quat, Vec3};
use rapier3d::math::Pose;

use super::{Playroom, SHAPE_NAMES, ShapeMesh};

const CUBE: usize = 4;

fn smoke() -> PlayroomConfig {
    protocol::testing::smoke(&[]).playroom
}

fn playroom(cfg: &PlayroomConfig, seed: u64, shape: Option<usize>) -> Playroom {
    Playroom::new(cfg, seed, shape).expect("playroom builds")
}

fn random_action(rng: &mut ChaCha8Rng, dim: usize) -> Vec<f32> {
    (0..dim).map(|_| rng.random_range(-1.0..=1.0)).collect()
}

/// The action that pushes slot `slot` with `force` (full scale = 1) and nothing else.
fn push(dim: usize, slot: usize, force: [f32; 3]) -> Vec<f32> {
    let mut a = vec![0.0; dim];
    a[2 + 6 * slot..][..3].copy_from_slice(&force);
    a
}

/// Park object `i` on the floor at (x, z), at rest.
fn park(p: &mut Playroom, i: usize, x: f32, z: f32) {
    let lift = ShapeMesh::new(p.ground_truth().objects[i].shape_id as usize).half_extents().y;
    p.place_object(i, Pose::from_translation(Vec3::new(x, lift + 0.001, z)));
}

fn is_object_blue(px: &[u8]) -> bool {
    let (r, g, b) = (px[0] as i32, px[1] as i32, px[2] as i32);
    b > r + 40 && b > g + 40
}

#[test]
fn objects_stay_inside_the_room_over_long_random_runs() {
    let mut cfg = smoke();
    cfg.n_objects = 2;
    let half = cfg.room_size / 2.0;
    for seed in 0..2 {
        let mut p = playroom(&cfg, seed, None);
        p.set_scene_length(u64::MAX);
        let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
        let mut play_states = 0;
        for step in 0..3000 {
            let r = p.step(&random_action(&mut rng, p.action_dim()));
            // Scene length is unbounded, so the only reset left is an object leaving the room.
            assert!(!r.new_scene, "seed {seed}: an object left the room at step {step}");
            for i in 0..2 {
                let (pose, _, _) = p.object_state(i);
                let t = pose.translation;
                assert!(t.x.abs() < half && t.z.abs() < half && t.y > 0.0, "seed {seed} step {step}: object {i} at {t}");
            }
            play_states += p.ground_truth().is_play_state() as u32;
        }
        // Otherwise the run never exercised the pushes.
        assert!(play_states > 0, "seed {seed}: no play state in 3000 random steps");
    }
}

#[test]
fn out_of_reach_or_out_of_view_objects_get_no_force() {
    let cfg = smoke();
    // The object's state after one step of `action` from a staged start; a force that reached it
    // would make it differ from the zero action's outcome (the same start is bit-identical).
    let after = |stage: &dyn Fn(&mut Playroom), action: &[f32]| {
        let mut p = playroom(&cfg, 1, Some(CUBE));
        stage(&mut p);
        let truth = p.ground_truth().objects[0];
        let r = p.step(action);
        (truth, r.masked_action, p.object_state(0))
    };
    // Ego-motion off so the agent does not drive into it; every push entry at full scale.
    let dim = 8;
    let mut full = vec![1.0; dim];
    full[0] = 0.0;
    full[1] = 0.0;
    let zero = vec![0.0; dim];
    let beyond_delta = |p: &mut Playroom| {
        p.place_agent(0.0, 2.0, 0.0);
        p.place_object_ahead(0, cfg.delta + 0.6);
    };
    let behind = |p: &mut Playroom| {
        p.place_agent(0.0, 0.0, 0.0);
        park(p, 0, 0.0, 1.0);
    };
    for (name, stage) in [("in view beyond δ", &beyond_delta as &dyn Fn(&mut Playroom)), ("within δ behind", &behind)] {
        let (truth, masked, pushed) = after(stage, &full);
        let (_, _, still) = after(stage, &zero);
        assert_eq!(truth.actionable, 0, "{name}: {truth:?}");
        assert!(truth.in_view == 1 || truth.distance < cfg.delta, "{name}: staged wrong, {truth:?}");
        assert_eq!(pushed, still, "{name}: a full push changed the object");
        assert!(pushed.1.length() < 0.01, "{name}: the object was not at rest: {}", pushed.1);
        assert!(masked.iter().all(|&m| m == 0.0), "{name}: {masked:?}");
    }
    assert_eq!(after(&beyond_delta, &zero).0.in_view, 1, "the far object should be in view");
}

#[test]
fn an_actionable_object_moves_in_the_pushed_direction() {
    let cfg = smoke();
    let mut p = playroom(&cfg, 2, Some(CUBE));
    p.place_agent(0.0, 1.0, 0.0);
    p.place_object_ahead(0, 1.0);
    assert_eq!(p.ground_truth().objects[0].actionable, 1);
    let start = p.object_state(0).0.translation;
    let a = push(p.action_dim(), 0, [1.0, 0.0, 0.0]);
    let r = p.step(&a);
    assert_eq!(r.masked_action, a, "an actionable slot keeps its push");
    let (pose, v, _) = p.object_state(0);
    assert!(v.x > 0.5 && v.x.abs() > 5.0 * v.z.abs(), "velocity {v}");
    assert!(pose.translation.x > start.x, "{} -> {}", start, pose.translation);
}

#[test]
fn a_full_push_moves_a_one_kilogram_object_about_a_metre() {
    let cfg = smoke();
    for shape in [CUBE, 5, 12] {
        let mut p = playroom(&cfg, 3, Some(shape));
        p.place_agent(0.0, 1.5, 0.0);
        p.place_object_ahead(0, 1.0);
        assert_eq!(p.ground_truth().objects[0].actionable, 1, "{}", SHAPE_NAMES[shape]);
        let start = p.object_state(0).0.translation;
        p.step(&push(p.action_dim(), 0, [1.0, 0.0, 0.0]));
        let zero = vec![0.0; p.action_dim()];
        for _ in 0..50 {
            p.step(&zero);
        }
        let moved = p.object_state(0).0.translation - start;
        let flat = (moved.x * moved.x + moved.z * moved.z).sqrt();
        eprintln!("{}: one full push (f_max {} N for {} s) moved it {flat:.2} m", SHAPE_NAMES[shape], cfg.f_max, cfg.step_seconds);
        assert!((0.4..2.0).contains(&flat), "{}: moved {flat} m", SHAPE_NAMES[shape]);
    }
}

#[test]
fn masked_action_zeroes_empty_slots_and_blocked_ego_motion() {
    let mut cfg = smoke();
    cfg.n_objects = 2;
    let mut p = playroom(&cfg, 4, Some(CUBE));
    let dim = p.action_dim();
    // Object 0 actionable ahead, object 1 far behind: slot 0 holds object 0, slot 1 is empty.
    p.place_agent(0.0, 0.5, 0.0);
    park(&mut p, 1, 1.5, 2.0);
    p.place_object_ahead(0, 1.0);
    let a = vec![0.5; dim];
    let r = p.step(&a);
    assert_eq!(&r.masked_action[..8], &a[..8]);
    assert!(r.masked_action[8..].iter().all(|&m| m == 0.0), "{:?}", r.masked_action);

    // Both actionable: the left one (object 1) takes slot 0; only it moves under a slot-0 push.
    p.place_agent(0.0, 1.0, 0.0);
    park(&mut p, 0, 0.4, 0.0);
    park(&mut p, 1, -0.4, 0.0);
    let truth = *p.ground_truth();
    assert_eq!(truth.n_actionable, 2, "{truth:?}");
    assert!(truth.objects[1].centroid[0] < truth.objects[0].centroid[0]);
    let a = push(dim, 0, [0.0, 0.0, -1.0]);
    let r = p.step(&a);
    assert_eq!(r.masked_action, a);
    assert!(p.object_state(1).1.z < -0.5, "left object not pushed: {}", p.object_state(1).1);
    assert!(p.object_state(0).1.length() < 1e-3, "right object moved: {}", p.object_state(0).1);

    // Nose against the +x wall, driving on: blocked, so a[0] is zeroed; the turn is kept.
    let limit = cfg.room_size / 2.0 - cfg.agent_radius;
    p.place_agent(limit, 0.0, -FRAC_PI_2);
    let mut a = vec![0.0; dim];
    a[0] = 1.0;
    a[1] = 0.3;
    let r = p.step(&a);
    assert_eq!((r.masked_action[0], r.masked_action[1]), (0.0, 0.3));
    // Driving away from the wall is not blocked.
    p.place_agent(limit, 0.0, -FRAC_PI_2);
    a[0] = -1.0;
    assert_eq!(p.step(&a).masked_action[0], -1.0);
}

#[test]
fn the_agent_cannot_pass_a_wall() {
    let cfg = smoke();
    let limit = cfg.room_size / 2.0 - cfg.agent_radius;
    let mut p = playroom(&cfg, 5, None);
    p.set_scene_length(u64::MAX);
    let dim = p.action_dim();
    // Towards each wall in turn, head on and at a slant, full speed for many steps.
    for (yaw, slant) in [(-FRAC_PI_2, 0.0), (FRAC_PI_2, 0.0), (0.0, 0.0), (PI, 0.0), (-FRAC_PI_2, 0.3)] {
        p.place_agent(0.0, 0.0, yaw + slant);
        let mut a = vec![0.0; dim];
        a[0] = 1.0;
        let mut blocked = 0;
        for _ in 0..200 {
            let r = p.step(&a);
            let agent = p.agent();
            assert!(agent.x.abs() <= limit + 1e-5 && agent.z.abs() <= limit + 1e-5, "agent at {agent:?}");
            blocked += (r.masked_action[0] == 0.0) as u32;
        }
        assert!(blocked > 100, "yaw {yaw}: pushing into a wall was blocked only {blocked} of 200 steps");
    }
}

#[test]
fn same_seed_same_frames_different_seed_different_frames() {
    let cfg = smoke();
    let run = |seed: u64| {
        let mut p = playroom(&cfg, seed, None);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut frames = vec![p.frame().to_vec()];
        let mut truths = vec![*p.ground_truth()];
        for _ in 0..150 {
            p.step(&random_action(&mut rng, p.action_dim()));
            frames.push(p.frame().to_vec());
            truths.push(*p.ground_truth());
        }
        (frames, truths)
    };
    let (a, ta) = run(11);
    let (b, tb) = run(11);
    assert!(a == b, "same seed gave different frames");
    assert_eq!(ta, tb);
    let (c, _) = run(12);
    assert!(a.iter().zip(&c).filter(|(x, y)| x != y).count() > 100, "different seeds gave the same frames");
}

/// `playroom.render_backend = "gl"` is offered as a faster equivalent on a CPU only because it draws
/// the same bytes: the cpu profile's frames, two objects, seeded scenes walked by a random policy,
/// with objects placed in view near and far so their pixels (and the ground truth read from the
/// object-id channel) are compared too.
#[test]
fn vulkan_and_gl_draw_the_same_frames() {
    // Seed 3 with flat walls, seed 4 with textured ones: the shader's two paths for walls.
    let cfg = |backend: &str, seed: u64| {
        let texture = format!("playroom.wall_texture={}", if seed == 4 { 0.4 } else { 0.0 });
        protocol::testing::profile("cpu", &["playroom.n_objects=2", &format!("playroom.render_backend=\"{backend}\""), &texture]).playroom
    };
    let run = |cfg: &PlayroomConfig, seed: u64| {
        let mut p = playroom(cfg, seed, None);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut frames = vec![(p.frame().to_vec(), *p.ground_truth())];
        for step in 0..240 {
            if step % 40 == 0 {
                let distance = 0.8 + 0.4 * (step / 40) as f32;
                p.place_object_ahead(step / 40 % 2, distance);
                p.render();
            }
            p.step(&random_action(&mut rng, p.action_dim()));
            frames.push((p.frame().to_vec(), *p.ground_truth()));
        }
        (p.adapter_name(), frames)
    };
    for seed in [3, 4] {
        let (vulkan_adapter, a) = run(&cfg("vulkan", seed), seed);
        let (gl_adapter, b) = run(&cfg("gl", seed), seed);
        assert!(vulkan_adapter.ends_with("(Vulkan)") && gl_adapter.ends_with("(Gl)"), "{vulkan_adapter} / {gl_adapter}");
        assert!(a.iter().filter(|(_, t)| t.n_in_view > 0).count() > 40, "seed {seed}: too few frames with an object in view to compare");
        for (i, ((fa, ta), (fb, tb))) in a.iter().zip(&b).enumerate() {
            let differing = fa.iter().zip(fb).filter(|(x, y)| x != y).count();
            assert!(differing == 0, "seed {seed}, frame {i}: {differing} bytes differ between {vulkan_adapter} and {gl_adapter}");
            assert_eq!(ta, tb, "seed {seed}, frame {i}: the ground truth differs");
        }
    }
}

#[test]
fn object_blue_is_at_the_centroid_and_nowhere_when_nothing_is_in_view() {
    let cfg = smoke();
    let w = cfg.image_width as usize;
    for (shape, name) in SHAPE_NAMES.iter().enumerate() {
        let mut p = playroom(&cfg, 6, Some(shape));
        p.place_agent(0.0, 1.0, 0.3);
        p.place_object_ahead(0, 1.0);
        let truth = p.ground_truth().objects[0];
        assert_eq!(truth.in_view, 1, "{}", name);
        let (cx, cy) = (truth.centroid[0].round() as usize, truth.centroid[1].round() as usize);
        let near = (cy.saturating_sub(1)..=cy + 1).flat_map(|y| (cx.saturating_sub(1)..=cx + 1).map(move |x| (x, y)));
        let blue = near.filter(|&(x, y)| x < w && y < w).any(|(x, y)| is_object_blue(&p.frame()[(y * w + x) * 3..][..3]));
        assert!(blue, "{}: no object blue near centroid {:?}", name, truth.centroid);
        let blue_pixels = p.frame().chunks_exact(3).filter(|px| is_object_blue(px)).count() as u32;
        assert_eq!(blue_pixels, truth.visible_pixels, "{}: blue pixels vs id pass", name);

        // Behind the agent: nothing blue in the whole frame.
        p.place_agent(0.0, 1.0, 0.3 + PI);
        let truth = p.ground_truth().objects[0];
        assert_eq!((truth.visible_pixels, truth.in_view), (0, 0));
        assert_eq!(truth.centroid, [-1.0, -1.0]);
        assert!(!p.frame().chunks_exact(3).any(is_object_blue), "{}: blue with nothing in view", name);
    }
}

#[test]
fn every_shape_renders_and_rests_on_the_floor() {
    let cfg = smoke();
    let zero_steps = 60;
    for (shape, name) in SHAPE_NAMES.iter().enumerate() {
        let mesh = ShapeMesh::new(shape);
        let size = mesh.half_extents().max_element() * 2.0;
        assert!((0.3..=0.65).contains(&size), "{}: {size} m across", name);
        let mut p = playroom(&cfg, 8, Some(shape));
        p.place_agent(0.0, 1.0, 0.0);
        p.place_object_ahead(0, 1.0);
        let truth = p.ground_truth().objects[0];
        assert!(truth.visible_pixels >= cfg.min_visible_pixels, "{}: {truth:?}", name);
        // Drop it from 1 m, tilted, away from the agent, and let it settle.
        let tilt = Quat::from_euler(rapier3d::glamx::EulerRot::XYZ, 0.7, 0.3, 1.1);
        p.place_object(0, Pose::from_parts(Vec3::new(-1.0, 1.0, -1.0), tilt));
        let zero = vec![0.0; p.action_dim()];
        for _ in 0..zero_steps {
            assert!(!p.step(&zero).new_scene, "{}: left the room", name);
        }
        let (pose, v, _) = p.object_state(0);
        let lowest = mesh.points.iter().map(|q| (pose.rotation * *q + pose.translation).y).fold(f32::MAX, f32::min);
        assert!(pose.translation.y > 0.0 && lowest > -0.02, "{}: lowest point {lowest}", name);
        assert!(lowest < 0.02, "{}: floating, lowest point {lowest}", name);
        assert!(v.length() < 0.05, "{}: still moving at {v} after {zero_steps} steps", name);
    }
}

#[test]
fn resets_follow_the_scene_length_and_count_scenes() {
    let cfg = smoke();
    let mut p = playroom(&cfg, 9, None);
    assert_eq!(p.scene_id(), 0);
    let zero = vec![0.0; p.action_dim()];
    let mut first_reset = None;
    for step in 1..=cfg.scene_length_max {
        if p.step(&zero).new_scene {
            first_reset = Some(step);
            break;
        }
    }
    let at = first_reset.expect("a scene ended within scene_length_max steps");
    assert!((cfg.scene_length_min..cfg.scene_length_max).contains(&at), "reset after {at} steps");
    assert_eq!(p.scene_id(), 1);
    p.reset();
    assert_eq!(p.scene_id(), 2);
}

#[test]
fn in_the_agents_frame_a_push_ahead_moves_the_object_away_whichever_way_it_faces() {
    let mut cfg = smoke();
    cfg.push_frame = protocol::config::PushFrame::Agent;
    for yaw in [0.0, FRAC_PI_2, 0.75 * PI, -0.4] {
        let mut p = playroom(&cfg, 2, Some(CUBE));
        p.place_agent(0.0, 0.0, yaw);
        p.place_object_ahead(0, 1.0);
        assert_eq!(p.ground_truth().objects[0].actionable, 1, "yaw {yaw}");
        p.step(&push(p.action_dim(), 0, [0.0, 0.0, 1.0]));
        let (_, v, _) = p.object_state(0);
        let ahead = p.agent().forward();
        let along = v.x * ahead.x + v.z * ahead.z;
        let across = v.x * -ahead.z + v.z * ahead.x;
        assert!(along > 0.5 && along > 5.0 * across.abs(), "yaw {yaw}: velocity {v}, along {along}, across {across}");
    }
    // The room's frame (the default) reads the same numbers as +z of the room, whatever the heading.
    let mut p = playroom(&smoke(), 2, Some(CUBE));
    p.place_agent(0.0, 0.0, FRAC_PI_2);
    p.place_object_ahead(0, 1.0);
    p.step(&push(p.action_dim(), 0, [0.0, 0.0, 1.0]));
    let (_, v, _) = p.object_state(0);
    assert!(v.z > 0.5 && v.z > 5.0 * v.x.abs(), "velocity {v}");
}

#[test]
fn a_push_at_the_centroid_acts_on_the_seen_surface_and_turns_the_object() {
    let spin = |point: protocol::config::PushPoint| {
        let mut cfg = smoke();
        cfg.push_point = point;
        let mut p = playroom(&cfg, 2, Some(CUBE));
        p.place_agent(0.0, 1.0, 0.0);
        p.place_object_ahead(0, 1.0);
        let centre = p.object_state(0).0.translation;
        let eye = Vec3::new(0.0, cfg.agent_radius, 1.0);
        let seen = p.push_target(0).expect("the ray through the centroid meets the cube");
        assert!(seen.distance(eye) < centre.distance(eye), "{seen} is nearer the eye than the centre {centre}");
        // A sideways push: at the centre it only slides the cube; above and before the centre it
        // also turns it.
        p.step(&push(p.action_dim(), 0, [0.3, 0.0, 0.0]));
        p.object_state(0).2.length()
    };
    let (at_centre, at_centroid) = (spin(protocol::config::PushPoint::Centre), spin(protocol::config::PushPoint::Centroid));
    assert!(at_centre < 0.05, "a push at the centre of mass turns the cube at {at_centre} rad/s");
    assert!(at_centroid > 0.2, "a push at the seen surface turns the cube at only {at_centroid} rad/s");
}

/// Textured walls are there so that the agent's own motion shows when it faces a wall: one step's
/// full turn 0.6 m from a wall changes almost nothing on a flat wall and much of a textured one.
#[test]
fn a_turn_facing_a_textured_wall_shows_in_the_frame() {
    let changed = |texture: f32| {
        let cfg = protocol::testing::profile("cpu", &[&format!("playroom.wall_texture={texture}")]).playroom;
        let mut p = playroom(&cfg, 1, Some(CUBE));
        park(&mut p, 0, 1.5, 1.5);
        let z = -(cfg.room_size / 2.0 - 0.6);
        p.place_agent(0.0, z, 0.0);
        let before = p.frame().to_vec();
        p.place_agent(0.0, z, (cfg.omega_max_deg * cfg.step_seconds).to_radians());
        // The top 40% of the rows: wall only (the camera's pitch puts the floor lower down).
        let rows = (cfg.image_height as usize * 2) / 5;
        let n = rows * cfg.image_width as usize;
        let differing = before[..3 * n].chunks(3).zip(p.frame()[..3 * n].chunks(3)).filter(|(a, b)| a != b).count();
        differing as f64 / n as f64
    };
    let (flat, textured) = (changed(0.0), changed(0.4));
    assert!(flat < 0.05, "a turn changed {:.1}% of a flat wall's pixels", 100.0 * flat);
    assert!(textured > 0.15, "a turn changed only {:.1}% of a textured wall's pixels", 100.0 * textured);
}
