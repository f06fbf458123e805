//! Colour arcs (paper 3.3), keyed by the boundary edge each arc starts at.
//!
//! Around a point, its incident boundary edges cut the full turn into sectors. The paper stores
//! each arc as (start direction, end direction, colour) with the rule that arcs are disjoint, cover
//! 2 pi and start and end on boundary edges. We store the same information without angles: one
//! colour per incident boundary edge, for the sector that starts at that edge and turns
//! counter-clockwise (in (x, y) coordinates) to the next boundary edge. A point with no incident
//! boundary has a single arc covering everything (key `None`).
//!
//! Keying by edge makes the three conditions hold by construction and stays exact at any zoom,
//! where an angle near a boundary direction could not be told apart from it in f64. When a
//! boundary edge `a-b` is split at a new point `x`, the arc keyed `b` at `a` becomes keyed `x`;
//! compositing recomputes the arcs of every point whose boundary edges changed.
//!
//! ```text
//!            b                 arcs of p:
//!            |  sector keyed b  (b -> ccw -> c)  colour 1
//!     c -----p                  (c -> ccw -> d)  colour 2
//!             \                 (d -> ccw -> b)  colour 3
//!              d
//! ```

use std::sync::Arc;

use glam::DVec2;
use serde::{Deserialize, Serialize};

use super::ids::PointId;
use crate::color::Rgba;

/// Most boundary edges (so colour arcs) one point may have. Paintings come nowhere near it (the
/// 1000-stroke benchmark's points have at most 4), and the bound keeps every per-corner choice
/// of an arc, which scans its point's boundary edges, cheap on any file: without it a crafted
/// file could give one point 100,000 of them and a fan of as many triangles (10^10 steps to load).
pub const MAX_ARCS: usize = 256;

/// The colour arcs of one point: `(key, colour)` pairs, at most one per key. Shared, not
/// copied, when cloned: a snapshot's map, the delta recorded for it and a loaded file's delta
/// hold the same list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ColorArcs(pub Arc<[(Option<PointId>, Rgba)]>);

impl ColorArcs {
    pub fn new(arcs: Vec<(Option<PointId>, Rgba)>) -> ColorArcs {
        ColorArcs(arcs.into())
    }

    /// One arc covering the full turn.
    pub fn single(color: Rgba) -> ColorArcs {
        ColorArcs::new(vec![(None, color)])
    }

    /// The colour of the sector keyed `key`. A missing key cannot happen in a checked canvas;
    /// it resolves to transparent rather than panicking.
    pub fn color(&self, key: Option<PointId>) -> Rgba {
        self.0
            .iter()
            .find(|(k, _)| *k == key)
            .map(|&(_, c)| c)
            .unwrap_or(Rgba::TRANSPARENT)
    }

    /// The colour of every arc, when they all have the same one (bit for bit). Then a corner's
    /// colour needs no choice of arc: most points are on no boundary (one arc), and at most of
    /// the rest only the gradient changes across the boundary (a soft stroke's level lines):
    /// 72% of the corners at boundary points in the 1000-stroke benchmark.
    pub fn uniform(&self) -> Option<Rgba> {
        let ((_, first), rest) = self.0.split_first()?;
        let bits = |c: &Rgba| c.0.map(f32::to_bits);
        rest.iter()
            .all(|(_, c)| bits(c) == bits(first))
            .then_some(*first)
    }

