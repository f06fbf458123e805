//! Whole-pipeline tests of [`vectorize`], and the geometry checks the property test shares.

use glam::DVec2;

use super::*;
use crate::color::Rgba;
use crate::stroke::{Brush, BrushKind, Sample, View};

pub(super) const CANVAS: DVec2 = DVec2::new(1000.0, 1000.0);

pub(super) fn view(zoom: f64, center: DVec2) -> View {
    View {
        center,
        zoom,
        width: 1024,
        height: 768,
    }
}

pub(super) fn stroke(kind: BrushKind, radius: f64, view: View, pts: &[DVec2]) -> Stroke {
    Stroke {
        brush: Brush {
            kind,
            radius,
            color: Rgba::BLACK,
        },
        view,
        samples: pts
            .iter()
            .map(|p| Sample {
                pos: *p,
                pressure: 1.0,
            })
            .collect(),
    }
}

pub(super) fn signed_area(p: &[DVec2]) -> f64 {
    prune::signed_area(p, 1.0)
}

fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// Exact sign (-1, 0 or 1) of a sum of f64 terms: Shewchuk's grow-expansion.
fn exact_sign(terms: &[f64]) -> f64 {
    let mut e: Vec<f64> = Vec::new();
    for &t in terms {
        let mut q = t;
        let mut out = Vec::with_capacity(e.len() + 1);
        for &c in &e {
            let (s, err) = two_sum(q, c);
            if err != 0.0 {
                out.push(err);
            }
            q = s;
        }
        if q != 0.0 {
            out.push(q);
        }
        e = out;
    }
    e.last().map_or(0.0, |v| v.signum())
}

/// Exact sign of the turn a -> b -> c (no underflow assumed: products stay above 1e-290).
fn orient(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    let d = |x: f64, y: f64| two_sum(x, -y);
    let (p, q, r, s) = (d(b.x, a.x), d(c.y, a.y), d(b.y, a.y), d(c.x, a.x));
    let mut terms = Vec::with_capacity(16);
    for (u, v, sign) in [(p, q, 1.0), (r, s, -1.0)] {
        for x in [u.0, u.1] {
            for y in [v.0, v.1] {
                let m = x * y;
                terms.push(sign * m);
                terms.push(sign * x.mul_add(y, -m));
            }
        }
    }
    exact_sign(&terms)
}

#[test]
fn exact_orientation() {
    let p = |x, y| DVec2::new(x, y);
    assert_eq!(orient(p(0.0, 0.0), p(1.0, 0.0), p(0.5, 1e-300)), 1.0);
    // Nearly collinear: f64 arithmetic says 0, the exact sign is positive.
    // Nearly collinear (Kettner et al.'s example): f64 arithmetic says 0, the exact sign is -1.
    let (a, b, c) = (
        p(0.5000000000000019, 0.5000000000000009),
        p(12.0, 12.0),
        p(24.0, 24.0),
    );
    assert_eq!((b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x), 0.0);
    assert_eq!(orient(a, b, c), -1.0);
    assert_eq!(orient(p(0.1, 0.1), p(0.2, 0.2), p(0.3, 0.3)), 0.0);
    assert_eq!(
        orient(p(0.1, 0.1), p(0.2, 0.2), p(0.3, 0.30000000000000004)),
        1.0
    );
}

fn on_segment(p: DVec2, a: DVec2, b: DVec2) -> bool {
    orient(a, b, p) == 0.0
        && p.x >= a.x.min(b.x)
        && p.x <= a.x.max(b.x)
        && p.y >= a.y.min(b.y)
        && p.y <= a.y.max(b.y)
}

