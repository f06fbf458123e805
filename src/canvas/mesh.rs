//! The persistent triangulation cached with every snapshot.
//!
//! Triangles live in persistent maps ([`Dense`] tries by id, `imbl` for the spatial index), so
//! a snapshot shares every triangle that a stroke did not touch with its parent, and cloning a
//! snapshot is O(1):
//!
//! * `tris`: triangle id -> the three point ids (counter-clockwise in (x, y)) and the resolved
//!   colour of each corner. Ids are handed out in creation order, each stroke's run along the
//!   Z-order curve of its new triangles' centroids, so the triangles one stroke creates sit side
//!   by side in the tree, and so do those of one place among them: a later stroke copies the
//!   few tree nodes along its own run, plus the nodes of the older triangles it changes or
//!   removes (see `Mesh::replace`), and those are few because the ones it covers lie together.
//!   Keys that follow space globally were measured and lost: fresh triangles keyed by the
//!   Z-order cell of their centroid (2^20 cells a side, a serial within each) made the
//!   1000-stroke benchmark's p95 commit 9.5 -> 13.8 ms and p99 24 -> 40 ms, because a stroke's
//!   new triangles then land in thousands of leaves among older ones instead of one appended
//!   run.
//!   Each triangle also holds its three neighbours' ids, so a walk (point location, the
//!   side-aware colour limit of compositing, the region flood) steps from triangle to triangle
//!   with one lookup per step. A separate map from directed edges to triangles would cost three
//!   more persistent writes per new triangle; neighbours in the triangle cost a write only to
//!   the old triangles just outside a stroke's region, whose neighbour across the ring changed.
//! * `vertex_tri`: point id -> one triangle incident to it.
//! * `spatial`: every eighth point (the ids divisible by `SPATIAL_STRIDE`) ordered along a
//!   Z-order (Morton) curve of their quantised positions. It is the spatial index: it has every
//!   scale at once, so a stroke at zoom 10^12 finds its neighbours as quickly as one at zoom 1,
//!   and keys that follow space mean the points a stroke adds land in neighbouring tree nodes. A
//!   query takes the nearest key along the curve as the start of a walk, which then reaches the
//!   target in a few steps. A point's id says whether it is indexed, so a snapshot rebuilt from
//!   a file has the same index. Point ids are handed out in runs (a stroke's points are
//!   consecutive), so every stroke of eight points or more has some of its own points indexed,
//!   and a walk typically starts a few triangles farther than from the nearest point of all
//!   (the output of the benchmarks did not change); one write in eight is what a stroke's new
//!   points cost the index.

use std::collections::hash_map::Entry;
use std::sync::{Arc, OnceLock};

use glam::DVec2;
use imbl::OrdMap;

use super::Edge;
use super::dense::Dense;
use super::edge_set::EdgeSet;
use super::hashing::{FastMap, FastSet};
use super::ids::{PointId, TriId};
use super::triangulation::{RenderTri, barycentric, segments_cross};
use crate::color::Rgba;

/// Most triangles a walk visits before point location falls back to a scan of every triangle.
const MAX_WALK: usize = 1 << 16;

/// One point in this many (by id) is in the spatial index.
pub(crate) const SPATIAL_STRIDE: u32 = 8;

/// Whether point `id` is in the spatial index.
pub(crate) fn indexed(id: PointId) -> bool {
    id.0.is_multiple_of(SPATIAL_STRIDE)
}

/// Triangle ids stay below this (the next id may reach it), so that a neighbour fits a `u32`
/// with `u32::MAX` for none: a triangle is 120 bytes instead of 136 (its three neighbours and
/// the padding they forced), in every snapshot and every tree leaf the history keeps. Four
/// billion triangles would take half a terabyte.
pub const TRI_ID_LIMIT: TriId = TriId(u32::MAX as u64);

/// A neighbour as a triangle stores it: the id, or `u32::MAX` for none (no id reaches it, see
/// [`TRI_ID_LIMIT`]). Only [`Tri::neighbour`] and [`Tri::set_neighbour`] read and write it.
const NO_NEIGHBOUR: u32 = u32::MAX;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tri {
    /// The corners' point ids, counter-clockwise in (x, y).
    pub corners: [PointId; 3],
    /// The corners' positions (points never move, so this copy is never stale); walks read
    /// them without a lookup per corner.
    pub positions: [DVec2; 3],
    /// The corners' resolved colours.
    pub colours: [Rgba; 3],
    /// `neighbours[k]`: the triangle on the other side of the edge `corners[k] -> corners[k + 1]`
    /// (read it with [`Tri::neighbour`]). Derived from the corners of all triangles; kept
    /// current by every edit of the mesh.
    neighbours: [u32; 3],
}

impl Tri {
    /// A triangle whose neighbours are yet to be linked.
    pub(crate) fn unlinked(
        corners: [PointId; 3],
        positions: [DVec2; 3],
        colours: [Rgba; 3],
    ) -> Tri {
        Tri {
            corners,
            positions,
            colours,
            neighbours: [NO_NEIGHBOUR; 3],
        }
    }

    /// The neighbour across edge `k` (`corners[k] -> corners[k + 1]`), if any.
    pub fn neighbour(&self, k: usize) -> Option<TriId> {
        let n = self.neighbours[k];
        (n != NO_NEIGHBOUR).then_some(TriId(u64::from(n)))
    }

