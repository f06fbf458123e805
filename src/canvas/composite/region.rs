//! Phase 0 of compositing: the region to retriangulate (paper 5.4).
//!
//! The paper marks the cells of a static grid that the stroke covers; a static grid cannot
//! serve strokes twelve decades of scale apart (one cell would hold a whole zoomed-in painting,
//! or a stroke would cover millions of cells). Instead a flood fill over the persistent mesh's
//! adjacency, started under the stroke, collects the triangles that meet the stroke (tested
//! exactly against its contours, see [`cover`](super::cover), so it adapts to any scale and any
//! shape), and adds the full star of each of their points. The region's outer ring and the old
//! boundaries inside it become constraints of a small spade triangulation
//! ([`Region::triangulate`]); everything outside the ring is reused as it is. Taking whole stars
//! means every point whose arcs can change has its entire neighbourhood inside the region, so
//! its arcs are computed exactly from the local triangulation. Where the stroke covers the old
//! paint fully and no contour comes within a raster step (inside a hard stroke, inside a soft
//! stroke's core), the old triangles are not triangulated again but recoloured where they are
//! (see [`Interior`]): the stroke's colour over theirs is what the full path gives them too.

use std::collections::BTreeSet;
use std::collections::hash_map::Entry;

use glam::DVec2;
use spade::{Point2, Triangulation as _};

use super::super::edge_set::EdgeSet;
use super::super::hashing::{FastMap, FastSet};
use super::super::mesh::{Mesh, Tri, Walk};
use super::super::stroke_mesh::StrokeField;
use super::super::triangulation::{Cdt, to_point};
use super::super::{Canvas, CanvasError, ColorArcs};
use super::cover::{Cover, StrokeCover};
use crate::canvas::{PointId, TriId};
use crate::vectorize::{Contours, Level};

/// The old triangles a stroke replaces and what the later phases need to know of them: the
/// region's points by local index (the local triangulation's vertex indices: the old points
/// first, in id order, then the points the stroke adds), its ring, and the old boundaries
/// inside it.
pub(super) struct Region<'a> {
    /// The triangles to retriangulate, by id.
    pub tris: FastMap<TriId, Tri>,
    /// The triangles deep inside the stroke, recoloured where they are (not in `tris`).
    pub interior: Interior,
    /// The region's old points, sorted: local index -> point id.
    pub local_ids: Vec<PointId>,
    /// Point id -> local index.
    pub local_of: FastMap<PointId, usize>,
    /// The region's outer edges (unordered).
    pub ring: FastSet<(PointId, PointId)>,
    /// Points on the ring inside the canvas: only part of their neighbourhood is in the region.
    pub partial: FastSet<PointId>,
    /// The ring and the old boundaries inside it: the local triangulation's constraints.
    pub constraints: BTreeSet<(PointId, PointId)>,
    /// The directed edges of the region's triangles. An edge is inside the region when the
    /// region also holds its reverse; only the ring's edges need a triangle's neighbour to tell
    /// the canvas border from the mesh outside.
    pub directed: FastSet<(PointId, PointId)>,
    /// The old boundary edges with the region on both sides.
    pub boundaries_inside: FastSet<(PointId, PointId)>,
    /// The region's points' old arcs by local index, looked up once.
    pub old_arcs_of: Vec<Option<&'a ColorArcs>>,
    /// The region's points' entries into the old mesh by local index, looked up once: walk
    /// hints when colouring, and whether an entry is still valid when writing back.
    pub old_entry: Vec<Option<TriId>>,
    /// The old points that the stroke covers fully and that nothing outside that area
    /// touches, sorted: removed with their boundary edges and arcs (see [`Region::find`]).
    pub removed: Vec<PointId>,
    /// The kept boundary neighbours of removed points (with repeats).
    pub removed_neighbours: Vec<PointId>,
    /// The old canvas's next point id: the first id of a new point.
    pub base: usize,
}

