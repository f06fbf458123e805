//! A vectorized stroke as a coverage field: its contours, the regions they bound, and its
//! constrained triangulation (paper 4.2-4.3).
//!
//! Regions follow the even-odd rule over the loops of each level, which is what marching
//! squares produces: an O is its outer loop minus its hole.
//!
//! * hard stroke: coverage 1 inside the outer loops, 0 outside: a sharp edge;
//! * soft stroke: coverage 0 outside the outer loops; on and inside them, the brush model's
//!   coverage (`Stroke::coverage`). Contour points therefore carry about 0 (outer) and 1 (inner),
//!   so the triangles that join the two contours carry the linear gradient of Figure 4; but a
//!   point that pruning or densifying left on a chord of the true contour, a point where the
//!   canvas border clipped the stroke, and a thin core (hardness below one pixel) all get the
//!   model's exact value instead of the contour's nominal one. Points of the old canvas that fall
//!   in the falloff also get the model's coverage ("determined through bilinear interpolation"
//!   in 5.2: the exact model is the better interpolant and costs the same).

use glam::DVec2;
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation as _};

use crate::stroke::{Stroke, best_segment, max_coverage, project_with};
use crate::vectorize::{Contour, Contours, Level, Shape};

/// One level's loops' segments, bucketed by rows for fast even-odd queries.
pub(crate) struct LoopSet {
    edges: Vec<(DVec2, DVec2)>,
    y0: f64,
    row_height: f64,
    rows: Vec<Vec<u32>>,
}

impl LoopSet {
    pub(crate) fn new<'a>(loops: impl Iterator<Item = &'a Contour>) -> LoopSet {
        let mut edges = Vec::new();
        for c in loops {
            let n = c.points.len();
            for i in 0..n {
                edges.push((c.points[i], c.points[(i + 1) % n]));
            }
        }
        let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(a, b) in &edges {
            y0 = y0.min(a.y.min(b.y));
            y1 = y1.max(a.y.max(b.y));
        }
        // About two edges per row: a query then tests a handful of edges.
        let nrows = (edges.len() / 2).clamp(1, 4096);
        let row_height = if y1 > y0 {
            (y1 - y0) / nrows as f64
        } else {
            1.0
        };
        let mut rows = vec![Vec::new(); nrows];
        for (i, &(a, b)) in edges.iter().enumerate() {
            let r0 = Self::row_of(y0, row_height, nrows, a.y.min(b.y));
            let r1 = Self::row_of(y0, row_height, nrows, a.y.max(b.y));
            for row in rows.iter_mut().take(r1 + 1).skip(r0) {
                row.push(i as u32);
            }
        }
        LoopSet {
            edges,
            y0,
            row_height,
            rows,
        }
    }

    fn row_of(y0: f64, h: f64, n: usize, y: f64) -> usize {
        (((y - y0) / h).floor().max(0.0) as usize).min(n - 1)
    }

    /// Even-odd containment (half-open crossing rule, so shared vertices count once).
    pub(crate) fn contains(&self, p: DVec2) -> bool {
        if self.edges.is_empty() {
            return false;
        }
        let row = Self::row_of(self.y0, self.row_height, self.rows.len(), p.y);
        let mut inside = false;
        for &i in &self.rows[row] {
            let (a, b) = self.edges[i as usize];
            if (a.y > p.y) != (b.y > p.y) {
                let t = (p.y - a.y) / (b.y - a.y);
                let x = a.x + (b.x - a.x) * t;
                if x > p.x {
                    inside = !inside;
                }
            }
        }
        inside
    }
}

/// The stroke's segments bucketed in a uniform grid over its bounds, so the brush model's
/// coverage at a point looks only at the segments that can reach it. A segment reaches exactly
/// the points within its radius, and every such point lies in its box grown by its larger
/// radius, so the result equals [`Stroke::coverage`] bit for bit.
///
/// Each segment's box is grown by a further [`SegmentGrid::margin`], so that a segment listed
/// nowhere near a point `q` is at least its radius plus the margin away: its depth inside any
/// contour (`fraction * r - d`, `fraction <= 1`) is below minus the margin there, which lets
/// [`SegmentGrid::project_to_contour`] look at `q`'s cell alone whenever the best depth there
/// is at least minus the margin (points near the contour), and give exactly the full scan's
/// answer.
pub(crate) struct SegmentGrid {
    lo: DVec2,
    cell: DVec2,
    n: usize,
    cells: Vec<Vec<u32>>,
    segments: Vec<(DVec2, DVec2, f64, f64)>,
    hardness: f64,
    /// How much farther than its radius each segment's box reaches (a quarter of the largest
    /// radius).
    margin: f64,
}

