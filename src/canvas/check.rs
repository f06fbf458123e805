//! Invariant checks, in the spirit of spade's `sanity_check`: tests call [`check`] after every
//! operation, and `tripaint check` runs it on files.
//!
//! Checked, in this order (the first violation is reported):
//! 1. the model is consistent: one position and one arc list per point, all finite; boundary
//!    edges join two distinct existing points; the cached triangulation has the same points;
//! 2. colour arcs: each point has exactly one arc per incident boundary edge, keyed by it (so
//!    arcs are aligned with boundary edges, disjoint and cover 2 pi by construction), or a single
//!    unkeyed arc when it has none; no two of a point's boundary edges leave in the same direction
//!    (that would be an empty arc); every colour is valid;
//! 3. the boundary edges are exactly the triangulation's constraint edges, and each is an edge of
//!    the triangles, so no triangle crosses one;
//! 4. the triangles tile the canvas: each has positive area, each interior edge is shared by two
//!    triangles in opposite directions, the others lie on the canvas border, and the areas sum to
//!    the canvas area;
//! 5. every triangle corner resolves to exactly one arc by the paper's geometric rule (the arc
//!    containing the direction to the centroid, found with angles, independently of the
//!    topological rule the cache uses) and the cached corner colour is that arc's colour.

use std::collections::{BTreeSet, HashMap};

use glam::DVec2;

use super::{Canvas, ColorArcs, Edge};
use crate::color::Rgba;

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CheckError {
    #[error("{points} points but {arcs} colour arc lists")]
    ArcCount { points: usize, arcs: usize },
    #[error("point {0} has a non-finite or out-of-canvas position")]
    BadPoint(u32),
    #[error("boundary edge {0:?} is not a pair of distinct existing points")]
    BadEdge(Edge),
    #[error("the triangulation has {tri} points, the model {model}")]
    TriangulationPoints { tri: usize, model: usize },
    #[error("two points share one position")]
    DuplicatePoints,
    #[error("point {point}: colour arcs keyed {keys:?} do not match its boundary edges to {boundaries:?}")]
    ArcKeys { point: u32, keys: Vec<Option<u32>>, boundaries: Vec<u32> },
    #[error("point {point}: boundary edges to {a} and {b} leave in the same direction (empty arc)")]
    EmptyArc { point: u32, a: u32, b: u32 },
    #[error("point {0} has an invalid colour")]
    BadColor(u32),
    #[error("boundary edge {0:?} is not a constraint of the triangulation")]
    EdgeNotConstrained(Edge),
    #[error("constraint edge {0:?} of the triangulation is not a boundary edge")]
    ExtraConstraint(Edge),
    #[error("triangle {0:?} has zero or negative area")]
    DegenerateTriangle([u32; 3]),
    #[error("edge {0:?} is used by more than two triangles or twice in one direction (overlap)")]
    Overlap(Edge),
    #[error("edge {0:?} has a triangle on one side only but is not on the canvas border (gap)")]
    Gap(Edge),
    #[error("triangle areas sum to {sum}, the canvas area is {expected}")]
    Area { sum: f64, expected: f64 },
    #[error("triangle {tri:?}: corner {point} points along a boundary edge, not into one arc")]
    AmbiguousCorner { tri: [u32; 3], point: u32 },
    #[error("triangle {tri:?}: corner {point} is cached as {cached:?} but its arc has {arc:?}")]
    CornerColor { tri: [u32; 3], point: u32, cached: Rgba, arc: Rgba },
    #[error("the canvas size or background is invalid")]
    Canvas,
    #[error("the triangulator rejected the points: {0}")]
    Triangulation(String),
}

/// Checks the model alone (before a triangulation exists): used when loading files.
pub(crate) fn check_parts(
    size: DVec2,
    background: Rgba,
    points: &[DVec2],
    edges: &[Edge],
    arcs: &[ColorArcs],
) -> Result<(), CheckError> {
    if !(size.is_finite() && size.cmpgt(DVec2::ZERO).all()) || !background.is_valid() {
        return Err(CheckError::Canvas);
    }
    if points.len() != arcs.len() {
        return Err(CheckError::ArcCount { points: points.len(), arcs: arcs.len() });
    }
    for (i, p) in points.iter().enumerate() {
        if !p.is_finite() || p.cmplt(DVec2::ZERO).any() || p.cmpgt(size).any() {
            return Err(CheckError::BadPoint(i as u32));
        }
    }
    let n = points.len() as u32;
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); points.len()];
    let mut seen = BTreeSet::new();
    for &e in edges {
        if e.0 >= e.1 || e.1 >= n || !seen.insert(e) {
            return Err(CheckError::BadEdge(e));
        }
        incident[e.0 as usize].push(e.1);
        incident[e.1 as usize].push(e.0);
    }
    for (i, a) in arcs.iter().enumerate() {
        check_point_arcs(i as u32, points, &incident[i], a)?;
    }
    Ok(())
}

fn check_point_arcs(
    point: u32,
    points: &[DVec2],
    boundaries: &[u32],
    arcs: &ColorArcs,
) -> Result<(), CheckError> {
    let mut keys: Vec<Option<u32>> = arcs.keys().collect();
    keys.sort();
    let mut expected: Vec<Option<u32>> = boundaries.iter().map(|&b| Some(b)).collect();
    expected.sort();
    if expected.is_empty() {
        expected.push(None);
    }
    if keys != expected {
        return Err(CheckError::ArcKeys {
            point,
            keys: arcs.keys().collect(),
            boundaries: boundaries.to_vec(),
        });
    }
    if arcs.0.iter().any(|(_, c)| !c.is_valid()) {
        return Err(CheckError::BadColor(point));
    }
    let p = points[point as usize];
    for (i, &a) in boundaries.iter().enumerate() {
        for &b in &boundaries[i + 1..] {
            let (da, db) = (points[a as usize] - p, points[b as usize] - p);
            if da.perp_dot(db) == 0.0 && da.dot(db) > 0.0 {
                return Err(CheckError::EmptyArc { point, a, b });
            }
        }
    }
    Ok(())
}

