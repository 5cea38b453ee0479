//! The GPU renderer: four render pipelines (grid, markers, springs, particles) over the
//! engine's own particle buffer, drawing into an offscreen `Rgba8Unorm` texture that is copied
//! into a row-padded readback buffer. Everything is drawn as instanced triangles, six vertices
//! per instance: lines too, as quads (see `line_vertex` in the shader).

use image::RgbaImage;
use wgpu::util::DeviceExt;

use super::geometry::Geometry;
use super::{View, BACKGROUND, SHADER};
use super::{GRID_COLOR, LINE_WIDTH, MARKER_COLOR, POINT_ALPHA, SPRING_ALPHA, UNIFORM_COLOR};
use crate::engine::gpu::wgsl::COMMON;
use crate::engine::gpu::{GpuContext, GpuEngine};
use crate::error::{Error, Result};
use crate::scene::Scene;

const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const UNIFORMS: u32 = 16;
const PARTICLES: u32 = 17;
const SPRINGS: u32 = 18;

/// The uniform block of the render shader (twin of `RenderUniforms`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct RenderUniforms {
    view_proj: [[f32; 4]; 4],
    up: [f32; 3],
    point_radius: f32,
    viewport: [f32; 2],
    color_lo: f32,
    color_hi: f32,
    uniform_color: [f32; 4],
    grid_color: [f32; 4],
    color_mode: u32,
    particle_count: u32,
    point_alpha: f32,
    spring_alpha: f32,
    marker_color: [f32; 4],
    marker_radius: f32,
    mass_ref: f32,
    line_width: f32,
    pad: f32,
}

impl RenderUniforms {
    fn new(view: &View, particle_count: u32) -> RenderUniforms {
        RenderUniforms {
            view_proj: view.view_proj().to_cols_array_2d(),
            up: view.up.to_array(),
            point_radius: view.point_size * 0.5,
            viewport: [view.width as f32, view.height as f32],
            color_lo: view.color_range.0,
            color_hi: view.color_range.1,
            uniform_color: [UNIFORM_COLOR[0], UNIFORM_COLOR[1], UNIFORM_COLOR[2], 1.0],
            grid_color: GRID_COLOR,
            color_mode: view.color.code(),
            particle_count,
            point_alpha: POINT_ALPHA,
            spring_alpha: SPRING_ALPHA,
            marker_color: MARKER_COLOR,
            marker_radius: view.marker_radius(),
            mass_ref: view.mass_ref,
            line_width: LINE_WIDTH,
            pad: 0.0,
        }
    }
}

/// One image of the GPU engine's current state (waits for the steps submitted so far).
pub fn render_image_gpu(engine: &GpuEngine, scene: &Scene, view: &View) -> Result<RgbaImage> {
    let renderer = GpuRenderer::new(engine, scene, view)?;
    renderer.frame(engine)
}

struct Draw {
    pipeline: wgpu::RenderPipeline,
    /// With the engine's current state in particle buffer 0 or 1 (the same group twice when
    /// the draw reads no particles or the engine has one particle buffer).
    bind_groups: [wgpu::BindGroup; 2],
}

/// Everything one render needs, made once.
pub(super) struct GpuRenderer {
    ctx: GpuContext,
    width: u32,
    height: u32,
    padded_row: u32,
    target: wgpu::Texture,
    target_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    particle_count: u32,
    points: Draw,
    draw_points: bool,
    springs: Option<(Draw, u32)>,
    grid: Option<(Draw, wgpu::Buffer, u32)>,
    markers: Option<(Draw, wgpu::Buffer, u32)>,
}

fn layout_entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        // Storage is read by the vertex stage only; the uniforms by both.
        visibility: match ty {
            wgpu::BufferBindingType::Uniform => {
                wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT
            }
            _ => wgpu::ShaderStages::VERTEX,
        },
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

const UNIFORM: wgpu::BufferBindingType = wgpu::BufferBindingType::Uniform;
const READ: wgpu::BufferBindingType = wgpu::BufferBindingType::Storage { read_only: true };

/// `bytes` rounded up to the 256-byte row alignment of texture-to-buffer copies.
pub(crate) fn padded_row_bytes(width: u32) -> u32 {
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    (width * 4).div_ceil(align) * align
}

/// The render's limits on this device: the image's size, and the storage buffers its vertex
/// shader reads (the particles, and the springs' pairs when there are springs).
fn check_render_limits(ctx: &GpuContext, view: &View, scene: &Scene) -> Result<()> {
    let (width, height) = (view.width, view.height);
    let max_dim = ctx.limits.max_texture_dimension_2d;
    if width > max_dim || height > max_dim {
        return Err(Error::DeviceLimit {
            adapter: ctx.describe(),
            what: "the image width or height in pixels".into(),
            needed: width.max(height) as u64,
            limit: max_dim as u64,
        });
    }
    let storage_needed = if scene.springs.is_empty() { 1 } else { 2 };
    if ctx.limits.max_storage_buffers_per_shader_stage < storage_needed {
        return Err(Error::DeviceLimit {
            adapter: ctx.describe(),
            what: "storage buffers read by the render's vertex shader".into(),
            needed: storage_needed as u64,
            limit: ctx.limits.max_storage_buffers_per_shader_stage as u64,
        });
    }
    Ok(())
}

