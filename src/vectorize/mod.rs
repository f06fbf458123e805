//! Stroke vectorization: a [`Stroke`] becomes closed contour loops (paper sections 4.1 and 4.3).
//!
//! ```text
//!  samples           field on the view's       marching squares          pruned loops
//!  (polyline)        pixel centres             (zero level, linear       (0.5 step, never
//!                    (+ inside, - outside)     along grid edges)         crossing)
//!                     - - - - - - - - -         . . . . . . . . .
//!                     - - + + + + + - -         . . .-------. . .          .-------.
//!   o----o----o       - + + + + + + + -   ->    . ./ . . . . \. .    ->   /         \
//!                     - - + + + + + - -         . . `-------' . .         `---------'
//!                     - - - - - - - - -         . . . . . . . . .
//! ```
//!
//! 1. **Raster at the view's resolution** (what the artist saw is what gets vectorized). The
//!    samples are the pixel centres of the stroke's [`View`](crate::stroke::View), over
//!    [`Stroke::bounds`] expanded by 2 grid steps and intersected with the canvas, never the whole
//!    window or canvas. All raster arithmetic is in the view's local pixel coordinates
//!    `q = (p - center) * zoom` (which is `View::to_screen(p)` minus half the window), so a stroke
//!    at zoom 10^12, where a pixel is about ten f64 ulps of a coordinate near 500, is as exact as
//!    one at zoom 1.
//! 2. **Adaptive budget**: a grid over about 4 million samples (a brush of radius 10^6 px) is
//!    coarsened by doubling the step until it fits, as is one whose splat would exceed about 33
//!    million segment evaluations (a million tiny samples) or whose step would be below a few
//!    f64 ulps of the canvas coordinates (zoom 10^13). The step used is reported in
//!    [`Contours::grid_step`] and pruning uses half of it. The user gets a bounded, interactive
//!    cost on any brush; the outline is then accurate to the coarser step, which on such a brush
//!    is still a tiny fraction of its size.
//! 3. **Splat**: each polyline segment is evaluated only over its own capsule's box (plus 2
//!    steps), keeping the maximum of `fraction * r - d` (see [`Stroke::field`]); consecutive
//!    samples closer than 1/16 step are merged first (keeping the larger pressure), so a pen
//!    resting in one place for thousands of samples costs nothing.
//! 4. **Marching squares** on the zero level: crossings interpolated linearly along grid edges,
//!    saddles resolved by the cell-centre average, segments oriented with the inside on the left,
//!    chained into closed loops: outer boundaries counter-clockwise (positive shoelace area),
//!    holes clockwise. An O gives an outer loop and a hole, a figure eight one outer and two holes.
//! 5. **Clipping**: where the box is cut by the canvas, the canvas border lines themselves are
//!    grid lines (exactly `0`, `w` or `h`), surrounded by virtual samples at `-inf`. Inside border
//!    samples close the contour along the border, and where the field leaves the canvas the
//!    crossing is interpolated on the border line. So every vertex on the border is *exactly* on
//!    it, a clipped corner of the canvas is a vertex, and no vertex is outside the rectangle:
//!
//!    ```text
//!          x = 0 (exact)
//!            |
//!            +---.            the loop runs down the border through the inside border samples
//!            |+ + \           and leaves it at crossings interpolated on the border line, so the
//!            |+ + +|          compositor can split the canvas's boundary edges there
//!            |+ + /
//!            +---'
//!    ```
//! 6. **Soft brush**: outer loops at fraction 1 and inner loops at `inner_fraction =
//!    max(hardness, 1 step / radius)`, so hardness 0 still has a thin opaque core for the colour
//!    arcs (paper 4.3). When the ramp `(1 - inner_fraction) * radius` is below one step the
//!    stroke is [`Shape::Hard`]: at this resolution it is a hard edge, and two contours less than
//!    a pixel apart would only produce slivers. Inner crossings are kept strictly closer to the
//!    inside than outer crossings on the same grid edge, so the two levels never touch (except
//!    where both are clipped along the same canvas border line).
//! 7. **Pruning** (paper 4.1): each loop is walked, greedily eliding vertices within 0.5 step of
//!    the approximating polygon's segment. A chord is refused when it would cross or touch any
//!    current segment of any loop (inner, outer, the loop itself; found through a uniform bucket
//!    grid), when another loop would end up between the chord and the elided vertices, and when
//!    it would elide a vertex where the contour joins or leaves the canvas border. So the pruned
//!    loops are as non-crossing as the dense ones, which the triangulator (constrained Delaunay)
//!    needs; pruning only removes vertices, so border vertices stay exact. Loops below 0.05
//!    square steps are dropped: they come from a sample barely inside or outside the contour, are
//!    invisible, and would only give the triangulation needle triangles.
//!
//! All predicates of the marching and pruning stages are evaluated on the f64 canvas
//! coordinates that are finally delivered (differences scaled into local pixels), so the
//! guarantees hold for the output itself, not for an intermediate that is rounded afterwards.

