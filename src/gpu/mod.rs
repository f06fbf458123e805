//! The wgpu renderer of a snapshot's triangulation: the same picture as the CPU reference
//! renderer ([`crate::render::cpu`]), drawn by the GPU from buffers that persist across
//! snapshots.
//!
//! * **Chunks follow the persistent trie.** The model hands out its triangles as
//!   [`Chunk`](crate::canvas::Chunk)s, the subtrees of the triangle trie at one height, each
//!   with the identity of its node. The [`MeshRenderer`] keeps one vertex buffer per chunk id:
//!   two snapshots that share a subtree draw from the same buffer, a stroke uploads only the
//!   chunks it rewrote, and a jump through the history only the chunks that are not resident.
//!   No flat triangle list of a snapshot is ever built. Resident chunks are evicted by least
//!   recent use under a memory budget ([`MeshRenderer::set_budget`]).
//! * **Clusters.** Triangle ids follow creation and reuse, not space, so one chunk's triangles
//!   can lie all over the canvas. When a chunk is uploaded its triangles are sorted along a
//!   Z-order curve of their centroids and cut into clusters of 32, each with its own f64 origin
//!   and bounds; the buffer holds them cluster by cluster. A chunk is one draw; per frame each
//!   of its clusters gets an entry (its origin in pixels, or zeros that collapse a culled
//!   cluster to a point), which the vertex shader finds from its vertex index.
//! * **Camera-relative positions.** A cluster's vertices are f32 offsets from its origin; each
//!   frame the origin minus the view centre is computed in f64, in pixels, and handed to the
//!   vertex shader. Where a cluster's offsets are too coarse for the zoom (f32 keeps 24 bits of
//!   its extent, which at zoom 10^12 is far from a pixel: `geometry::too_coarse`), its visible
//!   triangles are placed on the CPU instead, in f64 pixels from the view centre, clipped in
//!   f64 to a band around the view (`geometry::push_direct`). At deep zoom only a few
//!   triangles are visible, so this costs little.
//! * **Shading as the CPU renderer does**: corner colours premultiplied, interpolated linearly,
//!   written to a non-sRGB target with premultiplied "over" blending; 4x MSAA stands for the
//!   CPU renderer's supersampling. The outside of the canvas is drawn as the target less the
//!   canvas rectangle, which the mesh tiles exactly.
//! * **Wireframe** ([`DrawOptions::wireframe`]): the fill shader draws each triangle's edges
//!   from its barycentric coordinates (1 px lines, coverage 1 - distance, as the CPU renderer);
//!   a second pass draws the boundary edges and the points as instanced quads.
//!
//! Use from a window: [`MeshRenderer::prepare`] before the pass (uploads, culling, per-draw
//! data), [`MeshRenderer::paint`] inside it. Offscreen: [`render_offscreen`] or [`Gpu`].

mod cache;
pub(crate) mod geometry;
mod offscreen;

use std::time::{Duration, Instant};

use crate::canvas::{CHUNK_LEVEL, Canvas};
use crate::color::Rgba;
use crate::stroke::View;
use cache::ChunkCache;
use geometry::{DirectVertex, OverlayInstance, Target};

pub use offscreen::{Gpu, render_offscreen};

/// The WGSL sources, each validated by a test without a GPU.
pub const MESH_SHADER: &str = include_str!("../../shaders/mesh.wgsl");
pub const OVERLAY_SHADER: &str = include_str!("../../shaders/overlay.wgsl");

/// The highest chunk level: a chunk's slots (16^(level + 1)) must fit a `u16`.
pub const MAX_CHUNK_LEVEL: u32 = 3;

/// Bytes of one resident triangle: three vertices of an f32 offset pair and four u16 colours.
pub const TRIANGLE_BYTES: u64 = 3 * size_of::<geometry::ChunkVertex>() as u64;

/// Resident chunk bytes kept by default: 1 GiB, some 20 million triangles.
pub const DEFAULT_BUDGET_BYTES: u64 = 1 << 30;

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter available: {0}")]
    NoAdapter(String),
    #[error("the GPU device could not be opened: {0}")]
    Device(String),
    #[error("reading the rendered image back failed: {0}")]
    Readback(String),
    #[error("invalid view: {0}")]
    View(String),
}

