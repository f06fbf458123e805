//! The editor's scrubbing frame time: the real app (egui_kittest driving `TripaintApp` on
//! wgpu, Mesa's lavapipe where there is no GPU) with a history of zooming strokes open, and the
//! history panel's timeline slider dragged by the pointer from the first snapshot to the last
//! and back, one pointer move per frame, fine enough that every snapshot is shown.
//!
//! ```text
//! cargo run --release -p tripaint-bench --bin scrub -- [STROKES] [MAX_RSS_GB] [MOVES]
//! ```
//!
//! `MOVES` (default 1) is pointer moves per snapshot along the slider: at 1 each move lands on
//! the next snapshot. The JSON says how many snapshots were shown, and the run fails unless it
//! was every one, both ways.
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
//! JSON with p50/p95/max of each. Painting the history stops early past `MAX_RSS_GB`
//! (default 4) of resident memory, and the JSON says so.

use std::path::PathBuf;
use std::time::Instant;

use egui::{Event, Modifiers, PointerButton, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use serde_json::{Value, json};

use tripaint::app::{AppOptions, TripaintApp};
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::history::History;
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

/// The pointer positions of a drag along the timeline slider, first snapshot to last and back,
/// `moves` per snapshot each way. The handle's centre travels the rail inset by its radius (egui
/// makes it `rect.height() / 2.5` for a round handle); the value follows it linearly, so one
/// move per snapshot lands on each snapshot's exact position.
fn sweep(h: &Harness<'_, TripaintApp>, snapshots: usize, moves: usize) -> Vec<Pos2> {
    let rail = h
        .get_by_role_and_label(egui::accesskit::Role::Slider, "snapshot")
        .rect();
    let radius = rail.height() / 2.5;
    let (left, right) = (rail.min.x + radius, rail.max.x - radius);
    let n = moves.max(1) * snapshots.saturating_sub(1).max(1);
    let x = |i: usize| left + (right - left) * i as f32 / n as f32;
    let y = rail.center().y;
    (0..=n)
        .chain((0..=n).rev())
        .map(|i| Pos2::new(x(i), y))
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let strokes: usize = args.first().and_then(|s| s.parse().ok()).unwrap_or(1000);
    let max_gb: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(4.0);
    let moves: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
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

    let path = sweep(&h, snapshots, moves);
    let (mut frame, mut ui, mut tess, mut prepare, mut cpu) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut shown = Vec::with_capacity(path.len());
    let ppp = h.ctx.pixels_per_point();
    for (i, &p) in path.iter().enumerate() {
        let t = Instant::now();
        h.event(Event::PointerMoved(p));
        if i == 0 {
            h.event(Event::PointerButton {
                pos: p,
                button: PointerButton::Primary,
                pressed: true,
                modifiers: Modifiers::NONE,
            });
        }
        h.step();
        let ui_ms = t.elapsed().as_secs_f64() * 1e3;
        h.render().expect("the window renders");
        let frame_ms = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let _ = h.ctx.tessellate(h.output().shapes.clone(), ppp);
        let tess_ms = t.elapsed().as_secs_f64() * 1e3;
        let prepare_ms = h.state().last_prepare().cpu.as_secs_f64() * 1e3;
        shown.push(h.state().editor.shown_id());
        frame.push(frame_ms);
        ui.push(ui_ms);
        tess.push(tess_ms);
        prepare.push(prepare_ms);
        cpu.push(ui_ms + tess_ms + prepare_ms);
    }
    h.event(Event::PointerButton {
        pos: *path.last().expect("a path"),
        button: PointerButton::Primary,
        pressed: false,
        modifiers: Modifiers::NONE,
    });
    h.step();
    // Each half of the path is one way along the slider.
    let distinct = |ids: &[u64]| ids.iter().collect::<std::collections::BTreeSet<_>>().len();
    let (forward, back) = shown.split_at(path.len() / 2);
    let (forward, back) = (distinct(forward), distinct(back));
    let out = json!({
        "adapter": adapter,
        "window": WINDOW,
        "strokes": snapshots - 1,
        "stopped_at_memory_limit": stopped,
        "paint_s": paint_s,
        "triangles_last": triangles,
        "load_ms": load_ms,
        "frames": path.len(),
        "snapshots_shown": { "forward": forward, "back": back },
        "frame": stats(frame),
        "cpu_part": stats(cpu),
        "ui": stats(ui),
        "tessellate": stats(tess),
        "prepare": stats(prepare),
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
