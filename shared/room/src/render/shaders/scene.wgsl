// One pass draws the room and the objects. RGB is the lit colour; alpha carries the object id
// (0 = room, k = object k-1) so one readback gives both the frame and an exact object-id map.

struct Camera {
    view_proj: mat4x4<f32>,
    // xyz: unit direction towards the light; w: checker tile size, metres.
    light: vec4<f32>,
    // x: brick length of the walls, metres (0: flat walls).
    looks: vec4<f32>,
};
@group(0) @binding(0) var<uniform> camera: Camera;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) material: u32,
    @location(3) m0: vec4<f32>,
    @location(4) m1: vec4<f32>,
    @location(5) m2: vec4<f32>,
    @location(6) m3: vec4<f32>,
    @location(7) object_id: u32,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) @interpolate(flat) material: u32,
    @location(3) @interpolate(flat) object_id: u32,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    let model = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let world = model * vec4<f32>(v.position, 1.0);
    var out: VertexOut;
    out.clip = camera.view_proj * world;
    out.world = world.xyz;
    // Models are rigid (rotation + translation), so the normal transforms like a direction.
    out.normal = (model * vec4<f32>(v.normal, 0.0)).xyz;
    out.material = v.material;
    out.object_id = v.object_id;
    return out;
}

// Materials: 0 floor, 1..4 walls (+x, -x, +z, -z), 5 object.
fn base_colour(material: u32, world: vec3<f32>) -> vec3<f32> {
    switch material {
        case 0u: {
            let tile = camera.light.w;
            let parity = (i32(floor(world.x / tile)) + i32(floor(world.z / tile))) & 1;
            if parity == 0 { return vec3<f32>(0.82, 0.78, 0.70); }
            return vec3<f32>(0.45, 0.42, 0.38);
        }
        case 1u: { return vec3<f32>(0.85, 0.25, 0.20) * bricks(world.z, world.y); }   // red
        case 2u: { return vec3<f32>(0.25, 0.70, 0.30) * bricks(world.z, world.y); }   // green
        case 3u: { return vec3<f32>(0.90, 0.80, 0.25) * bricks(world.x, world.y); }   // yellow
        case 4u: { return vec3<f32>(0.85, 0.85, 0.85) * bricks(world.x, world.y); }   // white
        default: { return vec3<f32>(0.15, 0.35, 0.95); }   // object blue
    }
}

// A wall's brightness at (u along the wall, v up): 1 for flat walls; with a brick length, bricks
// of half that height in rows offset by half a brick, each its own shade, with dark joints, so the
// view of a wall moves visibly when the agent does, even close up.
fn bricks(u: f32, v: f32) -> f32 {
    let len = camera.looks.x;
    if len <= 0.0 { return 1.0; }
    let row = floor(v / (0.5 * len));
    let along = u / len + 0.5 * (row - 2.0 * floor(0.5 * row));
    let brick = floor(along);
    let fu = along - brick;
    let fv = v / (0.5 * len) - row;
    if fu < 0.06 || fv < 0.12 { return 0.45; }
    // An integer hash of the brick's (column, row): shades 0.7 to 1.0.
    var h = bitcast<u32>(i32(brick)) * 73856093u ^ bitcast<u32>(i32(row)) * 19349663u;
    h = (h ^ (h >> 13u)) * 1274126177u;
    return 0.7 + 0.3 * f32(h >> 24u) / 255.0;
}

@fragment
fn fs_main(f: VertexOut) -> @location(0) vec4<f32> {
    let n = normalize(f.normal);
    // Ambient plus Lambert from a light above; walls face sideways, so the light leans a little so
    // that each wall gets its own brightness.
    let shade = 0.55 + 0.45 * max(dot(n, camera.light.xyz), 0.0);
    let rgb = base_colour(f.material, f.world) * shade;
    return vec4<f32>(rgb, f32(f.object_id) / 255.0);
}