    /// Sets the neighbour across edge `k`: an id below [`TRI_ID_LIMIT`], or none.
    pub(crate) fn set_neighbour(&mut self, k: usize, id: Option<TriId>) {
        debug_assert!(id.is_none_or(|t| t < TRI_ID_LIMIT), "triangle id {id:?}");
        self.neighbours[k] =
            id.map_or(NO_NEIGHBOUR, |t| u32::try_from(t.0).unwrap_or(NO_NEIGHBOUR));
    }

    /// Forgets every neighbour.
    pub(crate) fn unlink(&mut self) {
        self.neighbours = [NO_NEIGHBOUR; 3];
    }

    /// The directed edge `k`.
    pub fn edge(&self, k: usize) -> (PointId, PointId) {
        (self.corners[k], self.corners[(k + 1) % 3])
    }

    /// Which edge of this triangle is the directed edge `a -> b`.
    pub(crate) fn edge_index(&self, a: PointId, b: PointId) -> Option<usize> {
        (0..3).find(|&k| self.edge(k) == (a, b))
    }
}

/// Why [`Mesh::replace`] wrote nothing.
#[derive(Debug, PartialEq)]
pub(crate) enum Unreplaced {
    /// The new triangles do not tile the region (a fault of the local triangulation, which a
    /// retry of the stroke may not repeat).
    Untiled,
    /// The triangle ids would pass [`TRI_ID_LIMIT`] (no retry helps).
    OutOfIds,
}

/// What [`Mesh::replace`] did.
pub(crate) struct Replaced {
    /// The new triangles' ids, in the order they were given.
    pub ids: Vec<TriId>,
    /// Triangles gone or changed (corners or colours), by id, sorted.
    pub removed: Vec<TriId>,
    /// Triangles new or changed, with their corners, sorted by id.
    pub added: Vec<(TriId, [PointId; 3])>,
}

/// The boundaries of a replaced region and of its replacement (see [`link_replacement`]).
#[derive(Default)]
pub(crate) struct Rings {
    pub removed: Vec<(PointId, PointId)>,
    pub added: Vec<(PointId, PointId)>,
}

impl Rings {
    /// Whether the replacement's boundary is the replaced region's: the same directed edges,
    /// except along the canvas border, which a stroke that reaches it may cut at other points
    /// (there both must cover the same stretches, the same way round). Triangles that are all
    /// positively oriented and have the region's boundary cover it exactly once. Sorts both.
    pub(crate) fn match_up(
        &mut self,
        pos: &mut impl FnMut(PointId) -> Option<DVec2>,
        size: DVec2,
    ) -> bool {
        self.removed.sort_unstable();
        self.added.sort_unstable();
        if self.removed == self.added {
            return true;
        }
        let only =
            |x: &[(PointId, PointId)], y: &[(PointId, PointId)]| -> Vec<(PointId, PointId)> {
                x.iter()
                    .filter(|e| y.binary_search(e).is_err())
                    .copied()
                    .collect()
            };
        let gone = border_chain(&only(&self.removed, &self.added), pos, size);
        let new = border_chain(&only(&self.added, &self.removed), pos, size);
        gone.is_some() && gone == new
    }
}

/// Directed edges along the canvas border as maximal stretches `(side, from, to)` (sides 0-3:
/// y = 0, x = width, y = height, x = 0; positions along the side), so that two chains that cut
/// the same stretches at different points compare equal. `None` if an edge is not on the border.
fn border_chain(
    edges: &[(PointId, PointId)],
    pos: &mut impl FnMut(PointId) -> Option<DVec2>,
    size: DVec2,
) -> Option<Vec<(u8, f64, f64)>> {
    let mut pieces = Vec::with_capacity(edges.len());
    for &(a, b) in edges {
        let (p, q) = (pos(a)?, pos(b)?);
        let piece = if p.y == 0.0 && q.y == 0.0 {
            (0, p.x, q.x)
        } else if p.x == size.x && q.x == size.x {
            (1, p.y, q.y)
        } else if p.y == size.y && q.y == size.y {
            (2, p.x, q.x)
        } else if p.x == 0.0 && q.x == 0.0 {
            (3, p.y, q.y)
        } else {
            return None;
        };
        pieces.push(piece);
    }
    // Sorted along each side by their lower end; a piece continues the previous stretch when it
    // starts where that one ends, going the same way.
    pieces.sort_by(|x, y| x.0.cmp(&y.0).then(x.1.min(x.2).total_cmp(&y.1.min(y.2))));
    let mut out: Vec<(u8, f64, f64)> = Vec::with_capacity(pieces.len());
    for (side, from, to) in pieces {
        match out.last_mut() {
            Some(last) if last.0 == side && from < to && last.1 < last.2 && last.2 == from => {
                last.2 = to
            }
            Some(last) if last.0 == side && from > to && last.1 > last.2 && last.1 == to => {
                last.1 = from
            }
            _ => out.push((side, from, to)),
        }
    }
    Some(out)
}

/// The edges of a set of triangles, undirected: what [`link_among`] paired them by.
pub(crate) struct EdgesOf(FastMap<(PointId, PointId), u64>);

impl EdgesOf {
    /// Whether one of the triangles has the edge `a -> b` or `b -> a`.
    pub(crate) fn has(&self, a: PointId, b: PointId) -> bool {
        self.0.contains_key(&(a.min(b), a.max(b)))
    }
}

