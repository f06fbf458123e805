//! Overpainting benchmark (issue 21): long strokes painted the way people paint, over the same
//! place again and again, with the whole history kept. Prints one JSON object.
//!
//! ```text
//! cargo run --release -p tripaint-bench --bin overpaint -- flat 1000 [MAX_RSS_GB]     # the paper's non-zooming case: every stroke through the centre
//! cargo run --release -p tripaint-bench --bin overpaint -- zooming 1000 [MAX_RSS_GB]  # the same strokes at a random zoom in 1..10^4
//! cargo run --release -p tripaint-bench --bin overpaint -- trace flat|zooming N OUT.csv [MAX_RSS_GB]  # the same, and per stroke: triangles, commit ms, cumulative s (Figure 10)
//! cargo run --release -p tripaint-bench --bin overpaint -- --no-simplify flat 1000        # any of these without simplification (paper 6.4)
//! cargo run --release -p tripaint-bench --bin overpaint -- --save OUT.tri zooming 1000    # any of these, then save the history and time its load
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
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::history::History;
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
}

/// Paints `strokes` long strokes into a history, stopping early past `max_rss_kb`.
fn paint(
    strokes: usize,
    zooming: bool,
    max_rss_kb: u64,
    simplify: bool,
) -> (History, Vec<Row>, bool) {
    let mut rng = StrokeGen::new(0x2545_F491_4F6C_DD1D, SIZE);
    let blank = Canvas::blank(SIZE, SIZE, Rgba::WHITE)
        .expect("a valid canvas")
        .with_simplification(simplify);
    let mut history = History::new(blank);
    let mut rows = Vec::with_capacity(strokes);
    for _ in 0..strokes {
        let s = rng.long(if zooming { Zooms::UpTo1e4 } else { Zooms::One });
        let (t, cpu) = (Instant::now(), thread_cpu_ms());
        history.paint(s).expect("stroke paints");
        let (ms, cpu_ms) = (t.elapsed().as_secs_f64() * 1e3, thread_cpu_ms() - cpu);
        let st = history.current().stats();
        rows.push(Row {
            ms,
            cpu_ms,
            triangles: st.triangles,
            points: st.points,
        });
        if status_kb("VmRSS:") > max_rss_kb {
            return (history, rows, true);
        }
    }
    (history, rows, false)
}

fn run(strokes: usize, zooming: bool, max_rss_kb: u64, simplify: bool) -> (History, Value) {
    let (history, rows, stopped) = paint(strokes, zooming, max_rss_kb, simplify);
    let out = summarise(&history, &rows, stopped, zooming, simplify);
    (history, out)
}

/// Saves `history` to `path` and loads it back three times: the file's size and the median
/// load time.
fn save_and_load(history: &History, path: &str) -> Value {
    let path = std::path::Path::new(path);
    let t = Instant::now();
    tripaint::io::save(history, path).expect("the file is writable");
    let save_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut load_ms: Vec<f64> = (0..3)
        .map(|_| {
            let t = Instant::now();
            let loaded = tripaint::io::load(path, |_, _| {}).expect("the file loads");
            let ms = t.elapsed().as_secs_f64() * 1e3;
            assert_eq!(loaded.len(), history.len());
            ms
        })
        .collect();
    load_ms.sort_by(f64::total_cmp);
    json!({
        "file": path.display().to_string(),
        "file_bytes": std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
        "save_ms": save_ms,
        "load_ms_median": load_ms[1],
    })
}

/// The run's figures as JSON.
fn summarise(
    history: &History,
    rows: &[Row],
    stopped: bool,
    zooming: bool,
    simplify: bool,
) -> Value {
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
        "simplification": simplify,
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
        "peak_rss_mb": status_kb("VmHWM:") / 1024,
    })
}

fn trace(
    strokes: usize,
    zooming: bool,
    out: &str,
    max_rss_kb: u64,
    simplify: bool,
) -> (History, Value) {
    let (history, rows, stopped) = paint(strokes, zooming, max_rss_kb, simplify);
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
    let mut out_json = summarise(&history, &rows, stopped, zooming, simplify);
    out_json["written"] = json!(out);
    (history, out_json)
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let simplify = !args.iter().any(|a| a == "--no-simplify");
    args.retain(|a| a != "--no-simplify");
    let save = args.iter().position(|a| a == "--save").map(|i| {
        args.remove(i);
        if i < args.len() {
            args.remove(i)
        } else {
            eprintln!("overpaint: --save needs a file name");
            std::process::exit(2);
        }
    });
    let arg = |i: usize| args.get(i).map(String::as_str);
    let num = |i: usize, d: f64| arg(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let zooming = |i: usize| match arg(i) {
        Some("zooming") => Some(true),
        Some("flat") => Some(false),
        _ => None,
    };
    let (history, mut out) = match (arg(0), zooming(0), zooming(1)) {
        (Some("trace"), _, Some(z)) => match arg(3) {
            Some(path) => {
                let max_kb = (num(4, 8.0) * 1024.0 * 1024.0) as u64;
                trace(num(2, 1000.0) as usize, z, path, max_kb, simplify)
            }
            None => {
                eprintln!("usage: overpaint trace flat|zooming N OUT.csv [MAX_RSS_GB]");
                std::process::exit(2);
            }
        },
        (_, Some(z), _) => {
            let max_kb = (num(2, 8.0) * 1024.0 * 1024.0) as u64;
            run(num(1, 1000.0) as usize, z, max_kb, simplify)
        }
        _ => {
            eprintln!(
                "usage: overpaint [--no-simplify] [--save OUT.tri] flat|zooming N [MAX_RSS_GB] | trace flat|zooming N OUT.csv [MAX_RSS_GB]"
            );
            std::process::exit(2);
        }
    };
    if let Some(path) = save {
        out["file"] = save_and_load(&history, &path);
    }
    println!("{}", serde_json::to_string_pretty(&out).expect("JSON"));
}
