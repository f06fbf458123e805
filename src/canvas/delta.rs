//! Snapshot deltas: what one snapshot changed relative to its parent, for the `.tri` file.
//!
//! [`Canvas::delta_from`] lists the points, boundary edges, colour arcs, triangles and
//! vertex-entry triangles that differ between a parent and a child. It walks the persistent maps
//! with their `diff`, which skips the subtrees the two snapshots share, so it costs what the
//! stroke changed, not the size of the canvas. [`Canvas::apply_delta`] rebuilds the child on
//! clones of the parent's maps, so the rebuilt snapshot shares its structure with its parent just
//! as the painted one did.
//!
//! Triangles are stored by their corner ids only: a corner's position is its point's, its
//! colour is the colour of the arc that the paper's geometric rule picks (the rule that
//! [`Canvas::check`] verifies the cache against), and its neighbours are the triangles on the
//! other side of its edges, so a delta cannot carry a stale cache. A triangle whose neighbours
//! alone changed (it borders the region a stroke replaced) is not in the delta at all.
//!
//! Applying a delta is in two parts. `Prepared::new` reads only the parent's model (points,
//! boundary edges, arcs): it builds and checks the child's model and the added triangles with
//! their positions and corner colours. `Canvas::finish` reads the parent's triangulation: the
//! removed triangles, linking, the tiling and entry checks, the triangle writes. Loading a file
//! runs the first part on its reading thread, ahead of the thread that runs the second
//! (`io::v2`), and `Canvas::apply_prepared` makes the first part again unless it was made from
//! the parent's very trees (compared by pointer), so the result never depends on it.
//!
//! # Validation
//! A delta read from a file may be anything, so [`Canvas::apply_delta`] checks it against the
//! parent, locally, in time proportional to its size; if the parent satisfies every invariant of
//! [`super::check`], so does the child, or the delta is rejected. Besides ranges, finiteness and
//! colours, this needs:
//!
//! * each touched point's arc keys equal its boundary edges after the change (the parent's arc
//!   keys are its boundary edges, so the child's follow from the edge changes);
//! * a removed point is the parent's, every boundary edge at it is removed and none added, every
//!   triangle around it is removed, and no added triangle has it as a corner (its position is
//!   gone from the child's lookups); new points take the ids from the parent's next one on;
//! * the added triangles have positive area, no directed edge twice, and the same boundary (as
//!   directed edges) as the removed ones. Triangles that are all positively oriented and whose
//!   boundary chain is the removed region's cover every point of that region exactly once
//!   (their winding numbers add up to the region's), so the tiling stays a tiling;
//! * boundary edges stay edges of the triangulation, every point keeps a live entry triangle,
//!   and the corners of untouched triangles at recoloured points still match their arcs.

// `ok_or_else` even for error variants that look cheap: `CheckError` has variants that own heap
// data, so one built eagerly is dropped again after every lookup that succeeds (40 M
// instructions over loading the benchmark file, by callgrind).
#![allow(clippy::unnecessary_lazy_evaluations)]

use glam::DVec2;
use serde::{Deserialize, Serialize};

use super::arcs::{MAX_ARCS, arc_key_of_corner};
use super::check;
use super::dense;
use super::edge_set::{self, EdgeSet};
use super::hashing::{FastMap, FastSet};
use super::ids::{PointId, TriId};
use super::mesh::{EdgesOf, Mesh, Rings, Tri, indexed, link_among, link_replacement, morton};
use super::{Canvas, CheckError, ColorArcs, Dense, Edge};
use crate::color::Rgba;

/// The difference between a snapshot and its parent. Every list is sorted by id, strictly
/// increasing (as [`Canvas::delta_from`] produces it and [`Canvas::apply_delta`] requires).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SnapshotDelta {
    /// New points (points never move), ids from the parent's next point id on, increasing:
    /// consecutive, but for gaps where simplification removed a point the same stroke added.
    pub points_added: Vec<(PointId, DVec2)>,
    /// Points removed (an opaque stroke covered them), with their arcs and entry triangles;
    /// their boundary edges are among `edges_removed` and their triangles among
    /// `tris_removed`.
    pub points_removed: Vec<PointId>,
    pub edges_removed: Vec<Edge>,
    pub edges_added: Vec<Edge>,
    /// The complete new arc list of every point whose arcs changed, new points included.
    pub arcs_changed: Vec<(PointId, ColorArcs)>,
    pub tris_removed: Vec<TriId>,
    /// Added triangles: id and corner point ids, counter-clockwise. Positions and corner colours
    /// follow from the points and arcs.
    pub tris_added: Vec<(TriId, [PointId; 3])>,
    /// New entry triangles (point id -> one triangle incident to it), for the points whose
    /// entry changed, so that the rebuilt mesh is the painted one exactly.
    pub vertex_tri: Vec<(PointId, TriId)>,
    /// The child's next triangle id.
    pub next_tri: TriId,
    /// The child's next point id: the parent's plus the points added for a delta (`None`
    /// there means just that: format version 2 does not store it), above every point's id for
    /// a snapshot stored whole (`None`: one above the last point's).
    pub next_point: Option<PointId>,
}

impl SnapshotDelta {
    /// Number of changed items, a measure of the delta's size.
    pub fn len(&self) -> usize {
        self.points_added.len()
            + self.points_removed.len()
            + self.edges_removed.len()
            + self.edges_added.len()
            + self.arcs_changed.len()
            + self.tris_removed.len()
            + self.tris_added.len()
            + self.vertex_tri.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A painted snapshot's delta as the history keeps it until a save: the ids of what changed,
/// without the values, which the snapshot itself holds (its new points' positions, its changed
/// arcs, its added triangles' corners, its entries). A third of the memory of the delta, and
/// [`DeltaIds::expand`] gives the delta back exactly.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct DeltaIds {
    /// The new points are `points.0..points.1`.
    points: (PointId, PointId),
    points_removed: Vec<PointId>,
    edges_removed: Vec<Edge>,
    edges_added: Vec<Edge>,
    arcs_changed: Vec<PointId>,
    tris_removed: Vec<TriId>,
    tris_added: Vec<TriId>,
    vertex_tri: Vec<PointId>,
    next_tri: TriId,
    next_point: Option<PointId>,
}

impl DeltaIds {
    /// `None` if `d` lists new points out of order (not a delta compositing records).
    pub(crate) fn of(d: &SnapshotDelta) -> Option<DeltaIds> {
        let n0 = d.points_added.first().map_or(PointId(0), |p| p.0);
        let consecutive = d
            .points_added
            .iter()
            .zip(n0.0..)
            .all(|(p, id)| p.0 == PointId(id));
        consecutive.then(|| DeltaIds {
            points: (n0, PointId(n0.0 + d.points_added.len() as u32)),
            points_removed: d.points_removed.clone(),
            edges_removed: d.edges_removed.clone(),
            edges_added: d.edges_added.clone(),
            arcs_changed: d.arcs_changed.iter().map(|a| a.0).collect(),
            tris_removed: d.tris_removed.clone(),
            tris_added: d.tris_added.iter().map(|t| t.0).collect(),
            vertex_tri: d.vertex_tri.iter().map(|e| e.0).collect(),
            next_tri: d.next_tri,
            next_point: d.next_point,
        })
    }