/// Links the neighbours of `added` (triangles with their ids; any neighbours they name are
/// forgotten) among themselves: across each edge that another of them has reversed, that one.
/// The others stay unlinked for [`link_replacement`]. `Err` names a directed edge that two of
/// them have (they overlap). Loading does this on its reading thread, and the rest on the
/// builder's; a snapshot stored whole is linked by it alone.
///
/// One map entry per undirected edge, looked up once from each side: the first triangle to
/// reach an edge leaves its place (index, edge, direction), the second links the two. Before,
/// a map of directed edges was filled and then read back from each side, twice the work.
pub(crate) fn link_among(added: &mut [(TriId, Tri)]) -> Result<EdgesOf, (PointId, PointId)> {
    // (index << 4) | (edge << 2) | (a < b) << 1 | paired
    let mut seen: FastMap<(PointId, PointId), u64> = FastMap::default();
    seen.reserve(2 * added.len());
    for i in 0..added.len() {
        // Before any later triangle links to it.
        added[i].1.unlink();
        for k in 0..3 {
            let (a, b) = added[i].1.edge(k);
            let forward = u64::from(a < b);
            match seen.entry((a.min(b), a.max(b))) {
                Entry::Vacant(e) => {
                    e.insert(((i as u64) << 4) | ((k as u64) << 2) | (forward << 1));
                }
                Entry::Occupied(mut e) => {
                    let x = *e.get();
                    // Paired already, or the same direction: a directed edge twice.
                    if x & 1 == 1 || (x >> 1) & 1 == forward {
                        return Err((a, b));
                    }
                    e.insert(x | 1);
                    let (j, kj) = ((x >> 4) as usize, ((x >> 2) & 3) as usize);
                    let (id_i, id_j) = (added[i].0, added[j].0);
                    added[i].1.set_neighbour(k, Some(id_j));
                    added[j].1.set_neighbour(kj, Some(id_i));
                }
            }
        }
    }
    Ok(EdgesOf(seen))
}

/// Links the rest of the neighbours of `added` (triangles with their ids, linked among
/// themselves by [`link_among`]), which replace the triangles `removed` of `tris` and tile the
/// same area: across each edge still unlinked lies, across the removed region's ring, the
/// removed triangle's neighbour outside, or nothing (the hull, whose edges a stroke at the
/// canvas border may split). Returns the triangles outside whose neighbour across the ring got
/// another id, updated to point back; `Err` names one of them that is missing or lacks the ring
/// edge (not possible when `tris` is a valid mesh).
///
/// With `rings`, also lists the two regions' boundaries as directed edges, unsorted: the
/// removed triangles' edges with no removed triangle across, and the added ones' with no added
/// triangle across (what loading compares to check the tiling).
pub(crate) fn link_replacement(
    tris: &Dense<TriId, Tri>,
    removed: &FastMap<TriId, Tri>,
    added: &mut [(TriId, Tri)],
    mut rings: Option<&mut Rings>,
) -> Result<FastMap<TriId, Tri>, TriId> {
    // Ring edge (as the removed region sees it) -> (removed triangle, triangle outside).
    let mut across_ring: FastMap<(PointId, PointId), (TriId, TriId)> = FastMap::default();
    for (&id, t) in removed {
        for k in 0..3 {
            match t.neighbour(k) {
                Some(o) if removed.contains_key(&o) => continue,
                Some(o) => {
                    across_ring.insert(t.edge(k), (id, o));
                }
                None => {}
            }
            if let Some(r) = rings.as_deref_mut() {
                r.removed.push(t.edge(k));
            }
        }
    }
    let mut outer: FastMap<TriId, Tri> = FastMap::default();
    for (id, t) in added.iter_mut() {
        for k in 0..3 {
            if t.neighbour(k).is_some() {
                continue; // Another added triangle.
            }
            let (a, b) = t.edge(k);
            if let Some(r) = rings.as_deref_mut() {
                r.added.push((a, b));
            }
            let across = if let Some(&(was, o)) = across_ring.get(&(a, b)) {
                // An added triangle that took the removed one's id needs no write outside.
                if was != *id {
                    let tri = match outer.entry(o) {
                        Entry::Occupied(e) => e.into_mut(),
                        Entry::Vacant(e) => e.insert(*tris.get(&o).ok_or(o)?),
                    };
                    let j = tri.edge_index(b, a).ok_or(o)?;
                    tri.set_neighbour(j, Some(*id));
                }
                Some(o)
            } else {
                None
            };
            t.set_neighbour(k, across);
        }
    }
    Ok(outer)
}

#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub(crate) tris: Dense<TriId, Tri>,
    pub(crate) vertex_tri: Dense<PointId, TriId>,
    /// (Z-order key, point id): the id keeps two points whose quantised keys coincide (a deep
    /// zoom's sub-ulp neighbours) apart.
    pub(crate) spatial: OrdMap<(u128, PointId), ()>,
    pub(crate) next_tri: TriId,
    /// Flat triangle list for renderers, built once per snapshot on first use.
    render: Arc<OnceLock<Vec<RenderTri>>>,
}

/// Position along the Z-order curve of `p` in a canvas of `size`: each coordinate quantised to
/// 64 bits of its fraction of the canvas side, bits interleaved.
pub(crate) fn morton(p: DVec2, size: DVec2) -> u128 {
    let q = |v: f64, s: f64| ((v / s).clamp(0.0, 1.0) * (u64::MAX as f64)) as u64;
    spread(q(p.x, size.x)) | (spread(q(p.y, size.y)) << 1)
}

