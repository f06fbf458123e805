//! Marching squares on the zero level of a sampled field, with the canvas clip built in.
//!
//! The grid is surrounded by a ring of virtual samples at `-inf` that lie *on* the outermost
//! lines. Where the raster box is clipped by the canvas, the outermost lines are the canvas
//! border itself, so an inside border sample next to the ring gives a crossing with parameter
//! `v / (v + inf) = 0`: exactly at the sample, on the border. The contour therefore runs along
//! the border through the border samples, and the border (not the field) places those vertices.
//! Everywhere else a crossing is linearly interpolated along its grid edge and then forced
//! strictly inside the edge's open interval (in the f64 canvas coordinates it is delivered in),
//! so that no two crossings can coincide and a polygon built from them is simple by
//! construction: every segment stays within its cell, cells meet only at edges, and each edge
//! carries at most one crossing per field.

use glam::DVec2;

use super::grid::{Axis, Grid};

/// A grid edge: horizontal `(col, row)-(col + 1, row)` or vertical `(col, row)-(col, row + 1)`;
/// indices may be `-1` or `n` for the virtual ring.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) struct EdgeKey {
    horizontal: bool,
    col: i32,
    row: i32,
}

/// Along-edge data of a crossing on a real (not ring) edge: the canvas coordinates of the inside
/// and outside end along the varying axis, and whether that axis is x.
#[derive(Clone, Copy, Debug)]
struct Span {
    g_in: f64,
    g_out: f64,
    along_x: bool,
}

/// The crossings of one field and the contour segments between them: `next[v]` is the vertex
/// after `v` with the inside on the left.
pub(crate) struct Crossings {
    pos: Vec<DVec2>,
    span: Vec<Option<Span>>,
    next: Vec<u32>,
    edge: Vec<EdgeKey>,
}

const NONE: u32 = u32::MAX;
/// A crossing stays at least this fraction of its edge away from both ends (a millionth of a
/// step moves nothing visible, and keeps vertices from sitting a subnormal away from a grid
/// line, where orientation tests underflow).
const EDGE_MARGIN: f64 = 1e-6;

/// `x` moved strictly inside the open interval between `a` and `b`.
fn strictly_between(x: f64, a: f64, b: f64) -> f64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    if x <= lo {
        lo.next_up()
    } else if x >= hi {
        hi.next_down()
    } else {
        x
    }
}

/// Position of the crossing between line `i_in` (inside, value `v_in > 0`) and `i_out` along
/// `axis`, and its span when the edge is real.
fn along(axis: &Axis, i_in: i32, i_out: i32, v_in: f64, v_out: f64) -> (f64, Option<(f64, f64)>) {
    let g_in = axis.g[i_in as usize];
    if i_out < 0 || i_out as usize >= axis.len() {
        return (g_in, None); // the virtual ring: exactly at the (border) sample
    }
    let g_out = axis.g[i_out as usize];
    let s = v_in / (v_in - v_out);
    let s = if s.is_finite() {
        s.clamp(EDGE_MARGIN, 1.0 - EDGE_MARGIN)
    } else {
        EDGE_MARGIN
    };
    let x = g_in + s * (g_out - g_in);
    (strictly_between(x, g_in, g_out), Some((g_in, g_out)))
}

impl Crossings {
    /// Adds the crossing on `key`, whose ends have values `v0` (the lower-index end) and `v1`.
    fn vertex(&mut self, grid: &Grid, key: EdgeKey, v0: f64, v1: f64) -> u32 {
        let (c, r) = (key.col, key.row);
        let (p, span) = if key.horizontal {
            let (i_in, i_out, v_in, v_out) = if v0 > 0.0 {
                (c, c + 1, v0, v1)
            } else {
                (c + 1, c, v1, v0)
            };
            let (x, span) = along(&grid.x, i_in, i_out, v_in, v_out);
            let s = span.map(|(g_in, g_out)| Span {
                g_in,
                g_out,
                along_x: true,
            });
            (DVec2::new(x, grid.y.g[r as usize]), s)
        } else {
            let (i_in, i_out, v_in, v_out) = if v0 > 0.0 {
                (r, r + 1, v0, v1)
            } else {
                (r + 1, r, v1, v0)
            };
            let (y, span) = along(&grid.y, i_in, i_out, v_in, v_out);
            let s = span.map(|(g_in, g_out)| Span {
                g_in,
                g_out,
                along_x: false,
            });
            (DVec2::new(grid.x.g[c as usize], y), s)
        };
        let id = self.pos.len() as u32;
        self.pos.push(p);
        self.span.push(span);
        self.next.push(NONE);
        self.edge.push(key);
        id
    }

