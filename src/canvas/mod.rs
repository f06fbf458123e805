//! The canvas (paper section 3): mesh points, boundary edges and colour arcs, as an immutable
//! value.
//!
//! A [`Canvas`] is cheap to clone (O(1): persistent collections, `dense` tries for everything
//! keyed by id and an `edge_set` trie for the boundary edges, and a shared cached
//! triangulation) and [`Canvas::paint`] returns a new canvas, leaving the old one untouched.
//!
//! * **Points** have stable ids in creation order (`0, 1, 2, ...`, never reused: the next one
//!   is [`Canvas::next_point`]); a point never moves. Points strictly inside the area an
//!   opaque stroke covers fully are removed when it is committed, with their boundary edges and
//!   arcs (nothing there can be seen), so ids can have gaps.
//! * **Boundary edges** are unordered pairs of point ids; no triangle crosses one.
//! * **Colour arcs** per point, see [`arcs`].
//! * **Triangles** are not part of the model (any valid constrained triangulation will do) but
//!   one is cached per snapshot in [`Triangulation`], with every corner's colour resolved, so that
//!   rendering, checking and exporting never triangulate.
//!
//! The blank canvas (5.1) is the rectangle `[0, width] x [0, height]` (y down on screen; the
//! model itself is plain (x, y)) with points at the corners and side midpoints joined by
//! boundary edges. The arc of a border point that faces into the canvas has the background
//! colour; the one facing out is transparent (nothing is painted outside the canvas).

pub mod arcs;
pub mod check;
mod composite;
pub mod delta;
pub(crate) mod dense;
pub(crate) mod edge_set;
pub(crate) mod guard;
pub(crate) mod hashing;
mod ids;
pub(crate) mod mesh;
pub mod painted;
pub mod stroke_mesh;
pub mod triangulation;
mod whole;

use glam::DVec2;
use spade::Triangulation as _;

use crate::color::Rgba;
use crate::stroke::{Stroke, StrokeError};
use crate::vectorize;
use crate::vectorize::VectorizeError;
pub use arcs::ColorArcs;
pub use check::CheckError;
pub use delta::SnapshotDelta;
pub(crate) use dense::Dense;
pub(crate) use edge_set::EdgeSet;
pub use guard::install_quiet_hook;
pub use ids::{PointId, TriId};
use mesh::Mesh;
pub use painted::PaintedScales;
pub use stroke_mesh::StrokeMesh;
pub use triangulation::{Bounds, CHUNK_LEVEL, Chunk, ChunkId, ChunkRef, RenderTri, Triangulation};
use triangulation::{Cdt, mesh_from_cdt, to_point};

/// A boundary edge: two point ids, smaller first.
pub type Edge = (PointId, PointId);

/// Largest canvas side, in canvas units.
pub const MAX_CANVAS_SIZE: f64 = 1e9;

