//! History benchmark: commit times, their growth with the canvas,
//! memory with and without the history, and undo/redo/jump times. Prints JSON.
//!
//! ```text
//! cargo run --release -p tripaint-bench -- all            # everything, one JSON object
//! cargo run --release -p tripaint-bench -- commits 1000 zooming|flat
//! cargo run --release -p tripaint-bench -- memory 1000 keep|drop
//! cargo run --release -p tripaint-bench -- diff 1000
//! cargo run --release -p tripaint-bench -- file
//! cargo run --release -p tripaint-bench -- save OUT.tri [1000]   # the benchmark's painting, to profile load
//! cargo run --release -p tripaint-bench -- load FILE.tri [TIMES]  # load a file TIMES times: the median, to profile loading
//! cargo run --release -p tripaint-bench -- gpu [1000]             # the GPU renderer (needs an adapter)
//! ```
//! It is a package of its own rather than an example so that it builds without the test-only
//! `imbl/small-chunks` feature (shrunk tree nodes) that the library's dev-dependencies turn on.

mod gpu;

use std::time::Instant;

use glam::DVec2;
use serde_json::{Value, json};
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::history::History;
use tripaint::stroke::Stroke;
use tripaint::testing::{StrokeGen, Zooms};

const SIZE: f64 = 1000.0;

/// The benchmark's stroke: `testing::StrokeGen::short`, at a zoom in 1..10^4 when zooming.
fn random_stroke(rng: &mut StrokeGen, zooming: bool) -> Stroke {
    rng.short(if zooming { Zooms::UpTo1e4 } else { Zooms::One })
}

