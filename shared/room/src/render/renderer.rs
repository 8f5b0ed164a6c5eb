//! Offscreen wgpu renderer of the playroom: one pass into an Rgba8Unorm target whose alpha holds the
//! object id, one copy into a mapped buffer, rows de-padded on readback. Static meshes (room and the
//! 16 shapes) are uploaded once; a frame uploads only the camera and one transform per object.

use std::ops::Range;

use bytemuck::{Pod, Zeroable};
use protocol::config::RenderBackend;
use rapier3d::glamx::{Mat4, Vec3};
use wgpu::util::DeviceExt;

use crate::playroom::shapes::ShapeMesh;

/// Checker tile size of the floor, metres: several tiles across even a 64×64 view of the floor.
const CHECKER: f32 = 0.5;
/// Material ids shared with the shader.
const FLOOR: u32 = 0;
const OBJECT: u32 = 5;

/// Errors while setting up the renderer.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("no wgpu adapter (neither a GPU nor lavapipe/llvmpipe)")]
    NoAdapter(#[from] wgpu::RequestAdapterError),
    #[error("wgpu device request failed")]
    Device(#[from] wgpu::RequestDeviceError),
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Vertex {
    position: [f32; 3],
    normal: [f32; 3],
    material: u32,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Instance {
    model: [[f32; 4]; 4],
    object_id: u32,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct CameraUniform {
    view_proj: [[f32; 4]; 4],
    light: [f32; 4],
    /// x: the walls' brick length, metres (0: flat walls); y, z, w unused.
    looks: [f32; 4],
}

/// The room's looks, for building its mesh.
#[derive(Debug, Clone, Copy)]
pub struct RoomLooks {
    pub room_size: f32,
    pub wall_height: f32,
    /// Brick length of the walls' texture, metres; 0 draws each wall one flat colour.
    pub wall_texture: f32,
}

/// One object to draw: its shape id, its pose as a rigid transform, and its id in the alpha channel
/// (1-based; 0 means "no object").
#[derive(Debug, Clone, Copy)]
pub struct DrawObject {
    pub shape: usize,
    pub model: Mat4,
    pub id: u8,
}

/// A headless renderer with its own device.
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::RenderPipeline,
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
    vertices: wgpu::Buffer,
    instances: wgpu::Buffer,
    max_objects: usize,
    wall_texture: f32,
    camera: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    room: Range<u32>,
    shapes: Vec<Range<u32>>,
    width: u32,
    height: u32,
    /// The last frame, RGBA, tightly packed, top row first; alpha is the object id.
    rgba: Vec<u8>,
    adapter: wgpu::AdapterInfo,
}

impl Renderer {
    /// Set up a `width`×`height` renderer drawing the room and up to `max_objects` of `meshes`
    /// through `backend` (`WGPU_BACKEND` overrides it).
    pub fn new(
        width: u32,
        height: u32,
        looks: RoomLooks,
        meshes: &[ShapeMesh],
        max_objects: usize,
        backend: RenderBackend,
    ) -> Result<Renderer, RenderError> {
        let (adapter, device, queue) = pollster::block_on(open_device(backend))?;
        let info = adapter.get_info();
        tracing::info!(adapter = %info.name, backend = ?info.backend, device_type = ?info.device_type, "playroom renderer");

        let mut vertex_data = room_vertices(looks);
        let room = 0..vertex_data.len() as u32;
        let mut shapes = Vec::with_capacity(meshes.len());
        for mesh in meshes {
            let start = vertex_data.len() as u32;
            vertex_data.extend(mesh.positions.iter().zip(&mesh.normals).map(|(p, n)| Vertex {
                position: p.to_array(),
                normal: n.to_array(),
                material: OBJECT,
            }));
            shapes.push(start..vertex_data.len() as u32);
        }
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("static meshes"),
            contents: bytemuck::cast_slice(&vertex_data),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let instances = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("instances"),
            size: (std::mem::size_of::<Instance>() * (max_objects + 1)) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let camera = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("camera"),
            size: std::mem::size_of::<CameraUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("camera"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("camera"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: camera.as_entire_binding() }],
        });
        let pipeline = create_pipeline(&device, &layout);

        let size = wgpu::Extent3d { width, height, depth_or_array_layers: 1 };
        let color = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("frame"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            // Not Srgb: the frame's bytes are the shader's values, and alpha carries ids exactly.
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let depth = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("depth"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Depth32Float,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let padded_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (padded_row * height) as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Ok(Renderer {
            color_view: color.create_view(&Default::default()),
            depth_view: depth.create_view(&Default::default()),
            color,
            device,
            queue,
            pipeline,
            readback,
            padded_row,
            vertices,
            instances,
            max_objects,
            wall_texture: looks.wall_texture,
            camera,
            bind_group,
            room,
            shapes,
            width,
            height,
            rgba: vec![0; (width * height * 4) as usize],
            adapter: info,
        })
    }

    /// The adapter in use.
    pub fn adapter(&self) -> &wgpu::AdapterInfo {
        &self.adapter
    }

    /// Render the room and `objects` as seen with `view_proj`, read the frame back and return it
    /// (RGBA, top row first, alpha = object id).
    pub fn render(&mut self, view_proj: Mat4, objects: &[DrawObject]) -> &[u8] {
        assert!(objects.len() <= self.max_objects, "more objects than the renderer was built for");
        let light = Vec3::new(0.3, 1.0, 0.5).normalize();
        let uniform = CameraUniform {
            view_proj: view_proj.to_cols_array_2d(),
            light: [light.x, light.y, light.z, CHECKER],
            looks: [self.wall_texture, 0.0, 0.0, 0.0],
        };
        self.queue.write_buffer(&self.camera, 0, bytemuck::bytes_of(&uniform));
        let mut instances = Vec::with_capacity(objects.len() + 1);
        instances.push(Instance { model: Mat4::IDENTITY.to_cols_array_2d(), object_id: 0 });
        instances.extend(objects.iter().map(|o| Instance { model: o.model.to_cols_array_2d(), object_id: o.id as u32 }));
        self.queue.write_buffer(&self.instances, 0, bytemuck::cast_slice(&instances));

        let mut encoder = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.color_view,
                    depth_slice: None,
                    resolve_target: None,
                    // The backdrop is never seen from inside the room; grey, never object-blue.
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color { r: 0.5, g: 0.5, b: 0.5, a: 0.0 }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth_view,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_vertex_buffer(0, self.vertices.slice(..));
            pass.set_vertex_buffer(1, self.instances.slice(..));
            pass.draw(self.room.clone(), 0..1);
            for (i, o) in objects.iter().enumerate() {
                pass.draw(self.shapes[o.shape].clone(), (i + 1) as u32..(i + 2) as u32);
            }
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.color,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(self.padded_row), rows_per_image: Some(self.height) },
            },
            wgpu::Extent3d { width: self.width, height: self.height, depth_or_array_layers: 1 },
        );
        self.queue.submit([encoder.finish()]);

        let slice = self.readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        // A lost device or a failed map leaves nothing sensible to continue with: the frame would
        // be garbage that the world model then trains on.
        self.device.poll(wgpu::PollType::wait_indefinitely()).expect("wgpu poll failed");
        rx.recv().expect("map callback dropped").expect("readback map failed");
        {
            let data = slice.get_mapped_range().expect("mapped range");
            let row = (self.width * 4) as usize;
            for (y, out) in self.rgba.chunks_exact_mut(row).enumerate() {
                out.copy_from_slice(&data[y * self.padded_row as usize..][..row]);
            }
        }
        self.readback.unmap();
        &self.rgba
    }
}

