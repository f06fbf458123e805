//! Rendering into a texture and reading it back: what `tripaint render --gpu` and the tests use.
//!
//! The target is `Rgba16Float` with 4x MSAA, resolved and read back as premultiplied colour,
//! then converted to straight 8-bit RGBA as the CPU renderer converts its result. Images
//! larger than a tile are drawn tile by tile, each a rectangle of the same view (placed in
//! f64, so tiles meet exactly).

use super::geometry::Target;
use super::{DrawOptions, FrameStats, GpuError, MeshRenderer};
use crate::canvas::Canvas;
use crate::color::Rgba;
use crate::render::Image;
use crate::stroke::View;

/// The offscreen colour format: half floats, so that reading premultiplied colour back loses
/// nothing the CPU renderer's 8-bit output keeps.
pub const OFFSCREEN_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// Samples per pixel.
pub const SAMPLES: u32 = 4;
/// Largest side of one offscreen tile.
const TILE: u32 = 2048;
const BYTES_PER_PIXEL: u32 = 8;
/// Largest offscreen image: the whole image is kept in memory (1 GiB at this size).
pub const MAX_PIXELS: u64 = 1 << 28;

/// A device and queue for offscreen rendering.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    /// The adapter's name and backend, for reports.
    pub adapter: String,
}

impl Gpu {
    /// Opens the first adapter wgpu finds (`WGPU_BACKEND` and friends are honoured).
    pub fn new() -> Result<Gpu, GpuError> {
        // Vulkan, Metal or DX12 first; OpenGL (whose probing complains on a headless machine)
        // only where none of them has an adapter.
        let adapter = match adapter(wgpu::Backends::PRIMARY) {
            Ok(a) => a,
            Err(_) => adapter(wgpu::Backends::all())?,
        };
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("tripaint"),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        Ok(Gpu {
            device,
            queue,
            adapter: format!("{} ({:?})", info.name, info.backend),
        })
    }

    /// Blocks until the GPU has done everything submitted.
    pub fn wait(&self) {
        // An error here is a lost device, which the next submission reports.
        let _ = self.device.poll(wgpu::PollType::wait_indefinitely());
    }

    /// A renderer for this device's offscreen targets.
    pub fn renderer(&self) -> MeshRenderer {
        MeshRenderer::new(&self.device, OFFSCREEN_FORMAT, SAMPLES)
    }

    /// Renders `canvas` through `view` with `renderer` (whose resident chunks carry over from
    /// call to call). The stats add up every tile's uploads.
    pub fn render(
        &self,
        renderer: &mut MeshRenderer,
        canvas: &Canvas,
        view: &View,
        opts: &DrawOptions,
    ) -> Result<(Image, FrameStats), GpuError> {
        view.validate().map_err(|e| GpuError::View(e.to_string()))?;
        if u64::from(view.width) * u64::from(view.height) > MAX_PIXELS {
            return Err(GpuError::View(format!(
                "{} x {} pixels is more than an offscreen image holds ({MAX_PIXELS})",
                view.width, view.height
            )));
        }
        let mut image = Image::new(view.width, view.height);
        let mut total = FrameStats::default();
        let tile = TILE.min(self.device.limits().max_texture_dimension_2d);
        let textures = Textures::new(&self.device, tile.min(view.width), tile.min(view.height));
        for y0 in (0..view.height).step_by(tile as usize) {
            for x0 in (0..view.width).step_by(tile as usize) {
                let (w, h) = (tile.min(view.width - x0), tile.min(view.height - y0));
                let target = Target::tile(view, x0, y0, w, h);
                let stats =
                    renderer.prepare_target(&self.device, &self.queue, canvas, &target, opts);
                add_stats(&mut total, &stats);
                let pixels = self.draw_tile(renderer, &textures, w, h)?;
                for y in 0..h {
                    for x in 0..w {
                        image.set(x0 + x, y0 + y, pixels[(y * w + x) as usize]);
                    }
                }
            }
        }
        Ok((image, total))
    }