/// The centroid of `p`, relative to its first corner so that a tiny triangle far out keeps it
/// exact.
fn triangle_centroid(p: [DVec2; 3]) -> DVec2 {
    p[0] + ((p[1] - p[0]) + (p[2] - p[0])) / 3.0
}

/// Bit `i` of `x` moved to bit `2 i` (the classic halving masks: six steps, not 64).
fn spread(x: u64) -> u128 {
    let mut r = x as u128;
    r = (r | (r << 32)) & 0x0000_0000_FFFF_FFFF_0000_0000_FFFF_FFFF;
    r = (r | (r << 16)) & 0x0000_FFFF_0000_FFFF_0000_FFFF_0000_FFFF;
    r = (r | (r << 8)) & 0x00FF_00FF_00FF_00FF_00FF_00FF_00FF_00FF;
    r = (r | (r << 4)) & 0x0F0F_0F0F_0F0F_0F0F_0F0F_0F0F_0F0F_0F0F;
    r = (r | (r << 2)) & 0x3333_3333_3333_3333_3333_3333_3333_3333;
    r = (r | (r << 1)) & 0x5555_5555_5555_5555_5555_5555_5555_5555;
    r
}

impl Mesh {
    pub fn num_triangles(&self) -> usize {
        self.tris.len()
    }

    pub fn triangles(&self) -> &[RenderTri] {
        self.render.get_or_init(|| {
            self.tris
                .values()
                .map(|t| RenderTri {
                    p: t.positions,
                    c: t.colours,
                })
                .collect()
        })
    }

