//! Compositing a vectorized stroke onto a canvas (paper section 5).
//!
//! 1. **Points and boundaries** (5.1). The stroke's contour points are added to a copy of the
//!    canvas triangulation and its contour segments become constraints. Where a new segment
//!    crosses an old boundary, the triangulator splits both at an intersection point (5.3); where
//!    it would pass within rounding distance of a point, spade routes it through that point
//!    instead, so no degenerate sliver is ever created.
//! 2. **Which points change.** Every point on a new constraint, every point whose boundary
//!    edges changed (the ends of split boundaries), and every old point inside the stroke's outer
//!    contour.
//! 3. **Colours** (5.2, 5.3). For each such point and each of its arcs, the new colour is
//!    `stroke over old`, both taken as the limit at the point from inside that arc:
//!
//!    ```text
//!           old boundary                  For the arc of x that holds triangle t:
//!        ------a=====x=====b------          probe = centroid(t)
//!                   /|\                     old   = old canvas at x, seen from probe's side
//!                  / t \  <- new stroke     alpha = stroke coverage at x, probe's side
//!                 /  |  \    contour        colour = brush.with(alpha) over old
//! ```
//!
//!    The old colour is read from the old snapshot's cached triangles by walking from the probe
//!    towards the point without crossing a boundary ([`Triangulation::limit`]). For an old point
//!    this returns its old arc colour exactly; for an intersection point it is the paper's
//!    interpolation along the old boundary, on the correct side; for a new point inside an old
//!    triangle it is that triangle's linear colour. One rule covers new points, covered old
//!    points and intersection points (Figure 7's four colours fall out of it), and stays correct
//!    where several intersection points are adjacent.
//!
//! The whole canvas triangulation is copied per stroke here; the rest of the canvas keeps its
//! points, boundaries and arcs shared with the previous snapshot.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use glam::DVec2;
use spade::handles::{FaceHandle, FixedVertexHandle, InnerTag};
use spade::{Point2, PositionInTriangulation, Triangulation as _};

use super::stroke_mesh::StrokeField;
use super::triangulation::{Cdt, Triangulation, to_dvec};
use super::{Canvas, CanvasError, ColorArcs};
use crate::color::Rgba;
use crate::stroke::Stroke;
use crate::vectorize::{Contour, Contours, Level, Shape};

/// Most points a canvas may hold (point ids are `u32`).
pub const MAX_POINTS: usize = u32::MAX as usize - 1;

pub(super) fn composite(
    canvas: &Canvas,
    stroke: &Stroke,
    contours: &Contours,
) -> Result<Canvas, CanvasError> {
    let densified;
    let contours = if let Shape::Soft { inner_fraction } = contours.shape {
        densified = densify_soft(stroke, contours, inner_fraction);
        &densified
    } else {
        contours
    };
    let old = &canvas.tri;
    let mut cdt: Cdt = old.cdt.clone();
    let old_count = cdt.num_vertices();
    let field = StrokeField::new(stroke, contours);

    // 1. Points and boundaries.
    let mut on_contour: BTreeMap<usize, Level> = BTreeMap::new();
    for contour in &contours.contours {
        let mut handles: Vec<FixedVertexHandle> = Vec::with_capacity(contour.points.len());
        for &p in &contour.points {
            let h = insert_point(&mut cdt, p)?;
            if handles.last() != Some(&h) {
                handles.push(h);
            }
        }
        while handles.len() > 1 && handles.first() == handles.last() {
            handles.pop();
        }
        if cdt.num_vertices() > MAX_POINTS {
            return Err(CanvasError::TooManyPoints(MAX_POINTS));
        }
        let n = handles.len();
        if n < 2 {
            continue;
        }
        for i in 0..n {
            let (a, b) = (handles[i], handles[(i + 1) % n]);
            if n == 2 && i == 1 {
                break;
            }
            for e in cdt.add_constraint_and_split(a, b, |p| p) {
                for v in cdt.directed_edge(e).vertices() {
                    on_contour.entry(v.fix().index()).or_insert(contour.level);
                }
            }
        }
    }

    // 2. Which points change.
    let mut dirty: BTreeSet<usize> = on_contour.keys().copied().collect();
    dirty.extend(old_count..cdt.num_vertices());
    for &v in on_contour.keys() {
        for e in cdt.vertex(FixedVertexHandle::from_index(v)).out_edges() {
            if e.is_constraint_edge() {
                dirty.insert(e.to().fix().index());
            }
        }
    }
    let (lo, hi) = stroke.bounds();
    for (&id, &p) in canvas.points.iter() {
        if p.cmpge(lo).all() && p.cmple(hi).all() && field.in_outer(p) {
            dirty.insert(id as usize);
        }
    }

    // 3. Colours, and the boundary edge set.
    let mut points = canvas.points.clone();
    let mut arcs = canvas.arcs.clone();
    for v in cdt.vertices().skip(old_count) {
        points.insert(v.fix().index() as u32, to_dvec(v.position()));
    }
    let mut edges = canvas.edges.clone();
    for &v in &dirty {
        let vh = cdt.vertex(FixedVertexHandle::from_index(v));
        let x = to_dvec(vh.position());
        let color_of = |face: FaceHandle<'_, InnerTag, _, _, _, _>| {
            let probe = centroid(face.positions().map(to_dvec));
            sector_color(canvas.size, old, &field, stroke, on_contour.get(&v).copied(), x, probe)
        };
        let mut new_arcs = Vec::new();
        for e in vh.out_edges().filter(|e| e.is_constraint_edge()) {
            let color = e.face().as_inner().map_or(Rgba::TRANSPARENT, color_of);
            new_arcs.push((Some(e.to().fix().index() as u32), color));
        }
        if new_arcs.is_empty() {
            let color = vh
                .out_edges()
                .find_map(|e| e.face().as_inner())
                .map_or(Rgba::TRANSPARENT, color_of);
            new_arcs.push((None, color));
        }
        let was: BTreeSet<u32> =
            canvas.arcs.get(&(v as u32)).map_or_else(BTreeSet::new, |a| a.keys().flatten().collect());
        let now: BTreeSet<u32> = new_arcs.iter().filter_map(|(k, _)| *k).collect();
        let v32 = v as u32;
        for &u in was.difference(&now) {
            edges.remove(&(v32.min(u), v32.max(u)));
        }
        for &u in now.difference(&was) {
            edges.insert((v32.min(u), v32.max(u)));
        }
        arcs.insert(v32, ColorArcs(new_arcs));
    }

    let tri = Arc::new(Triangulation::new(cdt, &arcs));
    Ok(Canvas { size: canvas.size, background: canvas.background, points, edges, arcs, tri })
}

