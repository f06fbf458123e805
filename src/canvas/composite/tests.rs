//! Tests of the compositing pipeline's phases.

use glam::DVec2;

use super::cover::{Cover, StrokeCover};
use super::region::{Interior, affected_region};
use super::{Outcome, composite_in, composite_with};
use crate::canvas::hashing::FastMap;
use crate::canvas::mesh::{TRI_ID_LIMIT, Tri, morton};
use crate::canvas::stroke_mesh::StrokeField;
use crate::canvas::{Canvas, CanvasError};
use crate::canvas::{PointId, TriId};
use crate::color::Rgba;
use crate::stroke::Stroke;
use crate::stroke::{Brush, BrushKind, Sample, View};
use crate::vectorize::vectorize;
use crate::vectorize::{Contour, Contours, Level, Shape};

fn hard(radius: f64, color: Rgba, at: &[(f64, f64)]) -> Stroke {
    Stroke {
        brush: Brush {
            kind: BrushKind::Hard,
            radius,
            color,
        },
        view: View {
            center: DVec2::new(500.0, 500.0),
            zoom: 1.0,
            width: 1000,
            height: 1000,
        },
        samples: at.iter().map(|&(x, y)| Sample::new(x, y)).collect(),
    }
}

/// A stroke that would need triangle ids past the last one is one clear error, not a
/// retry reported as a triangulation failure; the canvas is untouched.
#[test]
fn a_stroke_past_the_last_triangle_id_is_one_clear_error() {
    let mut canvas = Canvas::blank(400.0, 400.0, Rgba::WHITE).unwrap();
    canvas.mesh.next_tri = TriId(TRI_ID_LIMIT.0 - 1);
    let stroke = hard(
        20.0,
        Rgba([0.9, 0.1, 0.1, 1.0]),
        &[(100.0, 100.0), (300.0, 200.0)],
    );
    let e = canvas.paint(&stroke).unwrap_err();
    assert!(
        matches!(e, CanvasError::TooManyTriangles(TRI_ID_LIMIT)),
        "{e}"
    );
    assert_eq!(
        e.to_string(),
        "the canvas has used up its 4294967295 triangle ids"
    );
    assert_eq!(canvas.mesh.next_tri, TriId(TRI_ID_LIMIT.0 - 1));
    // Below the limit the same stroke paints.
    canvas.mesh.next_tri = TriId(1_000);
    assert!(canvas.paint(&stroke).is_ok());
}

fn done(outcome: Result<Outcome, CanvasError>) -> Canvas {
    match outcome {
        Ok(Outcome::Done(done)) => done.0,
        Ok(Outcome::Retry) => panic!("a retry"),
        Ok(Outcome::RingTouched) => panic!("the ring was touched"),
        Err(e) => panic!("{e}"),
    }
}

type Arcs = Vec<(Option<PointId>, [u32; 4])>;

/// Each point's arcs as a sorted list (the two paths may list a point's arcs in another
/// order).
fn sorted_arcs(c: &Canvas) -> Vec<(PointId, Arcs)> {
    c.arcs
        .iter()
        .map(|(id, a)| {
            let mut l: Vec<_> =
                a.0.iter()
                    .map(|&(k, c)| (k, c.0.map(f32::to_bits)))
                    .collect();
            l.sort_unstable();
            (id, l)
        })
        .collect()
}

/// A blank canvas with an `n` x `n` grid of small hard dots from `origin`, 20 px apart,
/// dot `(i, j)` in `color(i, j)`: dense old geometry.
fn dotted(n: usize, origin: f64, color: impl Fn(usize, usize) -> Rgba) -> Canvas {
    let mut base = Canvas::blank(1000.0, 1000.0, Rgba::WHITE).unwrap();
    for i in 0..n {
        for j in 0..n {
            let at = (origin + 20.0 * i as f64, origin + 20.0 * j as f64);
            base = base.paint(&hard(6.0, color(i, j), &[at])).unwrap();
        }
    }
    base
}

/// The region and interior `stroke` splits off `base`, and the canvas after it by the
/// local path and by the whole-canvas path.
fn both_paths(base: &Canvas, stroke: &Stroke) -> (FastMap<TriId, Tri>, Interior, Canvas, Canvas) {
    let contours = vectorize(stroke, base.size).unwrap();
    let field = StrokeField::new(stroke, &contours);
    let (region, interior) = affected_region(base, &contours, Some(&field)).unwrap();
    let local = done(composite_in(base, stroke, &contours, false));
    let full = done(composite_in(base, stroke, &contours, true));
    (region, interior, local, full)
}

