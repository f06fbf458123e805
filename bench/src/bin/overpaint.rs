//! Overpainting benchmark (issue 21): long strokes painted the way people paint, over the same
//! place again and again, with the whole history kept. Prints one JSON object.
//!
//! ```text
//! cargo run --release -p tripaint-bench --bin overpaint -- flat 1000 [MAX_RSS_GB]     # the paper's non-zooming case: every stroke through the centre
//! cargo run --release -p tripaint-bench --bin overpaint -- zooming 1000 [MAX_RSS_GB]  # the same strokes at a random zoom in 1..10^4
//! cargo run --release -p tripaint-bench --bin overpaint -- trace flat|zooming N OUT.csv   # per stroke: triangles, commit ms, cumulative s (Figure 10)
//! cargo run --release -p tripaint-bench --bin overpaint -- scaling flat|zooming   # one fixed stroke on canvases of 100, 1000, 5000 long strokes
//! cargo run --release -p tripaint-bench --bin overpaint -- load zooming 1000 [MAX_RSS_GB]   # save the painting, load it (median of 5)
//! ```
//!
//! A stroke (`testing::StrokeGen::long`): full pressure, radius 4-40 px, 150-2400 px long (on screen, at its zoom), a gentle
//! curve through the canvas centre (flat) or through a random point (zooming); half of them
//! opaque, half hard and half soft, on a 1000 x 1000 canvas. The run stops early (and says so)
//! when the process's resident memory passes `MAX_RSS_GB` (default 8), so that the case the
//! issue measured at 18 GB cannot take a shared machine down. Commit times are given as wall
//! time and as the committing thread's CPU time (`commit_cpu_ms`), which a busy shared machine
//! does not inflate.

use std::time::Instant;

use serde_json::{Value, json};
use tripaint::canvas::{Canvas, Footprint};
use tripaint::color::Rgba;
use tripaint::history::History;
use tripaint::stroke::BrushKind;
use tripaint::testing::{StrokeGen, Zooms};

const SIZE: f64 = 1000.0;

fn status_kb(field: &str) -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix(field))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// This thread's CPU time in milliseconds: what a commit costs, whatever else the machine runs
/// (commits below zoom 10^6 run on the calling thread).
fn thread_cpu_ms() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid out-pointer for the duration of the call.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 * 1e3 + t.tv_nsec as f64 / 1e6
}

/// One stroke's commit.
struct Row {
    ms: f64,
    cpu_ms: f64,
    triangles: usize,
    points: usize,
    /// What the snapshot costs beyond its parent (the history's memory per stroke).
    footprint: Footprint,
    /// "hard"/"soft" and "opaque"/"translucent".
    kind: (&'static str, &'static str),
}

/// Paints `strokes` long strokes into a history, stopping early past `max_rss_kb`.
fn paint(strokes: usize, zooming: bool, max_rss_kb: u64) -> (History, Vec<Row>, bool) {
    let mut rng = StrokeGen::new(0x2545_F491_4F6C_DD1D, SIZE);
    let blank = Canvas::blank(SIZE, SIZE, Rgba::WHITE).expect("a valid canvas");
    let mut history = History::new(blank);
    let mut rows = Vec::with_capacity(strokes);
    for _ in 0..strokes {
        let s = rng.long(if zooming { Zooms::UpTo1e4 } else { Zooms::One });
        let kind = (
            match s.brush.kind {
                BrushKind::Hard => "hard",
                BrushKind::Soft { .. } => "soft",
            },
            if s.brush.color.alpha() >= 1.0 {
                "opaque"
            } else {
                "translucent"
            },
        );
        let parent = history.current().clone();
        let (t, cpu) = (Instant::now(), thread_cpu_ms());
        history.paint(s).expect("stroke paints");
        let (ms, cpu_ms) = (t.elapsed().as_secs_f64() * 1e3, thread_cpu_ms() - cpu);
        let st = history.current().stats();
        rows.push(Row {
            ms,
            cpu_ms,
            triangles: st.triangles,
            points: st.points,
            footprint: history.current().footprint_beyond(&parent),
            kind,
        });
        if status_kb("VmRSS:") > max_rss_kb {
            return (history, rows, true);
        }
    }
    (history, rows, false)
}

