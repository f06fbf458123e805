//! Phase 0 of compositing: the region to retriangulate (paper 5.4).
//!
//! The paper marks the cells of a static grid that the stroke covers; a static grid cannot
//! serve strokes twelve decades of scale apart (one cell would hold a whole zoomed-in painting,
//! or a stroke would cover millions of cells). Instead a flood fill over the persistent mesh's
//! adjacency, started under the stroke, collects the triangles that meet the stroke (tested
//! against a grid of up to 128 x 128 cells fitted to the stroke itself, so it adapts to any
//! scale), and adds the full star of each of their points. The region's outer ring and the old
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
use crate::canvas::{PointId, TriId};
use crate::vectorize::{Contours, Level, Shape};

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
/// the area they enclose, on a coarse grid of cells), found by a flood fill from the triangle
/// under the first point of each outer contour, plus the stars of the corners on its ring.
/// With `interior`, the part of it deep inside the stroke is split off (see [`Interior`]).
pub(super) fn affected_region(
    canvas: &Canvas,
    contours: &Contours,
    interior: Option<&StrokeField>,
) -> Result<(FastMap<TriId, Tri>, Interior), CanvasError> {
    let mesh = &canvas.mesh;
    let cells = StrokeCells::new(contours);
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
            if cells.meets(next.positions) {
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
        Some(field) => Interior::split_off(&mut region, &cells, field),
        None => Interior::default(),
    };
    Ok((region, interior))
}

