//! Comparing two snapshots: the pictures the compare view shows, computed apart from widgets.
//!
//! * **Side by side**: both snapshots through the same camera (drawn by the GPU renderer).
//! * **Onion skin**: the two CPU-rendered pictures mixed per pixel, `(1 - t) a + t b`.
//! * **Difference**: per pixel, unchanged pixels as a faded grey of `a`, changed ones in magenta
//!   whose strength is the largest channel difference, so a small change still shows.
//! * **Changed triangles**: the triangles of `b` that are not in `a` (same corners, same
//!   colours), which the view tints over a greyed-out picture. Snapshots of one history share
//!   their unchanged triangles exactly, so this marks what a stroke rewrote, not a bounding box.

use std::collections::HashSet;

use crate::canvas::{Canvas, RenderTri};
use crate::history::SnapshotId;
use crate::render::Image;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CompareMode {
    SideBySide,
    Onion,
    Difference,
    Highlight,
}

impl CompareMode {
    pub const ALL: [CompareMode; 4] = [
        CompareMode::SideBySide,
        CompareMode::Onion,
        CompareMode::Difference,
        CompareMode::Highlight,
    ];

    pub fn label(self) -> &'static str {
        match self {
            CompareMode::SideBySide => "Side by side",
            CompareMode::Onion => "Onion skin",
            CompareMode::Difference => "Difference",
            CompareMode::Highlight => "Changed triangles",
        }
    }
}

/// The compare view's settings: the shown snapshot against `other`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Compare {
    pub other: SnapshotId,
    pub mode: CompareMode,
    /// Onion skin mix: 0 shows the shown snapshot, 1 the other.
    pub onion: f32,
}

/// `(1 - t) a + t b` per channel; the images must have one size.
pub fn onion(a: &Image, b: &Image, t: f32) -> Image {
    let t = t.clamp(0.0, 1.0);
    let pixels = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| {
            std::array::from_fn(|i| (p[i] as f32 * (1.0 - t) + q[i] as f32 * t).round() as u8)
        })
        .collect();
    Image {
        width: a.width,
        height: a.height,
        pixels,
    }
}

/// Faded grey where `a` and `b` agree, magenta as strong as the largest channel difference
/// where they do not. Also returns how many pixels differ.
pub fn difference(a: &Image, b: &Image) -> (Image, usize) {
    let mut changed = 0;
    let pixels = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| {
            let d = (0..4).map(|i| p[i].abs_diff(q[i])).max().unwrap_or(0);
            if d == 0 {
                let grey = ((p[0] as u32 + p[1] as u32 + p[2] as u32) / 3) as u8;
                let faded = 128 + grey / 2;
                [faded, faded, faded, 255]
            } else {
                changed += 1;
                let s = 96 + (d as u32 * 159 / 255) as u8;
                [s, 0, s, 255]
            }
        })
        .collect();
    (
        Image {
            width: a.width,
            height: a.height,
            pixels,
        },
        changed,
    )
}

/// A triangle's exact corners and colours, as bits.
fn key(t: &RenderTri) -> [u64; 12] {
    let mut k = [0u64; 12];
    for i in 0..3 {
        k[2 * i] = t.p[i].x.to_bits();
        k[2 * i + 1] = t.p[i].y.to_bits();
        let c = t.c[i].0;
        k[6 + 2 * i] = ((c[0].to_bits() as u64) << 32) | c[1].to_bits() as u64;
        k[7 + 2 * i] = ((c[2].to_bits() as u64) << 32) | c[3].to_bits() as u64;
    }
    k
}

/// The triangles of `b` that `a` does not have (corners and colours compared exactly).
pub fn changed_triangles(a: &Canvas, b: &Canvas) -> Vec<RenderTri> {
    let old: HashSet<[u64; 12]> = a.triangulation().triangles().iter().map(key).collect();
    b.triangulation()
        .triangles()
        .iter()
        .filter(|t| !old.contains(&key(t)))
        .copied()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::color::Rgba;
    use crate::stroke::{Brush, BrushKind, Sample, Stroke, View};
    use glam::DVec2;

    #[test]
    fn changed_triangles_are_only_where_the_stroke_went() {
        let a = Canvas::blank(100.0, 100.0, Rgba::WHITE).unwrap();
        let stroke = Stroke {
            brush: Brush {
                kind: BrushKind::Hard,
                radius: 4.0,
                color: Rgba::BLACK,
            },
            view: View {
                center: DVec2::new(50.0, 50.0),
                zoom: 1.0,
                width: 100,
                height: 100,
            },
            samples: vec![Sample::new(20.0, 20.0), Sample::new(30.0, 20.0)],
        };
        let b = a.paint(&stroke).unwrap();
        let c = b
            .paint(&Stroke {
                samples: vec![Sample::new(80.0, 80.0)],
                ..stroke.clone()
            })
            .unwrap();
        assert!(changed_triangles(&b, &b).is_empty());
        let changed = changed_triangles(&b, &c);
        assert!(!changed.is_empty());
        assert!(changed.len() < c.triangulation().num_triangles());
        // The second dab's centre lies in a changed triangle; the middle of the first stroke,
        // which the second does not reach, in none.
        let contains = |t: &RenderTri, p: DVec2| {
            let side = |a: DVec2, b: DVec2| (b - a).perp_dot(p - a);
            let s = [
                side(t.p[0], t.p[1]),
                side(t.p[1], t.p[2]),
                side(t.p[2], t.p[0]),
            ];
            s.iter().all(|&v| v >= 0.0) || s.iter().all(|&v| v <= 0.0)
        };
        assert!(changed.iter().any(|t| contains(t, DVec2::new(80.0, 80.0))));
        assert!(!changed.iter().any(|t| contains(t, DVec2::new(24.0, 20.0))));
        let black = changed
            .iter()
            .filter(|t| t.c.iter().all(|c| *c == Rgba::BLACK))
            .count();
        assert!(black > 0);
    }

    #[test]
    fn difference_marks_exactly_the_pixels_that_differ() {
        let mut a = Image::new(4, 1);
        a.pixels = vec![[255; 4], [0, 0, 0, 255], [10, 20, 30, 255], [255; 4]];
        let mut b = a.clone();
        b.pixels[1] = [0, 0, 1, 255];
        b.pixels[3] = [0, 0, 0, 255];
        let (d, n) = difference(&a, &b);
        assert_eq!(n, 2);
        assert_eq!(d.pixels[0], [255, 255, 255, 255]);
        assert_eq!(d.pixels[1], [96, 0, 96, 255]);
        assert_eq!(d.pixels[3], [255, 0, 255, 255]);
        assert_eq!(d.pixels[2][0], d.pixels[2][1]);
        let o = onion(&a, &b, 0.5);
        assert_eq!(o.pixels[3], [128, 128, 128, 255]);
        assert_eq!(onion(&a, &b, 0.0), a);
        assert_eq!(onion(&a, &b, 1.0), b);
    }
}
