//! Drawing for people: a top-down plan of a playroom from its ground truth (walls, the agent and
//! its heading, its trail, each object with its shape name, the play radius δ), the frame scaled
//! up with crisp pixels, and captions — on an RGB buffer with plotters, the same text renderer as
//! `learner plot`. `actor replay` and `actor selfpred` draw with it; the live page draws the same
//! plan in the browser (learner/src/watch/page.html).

use anyhow::Result;
use plotters::backend::BitMapBackend;
use plotters::coord::Shift;
use plotters::prelude::*;
use protocol::config::PlayroomConfig;
use protocol::{GroundTruth, SHAPE_NAMES};

/// The font family registered for these drawings.
pub const FONT: &str = "sans-serif";
pub const BACKGROUND: RGBColor = RGBColor(21, 23, 28);
pub const TEXT: RGBColor = RGBColor(230, 230, 230);
pub const PLAY: RGBColor = RGBColor(232, 163, 60);
const WALL: RGBColor = RGBColor(139, 146, 156);
const TRAIL: RGBColor = RGBColor(76, 141, 214);
const AGENT: RGBColor = RGBColor(108, 182, 255);

pub type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Register the font once per process.
pub fn register_font() -> Result<()> {
    protocol::font::register_with_plotters(FONT).map_err(anyhow::Error::msg)
}

/// A drawing error as anyhow (plotters' error types are generic over the backend).
pub fn drawn<T, E: std::fmt::Debug>(r: Result<T, E>) -> Result<T> {
    r.map_err(|e| anyhow::anyhow!("drawing: {e:?}"))
}

/// Text of `size` pixels at (x, y), top left.
pub fn text(area: &Area, s: &str, (x, y): (i32, i32), size: u32, colour: RGBColor) -> Result<()> {
    drawn(area.draw(&Text::new(s.to_string(), (x, y), (FONT, size).into_font().color(&colour))))
}

/// Copy an RGB frame [h×w×3] into `buf` (an RGB image `buf_w` wide) at (x0, y0), each pixel a
/// `scale`×`scale` block, so the agent's 64×64 view stays crisp.
pub fn blit_scaled(buf: &mut [u8], buf_w: u32, frame: &[u8], (h, w): (u32, u32), scale: u32, (x0, y0): (u32, u32)) {
    for y in 0..h * scale {
        for x in 0..w * scale {
            let src = (((y / scale) * w + x / scale) * 3) as usize;
            let dst = (((y0 + y) * buf_w + x0 + x) * 3) as usize;
            buf[dst..dst + 3].copy_from_slice(&frame[src..src + 3]);
        }
    }
}

/// What a plan shows.
pub struct PlanView<'a> {
    pub truth: &'a GroundTruth,
    /// Recent agent positions (x, z) in the scene, oldest first.
    pub trail: &'a [[f32; 2]],
}

/// Draw the plan of a room into `area` (square): x to the right, z down, so an agent at yaw 0
/// (facing −z) looks up the plan, as on the live page.
pub fn plan(area: &Area, room: &PlayroomConfig, view: &PlanView) -> Result<()> {
    let (w, h) = area.dim_in_pixel();
    let side = w.min(h) as f32;
    let margin = 8.0;
    let scale = (side - 2.0 * margin) / room.room_size;
    let half = room.room_size / 2.0;
    let at = |x: f32, z: f32| ((margin + (x + half) * scale) as i32, (margin + (z + half) * scale) as i32);
    drawn(area.fill(&RGBColor(16, 18, 22)))?;
    let (m, far) = (margin as i32, (side - margin) as i32);
    drawn(area.draw(&Rectangle::new([(m, m), (far, far)], WALL.stroke_width(3))))?;
    if view.trail.len() > 1 {
        drawn(area.draw(&PathElement::new(view.trail.iter().map(|p| at(p[0], p[1])).collect::<Vec<_>>(), TRAIL.stroke_width(2))))?;
    }
    let t = view.truth;
    let agent = at(t.agent_position[0], t.agent_position[1]);
    let play = t.is_play_state();
    drawn(area.draw(&Circle::new(
        agent,
        (room.delta * scale) as i32,
        if play { PLAY.stroke_width(1) } else { RGBColor(90, 96, 107).stroke_width(1) },
    )))?;
    for o in &t.objects[..(t.n_objects as usize).min(t.objects.len())] {
        let p = at(o.position[0], o.position[2]);
        let colour = if o.actionable == 1 {
            PLAY
        } else if o.in_view == 1 {
            RGBColor(217, 211, 108)
        } else {
            RGBColor(176, 181, 189)
        };
        drawn(area.draw(&Circle::new(p, (0.2 * scale) as i32, colour.filled())))?;
        let name = SHAPE_NAMES.get(o.shape_id as usize).copied().unwrap_or("?");
        // The name on the side with room for it.
        let x = if o.position[0] < 0.0 { p.0 + (0.3 * scale) as i32 } else { p.0 - (0.3 * scale) as i32 - 7 * name.len() as i32 };
        text(area, name, (x, p.1 - 7), 13, TEXT)?;
    }
    let r = (room.agent_radius * scale) as i32;
    drawn(area.draw(&Circle::new(agent, r, AGENT.filled())))?;
    let heading = (agent.0 + (-t.agent_yaw.sin() * 2.2 * r as f32) as i32, agent.1 + (-t.agent_yaw.cos() * 2.2 * r as f32) as i32);
    drawn(area.draw(&PathElement::new(vec![agent, heading], WHITE.stroke_width(3))))?;
    Ok(())
}

/// The plan as an RGB image of `side`×`side` pixels of its own, so nothing drawn near a wall (the
/// play radius reaches past them) spills onto what is beside it in a figure.
pub fn plan_pixels(side: u32, room: &PlayroomConfig, view: &PlanView) -> Result<Vec<u8>> {
    let mut buf = vec![0u8; (side * side * 3) as usize];
    {
        let area = BitMapBackend::with_buffer(&mut buf, (side, side)).into_drawing_area();
        plan(&area, room, view)?;
        drawn(area.present())?;
    }
    Ok(buf)
}