    pub fn iter(&self) -> impl Iterator<Item = (TriId, &Tri)> + '_ {
        self.tris.iter()
    }

    /// A mesh of these parts, its render list not yet built.
    pub(crate) fn new(
        tris: Dense<TriId, Tri>,
        vertex_tri: Dense<PointId, TriId>,
        spatial: OrdMap<(u128, PointId), ()>,
        next_tri: TriId,
    ) -> Mesh {
        Mesh {
            tris,
            vertex_tri,
            spatial,
            next_tri,
            render: Arc::default(),
        }
    }

    /// A copy that will get its own render list (after an edit).
    pub(crate) fn edited(&self) -> Mesh {
        Mesh {
            render: Arc::new(OnceLock::new()),
            ..self.clone()
        }
    }

    pub(crate) fn add_point(&mut self, id: PointId, p: DVec2, size: DVec2) {
        if indexed(id) {
            self.spatial.insert((morton(p, size), id), ());
        }
    }

    /// Forgets point `id` at `p` (its triangles are gone already): its entry and its place in
    /// the spatial index.
    pub(crate) fn remove_point(&mut self, id: PointId, p: DVec2, size: DVec2) {
        self.vertex_tri.remove(&id);
        if indexed(id) {
            self.spatial.remove(&(morton(p, size), id));
        }
    }

    /// The mesh of a complete triangulation: `tris` get ids `0, 1, 2, ...` in order, their
    /// neighbours are linked, and every point's entry is the last triangle listing it. `None` if
    /// a directed edge occurs twice (not a triangulation).
    pub(crate) fn with_triangles(mut self, tris: Vec<Tri>) -> Option<Mesh> {
        if self.next_tri.plus(tris.len() as u64) > TRI_ID_LIMIT {
            return None;
        }
        let mut tris: Vec<(TriId, Tri)> = tris
            .into_iter()
            .enumerate()
            .map(|(i, t)| (self.next_tri.plus(i as u64), t))
            .collect();
        link_among(&mut tris).ok()?;
        link_replacement(&self.tris, &FastMap::default(), &mut tris, None).ok()?;
        self.next_tri = self.next_tri.plus(tris.len() as u64);
        for (id, t) in tris {
            for v in t.corners {
                self.set_vertex_tri(v, id);
            }
            self.tris.insert(id, t);
        }
        Some(self)
    }

    pub(crate) fn set_vertex_tri(&mut self, v: PointId, t: TriId) {
        if self.vertex_tri.get(&v) != Some(&t) {
            self.vertex_tri.insert(v, t);
        }
    }

    /// Replaces the triangles `old` (a region of this mesh) by `new`, which tile the same area
    /// (their neighbours need not be linked), and returns the new triangles' ids with the
    /// change as a snapshot delta sees it (see [`Replaced`]). Nothing is written when `new`
    /// overlaps itself, does not have the region's boundary (on a canvas of `size`, see
    /// [`Rings::match_up`]), or the region's ring does not match the mesh around it
    /// ([`Unreplaced::Untiled`]), or when the triangle ids would pass [`TRI_ID_LIMIT`]
    /// ([`Unreplaced::OutOfIds`]).
    ///
    /// Most of a region's triangles come back with the same corners (those outside the stroke,
    /// and under it wherever no new boundary passes): such a triangle keeps its old id, and when
    /// its colours and neighbours did not change either, it is not written at all. Each write
    /// into these persistent maps copies a path of tree nodes, so skipping the unchanged ones is
    /// most of the cost of a large stroke. A new triangle on the region's ring (or the canvas
    /// border) takes the id of the old one that had the same outer edge; the others take fresh
    /// ids in the Z-order of their centroids, and the old ids left over are removed. The
    /// triangles just outside the region are rewritten only where their neighbour across the
    /// region's ring got another id.
    pub(crate) fn replace(
        &mut self,
        old: &FastMap<TriId, Tri>,
        new: Vec<Tri>,
        size: DVec2,
    ) -> Result<Replaced, Unreplaced> {
        // Corners rotated so the smallest id comes first (orientation kept).
        let canonical = |v: [PointId; 3]| {
            let k = (0..3).min_by_key(|&k| v[k]).expect("three corners");
            [v[k], v[(k + 1) % 3], v[(k + 2) % 3]]
        };
        let mut by_corners: FastMap<[PointId; 3], TriId> = old
            .iter()
            .map(|(&id, t)| (canonical(t.corners), id))
            .collect();
        let mut kept: Vec<Option<TriId>> = new
            .iter()
            .map(|t| by_corners.remove(&canonical(t.corners)))
            .collect();
        // A new triangle on the region's ring takes the id of the old one that had the same
        // ring edge, where that one is spare: the triangle outside then still names its
        // neighbour right and is not written (each write copies a tree leaf that the history
        // keeps). The canvas border counts as ring, so that a collapse's fan (every one of its
        // triangles has an edge of the star's link) takes only ids its star had: the next id
        // then moves on by no more than the triangles a snapshot adds and two for each point
        // simplification removes, which a delta is checked against. The rest take fresh ones
        // (below).
        let mut ring_owner: FastMap<(PointId, PointId), TriId> = FastMap::default();
        for &id in by_corners.values() {
            let t = &old[&id];
            for k in 0..3 {
                if t.neighbour(k).is_none_or(|o| !old.contains_key(&o)) {
                    ring_owner.insert(t.edge(k), id);
                }
            }
        }
        let mut free: FastSet<TriId> = by_corners.values().copied().collect();
        for (slot, t) in kept.iter_mut().zip(&new) {
            if slot.is_none() {
                *slot = (0..3)
                    .filter_map(|k| ring_owner.get(&t.edge(k)))
                    .copied()
                    .find(|id| free.remove(id));
            }
        }
        let mut spare: Vec<TriId> = free.into_iter().collect();
        spare.sort_unstable();
        let spare = spare.into_iter();
        // The others take fresh ids along the Z-order curve of their centroids, so that ids
        // follow space within the run a stroke appends: a later stroke over part of this one
        // finds its triangles in few tree leaves, and each leaf it writes into is copied whole
        // for the history. Spare ids are not handed out again: they lie scattered by age, and
        // a new triangle in one would tie that old leaf to this stroke's place.
        let mut unassigned: Vec<(u128, usize)> = (0..new.len())
            .filter(|&i| kept[i].is_none())
            .map(|i| (morton(triangle_centroid(new[i].positions), size), i))
            .collect();
        unassigned.sort_unstable();
        let fresh = unassigned.len() as u64;
        if self.next_tri.plus(fresh) > TRI_ID_LIMIT {
            return Err(Unreplaced::OutOfIds);
        }
        for (n, (_, i)) in unassigned.into_iter().enumerate() {
            kept[i] = Some(self.next_tri.plus(n as u64));
        }
        let next_tri = self.next_tri.plus(fresh);
        let ids: Vec<TriId> = kept.into_iter().flatten().collect();
        debug_assert_eq!(ids.len(), new.len(), "every new triangle has an id");

        let mut new: Vec<(TriId, Tri)> = ids.iter().copied().zip(new).collect();
        link_among(&mut new).map_err(|_| Unreplaced::Untiled)?;
        let mut rings = Rings::default();
        let outer = link_replacement(&self.tris, old, &mut new, Some(&mut rings))
            .map_err(|_| Unreplaced::Untiled)?;
        // New triangles that leave part of the region uncovered (soak SEED=67: a thin stroke
        // whose local triangulation dropped a point's whole fan) would leave the triangles
        // outside naming neighbours that are gone: the stroke is redone instead.
        let mut corners: Option<FastMap<PointId, DVec2>> = None;
        let mut pos = |v: PointId| {
            corners
                .get_or_insert_with(|| {
                    old.values()
                        .chain(new.iter().map(|(_, t)| t))
                        .flat_map(|t| t.corners.into_iter().zip(t.positions))
                        .collect()
                })
                .get(&v)
                .copied()
        };
        if !rings.match_up(&mut pos, size) {
            return Err(Unreplaced::Untiled);
        }

        // One pass over the new triangles for both the writes and what a delta lists: a
        // triangle whose corners or colours changed is removed and added again, one whose
        // neighbours alone changed is written but not listed (see `delta`).
        #[derive(Clone, Copy, PartialEq)]
        enum Kind {
            Relinked,
            Changed,
            New,
        }
        let mut writes: Vec<(TriId, Tri, Kind)> = Vec::with_capacity(new.len() + outer.len());
        for (id, t) in new {
            let kind = match old.get(&id) {
                Some(was) if *was == t => continue,
                Some(was) if was.corners == t.corners && was.colours == t.colours => Kind::Relinked,
                Some(_) => Kind::Changed,
                None => Kind::New,
            };
            writes.push((id, t, kind));
        }
        writes.extend(outer.into_iter().map(|(id, t)| (id, t, Kind::Relinked)));
        // The writes are made in key order, in one pass (`Dense::write_sorted`): each tree node
        // on their paths is copied once and visited once. Sorted by key alone (moving the
        // triangles themselves around costs more than the sort), and the delta's lists come
        // out of the same pass already sorted.
        let mut order: Vec<(TriId, u32)> =
            (0..writes.len()).map(|i| (writes[i].0, i as u32)).collect();
        order.sort_unstable();
        let mut changed: Vec<TriId> = Vec::new();
        let mut added: Vec<(TriId, [PointId; 3])> = Vec::new();
        self.tris.write_sorted(order.into_iter().map(|(id, i)| {
            let (_, t, kind) = writes[i as usize];
            if kind == Kind::Changed {
                changed.push(id);
            }
            if kind != Kind::Relinked {
                added.push((id, t.corners));
            }
            (id, Some(t))
        }));
        // Gone: the spare ids left over and the changed ones.
        let mut removed: Vec<TriId> = spare.clone().chain(changed).collect();
        removed.sort_unstable();
        self.tris.write_sorted(spare.map(|id| (id, None)));
        self.next_tri = next_tri;
        Ok(Replaced {
            ids,
            removed,
            added,
        })
    }

    /// Gives the triangles `ids` (sorted, all in the mesh) the corner colours `paint` makes of
    /// their old ones, in place: same corners, same neighbours, same ids. Returns the ids of those
    /// whose colours changed (as sorted), or `None` if an id is missing.
    pub(crate) fn recolour(
        &mut self,
        ids: &[TriId],
        paint: impl Fn(Rgba) -> Rgba,
    ) -> Option<Vec<TriId>> {
        let mut changed = Vec::new();
        for &id in ids {
            let t = self.tris.get_mut(&id)?;
            let c = t.colours.map(&paint);
            if c != t.colours {
                t.colours = c;
                changed.push(id);
            }
        }
        Some(changed)
    }

    /// A triangle near `p`, to start a walk from: one incident to the point nearest to `p`
    /// along the Z-order curve.
    pub(crate) fn hint(&self, p: DVec2, size: DVec2) -> Option<TriId> {
        let key = (morton(p, size), PointId(u32::MAX));
        let near = self
            .spatial
            .get_prev(&key)
            .or_else(|| self.spatial.get_next(&key))?;
        self.vertex_tri.get(&near.0.1).copied()
    }

    /// The triangle containing `p` (on its boundary counts), by a visibility walk from `hint`;
    /// `None` outside the mesh.
    pub(crate) fn locate(&self, p: DVec2, hint: Option<TriId>) -> Option<TriId> {
        locate(self, p, hint)
    }

    /// Triangle `t`'s linear colour at `x` (see [`eval`]).
    pub(crate) fn eval(&self, t: TriId, x: DVec2) -> Rgba {
        eval(self, t, x)
    }

    /// The triangle containing `p`, by looking at every one: a walk's last resort.
    fn scan(&self, p: DVec2) -> Option<TriId> {
        self.tris.iter().find_map(|(id, t)| {
            let q = t.positions.map(|c| c - p);
            (0..3)
                .all(|k| q[k].perp_dot(q[(k + 1) % 3]) >= 0.0)
                .then_some(id)
        })
    }

    /// Every triangle incident to point `v`, found by turning around it from its entry
    /// triangle; `None` if the adjacency does not close up as it must in a valid mesh (never
    /// loops, never panics).
    pub(crate) fn star(&self, v: PointId, out: &mut Vec<TriId>) -> Option<()> {
        self.turn_around(v, |id, _| out.push(id))
    }

    /// [`Mesh::star`] with the triangles themselves, read once each.
    pub(crate) fn star_tris(&self, v: PointId, out: &mut Vec<(TriId, Tri)>) -> Option<()> {
        self.turn_around(v, |id, t| out.push((id, *t)))
    }

    /// Visits the triangles around `v` counter-clockwise from its entry triangle, and where
    /// that walk meets the hull, clockwise from the entry triangle as well.
    fn turn_around(&self, v: PointId, mut visit: impl FnMut(TriId, &Tri)) -> Option<()> {
        let start = *self.vertex_tri.get(&v)?;
        let limit = self.tris.len() + 1;
        let corner = |t: TriId| {
            let tri = self.tris.get(&t)?;
            Some((tri, tri.corners.iter().position(|&i| i == v)?))
        };
        let mut visited = 0;
        // Counter-clockwise: across the edge (previous corner -> v).
        let (mut tri, mut k) = corner(start)?;
        visit(start, tri);
        loop {
            match tri.neighbour((k + 2) % 3) {
                Some(n) if n == start => return Some(()),
                Some(n) => {
                    (tri, k) = corner(n)?;
                    visit(n, tri);
                }
                None => break,
            }
            visited += 1;
            if visited > limit {
                return None;
            }
        }
        // Hit the hull: go clockwise from the start as well.
        (tri, k) = corner(start)?;
        loop {
            match tri.neighbour(k) {
                Some(n) if n == start => return Some(()),
                Some(n) => {
                    (tri, k) = corner(n)?;
                    visit(n, tri);
                }
                None => return Some(()),
            }
            visited += 1;
            if visited > limit {
                return None;
            }
        }
    }
}

