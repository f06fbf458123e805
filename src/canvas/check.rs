//! Invariant checks, in the spirit of spade's `sanity_check`: tests call [`check`] after every
//! operation, and `tripaint check` runs it on files.
//!
//! Checked, in this order (the first violation is reported):
//! 1. the model is consistent: one position and one arc list per point (ids below the next
//!    point id, with gaps where points were removed), all finite; boundary edges join two
//!    distinct existing points; the cached triangulation has the same points;
//! 2. colour arcs: each point has at most `MAX_ARCS` (256) boundary edges, and exactly one arc
//!    per incident boundary edge, keyed by it (so arcs are aligned with boundary edges, disjoint
//!    and cover 2 pi by construction), or a single unkeyed arc when it has none; no two of a
//!    point's boundary edges leave in the same direction (that would be an empty arc); every
//!    colour is valid;
//! 3. the cached triangulation's adjacency (each triangle's neighbours) agrees with its
//!    triangles and every point is a corner; every boundary edge is an edge of the triangles,
//!    so no triangle crosses one;
//! 4. the triangles tile the canvas: each has positive area, each interior edge is shared by two
//!    triangles in opposite directions, the others lie on the canvas border, and the areas sum to
//!    the canvas area;
//! 5. every triangle corner's cached colour is the colour of its arc by the paper's geometric
//!    rule (the arc that starts at the boundary nearest clockwise of the corner's first edge,
//!    found with exact orientation predicates, independently of the topological rule the cache
//!    uses).
//!
//! The checks that loading makes of a snapshot stored whole (`canvas::whole`) and of a delta
//! (`canvas::delta`) are the same invariants, checked there in time proportional to what is
//! stored; the named checks below (a point's position, its arcs, a triangle's orientation, the
//! order of a list, the border, the area) are the ones all three share.

use std::collections::{BTreeSet, HashMap};

use glam::DVec2;

use super::arcs::{MAX_ARCS, arc_key_of_corner, same_direction};
use super::ids::{PointId, TriId};
use super::mesh::{Mesh, SPATIAL_STRIDE, TRI_ID_LIMIT, indexed, morton};
use super::triangulation::orientation;
use super::{Canvas, ColorArcs, Edge};
use crate::color::Rgba;

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CheckError {
    #[error("{points} points but {arcs} colour arc lists")]
    ArcCount { points: usize, arcs: usize },
    #[error("point {0} has a non-finite or out-of-canvas position")]
    BadPoint(PointId),
    #[error("boundary edge {0:?} is not a pair of distinct existing points")]
    BadEdge(Edge),
    #[error("the triangulation has {tri} points, the model {model}")]
    TriangulationPoints { tri: usize, model: usize },
    #[error("two points share one position")]
    DuplicatePoints,
    #[error(
        "the spatial index holds {held} entries, not the {expected} points due, each under its key"
    )]
    SpatialIndex { held: usize, expected: usize },
    #[error(
        "point {point}: colour arcs keyed {keys:?} do not match its boundary edges to {boundaries:?}"
    )]
    ArcKeys {
        point: PointId,
        keys: Vec<Option<PointId>>,
        boundaries: Vec<PointId>,
    },
    #[error("point {point}: boundary edges to {a} and {b} leave in the same direction (empty arc)")]
    EmptyArc {
        point: PointId,
        a: PointId,
        b: PointId,
    },
    #[error("point {0} has an invalid colour")]
    BadColor(PointId),
    #[error("point {0} has more boundary edges than a point may have ({MAX_ARCS})")]
    TooManyArcs(PointId),
    #[error("boundary edge {0:?} is not an edge of the triangulation")]
    EdgeNotConstrained(Edge),
    #[error("triangle {0}'s adjacency entries are inconsistent")]
    Adjacency(TriId),
    #[error("point {0} is not a corner of any triangle")]
    UnusedPoint(PointId),
    #[error("triangle {0:?} has zero or negative area")]
    DegenerateTriangle([PointId; 3]),
    #[error("edge {0:?} is used by more than two triangles or twice in one direction (overlap)")]
    Overlap(Edge),
    #[error("edge {0:?} has a triangle on one side only but is not on the canvas border (gap)")]
    Gap(Edge),
    #[error("triangle areas sum to {sum}, the canvas area is {expected}")]
    Area { sum: f64, expected: f64 },
    #[error("triangle {tri:?}: corner {point} is cached as {cached:?} but its arc has {arc:?}")]
    CornerColor {
        tri: [PointId; 3],
        point: PointId,
        cached: Rgba,
        arc: Rgba,
    },
    #[error("the canvas size or background is invalid")]
    Canvas,
    #[error("the triangulator rejected the points: {0}")]
    Triangulation(String),
    #[error("{list} are not in strictly increasing order at {at}")]
    Unsorted { list: &'static str, at: u64 },
    #[error("more points than a canvas may have")]
    TooManyPoints,
    #[error("point {id} is not below the next point id {next}")]
    PointId { id: PointId, next: PointId },
    #[error("next triangle id {0} is more than a canvas may have")]
    TooManyTriangleIds(TriId),
    #[error("triangle {id} is not below the next triangle id {next}")]
    TriangleId { id: TriId, next: TriId },
    #[error("the triangles around point {0} do not close up")]
    Star(PointId),
    #[error("a snapshot stored whole removes points, boundary edges or triangles")]
    WholeRemoves,
    #[error("the delta does not fit its parent snapshot: {0}")]
    Delta(String),
}

