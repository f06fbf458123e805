//! GPU render against CPU render, away from hard edges: where an edge crosses a pixel the two
//! renderers' sample patterns (4x MSAA against 4 x 4 stratified samples) legitimately give
//! different coverage, everywhere else they must agree.

use crate::render::Image;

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

fn premultiplied(p: [u8; 4]) -> [f64; 4] {
    let a = p[3] as f64 / 255.0;
    [
        p[0] as f64 * a,
        p[1] as f64 * a,
        p[2] as f64 * a,
        p[3] as f64,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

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
