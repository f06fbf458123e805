//! Compositing a vectorized stroke onto a canvas (paper section 5).
//!
//! 0. **The region** (5.4). The paper marks the cells of a static grid that the stroke covers; a
//!    static grid cannot serve strokes twelve decades of scale apart (one cell would hold a whole
//!    zoomed-in painting, or a stroke would cover millions of cells). Instead a flood fill over the
//!    persistent mesh's adjacency, started under the stroke, collects the triangles that meet the
//!    stroke (tested against a grid of up to 128 x 128 cells fitted to the stroke itself, so it
//!    adapts to any scale), and adds the full star of each of their points. The region's outer ring
//!    and the old boundaries inside it become constraints of a small spade triangulation;
//!    everything outside the ring is reused as it is. Taking whole stars means every point whose
//!    arcs can change has its entire neighbourhood inside the region, so its arcs are computed
//!    exactly from the local triangulation. Where the stroke covers the old paint fully and no
//!    contour comes within a raster step (inside a hard stroke, inside a soft stroke's core), the
//!    old triangles are not triangulated again but recoloured where they are (see `Interior`): the
//!    stroke's colour over theirs is what the full path gives them too.
//! 1. **Points and boundaries** (5.1). The stroke's contour points are added to the local
//!    triangulation and its contour segments become constraints. Where a new segment crosses an
//!    old boundary, the triangulator splits both at an intersection point (5.3); where it would
//!    pass within rounding distance of a point, spade routes it through that point instead, and a
//!    new point within 10^-3 px of an old one is merged with it, so no degenerate sliver is made.
//!    Where spade still trips over a near-degenerate crossing (an internal assertion, or a split
//!    point rounded onto the wrong side so that a sliver folds over, which the exact orientation
//!    predicate catches), or panics anywhere else in a try (its point location can give up, soak
//!    SEED=21), the stroke is redone from the old canvas with its contours nudged by far less
//!    than a pixel; see [`Outcome::Retry`].
//! 2. **Which points change.** Every point on a new constraint, every point whose boundary
//!    edges changed (the ends of split boundaries), and every old point inside the stroke's outer
//!    contour.
//! 3. **Colours** (5.2, 5.3). For each such point and each of its arcs, the new colour is
//!    `stroke over old`, both taken as the limit at the point from inside that arc:
//!
//!    ```text
//!           old boundary                  For the arc of x that holds triangle t:
//!        ------a=====x=====b------          probe = centroid(t)
//!                   /|\                     old   = old canvas at x, seen from probe's side
//!                  / t \  <- new stroke     alpha = stroke coverage at x, probe's side
//!                 /  |  \    contour        colour = brush.with(alpha) over old
//!    ```
//!
//!    The old colour is read from the old snapshot's cached triangles by walking from the probe
//!    towards the point without crossing a boundary ([`Mesh::limit`](super::mesh::Mesh)). For an
//!    old point this returns its old arc colour exactly; for an intersection point it is the
//!    paper's interpolation along the old boundary, on the correct side; for a new point inside
//!    an old triangle it is that triangle's linear colour. One rule covers new points, covered
//!    old points and intersection points (Figure 7's four colours fall out of it), and stays
//!    correct where several intersection points are adjacent.
//! 4. **The new triangles** replace the region's in the persistent mesh, reusing their ids.

use std::collections::BTreeSet;
use std::collections::hash_map::Entry;
use std::time::Duration;

use glam::DVec2;
use spade::handles::{
    DirectedEdgeHandle, FaceHandle, FixedFaceHandle, FixedVertexHandle, InnerTag,
};
use spade::{CdtEdge, Point2, PositionInTriangulation, Triangulation as _};

use super::arcs::{MAX_ARCS, arc_key_of_corner};
use super::delta::SnapshotDelta;
use super::edge_set::EdgeSet;
use super::guard;
use super::hashing::{FastMap, FastSet};
use super::mesh::{Mesh, TRI_ID_LIMIT, Tri, Unreplaced, Walk, eval, limit, locate, morton};
use super::stroke_mesh::{SegmentGrid, StrokeField};
use super::triangulation::{Cdt, barycentric, orientation, sector_keys, to_dvec, to_point};
use super::{Canvas, CanvasError, ColorArcs};
use crate::color::Rgba;
use crate::stroke::Stroke;
use crate::vectorize::{Contour, Contours, Level, Shape};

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
            Outcome::Done(c) => return Ok(*c),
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

