//! Phase 1b of compositing, soft strokes only: refining the falloff (see [`Falloff`]).

use glam::DVec2;
use spade::handles::{DirectedEdgeHandle, FixedFaceHandle, FixedVertexHandle, InnerTag};
use spade::{CdtEdge, Point2, PositionInTriangulation, Triangulation as _};

use super::super::edge_set::EdgeSet;
use super::super::guard;
use super::super::hashing::{FastMap, FastSet};
use super::super::mesh::{eval, limit, locate, morton};
use super::super::stroke_mesh::StrokeField;
use super::super::triangulation::{Cdt, barycentric, to_dvec, to_point};
use super::region::RegionView;
use super::{centroid, over_with_coverage};
use crate::canvas::TriId;
use crate::color::Rgba;
use crate::stroke::Stroke;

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
pub(super) struct Falloff<'a> {
    brush: Rgba,
    field: &'a StrokeField,
    old_mesh: &'a RegionView<'a>,
    old_edges: &'a EdgeSet,
    /// Centroids this close to a corner are not inserted.
    merge: f64,
    /// The stroke's bounding box.
    lo: DVec2,
    hi: DVec2,
    /// Which vertices a constraint edge meets (only those have more than one sector). The
    /// refinement adds points inside faces only, never on an edge, so every vertex it adds, with
    /// an index past these, has none.
    constrained: Vec<bool>,
    /// A corner's colour, by (vertex, the boundary its sector starts at): a corner on a boundary
    /// (an old one, a new contour, or both at an intersection point) has one colour per side,
    /// read from the side of the face being tested, so every side's is well defined.
    corner_cache: FastMap<(usize, Option<usize>), Option<Rgba>>,
    /// Where the last walk in the old mesh ended: the next one starts there.
    hint: Option<TriId>,
    /// The painted colour of every point inserted, by local index: it is the colour the
    /// compositor gives such a point (one arc, no boundary), computed here already.
    refined: FastMap<usize, Rgba>,
}

impl<'a> Falloff<'a> {
    /// Refines `cdt` (the region's local triangulation with the stroke's contours in it) and
    /// returns the painted colour of each point it inserted, by local index.
    pub fn refine(
        cdt: &mut Cdt,
        stroke: &Stroke,
        field: &'a StrokeField,
        old_mesh: &'a RegionView<'a>,
        old_edges: &'a EdgeSet,
        merge: f64,
    ) -> FastMap<usize, Rgba> {
        let (lo, hi) = stroke.bounds();
        let constrained = cdt
            .vertices()
            .map(|v| v.out_edges().any(|e| e.is_constraint_edge()))
            .collect();
        let mut falloff = Falloff {
            brush: stroke.brush.color,
            field,
            old_mesh,
            old_edges,
            merge,
            lo,
            hi,
            constrained,
            corner_cache: FastMap::default(),
            hint: None,
            refined: FastMap::default(),
        };
        // The first round looks at every face; a later one only at the faces around the points
        // the round before inserted, because every face an insertion makes has the new point as
        // a corner.
        let mut faces: Vec<FixedFaceHandle<InnerTag>> =
            cdt.inner_faces().map(|f| f.fix()).collect();
        // Along the Z-order curve, so that each walk in the old mesh starts next to its target.
        let size = old_mesh_size(cdt);
        let z = |cdt: &Cdt, f: FixedFaceHandle<InnerTag>| {
            morton(
                centroid(cdt.face(f).positions().map(to_dvec)) - size.0,
                size.1,
            )
        };
        faces.sort_by_cached_key(|&f| z(cdt, f));
        for round in 0..4 {
            let todo = falloff.misses(cdt, &faces, round);
            let Some(inserted) = falloff.insert(cdt, todo) else {
                break;
            };
            faces = faces_around(cdt, inserted);
            if faces.is_empty() {
                break;
            }
        }
        falloff.refined
    }

    /// The painted colour at `p`, whose model coverage is `c`.
    fn painted_with(&mut self, p: DVec2, c: f64) -> Option<Rgba> {
        let t = locate(self.old_mesh, p, self.hint)?;
        self.hint = Some(t);
        Some(over_with_coverage(self.brush, c, eval(self.old_mesh, t, p)))
    }

