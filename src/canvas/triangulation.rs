//! Read access to a snapshot's triangulation, and the geometry helpers shared by compositing.
//!
//! Each triangle corner takes the colour of the colour arc that contains it. Arcs are keyed by
//! the boundary edge they start at (see [`super::arcs`]). In a spade triangulation resolving a
//! corner is topological (`sector_keys`): turn clockwise around the corner's point from the
//! triangle until a boundary edge is met; that edge starts the arc. This is equivalent to the
//! paper's "arc containing the direction to the centroid" (no triangle crosses a boundary, so a
//! triangle's corner lies wholly within one arc) but needs no angle arithmetic, so it is exact
//! at any zoom. Where only part of a point's neighbourhood is at hand, the paper's geometric
//! rule (`arcs::arc_key_of_corner`) is used instead, with exact orientation predicates.
//!
//! Renderers that keep the mesh resident between snapshots (the GPU renderer) read it in
//! [`Chunk`]s: the subtrees of the persistent triangle trie at one height. A snapshot shares
//! every subtree a stroke did not write with its parent, so a chunk's [`ChunkId`] (its node's
//! address) says that two snapshots hold the very same triangles, and a cache keyed by it
//! uploads only what differs. Triangle ids are handed out in creation order, so a chunk is
//! mostly the triangles of one stroke, near each other on the canvas.

use super::Dense;
use super::dense::{DiffItem, Subtree, SubtreeRef};
use glam::DVec2;
use spade::handles::FixedDirectedEdgeHandle;
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation as _};

use super::arcs::ColorArcs;
use super::ids::PointId;
use super::mesh::{Mesh, Tri};
use crate::color::Rgba;

pub(crate) type Cdt = ConstrainedDelaunayTriangulation<Point2<f64>>;

pub(crate) fn to_point(p: DVec2) -> Point2<f64> {
    Point2::new(p.x, p.y)
}

pub(crate) fn to_dvec(p: Point2<f64>) -> DVec2 {
    DVec2::new(p.x, p.y)
}

/// One triangle ready to draw: canvas-unit positions and the resolved straight-alpha colour of
/// each corner. Colours are interpolated linearly in premultiplied space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderTri {
    pub p: [DVec2; 3],
    pub c: [Rgba; 3],
}

impl RenderTri {
    /// A flat-shaded triangle.
    pub fn flat(p: [DVec2; 3], c: Rgba) -> RenderTri {
        RenderTri { p, c: [c; 3] }
    }
}

/// Read access to a snapshot's cached triangulation.
#[derive(Clone, Copy)]
pub struct Triangulation<'a> {
    pub(crate) mesh: &'a Mesh,
}

impl<'a> Triangulation<'a> {
    /// Every triangle with its positions and corner colours, built once per snapshot.
    pub fn triangles(&self) -> &'a [RenderTri] {
        self.mesh.triangles()
    }

    pub fn num_triangles(&self) -> usize {
        self.mesh.num_triangles()
    }

    /// Calls `f` with every chunk of the triangulation: the subtrees of height `level` of the
    /// triangle trie ([`CHUNK_LEVEL`] by default), in id order. Together they hold every
    /// triangle once; nothing is copied or collected.
    pub fn each_chunk(&self, level: u32, mut f: impl FnMut(ChunkRef<'a>)) {
        self.mesh
            .tris
            .each_subtree(level, |tree| f(ChunkRef { tree }));
    }

    /// The triangles that differ between `self` and `other`, from the triangle trie's structural
    /// diff: subtrees the two snapshots share are skipped, so two snapshots of one history cost
    /// what differs between them. `removed` gets each triangle of `self` that `other` does not
    /// hold under the same id with the same corners and colours, `added` each such triangle of
    /// `other`; a triangle whose only change is a neighbour link is neither.
    pub fn each_changed(
        &self,
        other: &Triangulation<'_>,
        mut removed: impl FnMut(RenderTri),
        mut added: impl FnMut(RenderTri),
    ) {
        let render = |t: &Tri| RenderTri {
            p: t.positions,
            c: t.colours,
        };
        self.mesh
            .tris
            .diff_each(&other.mesh.tris, |item| match item {
                DiffItem::Remove(_, t) => removed(render(t)),
                DiffItem::Add(_, t) => added(render(t)),
                DiffItem::Update { old, new, .. } => {
                    if (old.positions, old.colours) != (new.positions, new.colours) {
                        removed(render(old));
                        added(render(new));
                    }
                }
            });
    }

    /// Point-id triples of every triangle, counter-clockwise in (x, y), with their colours.
    pub fn indexed_triangles(&self) -> impl Iterator<Item = ([PointId; 3], [Rgba; 3])> + 'a {
        self.mesh.tris.values().map(|t| (t.corners, t.colours))
    }

    /// The painted colour at canvas point `p` (interpolated inside its triangle), or `None`
    /// outside the canvas.
    pub fn color_at(&self, p: DVec2, size: DVec2) -> Option<Rgba> {
        if !p.is_finite() {
            return None;
        }
        let t = self.mesh.locate(p, self.mesh.hint(p, size))?;
        Some(self.mesh.eval(t, p))
    }
}

