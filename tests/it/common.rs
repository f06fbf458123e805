//! Shared builders for the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use glam::DVec2;
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::stroke::{BrushKind, Stroke, StrokeBuilder, View};

pub const RED: Rgba = Rgba([1.0, 0.0, 0.0, 1.0]);
pub const BLUE: Rgba = Rgba([0.0, 0.0, 1.0, 1.0]);

pub fn blank() -> Canvas {
    Canvas::blank(1000.0, 1000.0, Rgba::WHITE).unwrap()
}

pub fn view_at(center: DVec2, zoom: f64) -> View {
    View {
        center,
        zoom,
        ..View::DEFAULT
    }
}

pub fn stroke(kind: BrushKind, radius: f64, color: Rgba, pts: &[(f64, f64)]) -> Stroke {
    StrokeBuilder::new(kind, radius, color).through(pts.iter().copied())
}

pub fn hard(radius: f64, color: Rgba, pts: &[(f64, f64)]) -> Stroke {
    Stroke::hard(radius, color).through(pts.iter().copied())
}

pub fn soft(radius: f64, hardness: f64, color: Rgba, pts: &[(f64, f64)]) -> Stroke {
    Stroke::soft(radius, hardness, color).through(pts.iter().copied())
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

pub use tripaint::testing::Rng;

/// An environment variable as a number, or `default`.
pub fn env(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A scratch folder under the system temp dir, removed on drop.
pub struct Scratch(tempfile::TempDir);

impl Scratch {
    pub fn new(name: &str) -> Scratch {
        Scratch(
            tempfile::Builder::new()
                .prefix(&format!("tripaint-{name}-"))
                .tempdir()
                .expect("a scratch folder"),
        )
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.0.path().join(name)
    }

    /// The folder itself.
    pub fn dir(&self) -> &std::path::Path {
        self.0.path()
    }

    /// Writes `bytes` to the file `name` in the folder; returns its path.
    pub fn write(&self, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    /// The names of the files in the folder, sorted.
    pub fn files(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(self.dir())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }
}

/// A scratch folder reads as its path: `dir.join("a.png")`, `std::fs::read_dir(&dir)`.
impl std::ops::Deref for Scratch {
    type Target = std::path::Path;

    fn deref(&self) -> &std::path::Path {
        self.dir()
    }
}

impl AsRef<std::path::Path> for Scratch {
    fn as_ref(&self) -> &std::path::Path {
        self.dir()
    }
}
