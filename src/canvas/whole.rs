//! A snapshot stored whole (the root of a file, or a snapshot that is not a painting of its
//! parent): built and checked in one pass over flat arrays indexed by id, then written into the
//! persistent maps in key order.
//!
//! [`Canvas::apply_delta`] checks a delta locally, against a parent that satisfies every
//! invariant. A snapshot stored whole has no such parent, so [`build`] checks every invariant of
//! [`super::check`] itself, each in O(1) per item (O(boundary edges) per corner): one hash map
//! pairs the directed edges, and the rest is arrays. For the 1000-stroke benchmark's last
//! snapshot (305,258 points, 610,194 triangles) that is 0.32-0.35 s, where applying the snapshot
//! as a delta from nothing and then running `check` took 1.1-1.2 s.
//!
//! The tiling is checked without a sweep, by a degree argument. Every triangle is positively
//! oriented (exactly), and no directed edge occurs twice. Pair each directed edge with its
//! reverse where that exists: those are the neighbours. The boundary of the sum of all
//! triangles is then the sum of the unpaired edges, so if every unpaired edge lies on the
//! canvas border, that boundary is the border traversed some number `k` of times, and every
//! point inside the canvas off the edges is covered by exactly `k` triangles (its winding
//! number). `k` is the number of unpaired edges leaving the corner `(0, 0)` along the bottom
//! side (a positive triangle's edge on that side runs in +x), which must be 1: the triangles
//! tile the canvas, with no gap, no overlap, and no two points at one position (both would be
//! corners, and their fans would cover that position twice). The triangle areas must also sum
//! to the canvas area, as `check` requires.

use glam::DVec2;

use super::arcs::{MAX_ARCS, arc_key_of_corner};
use super::check::{self, check_point_arcs, on_border, position, positive};
use super::hashing::FastMap;
use super::ids::{PointId, TriId};
use super::mesh::{Mesh, Tri, indexed, link_among, morton};
use super::{Canvas, CheckError, ColorArcs, Dense, Edge, EdgeSet, MAX_CANVAS_SIZE, SnapshotDelta};
use crate::color::Rgba;

/// The canvas `d` describes as a delta from nothing ([`Canvas::to_whole`]), with every invariant
/// checked (see the module docs). Never panics.
pub(crate) fn build(
    size: DVec2,
    background: Rgba,
    d: &SnapshotDelta,
) -> Result<Canvas, CheckError> {
    let ok = |v: f64| v.is_finite() && v > 0.0 && v <= MAX_CANVAS_SIZE;
    if !ok(size.x) || !ok(size.y) || !background.is_valid() {
        return Err(CheckError::Canvas);
    }
    if !d.edges_removed.is_empty() || !d.tris_removed.is_empty() || !d.points_removed.is_empty() {
        return Err(CheckError::WholeRemoves);
    }
    let points = Points::new(d, size)?;
    let around = Around::new(&points, &d.edges_added)?;
    arcs(&points, &around, d)?;
    let (mut list, area) = triangles(&points, d)?;
    tiling(&points, &around, &mut list, area, size, d)?;
    let tris = coloured(&points, &around, list, d);
    entries(&points, &tris, d)?;
    let mut spatial_keys: Vec<(u128, PointId)> = d
        .points_added
        .iter()
        .filter(|p| indexed(p.0))
        .map(|&(v, p)| (morton(p, size), v))
        .collect();
    spatial_keys.sort_unstable();
    let mesh = Mesh::new(
        tris,
        d.vertex_tri.iter().copied().collect(),
        spatial_keys.into_iter().map(|k| (k, ())).collect(),
        d.next_tri,
    );
    let arcs: Dense<PointId, ColorArcs> = d.arcs_changed.iter().cloned().collect();
    Ok(Canvas {
        size,
        background,
        points: d.points_added.iter().copied().collect(),
        edges: EdgeSet::from_sorted(&d.edges_added),
        arcs,
        next_point: points.next_point,
        mesh,
        painted: Default::default(),
        simplify: true,
    })
}

/// The points: ids increasing below the next point id (0, 1, 2, ... unless points were
/// removed), finite and on the canvas. Everything else is indexed by a point's place in this
/// list, which is its id where there are no gaps.
struct Points<'a> {
    d: &'a SnapshotDelta,
    positions: Vec<DVec2>,
    next_point: PointId,
    /// Point id -> place, where the ids have gaps (empty otherwise).
    index: Option<FastMap<PointId, usize>>,
}

