//! The agent's camera: at the sphere's centre, looking along the heading and pitched down
//! (ours: pitch −20°, vertical FOV 60°, aspect from the image size).

use rapier3d::glamx::glam::camera::rh::{proj::directx::perspective, view::look_to_mat4};
use rapier3d::glamx::{Mat4, Vec3};

/// Near plane, metres: well inside the agent's sphere, since nothing can come closer than its radius.
const NEAR: f32 = 0.02;

/// A pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    /// Unit heading on the floor plane.
    pub forward: Vec3,
    pub pitch_deg: f32,
    pub fov_y_deg: f32,
    pub aspect: f32,
    /// Far plane, metres.
    pub far: f32,
}

impl Camera {
    /// Direction of the optical axis.
    pub fn direction(&self) -> Vec3 {
        let p = self.pitch_deg.to_radians();
        Vec3::new(self.forward.x * p.cos(), p.sin(), self.forward.z * p.cos()).normalize()
    }

    /// World → clip transform (wgpu clip space: depth 0..1, y up, as DirectX's).
    pub fn view_proj(&self) -> Mat4 {
        let view = look_to_mat4(self.eye, self.direction(), Vec3::Y);
        let proj = perspective(self.fov_y_deg.to_radians(), self.aspect, NEAR, self.far);
        proj * view
    }

    /// The ray through the centre of pixel (x right, y down from the top-left corner) of a
    /// `width`×`height` frame: its origin on the near plane and its unit direction.
    pub fn ray_through(&self, pixel: [f32; 2], width: u32, height: u32) -> (Vec3, Vec3) {
        let ndc_x = (pixel[0] + 0.5) / width as f32 * 2.0 - 1.0;
        let ndc_y = 1.0 - (pixel[1] + 0.5) / height as f32 * 2.0;
        let inverse = self.view_proj().inverse();
        let near = inverse.project_point3(Vec3::new(ndc_x, ndc_y, 0.0));
        let far = inverse.project_point3(Vec3::new(ndc_x, ndc_y, 1.0));
        (near, (far - near).normalize())
    }
}