/// `a` and `b` differ by less than `tol` (in 1/255) at the grid points `range` x `range`,
/// `step` apart.
fn look_alike(a: &Canvas, b: &Canvas, range: std::ops::RangeInclusive<u32>, step: usize, tol: f32) {
    for y in range.clone().step_by(step) {
        for x in range.clone().step_by(step) {
            let p = DVec2::new(x as f64, y as f64);
            let (ca, cb) = (a.color_at(p).unwrap(), b.color_at(p).unwrap());
            assert!(ca.max_diff_255(cb) < tol, "{p}: {ca:?} vs {cb:?}");
        }
    }
}

/// Old geometry deep inside a hard stroke keeps its triangles and takes the colour the full
/// path gives it: the same points, boundaries and arcs, the same colour everywhere.
#[test]
fn a_hard_stroke_recolours_its_interior_in_place_as_the_full_path_colours_it() {
    // Dense old geometry: a grid of small dots in two colours.
    let base = dotted(8, 430.0, |i, j| match (i + j) % 2 {
        0 => Rgba::new(1.0, 0.0, 0.0, 1.0),
        _ => Rgba::new(0.0, 0.0, 1.0, 0.7),
    });
    let brush = Rgba::new(0.1, 0.8, 0.2, 0.5);
    let stroke = hard(90.0, brush, &[(500.0, 490.0), (505.0, 510.0)]);
    let (region, interior, local, full) = both_paths(&base, &stroke);
    // Most of the dots lie deep inside: their triangles are the interior.
    assert!(
        interior.tris.len() > region.len(),
        "interior {} of {} triangles",
        interior.tris.len(),
        interior.tris.len() + region.len()
    );
    local.check().unwrap();
    full.check().unwrap();
    assert_eq!(local.points, full.points);
    assert_eq!(local.edges, full.edges);
    assert_eq!(sorted_arcs(&local), sorted_arcs(&full));
    // The interior's triangles are the old ones, recoloured.
    for (id, t) in &interior.tris {
        let now = local.mesh.tris[id];
        assert_eq!(now.corners, t.corners);
        assert_eq!(
            now.colours,
            t.colours.map(|c| brush.with_coverage(1.0).over(c))
        );
    }
    look_alike(&local, &full, 400..=600, 7, 1e-3);
}

/// Inside a soft stroke's core the cover is full too: the old triangles there are kept and
/// recoloured, and the canvas looks as the full path paints it.
#[test]
fn a_soft_stroke_recolours_the_interior_of_its_core_in_place() {
    let base = dotted(6, 450.0, |i, j| {
        Rgba::new(0.2 * (i % 3) as f32, 0.5, 0.15 * j as f32, 1.0)
    });
    let brush = Rgba::new(0.9, 0.1, 0.3, 0.6);
    let mut stroke = hard(150.0, brush, &[(500.0, 500.0), (505.0, 505.0)]);
    stroke.brush.kind = BrushKind::Soft { hardness: 0.8 };
    let (region, interior, local, full) = both_paths(&base, &stroke);
    assert!(
        interior.tris.len() > 200,
        "interior {} of {} triangles",
        interior.tris.len(),
        interior.tris.len() + region.len()
    );
    local.check().unwrap();
    for (id, t) in &interior.tris {
        assert_eq!(
            local.mesh.tris[id].colours,
            t.colours.map(|c| brush.over(c))
        );
    }
    // At most 1/255.
    look_alike(&local, &full, 350..=650, 9, 1.0f32.next_up());
}