/// Every invariant of a canvas and its cached triangulation (see the module docs).
pub fn check(canvas: &Canvas) -> Result<(), CheckError> {
    // Ids are dense: `0..len` in both maps (checked by comparing keys with positions).
    if canvas.points.keys().enumerate().any(|(i, &k)| k != i as u32)
        || canvas.arcs.keys().enumerate().any(|(i, &k)| k != i as u32)
    {
        return Err(CheckError::ArcCount { points: canvas.points.len(), arcs: canvas.arcs.len() });
    }
    let points: Vec<DVec2> = canvas.points.values().copied().collect();
    let arcs: Vec<ColorArcs> = canvas.arcs.values().cloned().collect();
    let edges: Vec<Edge> = canvas.edges.iter().copied().collect();
    check_parts(canvas.size, canvas.background, &points, &edges, &arcs)?;

    let tri = canvas.triangulation();
    let cdt = &tri.cdt;
    use spade::Triangulation as _;
    if cdt.num_vertices() != points.len() {
        return Err(CheckError::TriangulationPoints { tri: cdt.num_vertices(), model: points.len() });
    }
    for v in cdt.vertices() {
        let p = v.position();
        if DVec2::new(p.x, p.y) != points[v.fix().index()] {
            return Err(CheckError::BadPoint(v.fix().index() as u32));
        }
    }

    // 3. Boundary edges are exactly the constraints.
    let constraints: BTreeSet<Edge> = tri.constraint_edges().collect();
    if let Some(&e) = canvas.edges.iter().find(|e| !constraints.contains(e)) {
        return Err(CheckError::EdgeNotConstrained(e));
    }
    if let Some(&e) = constraints.iter().find(|e| !canvas.edges.contains(*e)) {
        return Err(CheckError::ExtraConstraint(e));
    }

    // 4. Tiling.
    let mut uses: HashMap<Edge, (u8, u8)> = HashMap::new();
    let mut area = 0.0;
    for (ids, _) in tri.indexed_triangles() {
        let p = ids.map(|i| points[i as usize]);
        let a2 = (p[1] - p[0]).perp_dot(p[2] - p[0]);
        if !(a2 > 0.0) {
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
            let (a, b) = (points[e.0 as usize], points[e.1 as usize]);
            let on_border = (a.x == 0.0 && b.x == 0.0)
                || (a.x == w && b.x == w)
                || (a.y == 0.0 && b.y == 0.0)
                || (a.y == h && b.y == h);
            if !on_border {
                return Err(CheckError::Gap(e));
            }
        }
    }
    if let Some(&e) = canvas.edges.iter().find(|e| !uses.contains_key(e)) {
        return Err(CheckError::EdgeNotConstrained(e));
    }
    let expected = w * h;
    if (area - expected).abs() > expected * 1e-9 {
        return Err(CheckError::Area { sum: area, expected });
    }

    // 5. Corners resolve to exactly one arc, and the cache agrees.
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); points.len()];
    for &(a, b) in canvas.edges.iter() {
        incident[a as usize].push(b);
        incident[b as usize].push(a);
    }
    for (ids, cached) in tri.indexed_triangles() {
        let p = ids.map(|i| points[i as usize]);
        for k in 0..3 {
            let v = ids[k];
            // Direction to the centroid, from differences only: rounding the centroid itself to
            // absolute coordinates could put it on a boundary line at extreme zoom.
            let d = ((p[(k + 1) % 3] - p[k]) + (p[(k + 2) % 3] - p[k])) / 3.0;
            let key = geometric_arc(p[k], d, &points, &incident[v as usize])
                .ok_or(CheckError::AmbiguousCorner { tri: ids, point: v })?;
            let arc = arcs[v as usize].color(key);
            if arc != cached[k] {
                return Err(CheckError::CornerColor { tri: ids, point: v, cached: cached[k], arc });
            }
        }
    }
    Ok(())
}

/// The paper's rule: the arc whose sector contains the direction `d` from `p` starts at the
/// boundary edge nearest clockwise of it. `None` if the direction lies exactly
/// along a boundary edge. Angles are compared with cross products, not `atan2`, so sectors a few
/// ulps wide at extreme zoom are still told apart.
fn geometric_arc(p: DVec2, d: DVec2, points: &[DVec2], boundaries: &[u32]) -> Option<Option<u32>> {
    if boundaries.is_empty() {
        return Some(None);
    }
    // Half-turn index of `e` measured clockwise from `d`: 0 within (0, pi), 1 at pi, 2 beyond.
    let half = |e: DVec2| {
        let s = d.perp_dot(e);
        if s < 0.0 {
            0
        } else if s == 0.0 {
            1
        } else {
            2
        }
    };
    let mut best: Option<(DVec2, u32)> = None;
    for &b in boundaries {
        let e = points[b as usize] - p;
        if d.perp_dot(e) == 0.0 && d.dot(e) > 0.0 {
            return None;
        }
        let better = match best {
            None => true,
            Some((cur, _)) => {
                let (h, hc) = (half(e), half(cur));
                h < hc || (h == hc && e.perp_dot(cur) < 0.0)
            }
        };
        if better {
            best = Some((e, b));
        }
    }
    best.map(|(_, b)| Some(b))
}