fn blank() -> Canvas {
    Canvas::blank(SIZE, SIZE, Rgba::WHITE).expect("valid canvas")
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

fn summary(mut ms: Vec<f64>) -> Value {
    ms.sort_by(f64::total_cmp);
    json!({
        "count": ms.len(),
        "p50_ms": percentile(&ms, 0.5),
        "p95_ms": percentile(&ms, 0.95),
        "p99_ms": percentile(&ms, 0.99),
        "max_ms": ms.last().copied().unwrap_or(0.0),
        "mean_ms": ms.iter().sum::<f64>() / ms.len().max(1) as f64,
    })
}

fn commits(strokes: usize, zooming: bool) -> Value {
    let mut rng = StrokeGen::new(0x9E37_79B9_7F4A_7C15, SIZE);
    let mut history = History::new(blank());
    let mut times = Vec::with_capacity(strokes);
    for _ in 0..strokes {
        let s = random_stroke(&mut rng, zooming);
        let t = Instant::now();
        history.paint(s).expect("stroke paints");
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let st = history.current().stats();
    // The ten slowest commits and what they had to do, to see what the tail is made of.
    let mut order: Vec<usize> = (0..times.len()).collect();
    order.sort_by(|&a, &b| times[b].total_cmp(&times[a]));
    let slowest: Vec<Value> = order
        .iter()
        .take(10)
        .map(|&i| {
            let id = i as u64 + 1;
            let node = history.node(id).expect("painted");
            let parent = history.canvas(id - 1).expect("its parent");
            let d = node
                .canvas
                .delta_from(parent)
                .expect("a child of its parent");
            let s = node.stroke.as_deref().expect("painted");
            json!({
                "stroke": i,
                "ms": times[i],
                "soft": matches!(s.brush.kind, tripaint::stroke::BrushKind::Soft { .. }),
                "radius_px": s.brush.radius,
                "zoom": s.view.zoom,
                "alpha": s.brush.color.0[3],
                "points_added": d.points_added.len(),
                "points_with_new_arcs": d.arcs_changed.len(),
                "triangles_removed": d.tris_removed.len(),
                "triangles_added": d.tris_added.len(),
            })
        })
        .collect();
    json!({
        "strokes": strokes,
        "mode": if zooming { "zooming" } else { "flat" },
        "slowest": slowest,
        "commit": summary(times),
        "points": st.points,
        "boundary_edges": st.boundary_edges,
        "triangles": st.triangles,
    })
}

/// The same fixed stroke committed on canvases of 100, 1000 and 5000 zooming strokes.
fn scaling() -> Value {
    let mut rng = StrokeGen::new(0xD1B5_4A32_D192_ED03, SIZE);
    let fixed = Stroke::soft(20.0, 0.4, Rgba::new(0.8, 0.2, 0.3, 0.7))
        .at(DVec2::new(420.0, 610.0), 10.0)
        .through((0..40).map(|i| (400.0 + i as f64, 600.0 + (i as f64 * 0.2).sin() * 8.0)));
    let mut canvas = blank();
    let mut painted = 0;
    let mut rows = Vec::new();
    for target in [100, 1000, 5000] {
        while painted < target {
            canvas = canvas
                .paint(&random_stroke(&mut rng, true))
                .expect("stroke paints");
            painted += 1;
        }
        let mut ms: Vec<f64> = (0..21)
            .map(|_| {
                let t = Instant::now();
                let c = canvas.paint(&fixed).expect("fixed stroke paints");
                let e = t.elapsed().as_secs_f64() * 1e3;
                drop(c);
                e
            })
            .collect();
        ms.sort_by(f64::total_cmp);
        // What the stroke had to touch: the points it recoloured or added and the triangles it
        // replaced. The commit's cost follows these, so they say whether a slower commit
        // is a bigger canvas or a denser spot under the same stroke.
        let painted = canvas.paint(&fixed).expect("fixed stroke paints");
        let d = painted.delta_from(&canvas).expect("a child of its parent");
        let median = percentile(&ms, 0.5);
        let touched = d.arcs_changed.len() + d.tris_removed.len() + d.tris_added.len();
        rows.push(json!({
            "canvas_strokes": target,
            "median_ms": median,
            "points": canvas.stats().points,
            "points_with_new_arcs": d.arcs_changed.len(),
            "triangles_removed": d.tris_removed.len(),
            "triangles_added": d.tris_added.len(),
            "us_per_touched_item": median * 1e3 / touched.max(1) as f64,
        }));
    }
    let base = rows[0]["median_ms"].as_f64().unwrap_or(1.0);
    let worst = rows
        .iter()
        .filter_map(|r| r["median_ms"].as_f64())
        .fold(0.0, f64::max);
    json!({"rows": rows, "worst_over_100": worst / base})
}

fn peak_rss_kb() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

fn memory(strokes: usize, keep: bool) -> Value {
    let mut rng = StrokeGen::new(0x9E37_79B9_7F4A_7C15, SIZE);
    let base = peak_rss_kb();
    if keep {
        let mut history = History::new(blank());
        for _ in 0..strokes {
            history
                .paint(random_stroke(&mut rng, true))
                .expect("stroke paints");
        }
        json!({"keep": true, "snapshots": history.len(), "peak_rss_kb": peak_rss_kb(), "start_rss_kb": base})
    } else {
        let mut canvas = blank();
        for _ in 0..strokes {
            canvas = canvas
                .paint(&random_stroke(&mut rng, true))
                .expect("stroke paints");
        }
        json!({"keep": false, "points": canvas.stats().points, "peak_rss_kb": peak_rss_kb(), "start_rss_kb": base})
    }
}

/// A history of `strokes` zooming strokes from the generator seeded with `seed`.
fn zooming_history(seed: u64, strokes: usize) -> History {
    let mut rng = StrokeGen::new(seed, SIZE);
    let mut history = History::new(blank());
    for _ in 0..strokes {
        history
            .paint(random_stroke(&mut rng, true))
            .expect("stroke paints");
    }
    history
}

fn undo_redo_jump() -> Value {
    let mut history = zooming_history(7, 200);
    let n = 1_000_000u32;
    let t = Instant::now();
    for _ in 0..n {
        history.undo();
        history.redo();
    }
    let undo_redo_ns = t.elapsed().as_secs_f64() * 1e9 / (2.0 * n as f64);
    let t = Instant::now();
    for i in 0..n {
        history.jump(u64::from(i % 200)).expect("snapshot exists");
    }
    let jump_ns = t.elapsed().as_secs_f64() * 1e9 / n as f64;
    json!({"undo_redo_ns": undo_redo_ns, "jump_ns": jump_ns})
}

/// Diffs between adjacent snapshots and between the first and last of a 1000-zooming-stroke
/// history, structural (skipping shared subtrees) against a naive full comparison.
fn diffs(strokes: usize) -> Value {
    use tripaint::diff::{diff, naive_diff};
    let history = zooming_history(0x9E37_79B9_7F4A_7C15, strokes);
    let time = |f: &mut dyn FnMut()| {
        let t = Instant::now();
        f();
        t.elapsed().as_secs_f64() * 1e3
    };
    let n = history.len() as u64;
    let mut fast = Vec::new();
    let mut naive = Vec::new();
    for id in (1..n).step_by(((n / 50) as usize).max(1)) {
        let (a, b) = (
            history.canvas(id - 1).expect("exists"),
            history.canvas(id).expect("exists"),
        );
        let mut d1 = None;
        fast.push(time(&mut || d1 = Some(diff(a, b))));
        let mut d2 = None;
        naive.push(time(&mut || d2 = Some(naive_diff(a, b))));
        assert_eq!(d1, d2, "diff and naive diff agree");
    }
    let (first, last) = (
        history.canvas(0).expect("root"),
        history.canvas(n - 1).expect("last"),
    );
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        percentile(&v, 0.5)
    };
    // Five of each, alternating, so that neither always runs on the caches the other warmed.
    let (mut whole_fast, mut whole_naive) = (Vec::new(), Vec::new());
    for _ in 0..5 {
        whole_fast.push(time(&mut || drop(diff(first, last))));
        whole_naive.push(time(&mut || drop(naive_diff(first, last))));
    }
    let (whole_fast, whole_naive) = (median(whole_fast), median(whole_naive));
    let (mf, mn) = (median(fast), median(naive));
    json!({
        "adjacent_median_ms": mf,
        "adjacent_naive_median_ms": mn,
        "adjacent_speedup": mn / mf,
        "first_last_ms": whole_fast,
        "first_last_naive_ms": whole_naive,
    })
}

/// The `.tri` file of a 1000-zooming-stroke history: its size against the final snapshot saved
/// alone plus the stroke inputs, load time, and save times (median of 5 each): cold (every
/// snapshot encoded afresh), after one more stroke and after a load (encodings kept).
fn file(strokes: usize) -> Value {
    let history = zooming_history(0x9E37_79B9_7F4A_7C15, strokes);
    let dir = std::env::temp_dir();
    let path = dir.join(format!("tripaint-bench-{}.tri", std::process::id()));
    let alone_path = dir.join(format!("tripaint-bench-{}-alone.tri", std::process::id()));
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        percentile(&v, 0.5)
    };
    let timed_save = |h: &History| {
        let t = Instant::now();
        tripaint::io::save(h, &path).expect("saves");
        t.elapsed().as_secs_f64() * 1e3
    };
    // Cold: every snapshot encoded (its delta computed) afresh, as the first save of a
    // painting session does.
    let save_ms = median(
        (0..5)
            .map(|_| {
                let mut cold = history.clone();
                cold.forget_encodings();
                timed_save(&cold)
            })
            .collect(),
    );
    // Warm: what a save costs in an editor that saves as it goes, one more stroke since the
    // last save (the other snapshots' encodings are kept from it).
    let mut rng = StrokeGen::new(0x5A7E, SIZE);
    let mut going_on = history.clone();
    timed_save(&going_on);
    let save_after_a_stroke_ms = median(
        (0..5)
            .map(|_| {
                going_on
                    .paint(random_stroke(&mut rng, true))
                    .expect("stroke paints");
                timed_save(&going_on)
            })
            .collect(),
    );
    drop(going_on);
    tripaint::io::save(&history, &path).expect("saves");
    let mut loaded = None;
    let mut load_times = Vec::new();
    for _ in 0..5 {
        drop(loaded.take()); // Freeing the previous copy is not part of loading.
        let t = Instant::now();
        loaded = Some(tripaint::io::load(&path, |_, _| {}).expect("loads"));
        load_times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let load_ms = median(load_times);
    let loaded = loaded.expect("loaded");
    // Opened and saved again unchanged: the load kept every snapshot's encoding.
    let save_after_load_ms = median((0..5).map(|_| timed_save(&loaded)).collect());
    let exact = history
        .timeline()
        .zip(loaded.timeline())
        .all(|((_, a), (_, b))| a.canvas.identical(&b.canvas));
    // Deltas that load as stored (the others would fall back to replaying their stroke).
    let deltas_apply = history
        .timeline()
        .skip(1)
        .filter(|(_, n)| {
            let parent = history.canvas(n.parent.unwrap_or(0)).expect("parent");
            n.canvas
                .delta_from(parent)
                .ok()
                .and_then(|d| parent.apply_delta(&d).ok())
                .is_some_and(|c| c.identical(&n.canvas))
        })
        .count();
    let file_bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    // The final snapshot saved alone: a history with it as the root.
    tripaint::io::save(&History::new(history.current().clone()), &alone_path).expect("saves");
    let alone_bytes = std::fs::metadata(&alone_path).map(|m| m.len()).unwrap_or(0);
    let strokes_list: Vec<_> = history
        .timeline()
        .filter_map(|(_, n)| n.stroke.as_deref().cloned())
        .collect();
    let stroke_bytes = bincode::serde::encode_to_vec(&strokes_list, bincode::config::standard())
        .map(|b| b.len())
        .unwrap_or(0) as u64;
    let _ = std::fs::remove_file(&path);
    let _ = std::fs::remove_file(&alone_path);
    let st = history.current().stats();
    json!({
        "strokes": strokes,
        "snapshots": history.len(),
        "points": st.points,
        "triangles": st.triangles,
        "file_bytes": file_bytes,
        "final_snapshot_alone_bytes": alone_bytes,
        "stroke_input_bytes": stroke_bytes,
        "ratio": file_bytes as f64 / (alone_bytes + stroke_bytes) as f64,
        "save_ms": save_ms,
        "save_after_a_stroke_ms": save_after_a_stroke_ms,
        "save_after_load_ms": save_after_load_ms,
        "load_ms": load_ms,
        "round_trip_exact": exact,
        "deltas_that_apply": deltas_apply,
    })
}

fn memory_in_child(strokes: usize, keep: bool) -> Value {
    let exe = std::env::current_exe().expect("own path");
    let out = std::process::Command::new(exe)
        .args([
            "memory",
            &strokes.to_string(),
            if keep { "keep" } else { "drop" },
        ])
        .output()
        .expect("child runs");
    serde_json::from_slice(&out.stdout).unwrap_or(Value::Null)
}

/// Loads `path` `times` times (to profile loading alone): the snapshots and the median load.
fn load(path: &std::path::Path, times: usize) -> Value {
    let mut ms = Vec::with_capacity(times);
    let mut snapshots = 0;
    for _ in 0..times.max(1) {
        let start = Instant::now();
        match tripaint::io::load(path, |_, _| {}) {
            Ok(history) => snapshots = history.len(),
            Err(e) => {
                eprintln!("tripaint-bench: {e}");
                std::process::exit(1);
            }
        }
        ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    ms.sort_by(f64::total_cmp);
    json!({"file": path, "snapshots": snapshots, "load_ms_median": ms[ms.len() / 2]})
}

fn main() {
    // A stroke that trips the triangulator is retried silently, as in `tripaint`.
    tripaint::canvas::install_quiet_hook("tripaint-bench");
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize| args.get(i).map(String::as_str);
    let n = |i: usize, d: usize| arg(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let out = match arg(0).unwrap_or("all") {
        "commits" => commits(n(1, 1000), arg(2) != Some("flat")),
        "scaling" => scaling(),
        "memory" => memory(n(1, 1000), arg(2) != Some("drop")),
        "undo" => undo_redo_jump(),
        "diff" => diffs(n(1, 1000)),
        "file" => file(n(1, 1000)),
        "gpu" => gpu::gpu(n(1, 1000)),
        "save" => {
            let Some(path) = arg(1) else {
                eprintln!("tripaint-bench: save needs a file name");
                std::process::exit(2);
            };
            let history = zooming_history(0x9E37_79B9_7F4A_7C15, n(2, 1000));
            if let Err(e) = tripaint::io::save(&history, std::path::Path::new(path)) {
                eprintln!("tripaint-bench: {e}");
                std::process::exit(1);
            }
            json!({"file": path, "snapshots": history.len()})
        }
        "load" => {
            let Some(path) = arg(1) else {
                eprintln!("tripaint-bench: load needs a file name");
                std::process::exit(2);
            };
            load(std::path::Path::new(path), n(2, 1))
        }
        "all" => {
            let keep = memory_in_child(1000, true);
            let drop = memory_in_child(1000, false);
            let ratio = keep["peak_rss_kb"].as_f64().unwrap_or(0.0)
                / drop["peak_rss_kb"].as_f64().unwrap_or(1.0);
            json!({
                "commits_zooming": commits(1000, true),
                "commits_flat": commits(300, false),
                "scaling": scaling(),
                "memory": {"keep_all": keep, "drop_each": drop, "ratio": ratio},
                "history_ops": undo_redo_jump(),
                "diff": diffs(1000),
            })
        }
        other => {
            eprintln!(
                "tripaint-bench: unknown benchmark `{other}` (all, commits, scaling, memory, undo, diff, file, save, gpu)"
            );
            std::process::exit(2);
        }
    };
    println!("{}", serde_json::to_string_pretty(&out).expect("JSON"));
}
