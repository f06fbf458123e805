//! The persistent triangulation cached with every snapshot.
//!
//! Triangles live in `imbl` maps, so a snapshot shares every triangle that a stroke did not touch
//! with its parent, and cloning a snapshot is O(1):
//!
//! * `tris`: triangle id -> the three point ids (counter-clockwise in (x, y)) and the resolved
//!   colour of each corner. Ids are handed out in creation order, so the triangles one stroke
//!   creates sit side by side in the tree and the stroke copies only the few tree nodes along
//!   that run, plus the nodes of the older triangles it replaces.
//! * `by_edge`: directed edge `a -> b` -> the triangle on its left. This is the adjacency that
//!   walks use (point location, and the side-aware colour limit of compositing).
//! * `vertex_tri`: point id -> one triangle incident to it.
//! * `spatial`: the points ordered along a Z-order (Morton) curve of their quantised positions.
//!   It is the spatial index: it has every scale at once, so a stroke at zoom 10^12 finds its
//!   neighbours as quickly as one at zoom 1, and keys that follow space mean the points a
//!   stroke adds land in neighbouring tree nodes. A query takes the nearest key along the
//!   curve as the start of a walk, which then reaches the target in a few steps.

use std::sync::{Arc, OnceLock};

use glam::DVec2;
use imbl::{OrdMap, OrdSet};

use super::Edge;
use super::fxhash::{FxMap, FxSet};
use super::triangulation::{RenderTri, barycentric, segments_cross};
use crate::color::Rgba;

/// Most triangles a walk visits before point location falls back to a scan of every triangle.
const MAX_WALK: usize = 1 << 16;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tri {
    pub v: [u32; 3],
    /// The corners' positions (points never move, so this copy is never stale); walks read
    /// them without a lookup per corner.
    pub p: [DVec2; 3],
    pub c: [Rgba; 3],
}

#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub(crate) tris: OrdMap<u64, Tri>,
    pub(crate) by_edge: OrdMap<(u32, u32), u64>,
    pub(crate) vertex_tri: OrdMap<u32, u64>,
    /// (Z-order key, point id): the id keeps two points whose quantised keys coincide (a deep
    /// zoom's sub-ulp neighbours) apart.
    pub(crate) spatial: OrdMap<(u128, u32), ()>,
    pub(crate) next_tri: u64,
    /// Flat triangle list for renderers, built once per snapshot on first use.
    render: Arc<OnceLock<Vec<RenderTri>>>,
}

/// Position along the Z-order curve of `p` in a canvas of `size`: each coordinate quantised to
/// 64 bits of its fraction of the canvas side, bits interleaved.
pub(crate) fn morton(p: DVec2, size: DVec2) -> u128 {
    let q = |v: f64, s: f64| ((v / s).clamp(0.0, 1.0) * (u64::MAX as f64)) as u64;
    let spread = |x: u64| {
        let mut r = 0u128;
        for bit in 0..64 {
            r |= (((x >> bit) & 1) as u128) << (2 * bit);
        }
        r
    };
    spread(q(p.x, size.x)) | (spread(q(p.y, size.y)) << 1)
}

impl Mesh {
    pub fn num_triangles(&self) -> usize {
        self.tris.len()
    }

    pub fn triangles(&self) -> &[RenderTri] {
        self.render.get_or_init(|| {
            self.tris
                .values()
                .map(|t| RenderTri { p: t.p, c: t.c })
                .collect()
        })
    }