    /// The delta again, its values read from `child` (the snapshot it made); `None` if `child`
    /// lacks one of them (it is not that snapshot).
    /// Every list is sorted, so each is read through a [`Dense::cursor`].
    pub(crate) fn expand(&self, child: &Canvas) -> Option<SnapshotDelta> {
        let (n0, n) = self.points;
        let (mut points, mut arcs) = (child.points.cursor(), child.arcs.cursor());
        let (mut tris, mut entries) = (child.mesh.tris.cursor(), child.mesh.vertex_tri.cursor());
        Some(SnapshotDelta {
            points_added: PointId::range(n0, n)
                .map(|id| Some((id, *points.get(&id)?)))
                .collect::<Option<_>>()?,
            points_removed: self.points_removed.clone(),
            edges_removed: self.edges_removed.clone(),
            edges_added: self.edges_added.clone(),
            arcs_changed: self
                .arcs_changed
                .iter()
                .map(|&id| Some((id, arcs.get(&id)?.clone())))
                .collect::<Option<_>>()?,
            tris_removed: self.tris_removed.clone(),
            tris_added: self
                .tris_added
                .iter()
                .map(|&id| Some((id, tris.get(&id)?.corners)))
                .collect::<Option<_>>()?,
            vertex_tri: self
                .vertex_tri
                .iter()
                .map(|&v| Some((v, *entries.get(&v)?)))
                .collect::<Option<_>>()?,
            next_tri: self.next_tri,
            next_point: self.next_point,
        })
    }
}

/// Why [`Canvas::delta_from`] cannot express a child as a delta of a parent.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DeltaError {
    #[error("the canvas size or background differs")]
    Canvas,
    #[error("point {0} moved, or was added below the parent's next point id")]
    PointChanged(PointId),
    #[error("point {0} lost its entry triangle")]
    EntryRemoved(PointId),
}

/// Shorthand for a delta that does not fit its parent.
fn bad(what: String) -> CheckError {
    CheckError::Delta(what)
}

impl Canvas {
    /// The changes that turn `parent` into `self`. Costs what changed (shared subtrees of the
    /// persistent maps are skipped). Fails only when the two are not parent and child in the
    /// sense of painting: a different size or background, a point moved, or added with an id
    /// the parent had already handed out.
    pub fn delta_from(&self, parent: &Canvas) -> Result<SnapshotDelta, DeltaError> {
        if self.size != parent.size || self.background != parent.background {
            return Err(DeltaError::Canvas);
        }
        let mut d = SnapshotDelta {
            next_tri: self.mesh.next_tri,
            next_point: Some(self.next_point),
            ..SnapshotDelta::default()
        };
        for item in parent.points.diff(&self.points) {
            match item {
                dense::DiffItem::Add(id, &p) if id >= parent.next_point => {
                    d.points_added.push((id, p))
                }
                dense::DiffItem::Remove(id, _) => d.points_removed.push(id),
                dense::DiffItem::Add(id, _) | dense::DiffItem::Update { key: id, .. } => {
                    return Err(DeltaError::PointChanged(id));
                }
            }
        }
        let removed = |id: PointId| d.points_removed.binary_search(&id).is_ok();
        for item in parent.edges.diff(&self.edges) {
            match item {
                edge_set::DiffItem::Add(e) => d.edges_added.push(e),
                edge_set::DiffItem::Remove(e) => d.edges_removed.push(e),
            }
        }
        for item in parent.arcs.diff(&self.arcs) {
            match item {
                dense::DiffItem::Add(id, a)
                | dense::DiffItem::Update {
                    key: id, new: a, ..
                } => d.arcs_changed.push((id, a.clone())),
                // Arcs go with their point; any other removal is listed as an empty list,
                // which keeps the count right and is rejected when applied, like any other
                // impossible change.
                dense::DiffItem::Remove(id, _) if removed(id) => {}
                dense::DiffItem::Remove(id, _) => {
                    d.arcs_changed.push((id, ColorArcs::new(Vec::new())))
                }
            }
        }
        parent
            .mesh
            .tris
            .diff_each(&self.mesh.tris, |item| match item {
                dense::DiffItem::Add(id, t) => d.tris_added.push((id, t.corners)),
                // Only its neighbours changed (one across the region's ring was replaced): they
                // follow from the other triangles.
                dense::DiffItem::Update { old, new, .. }
                    if old.corners == new.corners && old.colours == new.colours => {}
                dense::DiffItem::Update { key, new, .. } => {
                    d.tris_removed.push(key);
                    d.tris_added.push((key, new.corners));
                }
                dense::DiffItem::Remove(id, _) => d.tris_removed.push(id),
            });
        for item in parent.mesh.vertex_tri.diff(&self.mesh.vertex_tri) {
            match item {
                dense::DiffItem::Add(v, &t)
                | dense::DiffItem::Update {
                    key: v, new: &t, ..
                } => d.vertex_tri.push((v, t)),
                dense::DiffItem::Remove(v, _) if removed(v) => {}
                dense::DiffItem::Remove(v, _) => return Err(DeltaError::EntryRemoved(v)),
            }
        }
        Ok(d)
    }

    /// This snapshot stored whole: a delta from an empty canvas of its size, what a file holds
    /// for a snapshot that has no parent to be a delta of. [`Canvas::from_whole`] rebuilds it.
    pub fn to_whole(&self) -> SnapshotDelta {
        self.delta_from(&Canvas::empty(self.size, self.background))
            .expect("an empty canvas has nothing to change")
    }

    /// A canvas with no points at all: the parent of a snapshot stored whole. Not valid on its
    /// own (nothing tiles it).
    fn empty(size: DVec2, background: Rgba) -> Canvas {
        Canvas {
            size,
            background,
            points: Dense::new(),
            edges: EdgeSet::new(),
            arcs: Dense::new(),
            next_point: PointId(0),
            mesh: Mesh::default(),
            painted: Default::default(),
            simplify: false,
        }
    }

    /// Rebuilds a snapshot stored whole ([`Canvas::to_whole`]) and checks every invariant
    /// (module `canvas::whole`). O(size of the canvas), unlike [`Canvas::apply_delta`].
    pub fn from_whole(
        size: DVec2,
        background: Rgba,
        delta: &SnapshotDelta,
    ) -> Result<Canvas, CheckError> {
        super::whole::build(size, background, delta)
    }

    /// The child that `delta` describes, built on clones of this canvas's maps (so it shares
    /// their structure). The delta is validated against `self` (see the module docs): when
    /// `self` satisfies every invariant, the result does too, or this is an error. Never panics.
    pub fn apply_delta(&self, delta: &SnapshotDelta) -> Result<Canvas, CheckError> {
        self.apply(delta)
    }

    /// True when both the model and the cached triangulation are the same, the next point id,
    /// triangle ids, adjacency, entry triangles and the spatial index included: what a saved and reloaded
    /// snapshot must be.
    pub fn identical(&self, other: &Canvas) -> bool {
        let (a, b) = (&self.mesh, &other.mesh);
        self == other
            && self.next_point == other.next_point
            && a.next_tri == b.next_tri
            && a.tris == b.tris
            && a.vertex_tri == b.vertex_tri
            && a.spatial == b.spatial
    }

    /// Written for speed as well as safety: loading a file runs this once per snapshot. The
    /// persistent maps are written once per change and read only for parent data the delta does
    /// not carry; everything else goes through small local hash maps.
    fn apply(&self, d: &SnapshotDelta) -> Result<Canvas, CheckError> {
        let prepared = Prepared::new(&self.model(), d)?;
        self.finish(d, prepared)
    }

    /// [`Canvas::apply_delta`] with the part that needs only this canvas's model done already
    /// (on another thread, while this one built the parent): the same result and the same
    /// checks. When `prepared` was not made from this canvas's very model (or is `None`), it is
    /// made again.
    pub(crate) fn apply_prepared(
        &self,
        d: &SnapshotDelta,
        prepared: Option<Prepared>,
    ) -> Result<Canvas, CheckError> {
        self.apply_ahead(d, prepared)
    }

