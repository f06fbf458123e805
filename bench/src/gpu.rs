//! The GPU renderer's benchmark (`cargo run --release -p tripaint-bench -- gpu [STROKES]`):
//! uploads after a stroke and after jumps on the zooming-stroke history, the CPU time of
//! `MeshRenderer::prepare` with everything resident, and the GPU render's difference from the
//! CPU render. Needs a GPU adapter (Mesa's lavapipe will do; its times are only relative).

use std::time::Instant;

use glam::DVec2;
use serde_json::{Value, json};
use tripaint::canvas::{CHUNK_LEVEL, Canvas};
use tripaint::gpu::{DrawOptions, FrameStats, Gpu, MeshRenderer, TRIANGLE_BYTES};
use tripaint::history::History;
use tripaint::render::cpu::{RenderOptions, render};
use tripaint::render::fidelity::away_from_edges;
use tripaint::stroke::View;

fn whole_view(size: u32) -> View {
    View {
        center: DVec2::splat(500.0),
        zoom: size as f64 / 1000.0,
        width: size,
        height: size,
    }
}

fn frame(gpu: &Gpu, r: &mut MeshRenderer, c: &Canvas, v: &View) -> FrameStats {
    r.prepare(&gpu.device, &gpu.queue, c, v, &DrawOptions::default())
}

