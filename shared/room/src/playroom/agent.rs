//! The agent: a sphere resting on the floor with a camera at its centre. It only moves
//! forward/backward and turns, so it never tips; its pose is three numbers.

use protocol::config::PlayroomConfig;
use rapier3d::glamx::Vec3;

/// Pose of the agent on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Agent {
    /// Centre on the floor plane, metres.
    pub x: f32,
    pub z: f32,
    /// Heading, radians; 0 looks along −z, positive turns left (counter-clockwise seen from above).
    pub yaw: f32,
}

/// What one env step of ego-motion did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Move {
    /// Length of the displacement asked for, metres.
    pub commanded: f32,
    /// Length of the displacement achieved after the walls, metres.
    pub achieved: f32,
}

impl Move {
    /// Our rule for "the move is blocked by a wall": the agent achieved less than half of the
    /// displacement it asked for. A small graze of a wall (sliding along it) is not blocked, a
    /// head-on push is. Turning is never blocked.
    pub fn blocked(&self) -> bool {
        self.commanded > 0.0 && self.achieved < 0.5 * self.commanded
    }
}

impl Agent {
    /// Unit vector of the heading on the floor plane.
    pub fn forward(&self) -> Vec3 {
        Vec3::new(-self.yaw.sin(), 0.0, -self.yaw.cos())
    }

    /// Centre of the sphere (and camera) in world coordinates.
    pub fn centre(&self, cfg: &PlayroomConfig) -> Vec3 {
        Vec3::new(self.x, cfg.agent_radius, self.z)
    }

    /// Turn and drive for `dt` seconds at speed `speed` (m/s, signed) and yaw rate `yaw_rate`
    /// (rad/s), stopping at the walls. Walls are handled analytically: the centre stays at least
    /// one radius inside the room on each axis, so driving into a wall slides along it (pitfall 17:
    /// a kinematic body alone would pass through).
    pub fn advance(&mut self, cfg: &PlayroomConfig, speed: f32, yaw_rate: f32, dt: f32) -> Move {
        self.yaw = wrap_angle(self.yaw + yaw_rate * dt);
        let step = self.forward() * speed * dt;
        let limit = cfg.room_size / 2.0 - cfg.agent_radius;
        let (x0, z0) = (self.x, self.z);
        self.x = (self.x + step.x).clamp(-limit, limit);
        self.z = (self.z + step.z).clamp(-limit, limit);
        let achieved = ((self.x - x0).powi(2) + (self.z - z0).powi(2)).sqrt();
        Move { commanded: step.length(), achieved }
    }
}

/// An angle in (−π, π].
pub fn wrap_angle(a: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    let w = a.rem_euclid(tau);
    if w > std::f32::consts::PI { w - tau } else { w }
}