/// What to draw besides the mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrawOptions {
    /// Triangle edges, boundary edges and points over the painting.
    pub wireframe: bool,
    /// Colour where the canvas does not reach (straight alpha; transparent draws nothing).
    pub outside: Rgba,
}

impl Default for DrawOptions {
    fn default() -> Self {
        DrawOptions {
            wireframe: false,
            outside: Rgba::TRANSPARENT,
        }
    }
}

/// What one [`MeshRenderer::prepare`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameStats {
    /// Chunks in the snapshot.
    pub chunks_total: usize,
    /// Chunks drawn from their resident buffers (some of their clusters, at least).
    pub chunks_drawn: usize,
    /// Clusters (runs of triangles near each other in a chunk) drawn from resident buffers.
    pub clusters_drawn: usize,
    /// Chunks with a cluster in view too coarse in f32 for the zoom, and those clusters, whose
    /// triangles were placed on the CPU in f64.
    pub chunks_direct: usize,
    pub clusters_direct: usize,
    /// Triangles (after clipping) placed on the CPU, the canvas outside included.
    pub triangles_direct: usize,
    /// Chunks uploaded this frame, and their bytes.
    pub chunks_uploaded: usize,
    pub bytes_uploaded: u64,
    pub chunks_evicted: usize,
    /// What is resident after the frame.
    pub resident_chunks: usize,
    pub resident_bytes: u64,
    /// Wireframe boundary edges and points drawn.
    pub overlay_instances: usize,
    /// Where the CPU time of the prepare went.
    pub times: PrepareTimes,
}

/// The CPU time of one [`MeshRenderer::prepare`], by part (for the benchmarks).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PrepareTimes {
    /// Walking the snapshot's chunks and sorting their clusters, uploads included.
    pub cull: Duration,
    /// Of that, building the vertices of the chunks uploaded (`geometry::chunk_mesh`)...
    pub upload_mesh: Duration,
    /// ... and creating their buffers with the vertices in them.
    pub upload_buffer: Duration,
    /// Evicting chunks past the budget.
    pub evict: Duration,
    /// Writing the frame's cluster, direct and overlay data to the GPU.
    pub write: Duration,
}

/// A GPU buffer that grows (never shrinks) to hold each frame's data.
struct GrowBuffer {
    buffer: wgpu::Buffer,
    capacity: u64,
    usage: wgpu::BufferUsages,
    label: &'static str,
}

impl GrowBuffer {
    fn new(device: &wgpu::Device, label: &'static str, usage: wgpu::BufferUsages) -> GrowBuffer {
        let usage = usage | wgpu::BufferUsages::COPY_DST;
        let capacity = 4096;
        GrowBuffer {
            buffer: grow_buffer(device, label, usage, capacity),
            capacity,
            usage,
            label,
        }
    }

    /// Writes `data` at the start; returns whether the buffer was replaced (to grow).
    fn write(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, data: &[u8]) -> bool {
        let need = data.len() as u64;
        let grown = need > self.capacity;
        if grown {
            self.capacity = need.next_power_of_two();
            self.buffer = grow_buffer(device, self.label, self.usage, self.capacity);
        }
        if !data.is_empty() {
            queue.write_buffer(&self.buffer, 0, data);
        }
        grown
    }
}

fn grow_buffer(
    device: &wgpu::Device,
    label: &str,
    usage: wgpu::BufferUsages,
    size: u64,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: false,
    })
}

struct Pipelines {
    chunk_fill: wgpu::RenderPipeline,
    chunk_wire: wgpu::RenderPipeline,
    direct_fill: wgpu::RenderPipeline,
    direct_wire: wgpu::RenderPipeline,
    overlay: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
}

/// One chunk drawn this frame: its buffer (a handle; eviction cannot free it under the draw)
/// and the index of its first cluster's entry in the chunk data.
struct ChunkDraw {
    buffer: wgpu::Buffer,
    vertices: u32,
    first: u32,
}