/// Adds `p` to the triangulation, reusing the point already there if one has that exact
/// position (spade would otherwise overwrite it).
fn insert_point(cdt: &mut Cdt, p: DVec2) -> Result<FixedVertexHandle, CanvasError> {
    let p = spade::mitigate_underflow(Point2::new(p.x, p.y));
    if let PositionInTriangulation::OnVertex(h) = cdt.locate(p) {
        return Ok(h);
    }
    cdt.insert(p).map_err(|e| CanvasError::Triangulation(format!("{e:?} at {p:?}")))
}

/// The new colour of point `x` in the arc that holds `probe` (see the module docs).
fn sector_color(
    size: DVec2,
    old: &Triangulation,
    field: &StrokeField<'_>,
    stroke: &Stroke,
    level: Option<Level>,
    x: DVec2,
    probe: DVec2,
) -> Rgba {
    let below = old.limit(x, probe);
    let coverage = match level {
        // Where the canvas border clipped a soft stroke, its contour runs along the border but
        // is no iso-line of the falloff: there the brush model gives the coverage.
        Some(_) if !field.is_hard() && on_border(x, size) => field.coverage(x, probe),
        Some(level) => field.coverage_on_contour(level, probe),
        None => field.coverage(x, probe),
    };
    if coverage <= 0.0 {
        below
    } else {
        stroke.brush.color.with_coverage(coverage as f32).over(below)
    }
}

/// Splits the contour segments of a soft stroke so none is longer than its falloff is wide.
///
/// Pruning leaves long straight segments, and a constrained Delaunay triangulation then joins the
/// far ends of the two contours with long slivers that also touch the round caps, so the
/// gradient across the falloff would bend. With segments no longer than the falloff width, every
/// triangle between the contours spans it locally and the gradient is linear across it.
fn densify_soft(stroke: &Stroke, contours: &Contours, inner_fraction: f64) -> Contours {
    let min_radius = (0..stroke.samples.len()).map(|i| stroke.sample_radius(i)).fold(f64::INFINITY, f64::min);
    let ramp = (min_radius * (1.0 - inner_fraction)).max(contours.grid_step * 2.0);
    let contours_out = contours
        .contours
        .iter()
        .map(|c| {
            let n = c.points.len();
            let mut points = Vec::with_capacity(n);
            for i in 0..n {
                let (a, b) = (c.points[i], c.points[(i + 1) % n]);
                points.push(a);
                let pieces = ((b - a).length() / ramp).ceil().min(1e4) as usize;
                for k in 1..pieces {
                    points.push(a + (b - a) * (k as f64 / pieces as f64));
                }
            }
            Contour { level: c.level, points }
        })
        .collect();
    Contours { shape: contours.shape, contours: contours_out, grid_step: contours.grid_step }
}

fn on_border(p: DVec2, size: DVec2) -> bool {
    p.x == 0.0 || p.y == 0.0 || p.x == size.x || p.y == size.y
}

fn centroid(p: [DVec2; 3]) -> DVec2 {
    // Relative to the first corner, so the centroid of a 1e-12-sized triangle near 500 is exact.
    p[0] + ((p[1] - p[0]) + (p[2] - p[0])) / 3.0
}
