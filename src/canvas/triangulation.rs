//! The triangulation cached with each canvas snapshot, and the colour field it defines.
//!
//! The mesh is a spade constrained Delaunay triangulation whose vertices are exactly the canvas
//! points, in id order (point id `i` is spade vertex `i`: points are never removed, and every
//! insertion appends), and whose constraint edges are exactly the canvas boundary edges.
//!
//! Each triangle corner takes the colour of the colour arc that contains it. Arcs are keyed by the
//! boundary edge they start at (see [`super::arcs`]), so resolving a corner is topological: turn
//! clockwise around the corner's point from the triangle until a boundary edge is met; that edge
//! starts the arc. This is equivalent to the paper's "arc containing the direction to the
//! centroid" (no triangle crosses a boundary, so a triangle's corner lies wholly within one arc)
//! but needs no angle arithmetic, so it is exact at any zoom.
//!
//! [`Triangulation::limit`] evaluates the colour field *at a point approached from a given
//! side*, which is what compositing needs for points that lie on boundaries (5.2, 5.3).

use glam::DVec2;
use spade::handles::{FixedDirectedEdgeHandle, FixedFaceHandle, InnerTag};
use spade::{ConstrainedDelaunayTriangulation, Point2, PositionInTriangulation, Triangulation as _};

use super::arcs::ColorArcs;
use crate::color::Rgba;

pub(crate) type Cdt = ConstrainedDelaunayTriangulation<Point2<f64>>;

/// Most triangles a side-aware walk visits before it falls back to a direct point location.
const MAX_WALK: usize = 4096;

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

/// A snapshot's triangulation with every corner's colour resolved.
#[derive(Clone)]
pub struct Triangulation {
    pub(crate) cdt: Cdt,
    /// Corner colours per inner face, indexed by face index, in spade's corner order.
    face_colors: Vec<[Rgba; 3]>,
    /// The same triangles, ready for rendering.
    render: Vec<RenderTri>,
}

impl std::fmt::Debug for Triangulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Triangulation")
            .field("vertices", &self.cdt.num_vertices())
            .field("triangles", &self.render.len())
            .finish()
    }
}

impl Triangulation {
    /// Resolves every corner colour of `cdt` from `arcs` (indexed by point id = vertex index).
    pub(crate) fn new(cdt: Cdt, arcs: &imbl::OrdMap<u32, ColorArcs>) -> Triangulation {
        let keys = sector_keys(&cdt);
        let mut face_colors = vec![[Rgba::TRANSPARENT; 3]; cdt.all_faces().len()];
        let mut render = Vec::with_capacity(cdt.num_inner_faces());
        for face in cdt.inner_faces() {
            let mut c = [Rgba::TRANSPARENT; 3];
            for (i, e) in face.adjacent_edges().iter().enumerate() {
                let v = e.from().fix().index() as u32;
                c[i] = arcs.get(&v).map_or(Rgba::TRANSPARENT, |a| a.color(keys[e.fix().index()]));
            }
            face_colors[face.fix().index()] = c;
            render.push(RenderTri { p: face.positions().map(to_dvec), c });
        }
        Triangulation { cdt, face_colors, render }
    }

    pub fn triangles(&self) -> &[RenderTri] {
        &self.render
    }

    pub fn num_triangles(&self) -> usize {
        self.render.len()
    }

