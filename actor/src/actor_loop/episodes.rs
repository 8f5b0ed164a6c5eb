//! A tally of play episodes — runs of consecutive play states — by how long they lasted and what
//! ended each, and of steps spent facing a nearby wall, logged beside the stage line. It answers
//! what the play share alone cannot: when an agent plays little, does it never reach an object,
//! or reach it and lose it at once, and how (a push out of reach, the object thrown up, the agent
//! turning away)? Every variant logs it, so a curious run and its random twin compare directly.

use protocol::GroundTruth;
use protocol::config::PlayroomConfig;

use crate::playroom::agent::wrap_angle;

/// An object whose centre of mass rose more than this in the step that ended play was thrown up:
/// a push with f_y above g lifts a 1 kg object ~0.1 m in one 0.1-s step, while sliding or rolling
/// on the floor moves its centre by millimetres vertically.
const AIRBORNE_RISE_M: f32 = 0.05;

/// "Facing a wall": the wall straight ahead is nearer the camera than this. At the cpu profile's
/// 60° field of view the wall then fills the frame's width, so the frame is mostly flat colour.
const WALL_NEAR_M: f32 = 1.0;

/// What ended a play episode, in the order the causes are tested.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The scene ended (its length reached, or the object left the room).
    SceneEnd,
    /// The object's centre rose by more than [`AIRBORNE_RISE_M`]: a push threw it up.
    Airborne,
    /// The object is farther than δ.
    OutOfReach,
    /// Within δ but out of the frame, mostly because the agent turned.
    TurnedAway,
    /// Within δ but out of the frame, mostly because the object or the agent moved.
    OutOfView,
}

impl Ending {
    const ALL: [Ending; 5] = [Ending::SceneEnd, Ending::Airborne, Ending::OutOfReach, Ending::TurnedAway, Ending::OutOfView];
}

/// "At a wall": an object's centre nearer a wall than this (36% of the cpu profile's floor).
const AT_WALL_M: f32 = 0.5;

/// Episode lengths (play states) are counted in these bins: 1, 2–4, 5–9, 10–39, 40 or more.
const LENGTH_BINS: [u64; 4] = [2, 5, 10, 40];

#[derive(Debug, Default, Clone, PartialEq)]
pub struct Tally {
    pub steps: u64,
    pub facing_wall: u64,
    /// Steps facing a nearby wall with no object in view: the wall alone is what the agent sees.
    pub facing_wall_alone: u64,
    pub episodes: u64,
    /// Play states in the episodes that ended.
    pub play_steps: u64,
    /// Play states (counted as they happen) whose actionable object is within [`AT_WALL_M`] of a
    /// wall: an object pinned against a wall barely moves whatever the push, so its force cannot be
    /// read from the frames (the paper's "degeneracy" of inverse dynamics).
    pub play_at_wall: u64,
    pub longest: u64,
    pub by_length: [u64; 5],
    pub by_ending: [u64; 5],
}

/// Play episodes since the last `take`, and the one under way.
#[derive(Debug, Default)]
pub struct Episodes {
    tally: Tally,
    /// Play states so far in the episode under way (0: not in play).
    current: u64,
}

impl Episodes {
    /// Count one env step from o_t (`before`) to o_{t+1} (`after`); `new_scene`: the step ended the
    /// scene and `after` is the next scene's first frame.
    pub fn step(&mut self, cfg: &PlayroomConfig, before: &GroundTruth, after: &GroundTruth, new_scene: bool) {
        self.tally.steps += 1;
        let facing = wall_ahead(cfg, before) < WALL_NEAR_M;
        self.tally.facing_wall += facing as u64;
        self.tally.facing_wall_alone += (facing && before.n_in_view == 0) as u64;
        if !before.is_play_state() {
            return;
        }
        self.current += 1;
        let half = cfg.room_size / 2.0;
        let at_wall = (0..before.n_objects as usize).filter(|&i| before.objects[i].actionable == 1).any(|i| {
            let p = before.objects[i].position;
            half - p[0].abs().max(p[2].abs()) < AT_WALL_M
        });
        self.tally.play_at_wall += at_wall as u64;
        let ending = if new_scene {
            Some(Ending::SceneEnd)
        } else if after.is_play_state() {
            None
        } else {
            Some(ending(cfg, before, after))
        };
        if let Some(e) = ending {
            let t = &mut self.tally;
            t.episodes += 1;
            t.play_steps += self.current;
            t.longest = t.longest.max(self.current);
            t.by_length[LENGTH_BINS.iter().take_while(|&&b| self.current >= b).count()] += 1;
            t.by_ending[e as usize] += 1;
            self.current = 0;
        }
    }

