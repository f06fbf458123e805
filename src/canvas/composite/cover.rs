//! What a stroke covers of an old triangle, decided exactly: whether one of its contour
//! segments comes within a raster step of the triangle, and otherwise (the triangle then lies
//! wholly on one side of every contour) which side, by the even-odd rule at its centroid.
//!
//! The region's flood fill asks it of every triangle it reaches ([`StrokeCover::meets`]), and
//! the interior (old triangles recoloured in place, or removed under an opaque brush) is made of
//! the triangles it finds [`Cover::Inside`] or (a soft stroke's falloff) [`Cover::Covered`].
//! An exact test serves a stroke of any length and width alike: a grid of cells fitted to the
//! stroke's bounds has cells as wide as a long thin stroke, and then no cell lies inside it and
//! nothing beneath is removed.
//!
//! The contour segments are bucketed in a uniform grid over their bounds (about two buckets a
//! segment, each segment listed in every bucket its box grown by the raster step overlaps), so
//! a triangle is tested against the few segments listed where it lies. A segment and a
//! triangle are near when the segment grown by a square of the raster step's half-width
//! meets the triangle: separating axes, exact for the two convex shapes.

use glam::DVec2;

use super::super::stroke_mesh::LoopSet;
use super::centroid;
use crate::vectorize::{Contours, Level, Shape};

/// What a stroke makes of one old triangle (see [`StrokeCover::classify`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Cover {
    /// Wholly outside the stroke's outer contours, none within a raster step.
    Outside,
    /// A contour segment comes within a raster step of it.
    Contour,
    /// Inside a soft stroke's outer contours and outside its core, no contour near.
    Covered,
    /// Where the stroke covers fully (inside a hard stroke's outer contours, a soft one's
    /// inner ones), no contour near.
    Inside,
}

/// A stroke's contours, ready for [`StrokeCover::classify`] queries.
pub(super) struct StrokeCover {
    shape: Shape,
    outer: LoopSet,
    inner: LoopSet,
    /// Every contour segment.
    segments: Vec<(DVec2, DVec2)>,
    /// The buckets' grid: its corner, a bucket's size, buckets per row and column.
    lo: DVec2,
    cell: DVec2,
    nx: usize,
    ny: usize,
    /// Bucket `i` lists `items[starts[i]..starts[i + 1]]` (segment indices).
    starts: Vec<u32>,
    items: Vec<u32>,
    /// How near a segment must come to count (a raster step).
    pad: f64,
}

/// Most buckets per side: a long stroke's grid stays a few hundred kilobytes.
const MAX_BUCKETS_PER_SIDE: usize = 1024;

impl StrokeCover {
    pub fn new(contours: &Contours) -> StrokeCover {
        let pad = contours.grid_step;
        let mut segments = Vec::new();
        for c in &contours.contours {
            let m = c.points.len();
            for i in 0..m {
                segments.push((c.points[i], c.points[(i + 1) % m]));
            }
        }
        let mut lo = DVec2::splat(f64::INFINITY);
        let mut hi = DVec2::splat(f64::NEG_INFINITY);
        for &(a, _) in &segments {
            lo = lo.min(a);
            hi = hi.max(a);
        }
        if segments.is_empty() {
            (lo, hi) = (DVec2::ZERO, DVec2::ZERO);
        }
        let (lo, hi) = (lo - DVec2::splat(pad), hi + DVec2::splat(pad));
        // Square buckets, about two per segment.
        let extent = (hi - lo).max(DVec2::splat(f64::MIN_POSITIVE));
        let side = (extent.x * extent.y / (2 * segments.len().max(1)) as f64).sqrt();
        let count = |e: f64| {
            let n = (e / side).ceil();
            if n.is_finite() {
                (n as usize).clamp(1, MAX_BUCKETS_PER_SIDE)
            } else {
                1
            }
        };
        let (nx, ny) = (count(extent.x), count(extent.y));
        let cell = extent / DVec2::new(nx as f64, ny as f64);
        let mut cover = StrokeCover {
            shape: contours.shape,
            outer: LoopSet::new(contours.contours.iter().filter(|c| c.level == Level::Outer)),
            inner: LoopSet::new(contours.contours.iter().filter(|c| c.level == Level::Inner)),
            segments,
            lo,
            cell,
            nx,
            ny,
            starts: Vec::new(),
            items: Vec::new(),
            pad,
        };
        cover.bucket();
        cover
    }