    /// Point-id triples of every triangle, counter-clockwise in (x, y), with their colours.
    pub fn indexed_triangles(&self) -> impl Iterator<Item = ([u32; 3], [Rgba; 3])> + '_ {
        self.cdt.inner_faces().map(|f| {
            let ids = f.vertices().map(|v| v.fix().index() as u32);
            (ids, self.face_colors[f.fix().index()])
        })
    }

    /// Every constraint edge as an ordered pair of point ids.
    pub(crate) fn constraint_edges(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        self.cdt.undirected_edges().filter(|e| e.is_constraint_edge()).map(|e| {
            let [a, b] = e.vertices().map(|v| v.fix().index() as u32);
            (a.min(b), a.max(b))
        })
    }

    /// The painted colour at canvas point `p` (interpolated inside its triangle), or `None`
    /// outside the canvas. On an edge or a point, one of the adjacent triangles is used.
    pub fn color_at(&self, p: DVec2) -> Option<Rgba> {
        if !p.is_finite() {
            return None;
        }
        if let PositionInTriangulation::OutsideOfConvexHull(_) = self.cdt.locate(to_point(p)) {
            return None;
        }
        self.face_at_probe(p).map(|f| self.eval_face(f, p))
    }

    fn face_at_probe(&self, probe: DVec2) -> Option<FixedFaceHandle<InnerTag>> {
        match self.cdt.locate(to_point(probe)) {
            PositionInTriangulation::OnFace(f) => Some(f),
            PositionInTriangulation::OnEdge(e) | PositionInTriangulation::OutsideOfConvexHull(e) => {
                let e = self.cdt.directed_edge(e);
                e.face().as_inner().or_else(|| e.rev().face().as_inner()).map(|f| f.fix())
            }
            PositionInTriangulation::OnVertex(v) => self
                .cdt
                .vertex(v)
                .out_edges()
                .find_map(|e| e.face().as_inner())
                .map(|f| f.fix()),
            PositionInTriangulation::NoTriangulation => None,
        }
    }

    /// The colour field at `x`, as seen from the side of `probe`.
    ///
    /// `probe` must be a point near `x` such that the open segment `probe -> x` crosses no
    /// boundary edge (compositing uses the centroid of a new triangle that has `x` as a corner).
    /// The walk goes from the triangle containing `probe` towards `x`, never crossing a boundary,
    /// and evaluates the last triangle's linear colour at `x` (clamped to the triangle). So a
    /// point that lies on a boundary (an intersection point, or a new point on an old stroke's
    /// edge) gets the colour of the correct side, even when rounding put it a hair across.
    pub(crate) fn limit(&self, x: DVec2, probe: DVec2) -> Rgba {
        let Some(mut face) = self.face_at_probe(probe) else {
            return Rgba::TRANSPARENT;
        };
        for _ in 0..MAX_WALK {
            let f = self.cdt.face(face);
            let pts = f.positions().map(to_dvec);
            let bary = barycentric(pts, x);
            if bary.iter().all(|&b| b >= -1e-12) {
                break;
            }
            // Leave through the edge that the segment probe -> x crosses.
            let edges = f.adjacent_edges();
            let mut exit = None;
            for i in 0..3 {
                if bary[i] < 0.0 {
                    let (a, b) = (pts[(i + 1) % 3], pts[(i + 2) % 3]);
                    if segments_cross(probe, x, a, b) {
                        exit = Some(i);
                        break;
                    }
                }
            }
            let i = exit.unwrap_or_else(|| argmin(bary));
            let e = edges[(i + 1) % 3];
            if e.is_constraint_edge() {
                break;
            }
            match e.rev().face().as_inner() {
                Some(next) => face = next.fix(),
                None => break,
            }
        }
        self.eval_face(face, x)
    }

    /// The linear colour of `face` at `x`, with `x` clamped into the triangle. At a corner it is
    /// that corner's colour exactly (no premultiply round trip), so untouched colours never drift.
    fn eval_face(&self, face: FixedFaceHandle<InnerTag>, x: DVec2) -> Rgba {
        let f = self.cdt.face(face);
        let pts = f.positions().map(to_dvec);
        let colors = self.face_colors[face.index()];
        if let Some(i) = pts.iter().position(|&p| p == x) {
            return colors[i];
        }
        let mut w = barycentric(pts, x).map(|b| b.max(0.0));
        let sum: f64 = w.iter().sum();
        if sum <= 0.0 || !sum.is_finite() {
            w = [1.0 / 3.0; 3];
        } else {
            w = w.map(|b| b / sum);
        }
        Rgba::mix(&colors, &w)
    }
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
        let Some(start) = outs.iter().position(|&e| cdt.is_constraint_edge(e.as_undirected())) else {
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

fn argmin(v: [f64; 3]) -> usize {
    let mut best = 0;
    for i in 1..3 {
        if v[i] < v[best] {
            best = i;
        }
    }
    best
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