/// Composites over the local region (or, with `whole`, over every triangle).
fn composite_in(
    canvas: &Canvas,
    stroke: &Stroke,
    contours: &Contours,
    whole: bool,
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
    let size = canvas.size;
    let (old_points, old_edges, old_mesh) = (&canvas.points, &canvas.edges, &canvas.mesh);

    // 0. The region to retriangulate (5.4): every triangle near the stroke, and the full star of
    //    each of their points, so that every point whose arcs can change keeps its whole
    //    neighbourhood inside the region.
    let (region, interior) = if whole {
        let all = old_mesh.iter().map(|(id, t)| (id, *t)).collect();
        (all, Interior::default())
    } else {
        affected_region(canvas, contours, Some(&field))?
    };
    let mut local_ids: Vec<u32> = region.values().flat_map(|t| t.v).collect();
    local_ids.sort_unstable();
    local_ids.dedup();
    let local_of: FastMap<u32, usize> =
        local_ids.iter().enumerate().map(|(i, &g)| (g, i)).collect();
    let mut ring: FastSet<(u32, u32)> = FastSet::default();
    // Points on the ring inside the canvas: only part of their neighbourhood is in the region.
    let mut partial: FastSet<u32> = FastSet::default();
    let mut constraints: BTreeSet<(u32, u32)> = BTreeSet::new();
    // An edge is inside the region when the region also holds its reverse; only the ring's
    // edges need a triangle's neighbour to tell the canvas border from the mesh outside.
    let directed: FastSet<(u32, u32)> = region
        .values()
        .flat_map(|t| (0..3).map(move |k| t.edge(k)))
        .collect();
    let mut boundaries_inside: FastSet<(u32, u32)> = FastSet::default();
    // The region's points' old arcs, looked up once: their keys are the points' boundary
    // neighbours, which tells the old boundaries inside the region without a lookup per edge.
    let old_arcs_of: Vec<Option<&ColorArcs>> =
        local_ids.iter().map(|g| canvas.arcs.get(g)).collect();
    let is_boundary = |a: u32, b: u32| {
        old_arcs_of[local_of[&a]].is_some_and(|arcs| arcs.keys().flatten().any(|u| u == b))
    };
    for t in region.values() {
        for k in 0..3 {
            let (a, b) = t.edge(k);
            let key = (a.min(b), a.max(b));
            if !directed.contains(&(b, a)) {
                ring.insert(key);
                constraints.insert(key);
                if t.neighbour(k).is_some() {
                    partial.insert(a);
                    partial.insert(b);
                }
            } else if a < b && is_boundary(a, b) {
                constraints.insert(key);
                boundaries_inside.insert(key);
            }
        }
    }
    // Walks in the old mesh (colours under new points, the falloff's refinement) stay almost
    // entirely inside the region: this view answers them from the local maps.
    let view = RegionView {
        mesh: old_mesh,
        size,
        tris: &region,
        directed: &directed,
        boundaries_inside: &boundaries_inside,
    };
    let verts: Vec<Point2<f64>> = local_ids.iter().map(|g| to_point(old_points[g])).collect();
    let cons: Vec<[usize; 2]> = constraints
        .iter()
        .map(|(a, b)| [local_of[a], local_of[b]])
        .collect();
    let mut conflicts = 0usize;
    let mut cdt = Cdt::try_bulk_load_cdt(verts, cons, |_| conflicts += 1)
        .map_err(|e| CanvasError::Triangulation(format!("{e:?}")))?;
    let old_count = local_ids.len();
    if conflicts > 0 || cdt.num_vertices() != old_count {
        return Err(CanvasError::Triangulation(
            "the region to retriangulate is not planar".into(),
        ));
    }
    let base = old_points.len();
    let gid = |l: usize| {
        if l < old_count {
            local_ids[l]
        } else {
            (base + l - old_count) as u32
        }
    };

    // 1. Points and boundaries.
    // Points on a new constraint (local indices).
    let mut on_contour: Vec<usize> = Vec::new();
    for contour in &contours.contours {
        let mut handles: Vec<FixedVertexHandle> = Vec::with_capacity(contour.points.len());
        for &p in &contour.points {
            let h = insert_point(&mut cdt, p, contours.grid_step * MERGE_FRACTION)?;
            if handles.last() != Some(&h) {
                handles.push(h);
            }
        }
        while handles.len() > 1 && handles.first() == handles.last() {
            handles.pop();
        }
        if base + cdt.num_vertices() - old_count > MAX_POINTS {
            return Err(CanvasError::TooManyPoints(MAX_POINTS));
        }
        let n = handles.len();
        if n < 2 {
            continue;
        }
        let segments = if n == 2 { 1 } else { n };
        for i in 0..segments {
            // Splits the new segment and the old boundaries it crosses at their intersections
            // (5.3). On nearly degenerate crossings spade's splitting call can fail an internal
            // assertion (a split position it moves onto an "alternative" vertex from which the
            // rest of the constraint is blocked; about once in 6,000 soak strokes at deep zoom).
            // The triangulation is then half edited, and calling spade on it again once looped
            // forever (soak SEED=14): the panic ends this try, which `composite` turns into a
            // retry from the old canvas.
            for e in cdt.add_constraint_and_split(handles[i], handles[(i + 1) % n], |p| p) {
                on_contour.extend(cdt.directed_edge(e).vertices().map(|v| v.fix().index()));
            }
        }
    }
    let refined = match contours.shape {
        Shape::Soft { .. } => {
            let merge = contours.grid_step * 0.25;
            refine_falloff(&mut cdt, stroke, &field, &view, old_edges, merge)
        }
        Shape::Hard => FastMap::default(),
    };

    // 2. Which points change (local indices).
    let mut is_dirty = vec![false; cdt.num_vertices()];
    is_dirty[old_count..].fill(true);
    for &v in &on_contour {
        is_dirty[v] = true;
        for e in cdt.vertex(FixedVertexHandle::from_index(v)).out_edges() {
            if e.is_constraint_edge() {
                is_dirty[e.to().fix().index()] = true;
            }
        }
    }
    // Also the ends of every constraint edge that is not an old one (the pieces of split old
    // boundaries, and any piece of a new one that a retried call added without returning it).
    for e in cdt.undirected_edges().filter(|e| e.is_constraint_edge()) {
        let [a, b] = e.vertices().map(|v| v.fix().index());
        let (ga, gb) = (gid(a), gid(b));
        if a >= old_count || b >= old_count || !constraints.contains(&(ga.min(gb), ga.max(gb))) {
            is_dirty[a] = true;
            is_dirty[b] = true;
        }
    }
    // The interior's points on the ring are recoloured in place (below): no new boundary can
    // have come near them, or they would not be held.
    let in_place: Vec<usize> = interior
        .points
        .iter()
        .filter_map(|g| local_of.get(g).copied())
        .collect();
    if in_place.iter().any(|&l| is_dirty[l]) {
        return Ok(Outcome::RingTouched);
    }
    let (lo, hi) = stroke.bounds();
    for (l, dirty) in is_dirty.iter_mut().enumerate().take(old_count) {
        // The old points' positions, as loaded into the triangulation.
        let p = to_dvec(cdt.vertex(FixedVertexHandle::from_index(l)).position());
        if p.cmpge(lo).all() && p.cmple(hi).all() && field.in_outer(p) {
            *dirty = true;
        }
    }
    for &l in &in_place {
        is_dirty[l] = false;
    }
    let dirty: Vec<usize> = (0..is_dirty.len()).filter(|&l| is_dirty[l]).collect();

    if dirty.iter().any(|&l| partial.contains(&gid(l))) {
        return Ok(Outcome::RingTouched);
    }

    // 3. Colours, and the boundary edge set.
    let mut points = old_points.clone();
    let mut mesh = old_mesh.edited();
    // The delta against the old canvas, recorded as it is made (what `Canvas::delta_from`
    // would find, without the structural diff a save would otherwise run).
    let mut delta = SnapshotDelta::default();
    for v in cdt.vertices().skip(old_count) {
        let (g, p) = (gid(v.fix().index()), to_dvec(v.position()));
        points.insert(g, p);
        mesh.add_point(g, p, size);
        delta.points_added.push((g, p));
    }
    let mut edges_changed: Vec<(u32, u32)> = Vec::new();
    let mut arcs = canvas.arcs.clone();
    let mut edges = old_edges.clone();
    let mut hint = None;
    let brush = stroke.brush.color;
    // The old points' entries into the old mesh, looked up once: walk hints here, and below
    // whether an entry is still valid.
    let old_entry: Vec<Option<u64>> = local_ids
        .iter()
        .map(|g| old_mesh.vertex_tri.get(g).copied())
        .collect();
    for &v in &dirty {
        let vh = cdt.vertex(FixedVertexHandle::from_index(v));
        let (g, x) = (gid(v), to_dvec(vh.position()));
        // Only old points have old arcs and an entry into the old mesh.
        let is_old = v < old_count;
        if is_old && let Some(t) = old_entry[v] {
            hint = Some(t);
        }
        let mut model = None;
        let mut color_of = |face: FaceHandle<'_, InnerTag, _, _, _, _>| {
            let probe = centroid(face.positions().map(to_dvec));
            let coverage = field.coverage_at(x, probe, &mut model);
            if coverage >= 1.0 && brush.alpha() >= 1.0 {
                // An opaque brush hides whatever was there: no need to look.
                return brush;
            }
            let (below, at) = limit(&view, old_edges, x, probe, hint);
            hint = at;
            over_with_coverage(brush, coverage, below)
        };
        let mut new_arcs = Vec::new();
        for e in vh.out_edges().filter(|e| e.is_constraint_edge()) {
            let color = e.face().as_inner().map_or(Rgba::TRANSPARENT, &mut color_of);
            new_arcs.push((Some(gid(e.to().fix().index())), color));
        }
        if new_arcs.len() > MAX_ARCS {
            return Err(CanvasError::TooManyArcs(g));
        }
        if new_arcs.is_empty() {
            // A refinement point's colour was computed as it was placed.
            let color = refined.get(&v).copied().unwrap_or_else(|| {
                let face = vh.out_edges().find_map(|e| e.face().as_inner());
                face.map_or(Rgba::TRANSPARENT, &mut color_of)
            });
            new_arcs.push((None, color));
        }
        let old_arcs = if is_old { old_arcs_of[v] } else { None };
        // The boundary neighbours before and after (a handful: linear scans beat sets).
        let was: Vec<u32> = old_arcs.map_or_else(Vec::new, |a| a.keys().flatten().collect());
        let now: Vec<u32> = new_arcs.iter().filter_map(|(k, _)| *k).collect();
        for &u in was.iter().filter(|u| !now.contains(u)) {
            edges.remove(&(g.min(u), g.max(u)));
            edges_changed.push((g.min(u), g.max(u)));
        }
        for &u in now.iter().filter(|u| !was.contains(u)) {
            edges.insert((g.min(u), g.max(u)));
            edges_changed.push((g.min(u), g.max(u)));
        }
        // An unchanged point is not written: the write would copy its tree path for nothing.
        let new_arcs = ColorArcs::new(new_arcs);
        if old_arcs != Some(&new_arcs) {
            delta.arcs_changed.push((g, new_arcs.clone()));
            arcs.insert(g, new_arcs);
        }
    }
    // The interior's points: every arc takes the stroke's colour over its own, as a covered
    // old point's arcs do above (an opaque brush gives itself). Its boundaries stay.
    let paint_over = |below: Rgba| over_with_coverage(brush, 1.0, below);
    if !interior.points.is_empty() {
        for &g in &interior.points {
            let Some(old) = canvas.arcs.get(&g) else {
                return Err(CanvasError::Triangulation(format!(
                    "point {g} has no colour arcs"
                )));
            };
            let new = ColorArcs::new(old.0.iter().map(|&(k, c)| (k, paint_over(c))).collect());
            if *old != new {
                delta.arcs_changed.push((g, new.clone()));
                arcs.insert(g, new);
            }
        }
        delta.arcs_changed.sort_unstable_by_key(|(g, _)| *g);
    }
    // Both ends of a changed boundary edge see it; only the net change counts.
    edges_changed.sort_unstable();
    edges_changed.dedup();
    for e in edges_changed {
        match (old_edges.contains(&e), edges.contains(&e)) {
            (true, false) => delta.edges_removed.push(e),
            (false, true) => delta.edges_added.push(e),
            _ => {}
        }
    }

    // 4. Replace the region's triangles by the new ones inside the ring.
    let keys = sector_keys(&cdt);
    let inside = faces_inside_ring(&cdt, &ring, &gid, dirty.iter().copied());
    if inside
        .iter()
        .any(|&f| orientation(cdt.face(f).positions().map(to_dvec)) <= 0.0)
    {
        return Ok(Outcome::Retry);
    }
    let mut new_tris = Vec::with_capacity(inside.len());
    let mut locals = Vec::with_capacity(inside.len());
    // Per local point: its arcs, their colour if they all have one, and (for the other points
    // whose star is not all local) its boundary neighbours' positions, looked up once instead of
    // once per corner.
    type Around<'m> = (&'m ColorArcs, Option<Rgba>, Vec<(u32, DVec2)>);
    let mut around_of: Vec<Option<Around<'_>>> = vec![None; cdt.num_vertices()];
    for f in inside {
        let face = cdt.face(f);
        let edges_of = face.adjacent_edges();
        let local = edges_of.map(|e| e.from().fix().index());
        let v = local.map(gid);
        let p = face.positions().map(to_dvec);
        let mut c = [Rgba::TRANSPARENT; 3];
        for k in 0..3 {
            let (arcs_k, uniform, around) = around_of[local[k]].get_or_insert_with(|| {
                let a = &arcs[&v[k]];
                let uniform = a.uniform();
                let around = if is_dirty[local[k]] || uniform.is_some() {
                    Vec::new()
                } else {
                    a.keys().flatten().map(|b| (b, points[&b])).collect()
                };
                (a, uniform, around)
            });
            // The choice of arc only matters where the arcs differ in colour.
            if let Some(color) = *uniform {
                c[k] = color;
                continue;
            }
            let key = if is_dirty[local[k]] {
                // Points whose whole star is local: exact topological rule.
                keys[edges_of[k].fix().index()].map(|l| gid(l as usize))
            } else {
                arc_key_of_corner(p[k], p[(k + 1) % 3], around.iter().copied())
            };
            c[k] = arcs_k.color(key);
        }
        new_tris.push(Tri::unlinked(v, p, c));
        locals.push(local);
    }
    // The interior keeps its triangles (ids, corners, neighbours), recoloured like its points'
    // arcs, before the region's new triangles are linked to them.
    let mut interior_ids: Vec<u64> = interior.tris.keys().copied().collect();
    interior_ids.sort_unstable();
    let Some(recoloured) = mesh.recolour(&interior_ids, paint_over) else {
        return Ok(Outcome::Retry);
    };
    // The new triangles overlapping, or not meeting the mesh along the ring, would be a bug
    // in the local triangulation; like the folds above, the stroke is redone.
    let replaced = match mesh.replace(&region, new_tris, size) {
        Ok(replaced) => replaced,
        Err(Unreplaced::Untiled) => return Ok(Outcome::Retry),
        Err(Unreplaced::OutOfIds) => return Err(CanvasError::TooManyTriangles(TRI_ID_LIMIT)),
    };
    let ids = replaced.ids;
    delta.tris_removed = replaced.removed;
    delta.tris_added = replaced.added;
    if !recoloured.is_empty() {
        // A recoloured triangle is removed and added again (as `Canvas::delta_from` sees it).
        delta.tris_removed.extend_from_slice(&recoloured);
        delta.tris_removed.sort_unstable();
        delta
            .tris_added
            .extend(recoloured.iter().map(|id| (*id, interior.tris[id].v)));
        delta.tris_added.sort_unstable_by_key(|(id, _)| *id);
    }
    // Each region point needs one of its new triangles as its entry into the mesh; an old entry
    // that is still one of them (a triangle that kept its id) is left alone. One lookup of the
    // old entry per point.
    let corners_of: FastMap<u64, [usize; 3]> =
        ids.iter().copied().zip(locals.iter().copied()).collect();
    let mut first: Vec<Option<u64>> = vec![None; cdt.num_vertices()];
    for (&t, local) in ids.iter().zip(&locals) {
        for &l in local {
            first[l].get_or_insert(t);
        }
    }
    for (l, t) in first.into_iter().enumerate() {
        let Some(t) = t else { continue };
        let g = gid(l);
        let old = if l < old_count { old_entry[l] } else { None };
        let still = old.is_some_and(|old| {
            interior.tris.contains_key(&old) || corners_of.get(&old).is_some_and(|c| c.contains(&l))
        });
        if !still && old != Some(t) {
            mesh.vertex_tri.insert(g, t);
            delta.vertex_tri.push((g, t));
        }
    }
    delta.next_tri = mesh.next_tri;
    Ok(Outcome::Done(Box::new((
        Canvas {
            size,
            background: canvas.background,
            points,
            edges,
            arcs,
            mesh,
        },
        delta,
    ))))
}

