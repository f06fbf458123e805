//! Renderers (paper section 3.4).
//!
//! * [`cpu`]: the reference mesh renderer. Each [`RenderTri`] is shaded by linear interpolation
//!   of its corner colours in premultiplied space and rasterized with stratified supersampling,
//!   in the view's pixel space, with exact orientation tests so that a tiling shows no seams.
//! * `reference` (feature `testing`): an independent raster of the brush model itself (no mesh), the ground truth
//!   the mesh renderer is compared against.
//! * `fidelity` (feature `testing`): that comparison, as numbers.
//! * [`image`]: the RGBA8 image type and PNG I/O.

pub mod cpu;
mod exact;
#[cfg(feature = "testing")]
pub mod fidelity;
pub mod image;
#[cfg(feature = "testing")]
pub mod reference;

use rayon::prelude::*;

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
    pixels
        .par_chunks_mut(width * chunk_rows)
        .enumerate()
        .for_each(|(i, c)| f(y0 + (i * chunk_rows) as u32, c));
}