/// Builds one draw (a pipeline and its bind groups for either particle buffer holding the
/// current state) of the render module.
struct DrawBuilder<'a> {
    device: &'a wgpu::Device,
    module: &'a wgpu::ShaderModule,
    /// The engine's second particle buffer, when it has one.
    second: Option<&'a wgpu::Buffer>,
}

impl DrawBuilder<'_> {
    fn draw(
        &self,
        label: &str,
        entries: &[(u32, wgpu::BufferBindingType, &wgpu::Buffer)],
        vs: &str,
        fs: &str,
        topology: wgpu::PrimitiveTopology,
        vertex_buffers: &[Option<wgpu::VertexBufferLayout>],
    ) -> Draw {
        let layout_entries: Vec<_> = entries
            .iter()
            .map(|(b, ty, _)| layout_entry(*b, *ty))
            .collect();
        let bgl = self
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries: &layout_entries,
            });
        let layout = self
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &[Some(&bgl)],
                immediate_size: 0,
            });
        let pipeline = self
            .device
            .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: self.module,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers: vertex_buffers,
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    ..Default::default()
                },
                depth_stencil: None,
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: self.module,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: FORMAT,
                        blend: Some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            });
        let group = |particles: Option<&wgpu::Buffer>| {
            let group_entries: Vec<_> = entries
                .iter()
                .map(|(b, _, buffer)| wgpu::BindGroupEntry {
                    binding: *b,
                    resource: match (*b, particles) {
                        (PARTICLES, Some(other)) => other.as_entire_binding(),
                        _ => buffer.as_entire_binding(),
                    },
                })
                .collect();
            self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(label),
                layout: &bgl,
                entries: &group_entries,
            })
        };
        Draw {
            pipeline,
            bind_groups: [group(None), group(self.second)],
        }
    }
}

impl DrawBuilder<'_> {
    /// The spring lines, drawn from the particle buffer through the (a, b) pairs.
    fn spring_layer(
        &self,
        uniforms: &wgpu::Buffer,
        particles: &wgpu::Buffer,
        pairs: &[[u32; 2]],
    ) -> (Draw, u32) {
        let buffer = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("motes.render.springs"),
                contents: bytemuck::cast_slice(pairs),
                usage: wgpu::BufferUsages::STORAGE,
            });
        let draw = self.draw(
            "motes.render.springs",
            &[
                (UNIFORMS, UNIFORM, uniforms),
                (PARTICLES, READ, particles),
                (SPRINGS, READ, &buffer),
            ],
            "vs_spring",
            "fs_line",
            wgpu::PrimitiveTopology::TriangleList,
            &[],
        );
        (draw, pairs.len() as u32)
    }

    /// A layer of fixed geometry: one instance per `attributes.len()` float4s of `data`
    /// (each attribute an (offset, shader location)), drawn by `vs` and `fs`.
    fn instanced_layer(
        &self,
        name: &str,
        uniforms: &wgpu::Buffer,
        data: &[u8],
        attributes: &[(u64, u32)],
        (vs, fs): (&str, &str),
    ) -> (Draw, wgpu::Buffer) {
        let label = format!("motes.render.{name}");
        let buffer = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(&label),
                contents: data,
                usage: wgpu::BufferUsages::VERTEX,
            });
        let attributes: Vec<wgpu::VertexAttribute> = attributes
            .iter()
            .map(|&(offset, shader_location)| wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x4,
                offset,
                shader_location,
            })
            .collect();
        let draw = self.draw(
            &label,
            &[(UNIFORMS, UNIFORM, uniforms)],
            vs,
            fs,
            wgpu::PrimitiveTopology::TriangleList,
            &[Some(wgpu::VertexBufferLayout {
                array_stride: 16 * attributes.len() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &attributes,
            })],
        );
        (draw, buffer)
    }
}

/// The image the passes draw into, its view, and the buffer it is copied to for reading
/// (rows padded to wgpu's copy alignment, `padded_row` bytes each).
fn render_target(
    device: &wgpu::Device,
    width: u32,
    height: u32,
) -> (wgpu::Texture, wgpu::TextureView, wgpu::Buffer, u32) {
    let target = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("motes.render.target"),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: FORMAT,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let target_view = target.create_view(&wgpu::TextureViewDescriptor::default());
    let padded_row = padded_row_bytes(width);
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("motes.render.readback"),
        size: padded_row as u64 * height as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    (target, target_view, readback, padded_row)
}