    /// The tally since the last take, and start counting afresh (the episode under way goes on).
    pub fn take(&mut self) -> Tally {
        std::mem::take(&mut self.tally)
    }

    /// One log line of the tally since the last line, then start afresh.
    pub fn log(&mut self, id: u32, policy_version: u64) {
        let t = self.take();
        if t.steps == 0 {
            return;
        }
        let [scene, airborne, reach, turned, view] = Ending::ALL.map(|e| t.by_ending[e as usize]);
        let [l1, l2_4, l5_9, l10_39, l40] = t.by_length;
        let mean = if t.episodes > 0 { t.play_steps as f64 / t.episodes as f64 } else { 0.0 };
        tracing::info!(
            id,
            policy_version,
            steps = t.steps,
            facing_wall = t.facing_wall,
            facing_wall_alone = t.facing_wall_alone,
            play_at_wall = t.play_at_wall,
            episodes = t.episodes,
            play_steps = t.play_steps,
            mean_length = (mean * 100.0).round() / 100.0,
            longest = t.longest,
            len_1 = l1,
            len_2_4 = l2_4,
            len_5_9 = l5_9,
            len_10_39 = l10_39,
            len_40 = l40,
            end_scene = scene,
            end_airborne = airborne,
            end_reach = reach,
            end_turned = turned,
            end_view = view,
            "play episodes: lengths and what ended them, steps facing a wall"
        );
    }
}

/// What ended play between `before` (a play state) and `after` (not one, same scene), judged by
/// the first object actionable in `before`.
fn ending(cfg: &PlayroomConfig, before: &GroundTruth, after: &GroundTruth) -> Ending {
    let n = before.n_objects as usize;
    let i = (0..n).find(|&i| before.objects[i].actionable == 1).unwrap_or(0);
    let (o0, o1) = (&before.objects[i], &after.objects[i]);
    if o1.position[1] - o0.position[1] > AIRBORNE_RISE_M {
        return Ending::Airborne;
    }
    if o1.distance > cfg.delta {
        return Ending::OutOfReach;
    }
    // The object's bearing moved by the agent's turn and by everything else; the larger part names
    // the cause.
    let turn = wrap_angle(after.agent_yaw - before.agent_yaw);
    let moved = wrap_angle(bearing(after, i) - bearing(before, i));
    if turn.abs() > wrap_angle(moved + turn).abs() { Ending::TurnedAway } else { Ending::OutOfView }
}

/// Bearing of object `i` from the agent's heading, radians (positive: to the left, the side a
/// positive yaw rate turns to).
pub fn bearing(truth: &GroundTruth, i: usize) -> f32 {
    let [ax, az] = truth.agent_position;
    let p = truth.objects[i].position;
    let (dx, dz) = (p[0] - ax, p[2] - az);
    // The heading (−sin yaw, −cos yaw) points at the object when yaw = atan2(−dx, −dz).
    wrap_angle((-dx).atan2(-dz) - truth.agent_yaw)
}

