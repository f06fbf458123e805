//! How closely a mesh rendering matches the reference raster of the brush model.
//!
//! Pixels near a hard edge ([`super::reference::near_hard_edge_mask`]) are excluded from the
//! "far" statistics: there a sub-pixel shift of the polygonal outline legitimately changes the
//! anti-aliased value a lot. Away from hard edges the mesh must reproduce the brush model's
//! colours and gradients closely.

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
    let pm = |p: [u8; 4]| {
        let al = p[3] as f64 / 255.0;
        [
            p[0] as f64 * al,
            p[1] as f64 * al,
            p[2] as f64 * al,
            p[3] as f64,
        ]
    };
    let (a, b) = (pm(a), pm(b));
    (0..4).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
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
}