/// The grid's cells: inside, near the contour, outside; and the two triangle tests.
#[test]
fn the_spatial_index_holds_every_eighth_point_under_its_key() {
    use crate::canvas::check::CheckError;
    use crate::canvas::mesh::SPATIAL_STRIDE;
    use crate::canvas::triangulation::barycentric;
    let stroke = hard(
        20.0,
        Rgba::new(0.2, 0.4, 0.8, 0.7),
        &[(200.0, 300.0), (500.0, 600.0), (800.0, 400.0)],
    );
    let blank = Canvas::blank(1000.0, 1000.0, Rgba::WHITE).expect("a canvas");
    let canvas = blank.paint(&stroke).expect("paints");
    let n = canvas.points.len() as u32;
    assert!(n > 3 * SPATIAL_STRIDE, "{n} points");
    let want: Vec<(u128, PointId)> = (0..n)
        .step_by(SPATIAL_STRIDE as usize)
        .map(|id| {
            (
                morton(canvas.points[&PointId(id)], canvas.size),
                PointId(id),
            )
        })
        .collect();
    let mut have: Vec<(u128, PointId)> = canvas.mesh.spatial.keys().copied().collect();
    have.sort_unstable_by_key(|&(_, id)| id);
    assert_eq!(have, want);
    canvas.check().expect("valid");
    // Every point is found from the index: the walk from the hint reaches its triangle.
    for (id, &p) in canvas.points.iter() {
        let t = canvas.mesh.locate(p, canvas.mesh.hint(p, canvas.size));
        let t = t.unwrap_or_else(|| panic!("point {id} not located"));
        let w = barycentric(canvas.mesh.tris[&t].positions, p);
        assert!(w.iter().all(|&w| w >= -1e-9), "point {id}: {w:?}");
    }
    // A missing or misplaced entry is caught.
    let mut broken = canvas.clone();
    let first = *broken.mesh.spatial.keys().next().expect("an entry");
    broken.mesh.spatial.remove(&first);
    assert!(matches!(
        broken.check(),
        Err(CheckError::SpatialIndex { .. })
    ));
    broken.mesh.spatial.insert((first.0 ^ 1, first.1), ());
    assert!(matches!(
        broken.check(),
        Err(CheckError::SpatialIndex { .. })
    ));
    let mut broken = canvas.clone();
    broken.mesh.spatial.insert((first.0, PointId(1)), ());
    assert!(matches!(
        broken.check(),
        Err(CheckError::SpatialIndex { .. })
    ));
}

#[test]
fn stroke_cover_tells_inside_from_near_the_contour() {
    let square = |lo: f64, hi: f64| Contour {
        level: Level::Outer,
        points: vec![
            DVec2::new(lo, lo),
            DVec2::new(hi, lo),
            DVec2::new(hi, hi),
            DVec2::new(lo, hi),
        ],
    };
    // A square ring: 0..128 with a hole 48..80 (the hole runs the other way round).
    let mut hole = square(48.0, 80.0);
    hole.points.reverse();
    let contours = Contours {
        shape: Shape::Hard,
        grid_step: 1.0,
        contours: vec![square(0.0, 128.0), hole],
    };
    let cells = StrokeCover::new(&contours);
    let tri =
        |x: f64, y: f64, s: f64| [DVec2::new(x, y), DVec2::new(x + s, y), DVec2::new(x, y + s)];
    assert!(cells.holds(tri(10.0, 10.0, 20.0)));
    assert!(cells.holds(tri(84.0, 60.0, 10.0)));
    assert!(cells.meets(tri(10.0, 10.0, 20.0)));
    // Within a raster step of the outer contour, of the hole's, across it, inside the hole.
    assert!(!cells.holds(tri(0.5, 10.0, 5.0)));
    assert!(cells.holds(tri(2.5, 10.0, 5.0)));
    assert!(cells.meets(tri(0.5, 10.0, 5.0)));
    assert!(!cells.holds(tri(40.0, 60.0, 8.5)));
    assert!(cells.meets(tri(40.0, 60.0, 8.5)));
    assert!(!cells.holds(tri(50.0, 60.0, 10.0)));
    assert!(!cells.meets(tri(50.0, 60.0, 10.0)));
    // Outside the stroke altogether.
    assert!(!cells.meets(tri(140.0, 10.0, 5.0)));
    assert!(!cells.holds(tri(140.0, 10.0, 5.0)));
}

