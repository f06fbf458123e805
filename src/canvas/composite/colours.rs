//! Phases 2 and 3 of compositing: which points change, and their new colour arcs (paper 5.2,
//! 5.3).
//!
//! **Which points change**: every point on a new constraint, every point whose boundary edges
//! changed (the ends of split boundaries), and every old point inside the stroke's outer
//! contour ([`changed_points`]).
//!
//! **Colours** ([`recolour`]): for each such point and each of its arcs, the new colour is
//! `stroke over old`, both taken as the limit at the point from inside that arc:
//!
//! ```text
//!        old boundary                  For the arc of x that holds triangle t:
//!     ------a=====x=====b------          probe = centroid(t)
//!                /|\                     old   = old canvas at x, seen from probe's side
//!               / t \  <- new stroke     alpha = stroke coverage at x, probe's side
//!              /  |  \    contour        colour = brush.with(alpha) over old
//! ```
//!
//! The old colour is read from the old snapshot's cached triangles by walking from the probe
//! towards the point without crossing a boundary ([`Mesh::limit`](super::super::mesh::Mesh)).
//! For an old point this returns its old arc colour exactly; for an intersection point it is
//! the paper's interpolation along the old boundary, on the correct side; for a new point
//! inside an old triangle it is that triangle's linear colour. One rule covers new points,
//! covered old points and intersection points (Figure 7's four colours fall out of it), and
//! stays correct where several intersection points are adjacent.

use spade::Triangulation as _;
use spade::handles::{FaceHandle, FixedVertexHandle, InnerTag};
use spade::{CdtEdge, Point2};

use super::super::arcs::MAX_ARCS;
use super::super::delta::SnapshotDelta;
use super::super::dense::Dense;
use super::super::edge_set::EdgeSet;
use super::super::hashing::FastMap;
use super::super::mesh::{Mesh, limit};
use super::super::stroke_mesh::StrokeField;
use super::super::triangulation::{Cdt, to_dvec};
use super::super::{Canvas, CanvasError, ColorArcs};
use super::region::{Region, RegionView};
use super::{centroid, over_with_coverage};
use crate::canvas::{PointId, TriId};
use crate::color::Rgba;
use crate::stroke::Stroke;
use glam::DVec2;

/// The points whose arcs the stroke changes, by local index.
pub(super) struct Changed {
    /// Per local index.
    pub is_dirty: Vec<bool>,
    /// The dirty local indices, increasing.
    pub dirty: Vec<usize>,
    /// Per local index: whether a piece of the stroke's contours ends there.
    pub on_contour: Vec<bool>,
}