/// Pipelines and the resident chunk cache (see the module docs).
pub struct MeshRenderer {
    pipelines: Pipelines,
    globals: wgpu::Buffer,
    chunk_data: GrowBuffer,
    direct: GrowBuffer,
    overlay: GrowBuffer,
    bind_group: wgpu::BindGroup,
    cache: ChunkCache,
    level: u32,
    // What the last prepare set up for paint.
    draws: Vec<ChunkDraw>,
    direct_vertices: u32,
    overlay_instances: u32,
    wireframe: bool,
}

impl MeshRenderer {
    /// A renderer drawing into passes of `target_format` with `sample_count` samples (egui's
    /// pass, or 4 offscreen).
    pub fn new(
        device: &wgpu::Device,
        target_format: wgpu::TextureFormat,
        sample_count: u32,
    ) -> MeshRenderer {
        let pipelines = Pipelines::new(device, target_format, sample_count);
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("tripaint globals"),
            size: 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let chunk_data =
            GrowBuffer::new(device, "tripaint chunk data", wgpu::BufferUsages::STORAGE);
        let bind_group = bind_group(device, &pipelines.layout, &globals, &chunk_data.buffer);
        MeshRenderer {
            globals,
            chunk_data,
            direct: GrowBuffer::new(device, "tripaint direct", wgpu::BufferUsages::VERTEX),
            overlay: GrowBuffer::new(device, "tripaint overlay", wgpu::BufferUsages::VERTEX),
            bind_group,
            pipelines,
            cache: ChunkCache::new(DEFAULT_BUDGET_BYTES),
            level: CHUNK_LEVEL,
            draws: Vec::new(),
            direct_vertices: 0,
            overlay_instances: 0,
            wireframe: false,
        }
    }

    /// Resident bytes kept (chunks used by the current frame are kept beyond it).
    pub fn set_budget(&mut self, bytes: u64) {
        self.cache.budget = bytes;
    }

    /// The trie height of the chunks (see [`crate::canvas::CHUNK_LEVEL`]); changing it makes
    /// every resident chunk stale, so only benchmarks do.
    pub fn set_chunk_level(&mut self, level: u32) {
        self.level = level.min(MAX_CHUNK_LEVEL);
    }

    /// Uploads missing chunks, culls, places what must be placed in f64 and writes the
    /// per-draw data for [`MeshRenderer::paint`]: cheap when everything is resident.
    pub fn prepare(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        canvas: &Canvas,
        view: &View,
        opts: &DrawOptions,
    ) -> FrameStats {
        self.prepare_target(device, queue, canvas, &Target::whole(view), opts)
    }

    /// [`MeshRenderer::prepare`] for a rectangle of the view's window.
    pub(crate) fn prepare_target(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        canvas: &Canvas,
        target: &Target,
        opts: &DrawOptions,
    ) -> FrameStats {
        let mut stats = FrameStats::default();
        let mut chunk_data: Vec<[f32; 4]> = Vec::new();
        let mut direct: Vec<DirectVertex> = Vec::new();
        self.draws.clear();
        let start = Instant::now();
        self.cull_chunks(
            device,
            canvas,
            target,
            &mut chunk_data,
            &mut direct,
            &mut stats,
        );
        stats.times.cull = start.elapsed();
        geometry::push_outside(canvas.size(), opts.outside, target, &mut direct);
        stats.triangles_direct = direct.len() / 3;
        let mut overlay: Vec<OverlayInstance> = Vec::new();
        if opts.wireframe {
            geometry::overlay_instances(canvas, target, &mut overlay);
        }
        stats.overlay_instances = overlay.len();
        let start = Instant::now();
        self.cache.evict(&mut stats);
        stats.times.evict = start.elapsed();
        let start = Instant::now();

        let half = target.half.as_vec2();
        queue.write_buffer(
            &self.globals,
            0,
            bytemuck::cast_slice(&[half.x, half.y, 0.0, 0.0]),
        );
        if self
            .chunk_data
            .write(device, queue, bytemuck::cast_slice(&chunk_data))
        {
            self.bind_group = bind_group(
                device,
                &self.pipelines.layout,
                &self.globals,
                &self.chunk_data.buffer,
            );
        }
        self.direct
            .write(device, queue, bytemuck::cast_slice(&direct));
        self.overlay
            .write(device, queue, bytemuck::cast_slice(&overlay));
        self.direct_vertices = direct.len() as u32;
        self.overlay_instances = overlay.len() as u32;
        self.wireframe = opts.wireframe;
        stats.times.write = start.elapsed();
        stats
    }