/// The old mesh as seen from inside the region: the region's triangles and the old boundaries
/// inside it from local hash maps (a lookup there is a fraction of one in the persistent maps),
/// the mesh for anything outside. The answers are the mesh's own, so walks take the same steps.
pub(crate) struct RegionView<'a> {
    mesh: &'a Mesh,
    size: DVec2,
    tris: &'a FastMap<u64, Tri>,
    /// The directed edges of the region's triangles.
    directed: &'a FastSet<(u32, u32)>,
    /// The old boundary edges with the region on both sides.
    boundaries_inside: &'a FastSet<(u32, u32)>,
}

impl Walk for RegionView<'_> {
    fn mesh(&self) -> &Mesh {
        self.mesh
    }
    fn tri(&self, t: u64) -> Option<&Tri> {
        self.tris.get(&t).or_else(|| self.mesh.tris.get(&t))
    }
    /// Beside the point nearest to `p` on the spatial index (the first triangle of the mesh,
    /// which the default takes, can be a canvas away).
    fn start(&self, p: DVec2) -> Option<u64> {
        self.mesh.hint(p, self.size)
    }
    fn is_boundary(&self, edges: &EdgeSet, e: (u32, u32)) -> bool {
        if self.directed.contains(&e) && self.directed.contains(&(e.1, e.0)) {
            self.boundaries_inside.contains(&e)
        } else {
            edges.contains(&e)
        }
    }
}