/// The points whose arcs change; `None` when one of them lies on the region's ring (or is one
/// of the interior's points, which are recoloured in place), so that the local result would be
/// wrong.
pub(super) fn changed_points(
    cdt: &Cdt,
    region: &Region<'_>,
    field: &StrokeField,
    stroke: &Stroke,
    on_contour: &[usize],
) -> Option<Changed> {
    let old_count = region.old_count();
    let mut is_dirty = vec![false; cdt.num_vertices()];
    is_dirty[old_count..].fill(true);
    let mut contour_ends = vec![false; cdt.num_vertices()];
    for &v in on_contour {
        contour_ends[v] = true;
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
        let (ga, gb) = (region.gid(a), region.gid(b));
        if a >= old_count
            || b >= old_count
            || !region.constraints.contains(&(ga.min(gb), ga.max(gb)))
        {
            is_dirty[a] = true;
            is_dirty[b] = true;
        }
    }
    // The interior's points on the ring are recoloured in place (see `recolour`): no new
    // boundary can have come near them, or they would not be held.
    let in_place: Vec<usize> = region
        .interior
        .points
        .iter()
        .filter_map(|g| region.local_of.get(g).copied())
        .collect();
    if in_place.iter().any(|&l| is_dirty[l]) {
        return None;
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
    // The kept boundary neighbours of removed points lose those boundary edges.
    for u in &region.removed_neighbours {
        if let Some(&l) = region.local_of.get(u) {
            is_dirty[l] = true;
        }
    }
    let dirty: Vec<usize> = (0..is_dirty.len()).filter(|&l| is_dirty[l]).collect();
    if dirty
        .iter()
        .any(|&l| region.partial.contains(&region.gid(l)))
    {
        return None;
    }
    Some(Changed {
        is_dirty,
        dirty,
        on_contour: contour_ends,
    })
}

/// The new canvas's model, and the mesh with the new points added (its triangles are written
/// back next), with the delta recorded so far.
pub(super) struct Painted {
    pub points: Dense<PointId, DVec2>,
    pub edges: EdgeSet,
    pub arcs: Dense<PointId, ColorArcs>,
    pub mesh: Mesh,
    /// The delta against the old canvas, recorded as it is made (what `Canvas::delta_from`
    /// would find, without the structural diff a save would otherwise run).
    pub delta: SnapshotDelta,
}

/// The stroke's new points, and the new arcs and boundary edges of every changed point.
pub(super) fn recolour(
    canvas: &Canvas,
    cdt: &Cdt,
    region: &Region<'_>,
    mut colours: PointColours<'_>,
    changed: &Changed,
    refined: &FastMap<usize, Rgba>,
) -> Result<Painted, CanvasError> {
    let mut points = canvas.points.clone();
    let mut mesh = canvas.mesh.edited();
    let mut delta = SnapshotDelta::default();
    for v in cdt.vertices().skip(region.old_count()) {
        let (g, p) = (region.gid(v.fix().index()), to_dvec(v.position()));
        points.insert(g, p);
        mesh.add_point(g, p, canvas.size);
        delta.points_added.push((g, p));
    }
    let mut edges_changed: Vec<(PointId, PointId)> = Vec::new();
    let mut arcs = canvas.arcs.clone();
    let mut edges = canvas.edges.clone();
    // The removed points, their arcs, and their boundary edges (the kept neighbour of one
    // drops its arc there below, as any point whose boundary edges change).
    for &g in &region.removed {
        let p = points.remove(&g).ok_or_else(|| missing(g))?;
        let old = arcs.remove(&g).ok_or_else(|| missing(g))?;
        mesh.remove_point(g, p, canvas.size);
        for u in old.keys().flatten() {
            edges.remove(&(g.min(u), g.max(u)));
            edges_changed.push((g.min(u), g.max(u)));
        }
        delta.points_removed.push(g);
    }
    for &v in &changed.dirty {
        let g = region.gid(v);
        // Only old points have old arcs and an entry into the old mesh.
        let is_old = v < region.old_count();
        if is_old && let Some(t) = region.old_entry[v] {
            colours.hint = Some(t);
        }
        let new_arcs = colours.arcs_of(cdt, region, v, &changed.on_contour, refined)?;
        let old_arcs = if is_old { region.old_arcs_of[v] } else { None };
        // The boundary neighbours before and after (a handful: linear scans beat sets).
        let was: Vec<PointId> = old_arcs.map_or_else(Vec::new, |a| a.keys().flatten().collect());
        let now: Vec<PointId> = new_arcs.keys().flatten().collect();
        for &u in was.iter().filter(|u| !now.contains(u)) {
            edges.remove(&(g.min(u), g.max(u)));
            edges_changed.push((g.min(u), g.max(u)));
        }
        for &u in now.iter().filter(|u| !was.contains(u)) {
            edges.insert((g.min(u), g.max(u)));
            edges_changed.push((g.min(u), g.max(u)));
        }
        // An unchanged point is not written: the write would copy its tree path for nothing.
        if old_arcs != Some(&new_arcs) {
            delta.arcs_changed.push((g, new_arcs.clone()));
            arcs.insert(g, new_arcs);
        }
    }
    recolour_interior(canvas, region, colours.brush, &mut arcs, &mut delta)?;
    // Both ends of a changed boundary edge see it; only the net change counts.
    edges_changed.sort_unstable();
    edges_changed.dedup();
    for e in edges_changed {
        match (canvas.edges.contains(&e), edges.contains(&e)) {
            (true, false) => delta.edges_removed.push(e),
            (false, true) => delta.edges_added.push(e),
            _ => {}
        }
    }
    Ok(Painted {
        points,
        edges,
        arcs,
        mesh,
        delta,
    })
}

/// Where to judge which side of the stroke's contours `face` lies on. No contour crosses a
/// face, so any of its corners off the contours tells (the first of them); only a face with all
/// three corners on them needs its centroid `probe`. A centroid alone could be misjudged: that
/// of a sliver along a long contour segment lies within rounding of the segment at deep zoom.
fn side_probe(
    face: FaceHandle<'_, InnerTag, Point2<f64>, (), CdtEdge<()>, ()>,
    probe: DVec2,
    contour_ends: &[bool],
) -> DVec2 {
    face.vertices()
        .into_iter()
        .find(|v| !contour_ends[v.fix().index()])
        .map_or(probe, |v| to_dvec(v.position()))
}

fn missing(g: PointId) -> CanvasError {
    CanvasError::Triangulation(format!("point {g} has no position or colour arcs"))
}

/// The interior's points: every arc takes the stroke's colour over its own, as a covered old
/// point's arcs do in [`recolour`] (an opaque brush gives itself). Its boundaries stay.
fn recolour_interior(
    canvas: &Canvas,
    region: &Region<'_>,
    brush: Rgba,
    arcs: &mut Dense<PointId, ColorArcs>,
    delta: &mut SnapshotDelta,
) -> Result<(), CanvasError> {
    let interior = &region.interior;
    if interior.points.is_empty() {
        return Ok(());
    }
    for &g in &interior.points {
        let Some(old) = canvas.arcs.get(&g) else {
            return Err(CanvasError::Triangulation(format!(
                "point {g} has no colour arcs"
            )));
        };
        let new = ColorArcs::new(
            old.0
                .iter()
                .map(|&(k, c)| (k, over_with_coverage(brush, 1.0, c)))
                .collect(),
        );
        if *old != new {
            delta.arcs_changed.push((g, new.clone()));
            arcs.insert(g, new);
        }
    }
    delta.arcs_changed.sort_unstable_by_key(|(g, _)| *g);
    Ok(())
}

/// Colours a changed point's arcs: the walks in the old mesh share one hint, so each starts
/// where the last one ended.
pub(super) struct PointColours<'a> {
    view: &'a RegionView<'a>,
    old_edges: &'a EdgeSet,
    field: &'a StrokeField,
    brush: Rgba,
    hint: Option<TriId>,
}