impl SegmentGrid {
    pub(crate) fn new(stroke: &Stroke) -> SegmentGrid {
        let segments: Vec<_> = stroke.segments().collect();
        let (lo, hi) = stroke.bounds();
        // Cells about a radius wide (each segment then lists itself in a few of them, and a
        // cell holds only the segments that can reach it), but not more than a few per segment.
        let r_max = segments.iter().map(|s| s.2.max(s.3)).fold(0.0, f64::max);
        let by_radius = (hi - lo).max_element() / r_max;
        let by_count = 4.0 * (segments.len() as f64).sqrt();
        let n = (by_radius.min(by_count).ceil() as usize).clamp(1, 256);
        let cell = ((hi - lo) / n as f64).max(DVec2::splat(f64::MIN_POSITIVE));
        let mut grid = SegmentGrid {
            lo,
            cell,
            n,
            cells: vec![Vec::new(); n * n],
            segments,
            hardness: stroke.hardness(),
            margin: 0.25 * r_max,
        };
        for (i, &(a, b, ra, rb)) in grid.segments.iter().enumerate() {
            let r = DVec2::splat(ra.max(rb) + grid.margin);
            let (x0, y0) = grid.index(a.min(b) - r);
            let (x1, y1) = grid.index(a.max(b) + r);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    grid.cells[y * n + x].push(i as u32);
                }
            }
        }
        grid
    }

    fn index(&self, p: DVec2) -> (usize, usize) {
        let q = ((p - self.lo) / self.cell).floor();
        let clamp = |v: f64| {
            if v.is_nan() {
                0
            } else {
                (v.max(0.0) as usize).min(self.n - 1)
            }
        };
        (clamp(q.x), clamp(q.y))
    }

    /// The segments listed in `p`'s cell (every one that can reach it, and some that cannot).
    fn listed_at(&self, p: DVec2) -> impl Iterator<Item = (DVec2, DVec2, f64, f64)> + '_ {
        let (x, y) = self.index(p);
        self.cells[y * self.n + x]
            .iter()
            .map(|&i| self.segments[i as usize])
    }

    /// [`Stroke::coverage`] at `p`.
    pub(crate) fn coverage(&self, p: DVec2) -> f64 {
        max_coverage(p, self.listed_at(p), self.hardness)
    }

    /// [`Stroke::project_to_contour`], exactly, looking at one cell's segments when they hold
    /// the answer (see the type's docs).
    pub(crate) fn project_to_contour(&self, p: DVec2, fraction: f64) -> DVec2 {
        project_with(p, fraction, |q| {
            match best_segment(q, fraction, self.listed_at(q)) {
                Some(best) if best.0 >= -self.margin => Some(best),
                _ => best_segment(q, fraction, self.segments.iter().copied()),
            }
        })
    }
}

/// The coverage field of one vectorized stroke.
pub struct StrokeField {
    shape: Shape,
    outer: LoopSet,
    segments: SegmentGrid,
}

impl StrokeField {
    pub fn new(stroke: &Stroke, contours: &Contours) -> StrokeField {
        StrokeField::with_grid(SegmentGrid::new(stroke), contours)
    }

    /// The field of `contours` over the stroke's segment grid, built already.
    pub(crate) fn with_grid(segments: SegmentGrid, contours: &Contours) -> StrokeField {
        let of = |level| contours.contours.iter().filter(move |c| c.level == level);
        StrokeField {
            shape: contours.shape,
            outer: LoopSet::new(of(Level::Outer)),
            segments,
        }
    }

    /// The brush model's coverage at `p` ([`Stroke::coverage`], faster).
    pub fn model_coverage(&self, p: DVec2) -> f64 {
        self.segments.coverage(p)
    }

    pub fn is_hard(&self) -> bool {
        matches!(self.shape, Shape::Hard)
    }

    /// Whether `p` lies inside the stroke's outer contours (it may be covered at all).
    pub fn in_outer(&self, p: DVec2) -> bool {
        self.outer.contains(p)
    }

    /// Coverage at `x` on the side of `probe` (`probe` and `x` lie in the same region: no
    /// contour between them). The outer contour is where the stroke ends, so outside it the
    /// coverage is 0, even where pruning left a chord a fraction of a pixel inside the model's
    /// zero line; inside, a soft stroke has the brush model's coverage at `x`.
    /// `model` keeps the model's coverage at `x` once computed, for the next probe around the
    /// same `x`.
    pub fn coverage_at(&self, x: DVec2, probe: DVec2, model: &mut Option<f64>) -> f64 {
        match self.shape {
            Shape::Hard => f64::from(u8::from(self.outer.contains(probe))),
            Shape::Soft { .. } if !self.outer.contains(probe) => 0.0,
            Shape::Soft { .. } => *model.get_or_insert_with(|| self.model_coverage(x)),
        }
    }
}