/// The default height of a [`Chunk`] in the triangle trie: 1, subtrees of 16 leaves of 16, up
/// to 256 triangles. A stroke rewrites the leaves of the older triangles it replaces, spread
/// over the trie by age, so smaller chunks mean less to upload again after a stroke, and more
/// draw calls a frame.
pub const CHUNK_LEVEL: u32 = 1;

/// The identity of a [`Chunk`]: the address of its trie node, the same in every snapshot that
/// shares the node. Unique among live nodes; a [`Chunk`] keeps its node alive, so an id held
/// beside its chunk is never reused for other triangles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ChunkId(usize);

/// A borrowed chunk of a snapshot's triangles (see [`Triangulation::each_chunk`]).
#[derive(Clone, Copy)]
pub struct ChunkRef<'a> {
    tree: SubtreeRef<'a, Tri>,
}

/// A chunk of triangles that keeps its trie node (and so its [`ChunkId`]) alive.
#[derive(Clone)]
pub struct Chunk {
    tree: Subtree<Tri>,
}

/// Axis-aligned bounds in canvas units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min: DVec2,
    pub max: DVec2,
}

impl Bounds {
    /// The bounds of `points`, `None` for none.
    pub fn of(points: impl IntoIterator<Item = DVec2>) -> Option<Bounds> {
        bounds_of(points.into_iter())
    }

    /// Whether the two overlap (touching counts).
    pub fn intersects(&self, other: &Bounds) -> bool {
        self.min.cmple(other.max).all() && other.min.cmple(self.max).all()
    }
}

impl<'a> ChunkRef<'a> {
    pub fn id(&self) -> ChunkId {
        ChunkId(self.tree.id())
    }

    /// The chunk's triangles, in id order.
    pub fn triangles(&self) -> impl Iterator<Item = RenderTri> + use<'a> {
        self.tree.values().map(|t| RenderTri {
            p: t.positions,
            c: t.colours,
        })
    }

    /// The triangle at `slot` (see [`ChunkRef::for_each_triangle`]), if any.
    pub fn triangle(&self, slot: usize) -> Option<RenderTri> {
        self.tree.get(slot).map(|t| RenderTri {
            p: t.positions,
            c: t.colours,
        })
    }

    /// Calls `f` with each triangle and its slot in the chunk (its id less the chunk's first),
    /// in id order.
    pub fn for_each_triangle(&self, mut f: impl FnMut(usize, RenderTri)) {
        self.tree.for_each_entry(|s, t| {
            f(
                s,
                RenderTri {
                    p: t.positions,
                    c: t.colours,
                },
            )
        });
    }

    /// A handle that keeps the chunk's node alive.
    pub fn to_owned(&self) -> Chunk {
        Chunk {
            tree: self.tree.to_owned(),
        }
    }

    /// The bounds of its triangles' corners (`None` for a chunk without triangles, which the
    /// trie never keeps).
    pub fn bounds(&self) -> Option<Bounds> {
        bounds_of(self.tree.values().flat_map(|t| t.positions))
    }
}

impl Chunk {
    pub fn as_ref(&self) -> ChunkRef<'_> {
        ChunkRef {
            tree: self.tree.as_ref(),
        }
    }

    pub fn id(&self) -> ChunkId {
        self.as_ref().id()
    }

    /// The chunk's triangles, in id order.
    pub fn triangles(&self) -> impl Iterator<Item = RenderTri> + '_ {
        self.as_ref().triangles()
    }
}