impl<'a> Region<'a> {
    /// Every triangle near the stroke, and the full star of each of their points, so that every
    /// point whose arcs can change keeps its whole neighbourhood inside the region (or, with
    /// `whole`, every triangle of the canvas).
    ///
    /// With `opaque` (the brush's alpha is 1), nothing under the stroke's full cover can be seen
    /// any more: the interior is not recoloured but retriangulated with the rest, and those of
    /// its points that are corners of interior triangles only (their whole star lies where the
    /// stroke covers fully and no contour comes near) are left out of the local triangulation,
    /// with their boundary edges: they are removed from the canvas. Deciding that reads each
    /// interior triangle once and walks nowhere, so the more old geometry an opaque stroke
    /// covers, the more it removes and the less the canvas keeps.
    pub fn find(
        canvas: &'a Canvas,
        contours: &Contours,
        field: &StrokeField,
        whole: bool,
        opaque: bool,
    ) -> Result<Region<'a>, CanvasError> {
        let old_mesh = &canvas.mesh;
        let (mut tris, mut interior) = if whole {
            let all = old_mesh.iter().map(|(id, t)| (id, *t)).collect();
            (all, Interior::default())
        } else {
            affected_region(canvas, contours, Some(field))?
        };
        let mut removed = Vec::new();
        if opaque && !interior.tris.is_empty() {
            let touched: FastSet<PointId> = tris.values().flat_map(|t| t.corners).collect();
            let interior = std::mem::take(&mut interior);
            removed = interior.points;
            removed.retain(|v| !touched.contains(v));
            tris.extend(interior.tris);
        }
        let gone: FastSet<PointId> = removed.iter().copied().collect();
        let removed_neighbours: Vec<PointId> = removed
            .iter()
            .filter_map(|g| canvas.arcs.get(g))
            .flat_map(|a| a.keys().flatten())
            .filter(|u| !gone.contains(u))
            .collect();
        let mut local_ids: Vec<PointId> = tris
            .values()
            .flat_map(|t| t.corners)
            .filter(|v| !gone.contains(v))
            .collect();
        local_ids.sort_unstable();
        local_ids.dedup();
        let local_of: FastMap<PointId, usize> =
            local_ids.iter().enumerate().map(|(i, &g)| (g, i)).collect();
        let mut ring: FastSet<(PointId, PointId)> = FastSet::default();
        let mut partial: FastSet<PointId> = FastSet::default();
        let mut constraints: BTreeSet<(PointId, PointId)> = BTreeSet::new();
        let directed: FastSet<(PointId, PointId)> = tris
            .values()
            .flat_map(|t| (0..3).map(move |k| t.edge(k)))
            .collect();
        let mut boundaries_inside: FastSet<(PointId, PointId)> = FastSet::default();
        // The arcs' keys are the points' boundary neighbours, which tells the old boundaries
        // inside the region without a lookup per edge.
        let old_arcs_of: Vec<Option<&ColorArcs>> =
            local_ids.iter().map(|g| canvas.arcs.get(g)).collect();
        let is_boundary = |a: PointId, b: PointId| {
            old_arcs_of[local_of[&a]].is_some_and(|arcs| arcs.keys().flatten().any(|u| u == b))
        };
        for t in tris.values() {
            for k in 0..3 {
                let (a, b) = t.edge(k);
                let key = (a.min(b), a.max(b));
                if gone.contains(&a) || gone.contains(&b) {
                    // Inside the removed area (a removed point's whole star is in the region).
                    continue;
                }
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
        let old_entry = local_ids
            .iter()
            .map(|g| old_mesh.vertex_tri.get(g).copied())
            .collect();
        Ok(Region {
            tris,
            interior,
            local_ids,
            local_of,
            ring,
            partial,
            constraints,
            directed,
            boundaries_inside,
            old_arcs_of,
            old_entry,
            removed,
            removed_neighbours,
            base: canvas.next_point.index(),
        })
    }

    /// The number of old points in the local triangulation (their local indices come first).
    pub fn old_count(&self) -> usize {
        self.local_ids.len()
    }

    /// The point id of local index `l`: an old point's, or the next free id for a new one.
    pub fn gid(&self, l: usize) -> PointId {
        let old_count = self.local_ids.len();
        if l < old_count {
            self.local_ids[l]
        } else {
            PointId((self.base + l - old_count) as u32)
        }
    }

    /// The local triangulation of the region's old points and constraints.
    pub fn triangulate(&self, canvas: &Canvas) -> Result<Cdt, CanvasError> {
        let verts: Vec<Point2<f64>> = self
            .local_ids
            .iter()
            .map(|g| to_point(canvas.points[g]))
            .collect();
        let cons: Vec<[usize; 2]> = self
            .constraints
            .iter()
            .map(|(a, b)| [self.local_of[a], self.local_of[b]])
            .collect();
        let mut conflicts = 0usize;
        let cdt = Cdt::try_bulk_load_cdt(verts, cons, |_| conflicts += 1)
            .map_err(|e| CanvasError::Triangulation(format!("{e:?}")))?;
        if conflicts > 0 || cdt.num_vertices() != self.old_count() {
            return Err(CanvasError::Triangulation(
                "the region to retriangulate is not planar".into(),
            ));
        }
        Ok(cdt)
    }

    /// The old mesh as walks from inside the region see it (colours under new points, the
    /// falloff's refinement): they stay almost entirely inside it.
    pub fn view<'r>(&'r self, mesh: &'r Mesh, size: DVec2) -> RegionView<'r> {
        RegionView {
            mesh,
            size,
            tris: &self.tris,
            directed: &self.directed,
            boundaries_inside: &self.boundaries_inside,
        }
    }
}

/// The old mesh as seen from inside the region: the region's triangles and the old boundaries
/// inside it from local hash maps (a lookup there is a fraction of one in the persistent maps),
/// the mesh for anything outside. The answers are the mesh's own, so walks take the same steps.
pub(super) struct RegionView<'a> {
    mesh: &'a Mesh,
    size: DVec2,
    tris: &'a FastMap<TriId, Tri>,
    /// The directed edges of the region's triangles.
    directed: &'a FastSet<(PointId, PointId)>,
    /// The old boundary edges with the region on both sides.
    boundaries_inside: &'a FastSet<(PointId, PointId)>,
}