/// A long thin diagonal stroke covers what lies in its middle: the cover test is exact, not a
/// grid fitted to the stroke's bounds (whose cells, 1/128 of the bounds, were wider than this
/// 4 px band, so that nothing under it counted as covered and nothing was removed). Also a
/// soft stroke's falloff and core, and a triangle that holds a whole contour loop.
#[test]
fn the_cover_test_is_exact_for_a_long_thin_stroke() {
    // A band 4 px wide from (100, 100) to (1100, 1100).
    let d = DVec2::new(1.0, 1.0).normalize();
    let n = d.perp() * 2.0;
    let (a, b) = (DVec2::splat(100.0), DVec2::splat(1100.0));
    let band = |w: f64| Contour {
        level: Level::Outer,
        points: vec![a - n * w, b - n * w, b + n * w, a + n * w],
    };
    let hard_band = Contours {
        shape: Shape::Hard,
        grid_step: 0.25,
        contours: vec![band(1.0)],
    };
    let cover = StrokeCover::new(&hard_band);
    // A 1 px triangle on the band's centre line, one across its edge, one beside it.
    let at = |c: DVec2| [c, c + DVec2::new(1.0, 0.0), c + DVec2::new(0.0, 1.0)];
    let mid = DVec2::splat(600.0) - DVec2::splat(0.3);
    assert_eq!(cover.classify(at(mid)), Cover::Inside);
    assert_eq!(cover.classify(at(mid + n * 0.8)), Cover::Contour);
    assert_eq!(cover.classify(at(mid + n * 3.0)), Cover::Outside);
    // A big triangle around the whole band meets it (its contour lies inside the triangle).
    let big = [
        DVec2::splat(-5000.0),
        DVec2::new(9000.0, -5000.0),
        DVec2::new(-5000.0, 9000.0),
    ];
    assert_eq!(cover.classify(big), Cover::Contour);
    // Soft: the band of width 4 is the outer contour, the one of width 1 the core.
    let mut core = band(0.25);
    core.level = Level::Inner;
    let soft_band = Contours {
        shape: Shape::Soft {
            inner_fraction: 0.25,
        },
        grid_step: 0.05,
        contours: vec![band(1.0), core],
    };
    let cover = StrokeCover::new(&soft_band);
    let small = |c: DVec2| [c, c + DVec2::new(0.1, 0.0), c + DVec2::new(0.0, 0.1)];
    assert_eq!(cover.classify(small(DVec2::splat(600.0))), Cover::Inside);
    assert_eq!(
        cover.classify(small(DVec2::splat(600.0) + n * 0.7)),
        Cover::Covered
    );
    assert_eq!(
        cover.classify(small(DVec2::splat(600.0) + n * 0.25)),
        Cover::Contour
    );
}

/// splitmix64: the property tests' seeded strokes.
struct Mix(u64);

impl Mix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// A random stroke over the middle of a 1000 x 1000 canvas: hard or soft, opaque half the
/// time, radius 5-70 px, two to five samples.
fn random_stroke(rng: &mut Mix) -> Stroke {
    let n = 2 + (rng.next() * 4.0) as usize;
    let at: Vec<(f64, f64)> = (0..n)
        .map(|_| (rng.range(250.0, 750.0), rng.range(250.0, 750.0)))
        .collect();
    let alpha = if rng.next() < 0.5 { 1.0 } else { 0.6 };
    let color = Rgba::new(
        rng.next() as f32,
        rng.next() as f32,
        rng.next() as f32,
        alpha,
    );
    let mut stroke = hard(rng.range(5.0, 70.0), color, &at);
    if rng.next() < 0.5 {
        stroke.brush.kind = BrushKind::Soft {
            hardness: rng.range(0.2, 0.9),
        };
    }
    stroke
}