/// The old triangles to retriangulate: every triangle that meets the stroke (its contours or
/// the area they enclose, on a coarse grid of cells), found by a flood fill from the triangle
/// under the first point of each outer contour, plus the stars of the corners on its ring.
/// With `interior`, the part of it deep inside the stroke is split off (see [`Interior`]).
fn affected_region(
    canvas: &Canvas,
    contours: &Contours,
    interior: Option<&StrokeField>,
) -> Result<(FastMap<u64, Tri>, Interior), CanvasError> {
    let mesh = &canvas.mesh;
    let cells = StrokeCells::new(contours);
    let mut near: FastMap<u64, Tri> = FastMap::default();
    let mut queue = Vec::new();
    for c in contours.contours.iter().filter(|c| c.level == Level::Outer) {
        let first = c.points[0];
        let seed = mesh
            .locate(first, mesh.hint(first, canvas.size))
            .ok_or_else(|| CanvasError::Triangulation("stroke point outside the mesh".into()))?;
        if let Entry::Vacant(e) = near.entry(seed) {
            queue.push(*e.insert(mesh.tris[&seed]));
        }
    }
    let mut rejected: FastSet<u64> = FastSet::default();
    // Corners on an edge between a triangle that meets the stroke and one that does not: the
    // only corners whose star is not already wholly in `near` (around any other corner, every
    // triangle is in `near`, or a neighbouring pair of them would straddle such an edge).
    let mut ring: Vec<u32> = Vec::new();
    while let Some(tri) = queue.pop() {
        for k in 0..3 {
            let Some(n) = tri.neighbour(k) else {
                continue;
            };
            if near.contains_key(&n) {
                continue;
            }
            let (a, b) = tri.edge(k);
            if rejected.contains(&n) {
                ring.extend([a, b]);
                continue;
            }
            let next = mesh.tris[&n];
            if cells.meets(next.p) {
                near.insert(n, next);
                queue.push(next);
            } else {
                rejected.insert(n);
                ring.extend([a, b]);
            }
        }
    }
    let mut corners = ring;
    corners.sort_unstable();
    corners.dedup();
    let mut region = near;
    let mut star = Vec::new();
    for v in corners {
        star.clear();
        mesh.star(v, &mut star).ok_or_else(|| {
            CanvasError::Triangulation(format!("the triangles around point {v} do not close up"))
        })?;
        for &t in &star {
            region.entry(t).or_insert_with(|| mesh.tris[&t]);
        }
    }
    let interior = match interior {
        Some(field) => Interior::split_off(&mut region, &cells, field),
        None => Interior::default(),
    };
    Ok((region, interior))
}

/// The old triangles deep inside a hard stroke (or a soft stroke's core), which keep their
/// shape and only take the stroke's colour (`brush over old`, the colour the full path gives an
/// old point wholly covered by the stroke). Nothing of the stroke's geometry comes near them,
/// so triangulating them again would only find them again: on a large stroke over dense old
/// geometry that is most of the region (the zooming benchmark's slowest stroke, 36 px over dense
/// paint: 11,038 of its 16,383 triangles), and recolouring them in place costs a fraction of it
/// (that stroke 230 M -> 156 M instructions, with the finer grid of [`StrokeCells`]).
///
/// A triangle is held when its bounding box lies in [`Cell::Inside`] cells and it is not on the
/// canvas border; a point is held when every triangle around it is (its whole star is in the
/// region: it is a corner of a triangle that meets the stroke) and the brush model covers it
/// fully (a soft core's contour only follows the model's to within its pruning); the interior
/// is the held triangles whose three corners are held. The rest of the region keeps the
/// interior's points on its ring: their arcs change here, and the local triangulation reads
/// them there like any other point's outside the stroke.
#[derive(Default)]
struct Interior {
    tris: FastMap<u64, Tri>,
    /// The corners of `tris`, sorted.
    points: Vec<u32>,
}

impl Interior {
    fn split_off(
        region: &mut FastMap<u64, Tri>,
        cells: &StrokeCells,
        field: &StrokeField,
    ) -> Interior {
        // A point is not held when it is a corner of a triangle that is not.
        let mut held: Vec<u64> = Vec::new();
        let mut not_held: FastSet<u32> = FastSet::default();
        for (&id, t) in region.iter() {
            if (0..3).all(|k| t.neighbour(k).is_some()) && cells.holds(t.p) {
                held.push(id);
            } else {
                not_held.extend(t.v);
            }
        }
        if held.is_empty() {
            return Interior::default();
        }
        // A soft stroke's core contour follows the model's to within its pruning: each point
        // must have the model's full cover, as the full path would compute it.
        let mut verdict: FastMap<u32, bool> = FastMap::default();
        let mut is_held = |v: u32, p: DVec2| {
            *verdict.entry(v).or_insert_with(|| {
                !not_held.contains(&v) && (field.is_hard() || field.model_coverage(p) >= 1.0)
            })
        };
        let mut tris = FastMap::default();
        for id in held {
            let t = &region[&id];
            if (0..3).all(|k| is_held(t.v[k], t.p[k])) {
                tris.insert(id, region.remove(&id).expect("a region triangle"));
            }
        }
        let mut points: Vec<u32> = tris.values().flat_map(|t| t.v).collect();
        points.sort_unstable();
        points.dedup();
        Interior { tris, points }
    }
}

/// The cells of a grid over the stroke that its contour segments come near, or that lie inside
/// it: a cheap, conservative "does this triangle meet the stroke" test, much tighter than the
/// stroke's bounding box for long diagonal or curved strokes, and (with [`Cell::Inside`]) a
/// "does the stroke cover all of this triangle, with no contour near" test.
struct StrokeCells {
    lo: DVec2,
    cell: DVec2,
    n: usize,
    state: Vec<Cell>,
}

/// What a cell of [`StrokeCells`] holds of the stroke.
#[derive(Clone, Copy, PartialEq)]
enum Cell {
    Outside,
    /// A contour segment comes within a raster step of the cell.
    Contour,
    /// Inside a soft stroke's outer contours, outside its core, no contour near.
    Covered,
    /// Where the stroke covers fully (inside a hard stroke's outer contours, a soft one's
    /// inner ones), no contour near: on one side of every boundary the stroke makes.
    Inside,
}

impl StrokeCells {
    /// Cells per side: finer cells make a tighter region and a larger interior; the grid is
    /// filled row by row, so it costs about its 16,384 cells, small beside any commit (from 64,
    /// commits of strokes under 8 px went 4% faster under valgrind, the tighter region paying).
    const MAX_CELLS_PER_SIDE: usize = 128;