    /// `finish` with `prepared` when it was made from this canvas's own trees, else the whole
    /// of `apply`.
    fn apply_ahead(
        &self,
        d: &SnapshotDelta,
        prepared: Option<Prepared>,
    ) -> Result<Canvas, CheckError> {
        let ours = |p: &Prepared| {
            p.parent.size == self.size
                && p.parent.points.ptr_eq(&self.points)
                && p.parent.edges.ptr_eq(&self.edges)
                && p.parent.arcs.ptr_eq(&self.arcs)
        };
        match prepared.filter(ours) {
            Some(prepared) => self.finish(d, prepared),
            None => self.apply(d),
        }
    }

    /// The model that [`Prepared::new`] reads.
    pub(crate) fn model(&self) -> Model {
        Model {
            size: self.size,
            points: self.points.clone(),
            edges: self.edges.clone(),
            arcs: self.arcs.clone(),
            next_point: self.next_point,
        }
    }

    /// The rest of [`Canvas::apply`]: everything that reads the parent's triangulation.
    fn finish(&self, d: &SnapshotDelta, prepared: Prepared) -> Result<Canvas, CheckError> {
        let size = self.size;
        let Prepared {
            n0,
            n,
            child:
                Model {
                    points,
                    edges,
                    arcs,
                    ..
                },
            keys,
            removed_at,
            mut added,
            new_edges,
            ..
        } = prepared;
        let mut mesh = self.mesh.edited();
        // What `Mesh::add_point` does, in key order, with the duplicate test folded in.
        for (key, id) in keys {
            if mesh.spatial.insert((key, id), ()).is_some() {
                return Err(CheckError::DuplicatePoints);
            }
        }
        let mut look = Lookup::new(&self.points, &self.arcs, d, n0, n)?;
        self.next_tri_of(d)?;
        let removed = self.removed_tris(d)?;
        self.remove_points(&mut mesh, &removed_at, &removed)?;
        self.fresh_ids(&added, &removed)?;
        let at = AddedAt::new(d, self.mesh.next_tri);
        let mut rings = self.write_tris(&mut mesh, d, &at, &removed, &mut added)?;
        // The added triangles tile exactly the region of the removed ones: same boundary.
        if !rings.match_up(&mut |v| look.pos(v), size) {
            return Err(bad(
                "the added triangles do not cover exactly the removed ones".into(),
            ));
        }
        self.boundaries_kept(d, &look, &removed, &new_edges)?;
        let in_region = self.entries(d, &mesh, &at, &removed, (n0, n))?;
        // Sorted (checked in `entries`): one pass.
        mesh.vertex_tri
            .write_sorted(d.vertex_tri.iter().map(|&(v, t)| (v, Some(t))));
        recoloured_corners(d, &mesh, &mut look, &at, &in_region, &rings.removed, n0)?;
        Ok(Canvas {
            size,
            background: self.background,
            points,
            edges,
            arcs,
            next_point: n,
            mesh,
            painted: self.painted.clone(),
            simplify: self.simplify,
        })
    }

    /// The delta's next triangle id: at or above the parent's, and beyond it by at most the
    /// added triangles.
    fn next_tri_of(&self, d: &SnapshotDelta) -> Result<(), CheckError> {
        if d.next_tri < self.mesh.next_tri {
            return Err(bad(format!(
                "next triangle id {} is below the parent's {}",
                d.next_tri, self.mesh.next_tri
            )));
        }
        // Compositing hands out a fresh id only to an added triangle, so the next id moves on
        // by at most their number, and by two more for each point that simplification then
        // removed (a collapse takes two triangles away, maybe fresh ones): the removed points,
        // and the ids the stroke's new points skip. Held here, a file's triangle ids span no
        // more than a few times the triangles and points it changes: a crafted delta cannot
        // spread a few triangles over the whole id range, each in a trie leaf of its own
        // (kilobytes of memory per triangle of the file).
        let skipped = d.next_point.map_or(0, |next| {
            u64::from(next.0.saturating_sub(self.next_point.0))
                .saturating_sub(d.points_added.len() as u64)
        });
        let collapsed = 2 * (d.points_removed.len() as u64 + skipped);
        if d.next_tri.0 - self.mesh.next_tri.0 > d.tris_added.len() as u64 + collapsed {
            return Err(bad(format!(
                "next triangle id {} is more than the {} added triangles beyond the parent's {}",
                d.next_tri,
                d.tris_added.len(),
                self.mesh.next_tri
            )));
        }
        Ok(())
    }

    /// The removed triangles as the parent has them (with their neighbours).
    fn removed_tris(&self, d: &SnapshotDelta) -> Result<FastMap<TriId, Tri>, CheckError> {
        let mut removed: FastMap<TriId, Tri> = FastMap::default();
        removed.reserve(d.tris_removed.len());
        let mut parent_tris = self.mesh.tris.cursor();
        for &id in &d.tris_removed {
            let t = *parent_tris.get(&id).ok_or_else(|| {
                bad(format!(
                    "removes triangle {id}, which the parent does not have"
                ))
            })?;
            removed.insert(id, t);
        }
        Ok(removed)
    }

    /// Forgets the removed points, each of which was a corner of removed triangles only.
    fn remove_points(
        &self,
        mesh: &mut Mesh,
        removed_at: &[(PointId, DVec2)],
        removed: &FastMap<TriId, Tri>,
    ) -> Result<(), CheckError> {
        let mut star = Vec::new();
        for &(v, p) in removed_at {
            star.clear();
            self.mesh
                .star(v, &mut star)
                .ok_or_else(|| CheckError::UnusedPoint(v))?;
            if let Some(t) = star.iter().find(|t| !removed.contains_key(t)) {
                return Err(bad(format!(
                    "removes point {v}, a corner of triangle {t}, which stays"
                )));
            }
            mesh.remove_point(v, p, self.size);
        }
        Ok(())
    }

    /// Ids from the parent's next one on are fresh; an older one an added triangle takes must
    /// have been removed.
    fn fresh_ids(
        &self,
        added: &[(TriId, Tri)],
        removed: &FastMap<TriId, Tri>,
    ) -> Result<(), CheckError> {
        for &(id, _) in added {
            if id < self.mesh.next_tri
                && !removed.contains_key(&id)
                && self.mesh.tris.contains_key(&id)
            {
                return Err(bad(format!("adds triangle {id}, which already exists")));
            }
        }
        Ok(())
    }

    /// Links the added triangles' neighbours as compositing does, and writes the triangles,
    /// each list in one pass in key order: a tree node on their paths is copied (where the
    /// parent shares it) and visited once per list, not once per write. Returns the two
    /// regions' rings; where they differ, the tiling check rejects the delta.
    fn write_tris(
        &self,
        mesh: &mut Mesh,
        d: &SnapshotDelta,
        at: &AddedAt,
        removed: &FastMap<TriId, Tri>,
        added: &mut Vec<(TriId, Tri)>,
    ) -> Result<Rings, CheckError> {
        let mut rings = Rings::default();
        let outer = link_replacement(&self.mesh.tris, removed, added, Some(&mut rings))
            .map_err(CheckError::Adjacency)?;
        mesh.tris.write_sorted(
            d.tris_removed
                .iter()
                .filter(|&&id| at.find(d, id).is_none())
                .map(|&id| (id, None)),
        );
        mesh.tris.write_sorted(
            std::mem::take(added)
                .into_iter()
                .map(|(id, t)| (id, Some(t))),
        );
        let mut outer: Vec<(TriId, Tri)> = outer.into_iter().collect();
        outer.sort_unstable_by_key(|w| w.0);
        mesh.tris
            .write_sorted(outer.into_iter().map(|(id, t)| (id, Some(t))));
        mesh.next_tri = d.next_tri;
        Ok(rings)
    }

