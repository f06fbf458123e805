//! How closely a mesh rendering matches the reference raster of the brush model.
//!
//! Pixels near a hard edge ([`super::reference::near_hard_edge_mask`]) are excluded from the
//! "far" statistics: there a sub-pixel shift of the polygonal outline legitimately changes the
//! anti-aliased value a lot. Away from hard edges the mesh must reproduce the brush model's
//! colours and gradients closely.
//!
//! [`away_from_edges`] compares two renders of the mesh itself (the GPU's against the CPU's):
//! there the edges are found in the CPU render, because where an edge crosses a pixel the two
//! renderers' sample patterns (4x MSAA against 4 x 4 stratified samples) legitimately give
//! different coverage.

use serde::Serialize;

use super::image::Image;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FidelityReport {
    /// All pixels of the images.
    pub pixels_compared: usize,
    /// Pixels not flagged as near a hard edge.
    pub pixels_far_from_edges: usize,
    /// Fraction of far pixels whose difference is at most 3/255 (1.0 when there are none).
    pub far_within_3: f64,
    /// 99th percentile (nearest rank) of the difference over far pixels, in 1/255 units.
    pub p99_far: f64,
    /// Largest difference over far pixels, in 1/255 units.
    pub max_far: f64,
}

/// Difference of two straight RGBA8 pixels, in 1/255 units: the largest channel difference of
/// their *premultiplied* values. For opaque pixels this is exactly the largest straight channel
/// difference; for (nearly) transparent ones it ignores the meaningless straight colour.
pub fn pixel_diff(a: [u8; 4], b: [u8; 4]) -> f64 {
    let (a, b) = (premultiplied(a), premultiplied(b));
    (0..4).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}

/// A straight RGBA8 pixel's premultiplied channels, in 1/255.
fn premultiplied(p: [u8; 4]) -> [f64; 4] {
    let a = p[3] as f64 / 255.0;
    [
        p[0] as f64 * a,
        p[1] as f64 * a,
        p[2] as f64 * a,
        p[3] as f64,
    ]
}

/// Compares `mesh` with `reference` pixel by pixel; `near_edge` (row-major, one per pixel) marks
/// the pixels left out of the far statistics. Panics when the sizes differ.
pub fn compare(mesh: &Image, reference: &Image, near_edge: &[bool]) -> FidelityReport {
    assert!(
        mesh.width == reference.width && mesh.height == reference.height,
        "cannot compare a {}x{} image with a {}x{} one",
        mesh.width,
        mesh.height,
        reference.width,
        reference.height
    );
    assert_eq!(
        near_edge.len(),
        mesh.pixels.len(),
        "edge mask size does not match the images"
    );
    let mut far: Vec<f64> = mesh
        .pixels
        .iter()
        .zip(&reference.pixels)
        .zip(near_edge)
        .filter(|&(_, &near)| !near)
        .map(|((&a, &b), _)| pixel_diff(a, b))
        .collect();
    far.sort_by(f64::total_cmp);
    let n = far.len();
    let within = far.iter().filter(|&&d| d <= 3.0 + 1e-9).count();
    FidelityReport {
        pixels_compared: mesh.pixels.len(),
        pixels_far_from_edges: n,
        far_within_3: if n == 0 {
            1.0
        } else {
            within as f64 / n as f64
        },
        p99_far: if n == 0 {
            0.0
        } else {
            far[(n * 99).div_ceil(100).max(1) - 1]
        },
        max_far: far.last().copied().unwrap_or(0.0),
    }
}

/// A pixel is compared when no channel of the CPU render varies by more than this (in 1/255)
/// over the 5 x 5 pixels around it.
pub const EDGE_RANGE_255: u8 = 48;

/// How two renders of one view differ away from hard edges.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Difference {
    /// Mean over the compared pixels and their four channels, premultiplied, in 1/255.
    pub mean_255: f64,
    /// Largest channel difference of a compared pixel, premultiplied, in 1/255.
    pub max_255: f64,
    /// Share of the pixels compared.
    pub compared: f64,
}

