//! `actor shapes`: a contact sheet of the 16 shapes, each resting in front of the agent's camera,
//! in a 4×4 grid in shape-id order (row by row).

use std::path::PathBuf;

use anyhow::Context;
use protocol::ConfigArgs;

use crate::playroom::{N_SHAPES, Playroom, SHAPE_NAMES};

/// Options of `actor shapes`.
#[derive(Debug, Clone, clap::Args)]
pub struct ShapesArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Output PNG.
    #[arg(long, value_name = "FILE.png")]
    pub out: PathBuf,
    /// Distance from the camera to the shape, metres (0.8: where the optical axis meets the floor
    /// at the default pitch, so the shape sits mid-frame).
    #[arg(long, default_value_t = 0.8)]
    pub distance: f32,
}

/// Columns of the sheet.
const COLUMNS: u32 = 4;

/// Entry point of `actor shapes`.
pub fn shapes(args: &ShapesArgs) -> anyhow::Result<()> {
    let mut config = args.config.load()?.playroom;
    config.n_objects = 1;
    let (w, h) = (config.image_width, config.image_height);
    let rows = (N_SHAPES as u32).div_ceil(COLUMNS);
    let mut sheet = image::RgbImage::new(w * COLUMNS, h * rows);
    for (shape, name) in SHAPE_NAMES.iter().enumerate() {
        let mut playroom = Playroom::new(&config, shape as u64, Some(shape)).context("building the playroom")?;
        // Face the room's centre from a point well inside, so a wall forms the background.
        playroom.place_agent(0.0, config.room_size / 4.0, 0.0);
        playroom.place_object_ahead(0, args.distance);
        let truth = playroom.ground_truth().objects[0];
        println!("{shape:2} {name:18} visible pixels {}", truth.visible_pixels);
        let tile = image::RgbImage::from_raw(w, h, playroom.frame().to_vec()).context("frame size")?;
        let (col, row) = (shape as u32 % COLUMNS, shape as u32 / COLUMNS);
        image::imageops::replace(&mut sheet, &tile, (col * w) as i64, (row * h) as i64);
    }
    sheet.save(&args.out).with_context(|| format!("writing {}", args.out.display()))?;
    println!("wrote {}", args.out.display());
    Ok(())
}