    /// The keys, i.e. the neighbours across this point's boundary edges.
    pub fn keys(&self) -> impl Iterator<Item = Option<PointId>> + '_ {
        self.0.iter().map(|(k, _)| *k)
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// The paper's rule for the arc that holds a triangle corner at `p` whose edges leave towards
/// `next` and then, counter-clockwise, towards the third corner: the arc containing the
/// triangle's sector starts at the boundary edge nearest clockwise of the edge `p -> next`, or
/// at that edge itself when it is a boundary. `None` when `p` has no boundary edge (one arc).
///
/// Every comparison is Shewchuk's exact orientation predicate on the points themselves (no
/// angle, no direction vector rounded into existence), so a sliver a few ulps wide, whose two
/// edges at `p` agree to the last bit of a naive cross product, still resolves to the right arc
/// (soak SEED=2 and SEED=7 found such slivers at thin soft tips).
pub(crate) fn arc_key_of_corner(
    p: DVec2,
    next: DVec2,
    boundaries: impl Iterator<Item = (PointId, DVec2)>,
) -> Option<PointId> {
    let orient = |a: DVec2, b: DVec2, c: DVec2| {
        let k = |q: DVec2| robust::Coord { x: q.x, y: q.y };
        robust::orient2d(k(a), k(b), k(c))
    };
    // Where `q` lies, turning clockwise from the ray p -> next: 0 on the ray, 1 within the
    // half-turn to the right, 2 straight behind, 3 within the half-turn to the left.
    let class = |q: DVec2| {
        let o = orient(p, next, q);
        if o < 0.0 {
            1
        } else if o > 0.0 {
            3
        } else if (q - p).dot(next - p) > 0.0 {
            0
        } else {
            2
        }
    };
    let mut best: Option<(u8, DVec2, PointId)> = None;
    for (b, q) in boundaries {
        let c = class(q);
        let better = match best {
            None => true,
            Some((bc, bq, bb)) => {
                c < bc
                    || (c == bc
                        && match c {
                            // Within one open half-turn: nearer clockwise means `bq` is
                            // clockwise of `q`.
                            1 | 3 => {
                                let o = orient(p, q, bq);
                                o < 0.0 || (o == 0.0 && b < bb)
                            }
                            _ => b < bb,
                        })
            }
        };
        if better {
            best = Some((c, q, b));
        }
    }
    best.map(|(_, _, b)| b)
}

/// Two of `p`'s boundary neighbours in exactly the same direction from it (the arc between
/// them would be empty), if any. Exact, like every arc decision: the orientation predicate and
/// coordinate comparisons. A handful are compared pairwise; more (a point that a crafted file
/// gives thousands of boundary edges) are sorted by angle first, so that the test costs
/// O(n log n) and not O(n^2).
pub(crate) fn same_direction(p: DVec2, around: &[(PointId, DVec2)]) -> Option<(PointId, PointId)> {
    let orient = |a: DVec2, b: DVec2| super::triangulation::orientation([p, a, b]);
    let same = |a: DVec2, b: DVec2| orient(a, b) == 0.0 && (a - p).dot(b - p) > 0.0;
    if around.len() <= 8 {
        return around.iter().enumerate().find_map(|(i, &(a, qa))| {
            around[i + 1..]
                .iter()
                .find(|&&(_, qb)| same(qa, qb))
                .map(|&(b, _)| (a, b))
        });
    }
    // A total order: at `p` itself first, then the half-turn from +x (inclusive) to -x, then
    // the other; within a half-turn, counter-clockwise by the orientation predicate.
    let half = |q: DVec2| match q {
        q if q == p => 0,
        q if q.y > p.y || (q.y == p.y && q.x > p.x) => 1,
        _ => 2,
    };
    let mut sorted = around.to_vec();
    sorted.sort_unstable_by(|&(_, a), &(_, b)| {
        half(a).cmp(&half(b)).then_with(|| {
            let o = orient(a, b);
            if o > 0.0 {
                std::cmp::Ordering::Less
            } else if o < 0.0 {
                std::cmp::Ordering::Greater
            } else {
                std::cmp::Ordering::Equal
            }
        })
    });
    sorted
        .windows(2)
        .find(|w| same(w[0].1, w[1].1))
        .map(|w| (w[0].0, w[1].0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(p: (f64, f64), next: (f64, f64), around: &[(u32, (f64, f64))]) -> Option<u32> {
        arc_key_of_corner(
            DVec2::new(p.0, p.1),
            DVec2::new(next.0, next.1),
            around
                .iter()
                .map(|&(b, q)| (PointId(b), DVec2::new(q.0, q.1))),
        )
        .map(|k| k.0)
    }

    /// `same_direction` on neighbours given by bare ids.
    fn same(p: DVec2, around: &[(u32, DVec2)]) -> Option<(u32, u32)> {
        let around: Vec<_> = around.iter().map(|&(b, q)| (PointId(b), q)).collect();
        same_direction(p, &around).map(|(a, b)| (a.0, b.0))
    }

    #[test]
    fn nearest_clockwise_boundary_starts_the_arc() {
        // Boundaries to the east (1), north (2) and south-west (3) of the origin.
        let around = [(1, (1.0, 0.0)), (2, (0.0, 1.0)), (3, (-1.0, -1.0))];
        // A corner whose first edge points north-east: the nearest clockwise boundary is east.
        assert_eq!(key((0.0, 0.0), (1.0, 1.0), &around), Some(1));
        // First edge west: clockwise of it come north-west... north (2).
        assert_eq!(key((0.0, 0.0), (-1.0, 0.2), &around), Some(2));
        // First edge south: clockwise of it comes south-west (3).
        assert_eq!(key((0.0, 0.0), (0.0, -1.0), &around), Some(3));
        // First edge along a boundary: that boundary.
        assert_eq!(key((0.0, 0.0), (0.0, 2.0), &around), Some(2));
        // No boundary: the single arc.
        assert_eq!(key((0.0, 0.0), (1.0, 0.0), &[]), None);
    }

    #[test]
    fn arcs_of_one_colour_are_uniform_bit_for_bit() {
        let red = Rgba::new(1.0, 0.0, 0.0, 1.0);
        let arcs = |cs: &[Rgba]| {
            ColorArcs::new(
                cs.iter()
                    .enumerate()
                    .map(|(i, &c)| (Some(PointId(i as u32)), c))
                    .collect(),
            )
        };
        assert_eq!(ColorArcs::single(red).uniform(), Some(red));
        assert_eq!(arcs(&[red, red, red]).uniform(), Some(red));
        assert_eq!(arcs(&[red, Rgba::WHITE]).uniform(), None);
        // Equal as numbers but not as bits: a choice of arc would tell them apart.
        let zero = Rgba::new(0.0, 0.0, 0.0, 1.0);
        let negative_zero = Rgba::new(-0.0, 0.0, 0.0, 1.0);
        assert_eq!(zero, negative_zero);
        assert_eq!(arcs(&[zero, negative_zero]).uniform(), None);
        assert_eq!(ColorArcs::new(Vec::new()).uniform(), None);
    }

    #[test]
    fn a_sliver_between_parallel_boundaries_resolves_exactly() {
        // Soak SEED=7: point 181 with boundary edges to 180 and 182, and a triangle
        // [190, 180, 181] whose corner at 181 is 1.4e-16 wide; its first edge (181 -> 190)
        // is not a boundary and lies just clockwise of 181 -> 180, so the arc is 182's.
        let p181 = (146.41972069222254, 31.63867561594615);
        let p180 = (143.8061220215274, 31.479774728395967);
        let p190 = (144.2214369690399, 31.50502493781509);
        let p182 = (148.0, 31.8);
        assert_eq!(key(p181, p190, &[(180, p180), (182, p182)]), Some(182));
        assert_eq!(key(p181, p180, &[(180, p180), (182, p182)]), Some(180));
    }

    #[test]
    fn same_directions_are_found_among_many_neighbours_as_among_few() {
        let p = DVec2::new(0.5, -0.25);
        // 64 directions round the point, at two distances each but never the same direction:
        // none found; then one more exactly on a direction already there (twice as far).
        let mut around: Vec<(u32, DVec2)> = (0..64u32)
            .map(|i| {
                let t = f64::from(i) * std::f64::consts::TAU / 64.0;
                let r = if i % 2 == 0 { 1.0 } else { 3.0 };
                (i, p + DVec2::new(t.cos(), t.sin()) * r)
            })
            .collect();
        // Axis directions exactly, where the half-turns meet.
        around.extend([(100, p + DVec2::X * 7.0), (101, p - DVec2::X * 0.5)]);
        around.retain(|&(i, _)| i != 0 && i != 32);
        assert_eq!(same(p, &around), None);
        for (extra, twin) in [(200, 100), (201, 101), (202, 5)] {
            let q = around.iter().find(|a| a.0 == twin).unwrap().1;
            let mut with = around.clone();
            with.push((extra, p + (q - p) * 2.0));
            let found = same(p, &with).map(|(a, b)| (a.min(b), a.max(b)));
            if twin == 5 {
                // Not exactly on the ray in floating point: whatever is found must be exact.
                if let Some((a, b)) = found {
                    let at = |i| with.iter().find(|x| x.0 == i).unwrap().1;
                    assert_eq!(
                        super::super::triangulation::orientation([p, at(a), at(b)]),
                        0.0
                    );
                }
            } else {
                assert_eq!(found, Some((twin, extra)));
            }
            // The pairwise test on the same neighbours agrees.
            let pairwise = with.iter().enumerate().any(|(i, &(_, a))| {
                with[i + 1..].iter().any(|&(_, b)| {
                    super::super::triangulation::orientation([p, a, b]) == 0.0
                        && (a - p).dot(b - p) > 0.0
                })
            });
            assert_eq!(found.is_some(), pairwise);
        }
        // A neighbour at the point itself is no direction, and sorts consistently.
        let mut with = around.clone();
        with.extend([(300, p), (301, p)]);
        assert_eq!(same(p, &with), None);
    }
}
