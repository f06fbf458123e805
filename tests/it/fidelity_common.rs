//! What the fidelity test and the fidelity example share: the targets, the deterministic
//! random strokes, and the hard-edge mask measured in each stroke's own view. Included by
//! `tests/it/fidelity.rs` and `examples/fidelity.rs` with `#[path]`.
#![allow(dead_code)]

use glam::DVec2;
use tripaint::render::reference::near_hard_edge_mask;
use tripaint::stroke::{Sample, Stroke, StrokeBuilder, View};

pub const EDGE_PX: f64 = 1.5;
pub const WITHIN_3_TARGET: f64 = 0.995;
pub const P99_TARGET: f64 = 8.0;

pub use tripaint::testing::Rng;

/// A random stroke seen through `view`: a short polyline (offsets of up to +-`spread` screen
/// pixels around a random point of the window), hard or soft, opaque or translucent.
pub fn random_stroke(rng: &mut Rng, view: View, spread: f64, soft_share: f64) -> Stroke {
    let w = view.width as f64;
    let h = view.height as f64;
    let anchor = DVec2::new(rng.range(0.1 * w, 0.9 * w), rng.range(0.1 * h, 0.9 * h));
    let n = 1 + rng.below(6);
    let samples: Vec<Sample> = (0..n)
        .map(|_| {
            let s = anchor + DVec2::new(rng.range(-spread, spread), rng.range(-spread, spread));
            let p = view.to_canvas(s);
            let pressure = if rng.chance(0.5) {
                1.0
            } else {
                rng.range(0.4, 1.0)
            };
            Sample { pos: p, pressure }
        })
        .collect();
    let kind = rng.brush_kind(soft_share);
    let color = rng.colour();
    StrokeBuilder::new(kind, rng.range(4.0, 40.0), color)
        .view(view)
        .samples(samples)
}

/// Pixels within [`EDGE_PX`] of a hard edge, where that distance is measured in the pixels of
/// the view each stroke was painted through: a stroke's outline is only defined to the
/// vectorizer's half-pixel tolerance *of its own view*, so seen 100 times deeper the outline of
/// a coarse stroke may legitimately be 50 px from the brush model's. Strokes painted at the
/// view's zoom or deeper get exactly `EDGE_PX`.
pub fn near_edges(canvas_size: DVec2, strokes: &[Stroke], view: &View) -> Vec<bool> {
    let mut zooms: Vec<f64> = strokes.iter().map(|s| s.view.zoom).collect();
    zooms.sort_by(f64::total_cmp);
    zooms.dedup();
    let mut near = near_hard_edge_mask(canvas_size, &[], view, EDGE_PX);
    for z in zooms {
        let group: Vec<Stroke> = strokes
            .iter()
            .filter(|s| s.view.zoom == z)
            .cloned()
            .collect();
        let px = EDGE_PX * (view.zoom / z).max(1.0);
        let mask = near_hard_edge_mask(canvas_size, &group, view, px);
        for (n, m) in near.iter_mut().zip(mask) {
            *n |= m;
        }
    }
    near
}
