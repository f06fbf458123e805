//! The splat: the brush field sampled on the grid, one segment at a time over its own box.

use glam::DVec2;

use super::grid::{Grid, MARGIN_STEPS, Seg};
use crate::stroke::segment_distance;

/// The field `fraction * r - d` (local pixels, positive inside) at every grid sample, row-major
/// (`iy * nx + ix`), for fraction 1 and, when `inner` is given, for that fraction too. Each
/// segment is evaluated only over its capsule's box expanded by [`MARGIN_STEPS`]; samples no
/// segment reaches keep `-inf` (their true field is below `-MARGIN_STEPS` steps).
pub(crate) fn splat(grid: &Grid, segs: &[Seg], inner: Option<f64>) -> (Vec<f64>, Option<Vec<f64>>) {
    let (nx, ny) = (grid.x.len(), grid.y.len());
    let mut outer = vec![f64::NEG_INFINITY; nx * ny];
    let mut inner_field = inner.map(|_| vec![f64::NEG_INFINITY; nx * ny]);
    let fi = inner.unwrap_or(1.0);
    for s in segs {
        let reach = s.ra.max(s.rb) + MARGIN_STEPS * grid.h;
        let xs = grid
            .x
            .range(s.a.x.min(s.b.x) - reach, s.a.x.max(s.b.x) + reach);
        let ys = grid
            .y
            .range(s.a.y.min(s.b.y) - reach, s.a.y.max(s.b.y) + reach);
        if xs.is_empty() {
            continue;
        }
        for iy in ys {
            let qy = grid.y.q[iy];
            let row = iy * nx;
            for ix in xs.clone() {
                let p = DVec2::new(grid.x.q[ix], qy);
                let (d, r) = segment_distance(p, s.a, s.b, s.ra, s.rb);
                let o = &mut outer[row + ix];
                *o = o.max(r - d);
                if let Some(f) = inner_field.as_mut() {
                    let v = &mut f[row + ix];
                    *v = v.max(fi * r - d);
                }
            }
        }
    }
    (outer, inner_field)
}