    /// Makes every chunk of `canvas` resident and sorts the clusters of those in view: drawn
    /// from the chunk's buffer (one `chunk_data` entry per cluster, at the draw's instance
    /// index plus the cluster's) or, when culled or too coarse for the zoom, collapsed there
    /// (zeros), the coarse ones placed triangle by triangle into `direct` instead.
    fn cull_chunks(
        &mut self,
        device: &wgpu::Device,
        canvas: &Canvas,
        target: &Target,
        chunk_data: &mut Vec<[f32; 4]>,
        direct: &mut Vec<DirectVertex>,
        stats: &mut FrameStats,
    ) {
        self.cache.begin_frame();
        let visible = target.canvas_bounds(1.0);
        let (cache, draws) = (&mut self.cache, &mut self.draws);
        let mut coarse: Vec<bool> = Vec::new();
        canvas.triangulation().each_chunk(self.level, |chunk| {
            stats.chunks_total += 1;
            let Some(r) = cache.get_or_upload(device, chunk, stats) else {
                return;
            };
            if !r.bounds.intersects(&visible) {
                return;
            }
            let first = chunk_data.len();
            coarse.clear();
            let mut drawn = 0;
            for c in &r.clusters {
                let origin_px = target.px(c.origin);
                let seen = c.bounds.intersects(&visible);
                let too_coarse = seen && geometry::too_coarse(c.extent, target.zoom, origin_px);
                coarse.push(too_coarse);
                if seen && !too_coarse {
                    drawn += 1;
                    let (x, y) = (origin_px.x as f32, origin_px.y as f32);
                    chunk_data.push([x, y, target.zoom as f32, 0.0]);
                } else {
                    chunk_data.push([0.0; 4]);
                }
            }
            stats.clusters_drawn += drawn;
            if drawn > 0 {
                stats.chunks_drawn += 1;
                draws.push(ChunkDraw {
                    buffer: r.buffer.clone(),
                    vertices: r.vertices,
                    first: first as u32,
                });
            } else {
                chunk_data.truncate(first);
            }
            if coarse.iter().any(|&c| c) {
                stats.chunks_direct += 1;
                stats.clusters_direct += coarse.iter().filter(|&&c| c).count();
                let chunk = r.chunk.as_ref();
                for (k, slots) in r.slots.iter().enumerate() {
                    if coarse[k] {
                        for t in slots.iter().filter_map(|&s| chunk.triangle(usize::from(s))) {
                            geometry::push_direct(&t, target, direct);
                        }
                    }
                }
            }
        });
    }

    /// Records the draws the last [`MeshRenderer::prepare`] set up into `pass`, whose viewport
    /// covers the view's window.
    pub fn paint(&self, pass: &mut wgpu::RenderPass<'_>) {
        let p = &self.pipelines;
        pass.set_bind_group(0, &self.bind_group, &[]);
        if !self.draws.is_empty() {
            pass.set_pipeline(if self.wireframe {
                &p.chunk_wire
            } else {
                &p.chunk_fill
            });
            for d in &self.draws {
                pass.set_vertex_buffer(0, d.buffer.slice(..));
                pass.draw(0..d.vertices, d.first..d.first + 1);
            }
        }
        if self.direct_vertices > 0 {
            pass.set_pipeline(if self.wireframe {
                &p.direct_wire
            } else {
                &p.direct_fill
            });
            let bytes = u64::from(self.direct_vertices) * size_of::<DirectVertex>() as u64;
            pass.set_vertex_buffer(0, self.direct.buffer.slice(..bytes));
            pass.draw(0..self.direct_vertices, 0..1);
        }
        if self.wireframe && self.overlay_instances > 0 {
            pass.set_pipeline(&p.overlay);
            let bytes = u64::from(self.overlay_instances) * size_of::<OverlayInstance>() as u64;
            pass.set_vertex_buffer(0, self.overlay.buffer.slice(..bytes));
            pass.draw(0..6, 0..self.overlay_instances);
        }
    }

    /// Whether the chunk `id` is resident (for tests of the sharing).
    pub fn is_resident(&self, id: crate::canvas::ChunkId) -> bool {
        self.cache.contains(id)
    }
}