/// A real GPU when there is one, else a software rasterizer (lavapipe / llvmpipe).
async fn open_device(backend: RenderBackend) -> Result<(wgpu::Adapter, wgpu::Device, wgpu::Queue), RenderError> {
    let mut descriptor = wgpu::InstanceDescriptor::new_without_display_handle();
    // Only the chosen backend: an instance of all of them also opens an EGL display nobody draws on.
    descriptor.backends = match backend {
        RenderBackend::Vulkan => wgpu::Backends::VULKAN,
        RenderBackend::Gl => wgpu::Backends::GL,
    };
    let instance = wgpu::Instance::new(descriptor.with_env());
    let mut options = wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        apply_limit_buckets: false,
    };
    let adapter = match instance.request_adapter(&options).await {
        Ok(adapter) => adapter,
        Err(_) => {
            options.force_fallback_adapter = true;
            instance.request_adapter(&options).await?
        }
    };
    let (device, queue) = adapter
        .request_device(&wgpu::DeviceDescriptor {
            label: Some("playroom"),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        })
        .await?;
    Ok((adapter, device, queue))
}

fn create_pipeline(device: &wgpu::Device, layout: &wgpu::BindGroupLayout) -> wgpu::RenderPipeline {
    let shader = device.create_shader_module(wgpu::include_wgsl!("shaders/scene.wgsl"));
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("scene"),
        bind_group_layouts: &[Some(layout)],
        immediate_size: 0,
    });
    let vertex_attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Uint32];
    let instance_attributes = wgpu::vertex_attr_array![3 => Float32x4, 4 => Float32x4, 5 => Float32x4, 6 => Float32x4, 7 => Uint32];
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("scene"),
        layout: Some(&pipeline_layout),
        vertex: wgpu::VertexState {
            module: &shader,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[
                Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Vertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &vertex_attributes,
                }),
                Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Instance>() as u64,
                    step_mode: wgpu::VertexStepMode::Instance,
                    attributes: &instance_attributes,
                }),
            ],
        },
        // No culling: the room is seen from inside and hull winding is not relied on.
        primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: wgpu::TextureFormat::Depth32Float,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &shader,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: wgpu::TextureFormat::Rgba8Unorm,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// Floor and the four walls' inner faces; materials 0 (floor) and 1..4 (walls +x, −x, +z, −z).
fn room_vertices(looks: RoomLooks) -> Vec<Vertex> {
    let h = looks.room_size / 2.0;
    let top = looks.wall_height;
    let quad = |corners: [Vec3; 4], normal: Vec3, material: u32| {
        [0, 1, 2, 0, 2, 3].map(|i| Vertex { position: corners[i].to_array(), normal: normal.to_array(), material })
    };
    let v = Vec3::new;
    let mut out = Vec::new();
    out.extend(quad([v(-h, 0.0, -h), v(h, 0.0, -h), v(h, 0.0, h), v(-h, 0.0, h)], Vec3::Y, FLOOR));
    out.extend(quad([v(h, 0.0, -h), v(h, top, -h), v(h, top, h), v(h, 0.0, h)], -Vec3::X, 1));
    out.extend(quad([v(-h, 0.0, -h), v(-h, top, -h), v(-h, top, h), v(-h, 0.0, h)], Vec3::X, 2));
    out.extend(quad([v(-h, 0.0, h), v(-h, top, h), v(h, top, h), v(h, 0.0, h)], -Vec3::Z, 3));
    out.extend(quad([v(-h, 0.0, -h), v(-h, top, -h), v(h, top, -h), v(h, 0.0, -h)], Vec3::Z, 4));
    out
}
