//! The splat: the brush field sampled on the grid, one segment at a time over its own box.
//!
//! Inside a long stroke every sample lies in the boxes of dozens of overlapping segments, but
//! the contours need the field's exact value only near their levels. A sample whose field is
//! already [`SATURATION_STEPS`] steps (times the field's slope) above every level is skipped by
//! the segments after it: each of its grid neighbours is above the levels too, so it is neither
//! the end of a grid edge a contour crosses nor a corner of a saddle cell, and marching squares
//! gives the same loops whatever larger value it would have reached.

use std::ops::Range;

use glam::DVec2;

use super::grid::{Grid, MARGIN_STEPS, Seg};
use crate::stroke::segment_distance;

/// How far above the contour levels, in grid steps times the field's slope, a sample's value
/// stops mattering. One step is enough (its neighbours are one step away at most); two leave
/// room for rounding.
const SATURATION_STEPS: f64 = 2.0;

/// The field `fraction * r - d` (local pixels, positive inside) at every grid sample, row-major
/// (`iy * nx + ix`), for fraction 1 and, when `inner` is given, for that fraction too. Each
/// segment is evaluated only over its capsule's box expanded by [`MARGIN_STEPS`]; samples no
/// segment reaches keep `-inf` (their true field is below `-MARGIN_STEPS` steps). A sample
/// deep inside the stroke may hold less than its true value, but never less than the
/// saturation level (see the module doc).
pub(crate) fn splat(grid: &Grid, segs: &[Seg], inner: Option<f64>) -> (Vec<f64>, Option<Vec<f64>>) {
    let (nx, ny) = (grid.x.len(), grid.y.len());
    let mut outer = vec![f64::NEG_INFINITY; nx * ny];
    let mut inner_field = inner.map(|_| vec![f64::NEG_INFINITY; nx * ny]);
    let fi = inner.unwrap_or(1.0);
    let saturated = SATURATION_STEPS * grid.h * slope(segs);
    for s in segs {
        let (xs, ys) = segment_box(grid, s);
        if xs.is_empty() {
            continue;
        }
        for iy in ys {
            let qy = grid.y.q[iy];
            let row = iy * nx;
            let at =
                |ix: usize| segment_distance(DVec2::new(grid.x.q[ix], qy), s.a, s.b, s.ra, s.rb);
            match inner_field.as_mut() {
                None => {
                    for ix in xs.clone() {
                        let o = &mut outer[row + ix];
                        if *o < saturated {
                            let (d, r) = at(ix);
                            *o = o.max(r - d);
                        }
                    }
                }
                // The inner field is below the outer one everywhere (`fi <= 1`): once it is
                // saturated, so is the outer.
                Some(f) => {
                    for ix in xs.clone() {
                        let v = &mut f[row + ix];
                        if *v < saturated {
                            let (d, r) = at(ix);
                            *v = v.max(fi * r - d);
                            let o = &mut outer[row + ix];
                            *o = o.max(r - d);
                        }
                    }
                }
            }
        }
    }
    (outer, inner_field)
}

/// The grid columns and rows of a segment's capsule's box, expanded by [`MARGIN_STEPS`].
fn segment_box(grid: &Grid, s: &Seg) -> (Range<usize>, Range<usize>) {
    let reach = s.ra.max(s.rb) + MARGIN_STEPS * grid.h;
    let xs = grid
        .x
        .range(s.a.x.min(s.b.x) - reach, s.a.x.max(s.b.x) + reach);
    let ys = grid
        .y
        .range(s.a.y.min(s.b.y) - reach, s.a.y.max(s.b.y) + reach);
    (xs, ys)
}

/// A bound on how fast the field changes per local pixel: the distance changes by at most 1,
/// and the radius along a segment by `|r_b - r_a| / length` (the nearest point moves along the
/// segment at most as fast as `p` does, divided by the length). Infinite for a segment too
/// short to bound, which turns saturation off.
fn slope(segs: &[Seg]) -> f64 {
    segs.iter()
        .map(|s| {
            let dr = (s.rb - s.ra).abs();
            if dr == 0.0 {
                1.0
            } else {
                1.0 + dr / (s.b - s.a).length()
            }
        })
        .fold(1.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::StrokeGen;
    use crate::vectorize::grid;
    use crate::vectorize::march;

    /// The splat without saturation: every segment over its whole box.
    fn reference(grid: &Grid, segs: &[Seg], inner: Option<f64>) -> (Vec<f64>, Option<Vec<f64>>) {
        let nx = grid.x.len();
        let mut outer = vec![f64::NEG_INFINITY; nx * grid.y.len()];
        let mut inner_field = inner.map(|_| outer.clone());
        for s in segs {
            let (xs, ys) = segment_box(grid, s);
            for iy in ys {
                for ix in xs.clone() {
                    let p = DVec2::new(grid.x.q[ix], grid.y.q[iy]);
                    let (d, r) = segment_distance(p, s.a, s.b, s.ra, s.rb);
                    let o = &mut outer[iy * nx + ix];
                    *o = o.max(r - d);
                    if let (Some(f), Some(fi)) = (inner_field.as_mut(), inner) {
                        let v = &mut f[iy * nx + ix];
                        *v = v.max(fi * r - d);
                    }
                }
            }
        }
        (outer, inner_field)
    }

    /// Saturation changes no loop: long strokes at full pressure and short ones with varying
    /// pressure, hard and soft, give the same marched loops as the full splat, and every value
    /// that differs is saturated in both.
    #[test]
    fn saturation_gives_the_loops_of_the_full_splat() {
        let mut strokes = StrokeGen::new(11, 400.0);
        let mut skipped = 0;
        for i in 0..24 {
            let zooms = crate::testing::Zooms::One;
            let stroke = if i % 2 == 0 {
                strokes.long(zooms)
            } else {
                strokes.short(zooms)
            };
            let plan = grid::plan(&stroke, DVec2::splat(400.0));
            let Some(g) = plan.grid else { continue };
            let inner = (i % 4 < 2).then_some(0.4);
            let (o, f) = splat(&g, &plan.segs, inner);
            let (ro, rf) = reference(&g, &plan.segs, inner);
            let cap = SATURATION_STEPS * g.h * slope(&plan.segs);
            for (field, full) in [(&o, &ro)].into_iter().chain(f.iter().zip(rf.iter())) {
                for (v, w) in field.iter().zip(full) {
                    skipped += usize::from(v != w);
                    assert!(
                        v == w || (*v >= cap && *w >= cap),
                        "stroke {i}: {v} against {w}"
                    );
                }
                assert_eq!(
                    march::march(&g, field).loops(),
                    march::march(&g, full).loops(),
                    "stroke {i}"
                );
            }
        }
        assert!(
            skipped > 10_000,
            "saturation skipped only {skipped} samples"
        );
    }
}