/// The stroke's own triangle mesh (paper 4.2): a constrained Delaunay triangulation of its
/// contour points and segments, keeping only the triangles inside the outer contours.
#[derive(Clone, Debug, Default)]
pub struct StrokeMesh {
    pub points: Vec<DVec2>,
    /// Triangles inside the stroke, as indices into `points`, counter-clockwise.
    pub triangles: Vec<[usize; 3]>,
    /// Contour segments, as indices into `points`.
    pub boundaries: Vec<[usize; 2]>,
}

impl StrokeMesh {
    /// Triangulates the contours. Contours from the vectorizer never cross; should rounding make
    /// two touch, the constraint is split there rather than dropped.
    pub fn new(stroke: &Stroke, contours: &Contours) -> StrokeMesh {
        let field = StrokeField::new(stroke, contours);
        let mut cdt = ConstrainedDelaunayTriangulation::<Point2<f64>>::new();
        let mut handles = Vec::new();
        for c in &contours.contours {
            let hs: Vec<_> = c
                .points
                .iter()
                .filter_map(|p| cdt.insert(Point2::new(p.x, p.y)).ok())
                .collect();
            handles.push(hs);
        }
        for hs in &handles {
            for i in 0..hs.len() {
                let (a, b) = (hs[i], hs[(i + 1) % hs.len()]);
                if a != b {
                    cdt.add_constraint_and_split(a, b, |p| p);
                }
            }
        }
        let points: Vec<DVec2> = cdt
            .vertices()
            .map(|v| DVec2::new(v.position().x, v.position().y))
            .collect();
        let triangles = cdt
            .inner_faces()
            .filter(|f| {
                let c = f.center();
                field.in_outer(DVec2::new(c.x, c.y))
            })
            .map(|f| f.vertices().map(|v| v.fix().index()))
            .collect();
        let boundaries = cdt
            .undirected_edges()
            .filter(|e| e.is_constraint_edge())
            .map(|e| e.vertices().map(|v| v.fix().index()))
            .collect();
        StrokeMesh {
            points,
            triangles,
            boundaries,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::color::Rgba;
    use crate::stroke::{Brush, BrushKind, Sample, View};

    fn stroke(kind: BrushKind, radius: f64, zoom: f64, samples: Vec<Sample>) -> Stroke {
        Stroke {
            brush: Brush {
                kind,
                radius,
                color: Rgba::BLACK,
            },
            view: View {
                center: DVec2::new(500.0, 500.0),
                zoom,
                width: 1000,
                height: 1000,
            },
            samples,
        }
    }

    /// The grid's coverage and projection are the brush model's, exactly, wherever the grid's
    /// cell size lands: a random walk with jumping pressure, a dot far wider than its samples'
    /// box, samples at pressure 0, a hard brush, and a deep zoom.
    #[test]
    fn the_segment_grid_gives_the_brush_models_coverage() {
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let soft = BrushKind::Soft { hardness: 0.4 };
        let walk = |next: &mut dyn FnMut() -> f64, n: usize, step: f64, zoom: f64| {
            let mut p = DVec2::new(500.0, 500.0);
            (0..n)
                .map(|_| {
                    p += DVec2::new(next() - 0.5, next() - 0.5) * step / zoom;
                    Sample::with_pressure(p.x, p.y, 0.5 + 0.5 * next())
                })
                .collect::<Vec<_>>()
        };
        let strokes = [
            stroke(soft, 20.0, 1.0, walk(&mut next, 60, 12.0, 1.0)),
            stroke(
                soft,
                300.0,
                1.0,
                vec![Sample::new(500.0, 500.0), Sample::new(501.0, 500.5)],
            ),
            stroke(
                soft,
                10.0,
                1.0,
                vec![
                    Sample::with_pressure(480.0, 500.0, 0.0),
                    Sample::with_pressure(500.0, 500.0, 1.0),
                    Sample::with_pressure(520.0, 510.0, 0.0),
                ],
            ),
            stroke(BrushKind::Hard, 8.0, 1.0, walk(&mut next, 200, 6.0, 1.0)),
            stroke(soft, 15.0, 1e9, walk(&mut next, 40, 8.0, 1e9)),
        ];
        for s in &strokes {
            let grid = SegmentGrid::new(s);
            let (lo, hi) = s.bounds();
            for _ in 0..4000 {
                let p = lo + (hi - lo) * DVec2::new(next(), next());
                assert_eq!(grid.coverage(p), s.coverage(p), "at {p:?}");
                // And the projection onto either contour, near it (one cell) or not (a scan).
                for fraction in [1.0, s.hardness()] {
                    let want = s.project_to_contour(p, fraction);
                    assert_eq!(
                        grid.project_to_contour(p, fraction),
                        want,
                        "{p:?} {fraction}"
                    );
                }
            }
        }
    }
}