    /// The colours of a face's corners as seen from inside it (from `probe`, a point of the
    /// face), or `None` where the old canvas cannot be read.
    fn corners(
        &mut self,
        cdt: &Cdt,
        f: FixedFaceHandle<InnerTag>,
        probe: DVec2,
    ) -> Option<[Rgba; 3]> {
        let face = cdt.face(f);
        let p = face.positions().map(to_dvec);
        let vs = face.vertices();
        let edges_of = face.adjacent_edges();
        let mut corners = [Rgba::TRANSPARENT; 3];
        for k in 0..3 {
            let v = vs[k].fix().index();
            let side = if self.constrained.get(v).copied().unwrap_or(false) {
                sector_of(edges_of[k])
            } else {
                None
            };
            let key = (v, side);
            let color = match self.corner_cache.get(&key) {
                Some(&color) => color,
                None => {
                    let color = if side.is_none() {
                        self.painted_with(p[k], self.field.model_coverage(p[k]))
                    } else {
                        let (below, at) =
                            limit(self.old_mesh, self.old_edges, p[k], probe, self.hint);
                        self.hint = at;
                        Some(over_with_coverage(
                            self.brush,
                            self.field.model_coverage(p[k]),
                            below,
                        ))
                    };
                    self.corner_cache.insert(key, color);
                    color
                }
            };
            corners[k] = color?;
        }
        Some(corners)
    }

    /// The faces of `faces` inside the stroke's falloff whose corners miss the painted colour at
    /// their centroid, worst first.
    fn misses(
        &mut self,
        cdt: &Cdt,
        faces: &[FixedFaceHandle<InnerTag>],
        round: usize,
    ) -> Vec<Miss> {
        let mut todo = Vec::new();
        for &f in faces {
            let face = cdt.face(f);
            let p = face.positions().map(to_dvec);
            let c = centroid(p);
            if c.cmplt(self.lo).any() || c.cmpgt(self.hi).any() {
                continue;
            }
            let cov = self.field.model_coverage(c);
            // After the first round every face has an inserted point as a corner, which is
            // inside the outer contour, and no face crosses a contour: so the face is inside too.
            if !(cov > 0.0 && cov < 1.0 && (round > 0 || self.field.in_outer(c))) {
                continue;
            }
            if p.iter().any(|q| q.distance(c) <= self.merge) {
                continue;
            }
            let corners = self.corners(cdt, f, c);
            let truth = self.painted_with(c, cov);
            let Some((corners, truth)) = corners.zip(truth) else {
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
        todo
    }

    /// Inserts the centroids of `todo` that still miss, and returns them with their rank, or
    /// `None` once [`MAX_FALLOFF_POINTS`] are in.
    ///
    /// Each walk starts at a corner of the face the centroid came from (still beside it after
    /// the round's earlier insertions), which keeps walks short. Spade's point location can
    /// still walk in circles in a constrained triangulation and give up with a panic (soak
    /// SEED=21: a valid triangulation, no face folded, after 674 refinement points): it only
    /// reads, so that centroid is skipped, and the insertion, which repeats the very same walk
    /// from the same hint, only runs after it succeeded. A centroid whose face an insertion
    /// before it in this round already changed is inserted only if the face that holds it now
    /// still misses its colour there: neighbouring faces of one round fail together, and one new
    /// point often fixes both.
    fn insert(
        &mut self,
        cdt: &mut Cdt,
        todo: Vec<Miss>,
    ) -> Option<Vec<(usize, FixedVertexHandle)>> {
        let mut inserted = Vec::new();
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
                if let Some(corners) = self.corners(cdt, f, c) {
                    let guess = Rgba::mix(&corners, &barycentric(p, c));
                    if guess.max_diff_255(truth) <= REFINE_TOLERANCE_255 {
                        continue;
                    }
                }
            }
            if let Ok(v) = cdt.insert_with_hint(to_point(c), near) {
                inserted.push((rank, v));
                self.refined.insert(v.index(), truth);
                self.corner_cache.insert((v.index(), None), Some(truth));
                if self.refined.len() >= MAX_FALLOFF_POINTS {
                    return None;
                }
            }
        }
        Some(inserted)
    }
}

/// The faces around the inserted points, in the order of the points' faces, which is the
/// Z-order of the round's faces (the points came worst first): walks stay short.
fn faces_around(
    cdt: &Cdt,
    mut inserted: Vec<(usize, FixedVertexHandle)>,
) -> Vec<FixedFaceHandle<InnerTag>> {
    inserted.sort_unstable();
    let mut seen: FastSet<FixedFaceHandle<InnerTag>> = FastSet::default();
    let mut faces = Vec::new();
    for (_, v) in inserted {
        for e in cdt.vertex(v).out_edges() {
            if let Some(f) = e.face().as_inner().map(|f| f.fix())
                && seen.insert(f)
            {
                faces.push(f);
            }
        }
    }
    faces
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