impl<'a> Points<'a> {
    fn new(d: &'a SnapshotDelta, size: DVec2) -> Result<Points<'a>, CheckError> {
        let n = d.points_added.len();
        if n >= u32::MAX as usize {
            return Err(CheckError::TooManyPoints);
        }
        let next_point = match (d.next_point, d.points_added.last()) {
            (Some(next), _) => next,
            (None, Some(&(last, _))) => PointId(last.0.saturating_add(1)),
            (None, None) => PointId(0),
        };
        check::strictly_increasing(d.points_added.iter().map(|p| u64::from(p.0.0)), "points")?;
        let mut positions = Vec::with_capacity(n);
        for &(id, p) in &d.points_added {
            if id >= next_point {
                return Err(CheckError::PointId {
                    id,
                    next: next_point,
                });
            }
            position(id, p, size)?;
            positions.push(p);
        }
        let gaps = d.points_added.last().is_some_and(|p| p.0.index() + 1 != n);
        let index = gaps.then(|| {
            d.points_added
                .iter()
                .enumerate()
                .map(|(i, p)| (p.0, i))
                .collect()
        });
        Ok(Points {
            d,
            positions,
            next_point,
            index,
        })
    }

    fn len(&self) -> usize {
        self.positions.len()
    }

    /// A point id's place in the list, if it is a point.
    fn ix(&self, v: PointId) -> Option<usize> {
        match &self.index {
            None => (v.index() < self.len()).then_some(v.index()),
            Some(index) => index.get(&v).copied(),
        }
    }

    /// The id of the point at place `i`.
    fn id_at(&self, i: usize) -> PointId {
        self.d.points_added[i].0
    }

    /// The position of point `v` (every id asked for is a point, checked before).
    fn pos(&self, v: PointId) -> DVec2 {
        self.positions[self.ix(v).unwrap_or(0)]
    }
}

/// Each point's boundary neighbours, from the boundary edges (strictly increasing, between
/// points), sorted: the edges come by lower end, then upper end.
struct Around {
    /// `list[at[i]..at[i + 1]]` are the neighbours of the point at place `i`.
    at: Vec<u32>,
    list: Vec<PointId>,
}

impl Around {
    fn new(points: &Points, edges: &[Edge]) -> Result<Around, CheckError> {
        let n = points.len();
        let mut degree = vec![0u32; n];
        let mut prev: Option<Edge> = None;
        for &e in edges {
            let (Some(a), Some(b)) = (points.ix(e.0), points.ix(e.1)) else {
                return Err(CheckError::BadEdge(e));
            };
            if e.0 >= e.1 || prev.is_some_and(|p| p >= e) {
                return Err(CheckError::BadEdge(e));
            }
            prev = Some(e);
            degree[a] += 1;
            degree[b] += 1;
        }
        if let Some(i) = degree.iter().position(|&k| k as usize > MAX_ARCS) {
            return Err(CheckError::TooManyArcs(points.id_at(i)));
        }
        // Offsets into the list grouped by point, from each point's count.
        let mut at = Vec::with_capacity(n + 1);
        at.push(0);
        for &k in &degree {
            at.push(at[at.len() - 1] + k);
        }
        let mut list = vec![PointId(0); 2 * edges.len()];
        let mut fill: Vec<u32> = at[..n].to_vec();
        for &(a, b) in edges {
            // Both are points (checked above).
            let (i, j) = (points.ix(a).unwrap_or(0), points.ix(b).unwrap_or(0));
            list[fill[i] as usize] = b;
            fill[i] += 1;
            list[fill[j] as usize] = a;
            fill[j] += 1;
        }
        Ok(Around { at, list })
    }