#[derive(Debug, thiserror::Error)]
pub enum CanvasError {
    #[error("canvas size {0}x{1} must be finite, positive and at most 1e9")]
    Size(f64, f64),
    #[error("background colour {0:?} must have every channel within [0, 1]")]
    Background([f32; 4]),
    #[error(transparent)]
    Stroke(#[from] StrokeError),
    #[error(transparent)]
    Vectorize(#[from] VectorizeError),
    #[error("the canvas would exceed {0} points")]
    TooManyPoints(usize),
    #[error("the canvas has used up its {0} triangle ids")]
    TooManyTriangles(TriId),
    #[error("point {0} would have more than {max} boundary edges", max = arcs::MAX_ARCS)]
    TooManyArcs(PointId),
    #[error("the triangulator rejected a point: {0}")]
    Triangulation(String),
}

/// Counts that describe a canvas.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Stats {
    pub points: usize,
    pub boundary_edges: usize,
    pub triangles: usize,
}

/// One immutable snapshot of a painting.
#[derive(Clone, Debug)]
pub struct Canvas {
    size: DVec2,
    background: Rgba,
    points: Dense<PointId, DVec2>,
    edges: EdgeSet,
    arcs: Dense<PointId, ColorArcs>,
    /// The id the next new point gets: above every id ever used in this canvas's line.
    next_point: PointId,
    mesh: Mesh,
    /// The scale each point was painted at (see [`painted`]): not part of the model, and not
    /// compared.
    painted: PaintedScales,
    /// Whether painting on this canvas simplifies the region each stroke touched (module
    /// `composite::simplify`); the canvases painted from it inherit the setting.
    simplify: bool,
}

impl PartialEq for Canvas {
    /// Two canvases are equal when their model is: points (ids included), boundary edges and
    /// colour arcs. The cached triangulation is derived data and not compared.
    fn eq(&self, other: &Canvas) -> bool {
        self.size == other.size
            && self.background == other.background
            && self.points == other.points
            && self.edges == other.edges
            && self.arcs == other.arcs
    }
}

impl Canvas {
    /// The blank canvas of section 5.1.
    pub fn blank(width: f64, height: f64, background: Rgba) -> Result<Canvas, CanvasError> {
        let ok = |v: f64| v.is_finite() && v > 0.0 && v <= MAX_CANVAS_SIZE;
        if !ok(width) || !ok(height) {
            return Err(CanvasError::Size(width, height));
        }
        if !background.is_valid() {
            return Err(CanvasError::Background(background.0));
        }
        let (w, h) = (width, height);
        // Counter-clockwise in (x, y): corners and side midpoints.
        let border = [
            DVec2::new(0.0, 0.0),
            DVec2::new(w * 0.5, 0.0),
            DVec2::new(w, 0.0),
            DVec2::new(w, h * 0.5),
            DVec2::new(w, h),
            DVec2::new(w * 0.5, h),
            DVec2::new(0.0, h),
            DVec2::new(0.0, h * 0.5),
        ];
        let n = border.len() as u32;
        let mut cdt = Cdt::new();
        for p in border {
            cdt.insert(to_point(p))
                .map_err(|e| CanvasError::Triangulation(format!("{e:?}")))?;
        }
        let mut edges = EdgeSet::new();
        let mut arcs = Dense::new();
        for i in 0..n {
            let (prev, next) = ((i + n - 1) % n, (i + 1) % n);
            cdt.add_constraint(
                spade::handles::FixedVertexHandle::from_index(i as usize),
                spade::handles::FixedVertexHandle::from_index(next as usize),
            );
            let (i, prev, next) = (PointId(i), PointId(prev), PointId(next));
            edges.insert((i.min(next), i.max(next)));
            // The sector from `next` turning counter-clockwise reaches `prev` through the
            // canvas interior (the border runs counter-clockwise); from `prev` it goes outside.
            arcs.insert(
                i,
                ColorArcs::new(vec![
                    (Some(next), background),
                    (Some(prev), Rgba::TRANSPARENT),
                ]),
            );
        }
        let size = DVec2::new(w, h);
        let ids: Vec<PointId> = (0..n).map(PointId).collect();
        let mesh = mesh_from_cdt(&cdt, &ids, &arcs, size);
        let points = border
            .into_iter()
            .enumerate()
            .map(|(i, p)| (PointId(i as u32), p))
            .collect();
        Ok(Canvas {
            size,
            background,
            points,
            edges,
            arcs,
            next_point: PointId(n),
            mesh,
            painted: PaintedScales::default(),
            simplify: true,
        })
    }

    pub fn width(&self) -> f64 {
        self.size.x
    }

    pub fn height(&self) -> f64 {
        self.size.y
    }

    pub fn size(&self) -> DVec2 {
        self.size
    }

    pub fn background(&self) -> Rgba {
        self.background
    }

    /// Point positions by point id (ids below [`Canvas::next_point`], with gaps where points
    /// were removed).
    pub fn points(&self) -> &Dense<PointId, DVec2> {
        &self.points
    }

    /// The id the next new point will get.
    pub fn next_point(&self) -> PointId {
        self.next_point
    }

    pub fn edges(&self) -> &EdgeSet {
        &self.edges
    }

    /// Colour arcs by point id.
    pub fn arcs(&self) -> &Dense<PointId, ColorArcs> {
        &self.arcs
    }

