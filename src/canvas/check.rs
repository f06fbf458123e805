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

use std::collections::{BTreeSet, HashMap};

use glam::DVec2;

use super::arcs::{MAX_ARCS, arc_key_of_corner, same_direction};
use super::ids::{PointId, TriId};
use super::mesh::{SPATIAL_STRIDE, indexed, morton};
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
        if p.is_some_and(|p| !p.is_finite() || p.cmplt(DVec2::ZERO).any() || p.cmpgt(size).any()) {
            return Err(CheckError::BadPoint(PointId(i as u32)));
        }
    }
    let exists = |v: PointId| points.get(v.0 as usize).is_some_and(Option::is_some);
    let mut incident: Vec<Vec<PointId>> = vec![Vec::new(); points.len()];
    let mut seen = BTreeSet::new();
    for &e in edges {
        if e.0 >= e.1 || !exists(e.0) || !exists(e.1) || !seen.insert(e) {
            return Err(CheckError::BadEdge(e));
        }
        incident[e.0.0 as usize].push(e.1);
        incident[e.1.0 as usize].push(e.0);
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
                .filter_map(|&b| Some((b, points[b.0 as usize]?))),
        );
        check_point_arcs(PointId(i as u32), p, &around, a, &mut keys)?;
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
    if arcs.0.iter().any(|(_, c)| !c.is_valid()) {
        return Err(CheckError::BadColor(point));
    }
    // Exactly (a naive cross product rounds a spike's 1e-17 to zero).
    match same_direction(at, around) {
        Some((a, b)) => Err(CheckError::EmptyArc { point, a, b }),
        None => Ok(()),
    }
}

/// Every invariant of a canvas and its cached triangulation (see the module docs).
pub fn check(canvas: &Canvas) -> Result<(), CheckError> {
    // Ids are below the next one, in both maps; by id, with gaps where points were removed.
    let n = canvas.next_point.0 as usize;
    if canvas.points.last_key().is_some_and(|k| k.0 as usize >= n)
        || canvas.arcs.last_key().is_some_and(|k| k.0 as usize >= n)
    {
        return Err(CheckError::ArcCount {
            points: canvas.points.len(),
            arcs: canvas.arcs.len(),
        });
    }
    let mut by_id: Vec<Option<DVec2>> = vec![None; n];
    for (id, &p) in canvas.points.iter() {
        by_id[id.0 as usize] = Some(p);
    }
    let mut arcs: Vec<Option<ColorArcs>> = vec![None; n];
    for (id, a) in canvas.arcs.iter() {
        arcs[id.0 as usize] = Some(a.clone());
    }
    let edges: Vec<Edge> = canvas.edges.iter().collect();
    check_parts(canvas.size, canvas.background, &by_id, &edges, &arcs)?;
    // Where the model has a point (the checks below only look up points that triangles,
    // boundary edges or the index name, each checked to exist first).
    let points: Vec<DVec2> = by_id.iter().map(|p| p.unwrap_or(DVec2::NAN)).collect();

    // The cached triangulation: adjacency agrees with the triangles, every point is used.
    let mesh = &canvas.mesh;
    let mut used = vec![false; points.len()];
    let mut left_of: HashMap<Edge, TriId> = HashMap::with_capacity(3 * mesh.tris.len());
    for (id, t) in mesh.tris.iter() {
        for k in 0..3 {
            let v = t.corners[k].0 as usize;
            if by_id.get(v).is_none_or(Option::is_none) {
                return Err(CheckError::TriangulationPoints {
                    tri: v + 1,
                    model: points.len(),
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
    if let Some(v) = (0..n).find(|&v| by_id[v].is_some() && !used[v]) {
        return Err(CheckError::UnusedPoint(PointId(v as u32)));
    }
    for (v, t) in mesh.vertex_tri.iter() {
        if !mesh.tris.get(t).is_some_and(|t| t.corners.contains(&v)) {
            return Err(CheckError::UnusedPoint(v));
        }
    }
    // The index holds the points whose ids are multiples of the stride, each under its key.
    let due = canvas
        .points
        .keys()
        .filter(|&id| id.0.is_multiple_of(SPATIAL_STRIDE))
        .count();
    if mesh.spatial.len() != due
        || mesh.spatial.keys().any(|&(key, id)| {
            !indexed(id)
                || by_id
                    .get(id.0 as usize)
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
    let tri = canvas.triangulation();

    // 4. Tiling.
    let mut uses: HashMap<Edge, (u8, u8)> = HashMap::new();
    let mut area = 0.0;
    for (ids, _) in tri.indexed_triangles() {
        let p = ids.map(|i| points[i.0 as usize]);
        let a2 = (p[1] - p[0]).perp_dot(p[2] - p[0]);
        if a2.is_nan() || orientation(p) <= 0.0 {
            return Err(CheckError::DegenerateTriangle(ids));
        }
        area += a2 * 0.5;
        for k in 0..3 {
            let (a, b) = (ids[k], ids[(k + 1) % 3]);
            let entry = uses.entry((a.min(b), a.max(b))).or_default();
            if a < b { entry.0 += 1 } else { entry.1 += 1 }
        }
    }
    let (w, h) = (canvas.size.x, canvas.size.y);
    for (&e, &(fwd, back)) in &uses {
        if fwd > 1 || back > 1 {
            return Err(CheckError::Overlap(e));
        }
        if fwd + back == 1 {
            let (a, b) = (points[e.0.0 as usize], points[e.1.0 as usize]);
            let on_border = (a.x == 0.0 && b.x == 0.0)
                || (a.x == w && b.x == w)
                || (a.y == 0.0 && b.y == 0.0)
                || (a.y == h && b.y == h);
            if !on_border {
                return Err(CheckError::Gap(e));
            }
        }
    }
    if let Some(e) = canvas.edges.iter().find(|e| !uses.contains_key(e)) {
        return Err(CheckError::EdgeNotConstrained(e));
    }
    let expected = w * h;
    if (area - expected).abs() > expected * 1e-9 {
        return Err(CheckError::Area {
            sum: area,
            expected,
        });
    }

    // 5. Corners resolve to exactly one arc, and the cache agrees.
    let mut incident: Vec<Vec<PointId>> = vec![Vec::new(); points.len()];
    for (a, b) in canvas.edges.iter() {
        incident[a.0 as usize].push(b);
        incident[b.0 as usize].push(a);
    }
    for (ids, cached) in tri.indexed_triangles() {
        let p = ids.map(|i| points[i.0 as usize]);
        for k in 0..3 {
            let v = ids[k];
            let key = arc_key_of_corner(
                p[k],
                p[(k + 1) % 3],
                incident[v.0 as usize]
                    .iter()
                    .map(|&b| (b, points[b.0 as usize])),
            );
            let Some(arcs_v) = &arcs[v.0 as usize] else {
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
