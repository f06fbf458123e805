//! Shared builders for the integration tests.
#![allow(dead_code)]

use glam::DVec2;
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::stroke::{Brush, BrushKind, Sample, Stroke, View};

pub const RED: Rgba = Rgba([1.0, 0.0, 0.0, 1.0]);
pub const BLUE: Rgba = Rgba([0.0, 0.0, 1.0, 1.0]);

pub fn blank() -> Canvas {
    Canvas::blank(1000.0, 1000.0, Rgba::WHITE).unwrap()
}

pub fn view_at(center: DVec2, zoom: f64) -> View {
    View {
        center,
        zoom,
        width: 1000,
        height: 1000,
    }
}

pub fn stroke(kind: BrushKind, radius: f64, color: Rgba, pts: &[(f64, f64)]) -> Stroke {
    Stroke {
        brush: Brush {
            kind,
            radius,
            color,
        },
        view: view_at(DVec2::new(500.0, 500.0), 1.0),
        samples: pts.iter().map(|&(x, y)| Sample::new(x, y)).collect(),
    }
}

pub fn hard(radius: f64, color: Rgba, pts: &[(f64, f64)]) -> Stroke {
    stroke(BrushKind::Hard, radius, color, pts)
}

pub fn soft(radius: f64, hardness: f64, color: Rgba, pts: &[(f64, f64)]) -> Stroke {
    stroke(BrushKind::Soft { hardness }, radius, color, pts)
}

/// Samples along an arc of a circle, from `a0` to `a1` radians.
pub fn arc(center: (f64, f64), r: f64, a0: f64, a1: f64, n: usize) -> Vec<(f64, f64)> {
    (0..=n)
        .map(|i| {
            let a = a0 + (a1 - a0) * i as f64 / n as f64;
            (center.0 + r * a.cos(), center.1 + r * a.sin())
        })
        .collect()
}

pub fn paint(canvas: &Canvas, s: &Stroke) -> Canvas {
    let c = canvas.paint(s).expect("stroke paints");
    c.check().expect("invariants hold after the stroke");
    c
}

pub fn color(canvas: &Canvas, x: f64, y: f64) -> Rgba {
    canvas
        .color_at(DVec2::new(x, y))
        .expect("inside the canvas")
}

pub fn assert_close(a: Rgba, b: Rgba, tol_255: f32) {
    assert!(
        a.max_diff_255(b) <= tol_255,
        "{a:?} differs from {b:?} by more than {tol_255}/255"
    );
}