    /// This canvas with simplification (paper 6.4, module `composite::simplify`) on or off for
    /// the strokes painted on it and on the canvases painted from it. On by default; the
    /// overpainting benchmark's `--no-simplify` turns it off, to compare.
    pub fn with_simplification(mut self, on: bool) -> Canvas {
        self.simplify = on;
        self
    }

    /// Whether painting on this canvas simplifies what each stroke touched.
    pub fn simplifies(&self) -> bool {
        self.simplify
    }

    /// The scale each point was painted at.
    pub fn painted_scales(&self) -> &PaintedScales {
        &self.painted
    }

    /// Records that the points from `first` on were painted through a view of `zoom` (what the
    /// history does for a snapshot it loads), and inherits `parent`'s record where this canvas
    /// has none (a snapshot stored whole).
    pub(crate) fn note_painted(&mut self, parent: &Canvas, zoom: f64) {
        if self.painted.is_empty() {
            self.painted = parent.painted.clone();
        }
        if self.next_point > parent.next_point {
            self.painted.record(parent.next_point, 1.0 / zoom);
        }
    }

    /// The cached triangulation of this snapshot.
    pub fn triangulation(&self) -> Triangulation<'_> {
        Triangulation { mesh: &self.mesh }
    }

    pub fn stats(&self) -> Stats {
        Stats {
            points: self.points.len(),
            boundary_edges: self.edges.len(),
            triangles: self.mesh.num_triangles(),
        }
    }

    /// Rebuilds a canvas from its model (for loading files): the triangulation is recomputed
    /// from the points and boundary edges, and the model is checked before it is returned.
    pub fn from_parts(
        size: DVec2,
        background: Rgba,
        points: Vec<DVec2>,
        edges: Vec<Edge>,
        arcs: Vec<ColorArcs>,
    ) -> Result<Canvas, CheckError> {
        let n = u32::try_from(points.len()).map_err(|_| CheckError::TooManyPoints)?;
        let points = (0..).map(PointId).zip(points).collect();
        Canvas::from_parts_by_id(
            size,
            background,
            points,
            edges,
            (0..).map(PointId).zip(arcs).collect(),
            PointId(n),
        )
    }

    /// [`Canvas::from_parts`] of a model whose point ids may have gaps (points were removed):
    /// points and arcs by id, increasing, below `next_point`.
    pub fn from_parts_by_id(
        size: DVec2,
        background: Rgba,
        points: Vec<(PointId, DVec2)>,
        edges: Vec<Edge>,
        arcs: Vec<(PointId, ColorArcs)>,
        next_point: PointId,
    ) -> Result<Canvas, CheckError> {
        if let Some(w) = points.windows(2).find(|w| w[0].0 >= w[1].0) {
            return Err(CheckError::BadPoint(w[1].0));
        }
        if let Some(&(id, _)) = points.last().filter(|p| p.0 >= next_point) {
            return Err(CheckError::BadPoint(id));
        }
        if points.len() != arcs.len() || points.iter().zip(&arcs).any(|(p, a)| p.0 != a.0) {
            return Err(CheckError::ArcCount {
                points: points.len(),
                arcs: arcs.len(),
            });
        }
        // By id, for the checks (a gap is `None`).
        let n = points.last().map_or(0, |p| p.0.0 as usize + 1);
        let mut by_id: Vec<Option<DVec2>> = vec![None; n];
        let mut arcs_by_id: Vec<Option<ColorArcs>> = vec![None; n];
        for (&(id, p), (_, a)) in points.iter().zip(&arcs) {
            by_id[id.0 as usize] = Some(p);
            arcs_by_id[id.0 as usize] = Some(a.clone());
        }
        check::check_parts(size, background, &by_id, &edges, &arcs_by_id)?;
        // The triangulation's vertices are the points in id order.
        let ids: Vec<PointId> = points.iter().map(|p| p.0).collect();
        let local = |v: PointId| ids.binary_search(&v).unwrap_or(0);
        let verts: Vec<_> = points.iter().map(|&(_, p)| to_point(p)).collect();
        let cons: Vec<[usize; 2]> = edges.iter().map(|&(a, b)| [local(a), local(b)]).collect();
        let mut conflicts = 0usize;
        let cdt = Cdt::try_bulk_load_cdt(verts, cons, |_| conflicts += 1)
            .map_err(|e| CheckError::Triangulation(format!("{e:?}")))?;
        if conflicts > 0 {
            return Err(CheckError::Triangulation(format!(
                "{conflicts} boundary edges cross others"
            )));
        }
        if cdt.num_vertices() != points.len() {
            return Err(CheckError::DuplicatePoints);
        }
        let arcs: Dense<PointId, ColorArcs> = arcs.into_iter().collect();
        let mesh = mesh_from_cdt(&cdt, &ids, &arcs, size);
        let canvas = Canvas {
            size,
            background,
            next_point,
            points: points.into_iter().collect(),
            edges: edges.into_iter().collect(),
            arcs,
            mesh,
            painted: PaintedScales::default(),
            simplify: true,
        };
        canvas.check()?;
        Ok(canvas)
    }