/// Compares `gpu` with `cpu` (the same size) away from `cpu`'s hard edges.
pub fn away_from_edges(gpu: &Image, cpu: &Image) -> Difference {
    assert_eq!(
        (gpu.width, gpu.height),
        (cpu.width, cpu.height),
        "image sizes differ"
    );
    let (w, h) = (cpu.width as i64, cpu.height as i64);
    let (mut sum, mut max, mut n) = (0.0f64, 0.0f64, 0u64);
    for y in 0..h {
        for x in 0..w {
            if near_edge(cpu, x, y) {
                continue;
            }
            let (a, b) = (
                premultiplied(gpu.get(x as u32, y as u32)),
                premultiplied(cpu.get(x as u32, y as u32)),
            );
            n += 1;
            for i in 0..4 {
                let d = (a[i] - b[i]).abs();
                sum += d;
                max = max.max(d);
            }
        }
    }
    Difference {
        mean_255: sum / (4 * n.max(1)) as f64,
        max_255: max,
        compared: n as f64 / (w * h).max(1) as f64,
    }
}

fn near_edge(img: &Image, x: i64, y: i64) -> bool {
    let (w, h) = (img.width as i64, img.height as i64);
    let mut lo = [255u8; 4];
    let mut hi = [0u8; 4];
    for yy in (y - 2).max(0)..=(y + 2).min(h - 1) {
        for xx in (x - 2).max(0)..=(x + 2).min(w - 1) {
            let p = img.get(xx as u32, yy as u32);
            for i in 0..4 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
    }
    (0..4).any(|i| hi[i] - lo[i] > EDGE_RANGE_255)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32) -> Image {
        let mut img = Image::new(w, h);
        for (i, p) in img.pixels.iter_mut().enumerate() {
            *p = [(i * 7) as u8, (i * 13) as u8, (i * 3) as u8, 255];
        }
        img
    }

    #[test]
    fn an_image_matches_itself() {
        let img = image(20, 10);
        let r = compare(&img, &img, &[false; 200]);
        assert_eq!(
            r,
            FidelityReport {
                pixels_compared: 200,
                pixels_far_from_edges: 200,
                far_within_3: 1.0,
                p99_far: 0.0,
                max_far: 0.0
            }
        );
    }

    #[test]
    fn differences_are_counted_away_from_edges_only() {
        let a = image(10, 10);
        let mut b = a.clone();
        let mut near = vec![false; 100];
        // Two pixels differ by 5 levels, one of them near an edge; one more differs by 2.
        b.pixels[3][0] = b.pixels[3][0].wrapping_add(5);
        b.pixels[40][2] = b.pixels[40][2].wrapping_sub(5);
        b.pixels[77][1] = b.pixels[77][1].wrapping_add(2);
        b.pixels[90][0] = b.pixels[90][0].wrapping_add(100);
        near[40] = true;
        near[90] = true;
        let r = compare(&a, &b, &near);
        assert_eq!(r.pixels_compared, 100);
        assert_eq!(r.pixels_far_from_edges, 98);
        assert!((r.far_within_3 - 97.0 / 98.0).abs() < 1e-12);
        assert!((r.max_far - 5.0).abs() < 1e-9);
        assert!((r.p99_far - 5.0).abs() < 1e-9); // rank 98 of 98
        // Straight colour under zero alpha does not count.
        assert_eq!(pixel_diff([255, 0, 0, 0], [0, 0, 0, 0]), 0.0);
        assert_eq!(pixel_diff([10, 20, 30, 255], [10, 24, 30, 255]), 4.0);
        let json = serde_json::to_string(&r).unwrap();
        assert!(json.contains("\"p99_far\":5"), "{json}");
    }

    #[test]
    fn a_hard_edge_is_left_out_and_a_flat_difference_counted() {
        let mut cpu = Image::new(20, 10);
        let mut gpu = Image::new(20, 10);
        for y in 0..10 {
            for x in 0..20 {
                cpu.set(
                    x,
                    y,
                    if x < 10 {
                        [0, 0, 0, 255]
                    } else {
                        [255, 255, 255, 255]
                    },
                );
                gpu.set(
                    x,
                    y,
                    if x < 10 {
                        [2, 2, 2, 255]
                    } else {
                        [255, 255, 255, 255]
                    },
                );
            }
        }
        // A wild pixel right at the edge does not count.
        gpu.set(10, 5, [0, 0, 0, 255]);
        let d = away_from_edges(&gpu, &cpu);
        // Columns 8-11 are within 2 px of the edge: 16 of 20 columns compared.
        assert_eq!(d.compared, 16.0 / 20.0);
        assert_eq!(d.max_255, 2.0);
        // 8 of 16 columns differ by 2 in three of four channels.
        assert!((d.mean_255 - 0.75).abs() < 1e-12, "{d:?}");
    }
}
