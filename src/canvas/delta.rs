//! Snapshot deltas: what one snapshot changed relative to its parent, for the `.tri` file.
//!
//! [`Canvas::delta_from`] lists the points, boundary edges, colour arcs, triangles and
//! vertex-entry triangles that differ between a parent and a child. It walks the persistent maps
//! with `imbl`'s `diff`, which skips the subtrees the two snapshots share, so it costs what the
//! stroke changed, not the size of the canvas. [`Canvas::apply_delta`] rebuilds the child on
//! clones of the parent's maps, so the rebuilt snapshot shares its structure with its parent just
//! as the painted one did.
//!
//! Triangles are stored by their corner ids only: a corner's position is its point's and its
//! colour is the colour of the arc that the paper's geometric rule picks (the rule that
//! [`Canvas::check`] verifies the cache against), so a delta cannot carry a stale cache.
//!
//! # Validation
//! A delta read from a file may be anything, so [`Canvas::apply_delta`] checks it against the
//! parent, locally, in time proportional to its size; if the parent satisfies every invariant of
//! [`super::check`], so does the child, or the delta is rejected. Besides ranges, finiteness and
//! colours, this needs:
//!
//! * each touched point's arc keys equal its boundary edges after the change (the parent's arc
//!   keys are its boundary edges, so the child's follow from the edge changes);
//! * the added triangles have positive area, no directed edge twice, and the same boundary (as
//!   directed edges) as the removed ones. Triangles that are all positively oriented and whose
//!   boundary chain is the removed region's cover every point of that region exactly once
//!   (their winding numbers add up to the region's), so the tiling stays a tiling;
//! * boundary edges stay edges of the triangulation, every point keeps a live entry triangle,
//!   and the corners of untouched triangles at recoloured points still match their arcs.

use std::collections::{BTreeMap, BTreeSet, HashSet};

use glam::DVec2;
use imbl::{OrdMap, OrdSet, ordmap, ordset};
use serde::{Deserialize, Serialize};

use super::arcs::arc_key_towards;
use super::mesh::{Mesh, Tri, morton};
use super::{Canvas, CheckError, ColorArcs, Edge, MAX_CANVAS_SIZE};
use crate::color::Rgba;

/// The difference between a snapshot and its parent. Every list is sorted by id, strictly
/// increasing (as [`Canvas::delta_from`] produces it and [`Canvas::apply_delta`] requires).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SnapshotDelta {
    /// New points (points are never moved or removed), ids following the parent's.
    pub points_added: Vec<(u32, DVec2)>,
    pub edges_removed: Vec<Edge>,
    pub edges_added: Vec<Edge>,
    /// The complete new arc list of every point whose arcs changed, new points included.
    pub arcs_changed: Vec<(u32, ColorArcs)>,
    pub tris_removed: Vec<u64>,
    /// Added triangles: id and corner point ids, counter-clockwise. Positions and corner colours
    /// follow from the points and arcs.
    pub tris_added: Vec<(u64, [u32; 3])>,
    /// New entry triangles (point id -> one triangle incident to it), for the points whose
    /// entry changed, so that the rebuilt mesh is the painted one exactly.
    pub vertex_tri: Vec<(u32, u64)>,
    /// The child's next triangle id.
    pub next_tri: u64,
}

