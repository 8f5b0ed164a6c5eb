//! What the frame shows of each object, read exactly from the object-id channel of the render.

/// One object's footprint in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectView {
    /// Pixels showing the object.
    pub pixels: u32,
    /// Mean pixel (x right, y down) of those pixels; (−1, −1) when none.
    pub centroid: [f32; 2],
}

/// Count each object's pixels and centroid in an RGBA frame whose alpha is the object id
/// (0 = none, k = object k−1).
pub fn object_views(rgba: &[u8], width: u32, n_objects: usize) -> Vec<ObjectView> {
    let mut sums = vec![(0u32, 0u64, 0u64); n_objects];
    for (i, px) in rgba.chunks_exact(4).enumerate() {
        let id = px[3] as usize;
        if id == 0 || id > n_objects {
            continue;
        }
        let (x, y) = (i as u32 % width, i as u32 / width);
        let s = &mut sums[id - 1];
        s.0 += 1;
        s.1 += x as u64;
        s.2 += y as u64;
    }
    sums.into_iter()
        .map(|(n, sx, sy)| ObjectView {
            pixels: n,
            centroid: if n == 0 { [-1.0, -1.0] } else { [sx as f32 / n as f32, sy as f32 / n as f32] },
        })
        .collect()
}