/// The old triangles deep inside a hard stroke (or a soft stroke's core), which keep their
/// shape and only take the stroke's colour (`brush over old`, the colour the full path gives an
/// old point wholly covered by the stroke). Nothing of the stroke's geometry comes near them,
/// so triangulating them again would only find them again: on a large stroke over dense old
/// geometry that is most of the region (the zooming benchmark's slowest stroke, 36 px over dense
/// paint: 11,038 of its 16,383 triangles), and recolouring them in place costs a fraction of it
/// (that stroke 230 M -> 156 M instructions, with the finer grid of [`StrokeCells`]).
///
/// A triangle is held when its bounding box lies in [`Cell::Inside`] cells and it is not on the
/// canvas border; a point is held when every triangle around it is (its whole star is in the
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
        cells: &StrokeCells,
        field: &StrokeField,
    ) -> Interior {
        // A point is not held when it is a corner of a triangle that is not.
        let mut held: Vec<TriId> = Vec::new();
        let mut not_held: FastSet<PointId> = FastSet::default();
        for (&id, t) in region.iter() {
            if (0..3).all(|k| t.neighbour(k).is_some()) && cells.holds(t.positions) {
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

/// The cells of a grid over the stroke that its contour segments come near, or that lie inside
/// it: a cheap, conservative "does this triangle meet the stroke" test, much tighter than the
/// stroke's bounding box for long diagonal or curved strokes, and (with [`Cell::Inside`]) a
/// "does the stroke cover all of this triangle, with no contour near" test.
pub(super) struct StrokeCells {
    lo: DVec2,
    cell: DVec2,
    n: usize,
    state: Vec<Cell>,
}

/// What a cell of [`StrokeCells`] holds of the stroke.
#[derive(Clone, Copy, PartialEq)]
enum Cell {
    Outside,
    /// A contour segment comes within a raster step of the cell.
    Contour,
    /// Inside a soft stroke's outer contours, outside its core, no contour near.
    Covered,
    /// Where the stroke covers fully (inside a hard stroke's outer contours, a soft one's
    /// inner ones), no contour near: on one side of every boundary the stroke makes.
    Inside,
}

impl StrokeCells {
    /// Cells per side: finer cells make a tighter region and a larger interior; the grid is
    /// filled row by row, so it costs about its 16,384 cells, small beside any commit (from 64,
    /// commits of strokes under 8 px went 4% faster under valgrind, the tighter region paying).
    const MAX_CELLS_PER_SIDE: usize = 128;

    pub fn new(contours: &Contours) -> StrokeCells {
        let mut lo = DVec2::splat(f64::INFINITY);
        let mut hi = DVec2::splat(f64::NEG_INFINITY);
        for p in contours.contours.iter().flat_map(|c| &c.points) {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let pad = contours.grid_step;
        let (lo, hi) = (lo - DVec2::splat(pad), hi + DVec2::splat(pad));
        let n = Self::MAX_CELLS_PER_SIDE;
        let cell = ((hi - lo) / n as f64).max(DVec2::splat(f64::MIN_POSITIVE));
        let mut cells = StrokeCells {
            lo,
            cell,
            n,
            state: vec![Cell::Outside; n * n],
        };
        let centre = |x: usize, y: usize| lo + (DVec2::new(x as f64, y as f64) + 0.5) * cell;
        // Covered: by the even-odd rule of the outer contours (as `StrokeField::in_outer`) at
        // each cell's centre. A hard stroke's cover is full everywhere inside; a soft one's only
        // inside its core, the inner contours.
        match contours.shape {
            Shape::Hard => cells.fill(contours, Level::Outer, Cell::Inside),
            Shape::Soft { .. } => {
                cells.fill(contours, Level::Outer, Cell::Covered);
                cells.fill(contours, Level::Inner, Cell::Inside);
            }
        }
        // Near a segment: the segment meets the cell grown by `pad` (their bounding boxes
        // overlap, and the grown cell's corners are not all on one side of the segment's line:
        // the separating-axis test of a segment and a box).
        let half = cell * 0.5 + DVec2::splat(pad);
        for c in &contours.contours {
            let m = c.points.len();
            for i in 0..m {
                let (a, b) = (c.points[i], c.points[(i + 1) % m]);
                let (x0, y0) = cells.index(a.min(b) - DVec2::splat(pad));
                let (x1, y1) = cells.index(a.max(b) + DVec2::splat(pad));
                let normal = (b - a).perp();
                let reach = normal.abs().dot(half);
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        if normal.dot(centre(x, y) - a).abs() <= reach {
                            cells.state[y * n + x] = Cell::Contour;
                        }
                    }
                }
            }
        }
        cells
    }

    /// Gives `state` to the cells whose centre lies inside the contours of `level` (even-odd),
    /// from where they cross each row's centre line.
    fn fill(&mut self, contours: &Contours, level: Level, state: Cell) {
        let (lo, cell, n) = (self.lo, self.cell, self.n);
        let row_y = |row: usize| lo.y + (row as f64 + 0.5) * cell.y;
        let mut crossings: Vec<Vec<f64>> = vec![Vec::new(); n];
        for c in contours.contours.iter().filter(|c| c.level == level) {
            let m = c.points.len();
            for i in 0..m {
                let (a, b) = (c.points[i], c.points[(i + 1) % m]);
                if a.y == b.y {
                    continue;
                }
                // Rows whose centre line lies in [min y, max y) of the segment.
                let (y0, y1) = (a.y.min(b.y), a.y.max(b.y));
                let first = ((y0 - lo.y) / cell.y - 0.5).ceil().max(0.0) as usize;
                for (row, cross) in crossings.iter_mut().enumerate().skip(first) {
                    let yc = row_y(row);
                    if yc >= y1 {
                        break;
                    }
                    if yc >= y0 {
                        cross.push(a.x + (b.x - a.x) * ((yc - a.y) / (b.y - a.y)));
                    }
                }
            }
        }
        for (y, cross) in crossings.iter_mut().enumerate() {
            cross.sort_unstable_by(f64::total_cmp);
            for pair in cross.chunks_exact(2) {
                // The cells whose centre lies strictly between the two crossings.
                let from = ((pair[0] - lo.x) / cell.x - 0.5).floor() + 1.0;
                let to = ((pair[1] - lo.x) / cell.x - 0.5).ceil() - 1.0;
                let (from, to) = (from.max(0.0) as usize, to.min(n as f64 - 1.0));
                if to >= from as f64 {
                    self.state[y * n + from..=y * n + to as usize].fill(state);
                }
            }
        }
    }

    fn index(&self, p: DVec2) -> (usize, usize) {
        let q = ((p - self.lo) / self.cell).floor();
        let clamp = |v: f64| (v.max(0.0) as usize).min(self.n - 1);
        (clamp(q.x), clamp(q.y))
    }

    /// The rows of cells under the bounding box of triangle `p` (clipped to the grid), and
    /// whether the box lies on the grid whole; `None` when it misses the grid.
    fn under(&self, p: [DVec2; 3]) -> Option<(bool, impl Iterator<Item = &[Cell]>)> {
        let (tl, th) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
        let hi = self.lo + self.cell * self.n as f64;
        if tl.cmpgt(hi).any() || th.cmplt(self.lo).any() {
            return None;
        }
        let whole = tl.cmpge(self.lo).all() && th.cmplt(hi).all();
        let ((x0, y0), (x1, y1)) = (self.index(tl), self.index(th));
        let rows = (y0..=y1).map(move |y| &self.state[y * self.n + x0..=y * self.n + x1]);
        Some((whole, rows))
    }

    /// Whether the bounding box of triangle `p` overlaps a cell the stroke covers or comes
    /// near.
    pub fn meets(&self, p: [DVec2; 3]) -> bool {
        self.under(p)
            .is_some_and(|(_, mut rows)| rows.any(|row| row.iter().any(|&c| c != Cell::Outside)))
    }

    /// Whether the bounding box of triangle `p` lies in [`Cell::Inside`] cells alone: the
    /// stroke covers the whole triangle and no contour comes near it.
    pub fn holds(&self, p: [DVec2; 3]) -> bool {
        self.under(p).is_some_and(|(whole, mut rows)| {
            whole && rows.all(|row| row.iter().all(|&c| c == Cell::Inside))
        })
    }
}