/// What a walk through the triangulation reads: the mesh itself, or a faster view of part of it
/// (compositing's region, held in a local hash map) that falls back to the mesh outside that
/// part. Both give the same answers, so a walk takes the same steps either way.
pub(crate) trait Walk {
    fn mesh(&self) -> &Mesh;
    /// Where a walk to `p` without a hint starts.
    fn start(&self, _p: DVec2) -> Option<TriId> {
        self.mesh().tris.keys().next()
    }
    fn tri(&self, t: TriId) -> Option<&Tri> {
        self.mesh().tris.get(&t)
    }
    /// Whether the edge `e` (smaller id first) is a boundary edge of `edges`.
    fn is_boundary(&self, edges: &EdgeSet, e: Edge) -> bool {
        edges.contains(&e)
    }
}

impl Walk for Mesh {
    fn mesh(&self) -> &Mesh {
        self
    }
}

/// The triangle containing `p` (on its boundary counts), by a visibility walk from `hint`;
/// `None` outside the mesh.
pub(crate) fn locate<W: Walk + ?Sized>(w: &W, p: DVec2, hint: Option<TriId>) -> Option<TriId> {
    let mut t = hint
        .filter(|&h| w.tri(h).is_some())
        .or_else(|| w.start(p))?;
    for step in 0..MAX_WALK {
        let tri = w.tri(t)?;
        let q = tri.positions.map(|c| c - p);
        // Edges whose line has p strictly on the outer side.
        let mut outside = [false; 3];
        for k in 0..3 {
            outside[k] = q[k].perp_dot(q[(k + 1) % 3]) < 0.0;
        }
        let n_out = outside.iter().filter(|&&o| o).count();
        if n_out == 0 {
            return Some(t);
        }
        // With two candidate edges, alternate the choice: this stochastic-style visibility
        // walk cannot cycle forever in a non-Delaunay triangulation.
        let pick = if n_out == 2 { step % 2 } else { 0 };
        let k = (0..3)
            .filter(|&k| outside[k])
            .nth(pick)
            .expect("counted above");
        t = tri.neighbour(k)?;
    }
    w.mesh().scan(p)
}

