//! Phase 1 of compositing: the stroke's points and boundaries join the local triangulation
//! (paper 5.1, 5.3).
//!
//! The stroke's contour points are added to the local triangulation and its contour segments
//! become constraints. Where a new segment crosses an old boundary, the triangulator splits both
//! at an intersection point (5.3); where it would pass within rounding distance of a point,
//! spade routes it through that point instead, and a new point within 10^-3 px of an old one is
//! merged with it, so no degenerate sliver is made. Where spade still trips over a
//! near-degenerate crossing (an internal assertion, or a split point rounded onto the wrong side
//! so that a sliver folds over, which the exact orientation predicate catches), or panics
//! anywhere else in a try, the stroke is redone from the old canvas with its contours nudged by
//! far less than a pixel (see `Outcome::Retry`).
//!
//! A soft stroke's contours are first densified onto the brush model's contour
//! ([`densify_soft`]).

use glam::DVec2;
use spade::handles::FixedVertexHandle;
use spade::{Point2, PositionInTriangulation, Triangulation as _};

use super::super::CanvasError;
use super::super::stroke_mesh::SegmentGrid;
use super::super::triangulation::{Cdt, to_dvec};
use super::MAX_POINTS;
use super::region::Region;
use crate::stroke::Stroke;
use crate::vectorize::{Contour, Contours, Level};

/// Adds every contour of the stroke to `cdt` (the region's local triangulation), splitting the
/// old boundaries its segments cross. Returns the points on a new constraint, by local index
/// (with repeats).
pub(super) fn add_contours(
    cdt: &mut Cdt,
    region: &Region<'_>,
    contours: &Contours,
) -> Result<Vec<usize>, CanvasError> {
    let (base, old_count) = (region.base, region.old_count());
    let mut on_contour: Vec<usize> = Vec::new();
    for contour in &contours.contours {
        let mut handles: Vec<FixedVertexHandle> = Vec::with_capacity(contour.points.len());
        for &p in &contour.points {
            let h = insert_point(cdt, p, contours.grid_step * MERGE_FRACTION)?;
            if handles.last() != Some(&h) {
                handles.push(h);
            }
        }
        while handles.len() > 1 && handles.first() == handles.last() {
            handles.pop();
        }
        if base + cdt.num_vertices() - old_count > MAX_POINTS {
            return Err(CanvasError::TooManyPoints(MAX_POINTS));
        }
        let n = handles.len();
        if n < 2 {
            continue;
        }
        let segments = if n == 2 { 1 } else { n };
        for i in 0..segments {
            // Splits the new segment and the old boundaries it crosses at their intersections
            // (5.3). On nearly degenerate crossings spade's splitting call can fail an internal
            // assertion (a split position it moves onto an "alternative" vertex from which the
            // rest of the constraint is blocked; about once in 6,000 soak strokes at deep zoom).
            // The triangulation is then half edited, and calling spade on it again once looped
            // forever (soak SEED=14): the panic ends this try, which `composite` turns into a
            // retry from the old canvas.
            for e in cdt.add_constraint_and_split(handles[i], handles[(i + 1) % n], |p| p) {
                on_contour.extend(cdt.directed_edge(e).vertices().map(|v| v.fix().index()));
            }
        }
    }
    Ok(on_contour)
}

/// Fraction of the stroke's raster step within which a new point merges with an existing one
/// (paper 6.2: nearly coincident vertices make slivers). At 10^-3 px the merge is invisible at the
/// stroke's own zoom, and it scales with the zoom, so a deep-zoom stroke keeps its detail.
const MERGE_FRACTION: f64 = 1e-3;

/// Adds `p` to the triangulation, reusing a point that has that exact position (spade would
/// otherwise overwrite it) or lies within `merge` of it.
fn insert_point(cdt: &mut Cdt, p: DVec2, merge: f64) -> Result<FixedVertexHandle, CanvasError> {
    let q = spade::mitigate_underflow(Point2::new(p.x, p.y));
    let near = |cdt: &Cdt, vs: &[FixedVertexHandle]| {
        vs.iter()
            .map(|&v| (v, to_dvec(cdt.vertex(v).position()).distance(p)))
            .filter(|&(_, d)| d <= merge)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(v, _)| v)
    };
    let candidates: Vec<FixedVertexHandle> = match cdt.locate(q) {
        PositionInTriangulation::OnVertex(h) => return Ok(h),
        PositionInTriangulation::OnFace(f) => cdt.face(f).vertices().map(|v| v.fix()).to_vec(),
        PositionInTriangulation::OnEdge(e) => {
            cdt.directed_edge(e).vertices().map(|v| v.fix()).to_vec()
        }
        _ => Vec::new(),
    };
    if let Some(v) = near(cdt, &candidates) {
        return Ok(v);
    }
    cdt.insert(q)
        .map_err(|e| CanvasError::Triangulation(format!("{e:?} at {q:?}")))
}

/// Splits the contour segments of a soft stroke and puts the new points on the true contour.
///
/// Pruning leaves segments up to a chord of 0.5 px off the model's contour. For a hard edge
/// that is invisible, but across a soft falloff only 20 px wide it tilts the gradient by 2.5%
/// (6/255), and long straight segments make the triangulation join far ends of the two contours
/// with slivers. So each segment is split into pieces no longer than the falloff is wide, nor
/// than a chord with 0.1 px of sagitta on the stroke's radius, and every new point is moved onto
/// the model's contour of its level. Points on the canvas border stay exactly where they are.
pub(super) fn densify_soft(
    segments: &SegmentGrid,
    contours: &Contours,
    stroke: &Stroke,
    inner_fraction: f64,
    size: DVec2,
) -> Contours {
    let radius = stroke.brush.radius / stroke.view.zoom;
    let ramp = (radius * (1.0 - inner_fraction)).max(contours.grid_step * 2.0);
    let sagitta = (8.0 * radius * 0.1 * contours.grid_step).sqrt();
    let max_len = ramp.min(sagitta).max(contours.grid_step * 2.0);
    let on_border = |p: DVec2| p.x == 0.0 || p.y == 0.0 || p.x == size.x || p.y == size.y;
    let contours_out = contours
        .contours
        .iter()
        .map(|c| {
            let fraction = if c.level == Level::Inner {
                inner_fraction
            } else {
                1.0
            };
            let n = c.points.len();
            let mut points = Vec::with_capacity(n);
            for i in 0..n {
                let (a, b) = (c.points[i], c.points[(i + 1) % n]);
                points.push(a);
                let pieces = ((b - a).length() / max_len).ceil().min(1e4) as usize;
                for k in 1..pieces {
                    let q = a + (b - a) * (k as f64 / pieces as f64);
                    let moved = segments
                        .project_to_contour(q, fraction)
                        .clamp(DVec2::ZERO, size);
                    // Never leave the border, and never move farther than pruning did.
                    let keep =
                        on_border(a) && on_border(b) || moved.distance(q) > contours.grid_step;
                    points.push(if keep { q } else { moved });
                }
            }
            Contour {
                level: c.level,
                points,
            }
        })
        .collect();
    Contours {
        shape: contours.shape,
        contours: contours_out,
        grid_step: contours.grid_step,
    }
}
