//! The editor's scrubbing frame time: the real app (egui_kittest driving `TripaintApp` on
//! wgpu, Mesa's lavapipe where there is no GPU) with a history of zooming strokes open, and the
//! history panel's timeline slider dragged by the pointer from the first snapshot to the last
//! and back, one frame per snapshot, every snapshot shown.
//!
//! ```text
//! cargo run --release -p tripaint-bench --bin scrub -- [STROKES] [MAX_RSS_GB]
//! ```
//!
//! The JSON says how many snapshots each way were shown and in how many frames (a frame that
//! missed its snapshot is followed by one that corrects the pointer); the run fails unless
//! every snapshot was shown both ways.
//!
//! Per frame it times:
//! * **ui**: the app's `ui` (every panel, the history tree, the canvas callback) in egui;
//! * **tessellate**: egui turning the frame's shapes into meshes (timed on its own after the
//!   frame, the same call the renderer makes);
//! * **prepare**: the GPU mesh renderer's CPU work for the shown snapshot (chunk uploads);
//! * **frame**: the whole frame as the harness runs it, ui and render, the GPU part (lavapipe
//!   rasterizes on the CPU) and the read-back of the picture included.
//!
//! The CPU part is ui + tessellate + prepare: what a frame costs before the GPU draws. Prints
//! JSON with p50/p95/max of each.
//!
//! Then it paints 20 strokes across 80% of the view with the pointer, on the last snapshot,
//! and times each from mouse-up to the end of the first frame that shows it
//! (`mouse_up_to_screen`): the commit, as the worker timed it, and what the release's frame,
//! the hops between threads and the showing frame add (`beyond_commit`), beside the frame
//! time of those frames, and how many frames each stroke took from the release's frame to the
//! one that showed it (the frames are stepped back to back, as while a pointer moves).
//!
//! Painting the history stops early past `MAX_RSS_GB` (default 4) of resident memory, and the
//! JSON says so.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Instant;