/// Checks the model alone (before a triangulation exists): used when loading files.
pub(crate) fn check_parts(
    size: DVec2,
    background: Rgba,
    points: &[Option<DVec2>],
    edges: &[Edge],
    arcs: &[Option<ColorArcs>],
) -> Result<(), CheckError> {
    if !(size.is_finite() && size.cmpgt(DVec2::ZERO).all() && background.is_valid()) {
        return Err(CheckError::Canvas);
    }
    fn count<T>(v: &[Option<T>]) -> usize {
        v.iter().filter(|x| x.is_some()).count()
    }
    if points.len() != arcs.len()
        || points
            .iter()
            .zip(arcs)
            .any(|(p, a)| p.is_some() != a.is_some())
    {
        return Err(CheckError::ArcCount {
            points: count(points),
            arcs: count(arcs),
        });
    }
    for (i, p) in points.iter().enumerate() {
        if let &Some(p) = p {
            position(PointId(i as u32), p, size)?;
        }
    }
    let exists = |v: PointId| points.get(v.index()).is_some_and(Option::is_some);
    let mut incident: Vec<Vec<PointId>> = vec![Vec::new(); points.len()];
    let mut seen = BTreeSet::new();
    for &e in edges {
        if e.0 >= e.1 || !exists(e.0) || !exists(e.1) || !seen.insert(e) {
            return Err(CheckError::BadEdge(e));
        }
        incident[e.0.index()].push(e.1);
        incident[e.1.index()].push(e.0);
    }
    let (mut around, mut keys) = (Vec::new(), Vec::new());
    for (i, a) in arcs.iter().enumerate() {
        let (Some(a), Some(p)) = (a, points[i]) else {
            continue;
        };
        incident[i].sort_unstable();
        around.clear();
        around.extend(
            incident[i]
                .iter()
                .filter_map(|&b| Some((b, points[b.index()]?))),
        );
        check_point_arcs(PointId(i as u32), p, &around, a, &mut keys)?;
    }
    Ok(())
}

/// A point's position: finite and on the canvas (`[0, size]` in both coordinates).
pub(crate) fn position(point: PointId, p: DVec2, size: DVec2) -> Result<(), CheckError> {
    if !p.is_finite() || p.cmplt(DVec2::ZERO).any() || p.cmpgt(size).any() {
        return Err(CheckError::BadPoint(point));
    }
    Ok(())
}

