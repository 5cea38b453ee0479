//! Offscreen PNG frames of a running simulation (`motes render`), animated previews of them
//! (GIF and APNG, [`animation`]) and contact sheets (`motes sheet`).
//!
//! A render resolves its [`RenderOptions`] against the scene once, into a [`View`]: the
//! camera, the image size, the point size and the colour map's fixed range. Then, frame by
//! frame, the engine advances `steps_per_frame` steps and the current state is drawn:
//!
//! * on the GPU ([`render_gpu`]) by a wgpu render pass into an offscreen texture that reads the
//!   engine's particle storage buffer directly; the steps between two frames are submitted
//!   without waiting and only the finished image is copied back (rows padded to 256 bytes);
//! * on the CPU ([`render_cpu`]) by a small splatter ([`render_image_cpu`]) with the same
//!   camera, colours, disc shape, line quads and draw order; the two agree pixel for pixel
//!   except for a few faint pixels, a unit of 8-bit blend rounding apart, and the odd pixel
//!   whose centre is within float rounding of an edge (`tests/render.rs` measures both).
//!
//! Draw order (no depth buffer, everything alpha-blended over a dark background): the scene's
//! planes as a faint grid, a small ring at each attractor's centre, then springs as thin lines
//! coloured by their end particles, then the particles as round anti-aliased discs, in id
//! order. Lines (grid and springs) are quads [`LINE_WIDTH`] pixels wide, never the backend's
//! line primitive, whose rasterisation differs between backends: GL drivers such as Mesa's
//! use the diamond-exit rule, Vulkan implementations rectangles. [`View::layers`] can leave
//! parts out (the tests compare each part alone).
//!
//! **Default camera.** A three-quarter view from above ([`Camera::framing_points`]: 35 degrees
//! around, 28 degrees down, 40 degree field of view) of the scene's *motion envelope*: its
//! initial positions together with where the particles go during the render, found by a short
//! CPU preview ([`preview`]) of the same steps, bounded to about a second of work (a large
//! scene without springs previews a sample of its particles, one with springs a prefix of the
//! steps). Framing only the initial bounding box would lose the fountain's jet and the cloth's
//! swing, which start inside a box a fraction of their size.
//!
//! **Point size.** `point_size` is the disc diameter in pixels of a particle of median mass;
//! others scale with the cube root of their mass (their size at equal density), within 0.5x and
//! 3x, so the fountain's heavy particles stand out. By default it follows the particle count
//! and image size ([`auto_point_size`]).
//!
//! **Colour range.** Fixed for the whole render so that colours mean the same on every frame:
//! for [`ColorMode::Speed`] from 0 to the 99th percentile of the speeds seen in the preview
//! (or `--color-max` m/s); for [`ColorMode::Height`] the envelope's extent along "up" (minus
//! gravity, else +y), or from its bottom to `--color-max` metres above it.

pub mod animation;
mod camera;
mod color;
mod cpu;
mod files;
mod frames;
mod geometry;
mod gpu;
mod options;
mod sheet;
mod view;

pub use animation::{apng_path, frame_delay_ms, gif_path, playback_fps, GIF_SPEED};
pub use camera::{Camera, DEFAULT_FOV_Y, FRAMING_AZIMUTH, FRAMING_ELEVATION, FRAMING_FILL};
pub use color::{
    colormap, BACKGROUND, GRID_COLOR, MARKER_COLOR, POINT_ALPHA, SPRING_ALPHA, UNIFORM_COLOR,
};
pub use cpu::render_image_cpu;
pub use files::{frame_path, list_frames};
pub use frames::{render_cpu, render_gpu, Rendered};
pub use geometry::{grid_lines, LINE_WIDTH};
pub use gpu::render_image_gpu;
pub use options::{parse_size, ColorMode, RenderOptions, DEFAULT_FRAMES, DEFAULT_SIZE, MAX_SIZE};
pub use sheet::{
    captions_for, contact_sheet, draw_sheet, sheet_frames, sheet_from_dir, Captions, ColorBar,
    RenderRecord, SheetLayout, GUTTER, RECORD_FILE, SHEET_COLUMNS, SHEET_FRAMES, SHEET_TILE_WIDTH,
};
pub use view::{auto_point_size, preview, Envelope, Layers, View, PREVIEW_FRAMING_POINTS};

/// The render shader, composed after `common.wgsl` like every compute pass.
pub const SHADER: &str = include_str!("../../shaders/render/render_scene.wgsl");