fn bounds_of(points: impl Iterator<Item = DVec2>) -> Option<Bounds> {
    points.fold(None, |b: Option<Bounds>, p| {
        Some(b.map_or(Bounds { min: p, max: p }, |b| Bounds {
            min: b.min.min(p),
            max: b.max.max(p),
        }))
    })
}

/// Converts a complete spade triangulation (vertex `i` is point `i`) into a persistent mesh,
/// resolving each corner's colour topologically from `arcs`.
pub(crate) fn mesh_from_cdt(
    cdt: &Cdt,
    ids: &[PointId],
    arcs: &Dense<PointId, ColorArcs>,
    size: DVec2,
) -> Mesh {
    let keys = sector_keys(cdt);
    let mut mesh = Mesh::default();
    for v in cdt.vertices() {
        mesh.add_point(ids[v.fix().index()], to_dvec(v.position()), size);
    }
    let tris = cdt
        .inner_faces()
        .map(|face| {
            let mut c = [Rgba::TRANSPARENT; 3];
            let mut corners = [PointId(0); 3];
            for (i, e) in face.adjacent_edges().iter().enumerate() {
                let v = ids[e.from().fix().index()];
                corners[i] = v;
                let key = keys[e.fix().index()].map(|l| ids[l as usize]);
                c[i] = arcs.get(&v).map_or(Rgba::TRANSPARENT, |a| a.color(key));
            }
            Tri::unlinked(corners, face.positions().map(to_dvec), c)
        })
        .collect();
    mesh.with_triangles(tris)
        .expect("a spade triangulation has every directed edge once")
}

/// For every directed edge, the key of the colour arc its left face's corner at the edge's origin
/// lies in: the point at the far end of the nearest boundary edge clockwise (inclusive), or `None`
/// when the origin has no boundary edge.
pub(crate) fn sector_keys(cdt: &Cdt) -> Vec<Option<u32>> {
    let mut keys = vec![None; cdt.num_directed_edges()];
    let mut outs: Vec<FixedDirectedEdgeHandle> = Vec::new();
    for v in cdt.vertices() {
        outs.clear();
        outs.extend(v.out_edges().map(|e| e.fix()));
        let n = outs.len();
        let Some(start) = outs
            .iter()
            .position(|&e| cdt.is_constraint_edge(e.as_undirected()))
        else {
            continue;
        };
        let mut key = None;
        for k in 0..n {
            let e = outs[(start + k) % n];
            if cdt.is_constraint_edge(e.as_undirected()) {
                key = Some(cdt.directed_edge(e).to().fix().index() as u32);
            }
            keys[e.index()] = key;
        }
    }
    keys
}

/// Barycentric coordinates of `x` in triangle `p`, computed relative to `x` for precision.
/// Twice the signed area of the triangle `p`, with the sign exact (Shewchuk's adaptive
/// predicate): positive when counter-clockwise. A naive cross product can get the sign of a
/// sliver a few ulps wide wrong.
pub(crate) fn orientation(p: [DVec2; 3]) -> f64 {
    let c = |q: DVec2| robust::Coord { x: q.x, y: q.y };
    robust::orient2d(c(p[0]), c(p[1]), c(p[2]))
}

pub(crate) fn barycentric(p: [DVec2; 3], x: DVec2) -> [f64; 3] {
    let [a, b, c] = p.map(|q| q - x);
    let wa = b.perp_dot(c);
    let wb = c.perp_dot(a);
    let wc = a.perp_dot(b);
    let s = wa + wb + wc;
    if s == 0.0 || !s.is_finite() {
        return [1.0 / 3.0; 3];
    }
    [wa / s, wb / s, wc / s]
}

/// Whether segments `p0 p1` and `q0 q1` intersect (touching counts).
pub(crate) fn segments_cross(p0: DVec2, p1: DVec2, q0: DVec2, q1: DVec2) -> bool {
    let o = |a: DVec2, b: DVec2, c: DVec2| (b - a).perp_dot(c - a);
    let d1 = o(q0, q1, p0);
    let d2 = o(q0, q1, p1);
    let d3 = o(p0, p1, q0);
    let d4 = o(p0, p1, q1);
    (d1 * d2 <= 0.0) && (d3 * d4 <= 0.0)
}
