//! Threads (issue 6, item 5): snapshots are values that other threads can read, render and
//! check while a worker commits new strokes.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Barrier, RwLock};

use glam::DVec2;
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::history::History;
use tripaint::render::cpu::{RenderOptions, render};
use tripaint::render::image::Image;
use tripaint::stroke::{Brush, BrushKind, Sample, Stroke, View};

/// Compile-time: the model can be shared across threads.
const _: fn() = || {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<Canvas>();
    send_sync::<History>();
    send_sync::<Stroke>();
};

fn stroke(i: usize) -> Stroke {
    let t = i as f64;
    let center = DVec2::new(
        500.0 + 300.0 * (t * 0.7).sin(),
        500.0 + 300.0 * (t * 1.3).cos(),
    );
    let kind = if i.is_multiple_of(3) {
        BrushKind::Soft { hardness: 0.4 }
    } else {
        BrushKind::Hard
    };
    Stroke {
        brush: Brush {
            kind,
            radius: 8.0 + (i % 5) as f64 * 6.0,
            color: Rgba::new(
                (i % 7) as f32 / 7.0,
                (i % 3) as f32 / 3.0,
                0.6,
                if i.is_multiple_of(2) { 1.0 } else { 0.6 },
            ),
        },
        view: View {
            center,
            zoom: 1.0,
            width: 800,
            height: 800,
        },
        samples: (0..5)
            .map(|k| {
                let a = t + k as f64 * 0.9;
                Sample::new(center.x + 90.0 * a.cos(), center.y + 60.0 * a.sin())
            })
            .collect(),
    }
}

fn small_view() -> View {
    View {
        center: DVec2::new(500.0, 500.0),
        zoom: 0.064,
        width: 64,
        height: 64,
    }
}

fn render_small(canvas: &Canvas) -> Image {
    render(
        canvas.triangulation().triangles(),
        &small_view(),
        &RenderOptions::default(),
    )
}

/// Points to sample colours at.
fn probes() -> Vec<DVec2> {
    (0..25)
        .map(|i| DVec2::new(40.0 + 230.0 * (i % 5) as f64, 40.0 + 230.0 * (i / 5) as f64))
        .collect()
}

fn colors(canvas: &Canvas) -> Vec<Option<Rgba>> {
    probes().into_iter().map(|p| canvas.color_at(p)).collect()
}

/// What a reader expects of a snapshot: its stats, colours and rendering, computed up front on
/// one thread.
struct Expected {
    canvas: Canvas,
    colors: Vec<Option<Rgba>>,
    image: Image,
}