/// Distance from the agent's centre along its heading to the wall ahead, metres.
pub fn wall_ahead(cfg: &PlayroomConfig, truth: &GroundTruth) -> f32 {
    let half = cfg.room_size / 2.0;
    let [x, z] = truth.agent_position;
    let (fx, fz) = (-truth.agent_yaw.sin(), -truth.agent_yaw.cos());
    let along = |pos: f32, dir: f32| if dir.abs() < 1e-6 { f32::INFINITY } else { (half * dir.signum() - pos) / dir };
    along(x, fx).min(along(z, fz))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> PlayroomConfig {
        protocol::testing::profile("cpu", &[]).playroom
    }

    /// The agent at the origin facing −z, one object at (x, y, z) in view, actionable within δ.
    fn truth(cfg: &PlayroomConfig, yaw: f32, pos: [f32; 3], in_view: bool) -> GroundTruth {
        let mut t = GroundTruth { n_objects: 1, agent_yaw: yaw, ..Default::default() };
        let distance = (pos[0].powi(2) + (pos[1] - cfg.agent_radius).powi(2) + pos[2].powi(2)).sqrt();
        let actionable = in_view && distance <= cfg.delta;
        t.objects[0].position = pos;
        t.objects[0].distance = distance;
        t.objects[0].in_view = in_view as u32;
        t.objects[0].actionable = actionable as u32;
        t.n_in_view = in_view as u32;
        t.n_actionable = actionable as u32;
        t
    }

    #[test]
    fn each_way_of_losing_an_object_is_told_apart() {
        let c = cfg();
        let play = truth(&c, 0.0, [0.0, 0.2, -1.0], true);
        let cases = [
            (truth(&c, 0.0, [0.0, 0.6, -1.2], false), Ending::Airborne),
            (truth(&c, 0.0, [0.0, 0.2, -3.0], true), Ending::OutOfReach),
            (truth(&c, 1.2, [0.0, 0.2, -1.0], false), Ending::TurnedAway),
            (truth(&c, 0.0, [1.2, 0.2, -0.3], false), Ending::OutOfView),
        ];
        for (after, expected) in cases {
            let mut e = Episodes::default();
            e.step(&c, &play, &play, false);
            e.step(&c, &play, &after, false);
            let t = e.take();
            assert_eq!((t.episodes, t.play_steps, t.longest), (1, 2, 2), "{expected:?}");
            assert_eq!(t.by_ending[expected as usize], 1, "{expected:?}: {t:?}");
            assert_eq!(t.by_length, [0, 1, 0, 0, 0]);
        }
        let mut e = Episodes::default();
        e.step(&c, &play, &play, true);
        assert_eq!(e.take().by_ending[Ending::SceneEnd as usize], 1);
    }

    #[test]
    fn an_episode_under_way_is_counted_when_it_ends() {
        let c = cfg();
        let play = truth(&c, 0.0, [0.0, 0.2, -1.0], true);
        let none = truth(&c, 0.0, [0.0, 0.2, -4.0], false);
        let mut e = Episodes::default();
        e.step(&c, &none, &play, false);
        for _ in 0..11 {
            e.step(&c, &play, &play, false);
        }
        assert_eq!(e.take().episodes, 0, "still in play");
        e.step(&c, &play, &none, false);
        let t = e.take();
        assert_eq!((t.episodes, t.play_steps, t.steps), (1, 12, 1));
        assert_eq!(t.by_length, [0, 0, 0, 1, 0]);
    }

    #[test]
    fn play_with_an_object_at_a_wall_is_counted() {
        let c = cfg();
        let half = c.room_size / 2.0;
        let mut e = Episodes::default();
        let mut near = truth(&c, 0.0, [0.0, 0.2, -1.0], true);
        near.agent_position = [0.0, -(half - 1.3)];
        near.objects[0].position = [0.0, 0.2, -(half - 0.3)];
        let open = truth(&c, 0.0, [0.0, 0.2, -1.0], true);
        e.step(&c, &near, &near, false);
        e.step(&c, &open, &open, false);
        e.step(&c, &open, &open, false);
        assert_eq!(e.take().play_at_wall, 1);
    }

    #[test]
    fn the_wall_ahead_and_the_bearing_follow_the_heading() {
        let c = cfg();
        let mut t = truth(&c, 0.0, [1.0, 0.2, -1.0], true);
        t.agent_position = [0.0, -2.0];
        assert!((wall_ahead(&c, &t) - 0.5).abs() < 1e-5, "facing −z from z = −2 in a 5 m room");
        t.agent_yaw = std::f32::consts::PI;
        assert!((wall_ahead(&c, &t) - 4.5).abs() < 1e-4);
        t.agent_position = [0.0, 0.0];
        t.agent_yaw = 0.0;
        // (1, −1) is 45° to the right of −z; a positive yaw turns left, so the bearing is −45°.
        assert!((bearing(&t, 0) + std::f32::consts::FRAC_PI_4).abs() < 1e-5, "{}", bearing(&t, 0));
    }
}