fn bind_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    globals: &wgpu::Buffer,
    chunk_data: &wgpu::Buffer,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("tripaint"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: chunk_data.as_entire_binding(),
            },
        ],
    })
}

const CHUNK_ATTRIBUTES: [wgpu::VertexAttribute; 2] =
    wgpu::vertex_attr_array![0 => Float32x2, 1 => Unorm16x4];
const DIRECT_ATTRIBUTES: [wgpu::VertexAttribute; 3] =
    wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32x4, 2 => Float32x3];
const OVERLAY_ATTRIBUTES: [wgpu::VertexAttribute; 4] =
    wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32x2, 2 => Float32x4, 3 => Float32];

impl Pipelines {
    fn new(device: &wgpu::Device, format: wgpu::TextureFormat, samples: u32) -> Pipelines {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("tripaint"),
            entries: &[
                layout_entry(0, wgpu::BufferBindingType::Uniform),
                layout_entry(1, wgpu::BufferBindingType::Storage { read_only: true }),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("tripaint"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let mesh = shader(device, "tripaint mesh", MESH_SHADER);
        let overlay = shader(device, "tripaint overlay", OVERLAY_SHADER);
        let buffer = |stride: usize, step, attributes: &'static [wgpu::VertexAttribute]| {
            wgpu::VertexBufferLayout {
                array_stride: stride as u64,
                step_mode: step,
                attributes,
            }
        };
        let vertex = wgpu::VertexStepMode::Vertex;
        let chunk = buffer(
            size_of::<geometry::ChunkVertex>(),
            vertex,
            &CHUNK_ATTRIBUTES,
        );
        let direct = buffer(size_of::<DirectVertex>(), vertex, &DIRECT_ATTRIBUTES);
        let inst = wgpu::VertexStepMode::Instance;
        let over = buffer(size_of::<OverlayInstance>(), inst, &OVERLAY_ATTRIBUTES);
        let make =
            |module: &wgpu::ShaderModule, vs: &str, fs: &str, buf: &wgpu::VertexBufferLayout| {
                pipeline(
                    device,
                    &pipeline_layout,
                    module,
                    (vs, fs),
                    buf.clone(),
                    format,
                    samples,
                )
            };
        Pipelines {
            chunk_fill: make(&mesh, "vs_chunk", "fs_fill", &chunk),
            chunk_wire: make(&mesh, "vs_chunk", "fs_wire", &chunk),
            direct_fill: make(&mesh, "vs_direct", "fs_fill", &direct),
            direct_wire: make(&mesh, "vs_direct", "fs_wire", &direct),
            overlay: make(&overlay, "vs_overlay", "fs_overlay", &over),
            layout,
        }
    }
}

fn layout_entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn shader(device: &wgpu::Device, label: &str, source: &str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    })
}

fn pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    (vs, fs): (&str, &str),
    buffer: wgpu::VertexBufferLayout<'_>,
    format: wgpu::TextureFormat,
    samples: u32,
) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(vs),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some(vs),
            compilation_options: Default::default(),
            buffers: &[Some(buffer)],
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: None,
        multisample: wgpu::MultisampleState {
            count: samples,
            mask: !0,
            alpha_to_coverage_enabled: false,
        },
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(fs),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend: Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING),
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn validate(source: &str) {
        let module = wgpu::naga::front::wgsl::parse_str(source).expect("the shader parses");
        wgpu::naga::valid::Validator::new(
            wgpu::naga::valid::ValidationFlags::all(),
            wgpu::naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .expect("the shader validates");
    }

    #[test]
    fn every_shader_validates() {
        validate(MESH_SHADER);
        validate(OVERLAY_SHADER);
    }

    #[test]
    fn the_shader_clusters_as_the_cpu_does() {
        let line = format!(
            "const CLUSTER_VERTICES: u32 = {}u;",
            3 * geometry::CLUSTER_TRIANGLES
        );
        assert!(
            MESH_SHADER.contains(&line),
            "the mesh shader lacks `{line}`"
        );
    }

    #[test]
    fn the_renderer_is_send_and_sync() {
        fn check<T: Send + Sync + 'static>() {}
        check::<MeshRenderer>();
    }
}
