//! Renderers (paper section 3.4).
//!
//! * [`cpu`]: the reference mesh renderer. Each [`RenderTri`] is shaded by linear interpolation
//!   of its corner colours in premultiplied space and rasterized with stratified supersampling,
//!   in the view's pixel space, with exact orientation tests so that a tiling shows no seams.
//! * [`reference`](mod@reference): an independent raster of the brush model itself (no mesh), the ground truth
//!   the mesh renderer is compared against.
//! * [`fidelity`]: that comparison, as numbers.
//! * [`image`]: the RGBA8 image type and PNG I/O.

pub mod cpu;
mod exact;
pub mod fidelity;
pub mod image;
pub mod reference;

use std::sync::Mutex;

pub use cpu::{RenderOptions, Wireframe, render, render_rows};
pub use image::{Image, RenderError};

/// The triangles the renderers draw come from the model's cached triangulation.
pub use crate::canvas::RenderTri;

/// Calls `f(y, rows)` for consecutive chunks of `chunk_rows` rows of the row-major buffer
/// `pixels` (`width` per row; the first row is image row `y0`), on all available cores. Each
/// pixel is written by exactly one call, so the result does not depend on the thread count.
pub(crate) fn par_row_chunks<T, F>(pixels: &mut [T], width: usize, y0: u32, chunk_rows: usize, f: F)
where
    T: Send,
    F: Fn(u32, &mut [T]) + Sync,
{
    if width == 0 || pixels.is_empty() {
        return;
    }
    let chunks: Vec<(u32, &mut [T])> = pixels
        .chunks_mut(width * chunk_rows)
        .enumerate()
        .map(|(i, c)| (y0 + (i * chunk_rows) as u32, c))
        .collect();
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(chunks.len());
    if threads <= 1 {
        for (y, c) in chunks {
            f(y, c);
        }
        return;
    }
    let queue = Mutex::new(chunks.into_iter());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    // Take the lock only to pop the next chunk.
                    let next = queue.lock().unwrap_or_else(|e| e.into_inner()).next();
                    match next {
                        Some((y, c)) => f(y, c),
                        None => break,
                    }
                }
            });
        }
    });
}