impl GpuRenderer {
    pub(super) fn new(engine: &GpuEngine, scene: &Scene, view: &View) -> Result<GpuRenderer> {
        let ctx = engine.context().clone();
        let device = &ctx.device;
        let (width, height) = (view.width, view.height);
        check_render_limits(&ctx, view, scene)?;
        let ([first, second], _) = engine.particle_buffers();
        let particles =
            first.ok_or_else(|| Error::Gpu("the engine has no particle buffer".into()))?;
        let particle_count = engine.plan().particle_count;

        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("motes.render"),
            source: wgpu::ShaderSource::Wgsl(format!("{COMMON}\n{SHADER}").into()),
        });
        let uniforms = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("motes.render.uniforms"),
            contents: bytemuck::bytes_of(&RenderUniforms::new(view, particle_count)),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let (target, target_view, readback, padded_row) = render_target(device, width, height);
        let make = DrawBuilder {
            device,
            module: &module,
            second,
        };
        let points = make.draw(
            "motes.render.points",
            &[(UNIFORMS, UNIFORM, &uniforms), (PARTICLES, READ, particles)],
            "vs_point",
            "fs_point",
            wgpu::PrimitiveTopology::TriangleList,
            &[],
        );
        let geometry = Geometry::new(scene, view);
        let springs = (!geometry.springs.is_empty() && view.layers.springs)
            .then(|| make.spring_layer(&uniforms, particles, &geometry.springs));
        let grid = (geometry.grid.len() >= 2 && view.layers.grid).then(|| {
            // A grid segment's two ends, [x, y, z, fade] each.
            let (draw, buffer) = make.instanced_layer(
                "grid",
                &uniforms,
                bytemuck::cast_slice(&geometry.grid),
                &[(0, 0), (16, 1)],
                ("vs_grid", "fs_line"),
            );
            (draw, buffer, geometry.grid.len() as u32 / 2)
        });
        let markers = (!geometry.markers.is_empty() && view.layers.markers).then(|| {
            let (draw, buffer) = make.instanced_layer(
                "markers",
                &uniforms,
                bytemuck::cast_slice(&geometry.markers),
                &[(0, 0)],
                ("vs_marker", "fs_marker"),
            );
            (draw, buffer, geometry.markers.len() as u32)
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!(
                "building the render pipelines on `{}`: {e}",
                ctx.describe()
            )));
        }
        Ok(GpuRenderer {
            ctx,
            width,
            height,
            padded_row,
            target,
            target_view,
            readback,
            particle_count,
            points,
            draw_points: view.layers.particles,
            springs,
            grid,
            markers,
        })
    }

    /// Records the render pass and the copy of the image into the readback buffer, drawing
    /// the particles of buffer `current`.
    fn encode(&self, encoder: &mut wgpu::CommandEncoder, current: usize) {
        let bg = |c: u8| c as f64 / 255.0;
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("motes.render"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.target_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: bg(BACKGROUND[0]),
                            g: bg(BACKGROUND[1]),
                            b: bg(BACKGROUND[2]),
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            if let Some((draw, buffer, count)) = &self.grid {
                pass.set_pipeline(&draw.pipeline);
                pass.set_bind_group(0, &draw.bind_groups[current], &[]);
                pass.set_vertex_buffer(0, buffer.slice(..));
                pass.draw(0..6, 0..*count);
            }
            if let Some((draw, buffer, count)) = &self.markers {
                pass.set_pipeline(&draw.pipeline);
                pass.set_bind_group(0, &draw.bind_groups[current], &[]);
                pass.set_vertex_buffer(0, buffer.slice(..));
                pass.draw(0..6, 0..*count);
            }
            if let Some((draw, count)) = &self.springs {
                pass.set_pipeline(&draw.pipeline);
                pass.set_bind_group(0, &draw.bind_groups[current], &[]);
                pass.draw(0..6, 0..*count);
            }
            if self.draw_points {
                pass.set_pipeline(&self.points.pipeline);
                pass.set_bind_group(0, &self.points.bind_groups[current], &[]);
                pass.draw(0..6, 0..self.particle_count);
            }
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.target,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
    }

    /// Draws the engine's particles as they are after everything submitted so far and returns
    /// the image (the one wait of a frame).
    pub(super) fn frame(&self, engine: &GpuEngine) -> Result<image::RgbaImage> {
        let (_, current) = engine.particle_buffers();
        let device = &self.ctx.device;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("motes.render.frame"),
        });
        self.encode(&mut encoder, current);
        self.ctx.queue.submit([encoder.finish()]);
        let slice = self.readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.ctx.wait()?;
        rx.recv()
            .map_err(|_| Error::Gpu("the frame readback never completed".into()))?
            .map_err(|e| Error::Gpu(format!("mapping the frame readback buffer: {e}")))?;
        let row = self.width as usize * 4;
        let mut pixels = Vec::with_capacity(row * self.height as usize);
        {
            let mapped = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("reading the frame readback buffer: {e}")))?;
            for r in mapped.chunks_exact(self.padded_row as usize) {
                pixels.extend_from_slice(&r[..row]);
            }
        }
        self.readback.unmap();
        self.ctx.take_errors()?;
        image::RgbaImage::from_raw(self.width, self.height, pixels)
            .ok_or_else(|| Error::Gpu("the frame readback has the wrong size".into()))
    }
}