    /// Closed loops of canvas points, consecutive duplicates removed, at least 3 points each.
    pub fn loops(&self) -> Vec<Vec<DVec2>> {
        let n = self.pos.len();
        let mut seen = vec![false; n];
        let mut out = Vec::new();
        for start in 0..n {
            if seen[start] {
                continue;
            }
            let mut pts: Vec<DVec2> = Vec::new();
            let mut v = start;
            let mut closed = false;
            while !seen[v] {
                seen[v] = true;
                let p = self.pos[v];
                if pts.last() != Some(&p) {
                    pts.push(p);
                }
                let nv = self.next[v];
                if nv == NONE {
                    break;
                }
                v = nv as usize;
                closed = v == start;
            }
            debug_assert!(closed, "marching squares produced an open contour");
            while pts.len() > 1 && pts.first() == pts.last() {
                pts.pop();
            }
            if closed && pts.len() >= 3 {
                out.push(pts);
            }
        }
        out
    }
}

/// Marching squares over the zero level of `f` (row-major on `grid`, positive inside). Saddles
/// are resolved by the cell-centre average: positive joins the two inside corners.
pub(crate) fn march(grid: &Grid, f: &[f64]) -> Crossings {
    let (nx, ny) = (grid.x.len(), grid.y.len());
    let mut out = Crossings {
        pos: Vec::new(),
        span: Vec::new(),
        next: Vec::new(),
        edge: Vec::new(),
    };
    // Rows padded with the virtual ring: index ix + 1.
    let padded = |iy: i32| -> Vec<f64> {
        let mut row = vec![f64::NEG_INFINITY; nx + 2];
        if iy >= 0 && (iy as usize) < ny {
            row[1..=nx].copy_from_slice(&f[iy as usize * nx..(iy as usize + 1) * nx]);
        }
        row
    };
    // Vertex ids of the current row's edges: bottom and top horizontal edges (index cx + 1) and
    // vertical edges (index col + 1).
    let mut bottom_ids = vec![NONE; nx + 2];
    let mut top_ids = vec![NONE; nx + 2];
    let mut side_ids = vec![NONE; nx + 2];
    let mut lo = padded(-1);
    let mut flags = vec![0u8; nx + 2];
    for cy in -1..ny as i32 {
        let hi = padded(cy + 1);
        std::mem::swap(&mut bottom_ids, &mut top_ids);
        top_ids.fill(NONE);
        side_ids.fill(NONE);
        // Bit 0: the sample below is inside, bit 1: the one above; a cell whose two columns have
        // equal flags of 0 or 3 has no crossing.
        for (m, (a, b)) in flags.iter_mut().zip(lo.iter().zip(&hi)) {
            *m = u8::from(*a > 0.0) | (u8::from(*b > 0.0) << 1);
        }
        for i in 0..=nx {
            if flags[i] == flags[i + 1] && (flags[i] == 0 || flags[i] == 3) {
                continue;
            }
            // Corners counter-clockwise (math orientation): a=(x0,y0) b=(x1,y0) c=(x1,y1) d=(x0,y1).
            let v = [lo[i], lo[i + 1], hi[i + 1], hi[i]];
            let inside = v.map(|x| x > 0.0);
            let cx = i as i32 - 1;
            let saddle = inside[0] == inside[2] && inside[1] == inside[3];
            let joined = saddle && (v[0] + v[1] + v[2] + v[3]) * 0.25 > 0.0;
            // Edge k runs from corner k to corner k+1 (counter-clockwise).
            let edge = |k: usize| match k {
                0 => EdgeKey {
                    horizontal: true,
                    col: cx,
                    row: cy,
                },
                1 => EdgeKey {
                    horizontal: false,
                    col: cx + 1,
                    row: cy,
                },
                2 => EdgeKey {
                    horizontal: true,
                    col: cx,
                    row: cy + 1,
                },
                _ => EdgeKey {
                    horizontal: false,
                    col: cx,
                    row: cy,
                },
            };
            let mut id = |out: &mut Crossings, k: usize| -> u32 {
                let slot = match k {
                    0 => &mut bottom_ids[i],
                    1 => &mut side_ids[i + 1],
                    2 => &mut top_ids[i],
                    _ => &mut side_ids[i],
                };
                if *slot == NONE {
                    // Values at the lower-index end first.
                    let (v0, v1) = match k {
                        0 => (v[0], v[1]),
                        1 => (v[1], v[2]),
                        2 => (v[3], v[2]),
                        _ => (v[0], v[3]),
                    };
                    *slot = out.vertex(grid, edge(k), v0, v1);
                }
                *slot
            };
            for k in 0..4 {
                // A segment starts on each edge that leaves the inside (counter-clockwise) and ends
                // on the next edge that enters it: going backwards around the cell cuts off an
                // inside corner, going forwards (joined saddle) cuts off an outside corner.
                if !inside[k] || inside[(k + 1) % 4] {
                    continue;
                }
                let to = if saddle {
                    if joined { (k + 1) % 4 } else { (k + 3) % 4 }
                } else {
                    (1..4)
                        .map(|d| (k + d) % 4)
                        .find(|&e| !inside[e] && inside[(e + 1) % 4])
                        .unwrap()
                };
                let a = id(&mut out, k);
                let b = id(&mut out, to);
                debug_assert_eq!(out.next[a as usize], NONE);
                out.next[a as usize] = b;
            }
        }
        lo = hi;
    }
    out
}