#[test]
fn a_worker_commits_while_readers_render_and_check_older_snapshots() {
    const BEFORE: usize = 12;
    const DURING: usize = 10;
    const READERS: usize = 3;

    let mut history = History::new(Canvas::blank(1000.0, 1000.0, Rgba::WHITE).unwrap());
    for i in 0..BEFORE {
        history.paint(stroke(i)).unwrap();
    }
    // Ground truth for the older snapshots, and for what the worker will make.
    let expected: Vec<Expected> = history
        .timeline()
        .map(|(_, n)| Expected {
            canvas: n.canvas.clone(),
            colors: colors(&n.canvas),
            image: render_small(&n.canvas),
        })
        .collect();
    let mut sequential = history.clone();
    for i in BEFORE..BEFORE + DURING {
        sequential.paint(stroke(i)).unwrap();
    }

    let shared = RwLock::new(history);
    let done = AtomicBool::new(false);
    let reads = AtomicUsize::new(0);
    let renders = AtomicUsize::new(0);
    let checks = AtomicUsize::new(0);
    // Snapshots of the history seen by readers while the worker was part way through.
    let mid_way = AtomicUsize::new(0);
    let start = Barrier::new(READERS + 1);
    std::thread::scope(|scope| {
        // The worker: paint outside the lock (the slow part), commit under it.
        let worker = scope.spawn(|| {
            start.wait();
            for i in BEFORE..BEFORE + DURING {
                let base = shared.read().unwrap().current().clone();
                let s = stroke(i);
                let next = base.paint(&s).unwrap();
                shared.write().unwrap().push(next, Some(Arc::new(s)));
            }
        });
        for r in 0..READERS {
            let (shared, done, expected, sequential) = (&shared, &done, &expected, &sequential);
            let (reads, renders, checks, mid_way) = (&reads, &renders, &checks, &mid_way);
            let start = &start;
            scope.spawn(move || {
                start.wait();
                let mut k = r;
                // At least a few rounds each, however fast the worker is.
                let mut rounds = 0;
                while rounds < 4 || !done.load(Ordering::Acquire) {
                    rounds += 1;
                    k = (k * 7 + 3) % expected.len();
                    // An older snapshot, taken from the live history (sharing its structure with
                    // what the worker is building on).
                    let canvas = shared.read().unwrap().canvas(k as u64).unwrap().clone();
                    let want = &expected[k];
                    assert!(canvas == want.canvas, "snapshot {k} changed");
                    assert_eq!(colors(&canvas), want.colors, "colours of snapshot {k}");
                    reads.fetch_add(1, Ordering::Relaxed);
                    match rounds % 3 {
                        0 => {
                            assert!(render_small(&canvas) == want.image, "rendering of {k}");
                            renders.fetch_add(1, Ordering::Relaxed);
                        }
                        1 => {
                            canvas.check().unwrap();
                            checks.fetch_add(1, Ordering::Relaxed);
                        }
                        _ => {
                            // The newest snapshot too: whatever the worker has committed so far.
                            let h = shared.read().unwrap();
                            let newest = h.current().clone();
                            let id = h.current_id();
                            drop(h);
                            if id > BEFORE as u64 && id < (BEFORE + DURING) as u64 {
                                mid_way.fetch_add(1, Ordering::Relaxed);
                            }
                            newest.check().unwrap();
                            assert!(
                                newest == *sequential.canvas(id).unwrap(),
                                "snapshot {id} differs from the one painted on one thread"
                            );
                            checks.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
            });
        }
        worker.join().unwrap();
        done.store(true, Ordering::Release);
    });
    eprintln!(
        "{} reads, {} renders, {} checks; {} looks at a history the worker was part way through",
        reads.load(Ordering::Relaxed),
        renders.load(Ordering::Relaxed),
        checks.load(Ordering::Relaxed),
        mid_way.load(Ordering::Relaxed)
    );
    let history = shared.into_inner().unwrap();
    assert_eq!(history.len(), BEFORE + DURING + 1);
    for (id, node) in history.timeline() {
        let want = sequential.canvas(id).unwrap();
        assert!(node.canvas == *want, "snapshot {id}");
        node.canvas.check().unwrap();
    }
    for (k, e) in expected.iter().enumerate() {
        assert!(render_small(history.canvas(k as u64).unwrap()) == e.image);
    }
    assert!(reads.load(Ordering::Relaxed) >= READERS * 4);
    assert!(renders.load(Ordering::Relaxed) >= READERS);
    assert!(checks.load(Ordering::Relaxed) >= READERS);
}

/// Many threads paint different strokes on the same snapshot at once; each result equals the
/// one painted alone, and the shared snapshot is untouched.
#[test]
fn parallel_paints_on_one_snapshot_are_independent() {
    let mut base = Canvas::blank(1000.0, 1000.0, Rgba::WHITE).unwrap();
    for i in 0..6 {
        base = base.paint(&stroke(i)).unwrap();
    }
    let copy = base.clone();
    let alone: Vec<Canvas> = (10..14).map(|i| base.paint(&stroke(i)).unwrap()).collect();
    let results: Vec<Canvas> = std::thread::scope(|scope| {
        let handles: Vec<_> = (10..14)
            .map(|i| {
                let base = &base;
                scope.spawn(move || base.paint(&stroke(i)).unwrap())
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (a, b) in results.iter().zip(&alone) {
        assert!(a == b);
        b.check().unwrap();
    }
    assert!(base == copy);
    base.check().unwrap();
}