    /// The painted colour at canvas point `p`, or `None` outside the canvas.
    pub fn color_at(&self, p: DVec2) -> Option<Rgba> {
        self.triangulation().color_at(p, self.size)
    }

    /// Validates every invariant (see [`check`]).
    pub fn check(&self) -> Result<(), CheckError> {
        check::check(self)
    }

    /// Composites `stroke` onto this canvas and returns the new canvas; `self` is untouched.
    ///
    /// A stroke wholly outside the canvas, or too thin to cover a pixel of its view, returns an
    /// equal canvas. Invalid input is an error, and so is the triangulator panicking on some
    /// geometry that compositing could not work around: that panic is caught here (see
    /// `guard`), so the document the caller holds is never lost.
    ///
    /// ```
    /// use tripaint::canvas::Canvas;
    /// use tripaint::color::Rgba;
    /// use tripaint::stroke::Stroke;
    ///
    /// let blank = Canvas::blank(1000.0, 1000.0, Rgba::WHITE)?;
    /// let red = Rgba::new(1.0, 0.0, 0.0, 1.0);
    /// let painted = blank.paint(&Stroke::hard(20.0, red).through([(300.0, 500.0), (700.0, 500.0)]))?;
    /// let at = |c: &Canvas, x, y| c.color_at(glam::DVec2::new(x, y)).unwrap();
    /// assert_eq!(at(&painted, 500.0, 500.0), red); // inside the stroke: its colour
    /// assert_eq!(at(&painted, 500.0, 560.0), Rgba::WHITE); // beyond its 20 px radius
    /// assert_eq!(at(&blank, 500.0, 500.0), Rgba::WHITE); // the old snapshot is untouched
    /// painted.check()?; // every invariant holds
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn paint(&self, stroke: &Stroke) -> Result<Canvas, CanvasError> {
        self.paint_with_delta(stroke).map(|(canvas, _)| canvas)
    }

    /// [`Canvas::paint`], also returning the new canvas's delta against this one, exactly what
    /// [`Canvas::delta_from`] would compute, recorded while compositing instead of found by a
    /// structural diff afterwards (the history keeps it for the next save).
    pub fn paint_with_delta(
        &self,
        stroke: &Stroke,
    ) -> Result<(Canvas, SnapshotDelta), CanvasError> {
        stroke.validate()?;
        let contours = vectorize::vectorize(stroke, self.size)?;
        if contours.contours.is_empty() {
            let unchanged = SnapshotDelta {
                next_tri: self.mesh.next_tri,
                next_point: Some(self.next_point),
                ..SnapshotDelta::default()
            };
            return Ok((self.clone(), unchanged));
        }
        guard::quietly(|| composite::composite(self, stroke, &contours)).unwrap_or_else(|what| {
            Err(CanvasError::Triangulation(format!(
                "internal failure, stroke not applied: {what}"
            )))
        })
    }

    /// The stroke's own triangle mesh (paper 4.2), for inspection and tests.
    pub fn stroke_mesh(&self, stroke: &Stroke) -> Result<StrokeMesh, CanvasError> {
        stroke.validate()?;
        let contours = vectorize::vectorize(stroke, self.size)?;
        Ok(StrokeMesh::new(stroke, &contours))
    }
}
