//! The 16 object shapes: four families (spheres, boxes, cones, cylinders) × four aspect
//! ratios. Each shape is a point cloud whose convex hull is both the collider and the drawn mesh, so
//! what the agent sees is exactly what collides. Dimensions are ours (not in the paper): toys of 0.3–0.6 m.

use rapier3d::glamx::Vec3;

/// Shape names, indexed by shape id (owned by the ground truth, whose `shape_id` they name).
pub use protocol::ground_truth::SHAPE_NAMES;

/// Number of shapes.
pub const N_SHAPES: usize = SHAPE_NAMES.len();

/// Segments around round shapes: enough to read as round at 170 pixels wide, few enough that a
/// hull stays a few hundred triangles.
const SEGMENTS: usize = 16;
const RINGS: usize = 8;

/// A convex shape: its hull's vertices (the collider's input) and the flat-shaded triangle list
/// drawn for it, in the shape's own frame with its centre of the bounding box at the origin.
#[derive(Debug, Clone)]
pub struct ShapeMesh {
    /// Hull vertices.
    pub points: Vec<Vec3>,
    /// Triangle list: three vertices per triangle, each with its face normal (outward).
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
}

impl ShapeMesh {
    /// Build the shape with id `shape_id` (< 16).
    pub fn new(shape_id: usize) -> ShapeMesh {
        ShapeMesh::from_points(&shape_points(shape_id))
    }

    /// The convex hull of `cloud`, centred on its bounding box, as a flat-shaded triangle list.
    fn from_points(cloud: &[Vec3]) -> ShapeMesh {
        let (min, max) = bounds(cloud);
        let centre = (min + max) * 0.5;
        let centred: Vec<Vec3> = cloud.iter().map(|p| *p - centre).collect();
        let (points, triangles) = rapier3d::parry::transformation::convex_hull(&centred);
        let inside = points.iter().copied().sum::<Vec3>() / points.len() as f32;
        let mut positions = Vec::with_capacity(triangles.len() * 3);
        let mut normals = Vec::with_capacity(triangles.len() * 3);
        for [a, b, c] in triangles {
            let (a, b, c) = (points[a as usize], points[b as usize], points[c as usize]);
            let mut normal = (b - a).cross(c - a).normalize_or_zero();
            // The hull's winding is not part of parry's contract; the centroid of a convex hull is
            // inside it, which fixes the outward side for certain.
            if normal.dot((a + b + c) / 3.0 - inside) < 0.0 {
                normal = -normal;
            }
            positions.extend([a, b, c]);
            normals.extend([normal; 3]);
        }
        ShapeMesh { points, positions, normals }
    }

    /// Half extents of the axis-aligned bounding box in the shape's frame.
    pub fn half_extents(&self) -> Vec3 {
        let (min, max) = bounds(&self.points);
        (max - min) * 0.5
    }
}

fn bounds(points: &[Vec3]) -> (Vec3, Vec3) {
    points.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), p| (lo.min(*p), hi.max(*p)))
}

/// The point cloud of a shape; its long axis (if any) is x, its "up" (for cones) is y.
fn shape_points(shape_id: usize) -> Vec<Vec3> {
    match shape_id {
        0 => ellipsoid(Vec3::splat(0.2)),
        1 => ellipsoid(Vec3::new(0.3, 0.15, 0.15)),
        2 => ellipsoid(Vec3::new(0.2, 0.08, 0.2)),
        3 => capsule(0.12, 0.18),
        4 => cuboid(Vec3::splat(0.175)),
        5 => cuboid(Vec3::new(0.25, 0.125, 0.175)),
        6 => cuboid(Vec3::new(0.3, 0.05, 0.05)),
        7 => pyramid(0.2, 0.4),
        8 => cone(0.2, 0.4, 0.0),
        9 => cone(0.25, 0.15, 0.0),
        10 => cone(0.2, 0.4, 0.18),
        11 => cone(0.06, 0.6, 0.0),
        12 => cylinder(0.15, 0.4, 0.0),
        13 => cylinder(0.25, 0.08, 0.0),
        14 => cylinder(0.05, 0.6, 0.0),
        15 => cylinder(0.07, 0.4, 0.16),
        _ => panic!("shape id {shape_id} out of range 0..{N_SHAPES}"),
    }
}

fn ring(radius: f32, y: f32) -> impl Iterator<Item = Vec3> {
    (0..SEGMENTS).map(move |i| {
        let t = i as f32 / SEGMENTS as f32 * std::f32::consts::TAU;
        Vec3::new(radius * t.cos(), y, radius * t.sin())
    })
}

fn ellipsoid(half: Vec3) -> Vec<Vec3> {
    let mut points = vec![Vec3::new(0.0, half.y, 0.0), Vec3::new(0.0, -half.y, 0.0)];
    for r in 1..RINGS {
        let phi = r as f32 / RINGS as f32 * std::f32::consts::PI;
        points.extend(ring(phi.sin(), phi.cos()).map(|p| p * half));
    }
    points
}

/// A capsule along x: two hemispheres of `radius` whose centres are `half_length` from the middle.
fn capsule(radius: f32, half_length: f32) -> Vec<Vec3> {
    ellipsoid(Vec3::splat(radius)).into_iter().map(|p| Vec3::new(p.y + half_length * p.y.signum(), p.x, p.z)).collect()
}

fn cuboid(half: Vec3) -> Vec<Vec3> {
    (0..8).map(|i| Vec3::new(sign(i & 1), sign(i & 2), sign(i & 4)) * half).collect()
}

fn sign(bit: usize) -> f32 {
    if bit == 0 { -1.0 } else { 1.0 }
}

/// A square pyramid: base half-width `half`, apex `height` above the base.
fn pyramid(half: f32, height: f32) -> Vec<Vec3> {
    let mut points: Vec<Vec3> = (0..4).map(|i| Vec3::new(sign(i & 1) * half, 0.0, sign(i & 2) * half)).collect();
    points.push(Vec3::new(0.0, height, 0.0));
    points
}

/// A cone standing on its base; `apex_offset` moves the apex sideways (the asymmetric cone).
fn cone(radius: f32, height: f32, apex_offset: f32) -> Vec<Vec3> {
    let mut points: Vec<Vec3> = ring(radius, 0.0).collect();
    points.push(Vec3::new(apex_offset, height, 0.0));
    points
}

/// A cylinder along y; `tip` > 0 adds a conical point of that length on top (the arrow).
fn cylinder(radius: f32, height: f32, tip: f32) -> Vec<Vec3> {
    let mut points: Vec<Vec3> = ring(radius, 0.0).chain(ring(radius, height)).collect();
    if tip > 0.0 {
        points.push(Vec3::new(0.0, height + tip, 0.0));
    }
    points
}