use egui::{Event, Modifiers, PointerButton, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use serde_json::{Value, json};

use tripaint::app::{AppOptions, TripaintApp};
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::history::{History, SnapshotId};
use tripaint::testing::{StrokeGen, Zooms};

/// The window of the editor as it opens.
const WINDOW: [f32; 2] = [1280.0, 800.0];

fn rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

/// The benchmark's history: `strokes` of `StrokeGen::short` at zooms up to 10^4, as the other
/// benchmarks paint it. Returns it and whether the memory cap stopped it early.
fn paint(strokes: usize, max_rss_kb: u64) -> (History, bool) {
    let mut rng = StrokeGen::new(0x9E37_79B9_7F4A_7C15, 1000.0);
    let blank = Canvas::blank(1000.0, 1000.0, Rgba::WHITE).expect("valid canvas");
    let mut history = History::new(blank);
    for _ in 0..strokes {
        if rss_kb() > max_rss_kb {
            return (history, true);
        }
        history
            .paint(rng.short(Zooms::UpTo1e4))
            .expect("stroke paints");
    }
    (history, false)
}

/// The prepare's parts over every frame (p50, p95), and their means over the slowest 5% of
/// prepares, with the chunks and bytes those uploaded: where a slow prepare's time goes.
fn prepare_parts(t: &Timings) -> Value {
    let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
    let part = |f: &dyn Fn(&tripaint::gpu::PrepareTimes) -> f64| {
        stats(t.parts.iter().map(|p| f(&p.0)).collect())
    };
    let mut order: Vec<usize> = (0..t.prepare.len()).collect();
    order.sort_by(|&i, &j| t.prepare[j].total_cmp(&t.prepare[i]));
    let slow = &order[..order.len().div_ceil(20)];
    let mean =
        |f: &dyn Fn(usize) -> f64| slow.iter().map(|&i| f(i)).sum::<f64>() / slow.len() as f64;
    json!({
        "all_frames": {
            "cull_with_uploads": part(&|p| ms(p.cull)),
            "upload_mesh": part(&|p| ms(p.upload_mesh)),
            "upload_buffer": part(&|p| ms(p.upload_buffer)),
            "evict": part(&|p| ms(p.evict)),
            "write": part(&|p| ms(p.write)),
        },
        "slowest_5pct_mean": {
            "frames": slow.len(),
            "prepare_ms": mean(&|i| t.prepare[i]),
            "cull_with_uploads_ms": mean(&|i| ms(t.parts[i].0.cull)),
            "upload_mesh_ms": mean(&|i| ms(t.parts[i].0.upload_mesh)),
            "upload_buffer_ms": mean(&|i| ms(t.parts[i].0.upload_buffer)),
            "evict_ms": mean(&|i| ms(t.parts[i].0.evict)),
            "write_ms": mean(&|i| ms(t.parts[i].0.write)),
            "chunks_uploaded": mean(&|i| t.parts[i].1 as f64),
            "bytes_uploaded": mean(&|i| t.parts[i].2 as f64),
        },
        "all_frames_mean_chunks_uploaded": t.parts.iter().map(|p| p.1 as f64).sum::<f64>() / t.parts.len().max(1) as f64,
    })
}

fn stats(mut ms: Vec<f64>) -> Value {
    ms.sort_by(f64::total_cmp);
    let at = |q: f64| ms[((ms.len() - 1) as f64 * q).round() as usize];
    json!({
        "p50_ms": at(0.5),
        "p95_ms": at(0.95),
        "max_ms": at(1.0),
        "mean_ms": ms.iter().sum::<f64>() / ms.len() as f64,
    })
}

/// Steps the app until the opened history is there and the worker is idle.
fn wait_for_load(h: &mut Harness<'_, TripaintApp>, snapshots: usize) -> f64 {
    let start = Instant::now();
    while h.state().editor.history().len() != snapshots || h.state().editor.busy().is_some() {
        assert!(start.elapsed().as_secs() < 600, "the file did not load");
        std::thread::sleep(std::time::Duration::from_millis(5));
        h.step();
    }
    start.elapsed().as_secs_f64() * 1e3
}

/// The timings of every frame of the sweep, in milliseconds.
#[derive(Default)]
struct Timings {
    frame: Vec<f64>,
    ui: Vec<f64>,
    tessellate: Vec<f64>,
    prepare: Vec<f64>,
    cpu: Vec<f64>,
    /// Per frame, the prepare's parts and what it uploaded.
    parts: Vec<(tripaint::gpu::PrepareTimes, usize, u64)>,
}

/// One frame with the pointer moved to `p`, timed into `t`. Returns the snapshot it shows.
fn frame_at(h: &mut Harness<'_, TripaintApp>, p: Pos2, t: &mut Timings) -> SnapshotId {
    let start = Instant::now();
    h.event(Event::PointerMoved(p));
    h.step();
    let ui = start.elapsed().as_secs_f64() * 1e3;
    h.render().expect("the window renders");
    let frame = start.elapsed().as_secs_f64() * 1e3;
    let start = Instant::now();
    let _ = h
        .ctx
        .tessellate(h.output().shapes.clone(), h.ctx.pixels_per_point());
    let tessellate = start.elapsed().as_secs_f64() * 1e3;
    let report = h.state().last_prepare();
    let prepare = report.cpu.as_secs_f64() * 1e3;
    let st = report.stats.unwrap_or_default();
    t.parts
        .push((st.times, st.chunks_uploaded, st.bytes_uploaded));
    t.frame.push(frame);
    t.ui.push(ui);
    t.tessellate.push(tessellate);
    t.prepare.push(prepare);
    t.cpu.push(ui + tessellate + prepare);
    h.state().editor.shown_id()
}

/// What the sweep showed: the distinct snapshots each way, and the frames it took.
struct Sweep {
    forward: BTreeSet<SnapshotId>,
    back: BTreeSet<SnapshotId>,
    frames: usize,
}

/// Drags the timeline's handle to every snapshot in turn, first to last and back, one frame
/// each. The handle's centre travels the rail inset by its radius (egui makes it
/// `rect.height() / 2.5` for a round handle) and the value follows it linearly, so the
/// pointer aims at each snapshot's position; should a frame show another snapshot, the
/// pointer moves by the difference and tries again (at most `TRIES` frames per snapshot,
/// all of them timed), and later aims take the correction along.
fn sweep(h: &mut Harness<'_, TripaintApp>, last: SnapshotId, t: &mut Timings) -> Sweep {
    const TRIES: usize = 4;
    let rail = h
        .get_by_role_and_label(egui::accesskit::Role::Slider, "snapshot")
        .rect();
    let radius = rail.height() / 2.5;
    let (left, right) = (rail.min.x + radius, rail.max.x - radius);
    let per_snapshot = (right - left) / last.max(1) as f32;
    let y = rail.center().y;
    // Grab the handle at the first snapshot and move past egui's drag threshold (off the
    // rail's left end, still the first snapshot), so that every later move scrubs.
    h.drag_at(Pos2::new(left, y));
    h.step();
    h.event(Event::PointerMoved(Pos2::new(rail.min.x - 20.0, y)));
    h.step();
    let mut out = Sweep {
        forward: BTreeSet::new(),
        back: BTreeSet::new(),
        frames: 0,
    };
    // Where the pointer lands off the aim, learnt from the misses (the widget's rect as
    // AccessKit reports it is a little larger than the rail egui measures the handle on).
    let mut offset = 0.0;
    for (i, target) in (0..=last).chain((0..=last).rev()).enumerate() {
        let mut x = left + per_snapshot * target as f32 + offset;
        for _ in 0..TRIES {
            let shown = frame_at(h, Pos2::new(x, y), t);
            out.frames += 1;
            if i as SnapshotId <= last {
                out.forward.insert(shown);
            } else {
                out.back.insert(shown);
            }
            if shown == target {
                break;
            }
            let miss = per_snapshot * (target as f32 - shown as f32);
            x += miss;
            offset += miss;
        }
    }
    h.drop_at(Pos2::new(right, y));
    h.step();
    out
}

/// Paints `strokes` strokes across most of the view's width with the pointer, on the open
/// history, and times each from mouse-up to the end of the first frame that shows its
/// snapshot. Of that, the commit is the worker's own timing of it (what the status bar shows);
/// the rest is the release's frame, the hops to the worker and back and the frame that shows
/// the snapshot, to compare with the frame time.
fn mouse_up_to_screen(h: &mut Harness<'_, TripaintApp>, strokes: usize) -> Value {
    const MOVES: usize = 16;
    let rect = h
        .state()
        .canvas_frame
        .as_ref()
        .expect("the canvas was laid out")
        .rect;
    let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
    let (mut commit, mut beyond, mut frames) = (Vec::new(), Vec::new(), Vec::new());
    // How many frames each stroke took from the release's to the one that showed it.
    let mut frames_until_shown = std::collections::BTreeMap::<usize, usize>::new();
    for i in 0..strokes {
        let y = rect.min.y + rect.height() * (0.2 + 0.6 * i as f32 / strokes.max(1) as f32);
        let at = |f: f32| Pos2::new(rect.min.x + rect.width() * f, y);
        let button = |pos: Pos2, pressed: bool| Event::PointerButton {
            pos,
            button: PointerButton::Primary,
            pressed,
            modifiers: Modifiers::NONE,
        };
        let before = h.state().editor.history().len();
        h.event(Event::PointerMoved(at(0.1)));
        h.step();
        h.event(button(at(0.1), true));
        h.step();
        for k in 1..=MOVES {
            h.event(Event::PointerMoved(at(0.1 + 0.8 * k as f32 / MOVES as f32)));
            h.step();
        }
        h.event(button(at(0.9), false));
        let released = Instant::now();
        let mut stepped = 0;
        while h.state().editor.history().len() == before {
            stepped += 1;
            assert!(
                released.elapsed().as_secs() < 300,
                "the stroke was not committed"
            );
            let start = Instant::now();
            h.step();
            h.render().expect("the window renders");
            frames.push(ms(start.elapsed()));
        }
        let took = h.state().editor.last_commit.expect("the commit's time");
        commit.push(ms(took));
        beyond.push(ms(released.elapsed()) - ms(took));
        *frames_until_shown.entry(stepped).or_default() += 1;
    }
    json!({
        "strokes": strokes,
        "commit": stats(commit),
        "beyond_commit": stats(beyond),
        "frame": stats(frames),
        "frames_until_shown": frames_until_shown,
    })
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let strokes: usize = args.first().and_then(|s| s.parse().ok()).unwrap_or(1000);
    let max_gb: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(4.0);
    let painted_at = Instant::now();
    let (history, stopped) = paint(strokes, (max_gb * 1024.0 * 1024.0) as u64);
    let paint_s = painted_at.elapsed().as_secs_f64();
    let snapshots = history.len();
    let triangles = history.current().stats().triangles;
    let dir = std::env::temp_dir().join(format!("tripaint-scrub-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    let file: PathBuf = dir.join("zooming.tri");
    tripaint::io::save(&history, &file).expect("the history saves");
    drop(history);

    let mut h = Harness::builder()
        .with_size(WINDOW)
        .wgpu()
        .build_eframe(move |cc| {
            TripaintApp::new(
                cc,
                AppOptions {
                    open: Some(file),
                    recovery: None,
                },
            )
        });
    let load_ms = wait_for_load(&mut h, snapshots);
    h.render().expect("the window renders");
    let adapter = h
        .state()
        .gpu_adapter()
        .unwrap_or_else(|| "unknown".to_string());

    let mut t = Timings::default();
    let swept = sweep(&mut h, snapshots as SnapshotId - 1, &mut t);
    let parts = prepare_parts(&t);
    let (forward, back) = (swept.forward.len(), swept.back.len());
    let painted = mouse_up_to_screen(&mut h, 20);
    let out = json!({
        "adapter": adapter,
        "window": WINDOW,
        "strokes": snapshots - 1,
        "stopped_at_memory_limit": stopped,
        "paint_s": paint_s,
        "triangles_last": triangles,
        "load_ms": load_ms,
        "frames": swept.frames,
        "snapshots_shown": { "forward": forward, "back": back },
        "frame": stats(t.frame),
        "cpu_part": stats(t.cpu),
        "ui": stats(t.ui),
        "tessellate": stats(t.tessellate),
        "prepare": stats(t.prepare),
        "prepare_parts": parts,
        "mouse_up_to_screen": painted,
    });
    println!("{}", serde_json::to_string_pretty(&out).expect("JSON"));
    let _ = std::fs::remove_dir_all(&dir);
    if forward != snapshots || back != snapshots {
        eprintln!(
            "the sweep showed {forward} and {back} of the {snapshots} snapshots: not end to end"
        );
        std::process::exit(1);
    }
}