    /// Boundary edges whose triangles changed, or that are new, are still triangle edges.
    fn boundaries_kept(
        &self,
        d: &SnapshotDelta,
        look: &Lookup<'_>,
        removed: &FastMap<TriId, Tri>,
        new_edges: &EdgesOf,
    ) -> Result<(), CheckError> {
        let is_boundary =
            |a: PointId, b: PointId| look.arcs(a).is_some_and(|x| x.keys().any(|k| k == Some(b)));
        // A removed triangle's edge: the parent's triangle across it is the only other one that
        // had it, kept unless it is removed too. (Here and below the cheapest tests come first:
        // the arcs lookup is the dear one.)
        for r in removed.values() {
            for k in 0..3 {
                let (a, b) = r.edge(k);
                let kept_across = r.neighbour(k).is_some_and(|o| !removed.contains_key(&o));
                if !kept_across && !new_edges.has(a, b) && is_boundary(a, b) {
                    return Err(CheckError::EdgeNotConstrained((a.min(b), a.max(b))));
                }
            }
        }
        for &(a, b) in &d.edges_added {
            let kept = |e| self.keeps_edge(removed, e);
            if !new_edges.has(a, b) && is_boundary(a, b) && !kept((a, b)) && !kept((b, a)) {
                return Err(CheckError::EdgeNotConstrained((a.min(b), a.max(b))));
            }
        }
        Ok(())
    }

    /// Entry triangles: every point whose entry may have gone (or is new) has a live one.
    /// Returns the corners of the removed triangles (the recolouring check needs them too).
    fn entries(
        &self,
        d: &SnapshotDelta,
        mesh: &Mesh,
        at: &AddedAt,
        removed: &FastMap<TriId, Tri>,
        (n0, n): (PointId, PointId),
    ) -> Result<FastSet<PointId>, CheckError> {
        check::strictly_increasing(
            d.vertex_tri.iter().map(|&(v, _)| u64::from(v.0)),
            "entry triangles",
        )?;
        // Is `t` a live triangle of the child with corner `v`? `new`: a delta's entry, which
        // (unlike the parent's) may name an untouched triangle that lacks the point.
        let live = |v: PointId, t: TriId, new: bool| match at.find(d, t) {
            Some(i) => d.tris_added[i].1.contains(&v),
            None if removed.contains_key(&t) => false,
            None => !new || mesh.tris.get(&t).is_some_and(|x| x.corners.contains(&v)),
        };
        for &(v, t) in &d.vertex_tri {
            if v >= n || !live(v, t, true) {
                return Err(CheckError::UnusedPoint(v));
            }
        }
        // Every new point has an entry (the list is sorted, so they are its last ones).
        let new_entries = d.vertex_tri.len() - d.vertex_tri.partition_point(|e| e.0 < n0);
        if new_entries != d.points_added.len() {
            let missing = d
                .points_added
                .iter()
                .map(|p| p.0)
                .find(|v| d.vertex_tri.binary_search_by_key(v, |e| e.0).is_err());
            return Err(CheckError::UnusedPoint(missing.unwrap_or(n0)));
        }
        // The corners of the removed triangles: where the delta gives no new entry, the
        // parent's must still be live.
        let in_region: FastSet<PointId> = removed.values().flat_map(|t| t.corners).collect();
        for &v in &in_region {
            let is_removed = d.points_removed.binary_search(&v).is_ok();
            if is_removed || d.vertex_tri.binary_search_by_key(&v, |e| e.0).is_ok() {
                continue;
            }
            let t = *self
                .mesh
                .vertex_tri
                .get(&v)
                .ok_or_else(|| CheckError::UnusedPoint(v))?;
            if !live(v, t, false) {
                return Err(CheckError::UnusedPoint(v));
            }
        }
        Ok(in_region)
    }
}

/// Where triangle `id` is in a delta's list of added triangles. Fresh ids (the parent's next
/// one on) end the list, in practice one for each id (compositing hands them out in turn), so
/// most are found at their offset; any other by a search.
struct AddedAt {
    fresh_from: usize,
    next_tri: TriId,
}

impl AddedAt {
    fn new(d: &SnapshotDelta, next_tri: TriId) -> AddedAt {
        AddedAt {
            fresh_from: d.tris_added.partition_point(|&(i, _)| i < next_tri),
            next_tri,
        }
    }

    fn find(&self, d: &SnapshotDelta, id: TriId) -> Option<usize> {
        let at =
            id.0.checked_sub(self.next_tri.0)
                .and_then(|off| self.fresh_from.checked_add(usize::try_from(off).ok()?));
        match at {
            Some(at) if d.tris_added.get(at).is_some_and(|e| e.0 == id) => Some(at),
            _ => d.tris_added.binary_search_by_key(&id, |&(i, _)| i).ok(),
        }
    }
}

/// Recoloured old points: the corners of their untouched triangles must follow. A point that
/// is a corner of a removed triangle but on no edge of the removed region's boundary (`ring`)
/// had all its triangles replaced, so only the others need a walk.
fn recoloured_corners(
    d: &SnapshotDelta,
    mesh: &Mesh,
    look: &mut Lookup<'_>,
    at: &AddedAt,
    in_region: &FastSet<PointId>,
    ring: &[(PointId, PointId)],
    n0: PointId,
) -> Result<(), CheckError> {
    let ring: FastSet<PointId> = ring.iter().flat_map(|&(a, b)| [a, b]).collect();
    let mut star = Vec::new();
    for (g, _) in d.arcs_changed.iter().filter(|(g, _)| *g < n0) {
        if in_region.contains(g) && !ring.contains(g) {
            continue;
        }
        star.clear();
        mesh.star(*g, &mut star)
            .ok_or_else(|| CheckError::Star(*g))?;
        for t in star.iter().filter(|&&t| at.find(d, t).is_none()) {
            let tri = mesh.tris.get(t).ok_or_else(|| CheckError::Adjacency(*t))?;
            let k = tri
                .corners
                .iter()
                .position(|x| x == g)
                .ok_or_else(|| CheckError::Adjacency(*t))?;
            let arc = look.corner(&tri.corners, &tri.positions, k)?;
            if arc != tri.colours[k] {
                return Err(CheckError::CornerColor {
                    tri: tri.corners,
                    point: *g,
                    cached: tri.colours[k],
                    arc,
                });
            }
        }
    }
    Ok(())
}

/// What applying a delta reads of the parent besides its triangulation: its size, points,
/// boundary edges and arcs (O(1) clones).
#[derive(Clone)]
pub(crate) struct Model {
    pub size: DVec2,
    pub points: Dense<PointId, DVec2>,
    pub edges: EdgeSet,
    pub arcs: Dense<PointId, ColorArcs>,
    pub next_point: PointId,
}

/// The first part of applying a delta, which needs only the parent's [`Model`]: the child's
/// points, boundary edges and arcs, checked; and the added triangles with their positions and
/// corner colours, checked for orientation. Loading makes it on the thread that decodes the
/// file, ahead of the thread that builds the snapshots.
pub(crate) struct Prepared {
    parent: Model,
    n0: PointId,
    n: PointId,
    /// The child's points, boundary edges and arcs.
    child: Model,
    /// The new indexed points' spatial keys, sorted.
    keys: Vec<(u128, PointId)>,
    /// The removed points, increasing, with their positions.
    removed_at: Vec<(PointId, DVec2)>,
    /// With positions and corner colours, linked among themselves (not yet across the ring).
    added: Vec<(TriId, Tri)>,
    /// Their edges.
    new_edges: EdgesOf,
}