/// The ids of one of a snapshot's lists, strictly increasing: every list a delta or a snapshot
/// stored whole holds is sorted by id, with no id twice.
pub(crate) fn strictly_increasing(
    ids: impl Iterator<Item = u64>,
    list: &'static str,
) -> Result<(), CheckError> {
    let mut prev = None;
    for id in ids {
        if prev.is_some_and(|p| p >= id) {
            return Err(CheckError::Unsorted { list, at: id });
        }
        prev = Some(id);
    }
    Ok(())
}

/// A next triangle id that keeps every triangle id below [`TRI_ID_LIMIT`].
pub(crate) fn triangle_ids(next_tri: TriId) -> Result<(), CheckError> {
    if next_tri > TRI_ID_LIMIT {
        return Err(CheckError::TooManyTriangleIds(next_tri));
    }
    Ok(())
}

/// A triangle with positive area, exactly (its corners counter-clockwise in (x, y)).
pub(crate) fn positive(corners: [PointId; 3], p: [DVec2; 3]) -> Result<(), CheckError> {
    if p.iter().any(|q| !q.is_finite()) || orientation(p) <= 0.0 {
        return Err(CheckError::DegenerateTriangle(corners));
    }
    Ok(())
}

/// Whether the segment `a b` lies along a side of a canvas of `size`: the only place a triangle
/// edge may have no triangle across.
pub(crate) fn on_border(a: DVec2, b: DVec2, size: DVec2) -> bool {
    (a.x == 0.0 && b.x == 0.0)
        || (a.x == size.x && b.x == size.x)
        || (a.y == 0.0 && b.y == 0.0)
        || (a.y == size.y && b.y == size.y)
}

/// The triangles' areas, `sum`, add up to the canvas's (to a relative 1e-9); `covered_once`:
/// the tiling covers the canvas once (see `canvas::whole`; `check` counts edges instead).
pub(crate) fn area(sum: f64, size: DVec2, covered_once: bool) -> Result<(), CheckError> {
    let expected = size.x * size.y;
    if !covered_once || (sum - expected).abs() > expected * 1e-9 {
        return Err(CheckError::Area { sum, expected });
    }
    Ok(())
}

/// Whether `arcs` has exactly one arc keyed by each of `boundaries` (increasing), or a single
/// unkeyed arc when there are none. `keys` is scratch space.
pub(crate) fn keyed_by(
    arcs: &ColorArcs,
    boundaries: impl ExactSizeIterator<Item = PointId>,
    keys: &mut Vec<Option<PointId>>,
) -> bool {
    keys.clear();
    keys.extend(arcs.keys());
    keys.sort_unstable();
    match boundaries.len() {
        0 => keys[..] == [None],
        n => keys.len() == n && keys.iter().zip(boundaries).all(|(k, b)| *k == Some(b)),
    }
}

/// Point `point`'s arcs keyed by its boundary neighbours `boundaries` (increasing), see
/// [`keyed_by`].
pub(crate) fn arc_keys(
    point: PointId,
    arcs: &ColorArcs,
    boundaries: &[PointId],
    keys: &mut Vec<Option<PointId>>,
) -> Result<(), CheckError> {
    if !keyed_by(arcs, boundaries.iter().copied(), keys) {
        return Err(CheckError::ArcKeys {
            point,
            keys: arcs.keys().collect(),
            boundaries: boundaries.to_vec(),
        });
    }
    Ok(())
}

/// Point `point`'s arc list: at most [`MAX_ARCS`] arcs, every colour valid.
pub(crate) fn arc_list(point: PointId, arcs: &ColorArcs) -> Result<(), CheckError> {
    if arcs.len() > MAX_ARCS {
        return Err(CheckError::TooManyArcs(point));
    }
    if arcs.0.iter().any(|(_, c)| !c.is_valid()) {
        return Err(CheckError::BadColor(point));
    }
    Ok(())
}

/// No two of the boundary neighbours `around` of the point at `at` in the same direction from
/// it (the arc between them would be empty). Exact (a naive cross product rounds a spike's 1e-17
/// to zero).
pub(crate) fn no_empty_arc(
    point: PointId,
    at: DVec2,
    around: &[(PointId, DVec2)],
) -> Result<(), CheckError> {
    match same_direction(at, around) {
        Some((a, b)) => Err(CheckError::EmptyArc { point, a, b }),
        None => Ok(()),
    }
}