/// The colour field at `x` as seen from `probe`, walking from the triangle containing `probe`
/// towards `x` without crossing a boundary edge (see compositing).
pub(crate) fn limit<W: Walk + ?Sized>(
    w: &W,
    edges: &EdgeSet,
    x: DVec2,
    probe: DVec2,
    hint: Option<TriId>,
) -> (Rgba, Option<TriId>) {
    let Some(mut t) = locate(w, probe, hint) else {
        return (Rgba::TRANSPARENT, hint);
    };
    for _ in 0..MAX_WALK {
        let Some(tri) = w.tri(t) else { break };
        let pts = tri.positions;
        let bary = barycentric(pts, x);
        if bary.iter().all(|&b| b >= -1e-12) {
            break;
        }
        // Barycentric i < 0 means x is beyond the edge opposite corner i.
        let mut exit = None;
        for i in 0..3 {
            if bary[i] < 0.0 && segments_cross(probe, x, pts[(i + 1) % 3], pts[(i + 2) % 3]) {
                exit = Some(i);
                break;
            }
        }
        let i = exit.unwrap_or_else(|| {
            (0..3)
                .min_by(|&a, &b| bary[a].total_cmp(&bary[b]))
                .expect("three corners")
        });
        let (a, b) = tri.edge((i + 1) % 3);
        if w.is_boundary(edges, (a.min(b), a.max(b))) {
            break;
        }
        match tri.neighbour((i + 1) % 3) {
            Some(next) => t = next,
            None => break,
        }
    }
    (eval(w, t, x), Some(t))
}