mod grid;
mod march;
mod prune;
mod raster;

#[cfg(test)]
mod proptests;
#[cfg(test)]
mod tests;

use glam::DVec2;

use crate::stroke::{BrushKind, Stroke, StrokeError};

/// Which contour of the stroke a loop belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Level {
    Outer,
    Inner,
}

/// One closed loop (the closing edge last->first is implicit), canvas units, no repeated
/// consecutive points, at least 3 points. Orientation: the painted side is on the LEFT in
/// standard math orientation of (x, y) coordinates, i.e. shoelace signed area > 0 for an outer
/// boundary of a region and < 0 for a hole.
#[derive(Clone, Debug, PartialEq)]
pub struct Contour {
    pub level: Level,
    pub points: Vec<DVec2>,
}

/// How the compositor must interpret the contours.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    Hard,
    Soft { inner_fraction: f64 },
}

#[derive(Clone, Debug, PartialEq)]
pub struct Contours {
    pub shape: Shape,
    pub contours: Vec<Contour>,
    /// Raster sample spacing in canvas units that was used (1/zoom normally; larger when adaptive).
    pub grid_step: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum VectorizeError {
    #[error("invalid stroke: {0}")]
    Stroke(#[from] StrokeError),
    #[error("canvas size {0}x{1} must be finite and greater than 0")]
    Canvas(f64, f64),
}

/// The shape a stroke vectorizes to at grid step `h` (local pixels).
fn shape_for(stroke: &Stroke, h: f64) -> Shape {
    match stroke.brush.kind {
        BrushKind::Hard => Shape::Hard,
        BrushKind::Soft { hardness } => {
            let radius = stroke.brush.radius;
            let inner_fraction = hardness.max(h / radius);
            if (1.0 - inner_fraction) * radius < h {
                Shape::Hard
            } else {
                Shape::Soft { inner_fraction }
            }
        }
    }
}

/// `canvas_size` = (width, height): the canvas is the rectangle `[0, width] x [0, height]`.
///
/// A stroke wholly outside the canvas, or too small to cover any sample, gives no contours.
pub fn vectorize(stroke: &Stroke, canvas_size: DVec2) -> Result<Contours, VectorizeError> {
    stroke.validate()?;
    if !(canvas_size.is_finite() && canvas_size.x > 0.0 && canvas_size.y > 0.0) {
        return Err(VectorizeError::Canvas(canvas_size.x, canvas_size.y));
    }
    let zoom = stroke.view.zoom;
    let plan = grid::plan(stroke, canvas_size);
    let shape = shape_for(stroke, plan.h);
    let grid_step = plan.h / zoom;
    let Some(grid) = plan.grid else {
        return Ok(Contours {
            shape,
            contours: Vec::new(),
            grid_step,
        });
    };
    let inner_fraction = match shape {
        Shape::Soft { inner_fraction } => Some(inner_fraction),
        Shape::Hard => None,
    };
    let (outer_field, inner_field) = raster::splat(&grid, &plan.segs, inner_fraction);
    let mut outer = march::march(&grid, &outer_field);
    let mut loops: Vec<(Level, Vec<DVec2>)> = Vec::new();
    if let Some(f) = inner_field {
        let mut inner = march::march(&grid, &f);
        march::separate(&mut inner, &mut outer);
        loops.extend(outer.loops().into_iter().map(|p| (Level::Outer, p)));
        loops.extend(inner.loops().into_iter().map(|p| (Level::Inner, p)));
    } else {
        loops.extend(outer.loops().into_iter().map(|p| (Level::Outer, p)));
    }
    let params = prune::Params {
        zoom,
        h: plan.h,
        canvas: canvas_size,
    };
    let contours = prune::prune(loops, &params)
        .into_iter()
        .map(|(level, points)| {
            // Every vertex is on or between grid lines inside the canvas by construction; the
            // clamp only guards that promise.
            debug_assert!(
                points
                    .iter()
                    .all(|p| p.clamp(DVec2::ZERO, canvas_size) == *p)
            );
            let points = points
                .into_iter()
                .map(|p| p.clamp(DVec2::ZERO, canvas_size))
                .collect();
            Contour { level, points }
        })
        .collect();
    Ok(Contours {
        shape,
        contours,
        grid_step,
    })
}