/// One point's colour arcs against its boundary neighbours (`around`: their ids, increasing,
/// with their positions): at most [`MAX_ARCS`], exactly one arc keyed by each (or a single
/// unkeyed arc when there are none), every colour valid, no two neighbours in one direction.
/// `keys` is scratch space, so that a caller checking every point allocates nothing per point.
pub(crate) fn check_point_arcs(
    point: PointId,
    at: DVec2,
    around: &[(PointId, DVec2)],
    arcs: &ColorArcs,
    keys: &mut Vec<Option<PointId>>,
) -> Result<(), CheckError> {
    if around.len() > MAX_ARCS || arcs.len() > MAX_ARCS {
        return Err(CheckError::TooManyArcs(point));
    }
    if !keyed_by(arcs, around.iter().map(|b| b.0), keys) {
        return Err(CheckError::ArcKeys {
            point,
            keys: arcs.keys().collect(),
            boundaries: around.iter().map(|b| b.0).collect(),
        });
    }
    arc_list(point, arcs)?;
    no_empty_arc(point, at, around)
}

/// Every invariant of a canvas and its cached triangulation (see the module docs).
pub fn check(canvas: &Canvas) -> Result<(), CheckError> {
    let (by_id, arcs) = model(canvas)?;
    // Where the model has a point (the checks below only look up points that triangles,
    // boundary edges or the index name, each checked to exist first).
    let points: Vec<DVec2> = by_id.iter().map(|p| p.unwrap_or(DVec2::NAN)).collect();
    adjacency(&canvas.mesh, &by_id)?;
    spatial_index(canvas, &by_id)?;
    tiling(canvas, &points)?;
    corner_colours(canvas, &points, &arcs)
}

/// Points and arcs by id (`None` where points were removed), checked (steps 1 and 2).
type ById = (Vec<Option<DVec2>>, Vec<Option<ColorArcs>>);

/// 1 and 2: the model, by [`check_parts`].
fn model(canvas: &Canvas) -> Result<ById, CheckError> {
    // Ids are below the next one, in both maps; by id, with gaps where points were removed.
    let n = canvas.next_point.index();
    if canvas.points.last_key().is_some_and(|k| k.index() >= n)
        || canvas.arcs.last_key().is_some_and(|k| k.index() >= n)
    {
        return Err(CheckError::ArcCount {
            points: canvas.points.len(),
            arcs: canvas.arcs.len(),
        });
    }
    let mut by_id: Vec<Option<DVec2>> = vec![None; n];
    for (id, &p) in canvas.points.iter() {
        by_id[id.index()] = Some(p);
    }
    let mut arcs: Vec<Option<ColorArcs>> = vec![None; n];
    for (id, a) in canvas.arcs.iter() {
        arcs[id.index()] = Some(a.clone());
    }
    let edges: Vec<Edge> = canvas.edges.iter().collect();
    check_parts(canvas.size, canvas.background, &by_id, &edges, &arcs)?;
    Ok((by_id, arcs))
}

/// 3: the cached triangulation's adjacency agrees with its triangles, every point is a corner
/// and every entry triangle has its point.
fn adjacency(mesh: &Mesh, by_id: &[Option<DVec2>]) -> Result<(), CheckError> {
    let mut used = vec![false; by_id.len()];
    let mut left_of: HashMap<Edge, TriId> = HashMap::with_capacity(3 * mesh.tris.len());
    for (id, t) in mesh.tris.iter() {
        for k in 0..3 {
            let v = t.corners[k].index();
            if by_id.get(v).is_none_or(Option::is_none) {
                return Err(CheckError::TriangulationPoints {
                    tri: v + 1,
                    model: by_id.len(),
                });
            }
            used[v] = true;
            if left_of.insert(t.edge(k), id).is_some() {
                return Err(CheckError::Adjacency(id));
            }
        }
    }
    // Each triangle's neighbour across an edge is the one with that edge reversed (none on the
    // hull).
    for (id, t) in mesh.tris.iter() {
        for k in 0..3 {
            let (a, b) = t.edge(k);
            if t.neighbour(k) != left_of.get(&(b, a)).copied() {
                return Err(CheckError::Adjacency(id));
            }
        }
    }
    if let Some(v) = (0..by_id.len()).find(|&v| by_id[v].is_some() && !used[v]) {
        return Err(CheckError::UnusedPoint(PointId(v as u32)));
    }
    for (v, t) in mesh.vertex_tri.iter() {
        if !mesh.tris.get(t).is_some_and(|t| t.corners.contains(&v)) {
            return Err(CheckError::UnusedPoint(v));
        }
    }
    Ok(())
}