impl Walk for RegionView<'_> {
    fn mesh(&self) -> &Mesh {
        self.mesh
    }
    fn tri(&self, t: TriId) -> Option<&Tri> {
        self.tris.get(&t).or_else(|| self.mesh.tris.get(&t))
    }
    /// Beside the point nearest to `p` on the spatial index (the first triangle of the mesh,
    /// which the default takes, can be a canvas away).
    fn start(&self, p: DVec2) -> Option<TriId> {
        self.mesh.hint(p, self.size)
    }
    fn is_boundary(&self, edges: &EdgeSet, e: (PointId, PointId)) -> bool {
        if self.directed.contains(&e) && self.directed.contains(&(e.1, e.0)) {
            self.boundaries_inside.contains(&e)
        } else {
            edges.contains(&e)
        }
    }
}

/// The old triangles to retriangulate: every triangle that meets the stroke (its contours or
/// the area they enclose), found by a flood fill from the triangle
/// under the first point of each outer contour, plus the stars of the corners on its ring.
/// With `interior`, the part of it deep inside the stroke is split off (see [`Interior`]).
pub(super) fn affected_region(
    canvas: &Canvas,
    contours: &Contours,
    interior: Option<&StrokeField>,
) -> Result<(FastMap<TriId, Tri>, Interior), CanvasError> {
    let mesh = &canvas.mesh;
    let cover = StrokeCover::new(contours);
    let mut near: FastMap<TriId, Tri> = FastMap::default();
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
    let mut rejected: FastSet<TriId> = FastSet::default();
    // Corners on an edge between a triangle that meets the stroke and one that does not: the
    // only corners whose star is not already wholly in `near` (around any other corner, every
    // triangle is in `near`, or a neighbouring pair of them would straddle such an edge).
    let mut ring: Vec<PointId> = Vec::new();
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
            if cover.meets(next.positions) {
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
        Some(field) => Interior::split_off(&mut region, &cover, field),
        None => Interior::default(),
    };
    Ok((region, interior))
}

/// The old triangles deep inside a hard stroke (or a soft stroke's core), which keep their
/// shape and only take the stroke's colour (`brush over old`, the colour the full path gives an
/// old point wholly covered by the stroke). Nothing of the stroke's geometry comes near them,
/// so triangulating them again would only find them again: on a large stroke over dense old
/// geometry that is most of the region (the zooming benchmark's slowest stroke, 36 px over dense
/// paint: 11,038 of its 16,383 triangles), and recolouring them in place costs a fraction of it.
///
/// A triangle is held when the stroke covers all of it with no contour near
/// ([`Cover::Inside`]) and it is not on the canvas border; a point is held when every triangle around it is (its whole star is in the
/// region: it is a corner of a triangle that meets the stroke) and the brush model covers it
/// fully (a soft core's contour only follows the model's to within its pruning); the interior
/// is the held triangles whose three corners are held. The rest of the region keeps the
/// interior's points on its ring: their arcs change here, and the local triangulation reads
/// them there like any other point's outside the stroke.
#[derive(Default)]
pub(super) struct Interior {
    pub tris: FastMap<TriId, Tri>,
    /// The corners of `tris`, sorted.
    pub points: Vec<PointId>,
}

impl Interior {
    fn split_off(
        region: &mut FastMap<TriId, Tri>,
        cover: &StrokeCover,
        field: &StrokeField,
    ) -> Interior {
        // A point is not held when it is a corner of a triangle that is not.
        let mut held: Vec<TriId> = Vec::new();
        let mut not_held: FastSet<PointId> = FastSet::default();
        for (&id, t) in region.iter() {
            if (0..3).all(|k| t.neighbour(k).is_some())
                && cover.classify(t.positions) == Cover::Inside
            {
                held.push(id);
            } else {
                not_held.extend(t.corners);
            }
        }
        if held.is_empty() {
            return Interior::default();
        }
        // A soft stroke's core contour follows the model's to within its pruning: each point
        // must have the model's full cover, as the full path would compute it.
        let mut verdict: FastMap<PointId, bool> = FastMap::default();
        let mut is_held = |v: PointId, p: DVec2| {
            *verdict.entry(v).or_insert_with(|| {
                !not_held.contains(&v) && (field.is_hard() || field.model_coverage(p) >= 1.0)
            })
        };
        let mut tris = FastMap::default();
        for id in held {
            let t = &region[&id];
            if (0..3).all(|k| is_held(t.corners[k], t.positions[k])) {
                tris.insert(id, region.remove(&id).expect("a region triangle"));
            }
        }
        let mut points: Vec<PointId> = tris.values().flat_map(|t| t.corners).collect();
        points.sort_unstable();
        points.dedup();
        Interior { tris, points }
    }
}