impl Prepared {
    /// The child's model, for preparing its own children.
    pub(crate) fn child_model(&self) -> Model {
        self.child.clone()
    }

    /// The first part of applying `d` to a canvas whose model is `parent`; its errors are those
    /// of [`Canvas::apply_delta`] for the checks it makes.
    pub(crate) fn new(parent: &Model, d: &SnapshotDelta) -> Result<Prepared, CheckError> {
        let n0 = parent.next_point;
        let (mut points, keys, n) = new_points(parent, d)?;
        let removed_at = removed_points(parent, d, &mut points)?;
        let (edges, change) = boundary_edges(parent, d, n)?;
        let arcs = changed_arcs(parent, d, n, points.len())?;
        let mut look = Lookup::new(&parent.points, &parent.arcs, d, n0, n)?;
        arcs_follow_edges(parent, d, &change, &mut look)?;
        let mut added = added_tris(d, &mut look, n)?;
        let new_edges =
            link_among(&mut added).map_err(|(a, b)| CheckError::Overlap((a.min(b), a.max(b))))?;
        Ok(Prepared {
            parent: parent.clone(),
            n0,
            n,
            child: Model {
                size: parent.size,
                points,
                edges,
                arcs,
                next_point: n,
            },
            removed_at,
            keys,
            added,
            new_edges,
        })
    }
}

/// Whether the delta removes point `v`.
fn removes(d: &SnapshotDelta, v: PointId) -> bool {
    d.points_removed.binary_search(&v).is_ok()
}

/// The child's points before removals, the new indexed points' spatial keys (sorted) and the
/// child's next point id.
type NewPoints = (Dense<PointId, DVec2>, Vec<(u128, PointId)>, PointId);

/// The new points: ids from the parent's next one on, consecutive, positions on the canvas.
/// Returns the child's points (before removals), the new indexed points' spatial keys, sorted,
/// and the child's next point id.
fn new_points(parent: &Model, d: &SnapshotDelta) -> Result<NewPoints, CheckError> {
    let (size, n0) = (parent.size, parent.next_point);
    if u64::from(n0.0) + d.points_added.len() as u64 > u64::from(u32::MAX) {
        return Err(CheckError::TooManyPoints);
    }
    let mut points = parent.points.clone();
    let mut spatial_keys = Vec::with_capacity(d.points_added.len());
    // Increasing from the parent's next id on; with gaps where simplification removed a point
    // the same stroke had added (the next point id then says where the run ends).
    let mut last_added: Option<PointId> = None;
    for &(id, p) in &d.points_added {
        if id < n0 || last_added.is_some_and(|last| id <= last) {
            return Err(bad(format!(
                "added point {id} should have an id above {} and from {n0} on",
                last_added.unwrap_or(n0)
            )));
        }
        last_added = Some(id);
        check::position(id, p, size)?;
        if indexed(id) {
            spatial_keys.push((morton(p, size), id));
        }
    }
    // Each list in one pass (ids increasing, checked here and below).
    points.write_sorted(d.points_added.iter().map(|&(id, p)| (id, Some(p))));
    spatial_keys.sort_unstable();
    let n = d
        .next_point
        .unwrap_or(PointId(n0.0 + d.points_added.len() as u32));
    if n < n0 || last_added.is_some_and(|last| last >= n) {
        return Err(bad(format!(
            "next point id {n} is not above the parent's {n0} and every point added"
        )));
    }
    Ok((points, spatial_keys, n))
}

/// Removed points: the parent's (with every boundary edge they had, checked with the edges),
/// taken out of `points`. Returns them, increasing, with their positions.
fn removed_points(
    parent: &Model,
    d: &SnapshotDelta,
    points: &mut Dense<PointId, DVec2>,
) -> Result<Vec<(PointId, DVec2)>, CheckError> {
    check::strictly_increasing(
        d.points_removed.iter().map(|&v| u64::from(v.0)),
        "removed points",
    )?;
    let mut removed_at = Vec::with_capacity(d.points_removed.len());
    for &v in &d.points_removed {
        let p = parent
            .points
            .get(&v)
            .ok_or_else(|| bad(format!("removes point {v}, which the parent does not have")))?;
        removed_at.push((v, *p));
    }
    points.write_sorted(d.points_removed.iter().map(|&v| (v, None)));
    Ok(removed_at)
}

/// The child's boundary edges, and the boundary neighbours they add or remove at each point
/// (sorted by point; at one neighbour a removal before an addition, as they are applied).
fn boundary_edges(
    parent: &Model,
    d: &SnapshotDelta,
    n: PointId,
) -> Result<(EdgeSet, Vec<EndChange>), CheckError> {
    let pack = |&(a, b): &Edge| (u64::from(a.0) << 32) | u64::from(b.0);
    check::strictly_increasing(d.edges_removed.iter().map(pack), "removed edges")?;
    check::strictly_increasing(d.edges_added.iter().map(pack), "added edges")?;
    let mut change: Vec<EndChange> =
        Vec::with_capacity(2 * (d.edges_removed.len() + d.edges_added.len()));
    for (list, added) in [(&d.edges_removed, false), (&d.edges_added, true)] {
        for &(a, b) in list {
            change.extend([EndChange::new(a, b, added), EndChange::new(b, a, added)]);
        }
    }
    change.sort_unstable();
    // No point gains more boundary edges than a point may have (the parent's have at most
    // that many), checked before any list is built: this bounds the work on each.
    if let Some(run) = change
        .chunk_by(|x, y| x.point() == y.point())
        .find(|run| run.iter().filter(|c| c.added()).count() > MAX_ARCS)
    {
        return Err(CheckError::TooManyArcs(run[0].point()));
    }
    // Checked as they would apply one by one (the removals first), then written in one pass.
    for e in &d.edges_removed {
        if !parent.edges.contains(e) {
            return Err(bad(format!(
                "removes boundary edge {e:?}, which the parent does not have"
            )));
        }
    }
    for &e in &d.edges_added {
        let stays = || parent.edges.contains(&e) && d.edges_removed.binary_search(&e).is_err();
        if e.0 >= e.1 || e.1 >= n || stays() || removes(d, e.0) || removes(d, e.1) {
            return Err(CheckError::BadEdge(e));
        }
    }
    for &v in &d.points_removed {
        let keeps = parent
            .arcs
            .get(&v)
            .into_iter()
            .flat_map(|a| a.keys().flatten());
        if let Some(u) = keeps.into_iter().find(|&u| {
            d.edges_removed
                .binary_search(&(v.min(u), v.max(u)))
                .is_err()
        }) {
            return Err(bad(format!(
                "removes point {v} but keeps its boundary edge to {u}"
            )));
        }
    }
    let mut edges = parent.edges.clone();
    edges.apply_sorted(&d.edges_removed, &d.edges_added);
    Ok((edges, change))
}