    /// Lists every segment in the buckets its box grown by `pad` overlaps (two passes: count,
    /// then place).
    fn bucket(&mut self) {
        let mut counts = vec![0u32; self.nx * self.ny + 1];
        let grow = DVec2::splat(self.pad);
        for &(a, b) in &self.segments {
            let ((x0, y0), (x1, y1)) = (self.index(a.min(b) - grow), self.index(a.max(b) + grow));
            for y in y0..=y1 {
                for x in x0..=x1 {
                    counts[y * self.nx + x + 1] += 1;
                }
            }
        }
        for i in 1..counts.len() {
            counts[i] += counts[i - 1];
        }
        let mut next = counts.clone();
        self.items = vec![0; counts[counts.len() - 1] as usize];
        for (s, &(a, b)) in self.segments.iter().enumerate() {
            let ((x0, y0), (x1, y1)) = (self.index(a.min(b) - grow), self.index(a.max(b) + grow));
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let slot = &mut next[y * self.nx + x];
                    self.items[*slot as usize] = s as u32;
                    *slot += 1;
                }
            }
        }
        self.starts = counts;
    }

    fn index(&self, p: DVec2) -> (usize, usize) {
        let q = ((p - self.lo) / self.cell).floor();
        let clamp = |v: f64, n: usize| {
            if v.is_nan() {
                0
            } else {
                (v.max(0.0) as usize).min(n - 1)
            }
        };
        (clamp(q.x, self.nx), clamp(q.y, self.ny))
    }

    /// What the stroke makes of the triangle with corners `p`.
    pub fn classify(&self, p: [DVec2; 3]) -> Cover {
        if self.near_contour(p) {
            return Cover::Contour;
        }
        // No contour meets the triangle: it lies on one side of each, as its centroid does.
        let c = centroid(p);
        if !self.outer.contains(c) {
            return Cover::Outside;
        }
        match self.shape {
            Shape::Hard => Cover::Inside,
            Shape::Soft { .. } if self.inner.contains(c) => Cover::Inside,
            Shape::Soft { .. } => Cover::Covered,
        }
    }

    /// Whether the stroke meets triangle `p` at all (its contours or the area they enclose).
    pub fn meets(&self, p: [DVec2; 3]) -> bool {
        self.classify(p) != Cover::Outside
    }

    /// Whether the stroke covers all of triangle `p` fully and no contour comes near it.
    #[cfg(test)]
    pub fn holds(&self, p: [DVec2; 3]) -> bool {
        self.classify(p) == Cover::Inside
    }

    /// Whether a contour segment comes within `pad` of triangle `p`.
    fn near_contour(&self, p: [DVec2; 3]) -> bool {
        let (tl, th) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
        let hi = self.lo + self.cell * DVec2::new(self.nx as f64, self.ny as f64);
        if tl.cmpgt(hi).any() || th.cmplt(self.lo).any() || self.segments.is_empty() {
            return false;
        }
        let ((x0, y0), (x1, y1)) = (self.index(tl), self.index(th));
        for y in y0..=y1 {
            let row = y * self.nx;
            let (from, to) = (self.starts[row + x0], self.starts[row + x1 + 1]);
            for &s in &self.items[from as usize..to as usize] {
                let (a, b) = self.segments[s as usize];
                if segment_near_triangle(a, b, p, self.pad) {
                    return true;
                }
            }
        }
        false
    }
}

/// Whether segment `a b` grown by the square of half-width `pad` meets triangle `p`: no
/// separating axis among the two boxes' axes, the segment's normal and the triangle's edge
/// normals (the edge normals of the two convex shapes, so the test is exact). Computed relative
/// to the triangle's first corner, so a deep zoom's tiny triangles lose no precision.
fn segment_near_triangle(a: DVec2, b: DVec2, p: [DVec2; 3], pad: f64) -> bool {
    let o = p[0];
    let (a, b) = (a - o, b - o);
    let q = [DVec2::ZERO, p[1] - o, p[2] - o];
    let axes = [
        DVec2::X,
        DVec2::Y,
        (b - a).perp(),
        q[1].perp(),
        (q[2] - q[1]).perp(),
        (-q[2]).perp(),
    ];
    axes.iter().all(|&u| {
        let reach = pad * (u.x.abs() + u.y.abs());
        let (s0, s1) = (a.dot(u).min(b.dot(u)), a.dot(u).max(b.dot(u)));
        let t = q.map(|c| c.dot(u));
        let (t0, t1) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
        s1 + reach >= t0 && t1 + reach >= s0
    })
}