    fn new(contours: &Contours) -> StrokeCells {
        let mut lo = DVec2::splat(f64::INFINITY);
        let mut hi = DVec2::splat(f64::NEG_INFINITY);
        for p in contours.contours.iter().flat_map(|c| &c.points) {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let pad = contours.grid_step;
        let (lo, hi) = (lo - DVec2::splat(pad), hi + DVec2::splat(pad));
        let n = Self::MAX_CELLS_PER_SIDE;
        let cell = ((hi - lo) / n as f64).max(DVec2::splat(f64::MIN_POSITIVE));
        let mut cells = StrokeCells {
            lo,
            cell,
            n,
            state: vec![Cell::Outside; n * n],
        };
        let centre = |x: usize, y: usize| lo + (DVec2::new(x as f64, y as f64) + 0.5) * cell;
        // Covered: by the even-odd rule of the outer contours (as `StrokeField::in_outer`) at
        // each cell's centre. A hard stroke's cover is full everywhere inside; a soft one's only
        // inside its core, the inner contours.
        match contours.shape {
            Shape::Hard => cells.fill(contours, Level::Outer, Cell::Inside),
            Shape::Soft { .. } => {
                cells.fill(contours, Level::Outer, Cell::Covered);
                cells.fill(contours, Level::Inner, Cell::Inside);
            }
        }
        // Near a segment: the segment meets the cell grown by `pad` (their bounding boxes
        // overlap, and the grown cell's corners are not all on one side of the segment's line:
        // the separating-axis test of a segment and a box).
        let half = cell * 0.5 + DVec2::splat(pad);
        for c in &contours.contours {
            let m = c.points.len();
            for i in 0..m {
                let (a, b) = (c.points[i], c.points[(i + 1) % m]);
                let (x0, y0) = cells.index(a.min(b) - DVec2::splat(pad));
                let (x1, y1) = cells.index(a.max(b) + DVec2::splat(pad));
                let normal = (b - a).perp();
                let reach = normal.abs().dot(half);
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        if normal.dot(centre(x, y) - a).abs() <= reach {
                            cells.state[y * n + x] = Cell::Contour;
                        }
                    }
                }
            }
        }
        cells
    }

    /// Gives `state` to the cells whose centre lies inside the contours of `level` (even-odd),
    /// from where they cross each row's centre line.
    fn fill(&mut self, contours: &Contours, level: Level, state: Cell) {
        let (lo, cell, n) = (self.lo, self.cell, self.n);
        let row_y = |row: usize| lo.y + (row as f64 + 0.5) * cell.y;
        let mut crossings: Vec<Vec<f64>> = vec![Vec::new(); n];
        for c in contours.contours.iter().filter(|c| c.level == level) {
            let m = c.points.len();
            for i in 0..m {
                let (a, b) = (c.points[i], c.points[(i + 1) % m]);
                if a.y == b.y {
                    continue;
                }
                // Rows whose centre line lies in [min y, max y) of the segment.
                let (y0, y1) = (a.y.min(b.y), a.y.max(b.y));
                let first = ((y0 - lo.y) / cell.y - 0.5).ceil().max(0.0) as usize;
                for (row, cross) in crossings.iter_mut().enumerate().skip(first) {
                    let yc = row_y(row);
                    if yc >= y1 {
                        break;
                    }
                    if yc >= y0 {
                        cross.push(a.x + (b.x - a.x) * ((yc - a.y) / (b.y - a.y)));
                    }
                }
            }
        }
        for (y, cross) in crossings.iter_mut().enumerate() {
            cross.sort_unstable_by(f64::total_cmp);
            for pair in cross.chunks_exact(2) {
                // The cells whose centre lies strictly between the two crossings.
                let from = ((pair[0] - lo.x) / cell.x - 0.5).floor() + 1.0;
                let to = ((pair[1] - lo.x) / cell.x - 0.5).ceil() - 1.0;
                let (from, to) = (from.max(0.0) as usize, to.min(n as f64 - 1.0));
                if to >= from as f64 {
                    self.state[y * n + from..=y * n + to as usize].fill(state);
                }
            }
        }
    }

    fn index(&self, p: DVec2) -> (usize, usize) {
        let q = ((p - self.lo) / self.cell).floor();
        let clamp = |v: f64| (v.max(0.0) as usize).min(self.n - 1);
        (clamp(q.x), clamp(q.y))
    }

    /// The rows of cells under the bounding box of triangle `p` (clipped to the grid), and
    /// whether the box lies on the grid whole; `None` when it misses the grid.
    fn under(&self, p: [DVec2; 3]) -> Option<(bool, impl Iterator<Item = &[Cell]>)> {
        let (tl, th) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
        let hi = self.lo + self.cell * self.n as f64;
        if tl.cmpgt(hi).any() || th.cmplt(self.lo).any() {
            return None;
        }
        let whole = tl.cmpge(self.lo).all() && th.cmplt(hi).all();
        let ((x0, y0), (x1, y1)) = (self.index(tl), self.index(th));
        let rows = (y0..=y1).map(move |y| &self.state[y * self.n + x0..=y * self.n + x1]);
        Some((whole, rows))
    }

    /// Whether the bounding box of triangle `p` overlaps a cell the stroke covers or comes
    /// near.
    fn meets(&self, p: [DVec2; 3]) -> bool {
        self.under(p)
            .is_some_and(|(_, mut rows)| rows.any(|row| row.iter().any(|&c| c != Cell::Outside)))
    }

    /// Whether the bounding box of triangle `p` lies in [`Cell::Inside`] cells alone: the
    /// stroke covers the whole triangle and no contour comes near it.
    fn holds(&self, p: [DVec2; 3]) -> bool {
        self.under(p).is_some_and(|(whole, mut rows)| {
            whole && rows.all(|row| row.iter().all(|&c| c == Cell::Inside))
        })
    }
}

/// The faces of the local triangulation inside the region's ring: a flood fill that never
/// crosses a ring edge, from a face at each of `seeds` (points strictly inside the region). The
/// region can have several parts, one per piece of a stroke that the canvas border cut apart,
/// so every seed starts its own fill.
fn faces_inside_ring(
    cdt: &Cdt,
    ring: &FastSet<(u32, u32)>,
    gid: &impl Fn(usize) -> u32,
    seeds: impl Iterator<Item = usize>,
) -> Vec<FixedFaceHandle<InnerTag>> {
    let mut seen = vec![false; cdt.num_all_faces()];
    let mut queue = Vec::new();
    for seed in seeds {
        let start = cdt
            .vertex(FixedVertexHandle::from_index(seed))
            .out_edges()
            .find_map(|e| e.face().as_inner());
        if let Some(f) = start
            && !std::mem::replace(&mut seen[f.fix().index()], true)
        {
            queue.push(f.fix());
        }
    }
    let mut out = Vec::new();
    while let Some(f) = queue.pop() {
        out.push(f);
        for e in cdt.face(f).adjacent_edges() {
            // Ring edges are constraints; only those need the lookup.
            if e.is_constraint_edge() {
                let (a, b) = (gid(e.from().fix().index()), gid(e.to().fix().index()));
                if ring.contains(&(a.min(b), a.max(b))) {
                    continue;
                }
            }
            if let Some(n) = e.rev().face().as_inner()
                && !std::mem::replace(&mut seen[n.fix().index()], true)
            {
                queue.push(n.fix());
            }
        }
    }
    out.sort_unstable_by_key(|f| f.index());
    out
}

/// Fraction of the stroke's raster step within which a new point merges with an existing one
/// (paper 6.2: nearly coincident vertices make slivers). At 10^-3 px the merge is invisible at the
/// stroke's own zoom, and it scales with the zoom, so a deep-zoom stroke keeps its detail.
const MERGE_FRACTION: f64 = 1e-3;

/// Adds `p` to the triangulation, reusing a point that has that exact position (spade would
/// otherwise overwrite it) or lies within `merge` of it.
fn insert_point(cdt: &mut Cdt, p: DVec2, merge: f64) -> Result<FixedVertexHandle, CanvasError> {
    let q = spade::mitigate_underflow(Point2::new(p.x, p.y));
    let near = |cdt: &Cdt, vs: &[FixedVertexHandle]| {
        vs.iter()
            .map(|&v| (v, to_dvec(cdt.vertex(v).position()).distance(p)))
            .filter(|&(_, d)| d <= merge)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(v, _)| v)
    };
    let candidates: Vec<FixedVertexHandle> = match cdt.locate(q) {
        PositionInTriangulation::OnVertex(h) => return Ok(h),
        PositionInTriangulation::OnFace(f) => cdt.face(f).vertices().map(|v| v.fix()).to_vec(),
        PositionInTriangulation::OnEdge(e) => {
            cdt.directed_edge(e).vertices().map(|v| v.fix()).to_vec()
        }
        _ => Vec::new(),
    };
    if let Some(v) = near(cdt, &candidates) {
        return Ok(v);
    }
    cdt.insert(q)
        .map_err(|e| CanvasError::Triangulation(format!("{e:?} at {q:?}")))
}

/// The new colour of a point in an arc: the brush at the stroke's coverage there (see the
/// module docs) over `below`, the old colour there.
fn over_with_coverage(brush: Rgba, coverage: f64, below: Rgba) -> Rgba {
    if coverage <= 0.0 {
        below
    } else {
        brush.with_coverage(coverage as f32).over(below)
    }
}

/// Largest difference, in 1/255, between the composited colour at a triangle's centroid and its
/// corners' interpolation before the falloff refinement splits it.
const REFINE_TOLERANCE_255: f32 = 3.0;

/// Most extra points one soft stroke may add inside its falloff.
const MAX_FALLOFF_POINTS: usize = 20_000;