/// The child's colour arcs: each changed list of an existing point, valid, and one list per
/// point of the child's `points`.
fn changed_arcs(
    parent: &Model,
    d: &SnapshotDelta,
    n: PointId,
    points: usize,
) -> Result<Dense<PointId, ColorArcs>, CheckError> {
    check::strictly_increasing(
        d.arcs_changed.iter().map(|(id, _)| u64::from(id.0)),
        "changed arcs",
    )?;
    for (id, a) in &d.arcs_changed {
        if *id >= n || removes(d, *id) {
            return Err(bad(format!(
                "changes the arcs of point {id}, which does not exist"
            )));
        }
        check::arc_list(*id, a)?;
    }
    let mut arcs = parent.arcs.clone();
    arcs.write_sorted(d.arcs_changed.iter().map(|(id, a)| (*id, Some(a.clone()))));
    arcs.write_sorted(d.points_removed.iter().map(|&v| (v, None)));
    // The parent has one arc list per point; so has the child unless a list was written for
    // an id it lacks.
    if arcs.len() != points {
        return Err(CheckError::ArcCount {
            points,
            arcs: arcs.len(),
        });
    }
    Ok(arcs)
}

/// Points whose boundary edges changed must have had their arcs rewritten to match: for each
/// of them (the changed arcs' points and `change`'s, merged), the arcs are keyed by the
/// boundary neighbours after the change, and no arc is empty.
fn arcs_follow_edges(
    parent: &Model,
    d: &SnapshotDelta,
    change: &[EndChange],
    look: &mut Lookup<'_>,
) -> Result<(), CheckError> {
    let changed = merged(
        d.arcs_changed.iter().map(|(id, _)| *id),
        change.iter().map(|c| c.point()),
    );
    // Reused for every point: most have one or two keys, and a fresh set each cost more
    // than the comparison.
    let (mut expected, mut keys): (Vec<PointId>, Vec<Option<PointId>>) = (Vec::new(), Vec::new());
    // Both sorted by point: `at` walks `change` alongside.
    let mut at = 0;
    for &g in &changed {
        expected.clear();
        if let Some(a) = parent.arcs.get(&g) {
            expected.extend(a.keys().flatten());
        }
        let from = at;
        while change.get(at).is_some_and(|c| c.point() == g) {
            at += 1;
        }
        if removes(d, g) {
            // It keeps no boundary edge and gains none (checked with the edges).
            continue;
        }
        for c in &change[from..at] {
            if c.added() {
                expected.push(c.neighbour());
            } else {
                expected.retain(|&x| x != c.neighbour());
            }
        }
        expected.sort_unstable();
        expected.dedup();
        if expected.len() > MAX_ARCS {
            return Err(CheckError::TooManyArcs(g));
        }
        let a = look.arcs(g).ok_or_else(|| CheckError::BadPoint(g))?;
        check::arc_keys(g, a, &expected, &mut keys)?;
        let v = look.vertex(g)?;
        check::no_empty_arc(g, v.pos, look.around(&v))?;
    }
    Ok(())
}

/// The added triangles with their positions and corner colours: ids strictly increasing below
/// the next id (itself within the limit), corners points of the child, positively oriented.
fn added_tris(
    d: &SnapshotDelta,
    look: &mut Lookup<'_>,
    n: PointId,
) -> Result<Vec<(TriId, Tri)>, CheckError> {
    check::triangle_ids(d.next_tri)?;
    check::strictly_increasing(d.tris_removed.iter().map(|id| id.0), "removed triangles")?;
    check::strictly_increasing(d.tris_added.iter().map(|&(id, _)| id.0), "added triangles")?;
    let mut added: Vec<(TriId, Tri)> = Vec::with_capacity(d.tris_added.len());
    for &(id, v) in &d.tris_added {
        if id >= d.next_tri {
            return Err(CheckError::TriangleId {
                id,
                next: d.next_tri,
            });
        }
        let mut p = [DVec2::ZERO; 3];
        for k in 0..3 {
            p[k] = look
                .pos(v[k])
                .ok_or_else(|| CheckError::TriangulationPoints {
                    tri: v[k].index() + 1,
                    model: n.index(),
                })?;
        }
        check::positive(v, p)?;
        let mut c = [Rgba::TRANSPARENT; 3];
        for (k, ck) in c.iter_mut().enumerate() {
            *ck = look.corner(&v, &p, k)?;
        }
        added.push((id, Tri::unlinked(v, p, c)));
    }
    Ok(added)
}

/// A boundary edge's change at one of its ends: the point, its neighbour across the edge, and
/// whether the edge is added or removed. Packed into one integer so that a delta's changes sort
/// as integers (by point, then neighbour, a removal before an addition): as tuples, sorting
/// them took 131 M of the 2.6 G instructions of loading the benchmark's painting.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct EndChange(u128);

impl EndChange {
    fn new(point: PointId, neighbour: PointId, added: bool) -> EndChange {
        EndChange((u128::from(point.0) << 64) | (u128::from(neighbour.0) << 1) | u128::from(added))
    }

    fn point(self) -> PointId {
        PointId((self.0 >> 64) as u32)
    }

    fn neighbour(self) -> PointId {
        PointId((self.0 >> 1) as u32)
    }

    fn added(self) -> bool {
        self.0 & 1 == 1
    }
}

/// The ids of two non-decreasing lists, in order, each once.
fn merged(a: impl Iterator<Item = PointId>, b: impl Iterator<Item = PointId>) -> Vec<PointId> {
    let (mut a, mut b) = (a.peekable(), b.peekable());
    let mut out: Vec<PointId> = Vec::with_capacity(a.size_hint().0 + b.size_hint().0);
    loop {
        let next = match (a.peek(), b.peek()) {
            (Some(&x), Some(&y)) if x <= y => a.next(),
            (_, Some(_)) => b.next(),
            (Some(_), None) => a.next(),
            (None, None) => break,
        };
        if let Some(x) = next
            && out.last() != Some(&x)
        {
            out.push(x);
        }
    }
    out
}

impl Canvas {
    /// Whether a triangle of this (parent) canvas that a delta keeps (is not in `removed`) has
    /// the directed edge `e`: found by turning around its first point.
    fn keeps_edge(&self, removed: &FastMap<TriId, Tri>, (a, b): (PointId, PointId)) -> bool {
        let mut star = Vec::new();
        self.mesh.star(a, &mut star).is_some()
            && star.iter().any(|t| {
                !removed.contains_key(t)
                    && self
                        .mesh
                        .tris
                        .get(t)
                        .is_some_and(|x| x.edge_index(a, b).is_some())
            })
    }
}

/// What a corner colour needs to know about a point of the child, looked up once.
#[derive(Clone, Copy)]
struct Vertex<'a> {
    pos: DVec2,
    arcs: &'a ColorArcs,
    /// Its boundary neighbours and their positions: `Lookup::around_list[from..to]`.
    from: usize,
    to: usize,
}

/// Reads of the child's points and arcs during [`Canvas::apply`]: the delta's own data for what
/// it changed, the parent's maps for the rest. The new points (ids `n0..n`, most of the corners
/// of a delta's triangles) are found by their index in the delta's lists, the old points whose
/// arcs changed in a small hash map.
struct Lookup<'a> {
    points: &'a Dense<PointId, DVec2>,
    arcs: &'a Dense<PointId, ColorArcs>,
    delta: &'a SnapshotDelta,
    n0: PointId,
    /// Where the new points' arcs start in `delta.arcs_changed` (they are its last entries).
    new_arcs: usize,
    /// Old points whose arcs changed -> their index in `delta.arcs_changed`.
    arcs_at: FastMap<PointId, usize>,
    /// Old points' corner data, looked up once each.
    vertices: FastMap<PointId, Vertex<'a>>,
    /// New points' corner data, by `id - n0`.
    new_vertices: Vec<Option<Vertex<'a>>>,
    /// New points' one colour ([`ColorArcs::uniform`]) by `id - n0`, once asked (`None`: not
    /// yet): most corners are at new points, each the corner of about six triangles.
    new_uniform: Vec<Option<Option<Rgba>>>,
    around_list: Vec<(PointId, DVec2)>,
    /// Whether the new points' ids run on without gaps (then a new point's index in the
    /// delta's lists is its id minus `n0`).
    dense: bool,
}