fn run(strokes: usize, zooming: bool, max_rss_kb: u64) -> Value {
    let (history, rows, stopped) = paint(strokes, zooming, max_rss_kb);
    let summary = |mut ms: Vec<f64>| {
        ms.sort_by(f64::total_cmp);
        json!({
            "p50": percentile(&ms, 0.5),
            "p95": percentile(&ms, 0.95),
            "p99": percentile(&ms, 0.99),
            "max": ms.last().copied().unwrap_or(0.0),
            "total_s": ms.iter().sum::<f64>() / 1e3,
        })
    };
    let at = |n: usize| rows.get(n.wrapping_sub(1)).map(|r| r.triangles);
    let st = history.current().stats();
    let ratio = match (at(1000), at(500)) {
        (Some(a), Some(b)) => json!(a as f64 / b as f64),
        _ => Value::Null,
    };
    json!({
        "mode": if zooming { "zooming" } else { "flat" },
        "strokes": rows.len(),
        "stopped_at_memory_limit": stopped,
        "commit_ms": summary(rows.iter().map(|r| r.ms).collect()),
        "commit_cpu_ms": summary(rows.iter().map(|r| r.cpu_ms).collect()),
        "triangles_at": {
            "50": at(50), "100": at(100), "200": at(200), "500": at(500), "1000": at(1000),
        },
        "triangles_1000_over_500": ratio,
        "points": st.points,
        "boundary_edges": st.boundary_edges,
        "triangles": st.triangles,
        "snapshots": history.len(),
        "history_per_stroke": history_per_stroke(&rows),
        "peak_rss_mb": status_kb("VmHWM:") / 1024,
    })
}

/// The mean footprint of a snapshot beyond its parent, over all strokes and by kind of stroke,
/// in kB, by collection.
fn history_per_stroke(rows: &[Row]) -> Value {
    let mean = |rows: Vec<&Row>| {
        let n = rows.len().max(1) as f64;
        let kb = |f: &dyn Fn(&Footprint) -> usize| {
            (rows.iter().map(|r| f(&r.footprint)).sum::<usize>() as f64 / n / 1024.0 * 10.0).round()
                / 10.0
        };
        let per = |f: &dyn Fn(&Footprint) -> usize| {
            (rows.iter().map(|r| f(&r.footprint)).sum::<usize>() as f64 / n).round()
        };
        json!({
            "strokes": rows.len(),
            "total_kb": kb(&|f| f.bytes()),
            "triangles_kb": kb(&|f| f.triangles.bytes),
            "triangle_leaves": per(&|f| f.triangles.leaves),
            "triangle_slots_live": per(&|f| f.triangles.live),
            "triangle_slots_changed": per(&|f| f.triangles.changed),
            "points_kb": kb(&|f| f.points.bytes),
            "arcs_kb": kb(&|f| f.arcs.bytes),
            "arc_lists_kb": kb(&|f| f.arc_lists_bytes),
            "arc_slots_live": per(&|f| f.arcs.live),
            "arc_slots_changed": per(&|f| f.arcs.changed),
            "edges_kb": kb(&|f| f.edges.bytes),
            "entries_kb": kb(&|f| f.entries.bytes),
        })
    };
    let of =
        |hard: &str, opaque: &str| mean(rows.iter().filter(|r| r.kind == (hard, opaque)).collect());
    json!({
        "all": mean(rows.iter().collect()),
        "hard_opaque": of("hard", "opaque"),
        "hard_translucent": of("hard", "translucent"),
        "soft_opaque": of("soft", "opaque"),
        "soft_translucent": of("soft", "translucent"),
    })
}

/// The same fixed strokes (a hard translucent one and a soft opaque one, long, through the
/// centre at zoom 1) committed on canvases of 100, 1000 and 5000 long strokes (no history
/// kept): the median commit CPU time of 7 each, and what each touched.
fn scaling(zooming: bool) -> Value {
    let mut rng = StrokeGen::new(0x9E37_79B9_7F4A_7C15, SIZE);
    let line = |from: (f64, f64), to: (f64, f64)| {
        (0..=200).map(move |i| {
            let t = i as f64 / 200.0;
            (from.0 + (to.0 - from.0) * t, from.1 + (to.1 - from.1) * t)
        })
    };
    let centre = glam::DVec2::splat(SIZE / 2.0);
    let fixed = [
        (
            "hard_translucent",
            tripaint::stroke::Stroke::hard(18.0, Rgba::new(0.2, 0.5, 0.8, 0.6))
                .at(centre, 1.0)
                .through(line((150.0, 420.0), (850.0, 580.0))),
        ),
        (
            "soft_opaque",
            tripaint::stroke::Stroke::soft(30.0, 0.5, Rgba::new(0.8, 0.3, 0.1, 1.0))
                .at(centre, 1.0)
                .through(line((300.0, 200.0), (700.0, 800.0))),
        ),
    ];
    let mut canvas = Canvas::blank(SIZE, SIZE, Rgba::WHITE).expect("a valid canvas");
    let mut painted = 0;
    let mut rows = Vec::new();
    for target in [100, 1000, 5000] {
        while painted < target {
            let s = rng.long(if zooming { Zooms::UpTo1e4 } else { Zooms::One });
            canvas = canvas.paint(&s).expect("stroke paints");
            painted += 1;
        }
        let mut row = json!({"canvas_strokes": target, "triangles": canvas.stats().triangles});
        for (name, stroke) in &fixed {
            let mut ms: Vec<f64> = (0..7)
                .map(|_| {
                    let cpu = thread_cpu_ms();
                    let c = canvas.paint(stroke).expect("fixed stroke paints");
                    let e = thread_cpu_ms() - cpu;
                    drop(c);
                    e
                })
                .collect();
            ms.sort_by(f64::total_cmp);
            let after = canvas.paint(stroke).expect("fixed stroke paints");
            let d = after.delta_from(&canvas).expect("a child of its parent");
            row[*name] = json!({
                "median_cpu_ms": percentile(&ms, 0.5),
                "points_with_new_arcs": d.arcs_changed.len(),
                "points_removed": d.points_removed.len(),
                "triangles_removed": d.tris_removed.len(),
                "triangles_added": d.tris_added.len(),
            });
        }
        rows.push(row);
    }
    let ratio = |name: &str| {
        let ms: Vec<f64> = rows
            .iter()
            .filter_map(|r| r[name]["median_cpu_ms"].as_f64())
            .collect();
        ms.iter().copied().fold(0.0, f64::max) / ms[0].max(1e-9)
    };
    json!({
        "mode": if zooming { "zooming" } else { "flat" },
        "rows": rows,
        "worst_over_100": {
            "hard_translucent": ratio("hard_translucent"),
            "soft_opaque": ratio("soft_opaque"),
        },
    })
}