impl SnapshotDelta {
    /// Number of changed items, a measure of the delta's size.
    pub fn len(&self) -> usize {
        self.points_added.len()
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

/// Why [`Canvas::delta_from`] cannot express a child as a delta of a parent.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DeltaError {
    #[error("the canvas size or background differs")]
    Canvas,
    #[error("point {0} moved or was removed")]
    PointChanged(u32),
    #[error("point {0} lost its entry triangle")]
    EntryRemoved(u32),
}

/// Shorthand for a delta that does not fit its parent.
fn bad(what: String) -> CheckError {
    CheckError::Delta(what)
}

/// Every list of a delta is sorted by id without repeats.
fn strictly_increasing(ids: impl Iterator<Item = u64>, what: &str) -> Result<(), CheckError> {
    let mut prev = None;
    for id in ids {
        if prev.is_some_and(|p| p >= id) {
            return Err(bad(format!("{what} are not in strictly increasing order at {id}")));
        }
        prev = Some(id);
    }
    Ok(())
}

impl Canvas {
    /// The changes that turn `parent` into `self`. Costs what changed (shared subtrees of the
    /// persistent maps are skipped). Fails only when the two are not parent and child in the
    /// sense of painting: a different size or background, a point moved or removed.
    pub fn delta_from(&self, parent: &Canvas) -> Result<SnapshotDelta, DeltaError> {
        if self.size != parent.size || self.background != parent.background {
            return Err(DeltaError::Canvas);
        }
        let mut d = SnapshotDelta { next_tri: self.mesh.next_tri, ..SnapshotDelta::default() };
        for item in parent.points.diff(&self.points) {
            match item {
                ordmap::DiffItem::Add(&id, &p) => d.points_added.push((id, p)),
                ordmap::DiffItem::Update { old: (&id, _), .. } | ordmap::DiffItem::Remove(&id, _) => {
                    return Err(DeltaError::PointChanged(id));
                }
            }
        }
        for item in parent.edges.diff(&self.edges) {
            match item {
                ordset::DiffItem::Add(&e) => d.edges_added.push(e),
                ordset::DiffItem::Remove(&e) => d.edges_removed.push(e),
            }
        }
        for item in parent.arcs.diff(&self.arcs) {
            match item {
                ordmap::DiffItem::Add(&id, a) | ordmap::DiffItem::Update { new: (&id, a), .. } => {
                    d.arcs_changed.push((id, a.clone()))
                }
                // Arcs are never removed (points are not); an empty list keeps the count right
                // and is rejected when applied, like any other impossible change.
                ordmap::DiffItem::Remove(&id, _) => d.arcs_changed.push((id, ColorArcs(Vec::new()))),
            }
        }
        for item in parent.mesh.tris.diff(&self.mesh.tris) {
            match item {
                ordmap::DiffItem::Add(&id, t) => d.tris_added.push((id, t.v)),
                ordmap::DiffItem::Update { old: (&id, _), new: (_, t) } => {
                    d.tris_removed.push(id);
                    d.tris_added.push((id, t.v));
                }
                ordmap::DiffItem::Remove(&id, _) => d.tris_removed.push(id),
            }
        }
        for item in parent.mesh.vertex_tri.diff(&self.mesh.vertex_tri) {
            match item {
                ordmap::DiffItem::Add(&v, &t) | ordmap::DiffItem::Update { new: (&v, &t), .. } => {
                    d.vertex_tri.push((v, t))
                }
                ordmap::DiffItem::Remove(&v, _) => return Err(DeltaError::EntryRemoved(v)),
            }
        }
        Ok(d)
    }

    /// The whole snapshot as a delta from an empty canvas of its size: what saving this snapshot
    /// alone takes. [`Canvas::from_snapshot`] rebuilds it.
    pub fn snapshot_alone(&self) -> SnapshotDelta {
        self.delta_from(&Canvas::empty(self.size, self.background)).expect("an empty canvas has nothing to change")
    }

    /// A canvas with no points at all: the parent of a snapshot saved alone. Not valid on its
    /// own (nothing tiles it).
    fn empty(size: DVec2, background: Rgba) -> Canvas {
        Canvas {
            size,
            background,
            points: OrdMap::new(),
            edges: OrdSet::new(),
            arcs: OrdMap::new(),
            mesh: Mesh::default(),
        }
    }

    /// Rebuilds a snapshot saved alone ([`Canvas::snapshot_alone`]) and checks every invariant.
    /// O(size of the canvas), unlike [`Canvas::apply_delta`].
    pub fn from_snapshot(size: DVec2, background: Rgba, delta: &SnapshotDelta) -> Result<Canvas, CheckError> {
        let ok = |v: f64| v.is_finite() && v > 0.0 && v <= MAX_CANVAS_SIZE;
        if !ok(size.x) || !ok(size.y) || !background.is_valid() {
            return Err(CheckError::Canvas);
        }
        let canvas = Canvas::empty(size, background).apply(delta, false)?;
        canvas.check()?;
        Ok(canvas)
    }

