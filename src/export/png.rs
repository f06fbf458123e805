//! Streamed, banded PNG output of the CPU renderer (`tripaint render`).
//!
//! The image is rendered in horizontal bands ([`cpu::render_rows`]) on one thread while the
//! previous band is filtered and deflated into the file by the PNG encoder's
//! [`StreamWriter`](::png::StreamWriter) on another, so peak memory is the triangle list plus a
//! few bands (about 16 MiB each) whatever the image size, and rendering overlaps encoding. The
//! pixels are exactly [`cpu::render`]'s: stacking `render_rows` bands is that image by
//! definition. The file is written beside the target and renamed over it once complete.

use std::io::Write;
use std::path::Path;
use std::sync::mpsc;

use crate::render::RenderTri;
use crate::render::cpu::{self, RenderOptions};
use crate::render::image::{Image, RenderError};
use crate::stroke::View;

use super::AtomicFile;

/// Pixels per band the default band height aims at (16 MiB of RGBA8).
pub const BAND_PIXELS: u32 = 4 << 20;

/// The default band height for an image `width` pixels wide: about [`BAND_PIXELS`] pixels, a
/// multiple of 16 rows (the renderer's work item), from 16 to 1024 rows.
pub fn default_band_rows(width: u32) -> u32 {
    ((BAND_PIXELS / width.max(1)) / 16 * 16).clamp(16, 1024)
}

/// Renders `tris` through `view` into an 8-bit RGBA PNG written to `out`, `band_rows` rows at a
/// time (at least 1). `progress(rows_done, rows_total)` is called after each band is written.
pub fn encode<W: Write>(
    tris: &[RenderTri],
    view: &View,
    opts: &RenderOptions,
    band_rows: u32,
    out: W,
    progress: impl FnMut(u32, u32),
) -> Result<(), String> {
    let bands = |y0, rows| cpu::render_rows(tris, view, opts, y0, rows);
    encode_bands(view.width, view.height, band_rows, bands, out, progress)
}

/// Writes a `width x height` RGBA PNG to `out` from the bands `band(y0, rows)` returns, asked
/// for in order, `band_rows` rows at a time (at least 1). Each band must be `width` pixels wide
/// and hold `rows` rows, fewer only for the last. The next band is produced on another thread
/// while the previous one is encoded, and at most a few bands are alive at once, so memory does
/// not grow with the image. `progress(rows_done, rows_total)` is called after each band.
pub fn encode_bands<W: Write>(
    width: u32,
    height: u32,
    band_rows: u32,
    band: impl Fn(u32, u32) -> Image + Sync,
    out: W,
    mut progress: impl FnMut(u32, u32),
) -> Result<(), String> {
    if width == 0 || height == 0 {
        return Err(format!("image is {width}x{height}, PNG needs at least 1x1"));
    }
    let band_rows = band_rows.max(1);
    let mut encoder = ::png::Encoder::new(out, width, height);
    encoder.set_color(::png::ColorType::Rgba);
    encoder.set_depth(::png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    let mut stream = writer
        .stream_writer_with_size(1 << 20)
        .map_err(|e| e.to_string())?;
    std::thread::scope(|s| {
        // One band in the channel while the next renders and the previous is encoded.
        let (tx, rx) = mpsc::sync_channel(1);
        let band = &band;
        s.spawn(move || {
            for y0 in (0..height).step_by(band_rows as usize) {
                let rows = band_rows.min(height - y0);
                if tx.send(band(y0, rows)).is_err() {
                    break; // The encoder failed and hung up.
                }
            }
        });
        let mut done = 0u32;
        for b in rx {
            let expected = band_rows.min(height - done);
            if b.width != width || b.height != expected {
                return Err(format!(
                    "band at row {done} is {}x{}, expected {width}x{expected}",
                    b.width, b.height
                ));
            }
            stream
                .write_all(b.pixels.as_flattened())
                .map_err(|e| e.to_string())?;
            done += b.height;
            progress(done, height);
        }
        Ok::<(), String>(())
    })?;
    stream.finish().map_err(|e| e.to_string())?;
    writer.finish().map_err(|e| e.to_string())
}

/// [`encode`] into the file `path`, atomically; `band_rows` defaults to
/// [`default_band_rows`]. Errors name the file, as [`crate::render::Image::write_png`]'s do.
pub fn save(
    path: &Path,
    tris: &[RenderTri],
    view: &View,
    opts: &RenderOptions,
    band_rows: Option<u32>,
    progress: impl FnMut(u32, u32),
) -> Result<(), RenderError> {
    let fail = |err: String| RenderError::WritePng {
        path: path.to_path_buf(),
        err,
    };
    let band_rows = band_rows.unwrap_or_else(|| default_band_rows(view.width));
    let mut file = AtomicFile::create(path).map_err(|e| fail(e.to_string()))?;
    encode(tris, view, opts, band_rows, file.writer(), progress).map_err(fail)?;
    file.commit().map_err(|e| fail(e.to_string()))
}

/// [`encode_bands`] into the file `path`, atomically, `band_rows` defaulting to
/// [`default_band_rows`] of `width`.
pub fn save_bands(
    path: &Path,
    (width, height): (u32, u32),
    band_rows: Option<u32>,
    band: impl Fn(u32, u32) -> Image + Sync,
    progress: impl FnMut(u32, u32),
) -> Result<(), RenderError> {
    let fail = |err: String| RenderError::WritePng {
        path: path.to_path_buf(),
        err,
    };
    let band_rows = band_rows.unwrap_or_else(|| default_band_rows(width));
    let mut file = AtomicFile::create(path).map_err(|e| fail(e.to_string()))?;
    encode_bands(width, height, band_rows, band, file.writer(), progress).map_err(fail)?;
    file.commit().map_err(|e| fail(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canvas::Canvas;
    use crate::color::Rgba;
    use glam::DVec2;

    #[test]
    fn band_heights() {
        assert_eq!(default_band_rows(20000), 208);
        assert_eq!(default_band_rows(1), 1024);
        assert_eq!(default_band_rows(65536), 64);
        assert_eq!(default_band_rows(1 << 30), 16);
    }

    #[test]
    fn streamed_bands_decode_to_the_in_memory_render() {
        let canvas = Canvas::blank(10.0, 7.0, Rgba::new(0.2, 0.5, 0.9, 0.7)).unwrap();
        let view = View {
            center: DVec2::new(5.5, 3.0),
            zoom: 3.3,
            width: 37,
            height: 29,
        };
        let tris = canvas.triangulation().triangles();
        let opts = RenderOptions::default();
        let expect = cpu::render(tris, &view, &opts);
        for band in [1, 5, 16, 29, 100] {
            let mut bytes = Vec::new();
            let mut calls = vec![];
            encode(tris, &view, &opts, band, &mut bytes, |d, t| {
                calls.push((d, t))
            })
            .unwrap();
            assert_eq!(calls.last(), Some(&(29, 29)));
            assert_eq!(calls.len(), 29usize.div_ceil(band as usize));
            let mut reader = ::png::Decoder::new(std::io::Cursor::new(bytes))
                .read_info()
                .unwrap();
            let mut buf = vec![0; reader.output_buffer_size().unwrap()];
            let info = reader.next_frame(&mut buf).unwrap();
            assert_eq!((info.width, info.height), (37, 29));
            assert_eq!(&buf[..info.buffer_size()], expect.pixels.as_flattened());
        }
    }
}
