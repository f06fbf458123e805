//! Compositing a vectorized stroke onto a canvas (paper section 5), as a pipeline of phases,
//! each in a file of its own:
//!
//! 0. [`region`]: the old triangles to retriangulate (5.4), a flood fill over the persistent
//!    mesh from under the stroke, with the full star of every point it reaches, and the part
//!    deep inside the stroke that is only recoloured; then a small local triangulation of the
//!    region's points, its ring and the old boundaries inside it.
//! 1. [`retriangulate`]: the stroke's contour points and segments join that triangulation
//!    (5.1), splitting the old boundaries they cross (5.3); [`refine`] then refines a soft
//!    stroke's falloff until the triangles carry its gradient.
//!    With an opaque brush, the old points strictly inside the area it covers fully are left
//!    out of that triangulation: they are removed, and the stroke's outline is all that remains
//!    there (paper 6.4).
//! 2. [`colours`]: which points change (those on a new constraint, the ends of split
//!    boundaries, the old points inside the stroke), and their new colour arcs (5.2, 5.3):
//!    `stroke over old`, the old colour read by a side-aware walk in the old mesh.
//! 4. [`write_back`]: the new triangles replace the region's in the persistent mesh, reusing
//!    their ids, and the snapshot's delta is completed.
//! 5. [`simplify`]: in the region the stroke touched, faded boundaries go and edges collapse
//!    where nothing visible changes at the scale the geometry was painted at (paper 6.4); off
//!    with [`Canvas::with_simplification`].
//!
//! [`composite`] runs the pipeline ([`composite_in`]) and retries it with the contours nudged
//! where the triangulator trips over a near-degenerate crossing.

mod colours;
mod cover;
mod refine;
mod region;
mod retriangulate;
pub mod simplify;
#[cfg(test)]
mod tests;
mod write_back;

use std::time::Duration;

use glam::DVec2;

use super::delta::SnapshotDelta;
use super::guard;
use super::stroke_mesh::{SegmentGrid, StrokeField};
use super::{Canvas, CanvasError};
use crate::color::Rgba;
use crate::stroke::Stroke;
use crate::vectorize::{Contour, Contours, Shape};
use colours::{PointColours, changed_points, recolour};
use refine::Falloff;
use region::Region;
use retriangulate::{add_contours, densify_soft};
use write_back::write_back;

/// Most points a canvas may hold (point ids are `u32`).
pub const MAX_POINTS: usize = u32::MAX as usize - 1;

pub(super) fn composite(
    canvas: &Canvas,
    stroke: &Stroke,
    contours: &Contours,
) -> Result<(Canvas, SnapshotDelta), CanvasError> {
    let mut last_panic = None;
    let hung = std::cell::Cell::new(0);
    // How long a try may run: far beyond what one takes (milliseconds; a redo over the whole of
    // a million-triangle canvas, seconds).
    let triangles = u32::try_from(canvas.mesh.num_triangles()).unwrap_or(u32::MAX);
    let limit = TRY_LIMIT + TRY_LIMIT_PER_TRIANGLE * triangles;
    // A panic anywhere in a try (an assertion in spade's splitting call, its point location
    // giving up after walking in circles, soak SEED=21) is a retry: the local triangulation it
    // was editing is dropped with the try, and nothing else was written (the new maps are
    // clones of the old canvas's). So is a retry that does not finish in time (spade looping
    // forever, soak SEED=38), which is left behind on its worker thread. The first try runs
    // here (on the 2-vCPU development machine a try on another thread ran 12-35% slower: a
    // thread there seems to get the other core only after milliseconds), unless the stroke was
    // painted at [`GUARDED_ZOOM`] or deeper, where coordinates are a few ulps per pixel and
    // the near-degenerate splits behind the endless loop come from.
    let guarded = |first: bool| !first || stroke.view.zoom >= GUARDED_ZOOM;
    let mut try_in = |contours: &Contours, whole: bool, first: bool| {
        let outcome = if !guarded(first) {
            Some(guard::quietly(|| {
                composite_in(canvas, stroke, contours, whole)
            }))
        } else {
            let (canvas, stroke, contours) = (canvas.clone(), stroke.clone(), contours.clone());
            let run = move || guard::quietly(|| composite_in(&canvas, &stroke, &contours, whole));
            guard::within(limit, run)
        };
        match outcome {
            Some(Ok(outcome)) => outcome,
            Some(Err(what)) => {
                last_panic = Some(what);
                Ok(Outcome::Retry)
            }
            None => {
                hung.set(hung.get() + 1);
                last_panic = Some(format!("a try did not finish in {} s", limit.as_secs()));
                Ok(Outcome::Retry)
            }
        }
    };
    for (attempt, &amount) in NUDGES.iter().enumerate() {
        // Each hung try keeps a core busy for good: after two, the stroke is refused.
        if hung.get() >= 2 {
            break;
        }
        let nudged;
        let contours = if attempt == 0 {
            contours
        } else {
            nudged = nudge(contours, amount, attempt as u64, canvas.size);
            &nudged
        };
        let first = attempt == 0;
        let outcome = match try_in(contours, false, first)? {
            // Spade routed a new boundary through a point at the region's edge, whose
            // neighbourhood the region does not hold: redo the stroke over the whole canvas
            // (rare).
            Outcome::RingTouched => try_in(contours, true, first)?,
            outcome => outcome,
        };
        match outcome {
            Outcome::Done(c) => return Ok(finish(canvas, stroke, *c)),
            Outcome::RingTouched => {
                return Err(CanvasError::Triangulation(
                    "no region holds the stroke".into(),
                ));
            }
            Outcome::Retry => {}
        }
    }
    Err(CanvasError::Triangulation(match last_panic {
        Some(what) => format!(
            "the stroke's boundaries meet too degenerately to triangulate, at every try (last: {what})"
        ),
        None => "the stroke's boundaries meet too degenerately to triangulate, at every try".into(),
    }))
}