/// Triangle `t`'s linear colour at `x`, clamped into the triangle; exactly a corner's colour at
/// that corner, so colours that do not change never drift. Transparent for a triangle that is
/// not there (a walk never asks for one).
pub(crate) fn eval<W: Walk + ?Sized>(w: &W, t: TriId, x: DVec2) -> Rgba {
    let Some(tri) = w.tri(t) else {
        return Rgba::TRANSPARENT;
    };
    let pts = tri.positions;
    if let Some(i) = pts.iter().position(|&p| p == x) {
        return tri.colours[i];
    }
    let mut weights = barycentric(pts, x).map(|b| b.max(0.0));
    let sum: f64 = weights.iter().sum();
    weights = if sum > 0.0 && sum.is_finite() {
        weights.map(|b| b / sum)
    } else {
        [1.0 / 3.0; 3]
    };
    Rgba::mix(&tri.colours, &weights)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canvas::Canvas;

    /// Two triangles sharing an edge are linked across it and nowhere else; a directed edge
    /// twice, or a third triangle on one edge, is an overlap named by its edge.
    #[test]
    fn link_among_pairs_shared_edges_and_finds_overlaps() {
        let tri = |id: u64, v: [u32; 3]| {
            let corners = v.map(PointId);
            (
                TriId(id),
                Tri::unlinked(corners, [DVec2::ZERO; 3], [Rgba::TRANSPARENT; 3]),
            )
        };
        let p = PointId;
        let mut two = vec![tri(10, [0, 1, 2]), tri(20, [2, 1, 3])];
        let edges = link_among(&mut two).unwrap();
        let n = |t: &Tri| [0, 1, 2].map(|k| t.neighbour(k).map(|id| id.0));
        assert_eq!(n(&two[0].1), [None, Some(20), None]);
        assert_eq!(n(&two[1].1), [Some(10), None, None]);
        assert!(
            edges.has(p(1), p(2))
                && edges.has(p(2), p(1))
                && edges.has(p(3), p(2))
                && !edges.has(p(0), p(3))
        );
        let mut same_way = vec![tri(0, [0, 1, 2]), tri(1, [0, 1, 3])];
        assert_eq!(link_among(&mut same_way).err(), Some((p(0), p(1))));
        let mut third = vec![tri(0, [0, 1, 2]), tri(1, [1, 0, 3]), tri(2, [1, 0, 4])];
        assert_eq!(link_among(&mut third).err(), Some((p(1), p(0))));
    }

    #[test]
    fn spread_moves_every_bit_to_twice_its_position() {
        let by_bits = |x: u64| {
            (0..64).fold(0u128, |r, bit| {
                r | ((((x >> bit) & 1) as u128) << (2 * bit))
            })
        };
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        for _ in 0..1000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            assert_eq!(spread(x), by_bits(x), "{x:#x}");
        }
        for x in [0, 1, u64::MAX, 1 << 63] {
            assert_eq!(spread(x), by_bits(x), "{x:#x}");
        }
    }

    /// A replacement must tile its region: the same triangles again are taken (and nothing is
    /// written, nothing having changed), the same less one inside or less one on the border are
    /// refused with the mesh as it was, as is one with a triangle over another.
    #[test]
    fn a_replacement_that_does_not_tile_its_region_is_refused() {
        let canvas = Canvas::blank(120.0, 80.0, Rgba::WHITE).unwrap();
        let size = canvas.size();
        let mesh = &canvas.mesh;
        let region: FastMap<TriId, Tri> = mesh.tris.iter().map(|(id, t)| (id, *t)).collect();
        let again = || -> Vec<Tri> {
            mesh.tris
                .values()
                .map(|t| Tri::unlinked(t.corners, t.positions, t.colours))
                .collect()
        };
        let mut m = mesh.clone();
        let same = m
            .replace(&region, again(), size)
            .expect("the same triangles tile it");
        assert!(same.removed.is_empty() && same.added.is_empty());
        assert!(m.tris.ptr_eq(&mesh.tris));
        // A triangle with no edge on the border.
        let inner = again().iter().position(|t| {
            (0..3).all(|k| {
                let (a, b) = (t.positions[k], t.positions[(k + 1) % 3]);
                !((a.x == b.x && (a.x == 0.0 || a.x == size.x))
                    || (a.y == b.y && (a.y == 0.0 || a.y == size.y)))
            })
        });
        let on_border = again()
            .iter()
            .position(|t| {
                (0..3).any(|k| t.positions[k].y == 0.0 && t.positions[(k + 1) % 3].y == 0.0)
            })
            .unwrap();
        for gone in [on_border, inner.expect("a triangle inside")] {
            let mut m = mesh.clone();
            let mut less = again();
            less.remove(gone);
            assert!(
                m.replace(&region, less, size).err() == Some(Unreplaced::Untiled),
                "without triangle {gone}"
            );
            assert!(m.tris.ptr_eq(&mesh.tris));
        }
        let mut m = mesh.clone();
        let mut more = again();
        more.push(more[0]);
        assert_eq!(
            m.replace(&region, more, size).err(),
            Some(Unreplaced::Untiled)
        );
        assert!(m.tris.ptr_eq(&mesh.tris));
    }

    /// A replacement that needs more fresh triangle ids than are left below the limit is
    /// refused as such (no retry helps), with the mesh as it was; one that just fits is taken.
    #[test]
    fn a_replacement_past_the_last_triangle_id_is_refused() {
        let canvas = Canvas::blank(120.0, 80.0, Rgba::WHITE).unwrap();
        let size = canvas.size();
        let (id, t) = canvas
            .mesh
            .tris
            .iter()
            .next()
            .map(|(i, t)| (i, *t))
            .unwrap();
        let region: FastMap<TriId, Tri> = [(id, t)].into_iter().collect();
        // The triangle split at its centroid (a new point): three triangles, two fresh ids.
        let m_id = PointId(1000);
        let m_pos = (t.positions[0] + t.positions[1] + t.positions[2]) / 3.0;
        let split = || -> Vec<Tri> {
            (0..3)
                .map(|k| {
                    let j = (k + 1) % 3;
                    Tri::unlinked(
                        [t.corners[k], t.corners[j], m_id],
                        [t.positions[k], t.positions[j], m_pos],
                        [t.colours[0]; 3],
                    )
                })
                .collect()
        };
        let mut m = canvas.mesh.clone();
        m.next_tri = TriId(TRI_ID_LIMIT.0 - 1);
        assert_eq!(
            m.replace(&region, split(), size).err(),
            Some(Unreplaced::OutOfIds)
        );
        assert!(m.tris.ptr_eq(&canvas.mesh.tris));
        m.next_tri = TriId(TRI_ID_LIMIT.0 - 2);
        let done = m.replace(&region, split(), size).expect("two ids are left");
        assert_eq!(done.ids.len(), 3);
        assert_eq!(m.next_tri, TRI_ID_LIMIT);
    }

    /// The memory figures depend on it: corners, positions, colours and `u32` neighbours, no
    /// padding (a leaf slot adds the `Option` tag).
    #[test]
    fn a_triangle_is_120_bytes() {
        assert_eq!(std::mem::size_of::<Tri>(), 120);
        assert_eq!(std::mem::size_of::<Option<Tri>>(), 128);
    }
}