/// Refines the triangles inside a soft stroke until they carry its falloff faithfully.
///
/// The colour a triangle shows is linear, but the painted colour across a soft falloff is not
/// always: round caps and loops are radial, a hole in the opaque core dips, and a gradient
/// composited over an old gradient multiplies two linear functions. So for every triangle inside
/// the stroke, the composited colour at its centroid (brush model over the old canvas) is compared
/// with what its corners would interpolate; where they differ by more than
/// [`REFINE_TOLERANCE_255`] the centroid becomes a point. A corner's colour is read from the
/// tested face's side: at a corner on a boundary (old, new, or an intersection of both) each
/// side has its own, and the one seen across the boundary would make the test arbitrary. Up to
/// four rounds; a soft stroke over flat paint along a straight path needs none, and at most
/// [`MAX_FALLOFF_POINTS`] are added.
///
/// Within a round the centroids are inserted worst miss first, and each is tested again in the
/// face that holds it by then (the corners' interpolation at the centroid itself): faces that
/// fail together are neighbours, and one new point often brings its neighbours' centroids
/// within the tolerance too. Every face an insertion changes has the new point as a corner, so
/// it is tested in the next round like any other. On the zooming benchmark this adds 15% fewer
/// points in all (305,250 against 358,745 over 1000 strokes) for the same tolerance; the
/// fidelity test's share of pixels within 3/255 at zoom 1 moved from 99.74% to 99.70%.
fn refine_falloff(
    cdt: &mut Cdt,
    stroke: &Stroke,
    field: &StrokeField,
    old_mesh: &RegionView<'_>,
    old_edges: &EdgeSet,
    merge: f64,
) -> FastMap<usize, Rgba> {
    let brush = stroke.brush.color;
    // The painted colour of every point inserted, by local index: it is the colour the compositor
    // gives such a point (one arc, no boundary), computed here already.
    let mut refined: FastMap<usize, Rgba> = FastMap::default();
    let mut hint = None;
    // The painted colour at `p`, whose model coverage is `c`.
    let painted_with = |p: DVec2, c: f64, hint: &mut Option<u64>| -> Option<Rgba> {
        let t = locate(old_mesh, p, *hint)?;
        *hint = Some(t);
        Some(over_with_coverage(brush, c, eval(old_mesh, t, p)))
    };
    let painted = |p: DVec2, hint: &mut Option<u64>| painted_with(p, field.model_coverage(p), hint);
    let mut added = 0;
    let (lo, hi) = stroke.bounds();
    // A corner's colour, by (vertex, the boundary its sector starts at): a corner on a boundary
    // (an old one, a new contour, or both at an intersection point) has one colour per side,
    // read from the side of the face being tested, so every side's is well defined.
    let mut corner_cache: FastMap<(usize, Option<usize>), Option<Rgba>> = FastMap::default();
    // The first round looks at every face; a later one only at the faces around the points the
    // round before inserted, because every face an insertion makes has the new point as a corner.
    let mut faces: Vec<FixedFaceHandle<InnerTag>> = cdt.inner_faces().map(|f| f.fix()).collect();
    // Along the Z-order curve, so that each walk in the old mesh starts next to its target.
    let size = old_mesh_size(cdt);
    let z = |cdt: &Cdt, f: FixedFaceHandle<InnerTag>| {
        morton(
            centroid(cdt.face(f).positions().map(to_dvec)) - size.0,
            size.1,
        )
    };
    faces.sort_by_cached_key(|&f| z(cdt, f));
    // Which vertices a constraint edge meets (only those have more than one sector). The
    // refinement adds points inside faces only, never on an edge, so every vertex it adds, with
    // an index past these, has none.
    let constrained: Vec<bool> = cdt
        .vertices()
        .map(|v| v.out_edges().any(|e| e.is_constraint_edge()))
        .collect();
    // The colours of a face's corners as seen from inside it (from `probe`, a point of the
    // face), or `None` where the old canvas cannot be read.
    let corners_of = |cdt: &Cdt,
                      f: FixedFaceHandle<InnerTag>,
                      probe: DVec2,
                      cache: &mut FastMap<(usize, Option<usize>), Option<Rgba>>,
                      hint: &mut Option<u64>| {
        let face = cdt.face(f);
        let p = face.positions().map(to_dvec);
        let vs = face.vertices();
        let edges_of = face.adjacent_edges();
        let mut corners = [Rgba::TRANSPARENT; 3];
        for k in 0..3 {
            let v = vs[k].fix().index();
            let side = if constrained.get(v).copied().unwrap_or(false) {
                sector_of(edges_of[k])
            } else {
                None
            };
            let key = (v, side);
            corners[k] = (*cache.entry(key).or_insert_with(|| {
                if side.is_none() {
                    return painted(p[k], hint);
                }
                let (below, at) = limit(old_mesh, old_edges, p[k], probe, *hint);
                *hint = at;
                Some(over_with_coverage(brush, field.model_coverage(p[k]), below))
            }))?;
        }
        Some(corners)
    };
    for round in 0..4 {
        let mut todo = Vec::new();
        for &f in &faces {
            let face = cdt.face(f);
            let p = face.positions().map(to_dvec);
            let c = centroid(p);
            if c.cmplt(lo).any() || c.cmpgt(hi).any() {
                continue;
            }
            let cov = field.model_coverage(c);
            // After the first round every face has an inserted point as a corner, which is inside
            // the outer contour, and no face crosses a contour: so the face is inside too.
            if !(cov > 0.0 && cov < 1.0 && (round > 0 || field.in_outer(c))) {
                continue;
            }
            if p.iter().any(|q| q.distance(c) <= merge) {
                continue;
            }
            let corners = corners_of(cdt, f, c, &mut corner_cache, &mut hint);
            let Some((corners, truth)) = corners.zip(painted_with(c, cov, &mut hint)) else {
                continue;
            };
            let guess = Rgba::mix(&corners, &[1.0 / 3.0; 3]);
            let err = guess.max_diff_255(truth);
            if err > REFINE_TOLERANCE_255 {
                let rank = todo.len();
                todo.push(Miss {
                    at: c,
                    face: corners_key(cdt, f),
                    truth,
                    err,
                    rank,
                });
            }
        }
        // Worst first: the point that fixes the largest miss often fixes its neighbours' too.
        todo.sort_by(|a, b| b.err.total_cmp(&a.err));
        let mut inserted = Vec::new();
        // Each walk starts at a corner of the face the centroid came from (still beside it after
        // the round's earlier insertions), which keeps walks short. Spade's point location can
        // still walk in circles in a constrained triangulation and give up with a panic (soak
        // SEED=21: a valid triangulation, no face folded, after 674 refinement points): it only
        // reads, so that centroid is skipped, and the insertion, which repeats the very same
        // walk from the same hint, only runs after it succeeded. A centroid whose face an
        // insertion before it in this round already changed is inserted only if the face that
        // holds it now still misses its colour there: neighbouring faces of one round fail
        // together, and one new point often fixes both.
        for Miss {
            at: c,
            face: was,
            truth,
            rank,
            ..
        } in todo
        {
            let near = FixedVertexHandle::from_index(was[0]);
            let at = guard::quietly(|| cdt.locate_with_hint(to_point(c), near));
            let Ok(PositionInTriangulation::OnFace(f)) = at else {
                continue;
            };
            // A face no insertion changed still fails as it did.
            if corners_key(cdt, f) != was {
                let p = cdt.face(f).positions().map(to_dvec);
                let corners = corners_of(cdt, f, c, &mut corner_cache, &mut hint);
                if let Some(corners) = corners {
                    let guess = Rgba::mix(&corners, &barycentric(p, c));
                    if guess.max_diff_255(truth) <= REFINE_TOLERANCE_255 {
                        continue;
                    }
                }
            }
            if let Ok(v) = cdt.insert_with_hint(to_point(c), near) {
                inserted.push((rank, v));
                refined.insert(v.index(), truth);
                corner_cache.insert((v.index(), None), Some(truth));
                added += 1;
                if added >= MAX_FALLOFF_POINTS {
                    return refined;
                }
            }
        }
        // The faces around the inserted points, in the order of the points' faces, which is the
        // Z-order of the round's faces (the points came worst first): walks stay short.
        inserted.sort_unstable();
        let mut seen: FastSet<FixedFaceHandle<InnerTag>> = FastSet::default();
        faces.clear();
        for (_, v) in inserted {
            for e in cdt.vertex(v).out_edges() {
                if let Some(f) = e.face().as_inner().map(|f| f.fix())
                    && seen.insert(f)
                {
                    faces.push(f);
                }
            }
        }
        if faces.is_empty() {
            return refined;
        }
    }
    refined
}

