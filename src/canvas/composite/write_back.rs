//! Phase 4 of compositing: the new triangles replace the region's in the persistent mesh,
//! reusing their ids; the interior's triangles are recoloured where they are; every region
//! point gets an entry triangle; and the delta is completed.

use glam::DVec2;
use spade::Triangulation as _;
use spade::handles::{FixedFaceHandle, FixedVertexHandle, InnerTag};

use super::super::arcs::arc_key_of_corner;
use super::super::hashing::{FastMap, FastSet};
use super::super::mesh::{TRI_ID_LIMIT, Tri, Unreplaced};
use super::super::triangulation::{Cdt, orientation, sector_keys, to_dvec};
use super::super::{Canvas, CanvasError, ColorArcs};
use super::Outcome;
use super::colours::{Changed, Painted};
use super::over_with_coverage;
use super::region::Region;
use crate::canvas::{PointId, TriId};
use crate::color::Rgba;

/// Writes the local triangulation's triangles inside the ring into `painted`'s mesh and
/// returns the new canvas with its delta, or a retry where the local triangulation is folded
/// or does not tile the region.
pub(super) fn write_back(
    canvas: &Canvas,
    cdt: &Cdt,
    region: &Region<'_>,
    changed: &Changed,
    brush: Rgba,
    painted: Painted,
) -> Result<Outcome, CanvasError> {
    let Painted {
        points,
        edges,
        arcs,
        mut mesh,
        mut delta,
    } = painted;
    let gid = |l: usize| region.gid(l);
    let inside = faces_inside_ring(cdt, &region.ring, &gid, changed.dirty.iter().copied());
    if inside
        .iter()
        .any(|&f| orientation(cdt.face(f).positions().map(to_dvec)) <= 0.0)
    {
        return Ok(Outcome::Retry);
    }
    let (new_tris, locals) = new_triangles(cdt, region, changed, &points, &arcs, inside);
    // The interior keeps its triangles (ids, corners, neighbours), recoloured like its points'
    // arcs, before the region's new triangles are linked to them.
    let interior = &region.interior;
    let mut interior_ids: Vec<TriId> = interior.tris.keys().copied().collect();
    interior_ids.sort_unstable();
    let Some(recoloured) =
        mesh.recolour(&interior_ids, |below| over_with_coverage(brush, 1.0, below))
    else {
        return Ok(Outcome::Retry);
    };
    // The new triangles overlapping, or not meeting the mesh along the ring, would be a bug
    // in the local triangulation; like the folds above, the stroke is redone.
    let replaced = match mesh.replace(&region.tris, new_tris, canvas.size) {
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
            .extend(recoloured.iter().map(|id| (*id, interior.tris[id].corners)));
        delta.tris_added.sort_unstable_by_key(|(id, _)| *id);
    }
    // Each region point needs one of its new triangles as its entry into the mesh; an old entry
    // that is still one of them (a triangle that kept its id) is left alone. One lookup of the
    // old entry per point.
    let corners_of: FastMap<TriId, [usize; 3]> =
        ids.iter().copied().zip(locals.iter().copied()).collect();
    let mut first: Vec<Option<TriId>> = vec![None; cdt.num_vertices()];
    for (&t, local) in ids.iter().zip(&locals) {
        for &l in local {
            first[l].get_or_insert(t);
        }
    }
    for (l, t) in first.into_iter().enumerate() {
        let Some(t) = t else { continue };
        let g = gid(l);
        let old = if l < region.old_count() {
            region.old_entry[l]
        } else {
            None
        };
        let still = old.is_some_and(|old| {
            interior.tris.contains_key(&old) || corners_of.get(&old).is_some_and(|c| c.contains(&l))
        });
        if !still && old != Some(t) {
            mesh.vertex_tri.insert(g, t);
            delta.vertex_tri.push((g, t));
        }
    }
    delta.next_tri = mesh.next_tri;
    let next_point = PointId((region.base + cdt.num_vertices() - region.old_count()) as u32);
    delta.next_point = Some(next_point);
    Ok(Outcome::Done(Box::new((
        Canvas {
            size: canvas.size,
            background: canvas.background,
            points,
            edges,
            arcs,
            next_point,
            mesh,
            painted: canvas.painted.clone(),
            simplify: canvas.simplify,
        },
        delta,
    ))))
}

/// The new triangles (unlinked, with every corner's colour resolved) and their corners' local
/// indices, for the faces `inside` the ring.
fn new_triangles(
    cdt: &Cdt,
    region: &Region<'_>,
    changed: &Changed,
    points: &super::super::Dense<PointId, DVec2>,
    arcs: &super::super::Dense<PointId, ColorArcs>,
    inside: Vec<FixedFaceHandle<InnerTag>>,
) -> (Vec<Tri>, Vec<[usize; 3]>) {
    let gid = |l: usize| region.gid(l);
    let keys = sector_keys(cdt);
    let is_dirty = &changed.is_dirty;
    let mut new_tris = Vec::with_capacity(inside.len());
    let mut locals = Vec::with_capacity(inside.len());
    // Per local point: its arcs, their colour if they all have one, and (for the other points
    // whose star is not all local) its boundary neighbours' positions, looked up once instead of
    // once per corner.
    type Around<'m> = (&'m ColorArcs, Option<Rgba>, Vec<(PointId, DVec2)>);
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
    (new_tris, locals)
}

/// The faces of the local triangulation inside the region's ring: a flood fill that never
/// crosses a ring edge, from a face at each of `seeds` (points strictly inside the region). The
/// region can have several parts, one per piece of a stroke that the canvas border cut apart,
/// so every seed starts its own fill.
fn faces_inside_ring(
    cdt: &Cdt,
    ring: &FastSet<(PointId, PointId)>,
    gid: &impl Fn(usize) -> PointId,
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