/// The point where closed segments ab and cd meet, if they do: `Some(None)` for a proper
/// crossing, `Some(Some(p))` when they touch at `p` (an endpoint of one lies on the other).
fn contact(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> Option<Option<DVec2>> {
    if a.x.max(b.x) < c.x.min(d.x)
        || c.x.max(d.x) < a.x.min(b.x)
        || a.y.max(b.y) < c.y.min(d.y)
        || c.y.max(d.y) < a.y.min(b.y)
    {
        return None;
    }
    for (p, s0, s1) in [(c, a, b), (d, a, b), (a, c, d), (b, c, d)] {
        if on_segment(p, s0, s1) {
            return Some(Some(p));
        }
    }
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    ((o1 > 0.0) != (o2 > 0.0)
        && (o3 > 0.0) != (o4 > 0.0)
        && o1 != 0.0
        && o2 != 0.0
        && o3 != 0.0
        && o4 != 0.0)
        .then_some(None)
}

fn on_border(p: DVec2, canvas: DVec2) -> bool {
    p.x == 0.0 || p.y == 0.0 || p.x == canvas.x || p.y == canvas.y
}

/// Everything the compositor relies on: points inside the canvas, no repeated consecutive
/// points, at least 3 points, non-zero area, every loop simple, no two loops meeting anywhere but
/// on the canvas border (where clipped inner and outer loops both run along it).
pub(super) fn check_geometry(c: &Contours, canvas: DVec2) -> Result<(), String> {
    for (li, l) in c.contours.iter().enumerate() {
        let p = &l.points;
        if p.len() < 3 {
            return Err(format!("loop {li} has {} points", p.len()));
        }
        for (k, q) in p.iter().enumerate() {
            if !(q.x >= 0.0 && q.y >= 0.0 && q.x <= canvas.x && q.y <= canvas.y) {
                return Err(format!("loop {li} point {k} {q} is outside the canvas"));
            }
            if *q == p[(k + 1) % p.len()] {
                return Err(format!("loop {li} repeats point {k} {q}"));
            }
        }
        if signed_area(p) == 0.0 {
            return Err(format!("loop {li} has zero area"));
        }
        let n = p.len();
        for i in 0..n {
            let (a, b) = (p[i], p[(i + 1) % n]);
            // Adjacent segments may only share their common vertex.
            let c2 = p[(i + 2) % n];
            if n > 3 && orient(a, b, c2) == 0.0 && (a - b).dot(c2 - b) > 0.0 {
                return Err(format!("loop {li} folds back at {}", (i + 1) % n));
            }
            for j in i + 2..n {
                if (j + 1) % n == i {
                    continue;
                }
                if contact(a, b, p[j], p[(j + 1) % n]).is_some() {
                    return Err(format!("loop {li} is not simple: segments {i} and {j}"));
                }
            }
        }
    }
    for (li, l) in c.contours.iter().enumerate() {
        for (mi, m) in c.contours.iter().enumerate().skip(li + 1) {
            let (p, q) = (&l.points, &m.points);
            for i in 0..p.len() {
                let (a, b) = (p[i], p[(i + 1) % p.len()]);
                for j in 0..q.len() {
                    let (c2, d) = (q[j], q[(j + 1) % q.len()]);
                    match contact(a, b, c2, d) {
                        None => {}
                        Some(Some(x)) if on_border(x, canvas) && l.level != m.level => {}
                        Some(x) => {
                            return Err(format!(
                                "loops {li} ({:?}) and {mi} ({:?}) meet at {x:?}: {a} {b} / {c2} {d}",
                                l.level, m.level
                            ));
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

/// Winding-number containment (crossing number) of `x` in loop `p`.
pub(super) fn inside(x: DVec2, p: &[DVec2]) -> bool {
    let mut c = false;
    for i in 0..p.len() {
        let (a, b) = (p[i], p[(i + 1) % p.len()]);
        if (a.y > x.y) != (b.y > x.y) && x.x < a.x + (x.y - a.y) * (b.x - a.x) / (b.y - a.y) {
            c = !c;
        }
    }
    c
}

fn points(c: &Contours) -> usize {
    c.contours.iter().map(|l| l.points.len()).sum()
}

fn circle(center: DVec2, r: f64, from_deg: f64, to_deg: f64, n: usize) -> Vec<DVec2> {
    (0..n)
        .map(|k| {
            let a = (from_deg + (to_deg - from_deg) * k as f64 / (n - 1) as f64).to_radians();
            center + DVec2::new(a.cos(), a.sin()) * r
        })
        .collect()
}

fn run(s: &Stroke) -> Contours {
    let c = vectorize(s, CANVAS).unwrap();
    check_geometry(&c, CANVAS).unwrap();
    c
}

#[test]
fn dot_is_one_loop_on_the_circle() {
    let center = DVec2::new(300.3, 400.7);
    let s = stroke(
        BrushKind::Hard,
        10.0,
        view(1.0, DVec2::new(500.0, 500.0)),
        &[center],
    );
    let c = run(&s);
    assert_eq!(c.shape, Shape::Hard);
    assert_eq!(c.grid_step, 1.0);
    assert_eq!(c.contours.len(), 1);
    let l = &c.contours[0];
    assert_eq!(l.level, Level::Outer);
    assert!(signed_area(&l.points) > 0.0);
    let n = l.points.len();
    assert!((8..=40).contains(&n), "{n} points");
    for (k, p) in l.points.iter().enumerate() {
        // Vertices lie on the circle up to the linear interpolation of the cone.
        let e = ((*p - center).length() - 10.0).abs();
        assert!(e < 0.05, "vertex {p} is {e} px off the circle");
        // And every edge within the pruning tolerance of it (0.5 px plus interpolation).
        let mid = (*p + l.points[(k + 1) % n]) * 0.5;
        assert!(10.0 - (mid - center).length() < 0.55);
    }
    // Pruning only removes vertices: the polygon is inscribed, within 0.5 px of the circle.
    let area = signed_area(&l.points);
    let pi = std::f64::consts::PI;
    assert!(area > pi * 9.5 * 9.5 && area < pi * 100.0, "{area}");
}

#[test]
fn line_1000_by_20_px_has_few_points() {
    // A gentle S along 1000 px, 60 samples, radius 10.
    let pts: Vec<DVec2> = (0..60)
        .map(|k| {
            let t = k as f64 / 59.0;
            DVec2::new(
                100.0 + 800.0 * t,
                500.0 + 60.0 * (t * std::f64::consts::TAU).sin(),
            )
        })
        .collect();
    let s = stroke(
        BrushKind::Hard,
        10.0,
        view(1.0, DVec2::new(500.0, 500.0)),
        &pts,
    );
    let c = run(&s);
    assert_eq!(c.contours.len(), 1);
    let n = points(&c);
    assert!(n < 300, "{n} points");
    // The straight diagonal: almost nothing but the caps.
    let pts: Vec<DVec2> = (0..60)
        .map(|k| DVec2::new(100.0, 200.0).lerp(DVec2::new(900.0, 800.0), k as f64 / 59.0))
        .collect();
    let c = run(&stroke(
        BrushKind::Hard,
        10.0,
        view(1.0, DVec2::new(500.0, 500.0)),
        &pts,
    ));
    let n2 = points(&c);
    assert!(n2 < 40, "{n2} points");
    eprintln!("1000x20 px stroke: {n} points (S curve), {n2} points (straight)");
}

#[test]
fn c_shape_is_one_loop() {
    let pts = circle(DVec2::new(500.0, 500.0), 100.0, 30.0, 330.0, 80);
    let c = run(&stroke(
        BrushKind::Hard,
        10.0,
        view(1.0, DVec2::new(500.0, 500.0)),
        &pts,
    ));
    assert_eq!(c.contours.len(), 1);
    assert!(signed_area(&c.contours[0].points) > 0.0);
    // The concavity (the circle's centre) is not painted.
    assert!(!inside(DVec2::new(500.0, 500.0), &c.contours[0].points));
    assert!(inside(DVec2::new(400.0, 500.0), &c.contours[0].points));
}

#[test]
fn o_shape_has_an_outer_loop_and_a_hole() {
    let pts = circle(DVec2::new(500.0, 500.0), 100.0, 0.0, 360.0, 120);
    let c = run(&stroke(
        BrushKind::Hard,
        10.0,
        view(1.0, DVec2::new(500.0, 500.0)),
        &pts,
    ));
    assert_eq!(c.contours.len(), 2);
    let mut areas: Vec<f64> = c.contours.iter().map(|l| signed_area(&l.points)).collect();
    areas.sort_by(f64::total_cmp);
    let pi = std::f64::consts::PI;
    assert!(
        (areas[1] - pi * 110.0 * 110.0).abs() < 0.01 * pi * 110.0 * 110.0,
        "{areas:?}"
    );
    assert!(
        (areas[0] + pi * 90.0 * 90.0).abs() < 0.01 * pi * 90.0 * 90.0,
        "{areas:?}"
    );
}

#[test]
fn figure_eight_has_one_outer_loop_and_two_holes() {
    // Lemniscate of Gerono, 400 x 200 px, crossing itself at the centre.
    let pts: Vec<DVec2> = (0..=200)
        .map(|k| {
            let t = k as f64 / 200.0 * std::f64::consts::TAU;
            DVec2::new(500.0 + 200.0 * t.cos(), 500.0 + 200.0 * t.sin() * t.cos())
        })
        .collect();
    let c = run(&stroke(
        BrushKind::Hard,
        10.0,
        view(1.0, DVec2::new(500.0, 500.0)),
        &pts,
    ));
    assert_eq!(c.contours.len(), 3);
    let pos = c
        .contours
        .iter()
        .filter(|l| signed_area(&l.points) > 0.0)
        .count();
    assert_eq!(pos, 1);
    let holes: Vec<_> = c
        .contours
        .iter()
        .filter(|l| signed_area(&l.points) < 0.0)
        .collect();
    assert!(
        inside(DVec2::new(400.0, 500.0), &holes[0].points)
            != inside(DVec2::new(400.0, 500.0), &holes[1].points)
    );
}

#[test]
fn soft_brush_has_inner_inside_outer() {
    let center = DVec2::new(500.0, 500.0);
    let s = stroke(
        BrushKind::Soft { hardness: 0.5 },
        20.0,
        view(1.0, center),
        &[center],
    );
    let c = run(&s);
    assert_eq!(
        c.shape,
        Shape::Soft {
            inner_fraction: 0.5
        }
    );
    let outer: Vec<_> = c
        .contours
        .iter()
        .filter(|l| l.level == Level::Outer)
        .collect();
    let inner: Vec<_> = c
        .contours
        .iter()
        .filter(|l| l.level == Level::Inner)
        .collect();
    assert_eq!((outer.len(), inner.len()), (1, 1));
    for p in &inner[0].points {
        assert!(inside(*p, &outer[0].points));
        assert!(((*p - center).length() - 10.0).abs() < 0.05);
    }
    for p in &outer[0].points {
        assert!(((*p - center).length() - 20.0).abs() < 0.05);
    }
    assert!(signed_area(&inner[0].points) > 0.0);
}

#[test]
fn soft_brush_with_hardness_zero_keeps_a_core_and_a_thin_ramp_is_hard() {
    let center = DVec2::new(500.0, 500.0);
    let s = stroke(
        BrushKind::Soft { hardness: 0.0 },
        20.0,
        view(1.0, center),
        &[center],
    );
    let c = run(&s);
    assert_eq!(
        c.shape,
        Shape::Soft {
            inner_fraction: 1.0 / 20.0
        }
    );
    assert_eq!(
        c.contours
            .iter()
            .filter(|l| l.level == Level::Inner)
            .count(),
        1
    );
    let s = stroke(
        BrushKind::Soft { hardness: 0.97 },
        20.0,
        view(1.0, center),
        &[center],
    );
    let c = run(&s);
    assert_eq!(c.shape, Shape::Hard);
    assert!(c.contours.iter().all(|l| l.level == Level::Outer));
    assert_eq!(c.contours.len(), 1);
}

#[test]
fn dot_on_the_border_is_clipped_exactly() {
    let s = stroke(
        BrushKind::Hard,
        20.0,
        view(1.0, DVec2::new(500.0, 500.0)),
        &[DVec2::new(0.0, 500.3)],
    );
    let c = run(&s);
    assert_eq!(c.contours.len(), 1);
    let p = &c.contours[0].points;
    assert!(p.iter().all(|q| q.x >= 0.0));
    let on: Vec<_> = p.iter().filter(|q| q.x == 0.0).collect();
    assert_eq!(on.len(), 2, "{p:?}");
    for q in on {
        assert!(((q.y - 500.3).abs() - 20.0).abs() < 0.05, "{q}");
    }
    assert!(signed_area(p) > 0.0);
    let area = signed_area(p);
    let pi = std::f64::consts::PI;
    assert!(
        area > pi * 19.5 * 19.5 / 2.0 && area < pi * 400.0 / 2.0,
        "{area}"
    );
}

#[test]
fn shallow_border_exits_are_kept() {
    // The lower edge of this stroke dips 2 px below y = 0, meeting the border twice at a slope
    // of 1/100: greedy pruning alone would cut the corner where the contour joins the border
    // (by up to 50 px along it), the walk only starts at one of the two.
    let s = stroke(
        BrushKind::Hard,
        10.0,
        view(1.0, DVec2::new(500.0, 500.0)),
        &[
            DVec2::new(100.0, 12.0),
            DVec2::new(500.0, 8.0),
            DVec2::new(900.0, 12.0),
        ],
    );
    let c = run(&s);
    assert_eq!(c.contours.len(), 1);
    let mut on: Vec<f64> = c.contours[0]
        .points
        .iter()
        .filter(|p| p.y == 0.0)
        .map(|p| p.x)
        .collect();
    on.sort_by(f64::total_cmp);
    // Where the field meets the border, by bisection of the exact model.
    let root = |mut inside: f64, mut outside: f64| {
        for _ in 0..60 {
            let m = 0.5 * (inside + outside);
            if s.field(DVec2::new(m, 0.0), 1.0) > 0.0 {
                inside = m
            } else {
                outside = m
            }
        }
        inside
    };
    let (x0, x1) = (root(500.0, 150.0), root(500.0, 850.0));
    assert_eq!(on.len(), 2, "{on:?}");
    // The field is linear along the border there, so the interpolated crossing is exact.
    assert!(
        (on[0] - x0).abs() < 1e-6 && (on[1] - x1).abs() < 1e-6,
        "{on:?} vs {x0} {x1}"
    );
}

#[test]
fn clipped_corner_is_a_vertex() {
    for (corner, center) in [
        (DVec2::new(0.0, 0.0), DVec2::new(3.0, 4.0)),
        (DVec2::new(1000.0, 1000.0), DVec2::new(996.6, 995.5)),
        (DVec2::new(1000.0, 0.0), DVec2::new(1000.0, 0.0)),
    ] {
        let s = stroke(
            BrushKind::Soft { hardness: 0.5 },
            30.0,
            view(1.0, DVec2::new(500.0, 500.0)),
            &[center],
        );
        let c = run(&s);
        for l in &c.contours {
            assert!(
                l.points.contains(&corner),
                "{:?} loop misses corner {corner}",
                l.level
            );
            assert!(signed_area(&l.points) > 0.0);
        }
        assert_eq!(c.contours.len(), 2);
    }
}

#[test]
fn stroke_outside_the_canvas_gives_nothing() {
    let s = stroke(
        BrushKind::Hard,
        10.0,
        view(1.0, DVec2::new(500.0, 500.0)),
        &[DVec2::new(-100.0, 500.0)],
    );
    assert!(vectorize(&s, CANVAS).unwrap().contours.is_empty());
    let s = stroke(
        BrushKind::Hard,
        10.0,
        view(1.0, DVec2::new(500.0, 500.0)),
        &[DVec2::new(-10.0, 500.0)],
    );
    assert!(vectorize(&s, CANVAS).unwrap().contours.is_empty());
    // Too small to cover a pixel centre.
    let s = stroke(
        BrushKind::Hard,
        0.3,
        view(1.0, DVec2::new(500.0, 500.0)),
        &[DVec2::new(10.0, 10.0)],
    );
    assert!(vectorize(&s, CANVAS).unwrap().contours.is_empty());
}

#[test]
fn invalid_input_is_an_error() {
    let mut s = stroke(
        BrushKind::Hard,
        10.0,
        view(1.0, DVec2::new(500.0, 500.0)),
        &[DVec2::new(1.0, 1.0)],
    );
    assert!(matches!(
        vectorize(&s, DVec2::new(0.0, 10.0)),
        Err(VectorizeError::Canvas(..))
    ));
    assert!(matches!(
        vectorize(&s, DVec2::new(f64::NAN, 10.0)),
        Err(VectorizeError::Canvas(..))
    ));
    s.brush.radius = -1.0;
    assert!(matches!(
        vectorize(&s, CANVAS),
        Err(VectorizeError::Stroke(StrokeError::Radius(_)))
    ));
}

#[test]
fn zoom_1e12_is_exact() {
    let center = DVec2::new(500.0, 500.0);
    let z = 1e12;
    let dot = center + DVec2::new(3.3e-10, -1.7e-10);
    let c = run(&stroke(BrushKind::Hard, 10.0, view(z, center), &[dot]));
    assert_eq!(c.grid_step, 1.0 / z);
    assert_eq!(c.contours.len(), 1);
    for p in &c.contours[0].points {
        let r = (*p - dot).length();
        assert!((r - 10.0 / z).abs() < 0.1 * 10.0 / z, "radius {r}");
    }
    // A stroke with holes and soft edges down there too.
    let pts = circle(dot, 40.0 / z, 0.0, 360.0, 60);
    let c = run(&stroke(
        BrushKind::Soft { hardness: 0.3 },
        8.0,
        view(z, center),
        &pts,
    ));
    assert_eq!(c.contours.len(), 4);
    assert_eq!(
        c.contours
            .iter()
            .filter(|l| signed_area(&l.points) < 0.0)
            .count(),
        2
    );
}

#[test]
fn adaptive_budget_with_a_huge_brush() {
    let size = DVec2::new(1e4, 1e4);
    let center = DVec2::new(5000.0, 5000.0);
    let s = stroke(
        BrushKind::Hard,
        1e6,
        View {
            center,
            zoom: 1000.0,
            width: 1920,
            height: 1080,
        },
        &[center],
    );
    let t = std::time::Instant::now();
    let c = vectorize(&s, size).unwrap();
    eprintln!("radius 1e6 px: {:?}, {} points", t.elapsed(), points(&c));
    check_geometry(&c, size).unwrap();
    // 2e6 px box: step 1024 px keeps it under 4 million samples.
    assert_eq!(c.grid_step, 1024.0 / 1000.0);
    assert_eq!(c.contours.len(), 1);
    let n = c.contours[0].points.len();
    assert!((20..400).contains(&n), "{n}");
    for p in &c.contours[0].points {
        assert!(((*p - center).length() - 1000.0).abs() < 0.1 * c.grid_step);
    }
}

#[test]
fn many_samples_in_one_pixel_are_cheap() {
    let mut pts = vec![DVec2::new(500.0, 500.0); 200_000];
    for (k, p) in pts.iter_mut().enumerate() {
        *p += DVec2::new((k % 7) as f64 * 1e-3, (k % 5) as f64 * 1e-3);
    }
    let s = stroke(
        BrushKind::Hard,
        10.0,
        view(1.0, DVec2::new(500.0, 500.0)),
        &pts,
    );
    let c = run(&s);
    assert_eq!(c.grid_step, 1.0);
    assert_eq!(c.contours.len(), 1);
}

#[test]
fn pressure_scales_the_radius() {
    let mut s = stroke(
        BrushKind::Hard,
        20.0,
        view(2.0, DVec2::new(500.0, 500.0)),
        &[DVec2::new(500.0, 500.0)],
    );
    s.samples[0].pressure = 0.5;
    let c = run(&s);
    for p in &c.contours[0].points {
        assert!(((*p - DVec2::new(500.0, 500.0)).length() - 5.0).abs() < 0.05);
    }
}