    /// Draws what `renderer` prepared into the top-left `w x h` of `textures` and reads it back.
    fn draw_tile(
        &self,
        renderer: &MeshRenderer,
        textures: &Textures,
        w: u32,
        h: u32,
    ) -> Result<Vec<[u8; 4]>, GpuError> {
        let mut encoder = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("tripaint offscreen"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &textures.msaa,
                    depth_slice: None,
                    resolve_target: Some(&textures.resolved),
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                        store: wgpu::StoreOp::Discard,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_viewport(0.0, 0.0, w as f32, h as f32, 0.0, 1.0);
            pass.set_scissor_rect(0, 0, w, h);
            renderer.paint(&mut pass);
        }
        let row_bytes = (w * BYTES_PER_PIXEL).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("tripaint readback"),
            size: u64::from(row_bytes) * u64::from(h),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &textures.resolved_texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row_bytes),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([encoder.finish()]);
        let slice = readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| GpuError::Readback(e.to_string()))?
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let data = slice
            .get_mapped_range()
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let mut out = Vec::with_capacity((w * h) as usize);
        for row in data.chunks(row_bytes as usize).take(h as usize) {
            for px in row[..(w * BYTES_PER_PIXEL) as usize].chunks_exact(8) {
                let c = std::array::from_fn(|i| {
                    f16_to_f32(u16::from_le_bytes([px[2 * i], px[2 * i + 1]]))
                });
                out.push(Rgba::from_premultiplied(c).to_rgba8());
            }
        }
        Ok(out)
    }
}

/// The first adapter of `backends`, unless `WGPU_BACKEND` (and friends) say otherwise.
fn adapter(backends: wgpu::Backends) -> Result<wgpu::Adapter, GpuError> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    let instance = wgpu::Instance::new(desc.with_env());
    pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        apply_limit_buckets: false,
    }))
    .map_err(|e| GpuError::NoAdapter(e.to_string()))
}

/// The multisampled target and its resolved copy, one tile large.
struct Textures {
    msaa: wgpu::TextureView,
    resolved_texture: wgpu::Texture,
    resolved: wgpu::TextureView,
}

impl Textures {
    fn new(device: &wgpu::Device, w: u32, h: u32) -> Textures {
        let texture = |samples: u32, usage: wgpu::TextureUsages| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some("tripaint offscreen"),
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format: OFFSCREEN_FORMAT,
                usage,
                view_formats: &[],
            })
        };
        let msaa = texture(SAMPLES, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let resolved_texture = texture(
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        Textures {
            msaa: msaa.create_view(&Default::default()),
            resolved: resolved_texture.create_view(&Default::default()),
            resolved_texture,
        }
    }
}

fn add_stats(total: &mut FrameStats, s: &FrameStats) {
    total.chunks_total = s.chunks_total;
    total.chunks_drawn += s.chunks_drawn;
    total.chunks_direct += s.chunks_direct;
    total.clusters_drawn += s.clusters_drawn;
    total.clusters_direct += s.clusters_direct;
    total.triangles_direct += s.triangles_direct;
    total.chunks_uploaded += s.chunks_uploaded;
    total.bytes_uploaded += s.bytes_uploaded;
    total.chunks_evicted += s.chunks_evicted;
    total.resident_chunks = s.resident_chunks;
    total.resident_bytes = s.resident_bytes;
    total.overlay_instances += s.overlay_instances;
    let (t, u) = (&mut total.times, &s.times);
    t.cull += u.cull;
    t.upload_mesh += u.upload_mesh;
    t.upload_buffer += u.upload_buffer;
    t.evict += u.evict;
    t.write += u.write;
}

/// IEEE half -> f32.
fn f16_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = i32::from((h >> 10) & 0x1f);
    let frac = f32::from(h & 0x3ff);
    match exp {
        0 => sign * frac * (2.0f32).powi(-24),
        31 if frac == 0.0 => sign * f32::INFINITY,
        31 => f32::NAN,
        _ => sign * (1.0 + frac / 1024.0) * (2.0f32).powi(exp - 15),
    }
}

/// Renders `canvas` through `view` on the first adapter found, into a new image.
pub fn render_offscreen(
    canvas: &Canvas,
    view: &View,
    opts: &DrawOptions,
) -> Result<Image, GpuError> {
    let gpu = Gpu::new()?;
    let mut renderer = gpu.renderer();
    Ok(gpu.render(&mut renderer, canvas, view, opts)?.0)
}

#[cfg(test)]
mod tests {
    use super::f16_to_f32;

    #[test]
    fn halves_decode() {
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0x3800), 0.5);
        assert_eq!(f16_to_f32(0x0000), 0.0);
        assert_eq!(f16_to_f32(0xc000), -2.0);
        assert_eq!(f16_to_f32(0x0001), 2.0f32.powi(-24));
        assert_eq!(f16_to_f32(0x7c00), f32::INFINITY);
        assert!(f16_to_f32(0x7e00).is_nan());
    }
}