    pub fn iter(&self) -> impl Iterator<Item = (u64, &Tri)> + '_ {
        self.tris.iter().map(|(&k, t)| (k, t))
    }

    /// A copy that will get its own render list (after an edit).
    pub(crate) fn edited(&self) -> Mesh {
        Mesh {
            render: Arc::new(OnceLock::new()),
            ..self.clone()
        }
    }

    pub(crate) fn add_point(&mut self, id: u32, p: DVec2, size: DVec2) {
        self.spatial.insert((morton(p, size), id), ());
    }

    /// Adds a triangle (counter-clockwise point ids) and its adjacency. The caller keeps
    /// `vertex_tri` current with [`Mesh::set_vertex_tri`] (once per point, not per corner).
    pub(crate) fn insert(&mut self, v: [u32; 3], p: [DVec2; 3], c: [Rgba; 3]) -> u64 {
        let id = self.next_tri;
        self.next_tri += 1;
        self.tris.insert(id, Tri { v, p, c });
        for k in 0..3 {
            self.by_edge.insert((v[k], v[(k + 1) % 3]), id);
        }
        id
    }

    pub(crate) fn set_vertex_tri(&mut self, v: u32, t: u64) {
        if self.vertex_tri.get(&v) != Some(&t) {
            self.vertex_tri.insert(v, t);
        }
    }

    /// Replaces the triangles `old` by `new` and returns the new triangles' ids.
    ///
    /// Most of a region's triangles come back with the same corners (those outside the stroke,
    /// and under it wherever no new boundary passes): such a triangle keeps its old id, so its
    /// three adjacency entries stay as they are and, when its colours did not change either, it
    /// is not written at all. Each write into these persistent maps copies a path of tree nodes,
    /// so skipping the unchanged ones is most of the cost of a large stroke. The other new
    /// triangles take the remaining old ids first (they sit where the stroke is, so the nodes
    /// they copy are ones the stroke had to touch anyway), then fresh ones.
    pub(crate) fn replace(&mut self, old: &FxMap<u64, Tri>, new: Vec<Tri>) -> Vec<u64> {
        // Corners rotated so the smallest id comes first (orientation kept).
        let canonical = |v: [u32; 3]| {
            let k = (0..3).min_by_key(|&k| v[k]).expect("three corners");
            [v[k], v[(k + 1) % 3], v[(k + 2) % 3]]
        };
        let mut by_corners: FxMap<[u32; 3], u64> =
            old.iter().map(|(&id, t)| (canonical(t.v), id)).collect();
        let mut out: Vec<Option<u64>> = new
            .iter()
            .map(|t| by_corners.remove(&canonical(t.v)))
            .collect();
        let mut spare: Vec<u64> = by_corners.into_values().collect();
        spare.sort_unstable();
        let kept: FxSet<(u32, u32)> = new
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t.v[k], t.v[(k + 1) % 3])))
            .collect();
        // The writes are collected and made in key order: consecutive writes then land in the
        // same tree nodes, which the first of them already copied.
        let mut edge_writes: Vec<((u32, u32), Option<u64>)> = Vec::new();
        for t in old.values() {
            for k in 0..3 {
                let e = (t.v[k], t.v[(k + 1) % 3]);
                if !kept.contains(&e) {
                    edge_writes.push((e, None));
                }
            }
        }
        let mut tri_writes: Vec<(u64, Tri)> = Vec::new();
        let mut spare = spare.into_iter();
        for (slot, t) in out.iter_mut().zip(new) {
            match *slot {
                Some(id) => {
                    // Same corners, same id: the adjacency is already right.
                    if old.get(&id) != Some(&t) {
                        tri_writes.push((id, t));
                    }
                }
                None => {
                    let id = spare.next().unwrap_or_else(|| {
                        self.next_tri += 1;
                        self.next_tri - 1
                    });
                    for k in 0..3 {
                        edge_writes.push(((t.v[k], t.v[(k + 1) % 3]), Some(id)));
                    }
                    tri_writes.push((id, t));
                    *slot = Some(id);
                }
            }
        }
        // Removed and written edges are different keys (a removed one is on no new triangle).
        edge_writes.sort_unstable_by_key(|w| w.0);
        for (e, id) in edge_writes {
            match id {
                Some(id) => {
                    if self.by_edge.get(&e) != Some(&id) {
                        self.by_edge.insert(e, id);
                    }
                }
                None => {
                    self.by_edge.remove(&e);
                }
            }
        }
        tri_writes.sort_unstable_by_key(|w| w.0);
        for (id, t) in tri_writes {
            self.tris.insert(id, t);
        }
        for id in spare {
            self.tris.remove(&id);
        }
        out.into_iter()
            .map(|id| id.expect("every new triangle has an id"))
            .collect()
    }

    /// The triangle on the other side of the edge `a -> b` of some triangle (the one left of
    /// `b -> a`), if any.
    pub(crate) fn twin(&self, a: u32, b: u32) -> Option<u64> {
        self.by_edge.get(&(b, a)).copied()
    }

    /// A triangle near `p`, to start a walk from: one incident to the point nearest to `p`
    /// along the Z-order curve.
    pub(crate) fn hint(&self, p: DVec2, size: DVec2) -> Option<u64> {
        let key = (morton(p, size), u32::MAX);
        let near = self
            .spatial
            .get_prev(&key)
            .or_else(|| self.spatial.get_next(&key))?;
        self.vertex_tri.get(&near.0.1).copied()
    }

    /// The triangle containing `p` (on its boundary counts), by a visibility walk from `hint`;
    /// `None` outside the mesh.
    pub(crate) fn locate(&self, p: DVec2, hint: Option<u64>) -> Option<u64> {
        locate(self, p, hint)
    }

    /// Triangle `t`'s linear colour at `x` (see [`eval`]).
    pub(crate) fn eval(&self, t: u64, x: DVec2) -> Rgba {
        eval(self, t, x)
    }

    /// The triangle containing `p`, by looking at every one: a walk's last resort.
    fn scan(&self, p: DVec2) -> Option<u64> {
        self.tris.iter().find_map(|(&id, t)| {
            let q = t.p.map(|c| c - p);
            (0..3)
                .all(|k| q[k].perp_dot(q[(k + 1) % 3]) >= 0.0)
                .then_some(id)
        })
    }

    /// Every triangle incident to point `v`, found by turning around it from `start`.
    pub(crate) fn star(&self, v: u32, out: &mut Vec<u64>) {
        let Some(&start) = self.vertex_tri.get(&v) else {
            return;
        };
        if !self.tris.contains_key(&start) {
            return;
        }
        // Counter-clockwise: across the edge (prev corner -> v).
        let mut t = start;
        loop {
            out.push(t);
            let tri = &self.tris[&t];
            let k = tri
                .v
                .iter()
                .position(|&i| i == v)
                .expect("star of a corner");
            let prev = tri.v[(k + 2) % 3];
            match self.twin(prev, v) {
                Some(n) if n == start => return,
                Some(n) => t = n,
                None => break,
            }
        }
        // Hit the hull: go clockwise from the start as well.
        let mut t = start;
        loop {
            let tri = &self.tris[&t];
            let k = tri
                .v
                .iter()
                .position(|&i| i == v)
                .expect("star of a corner");
            let next = tri.v[(k + 1) % 3];
            match self.twin(v, next) {
                Some(n) if n == start => return,
                Some(n) => {
                    out.push(n);
                    t = n;
                }
                None => return,
            }
        }
    }
}

