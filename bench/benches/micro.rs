//! Micro-benchmarks of single operations, with divan:
//!
//! ```text
//! cargo bench -p tripaint-bench --bench micro            # all of them
//! cargo bench -p tripaint-bench --bench micro -- history # those whose name contains "history"
//! ```
//!
//! The painting they work on is 60 long strokes over a 1000 x 1000 canvas, hard and soft, opaque
//! and translucent, built from a formula (no random generator), so every run measures the same
//! work. Scenario benchmarks (commit percentiles, memory with the history kept, files) are the
//! `tripaint-bench` binary.

use std::sync::OnceLock;

use divan::{Bencher, black_box};
use glam::DVec2;
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::history::{History, SnapshotId};
use tripaint::render::{RenderOptions, render};
use tripaint::stroke::{Stroke, View};

fn main() {
    divan::main();
}

const SIZE: f64 = 1000.0;

/// Stroke `i` of the painting: a gentle S across most of the canvas.
fn stroke(i: usize) -> Stroke {
    let t = i as f64;
    let y0 = 100.0 + (t * 137.0) % 800.0;
    let points = (0..40).map(|k| {
        let s = k as f64 / 39.0;
        (
            100.0 + 800.0 * s,
            y0 + 60.0 * (s * std::f64::consts::TAU + t).sin(),
        )
    });
    let color = Rgba::new(
        ((i * 37) % 100) as f32 / 100.0,
        ((i * 59) % 100) as f32 / 100.0,
        ((i * 83) % 100) as f32 / 100.0,
        if i.is_multiple_of(2) { 1.0 } else { 0.6 },
    );
    let radius = 6.0 + (i % 5) as f64 * 6.0;
    if i.is_multiple_of(3) {
        Stroke::soft(radius, 0.3, color).through(points)
    } else {
        Stroke::hard(radius, color).through(points)
    }
}

/// The painting's history: the blank canvas and one snapshot per stroke.
fn history() -> &'static History {
    static HISTORY: OnceLock<History> = OnceLock::new();
    HISTORY.get_or_init(|| {
        let blank = Canvas::blank(SIZE, SIZE, Rgba::WHITE).expect("a valid canvas");
        let mut h = History::new(blank);
        for i in 0..60 {
            h.paint(stroke(i)).expect("the stroke paints");
        }
        h
    })
}

mod history_ops {
    use super::*;

    #[divan::bench]
    fn undo_then_redo(bencher: Bencher) {
        let mut h = history().clone();
        bencher.bench_local(|| {
            black_box(black_box(&mut h).undo());
            black_box(black_box(&mut h).redo())
        });
    }

    #[divan::bench]
    fn jump_first_to_last(bencher: Bencher) {
        let mut h = history().clone();
        let last = h.current_id();
        let ids: [SnapshotId; 2] = [0, last];
        let mut k = 0;
        bencher.bench_local(|| {
            k ^= 1;
            black_box(&mut h)
                .jump(black_box(ids[k]))
                .expect("the snapshot exists")
        });
    }
}

mod vectorize {
    use super::*;

    /// A 1000 px stroke 20 px wide, 60 samples.
    fn long_stroke(soft: bool) -> Stroke {
        let points = (0..60).map(|k| {
            let t = k as f64 / 59.0;
            (
                100.0 + 800.0 * t,
                500.0 + 60.0 * (t * std::f64::consts::TAU).sin(),
            )
        });
        let color = Rgba::new(0.2, 0.4, 0.9, 1.0);
        if soft {
            Stroke::soft(10.0, 0.5, color).through(points)
        } else {
            Stroke::hard(10.0, color).through(points)
        }
    }

    #[divan::bench(args = [false, true])]
    fn long_stroke_1000_px(bencher: Bencher, soft: bool) {
        let s = long_stroke(soft);
        bencher.bench(|| tripaint::vectorize::vectorize(black_box(&s), DVec2::splat(SIZE)));
    }
}

mod paint {
    use super::*;

    /// One more long stroke on the 60-stroke painting.
    #[divan::bench(args = [false, true])]
    fn commit_long_stroke(bencher: Bencher, soft: bool) {
        let canvas = history().current();
        let s = if soft { stroke(60) } else { stroke(61) };
        bencher.bench(|| black_box(canvas).paint(black_box(&s)).expect("paints"));
    }
}

mod render_cpu {
    use super::*;

    #[divan::bench(sample_count = 10)]
    fn whole_canvas_1000_px(bencher: Bencher) {
        let tris = history().current().triangulation().triangles();
        let view = View::DEFAULT;
        bencher.bench(|| render(black_box(tris), &view, &RenderOptions::default()));
    }

    #[divan::bench(sample_count = 10)]
    fn brush_model_reference_500_px(bencher: Bencher) {
        let strokes: Vec<Stroke> = (0..60).map(stroke).collect();
        let view = View {
            width: 500,
            height: 500,
            zoom: 0.5,
            ..View::DEFAULT
        };
        bencher.bench(|| {
            tripaint::render::reference::reference_image(
                DVec2::splat(SIZE),
                Rgba::WHITE,
                black_box(&strokes),
                &view,
                4,
            )
        });
    }
}

mod diff {
    use super::*;

    #[divan::bench]
    fn adjacent_snapshots(bencher: Bencher) {
        let h = history();
        let b = h.current();
        let parent = h
            .node(h.current_id())
            .expect("current")
            .parent
            .expect("a parent");
        let a = h.canvas(parent).expect("exists");
        bencher.bench(|| tripaint::diff::diff(black_box(a), black_box(b)));
    }

    #[divan::bench]
    fn first_and_last_snapshots(bencher: Bencher) {
        let h = history();
        let a = h.canvas(0).expect("the blank canvas");
        let b = h.current();
        bencher.bench(|| tripaint::diff::diff(black_box(a), black_box(b)));
    }
}