    /// The boundary neighbours (ids) of the point at place `i`.
    fn of(&self, i: usize) -> &[PointId] {
        &self.list[self.at[i] as usize..self.at[i + 1] as usize]
    }
}

/// Colour arcs: one list per point, keyed by its boundary neighbours, no empty arc.
fn arcs(points: &Points, around: &Around, d: &SnapshotDelta) -> Result<(), CheckError> {
    if d.arcs_changed.len() != points.len()
        || d.arcs_changed
            .iter()
            .enumerate()
            .any(|(i, a)| a.0 != points.id_at(i))
    {
        return Err(CheckError::ArcCount {
            points: points.len(),
            arcs: d.arcs_changed.len(),
        });
    }
    let (mut around_pos, mut keys) = (Vec::new(), Vec::new());
    for (i, (v, arcs)) in d.arcs_changed.iter().enumerate() {
        around_pos.clear();
        around_pos.extend(around.of(i).iter().map(|&b| (b, points.pos(b))));
        check_point_arcs(*v, points.positions[i], &around_pos, arcs, &mut keys)?;
    }
    Ok(())
}

/// The triangles, unlinked and uncoloured, with their area: ids strictly increasing below
/// `next_tri`, corners existing points, positively oriented.
fn triangles(points: &Points, d: &SnapshotDelta) -> Result<(Vec<(TriId, Tri)>, f64), CheckError> {
    check::triangle_ids(d.next_tri)?;
    let mut list: Vec<(TriId, Tri)> = Vec::with_capacity(d.tris_added.len());
    let mut area = 0.0;
    let mut prev: Option<TriId> = None;
    for &(id, v) in &d.tris_added {
        if id >= d.next_tri {
            return Err(CheckError::TriangleId {
                id,
                next: d.next_tri,
            });
        }
        if prev.is_some_and(|p| p >= id) {
            return Err(CheckError::Unsorted {
                list: "triangles",
                at: id.0,
            });
        }
        prev = Some(id);
        if let Some(&x) = v.iter().find(|&&x| points.ix(x).is_none()) {
            return Err(CheckError::TriangulationPoints {
                tri: x.index() + 1,
                model: points.len(),
            });
        }
        let p = v.map(|x| points.pos(x));
        positive(v, p)?;
        area += (p[1] - p[0]).perp_dot(p[2] - p[0]) * 0.5;
        list.push((id, Tri::unlinked(v, p, [Rgba::TRANSPARENT; 3])));
    }
    Ok((list, area))
}

/// The triangles tile the canvas (see the module docs), linking their neighbours: across each
/// directed edge, the triangle with it reversed. An edge with none is on the border; those
/// leaving the corner (0, 0) along the bottom side are counted, and so are the triangle edges
/// (each once) that are boundary edges, which must be all of them.
fn tiling(
    points: &Points,
    around: &Around,
    list: &mut [(TriId, Tri)],
    area: f64,
    size: DVec2,
    d: &SnapshotDelta,
) -> Result<(), CheckError> {
    link_among(list).map_err(|(a, b)| CheckError::Overlap((a.min(b), a.max(b))))?;
    let (mut from_corner, mut constrained) = (0usize, 0usize);
    for (_, t) in list.iter() {
        for k in 0..3 {
            let (a, b) = t.edge(k);
            if t.neighbour(k).is_none() {
                let (pa, pb) = (t.positions[k], t.positions[(k + 1) % 3]);
                if !on_border(pa, pb, size) {
                    return Err(CheckError::Gap((a.min(b), a.max(b))));
                }
                from_corner += usize::from(pa == DVec2::ZERO && pb.y == 0.0);
            } else if a > b {
                continue; // Counted from the other side.
            }
            let (lo, hi) = (a.min(b), a.max(b));
            let low = points.ix(lo).unwrap_or(0);
            constrained += usize::from(around.of(low).binary_search(&hi).is_ok());
        }
    }
    check::area(area, size, from_corner == 1)?;
    if constrained != d.edges_added.len() {
        let mut edges: Vec<Edge> = d
            .tris_added
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t.1[k], t.1[(k + 1) % 3])))
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect();
        edges.sort_unstable();
        let missing = d
            .edges_added
            .iter()
            .find(|e| edges.binary_search(e).is_err());
        return Err(CheckError::EdgeNotConstrained(
            *missing.unwrap_or(&(PointId(0), PointId(0))),
        ));
    }
    Ok(())
}

/// The triangle map, written in key order, each triangle with its corner colours by the paper's
/// geometric rule on each point's boundary neighbours.
fn coloured(
    points: &Points,
    around: &Around,
    list: Vec<(TriId, Tri)>,
    d: &SnapshotDelta,
) -> Dense<TriId, Tri> {
    let color = |a: PointId, pa: DVec2, pb: DVec2| {
        let i = points.ix(a).unwrap_or(0);
        let arcs = &d.arcs_changed[i].1;
        // One arc (no boundary edges), or arcs of one colour: no choice to make.
        arcs.uniform().unwrap_or_else(|| {
            let around = around.of(i).iter().map(|&b| (b, points.pos(b)));
            arcs.color(arc_key_of_corner(pa, pb, around))
        })
    };
    let mut tris = Dense::new();
    tris.write_sorted(list.into_iter().map(|(id, mut t)| {
        let p = t.positions;
        t.colours = [0, 1, 2].map(|k| color(t.corners[k], p[k], p[(k + 1) % 3]));
        (id, Some(t))
    }));
    tris
}