impl<'a> PointColours<'a> {
    pub fn new(
        view: &'a RegionView<'a>,
        old_edges: &'a EdgeSet,
        field: &'a StrokeField,
        stroke: &Stroke,
    ) -> PointColours<'a> {
        PointColours {
            view,
            old_edges,
            field,
            brush: stroke.brush.color,
            hint: None,
        }
    }

    /// The new arcs of changed point `v` (a local index; `contour_ends` says where pieces of
    /// the stroke's contours end): one per boundary edge at it in the local triangulation, or
    /// a single unkeyed one when it has none.
    fn arcs_of(
        &mut self,
        cdt: &Cdt,
        region: &Region<'_>,
        v: usize,
        contour_ends: &[bool],
        refined: &FastMap<usize, Rgba>,
    ) -> Result<ColorArcs, CanvasError> {
        let vh = cdt.vertex(FixedVertexHandle::from_index(v));
        let (g, x) = (region.gid(v), to_dvec(vh.position()));
        let mut model = None;
        let mut color_of = |face: FaceHandle<'_, InnerTag, _, _, _, _>| {
            let probe = centroid(face.positions().map(to_dvec));
            let side = side_probe(face, probe, contour_ends);
            let coverage = self.field.coverage_at(x, side, &mut model);
            if coverage >= 1.0 && self.brush.alpha() >= 1.0 {
                // An opaque brush hides whatever was there: no need to look.
                return self.brush;
            }
            let (below, at) = limit(self.view, self.old_edges, x, probe, self.hint);
            self.hint = at;
            over_with_coverage(self.brush, coverage, below)
        };
        let mut new_arcs = Vec::new();
        for e in vh.out_edges().filter(|e| e.is_constraint_edge()) {
            let color = e.face().as_inner().map_or(Rgba::TRANSPARENT, &mut color_of);
            new_arcs.push((Some(region.gid(e.to().fix().index())), color));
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
        Ok(ColorArcs::new(new_arcs))
    }
}