/// The composited canvas with its stroke's painted scale recorded, simplified (phase 5). A
/// panic in simplification (a bug, never user input) keeps the composited canvas as it is.
fn finish(
    parent: &Canvas,
    stroke: &Stroke,
    (mut child, delta): (Canvas, SnapshotDelta),
) -> (Canvas, SnapshotDelta) {
    child.note_painted(parent, stroke.view.zoom);
    if !child.simplify {
        return (child, delta);
    }
    match guard::quietly(|| simplify::simplify(parent, &child, &delta, stroke)) {
        Ok(Some(simplified)) => simplified,
        _ => (child, delta),
    }
}

/// The least time a try at compositing may take before it counts as hung ...
const TRY_LIMIT: Duration = Duration::from_secs(30);
/// ... and what each triangle of the canvas adds (a try over the whole canvas visits them all).
const TRY_LIMIT_PER_TRIANGLE: Duration = Duration::from_micros(20);
/// From this zoom on, the first try too runs on a worker thread under the time limit (soak
/// SEED=38 looped at zoom 4.4 * 10^10; the benchmarks' strokes, at most 10^4, stay inline).
const GUARDED_ZOOM: f64 = 1e6;

/// What one try at compositing gave.
enum Outcome {
    /// The new canvas and its delta against the old one.
    Done(Box<(Canvas, SnapshotDelta)>),
    /// A point whose arcs change lies on the region's ring, so the local result would be wrong.
    RingTouched,
    /// The triangulator tripped over a near-degenerate crossing: its splitting call panicked
    /// (caught by [`composite`]), or a new triangle is folded over (clockwise or flat by the
    /// exact predicate: a split point that spade computed for a crossing of two nearly parallel
    /// boundaries rounded onto the wrong side of a third point, soak SEED=5; invisible, but the
    /// mesh would no longer be a tiling, and the next stroke there could not retriangulate it).
    /// Any other panic during a try counts as this too (see [`composite`]). The stroke is redone
    /// with its contours nudged.
    Retry,
}

/// How each try moves the contour points, as (raster steps, ulps of the coordinates, reversed,
/// pieces): not at all first, then by amounts far below what a viewer at the stroke's zoom can
/// see, which moves every crossing point and so its rounding. The larger of the two distances
/// applies; near the zoom limit, where a raster step is only some 16 ulps, the ulps are what
/// moves anything at all (soak SEED=13: a stroke at zoom 10^12 folded at every try of
/// raster-step nudges alone). `reversed` walks every contour the other way, so each boundary
/// meets its crossings from the other end (soak SEED=4: one crossing spade could only take from
/// one side). `pieces` splits every contour segment, so the crossings of a segment laid over
/// geometry from far deeper zooms are taken a few at a time (soak SEED=16: a zoom-10^8 dot over
/// strokes at 10^11 and 10^12 needed 8).
const NUDGES: [(f64, f64, bool, usize); 7] = [
    (0.0, 0.0, false, 1),
    (0.0, 0.0, true, 1),
    (1e-4, 1.0, false, 1),
    (1e-3, 2.0, true, 1),
    (1e-2, 4.0, false, 1),
    (1e-2, 4.0, true, 3),
    (1e-1, 16.0, false, 8),
];