/// Seeded (`SEED`, `STROKES`): after each random stroke the canvas passes its check, its delta
/// (removals included) rebuilds it exactly, and so does storing it whole; it looks as the same
/// stroke composited without removing anything does, everywhere (within 2/255, the two
/// triangulate the region differently) and it has the brush's colour exactly where an opaque
/// stroke covers fully. Opaque strokes over painted places remove points.
#[test]
fn opaque_strokes_remove_what_they_cover_and_nothing_visible_changes() {
    let env = |k: &str, d: u64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let (seed, strokes) = (env("SEED", 1), env("STROKES", 30));
    let mut rng = Mix(seed);
    let mut canvas = Canvas::blank(1000.0, 1000.0, Rgba::WHITE)
        .unwrap()
        .with_simplification(false); // translucent strokes remove nothing here
    let mut removed = 0;
    for i in 0..strokes {
        let stroke = random_stroke(&mut rng);
        let (painted, delta) = canvas.paint_with_delta(&stroke).unwrap();
        let what = format!("seed {seed} stroke {i}");
        painted.check().unwrap_or_else(|e| panic!("{what}: {e}"));
        assert!(
            canvas.apply_delta(&delta).unwrap().identical(&painted),
            "{what}: the delta"
        );
        let whole = painted.to_whole();
        let rebuilt = Canvas::from_whole(painted.size, painted.background, &whole);
        assert!(rebuilt.unwrap().identical(&painted), "{what}: stored whole");
        assert_eq!(delta, painted.delta_from(&canvas).unwrap(), "{what}");
        removed += delta.points_removed.len();
        let opaque = stroke.brush.color.alpha() >= 1.0;
        assert!(opaque || delta.points_removed.is_empty(), "{what}");
        let contours = vectorize(&stroke, canvas.size).unwrap();
        let field = StrokeField::new(&stroke, &contours);
        let reference = match composite_with(&canvas, &stroke, &contours, false, false) {
            Ok(Outcome::Done(done)) => Some(done.0),
            _ => None, // This stroke needed a retry: compared on the next.
        };
        for y in (3..1000).step_by(11) {
            for x in (3..1000).step_by(11) {
                let p = DVec2::new(x as f64, y as f64);
                let now = painted.color_at(p).unwrap();
                if let Some(r) = &reference {
                    let then = r.color_at(p).unwrap();
                    assert!(
                        now.max_diff_255(then) <= 2.0,
                        "{what} at {p}: {now:?}, without removal {then:?}"
                    );
                }
                // Inside a hard stroke, a few pixels from its outline (which follows the model to
                // within its pruning), the brush exactly. (A soft stroke's core is a little off
                // the brush near its contour, with or without removal, as compared above.)
                let covered = |q: DVec2| field.model_coverage(q) >= 1.0 && field.in_outer(q);
                let around = [(0.0, 0.0), (3.0, 0.0), (-3.0, 0.0), (0.0, 3.0), (0.0, -3.0)];
                let hard = stroke.brush.kind == BrushKind::Hard;
                if opaque
                    && hard
                    && around
                        .iter()
                        .all(|&(dx, dy)| covered(p + DVec2::new(dx, dy)))
                {
                    assert!(
                        now.max_diff_255(stroke.brush.color) < 1e-3,
                        "{what} at {p}: {now:?} under the opaque brush {:?} ({:?}), without removal {:?}",
                        stroke.brush.color,
                        stroke.brush.kind,
                        reference.as_ref().and_then(|r| r.color_at(p))
                    );
                }
            }
        }
        canvas = painted;
    }
    assert!(removed > 0, "seed {seed}: no stroke removed a point");
}

/// An opaque stroke over dense old geometry removes it, leaving fewer points than the same
/// stroke translucent (which recolours them), and its delta lists them with their boundary
/// edges.
#[test]
fn an_opaque_stroke_over_dense_geometry_removes_it() {
    let base = dotted(8, 430.0, |i, j| match (i + j) % 2 {
        0 => Rgba::new(1.0, 0.0, 0.0, 1.0),
        _ => Rgba::new(0.0, 0.0, 1.0, 0.7),
    });
    let opaque = hard(
        90.0,
        Rgba::new(0.1, 0.8, 0.2, 1.0),
        &[(500.0, 490.0), (505.0, 510.0)],
    );
    let mut translucent = opaque.clone();
    translucent.brush.color = Rgba::new(0.1, 0.8, 0.2, 0.5);
    let (covered, d) = base.paint_with_delta(&opaque).unwrap();
    let kept = base.paint(&translucent).unwrap();
    covered.check().unwrap();
    assert!(
        d.points_removed.len() > 100,
        "{} removed",
        d.points_removed.len()
    );
    assert!(
        covered.points.len() < kept.points.len(),
        "{} points, translucent {}",
        covered.points.len(),
        kept.points.len()
    );
    for v in &d.points_removed {
        assert!(covered.points.get(v).is_none() && covered.arcs.get(v).is_none());
        assert!(
            base.edges
                .iter()
                .filter(|e| e.0 == *v || e.1 == *v)
                .all(|e| d.edges_removed.contains(&e))
        );
    }
    assert_eq!(
        covered.next_point.index(),
        base.next_point.index() + d.points_added.len()
    );
    let inside = covered.color_at(DVec2::new(500.0, 500.0)).unwrap();
    assert!(inside.max_diff_255(opaque.brush.color) < 1e-3, "{inside:?}");
}