/// Entry triangles: one per point, in order, a triangle it is a corner of.
fn entries(points: &Points, tris: &Dense<TriId, Tri>, d: &SnapshotDelta) -> Result<(), CheckError> {
    let n = points.len();
    if d.vertex_tri.len() != n {
        return Err(CheckError::UnusedPoint(
            (0..n)
                .find(|&i| d.vertex_tri.get(i).is_none_or(|e| e.0 != points.id_at(i)))
                .map_or(PointId(0), |i| points.id_at(i)),
        ));
    }
    let mut entries = tris.cursor();
    for (i, &(v, t)) in d.vertex_tri.iter().enumerate() {
        if v != points.id_at(i) || !entries.get(&t).is_some_and(|x| x.corners.contains(&v)) {
            return Err(CheckError::UnusedPoint(v.min(points.id_at(i))));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngSeed};

    use super::*;
    use crate::stroke::{Brush, BrushKind, Sample, Stroke, View};

    /// A small painting: a hard stroke crossed by a soft one, one reaching the canvas border.
    fn painting() -> Canvas {
        let stroke = |kind, radius, color, at: &[(f64, f64)]| Stroke {
            brush: Brush {
                kind,
                radius,
                color,
            },
            view: View {
                center: DVec2::new(50.0, 50.0),
                zoom: 4.0,
                width: 400,
                height: 400,
            },
            samples: at.iter().map(|&(x, y)| Sample::new(x, y)).collect(),
        };
        let red = Rgba([0.9, 0.1, 0.1, 1.0]);
        let blue = Rgba([0.1, 0.2, 0.9, 0.8]);
        Canvas::blank(100.0, 100.0, Rgba::WHITE)
            .map(|c| c.with_simplification(false))
            .unwrap()
            .paint(&stroke(
                BrushKind::Hard,
                8.0,
                red,
                &[(10.0, 20.0), (60.0, 40.0)],
            ))
            .unwrap()
            .paint(&stroke(
                BrushKind::Soft { hardness: 0.3 },
                6.0,
                blue,
                &[(30.0, 5.0), (35.0, 99.0)],
            ))
            .unwrap()
    }

    fn rebuild(c: &Canvas, d: &SnapshotDelta) -> Result<Canvas, CheckError> {
        build(c.size(), c.background(), d)
    }

    #[test]
    fn a_snapshot_stored_whole_rebuilds_identically() {
        let c = painting();
        assert!(c.stats().triangles > 100, "{:?}", c.stats());
        let rebuilt = rebuild(&c, &c.to_whole()).unwrap();
        assert!(rebuilt.identical(&c));
        rebuilt.check().unwrap();
        let blank = Canvas::blank(30.0, 20.0, Rgba::WHITE).unwrap();
        assert!(
            rebuild(&blank, &blank.to_whole())
                .unwrap()
                .identical(&blank)
        );
    }

    #[test]
    fn each_broken_invariant_is_named() {
        let c = painting();
        let d = c.to_whole();
        let with = |f: &dyn Fn(&mut SnapshotDelta)| {
            let mut d = d.clone();
            f(&mut d);
            rebuild(&c, &d).err()
        };
        // A corner moved onto another point's position: two points at one place.
        let p1 = d.points_added[1].1;
        assert!(with(&|d| d.points_added[9].1 = p1).is_some());
        assert_eq!(
            with(&|d| d.points_added[3].1.x = f64::NAN),
            Some(CheckError::BadPoint(PointId(3)))
        );
        // A triangle turned over.
        let t = d.tris_added[5].1;
        assert_eq!(
            with(&|d| d.tris_added[5].1 = [t[0], t[2], t[1]]),
            Some(CheckError::DegenerateTriangle([t[0], t[2], t[1]]))
        );
        // A triangle missing leaves a gap (or, at the border, too little area).
        let inner = d
            .tris_added
            .iter()
            .position(|&(_, v)| v.iter().all(|&x| x > PointId(8)))
            .unwrap();
        assert!(matches!(
            with(&|d| {
                d.tris_added.remove(inner);
            }),
            Some(CheckError::Gap(_) | CheckError::UnusedPoint(_))
        ));
        // A triangle twice.
        assert!(matches!(
            with(&|d| {
                let (id, v) = d.tris_added[inner];
                d.tris_added.push((d.next_tri, v));
                d.next_tri = d.next_tri.plus(1);
                let _ = id;
            }),
            Some(CheckError::Overlap(_))
        ));
        // An entry triangle that lacks its point.
        let far = d.tris_added.last().unwrap().0;
        assert_eq!(
            with(&|d| d.vertex_tri[0].1 = far),
            Some(CheckError::UnusedPoint(PointId(0)))
        );
        // Arcs that do not match the boundary edges.
        let bordered = d
            .arcs_changed
            .iter()
            .position(|(_, a)| a.len() == 2)
            .unwrap();
        assert!(matches!(
            with(&|d| d.arcs_changed[bordered].1 = ColorArcs::single(Rgba::WHITE)),
            Some(CheckError::ArcKeys { .. })
        ));
        // A boundary edge that no triangle has: the arcs of both ends keyed to match.
        // Opposite corners of the blank canvas's border.
        let (a, b) = (PointId(0), PointId(4));
        assert_eq!(
            with(&|d| {
                d.edges_added.push((a, b));
                d.edges_added.sort_unstable();
                for (v, other) in [(a, b), (b, a)] {
                    let mut arcs = d.arcs_changed[v.index()].1.0.to_vec();
                    arcs.push((Some(other), Rgba::WHITE));
                    d.arcs_changed[v.index()].1 = ColorArcs::new(arcs);
                }
            }),
            Some(CheckError::EdgeNotConstrained((a, b)))
        );
        assert_eq!(
            with(&|d| d.tris_removed.push(TriId(0))),
            Some(CheckError::WholeRemoves)
        );
        // More boundary edges at one point than a point may have.
        assert_eq!(
            with(&|d| {
                d.edges_added
                    .extend((1..=MAX_ARCS as u32 + 1).map(|b| (PointId(0), PointId(b))));
                d.edges_added.sort_unstable();
                d.edges_added.dedup();
            }),
            Some(CheckError::TooManyArcs(PointId(0)))
        );
    }

    fn mutated(d: &SnapshotDelta, what: u8, at: usize, by: i64) -> SnapshotDelta {
        let mut d = d.clone();
        let nudge = |x: PointId| PointId((x.0 as i64 + by).clamp(0, u32::MAX as i64) as u32);
        match what {
            0 => {
                let i = at % d.points_added.len();
                d.points_added[i].1 += DVec2::new(by as f64 * 0.37, -by as f64 * 0.11);
            }
            1 => {
                let i = at % d.tris_added.len();
                let k = at % 3;
                d.tris_added[i].1[k] = nudge(d.tris_added[i].1[k]);
            }
            2 => {
                let i = at % d.tris_added.len();
                d.tris_added.remove(i);
            }
            3 => {
                let i = at % d.edges_added.len();
                d.edges_added[i].1 = nudge(d.edges_added[i].1);
            }
            4 => {
                let i = at % d.arcs_changed.len();
                let mut arcs = d.arcs_changed[i].1.0.to_vec();
                let k = at % arcs.len();
                arcs[k].0 = arcs[k].0.map(nudge);
                d.arcs_changed[i].1 = ColorArcs::new(arcs);
            }
            5 => {
                let i = at % d.vertex_tri.len();
                d.vertex_tri[i].1 = TriId((d.vertex_tri[i].1.0 as i64 + by).max(0) as u64);
            }
            6 => {
                let i = at % d.tris_added.len();
                d.tris_added[i].0 = TriId((d.tris_added[i].0.0 as i64 + by).max(0) as u64);
            }
            _ => {
                let i = at % d.tris_added.len();
                let t = d.tris_added[i];
                d.tris_added[i].1 = [t.1[1], t.1[2], t.1[0]];
                d.vertex_tri.retain(|e| e.0.0 as i64 != by);
            }
        }
        d
    }

    proptest! {
        #![proptest_config(Config {
            cases: 96,
            rng_seed: RngSeed::Fixed(0x5ee_d401e),
            failure_persistence: None,
            ..Config::default()
        })]

        /// Whatever is changed in a stored snapshot, the build fails or gives a canvas that
        /// passes the independent `check`; it never panics.
        #[test]
        fn a_damaged_snapshot_is_rejected_or_valid(
            edits in proptest::collection::vec((0u8..8, 0usize..100_000, -3i64..=3), 1..4)
        ) {
            let c = painting();
            let mut d = c.to_whole();
            for (what, at, by) in edits {
                d = mutated(&d, what, at, by);
            }
            if let Ok(rebuilt) = rebuild(&c, &d) {
                prop_assert_eq!(rebuilt.check(), Ok(()));
            }
        }
    }
}