/// `contours` with every point off the canvas border moved as [`NUDGES`] says, in a direction
/// drawn from its index and `seed` (deterministic).
fn nudge(contours: &Contours, amount: (f64, f64, bool, usize), seed: u64, size: DVec2) -> Contours {
    let on_border = |p: DVec2| p.x == 0.0 || p.y == 0.0 || p.x == size.x || p.y == size.y;
    let mut i = 0u64;
    let mut direction = || {
        // splitmix64
        i += 1;
        let mut z = (i ^ (seed << 40)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        let angle = (z >> 11) as f64 / (1u64 << 53) as f64 * std::f64::consts::TAU;
        DVec2::new(angle.cos(), angle.sin())
    };
    let step = |p: DVec2| {
        let ulp = p.abs().max_element() * f64::EPSILON;
        (contours.grid_step * amount.0).max(ulp * amount.1)
    };
    Contours {
        shape: contours.shape,
        grid_step: contours.grid_step,
        contours: contours
            .contours
            .iter()
            .map(|c| {
                let mut points: Vec<DVec2> = c
                    .points
                    .iter()
                    .map(|&p| {
                        let d = direction();
                        if on_border(p) { p } else { p + d * step(p) }
                    })
                    .collect();
                if amount.3 > 1 {
                    // Split every segment into `amount.3` pieces (not along the canvas border,
                    // where the points must stay exactly on it).
                    let n = points.len();
                    let mut split = Vec::with_capacity(n * amount.3);
                    for i in 0..n {
                        let (a, b) = (points[i], points[(i + 1) % n]);
                        split.push(a);
                        if n > 1 && !(on_border(a) && on_border(b)) {
                            for k in 1..amount.3 {
                                split.push(a + (b - a) * (k as f64 / amount.3 as f64));
                            }
                        }
                    }
                    points = split;
                }
                if amount.2 {
                    points.reverse();
                }
                Contour {
                    level: c.level,
                    points,
                }
            })
            .collect(),
    }
}

/// Composites over the local region (or, with `whole`, over every triangle): the phases in
/// turn.
fn composite_in(
    canvas: &Canvas,
    stroke: &Stroke,
    contours: &Contours,
    whole: bool,
) -> Result<Outcome, CanvasError> {
    composite_with(canvas, stroke, contours, whole, true)
}

/// [`composite_in`], removing what an opaque stroke covers only with `remove_covered` (the
/// tests compare the two).
fn composite_with(
    canvas: &Canvas,
    stroke: &Stroke,
    contours: &Contours,
    whole: bool,
    remove_covered: bool,
) -> Result<Outcome, CanvasError> {
    let segments = SegmentGrid::new(stroke);
    let densified;
    let contours = if let Shape::Soft { inner_fraction } = contours.shape {
        densified = densify_soft(&segments, contours, stroke, inner_fraction, canvas.size);
        &densified
    } else {
        contours
    };
    let field = StrokeField::with_grid(segments, contours);
    let opaque = remove_covered && stroke.brush.color.alpha() >= 1.0;
    let region = Region::find(canvas, contours, &field, whole, opaque)?;
    let view = region.view(&canvas.mesh, canvas.size);
    let mut cdt = region.triangulate(canvas)?;
    let on_contour = add_contours(&mut cdt, &region, contours)?;
    let refined = match contours.shape {
        Shape::Soft { .. } => {
            let merge = contours.grid_step * 0.25;
            Falloff::refine(&mut cdt, stroke, &field, &view, &canvas.edges, merge)
        }
        Shape::Hard => Default::default(),
    };
    let Some(changed) = changed_points(&cdt, &region, &field, stroke, &on_contour) else {
        return Ok(Outcome::RingTouched);
    };
    let colours = PointColours::new(&view, &canvas.edges, &field, stroke);
    let painted = recolour(canvas, &cdt, &region, colours, &changed, &refined)?;
    write_back(canvas, &cdt, &region, &changed, stroke.brush.color, painted)
}

/// The new colour of a point in an arc: the brush at the stroke's coverage there (see the
/// module docs) over `below`, the old colour there.
pub(super) fn over_with_coverage(brush: Rgba, coverage: f64, below: Rgba) -> Rgba {
    if coverage <= 0.0 {
        below
    } else {
        brush.with_coverage(coverage as f32).over(below)
    }
}

pub(super) fn centroid(p: [DVec2; 3]) -> DVec2 {
    // Relative to the first corner, so the centroid of a 1e-12-sized triangle near 500 is exact.
    p[0] + ((p[1] - p[0]) + (p[2] - p[0])) / 3.0
}