    /// The child that `delta` describes, built on clones of this canvas's maps (so it shares
    /// their structure). The delta is validated against `self` (see the module docs): when
    /// `self` satisfies every invariant, the result does too, or this is an error. Never panics.
    pub fn apply_delta(&self, delta: &SnapshotDelta) -> Result<Canvas, CheckError> {
        self.apply(delta, true)
    }

    /// True when both the model and the cached triangulation are the same, triangle ids,
    /// adjacency, entry triangles and the spatial index included: what a saved and reloaded
    /// snapshot must be.
    pub fn identical(&self, other: &Canvas) -> bool {
        let (a, b) = (&self.mesh, &other.mesh);
        self == other
            && a.next_tri == b.next_tri
            && a.tris == b.tris
            && a.by_edge == b.by_edge
            && a.vertex_tri == b.vertex_tri
            && a.spatial == b.spatial
    }

    /// `local`: validate the tiling against the parent's (false for a snapshot saved alone,
    /// which the caller checks in full).
    fn apply(&self, d: &SnapshotDelta, local: bool) -> Result<Canvas, CheckError> {
        let size = self.size;

        // Points.
        let n0 = self.points.len() as u32;
        if self.points.keys().next_back().is_some_and(|&k| k + 1 != n0) {
            return Err(bad("the parent's point ids are not dense".into()));
        }
        let mut points = self.points.clone();
        let mut mesh = self.mesh.edited();
        for (i, &(id, p)) in d.points_added.iter().enumerate() {
            if u64::from(id) != u64::from(n0) + i as u64 {
                return Err(bad(format!("added point {id} should have id {}", u64::from(n0) + i as u64)));
            }
            if !p.is_finite() || p.cmplt(DVec2::ZERO).any() || p.cmpgt(size).any() {
                return Err(CheckError::BadPoint(id));
            }
            if mesh.spatial.contains_key(&morton(p, size)) {
                return Err(CheckError::DuplicatePoints);
            }
            points.insert(id, p);
            mesh.add_point(id, p, size);
        }
        let n = points.len() as u32;
        let pos = |v: u32| points.get(&v).copied();

        // Boundary edges, and the boundary neighbours they add or remove at each point.
        let mut edges = self.edges.clone();
        let mut change: BTreeMap<u32, (Vec<u32>, Vec<u32>)> = BTreeMap::new();
        strictly_increasing(d.edges_removed.iter().map(|&(a, b)| (u64::from(a) << 32) | u64::from(b)), "removed edges")?;
        strictly_increasing(d.edges_added.iter().map(|&(a, b)| (u64::from(a) << 32) | u64::from(b)), "added edges")?;
        for &e in &d.edges_removed {
            if edges.remove(&e).is_none() {
                return Err(bad(format!("removes boundary edge {e:?}, which the parent does not have")));
            }
            change.entry(e.0).or_default().0.push(e.1);
            change.entry(e.1).or_default().0.push(e.0);
        }
        for &e in &d.edges_added {
            if e.0 >= e.1 || e.1 >= n || edges.contains(&e) {
                return Err(CheckError::BadEdge(e));
            }
            edges.insert(e);
            change.entry(e.0).or_default().1.push(e.1);
            change.entry(e.1).or_default().1.push(e.0);
        }

        // Colour arcs.
        strictly_increasing(d.arcs_changed.iter().map(|(id, _)| u64::from(*id)), "changed arcs")?;
        let mut arcs = self.arcs.clone();
        for (id, a) in &d.arcs_changed {
            if *id >= n {
                return Err(bad(format!("changes the arcs of point {id}, which does not exist")));
            }
            if a.0.iter().any(|(_, c)| !c.is_valid()) {
                return Err(CheckError::BadColor(*id));
            }
            arcs.insert(*id, a.clone());
        }
        if arcs.len() != points.len() {
            return Err(CheckError::ArcCount { points: points.len(), arcs: arcs.len() });
        }
        // Points whose boundary edges changed must have had their arcs rewritten to match.
        let changed: BTreeSet<u32> = d.arcs_changed.iter().map(|(id, _)| *id).chain(change.keys().copied()).collect();
        for &g in &changed {
            let mut expected: BTreeSet<u32> = self.arcs.get(&g).map(|a| a.keys().flatten().collect()).unwrap_or_default();
            if let Some((removed, added)) = change.get(&g) {
                for u in removed {
                    expected.remove(u);
                }
                expected.extend(added.iter().copied());
            }
            let a = &arcs[&g];
            let mut keys: Vec<Option<u32>> = a.keys().collect();
            keys.sort();
            let mut want: Vec<Option<u32>> = expected.iter().map(|&b| Some(b)).collect();
            if want.is_empty() {
                want.push(None);
            }
            if keys != want {
                return Err(CheckError::ArcKeys {
                    point: g,
                    keys: a.keys().collect(),
                    boundaries: expected.into_iter().collect(),
                });
            }
            let p = pos(g).ok_or(CheckError::BadPoint(g))?;
            let dirs: Vec<(u32, DVec2)> =
                expected.iter().map(|&b| Ok((b, pos(b).ok_or(CheckError::BadEdge((g.min(b), g.max(b))))? - p))).collect::<Result<_, CheckError>>()?;
            for (i, &(a, da)) in dirs.iter().enumerate() {
                for &(b, db) in &dirs[i + 1..] {
                    if da.perp_dot(db) == 0.0 && da.dot(db) > 0.0 {
                        return Err(CheckError::EmptyArc { point: g, a, b });
                    }
                }
            }
        }

        // The corner colour of `v` in a triangle with corners `p`, by the geometric rule.
        let corner = |v: [u32; 3], p: [DVec2; 3], k: usize| -> Result<Rgba, CheckError> {
            let a = arcs.get(&v[k]).ok_or(CheckError::BadPoint(v[k]))?;
            let d = ((p[(k + 1) % 3] - p[k]) + (p[(k + 2) % 3] - p[k])) / 3.0;
            let mut around = Vec::with_capacity(a.len());
            for b in a.keys().flatten() {
                around.push((b, pos(b).ok_or(CheckError::BadPoint(b))?));
            }
            let key = arc_key_towards(p[k], d, around.into_iter())
                .ok_or(CheckError::AmbiguousCorner { tri: v, point: v[k] })?;
            Ok(a.color(key))
        };

        // Triangles.
        strictly_increasing(d.tris_removed.iter().copied(), "removed triangles")?;
        strictly_increasing(d.tris_added.iter().map(|&(id, _)| id), "added triangles")?;
        if d.next_tri < self.mesh.next_tri {
            return Err(bad(format!("next triangle id {} is below the parent's {}", d.next_tri, self.mesh.next_tri)));
        }
        let mut removed = Vec::with_capacity(d.tris_removed.len());
        for &id in &d.tris_removed {
            let t = *mesh.tris.get(&id).ok_or_else(|| bad(format!("removes triangle {id}, which the parent does not have")))?;
            removed.push(t);
            mesh.remove(id);
        }
        for &(id, v) in &d.tris_added {
            if id >= d.next_tri {
                return Err(bad(format!("adds triangle {id}, not below the next id {}", d.next_tri)));
            }
            if mesh.tris.contains_key(&id) {
                return Err(bad(format!("adds triangle {id}, which already exists")));
            }
            let mut p = [DVec2::ZERO; 3];
            for k in 0..3 {
                p[k] = pos(v[k]).ok_or(CheckError::TriangulationPoints { tri: v[k] as usize + 1, model: n as usize })?;
            }
            let a2 = (p[1] - p[0]).perp_dot(p[2] - p[0]);
            if a2.is_nan() || a2 <= 0.0 {
                return Err(CheckError::DegenerateTriangle(v));
            }
            let mut c = [Rgba::TRANSPARENT; 3];
            for (k, ck) in c.iter_mut().enumerate() {
                *ck = corner(v, p, k)?;
            }
            for k in 0..3 {
                let e = (v[k], v[(k + 1) % 3]);
                if mesh.by_edge.insert(e, id).is_some() {
                    return Err(CheckError::Overlap((e.0.min(e.1), e.0.max(e.1))));
                }
            }
            mesh.tris.insert(id, Tri { v, p, c });
        }
        mesh.next_tri = d.next_tri;

        // The added triangles tile exactly the region of the removed ones: same boundary.
        if local {
            let boundary = |tris: &mut dyn Iterator<Item = [u32; 3]>| {
                let directed: HashSet<(u32, u32)> =
                    tris.flat_map(|v| (0..3).map(move |k| (v[k], v[(k + 1) % 3]))).collect();
                let mut b: Vec<(u32, u32)> = directed.iter().filter(|&&(a, b)| !directed.contains(&(b, a))).copied().collect();
                b.sort_unstable();
                b
            };
            let before = boundary(&mut removed.iter().map(|t| t.v));
            let after = boundary(&mut d.tris_added.iter().map(|&(_, v)| v));
            if before != after {
                return Err(bad("the added triangles do not cover exactly the removed ones".into()));
            }
        }
        // Boundary edges whose triangles changed are still triangle edges.
        let touched_edges = removed.iter().flat_map(|t| (0..3).map(move |k| (t.v[k], t.v[(k + 1) % 3])));
        for (a, b) in touched_edges.chain(d.edges_added.iter().copied()) {
            let e = (a.min(b), a.max(b));
            if edges.contains(&e) && !mesh.by_edge.contains_key(&e) && !mesh.by_edge.contains_key(&(e.1, e.0)) {
                return Err(CheckError::EdgeNotConstrained(e));
            }
        }

        // Entry triangles: every point whose entry may have gone (or is new) has a live one.
        strictly_increasing(d.vertex_tri.iter().map(|&(v, _)| u64::from(v)), "entry triangles")?;
        for &(v, t) in &d.vertex_tri {
            if v >= n {
                return Err(CheckError::UnusedPoint(v));
            }
            mesh.set_vertex_tri(v, t);
        }
        let must_enter = removed
            .iter()
            .flat_map(|t| t.v)
            .chain(n0..n)
            .chain(d.vertex_tri.iter().map(|&(v, _)| v));
        for v in must_enter {
            let live = mesh.vertex_tri.get(&v).and_then(|t| mesh.tris.get(t));
            if !live.is_some_and(|t| t.v.contains(&v)) {
                return Err(CheckError::UnusedPoint(v));
            }
        }

        // Recoloured old points: the corners of their untouched triangles must follow.
        let added: HashSet<u64> = d.tris_added.iter().map(|&(id, _)| id).collect();
        let mut star = Vec::new();
        for (g, _) in d.arcs_changed.iter().filter(|(g, _)| *g < n0) {
            star_of(&mesh, *g, &mut star).ok_or(CheckError::Adjacency(u64::MAX))?;
            for t in star.iter().filter(|t| !added.contains(t)) {
                let tri = mesh.tris[t];
                let k = tri.v.iter().position(|x| x == g).ok_or(CheckError::Adjacency(*t))?;
                let arc = corner(tri.v, tri.p, k)?;
                if arc != tri.c[k] {
                    return Err(CheckError::CornerColor { tri: tri.v, point: *g, cached: tri.c[k], arc });
                }
            }
        }

        Ok(Canvas { size, background: self.background, points, edges, arcs, mesh })
    }
}

/// Every triangle incident to `v`, turning around it from its entry triangle; `None` if the
/// adjacency does not close up as it must in a valid mesh (never loops, never panics).
fn star_of(mesh: &Mesh, v: u32, out: &mut Vec<u64>) -> Option<()> {
    out.clear();
    let start = *mesh.vertex_tri.get(&v)?;
    let limit = mesh.tris.len() + 1;
    // The corners of triangle `t` after `v`: (next, previous).
    let others = |t: u64| {
        let tri = mesh.tris.get(&t)?;
        let k = tri.v.iter().position(|&i| i == v)?;
        Some((tri.v[(k + 1) % 3], tri.v[(k + 2) % 3]))
    };
    // Counter-clockwise: across the edge (previous corner -> v).
    let mut t = start;
    loop {
        out.push(t);
        let (_, prev) = others(t)?;
        match mesh.twin(prev, v) {
            Some(n) if n == start => return Some(()),
            Some(n) => t = n,
            None => break,
        }
        if out.len() > limit {
            return None;
        }
    }
    // The hull: clockwise from the start as well.
    let mut t = start;
    loop {
        let (next, _) = others(t)?;
        match mesh.twin(v, next) {
            Some(n) if n == start => return Some(()),
            Some(n) => {
                out.push(n);
                t = n;
            }
            None => return Some(()),
        }
        if out.len() > limit {
            return None;
        }
    }
}