/// Uploads of each of the last `steps` strokes, drawn in order as the editor would.
fn stroke_uploads(gpu: &Gpu, h: &History, ids: &[u64], level: u32, steps: usize) -> Value {
    let mut r = gpu.renderer();
    r.set_chunk_level(level);
    let v = whole_view(512);
    let start = ids.len() - 1 - steps;
    frame(gpu, &mut r, h.canvas(ids[start]).unwrap(), &v);
    let mut bytes = Vec::new();
    let mut shares = Vec::new();
    let mut chunks = Vec::new();
    for &id in &ids[start + 1..] {
        let c = h.canvas(id).unwrap();
        let s = frame(gpu, &mut r, c, &v);
        bytes.push(s.bytes_uploaded as f64);
        chunks.push(s.chunks_uploaded as f64);
        shares.push(s.bytes_uploaded as f64 / (c.stats().triangles as u64 * TRIANGLE_BYTES) as f64);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    let last = h.canvas(*ids.last().unwrap()).unwrap();
    let mut total_chunks = 0;
    last.triangulation()
        .each_chunk(level, |_| total_chunks += 1);
    json!({
        "chunk_level": level,
        "chunks_in_last_snapshot": total_chunks,
        "mesh_bytes": last.stats().triangles as u64 * TRIANGLE_BYTES,
        "strokes": steps,
        "mean_bytes": mean(&bytes),
        "max_bytes": max(&bytes),
        "mean_chunks": mean(&chunks),
        "mean_share": mean(&shares),
        "max_share": max(&shares),
    })
}

/// Uploads of jumps: to adjacent snapshots (20 pairs from the middle of the history, there and
/// back), and from the first stroke to the last against uploading the last from nothing.
fn jumps(gpu: &Gpu, h: &History, ids: &[u64]) -> Value {
    let v = whole_view(512);
    let n = ids.len() - 1;
    let (mut there, mut back) = (Vec::new(), Vec::new());
    for i in n / 2..n / 2 + 20 {
        let mut r = gpu.renderer();
        frame(gpu, &mut r, h.canvas(ids[i]).unwrap(), &v);
        there.push(frame(gpu, &mut r, h.canvas(ids[i + 1]).unwrap(), &v).bytes_uploaded);
        back.push(frame(gpu, &mut r, h.canvas(ids[i]).unwrap(), &v).bytes_uploaded);
    }
    let mut r = gpu.renderer();
    frame(gpu, &mut r, h.canvas(ids[1]).unwrap(), &v);
    let first_to_last = frame(gpu, &mut r, h.canvas(ids[n]).unwrap(), &v);
    let mut fresh = gpu.renderer();
    let from_nothing = frame(gpu, &mut fresh, h.canvas(ids[n]).unwrap(), &v);
    let mean = |v: &[u64]| v.iter().sum::<u64>() as f64 / v.len() as f64;
    json!({
        "adjacent_mean_bytes": mean(&there),
        "adjacent_max_bytes": there.iter().max(),
        "adjacent_back_max_bytes": back.iter().max(),
        "first_to_last": {"chunks": first_to_last.chunks_uploaded, "bytes": first_to_last.bytes_uploaded},
        "last_from_nothing": {"chunks": from_nothing.chunks_uploaded, "bytes": from_nothing.bytes_uploaded},
    })
}

/// CPU time of `prepare` with every chunk resident: the whole canvas in view, and a view
/// 50x closer (most chunks culled).
fn prepare_time(gpu: &Gpu, c: &Canvas, level: u32) -> Value {
    let mut r = gpu.renderer();
    r.set_chunk_level(level);
    let whole = whole_view(1024);
    let close = View {
        zoom: whole.zoom * 50.0,
        center: DVec2::new(420.0, 610.0),
        ..whole
    };
    let mut out = json!({"chunk_level": level, "triangles": c.stats().triangles});
    for (name, v) in [("whole_ms", whole), ("zoomed_50x_ms", close)] {
        frame(gpu, &mut r, c, &v);
        let mut ms = Vec::new();
        let mut last = FrameStats::default();
        for _ in 0..200 {
            let t = Instant::now();
            let s = frame(gpu, &mut r, c, &v);
            ms.push(t.elapsed().as_secs_f64() * 1e3);
            assert_eq!(s.chunks_uploaded, 0, "everything is resident");
            last = s;
        }
        ms.sort_by(f64::total_cmp);
        out[name] = json!({
            "min": ms[0],
            "median": ms[ms.len() / 2],
            "max": ms[ms.len() - 1],
            "chunks_drawn": last.chunks_drawn,
            "chunks_direct": last.chunks_direct,
            "triangles_direct": last.triangles_direct,
        });
        // Let the queue drain so the writes do not pile up.
        gpu.wait();
    }
    out
}

/// GPU render against CPU render of the same views, away from hard edges.
fn difference(gpu: &Gpu, c: &Canvas) -> Value {
    let mut out = Vec::new();
    for (center, zoom) in [
        ((500.0, 500.0), 0.5),
        ((420.0, 610.0), 8.0),
        ((300.0, 300.0), 200.0),
    ] {
        let v = View {
            center: DVec2::new(center.0, center.1),
            zoom,
            width: 500,
            height: 500,
        };
        let mut r = gpu.renderer();
        let (image, _) = gpu
            .render(&mut r, c, &v, &DrawOptions::default())
            .expect("renders");
        let reference = render(c.triangulation().triangles(), &v, &RenderOptions::default());
        let d = away_from_edges(&image, &reference);
        out.push(json!({"center": center, "zoom": zoom, "mean_255": d.mean_255, "max_255": d.max_255, "compared": d.compared}));
    }
    Value::Array(out)
}

/// Everything above on a history of `strokes` zooming strokes.
pub fn gpu(strokes: usize) -> Value {
    let gpu = match Gpu::new() {
        Ok(g) => g,
        Err(e) => {
            eprintln!("tripaint-bench: {e}");
            std::process::exit(2);
        }
    };
    let t = Instant::now();
    let h = crate::zooming_history(0x9E37_79B9_7F4A_7C15, strokes);
    let paint_s = t.elapsed().as_secs_f64();
    let ids: Vec<u64> = h.timeline().map(|(id, _)| id).collect();
    let last = h.canvas(*ids.last().unwrap()).unwrap();
    let uploads: Vec<Value> = (0..3)
        .map(|l| stroke_uploads(&gpu, &h, &ids, l, 50))
        .collect();
    let prepare: Vec<Value> = [CHUNK_LEVEL, 2]
        .iter()
        .map(|&l| prepare_time(&gpu, last, l))
        .collect();
    json!({
        "adapter": gpu.adapter,
        "strokes": strokes,
        "triangles": last.stats().triangles,
        "paint_s": paint_s,
        "stroke_uploads": uploads,
        "jumps": jumps(&gpu, &h, &ids),
        "prepare": prepare,
        "gpu_vs_cpu": difference(&gpu, last),
    })
}