/// The spatial index holds the points whose ids are multiples of the stride, each under its
/// key.
fn spatial_index(canvas: &Canvas, by_id: &[Option<DVec2>]) -> Result<(), CheckError> {
    let mesh = &canvas.mesh;
    let due = canvas
        .points
        .keys()
        .filter(|&id| id.0.is_multiple_of(SPATIAL_STRIDE))
        .count();
    if mesh.spatial.len() != due
        || mesh.spatial.keys().any(|&(key, id)| {
            !indexed(id)
                || by_id
                    .get(id.index())
                    .copied()
                    .flatten()
                    .is_none_or(|p| morton(p, canvas.size) != key)
        })
    {
        return Err(CheckError::SpatialIndex {
            held: mesh.spatial.len(),
            expected: due,
        });
    }
    Ok(())
}

/// 4: the triangles tile the canvas (and 3, the rest: every boundary edge is a triangle edge).
fn tiling(canvas: &Canvas, points: &[DVec2]) -> Result<(), CheckError> {
    let mut uses: HashMap<Edge, (u8, u8)> = HashMap::new();
    let mut sum = 0.0;
    for (ids, _) in canvas.triangulation().indexed_triangles() {
        let p = ids.map(|i| points[i.index()]);
        positive(ids, p)?;
        sum += (p[1] - p[0]).perp_dot(p[2] - p[0]) * 0.5;
        for k in 0..3 {
            let (a, b) = (ids[k], ids[(k + 1) % 3]);
            let entry = uses.entry((a.min(b), a.max(b))).or_default();
            if a < b { entry.0 += 1 } else { entry.1 += 1 }
        }
    }
    for (&e, &(fwd, back)) in &uses {
        if fwd > 1 || back > 1 {
            return Err(CheckError::Overlap(e));
        }
        if fwd + back == 1 && !on_border(points[e.0.index()], points[e.1.index()], canvas.size) {
            return Err(CheckError::Gap(e));
        }
    }
    if let Some(e) = canvas.edges.iter().find(|e| !uses.contains_key(e)) {
        return Err(CheckError::EdgeNotConstrained(e));
    }
    area(sum, canvas.size, true)
}

/// 5: corners resolve to exactly one arc, and the cache agrees.
fn corner_colours(
    canvas: &Canvas,
    points: &[DVec2],
    arcs: &[Option<ColorArcs>],
) -> Result<(), CheckError> {
    let mut incident: Vec<Vec<PointId>> = vec![Vec::new(); points.len()];
    for (a, b) in canvas.edges.iter() {
        incident[a.index()].push(b);
        incident[b.index()].push(a);
    }
    for (ids, cached) in canvas.triangulation().indexed_triangles() {
        let p = ids.map(|i| points[i.index()]);
        for k in 0..3 {
            let v = ids[k];
            let key = arc_key_of_corner(
                p[k],
                p[(k + 1) % 3],
                incident[v.index()].iter().map(|&b| (b, points[b.index()])),
            );
            let Some(arcs_v) = &arcs[v.index()] else {
                return Err(CheckError::UnusedPoint(v));
            };
            let arc = arcs_v.color(key);
            if arc != cached[k] {
                return Err(CheckError::CornerColor {
                    tri: ids,
                    point: v,
                    cached: cached[k],
                    arc,
                });
            }
        }
    }
    Ok(())
}