/// A face of the falloff refinement whose corners miss the painted colour at its centroid.
struct Miss {
    /// The centroid.
    at: DVec2,
    /// The face, by [`corners_key`].
    face: [usize; 3],
    /// The painted colour at the centroid.
    truth: Rgba,
    /// By how much the corners' interpolation misses it, in 1/255.
    err: f32,
    /// The face's place in its round's Z-ordered list.
    rank: usize,
}

/// A face's corners (local vertex indices), sorted: the same triple names the same face.
fn corners_key(cdt: &Cdt, f: FixedFaceHandle<InnerTag>) -> [usize; 3] {
    let mut v = cdt.face(f).vertices().map(|v| v.fix().index());
    v.sort_unstable();
    v
}

/// The sector of `e`'s origin that `e`'s left face lies in, named as [`sector_keys`] names it:
/// by the far end (a local vertex index) of the nearest constraint edge at or clockwise of `e`
/// around the origin. `None` when no constraint edge meets the origin (one sector). The
/// refinement only inserts points inside faces, never on edges, so a sector's name stays valid
/// while it runs.
fn sector_of(e: DirectedEdgeHandle<'_, Point2<f64>, (), CdtEdge<()>, ()>) -> Option<usize> {
    let mut o = e;
    loop {
        if o.is_constraint_edge() {
            return Some(o.to().fix().index());
        }
        o = o.cw();
        if o == e {
            return None;
        }
    }
}

/// Splits the contour segments of a soft stroke and puts the new points on the true contour.
///
/// Pruning leaves segments up to a chord of 0.5 px off the model's contour. For a hard edge
/// that is invisible, but across a soft falloff only 20 px wide it tilts the gradient by 2.5%
/// (6/255), and long straight segments make the triangulation join far ends of the two contours
/// with slivers. So each segment is split into pieces no longer than the falloff is wide, nor
/// than a chord with 0.1 px of sagitta on the stroke's radius, and every new point is moved onto
/// the model's contour of its level. Points on the canvas border stay exactly where they are.
fn densify_soft(
    segments: &SegmentGrid,
    contours: &Contours,
    stroke: &Stroke,
    inner_fraction: f64,
    size: DVec2,
) -> Contours {
    let radius = stroke.brush.radius / stroke.view.zoom;
    let ramp = (radius * (1.0 - inner_fraction)).max(contours.grid_step * 2.0);
    let sagitta = (8.0 * radius * 0.1 * contours.grid_step).sqrt();
    let max_len = ramp.min(sagitta).max(contours.grid_step * 2.0);
    let on_border = |p: DVec2| p.x == 0.0 || p.y == 0.0 || p.x == size.x || p.y == size.y;
    let contours_out = contours
        .contours
        .iter()
        .map(|c| {
            let fraction = if c.level == Level::Inner {
                inner_fraction
            } else {
                1.0
            };
            let n = c.points.len();
            let mut points = Vec::with_capacity(n);
            for i in 0..n {
                let (a, b) = (c.points[i], c.points[(i + 1) % n]);
                points.push(a);
                let pieces = ((b - a).length() / max_len).ceil().min(1e4) as usize;
                for k in 1..pieces {
                    let q = a + (b - a) * (k as f64 / pieces as f64);
                    let moved = segments
                        .project_to_contour(q, fraction)
                        .clamp(DVec2::ZERO, size);
                    // Never leave the border, and never move farther than pruning did.
                    let keep =
                        on_border(a) && on_border(b) || moved.distance(q) > contours.grid_step;
                    points.push(if keep { q } else { moved });
                }
            }
            Contour {
                level: c.level,
                points,
            }
        })
        .collect();
    Contours {
        shape: contours.shape,
        contours: contours_out,
        grid_step: contours.grid_step,
    }
}

/// The local triangulation's bounding box as (corner, size), for Z-order keys.
fn old_mesh_size(cdt: &Cdt) -> (DVec2, DVec2) {
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for v in cdt.vertices() {
        let p = to_dvec(v.position());
        lo = lo.min(p);
        hi = hi.max(p);
    }
    (lo, (hi - lo).max(DVec2::splat(f64::MIN_POSITIVE)))
}