/// Paints `strokes` long strokes, saves the history and loads it again (median of 5 loads).
fn load(strokes: usize, zooming: bool, max_rss_kb: u64) -> Value {
    let (history, rows, stopped) = paint(strokes, zooming, max_rss_kb);
    let path = std::env::temp_dir().join(format!("tripaint-overpaint-{}.tri", std::process::id()));
    tripaint::io::save(&history, &path).expect("saves");
    let bytes = std::fs::metadata(&path).map_or(0, |m| m.len());
    let mut loaded = None;
    let mut ms = Vec::new();
    for _ in 0..5 {
        drop(loaded.take()); // Freeing the previous copy is not part of loading.
        let t = Instant::now();
        loaded = Some(tripaint::io::load(&path, |_, _| {}).expect("loads"));
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let _ = std::fs::remove_file(&path);
    ms.sort_by(f64::total_cmp);
    let loaded = loaded.expect("loaded");
    let exact = history
        .timeline()
        .zip(loaded.timeline())
        .all(|((_, a), (_, b))| a.canvas.identical(&b.canvas));
    json!({
        "mode": if zooming { "zooming" } else { "flat" },
        "strokes": rows.len(),
        "stopped_at_memory_limit": stopped,
        "file_mb": bytes as f64 / 1e6,
        "load_ms": {"median": percentile(&ms, 0.5), "min": ms[0], "max": ms[ms.len() - 1]},
        "triangles": history.current().stats().triangles,
        "loads_exactly": exact,
    })
}

fn trace(strokes: usize, zooming: bool, out: &str) -> Value {
    let (_, rows, stopped) = paint(strokes, zooming, 8 << 20);
    let mut csv = String::from("stroke,triangles,points,commit_cpu_ms,cumulative_cpu_s\n");
    let mut total = 0.0;
    for (i, r) in rows.iter().enumerate() {
        total += r.cpu_ms / 1e3;
        csv.push_str(&format!(
            "{},{},{},{:.3},{:.4}\n",
            i + 1,
            r.triangles,
            r.points,
            r.cpu_ms,
            total
        ));
    }
    std::fs::write(out, csv).expect("the trace file is writable");
    json!({"written": out, "strokes": rows.len(), "stopped_at_memory_limit": stopped})
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize| args.get(i).map(String::as_str);
    let num = |i: usize, d: f64| arg(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let zooming = |i: usize| match arg(i) {
        Some("zooming") => Some(true),
        Some("flat") => Some(false),
        _ => None,
    };
    let out = match (arg(0), zooming(0), zooming(1)) {
        (Some("scaling"), _, Some(z)) => scaling(z),
        (Some("load"), _, Some(z)) => {
            let max_kb = (num(3, 8.0) * 1024.0 * 1024.0) as u64;
            load(num(2, 1000.0) as usize, z, max_kb)
        }
        (Some("trace"), _, Some(z)) => match arg(3) {
            Some(path) => trace(num(2, 1000.0) as usize, z, path),
            None => {
                eprintln!("usage: overpaint trace flat|zooming N OUT.csv");
                std::process::exit(2);
            }
        },
        (_, Some(z), _) => {
            let max_kb = (num(2, 8.0) * 1024.0 * 1024.0) as u64;
            run(num(1, 1000.0) as usize, z, max_kb)
        }
        _ => {
            eprintln!(
                "usage: overpaint flat|zooming N [MAX_RSS_GB] | trace flat|zooming N OUT.csv | scaling flat|zooming | load flat|zooming N [MAX_RSS_GB]"
            );
            std::process::exit(2);
        }
    };
    println!("{}", serde_json::to_string_pretty(&out).expect("JSON"));
}