impl<'a> Lookup<'a> {
    /// The index of new point `v` in the delta's list of added points (and of their arcs).
    fn new_index(&self, v: PointId) -> Option<usize> {
        let i = v.since(self.n0)?;
        if self.dense {
            (i < self.delta.points_added.len()).then_some(i)
        } else {
            self.delta
                .points_added
                .binary_search_by_key(&v, |p| p.0)
                .ok()
        }
    }

    /// `Err` unless the delta's changed arcs end with those of every new point, in order (what
    /// sorted, distinct ids below `n` and a child with `n` arc lists imply).
    fn new(
        points: &'a Dense<PointId, DVec2>,
        arcs: &'a Dense<PointId, ColorArcs>,
        delta: &'a SnapshotDelta,
        n0: PointId,
        n: PointId,
    ) -> Result<Lookup<'a>, CheckError> {
        let new_arcs = delta.arcs_changed.partition_point(|(id, _)| *id < n0);
        let tail = &delta.arcs_changed[new_arcs..];
        if tail.len() != delta.points_added.len()
            || n.since(n0).is_none()
            || tail
                .iter()
                .zip(&delta.points_added)
                .any(|((id, _), (v, _))| id != v)
        {
            return Err(bad("the new points' arcs are not all listed".into()));
        }
        let dense = delta
            .points_added
            .last()
            .is_none_or(|last| last.0.since(n0) == Some(delta.points_added.len() - 1));
        Ok(Lookup {
            points,
            arcs,
            delta,
            n0,
            dense,
            new_arcs,
            arcs_at: delta.arcs_changed[..new_arcs]
                .iter()
                .enumerate()
                .map(|(i, (id, _))| (*id, i))
                .collect(),
            vertices: FastMap::default(),
            new_vertices: vec![None; tail.len()],
            new_uniform: vec![None; tail.len()],
            around_list: Vec::new(),
        })
    }

    fn pos(&self, v: PointId) -> Option<DVec2> {
        if let Some(i) = self.new_index(v) {
            return self.delta.points_added.get(i).map(|&(_, p)| p);
        }
        if self.is_removed(v) {
            return None;
        }
        self.points.get(&v).copied()
    }

    /// Whether the delta removes old point `v` (its list is short, usually empty).
    fn is_removed(&self, v: PointId) -> bool {
        !self.delta.points_removed.is_empty() && self.delta.points_removed.binary_search(&v).is_ok()
    }

    fn arcs(&self, v: PointId) -> Option<&'a ColorArcs> {
        if let Some(i) = self.new_index(v) {
            return self
                .delta
                .arcs_changed
                .get(self.new_arcs + i)
                .map(|(_, a)| a);
        }
        match self.arcs_at.get(&v) {
            Some(&i) => Some(&self.delta.arcs_changed[i].1),
            None if self.is_removed(v) => None,
            None => self.arcs.get(&v),
        }
    }

    fn vertex(&mut self, v: PointId) -> Result<Vertex<'a>, CheckError> {
        let cached = match self.new_index(v) {
            Some(i) => self.new_vertices.get(i).copied().flatten(),
            None => self.vertices.get(&v).copied(),
        };
        if let Some(x) = cached {
            return Ok(x);
        }
        let pos = self.pos(v).ok_or_else(|| CheckError::BadPoint(v))?;
        let arcs = self.arcs(v).ok_or_else(|| CheckError::BadPoint(v))?;
        let from = self.around_list.len();
        for b in arcs.keys().flatten() {
            let q = self.pos(b).ok_or_else(|| CheckError::BadPoint(b))?;
            self.around_list.push((b, q));
        }
        let x = Vertex {
            pos,
            arcs,
            from,
            to: self.around_list.len(),
        };
        match self.new_index(v) {
            Some(i) => self.new_vertices[i] = Some(x),
            None => {
                self.vertices.insert(v, x);
            }
        }
        Ok(x)
    }

    fn around(&self, v: &Vertex<'a>) -> &[(PointId, DVec2)] {
        &self.around_list[v.from..v.to]
    }

    /// The colour of corner `k` of the triangle `v` with positions `p`, by the paper's geometric
    /// rule (the one [`Canvas::check`] holds the cache to).
    ///
    /// Inlined into its loops: with the corners passed by value and the colour returned
    /// through a `Result`, the calls for a load's 2.5 million corners had cost 42 M
    /// instructions.
    #[inline(always)]
    fn corner(&mut self, v: &[PointId; 3], p: &[DVec2; 3], k: usize) -> Result<Rgba, CheckError> {
        // The arc's choice only matters where the arcs differ in colour.
        let new = self.new_index(v[k]);
        let uniform = match new.and_then(|i| self.new_uniform.get(i)) {
            Some(&Some(known)) => known,
            Some(None) => {
                let known = self.arcs(v[k]).and_then(ColorArcs::uniform);
                if let Some(i) = new {
                    self.new_uniform[i] = Some(known);
                }
                known
            }
            None => self.arcs(v[k]).and_then(ColorArcs::uniform),
        };
        if let Some(c) = uniform {
            return Ok(c);
        }
        let x = self.vertex(v[k])?;
        let key = arc_key_of_corner(p[k], p[(k + 1) % 3], self.around(&x).iter().copied());
        Ok(x.arcs.color(key))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stroke::{Brush, BrushKind, Sample, Stroke, View};

    fn stroke(kind: BrushKind, radius: f64, color: Rgba, at: &[(f64, f64)]) -> Stroke {
        Stroke {
            brush: Brush {
                kind,
                radius,
                color,
            },
            view: View {
                center: DVec2::new(200.0, 200.0),
                zoom: 1.0,
                width: 400,
                height: 400,
            },
            samples: at.iter().map(|&(x, y)| Sample::new(x, y)).collect(),
        }
    }

    /// The history keeps a painted delta as ids only; expanded on the snapshot it made, it is
    /// the delta again, and on another snapshot it is not (or not at all).
    #[test]
    fn a_delta_kept_as_ids_expands_to_itself() {
        let red = Rgba([0.9, 0.1, 0.1, 1.0]);
        let a = Canvas::blank(400.0, 400.0, Rgba([1.0; 4]))
            .unwrap()
            .with_simplification(false); // DeltaIds holds only runs of new points
        let hard = stroke(
            BrushKind::Hard,
            30.0,
            red,
            &[(100.0, 100.0), (300.0, 260.0)],
        );
        let (b, d) = a.paint_with_delta(&hard).unwrap();
        let soft = BrushKind::Soft { hardness: 0.5 };
        let (c, e) = b
            .paint_with_delta(&stroke(soft, 25.0, red, &[(90.0, 260.0), (280.0, 110.0)]))
            .unwrap();
        for (delta, child) in [(&d, &b), (&e, &c)] {
            let ids = DeltaIds::of(delta).unwrap();
            assert_eq!(ids.expand(child).as_ref(), Some(delta));
        }
        assert_ne!(DeltaIds::of(&e).unwrap().expand(&b).as_ref(), Some(&e));
    }

    /// Loading prepares each delta on another thread against the parent's model as it read it;
    /// the result must not depend on whether that model is the parent's own.
    #[test]
    fn a_prepared_delta_gives_the_applied_result_whatever_model_it_was_prepared_on() {
        let red = Rgba([0.9, 0.1, 0.1, 1.0]);
        let blue = Rgba([0.1, 0.2, 0.9, 0.6]);
        let a = Canvas::blank(400.0, 400.0, Rgba([1.0; 4])).unwrap();
        let b = a
            .paint(&stroke(
                BrushKind::Hard,
                30.0,
                red,
                &[(100.0, 100.0), (300.0, 260.0)],
            ))
            .unwrap();
        let c = b
            .paint(&stroke(
                BrushKind::Soft { hardness: 0.3 },
                40.0,
                blue,
                &[(80.0, 300.0), (320.0, 120.0)],
            ))
            .unwrap();
        let d = c.delta_from(&b).unwrap();
        let applied = b.apply_delta(&d).unwrap();
        assert!(applied.identical(&c));

        // On the parent's very model: the fast path, same result.
        let own = Prepared::new(&b.model(), &d).unwrap();
        assert!(b.apply_prepared(&d, Some(own)).unwrap().identical(&c));
        // On an equal model that is not the parent's trees (the parent rebuilt otherwise, say
        // replayed): made again, same result.
        let equal = Model {
            size: b.size,
            points: b.points.iter().map(|(k, &p)| (k, p)).collect(),
            edges: b.edges.iter().collect(),
            arcs: b.arcs.iter().map(|(k, a)| (k, a.clone())).collect(),
            next_point: b.next_point,
        };
        let copy = Prepared::new(&equal, &d).unwrap();
        assert!(b.apply_prepared(&d, Some(copy)).unwrap().identical(&c));
        // On a model that differs (an old corner of an added triangle recoloured): made again
        // against the real parent, not finished with the wrong corner colours.
        let n0 = PointId(b.points.len() as u32);
        let old = d
            .tris_added
            .iter()
            .flat_map(|(_, v)| *v)
            .find(|&v| v < n0 && d.arcs_changed.binary_search_by_key(&v, |a| a.0).is_err())
            .expect("the stroke's triangles reach old points");
        let mut wrong = b.model();
        let recoloured: Vec<_> = wrong.arcs[&old]
            .0
            .iter()
            .map(|&(k, _)| (k, Rgba([0.0, 1.0, 0.0, 1.0])))
            .collect();
        wrong.arcs.insert(old, ColorArcs::new(recoloured));
        let wrong = Prepared::new(&wrong, &d).unwrap();
        assert!(
            wrong
                .added
                .iter()
                .any(|(_, t)| t.colours.contains(&Rgba([0.0, 1.0, 0.0, 1.0])))
        );
        assert!(b.apply_prepared(&d, Some(wrong)).unwrap().identical(&c));
        // The child built on the fast path holds the very trees of the model its children are
        // prepared on, so that they take the fast path too.
        let own = Prepared::new(&b.model(), &d).unwrap();
        let next = own.child_model();
        let child = b.apply_prepared(&d, Some(own)).unwrap();
        assert!(next.points.ptr_eq(&child.points));
        assert!(next.edges.ptr_eq(&child.edges));
        assert!(next.arcs.ptr_eq(&child.arcs));
        assert!(!next.points.ptr_eq(&b.points));
    }

    #[test]
    fn end_changes_sort_by_point_then_neighbour_removal_first() {
        let mut c = [
            (7, 2, true),
            (u32::MAX, u32::MAX, true),
            (7, 2, false),
            (3, 9, true),
            (7, 1, true),
        ]
        .map(|(a, b, added)| EndChange::new(PointId(a), PointId(b), added));
        c.sort_unstable();
        let fields: Vec<_> = c
            .iter()
            .map(|c| (c.point().0, c.neighbour().0, c.added()))
            .collect();
        assert_eq!(
            fields,
            [
                (3, 9, true),
                (7, 1, true),
                (7, 2, false),
                (7, 2, true),
                (u32::MAX, u32::MAX, true)
            ]
        );
        let ids = |l: &[u32]| l.iter().copied().map(PointId).collect::<Vec<_>>();
        assert_eq!(
            merged(
                ids(&[1, 3, 3, 5]).into_iter(),
                ids(&[0, 3, 6, 6]).into_iter()
            ),
            ids(&[0, 1, 3, 5, 6])
        );
        assert_eq!(merged([].into_iter(), ids(&[4]).into_iter()), ids(&[4]));
    }

    /// A delta's next triangle id moves on by at most the number of triangles it adds (fresh
    /// ids go to added triangles only), so a file's ids stay as dense as the triangles it holds.
    #[test]
    fn a_delta_may_not_move_the_next_triangle_id_beyond_its_added_triangles() {
        let a = Canvas::blank(400.0, 400.0, Rgba::WHITE).unwrap();
        let hard = stroke(
            BrushKind::Hard,
            30.0,
            Rgba([0.9, 0.1, 0.1, 1.0]),
            &[(100.0, 100.0), (300.0, 260.0)],
        );
        let (b, mut d) = a.paint_with_delta(&hard).unwrap();
        let (from, added) = (a.mesh.next_tri, d.tris_added.len() as u64);
        assert!(d.next_tri > from && d.next_tri.0 - from.0 <= added, "{d:?}");
        assert!(a.apply_delta(&d).unwrap().identical(&b));
        // As far as the added triangles go, a larger next id is a valid (other) canvas.
        d.next_tri = from.plus(added);
        assert_eq!(a.apply_delta(&d).unwrap().mesh.next_tri, from.plus(added));
        d.next_tri = from.plus(added + 1);
        let e = a.apply_delta(&d).unwrap_err().to_string();
        assert!(e.contains("beyond the parent's"), "{e}");
        // A delta that adds nothing keeps the next id.
        let mut keep = SnapshotDelta {
            next_tri: from,
            ..SnapshotDelta::default()
        };
        assert!(a.apply_delta(&keep).unwrap().identical(&a));
        keep.next_tri = from.plus(1);
        let e = a.apply_delta(&keep).unwrap_err().to_string();
        assert!(e.contains("beyond the parent's"), "{e}");
    }

    /// A delta that gives a point more boundary edges than a point may have is refused before
    /// any point's list is built, whatever its arcs say.
    #[test]
    fn a_delta_may_not_give_a_point_too_many_boundary_edges() {
        let parent = Canvas::blank(400.0, 400.0, Rgba::WHITE)
            .map(|c| c.with_simplification(false))
            .unwrap()
            .paint(&stroke(
                BrushKind::Soft { hardness: 0.2 },
                40.0,
                Rgba([0.2, 0.5, 0.2, 1.0]),
                &[(100.0, 100.0), (300.0, 250.0), (120.0, 330.0)],
            ))
            .unwrap();
        let n = parent.points().len() as u32;
        assert!(n as usize > MAX_ARCS + 10, "{n} points");
        let mut d = SnapshotDelta {
            next_tri: parent.mesh.next_tri,
            ..SnapshotDelta::default()
        };
        let existing: Vec<Edge> = parent
            .edges()
            .iter()
            .filter(|e| e.0 == PointId(0))
            .collect();
        d.edges_added = (1..n)
            .map(|b| (PointId(0), PointId(b)))
            .filter(|e| !existing.contains(e))
            .take(MAX_ARCS + 1)
            .collect();
        assert_eq!(
            parent.apply_delta(&d).err(),
            Some(CheckError::TooManyArcs(PointId(0)))
        );
        d.edges_added.truncate(3);
        assert!(!matches!(
            parent.apply_delta(&d).err(),
            Some(CheckError::TooManyArcs(_)) | None
        ));
    }
}