fn centroid(p: [DVec2; 3]) -> DVec2 {
    // Relative to the first corner, so the centroid of a 1e-12-sized triangle near 500 is exact.
    p[0] + ((p[1] - p[0]) + (p[2] - p[0])) / 3.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stroke::{Brush, BrushKind, Sample, View};
    use crate::vectorize::vectorize;

    fn hard(radius: f64, color: Rgba, at: &[(f64, f64)]) -> Stroke {
        Stroke {
            brush: Brush {
                kind: BrushKind::Hard,
                radius,
                color,
            },
            view: View {
                center: DVec2::new(500.0, 500.0),
                zoom: 1.0,
                width: 1000,
                height: 1000,
            },
            samples: at.iter().map(|&(x, y)| Sample::new(x, y)).collect(),
        }
    }

    /// A stroke that would need triangle ids past the last one is one clear error, not a
    /// retry reported as a triangulation failure; the canvas is untouched.
    #[test]
    fn a_stroke_past_the_last_triangle_id_is_one_clear_error() {
        let mut canvas = Canvas::blank(400.0, 400.0, Rgba::WHITE).unwrap();
        canvas.mesh.next_tri = TRI_ID_LIMIT - 1;
        let stroke = hard(
            20.0,
            Rgba([0.9, 0.1, 0.1, 1.0]),
            &[(100.0, 100.0), (300.0, 200.0)],
        );
        let e = canvas.paint(&stroke).unwrap_err();
        assert!(
            matches!(e, CanvasError::TooManyTriangles(TRI_ID_LIMIT)),
            "{e}"
        );
        assert_eq!(
            e.to_string(),
            "the canvas has used up its 4294967295 triangle ids"
        );
        assert_eq!(canvas.mesh.next_tri, TRI_ID_LIMIT - 1);
        // Below the limit the same stroke paints.
        canvas.mesh.next_tri = 1_000;
        assert!(canvas.paint(&stroke).is_ok());
    }

    fn done(outcome: Result<Outcome, CanvasError>) -> Canvas {
        match outcome {
            Ok(Outcome::Done(done)) => done.0,
            Ok(Outcome::Retry) => panic!("a retry"),
            Ok(Outcome::RingTouched) => panic!("the ring was touched"),
            Err(e) => panic!("{e}"),
        }
    }

    type Arcs = Vec<(Option<u32>, [u32; 4])>;

    /// Each point's arcs as a sorted list (the two paths may list a point's arcs in another
    /// order).
    fn sorted_arcs(c: &Canvas) -> Vec<(u32, Arcs)> {
        c.arcs
            .iter()
            .map(|(id, a)| {
                let mut l: Vec<_> =
                    a.0.iter()
                        .map(|&(k, c)| (k, c.0.map(f32::to_bits)))
                        .collect();
                l.sort_unstable();
                (id, l)
            })
            .collect()
    }

    /// A blank canvas with an `n` x `n` grid of small hard dots from `origin`, 20 px apart,
    /// dot `(i, j)` in `color(i, j)`: dense old geometry.
    fn dotted(n: usize, origin: f64, color: impl Fn(usize, usize) -> Rgba) -> Canvas {
        let mut base = Canvas::blank(1000.0, 1000.0, Rgba::WHITE).unwrap();
        for i in 0..n {
            for j in 0..n {
                let at = (origin + 20.0 * i as f64, origin + 20.0 * j as f64);
                base = base.paint(&hard(6.0, color(i, j), &[at])).unwrap();
            }
        }
        base
    }

    /// The region and interior `stroke` splits off `base`, and the canvas after it by the
    /// local path and by the whole-canvas path.
    fn both_paths(base: &Canvas, stroke: &Stroke) -> (FastMap<u64, Tri>, Interior, Canvas, Canvas) {
        let contours = vectorize(stroke, base.size).unwrap();
        let field = StrokeField::new(stroke, &contours);
        let (region, interior) = affected_region(base, &contours, Some(&field)).unwrap();
        let local = done(composite_in(base, stroke, &contours, false));
        let full = done(composite_in(base, stroke, &contours, true));
        (region, interior, local, full)
    }

    /// `a` and `b` differ by less than `tol` (in 1/255) at the grid points `range` x `range`,
    /// `step` apart.
    fn look_alike(
        a: &Canvas,
        b: &Canvas,
        range: std::ops::RangeInclusive<u32>,
        step: usize,
        tol: f32,
    ) {
        for y in range.clone().step_by(step) {
            for x in range.clone().step_by(step) {
                let p = DVec2::new(x as f64, y as f64);
                let (ca, cb) = (a.color_at(p).unwrap(), b.color_at(p).unwrap());
                assert!(ca.max_diff_255(cb) < tol, "{p}: {ca:?} vs {cb:?}");
            }
        }
    }

    /// Old geometry deep inside a hard stroke keeps its triangles and takes the colour the full
    /// path gives it: the same points, boundaries and arcs, the same colour everywhere.
    #[test]
    fn a_hard_stroke_recolours_its_interior_in_place_as_the_full_path_colours_it() {
        // Dense old geometry: a grid of small dots in two colours.
        let base = dotted(8, 430.0, |i, j| match (i + j) % 2 {
            0 => Rgba::new(1.0, 0.0, 0.0, 1.0),
            _ => Rgba::new(0.0, 0.0, 1.0, 0.7),
        });
        let brush = Rgba::new(0.1, 0.8, 0.2, 0.5);
        let stroke = hard(90.0, brush, &[(500.0, 490.0), (505.0, 510.0)]);
        let (region, interior, local, full) = both_paths(&base, &stroke);
        // Most of the dots lie deep inside: their triangles are the interior.
        assert!(
            interior.tris.len() > region.len(),
            "interior {} of {} triangles",
            interior.tris.len(),
            interior.tris.len() + region.len()
        );
        local.check().unwrap();
        full.check().unwrap();
        assert_eq!(local.points, full.points);
        assert_eq!(local.edges, full.edges);
        assert_eq!(sorted_arcs(&local), sorted_arcs(&full));
        // The interior's triangles are the old ones, recoloured.
        for (id, t) in &interior.tris {
            let now = local.mesh.tris[id];
            assert_eq!(now.v, t.v);
            assert_eq!(now.c, t.c.map(|c| brush.with_coverage(1.0).over(c)));
        }
        look_alike(&local, &full, 400..=600, 7, 1e-3);
    }

    /// Inside a soft stroke's core the cover is full too: the old triangles there are kept and
    /// recoloured, and the canvas looks as the full path paints it.
    #[test]
    fn a_soft_stroke_recolours_the_interior_of_its_core_in_place() {
        let base = dotted(6, 450.0, |i, j| {
            Rgba::new(0.2 * (i % 3) as f32, 0.5, 0.15 * j as f32, 1.0)
        });
        let brush = Rgba::new(0.9, 0.1, 0.3, 0.6);
        let mut stroke = hard(150.0, brush, &[(500.0, 500.0), (505.0, 505.0)]);
        stroke.brush.kind = BrushKind::Soft { hardness: 0.8 };
        let (region, interior, local, full) = both_paths(&base, &stroke);
        assert!(
            interior.tris.len() > 200,
            "interior {} of {} triangles",
            interior.tris.len(),
            interior.tris.len() + region.len()
        );
        local.check().unwrap();
        for (id, t) in &interior.tris {
            assert_eq!(local.mesh.tris[id].c, t.c.map(|c| brush.over(c)));
        }
        // At most 1/255.
        look_alike(&local, &full, 350..=650, 9, 1.0f32.next_up());
    }

    /// The grid's cells: inside, near the contour, outside; and the two triangle tests.
    #[test]
    fn the_spatial_index_holds_every_eighth_point_under_its_key() {
        use super::super::check::CheckError;
        use super::super::mesh::SPATIAL_STRIDE;
        use super::super::triangulation::barycentric;
        let stroke = hard(
            20.0,
            Rgba::new(0.2, 0.4, 0.8, 0.7),
            &[(200.0, 300.0), (500.0, 600.0), (800.0, 400.0)],
        );
        let blank = Canvas::blank(1000.0, 1000.0, Rgba::WHITE).expect("a canvas");
        let canvas = blank.paint(&stroke).expect("paints");
        let n = canvas.points.len() as u32;
        assert!(n > 3 * SPATIAL_STRIDE, "{n} points");
        let want: Vec<(u128, u32)> = (0..n)
            .step_by(SPATIAL_STRIDE as usize)
            .map(|id| (morton(canvas.points[&id], canvas.size), id))
            .collect();
        let mut have: Vec<(u128, u32)> = canvas.mesh.spatial.keys().copied().collect();
        have.sort_unstable_by_key(|&(_, id)| id);
        assert_eq!(have, want);
        canvas.check().expect("valid");
        // Every point is found from the index: the walk from the hint reaches its triangle.
        for (id, &p) in canvas.points.iter() {
            let t = canvas.mesh.locate(p, canvas.mesh.hint(p, canvas.size));
            let t = t.unwrap_or_else(|| panic!("point {id} not located"));
            let w = barycentric(canvas.mesh.tris[&t].p, p);
            assert!(w.iter().all(|&w| w >= -1e-9), "point {id}: {w:?}");
        }
        // A missing or misplaced entry is caught.
        let mut broken = canvas.clone();
        let first = *broken.mesh.spatial.keys().next().expect("an entry");
        broken.mesh.spatial.remove(&first);
        assert!(matches!(
            broken.check(),
            Err(CheckError::SpatialIndex { .. })
        ));
        broken.mesh.spatial.insert((first.0 ^ 1, first.1), ());
        assert!(matches!(
            broken.check(),
            Err(CheckError::SpatialIndex { .. })
        ));
        let mut broken = canvas.clone();
        broken.mesh.spatial.insert((first.0, 1), ());
        assert!(matches!(
            broken.check(),
            Err(CheckError::SpatialIndex { .. })
        ));
    }

    #[test]
    fn stroke_cells_tell_inside_from_near_the_contour() {
        let square = |lo: f64, hi: f64| Contour {
            level: Level::Outer,
            points: vec![
                DVec2::new(lo, lo),
                DVec2::new(hi, lo),
                DVec2::new(hi, hi),
                DVec2::new(lo, hi),
            ],
        };
        // A square ring: 0..128 with a hole 48..80 (the hole runs the other way round).
        let mut hole = square(48.0, 80.0);
        hole.points.reverse();
        let contours = Contours {
            shape: Shape::Hard,
            grid_step: 1.0,
            contours: vec![square(0.0, 128.0), hole],
        };
        let cells = StrokeCells::new(&contours);
        let tri =
            |x: f64, y: f64, s: f64| [DVec2::new(x, y), DVec2::new(x + s, y), DVec2::new(x, y + s)];
        assert!(cells.holds(tri(10.0, 10.0, 20.0)));
        assert!(cells.holds(tri(84.0, 60.0, 10.0)));
        assert!(cells.meets(tri(10.0, 10.0, 20.0)));
        // Within a raster step of the outer contour, of the hole's, across it, inside the hole.
        assert!(!cells.holds(tri(0.5, 10.0, 5.0)));
        assert!(cells.holds(tri(2.5, 10.0, 5.0)));
        assert!(cells.meets(tri(0.5, 10.0, 5.0)));
        assert!(!cells.holds(tri(40.0, 60.0, 8.5)));
        assert!(cells.meets(tri(40.0, 60.0, 8.5)));
        assert!(!cells.holds(tri(50.0, 60.0, 10.0)));
        assert!(!cells.meets(tri(50.0, 60.0, 10.0)));
        // Outside the stroke altogether.
        assert!(!cells.meets(tri(140.0, 10.0, 5.0)));
        assert!(!cells.holds(tri(140.0, 10.0, 5.0)));
    }
}