/// Makes every inner-field crossing lie strictly closer to the inside end of its edge than the
/// outer-field crossing on the same edge, in the delivered f64 coordinates, so that the inner
/// and outer contours cannot touch (exactly, the inner crossing is always the closer one).
pub(crate) fn separate(inner: &mut Crossings, outer: &mut Crossings) {
    let sorted = |c: &Crossings| {
        let mut ids: Vec<usize> = (0..c.edge.len()).collect();
        ids.sort_unstable_by_key(|&v| c.edge[v]);
        ids
    };
    let (ins, outs) = (sorted(inner), sorted(outer));
    let mut pairs = Vec::new();
    let mut o = 0;
    for &vi in &ins {
        while o < outs.len() && outer.edge[outs[o]] < inner.edge[vi] {
            o += 1;
        }
        if o < outs.len() && outer.edge[outs[o]] == inner.edge[vi] {
            pairs.push((vi, outs[o]));
        }
    }
    for (vi, vo) in pairs {
        let Some(span) = inner.span[vi] else { continue };
        let coord = |p: DVec2| if span.along_x { p.x } else { p.y };
        let (ci, co) = (coord(inner.pos[vi]), coord(outer.pos[vo]));
        let up = span.g_out > span.g_in;
        let toward_in = |x: f64| if up { x.next_down() } else { x.next_up() };
        let toward_out = |x: f64| if up { x.next_up() } else { x.next_down() };
        let before = |a: f64, b: f64| if up { a < b } else { a > b };
        if before(ci, co) {
            continue;
        }
        let mut ni = toward_in(co);
        let mut no = co;
        if !before(span.g_in, ni) {
            ni = toward_out(span.g_in);
            no = toward_out(ni);
        }
        let set = |p: &mut DVec2, x: f64| if span.along_x { p.x = x } else { p.y = x };
        set(&mut inner.pos[vi], ni);
        set(&mut outer.pos[vo], no);
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngSeed};

    use super::*;
    use crate::vectorize::tests::check_geometry;
    use crate::vectorize::{Contour, Contours, Level, Shape};

    fn grid(n: usize) -> Grid {
        let axis = Axis {
            q: (0..n).map(|i| i as f64).collect(),
            g: (0..n).map(|i| i as f64).collect(),
        };
        Grid {
            h: 1.0,
            x: axis.clone(),
            y: axis,
        }
    }

    fn signed_area(p: &[DVec2]) -> f64 {
        (0..p.len())
            .map(|i| p[i].perp_dot(p[(i + 1) % p.len()]))
            .sum::<f64>()
            * 0.5
    }

    #[test]
    fn single_sample_gives_a_counter_clockwise_diamond() {
        let g = grid(3);
        let mut f = vec![-1.0; 9];
        f[4] = 1.0;
        let loops = march(&g, &f).loops();
        assert_eq!(loops.len(), 1);
        assert_eq!(loops[0].len(), 4);
        assert!((signed_area(&loops[0]) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn ring_gives_outer_and_hole() {
        let g = grid(5);
        let mut f = vec![-1.0; 25];
        for iy in 1..4 {
            for ix in 1..4 {
                f[iy * 5 + ix] = 1.0;
            }
        }
        f[12] = -1.0;
        let mut loops = march(&g, &f).loops();
        loops.sort_by(|a, b| signed_area(b).total_cmp(&signed_area(a)));
        assert_eq!(loops.len(), 2);
        assert!(signed_area(&loops[0]) > 0.0 && signed_area(&loops[1]) < 0.0);
        assert!((signed_area(&loops[1]) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn saddles_follow_the_centre_average() {
        let g = grid(4);
        let mut f = vec![-1.0; 16];
        // Cell (1,1): corners (1,1) and (2,2) inside.
        f[5] = 1.0;
        f[10] = 1.0;
        assert_eq!(march(&g, &f).loops().len(), 2);
        f[5] = 3.0;
        f[10] = 3.0;
        assert_eq!(march(&g, &f).loops().len(), 1);
    }

    #[test]
    fn inside_samples_on_the_outermost_lines_close_along_them() {
        let g = grid(2);
        let f = vec![1.0; 4];
        let loops = march(&g, &f).loops();
        assert_eq!(loops.len(), 1);
        let mut pts = loops[0].clone();
        pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
        assert_eq!(
            pts,
            vec![
                DVec2::new(0.0, 0.0),
                DVec2::new(0.0, 1.0),
                DVec2::new(1.0, 0.0),
                DVec2::new(1.0, 1.0)
            ]
        );
        assert!((signed_area(&loops[0]) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn separate_splits_coincident_crossings() {
        let g = grid(2);
        // Both fields cross the edge (0,0)-(1,0) at x = 0.5 in f64.
        let outer_f = vec![1.0, -1.0, 1.0, -1.0];
        let inner_f = vec![1.0, -1.0 - 1e-17, 1.0, -1.0 - 1e-17];
        let (mut o, mut i) = (march(&g, &outer_f), march(&g, &inner_f));
        let key = EdgeKey {
            horizontal: true,
            col: 0,
            row: 0,
        };
        let at = |c: &Crossings| c.edge.iter().position(|e| *e == key).unwrap();
        let (vo, vi) = (at(&o), at(&i));
        assert_eq!(o.pos[vo], i.pos[vi]);
        separate(&mut i, &mut o);
        assert!(i.pos[vi].x < o.pos[vo].x && i.pos[vi].x > 0.0);
        // At the end of the edge there is no room before the outer crossing: both move.
        let outer_f = vec![1.0, -1e-300, 1.0, -1e-300];
        let (mut o, mut i) = (march(&g, &outer_f), march(&g, &outer_f));
        separate(&mut i, &mut o);
        let (vo, vi) = (at(&o), at(&i));
        assert!(
            i.pos[vi].x < o.pos[vo].x && o.pos[vo].x < 1.0,
            "{} {}",
            i.pos[vi],
            o.pos[vo]
        );
    }

    /// The loops as pruning receives them: those of zero area (a lone inside sample on a border
    /// line gives a spike along it) are dropped there.
    fn loops_as_contours(outer: &Crossings, inner: Option<&Crossings>) -> Contours {
        let of = |c: &Crossings, level| {
            c.loops()
                .into_iter()
                .filter(|p| crate::vectorize::prune::signed_area(p, 1.0) != 0.0)
                .map(move |points| Contour { level, points })
        };
        let mut contours: Vec<Contour> = of(outer, Level::Outer).collect();
        if let Some(i) = inner {
            contours.extend(of(i, Level::Inner));
        }
        Contours {
            shape: Shape::Hard,
            contours,
            grid_step: 1.0,
        }
    }

    /// Small fields of few distinct values (exact zeros, ties, `-inf` where no segment reached)
    /// on grids whose last lines are the canvas border, either a unit grid from 0 or lines 8 ulps
    /// apart ending at 1000 (a grid at zoom 10^12): the dense loops of one field, and of an outer
    /// field with a strictly smaller inner one, are simple and never meet (except inner and outer
    /// along the border), and the outer area is not negative.
    fn fields() -> impl Strategy<Value = (usize, usize, Vec<f64>, Vec<f64>, bool)> {
        let v = prop_oneof![
            Just(f64::NEG_INFINITY),
            Just(-2.0),
            Just(-1.0),
            Just(0.0),
            Just(1.0),
            Just(2.0),
            Just(3.0)
        ];
        let drop = prop_oneof![Just(1e-9), Just(0.5), Just(1.0), Just(2.5)];
        (
            2usize..9,
            2usize..9,
            proptest::collection::vec(v, 64),
            proptest::collection::vec(drop, 64),
            any::<bool>(),
        )
    }

    proptest! {
        #![proptest_config(Config {
            cases: 256,
            rng_seed: RngSeed::Fixed(0x3a2c_4e55),
            failure_persistence: None,
            ..Config::default()
        })]

        #[test]
        fn dense_loops_are_simple_and_apart((nx, ny, vals, drops, fine) in fields()) {
            let step = 8.0 * (1000.0f64.next_up() - 1000.0);
            let line = |i: usize, n: usize| if fine { 1000.0 - (n - 1 - i) as f64 * step } else { i as f64 };
            let axis = |n: usize| Axis { q: (0..n).map(|i| i as f64).collect(), g: (0..n).map(|i| line(i, n)).collect() };
            let g = Grid { h: 1.0, x: axis(nx), y: axis(ny) };
            let mut outer_f: Vec<f64> = vals[..nx * ny].to_vec();
            if fine {
                // The first lines are not on the canvas border there: nothing inside on them.
                for (k, v) in outer_f.iter_mut().enumerate() {
                    if k % nx == 0 || k < nx {
                        *v = v.min(-1.0);
                    }
                }
            }
            let inner_f: Vec<f64> = outer_f.iter().zip(&drops).map(|(v, d)| v - d).collect();
            let canvas = if fine {
                glam::DVec2::new(1000.0, 1000.0)
            } else {
                glam::DVec2::new((nx - 1) as f64, (ny - 1) as f64)
            };
            let mut o = march(&g, &outer_f);
            let alone = loops_as_contours(&o, None);
            prop_assert!(check_geometry(&alone, canvas).is_ok(), "{:?}", check_geometry(&alone, canvas));
            let inside = outer_f.iter().filter(|v| **v > 0.0).count();
            let area: f64 = alone.contours.iter().map(|c| crate::vectorize::prune::signed_area(&c.points, 1.0)).sum();
            prop_assert!(inside > 0 || alone.contours.is_empty());
            prop_assert!(area >= 0.0);
            let mut i = march(&g, &inner_f);
            separate(&mut i, &mut o);
            let both = loops_as_contours(&o, Some(&i));
            prop_assert!(check_geometry(&both, canvas).is_ok(), "{:?}", check_geometry(&both, canvas));
        }
    }
}