/// What a walk through the triangulation reads: the mesh itself, or a faster view of part of it
/// (compositing's region, held in a local hash map) that falls back to the mesh outside that
/// part. Both give the same answers, so a walk takes the same steps either way.
pub(crate) trait Walk {
    fn mesh(&self) -> &Mesh;
    fn tri(&self, t: u64) -> Option<&Tri> {
        self.mesh().tris.get(&t)
    }
    /// The triangle on the other side of the edge `a -> b` of some triangle.
    fn twin(&self, a: u32, b: u32) -> Option<u64> {
        self.mesh().twin(a, b)
    }
    /// Whether the edge `e` (smaller id first) is a boundary edge of `edges`.
    fn is_boundary(&self, edges: &OrdSet<Edge>, e: Edge) -> bool {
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
pub(crate) fn locate<W: Walk + ?Sized>(w: &W, p: DVec2, hint: Option<u64>) -> Option<u64> {
    let mut t = hint
        .filter(|&h| w.tri(h).is_some())
        .or_else(|| w.mesh().tris.keys().next().copied())?;
    for step in 0..MAX_WALK {
        let tri = w.tri(t)?;
        let q = tri.p.map(|c| c - p);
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
        match w.twin(tri.v[k], tri.v[(k + 1) % 3]) {
            Some(next) => t = next,
            None => return None,
        }
    }
    w.mesh().scan(p)
}

/// The colour field at `x` as seen from `probe`, walking from the triangle containing `probe`
/// towards `x` without crossing a boundary edge (see compositing).
pub(crate) fn limit<W: Walk + ?Sized>(
    w: &W,
    edges: &OrdSet<Edge>,
    x: DVec2,
    probe: DVec2,
    hint: Option<u64>,
) -> (Rgba, Option<u64>) {
    let Some(mut t) = locate(w, probe, hint) else {
        return (Rgba::TRANSPARENT, hint);
    };
    for _ in 0..MAX_WALK {
        let Some(tri) = w.tri(t) else { break };
        let pts = tri.p;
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
        let (a, b) = (tri.v[(i + 1) % 3], tri.v[(i + 2) % 3]);
        if w.is_boundary(edges, (a.min(b), a.max(b))) {
            break;
        }
        match w.twin(a, b) {
            Some(next) => t = next,
            None => break,
        }
    }
    (eval(w, t, x), Some(t))
}

/// Triangle `t`'s linear colour at `x`, clamped into the triangle; exactly a corner's colour at
/// that corner, so colours that do not change never drift. Transparent for a triangle that is
/// not there (a walk never asks for one).
pub(crate) fn eval<W: Walk + ?Sized>(w: &W, t: u64, x: DVec2) -> Rgba {
    let Some(tri) = w.tri(t) else {
        return Rgba::TRANSPARENT;
    };
    let pts = tri.p;
    if let Some(i) = pts.iter().position(|&p| p == x) {
        return tri.c[i];
    }
    let mut weights = barycentric(pts, x).map(|b| b.max(0.0));
    let sum: f64 = weights.iter().sum();
    weights = if sum > 0.0 && sum.is_finite() {
        weights.map(|b| b / sum)
    } else {
        [1.0 / 3.0; 3]
    };
    Rgba::mix(&tri.c, &weights)
}
