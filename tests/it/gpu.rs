//! The wgpu renderer against the CPU reference renderer, and its chunk cache's uploads.
//!
//! These need a GPU adapter (Mesa's lavapipe will do). Under CI (`CI=true`) a missing adapter
//! fails them; elsewhere they say so and pass without checking anything.

use std::collections::HashSet;
use std::path::PathBuf;

use crate::common::*;
use glam::DVec2;
use tripaint::canvas::{CHUNK_LEVEL, Canvas, ChunkId};
use tripaint::color::Rgba;
use tripaint::gpu::{DrawOptions, FrameStats, Gpu};
use tripaint::history::History;
use tripaint::render::Image;
use tripaint::render::cpu::{RenderOptions, Wireframe, render};
use tripaint::render::fidelity::away_from_edges;
use tripaint::script::{Event, Script};
use tripaint::stroke::View;

fn gpu() -> Option<Gpu> {
    match Gpu::new() {
        Ok(g) => Some(g),
        Err(e) if std::env::var("CI").is_ok_and(|v| v == "true") => {
            panic!("CI must run the GPU tests: {e}")
        }
        Err(e) => {
            eprintln!("skipping the GPU test: {e}");
            None
        }
    }
}

fn view(center: (f64, f64), zoom: f64, w: u32, h: u32) -> View {
    View {
        center: DVec2::new(center.0, center.1),
        zoom,
        width: w,
        height: h,
    }
}

fn chunk_ids(c: &Canvas) -> Vec<ChunkId> {
    let mut ids = Vec::new();
    c.triangulation()
        .each_chunk(CHUNK_LEVEL, |ch| ids.push(ch.id()));
    ids
}

/// The CPU reference render, with the wireframe the CLI draws when asked.
fn cpu(canvas: &Canvas, v: &View, wireframe: bool) -> Image {
    let tris = canvas.triangulation().triangles();
    let wire = wireframe.then(|| {
        let mut triangle_edges = Vec::new();
        for t in tris {
            for k in 0..3 {
                let (a, b) = (t.p[k], t.p[(k + 1) % 3]);
                let hull = (a.x == b.x && (a.x == 0.0 || a.x == canvas.width()))
                    || (a.y == b.y && (a.y == 0.0 || a.y == canvas.height()));
                if (a.x, a.y) < (b.x, b.y) || hull {
                    triangle_edges.push([a, b]);
                }
            }
        }
        let points = canvas.points();
        Wireframe {
            triangle_edges,
            boundary_edges: canvas
                .edges()
                .iter()
                .map(|(a, b)| [points[&a], points[&b]])
                .collect(),
            points: points.values().copied().collect(),
        }
    });
    let opts = RenderOptions {
        wireframe: wire,
        ..RenderOptions::default()
    };
    render(tris, v, &opts)
}

fn assert_matches_cpu(
    g: &Gpu,
    canvas: &Canvas,
    v: &View,
    wireframe: bool,
    name: &str,
) -> FrameStats {
    assert_matches_within(g, canvas, v, wireframe, name, 8.0)
}

/// As [`assert_matches_cpu`], with a pixel allowed to differ by up to `max_255`.
fn assert_matches_within(
    g: &Gpu,
    canvas: &Canvas,
    v: &View,
    wireframe: bool,
    name: &str,
    max_255: f64,
) -> FrameStats {
    let mut r = g.renderer();
    let opts = DrawOptions {
        wireframe,
        ..Default::default()
    };
    let (image, stats) = g.render(&mut r, canvas, v, &opts).expect("renders");
    let reference = cpu(canvas, v, wireframe);
    let d = away_from_edges(&image, &reference);
    let (mean, max, share) = (d.mean_255, d.max_255, d.compared);
    if std::env::var_os("TRIPAINT_GPU_TEST_OUT").is_some() {
        let dir = PathBuf::from(std::env::var_os("TRIPAINT_GPU_TEST_OUT").unwrap());
        image
            .write_png(&dir.join(format!("{name}-gpu.png")))
            .unwrap();
        reference
            .write_png(&dir.join(format!("{name}-cpu.png")))
            .unwrap();
    }
    eprintln!(
        "{name}: mean {mean:.3}/255, max {max}/255 over {:.0}% of pixels, {stats:?}",
        share * 100.0
    );
    // Wireframe lines are hard edges themselves: fewer pixels are far from every one.
    let min_share = if wireframe { 0.2 } else { 0.5 };
    assert!(
        share > min_share,
        "{name}: only {share} of the pixels are away from hard edges"
    );
    assert!(mean < 1.0, "{name}: mean difference {mean}/255");
    assert!(max <= max_255, "{name}: a pixel differs by {max}/255");
    stats
}

fn hard_and_soft(translucent: bool) -> Canvas {
    let a = if translucent { 0.55 } else { 1.0 };
    let mut c = blank();
    c = paint(
        &c,
        &hard(
            40.0,
            Rgba::new(0.9, 0.2, 0.1, a),
            &arc((500.0, 500.0), 250.0, 0.0, 3.0, 40),
        ),
    );
    c = paint(
        &c,
        &soft(
            60.0,
            0.3,
            Rgba::new(0.1, 0.3, 0.9, a),
            &arc((450.0, 550.0), 200.0, 1.0, 5.0, 40),
        ),
    );
    c = paint(
        &c,
        &soft(
            35.0,
            0.7,
            Rgba::new(0.2, 0.8, 0.3, a),
            &[(200.0, 200.0), (800.0, 300.0), (600.0, 800.0)],
        ),
    );
    c
}

#[test]
fn opaque_hard_and_soft_strokes_match_the_cpu_renderer() {
    let Some(g) = gpu() else { return };
    let c = hard_and_soft(false);
    assert_matches_cpu(
        &g,
        &c,
        &view((500.0, 500.0), 0.4, 400, 400),
        false,
        "opaque",
    );
    // Zoomed into a soft edge.
    assert_matches_cpu(
        &g,
        &c,
        &view((480.0, 330.0), 4.0, 320, 240),
        false,
        "opaque-zoomed",
    );
}

#[test]
fn translucent_strokes_on_a_translucent_canvas_match_the_cpu_renderer() {
    let Some(g) = gpu() else { return };
    let mut c = Canvas::blank(1000.0, 1000.0, Rgba::new(1.0, 1.0, 0.8, 0.5)).unwrap();
    for s in [
        hard(
            40.0,
            Rgba::new(0.9, 0.2, 0.1, 0.5),
            &arc((500.0, 500.0), 250.0, 0.0, 3.0, 40),
        ),
        soft(
            60.0,
            0.3,
            Rgba::new(0.1, 0.3, 0.9, 0.6),
            &arc((450.0, 550.0), 200.0, 1.0, 5.0, 40),
        ),
    ] {
        c = paint(&c, &s);
    }
    // A view past the canvas corner: the outside is transparent in both.
    assert_matches_cpu(
        &g,
        &c,
        &view((400.0, 450.0), 0.35, 400, 400),
        false,
        "translucent",
    );
    assert_matches_cpu(
        &g,
        &hard_and_soft(true),
        &view((500.0, 500.0), 0.4, 400, 400),
        false,
        "translucent-2",
    );
}

#[test]
fn the_wireframe_matches_the_cpu_renderer() {
    let Some(g) = gpu() else { return };
    let mut c = blank();
    c = paint(&c, &hard(60.0, RED, &[(300.0, 300.0), (700.0, 650.0)]));
    c = paint(
        &c,
        &soft(80.0, 0.4, BLUE, &[(650.0, 300.0), (350.0, 700.0)]),
    );
    // Where lines are sparser than pixels, each pixel matches.
    let close = view((450.0, 420.0), 1.5, 320, 320);
    let stats = assert_matches_cpu(&g, &c, &close, true, "wireframe-close");
    assert!(stats.overlay_instances > 0);
    // Where fans of thin triangles put many edges within a pixel, the GPU draws at each sample
    // only the edges of the triangle that covers it, the CPU every edge within 1 px, so
    // there the GPU's lines are lighter: the mean still matches.
    let v = view((500.0, 500.0), 0.3, 320, 320);
    assert_matches_within(&g, &c, &v, true, "wireframe", 48.0);
    // The lines are where the CPU renderer draws them: pixels the wireframe changes (against
    // the plain render) in one renderer are near pixels it changes in the other.
    let mut r = g.renderer();
    let gpu_plain = g.render(&mut r, &c, &v, &DrawOptions::default()).unwrap().0;
    let gpu_wire = g
        .render(
            &mut r,
            &c,
            &v,
            &DrawOptions {
                wireframe: true,
                ..Default::default()
            },
        )
        .unwrap()
        .0;
    let (cpu_plain, cpu_wire) = (cpu(&c, &v, false), cpu(&c, &v, true));
    let lines = |plain: &Image, wire: &Image| -> HashSet<(u32, u32)> {
        let mut s = HashSet::new();
        for y in 0..v.height {
            for x in 0..v.width {
                let (a, b) = (plain.get(x, y), wire.get(x, y));
                if (0..4).any(|i| a[i].abs_diff(b[i]) > 40) {
                    s.insert((x, y));
                }
            }
        }
        s
    };
    let (lg, lc) = (lines(&gpu_plain, &gpu_wire), lines(&cpu_plain, &cpu_wire));
    let near = |s: &HashSet<(u32, u32)>, (x, y): (u32, u32)| {
        (x.saturating_sub(1)..=x + 1)
            .any(|xx| (y.saturating_sub(1)..=y + 1).any(|yy| s.contains(&(xx, yy))))
    };
    assert!(lc.len() > 1000, "{} line pixels", lc.len());
    let missing = lc.iter().filter(|&&p| !near(&lg, p)).count();
    let extra = lg.iter().filter(|&&p| !near(&lc, p)).count();
    assert!(
        missing * 50 < lc.len(),
        "{missing} of {} CPU line pixels have no GPU line near",
        lc.len()
    );
    assert!(
        extra * 50 < lg.len(),
        "{extra} of {} GPU line pixels have no CPU line near",
        lg.len()
    );
}

fn deep_zoom_canvas() -> Canvas {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let script = Script::load(&root.join("examples/scripts/deep-zoom.json")).unwrap();
    let mut c = Canvas::blank(
        script.canvas.width,
        script.canvas.height,
        script.canvas.background,
    )
    .unwrap();
    for e in &script.events {
        if let Event::Stroke(s) = e {
            c = paint(&c, s);
        }
    }
    c
}

#[test]
fn a_view_at_zoom_1e12_of_strokes_painted_there_matches_the_cpu_renderer() {
    let Some(g) = gpu() else { return };
    let c = deep_zoom_canvas();
    let v = view((500.0, 500.0), 1e12, 400, 400);
    let stats = assert_matches_cpu(&g, &c, &v, false, "deep");
    assert!(stats.clusters_drawn > 0, "{stats:?}");
    // Past the edge of the strokes painted at 1e12: the triangles around them, from strokes
    // painted at 1e9 and coarser, are far too coarse in f32 at this zoom and go the f64 way.
    let edge = view((500.0 + 4e-10, 500.0 + 1e-10), 1e12, 400, 400);
    let stats = assert_matches_cpu(&g, &c, &edge, false, "deep-edge");
    assert!(stats.triangles_direct > 0, "{stats:?}");
    // Panning by whole pixels moves the picture by exactly that: no wobble, no jitter.
    let mut r = g.renderer();
    let opts = DrawOptions::default();
    let a = g.render(&mut r, &c, &v, &opts).unwrap().0;
    let moved = View {
        center: v.center + DVec2::new(7.0, -5.0) / v.zoom,
        ..v
    };
    let b = g.render(&mut r, &c, &moved, &opts).unwrap().0;
    let (mut sum, mut n, mut max) = (0u64, 0u64, 0u8);
    for y in 10..390 {
        for x in 10..390 {
            let (p, q) = (a.get(x, y), b.get(x - 7, y + 5));
            for i in 0..4 {
                let d = p[i].abs_diff(q[i]);
                sum += u64::from(d);
                max = max.max(d);
            }
            n += 4;
        }
    }
    let mean = sum as f64 / n as f64;
    eprintln!("pan at 1e12: mean {mean:.3}/255, max {max}/255");
    assert!(
        mean < 0.5,
        "panning changed the picture by {mean}/255 on average"
    );
    // Also the wireframe at that zoom (triangle edges come from the f64 path).
    assert_matches_cpu(
        &g,
        &c,
        &view((500.0, 500.0), 1e12, 240, 240),
        true,
        "deep-wireframe",
    );
}

#[test]
fn painting_a_stroke_uploads_only_the_chunks_it_changed() {
    let Some(g) = gpu() else { return };
    let mut c = blank();
    let mut rng = Rng::new(7);
    for _ in 0..30 {
        let mut p = || rng.next_u64() as f64 / u64::MAX as f64 * 1000.0;
        let pts = [(p(), p()), (p(), p()), (p(), p())];
        c = paint(&c, &soft(30.0, 0.5, Rgba::new(0.3, 0.5, 0.7, 0.8), &pts));
    }
    let v = view((500.0, 500.0), 1.0, 64, 64);
    let mut r = g.renderer();
    let opts = DrawOptions::default();
    let first = g.render(&mut r, &c, &v, &opts).unwrap().1;
    let before = chunk_ids(&c);
    assert_eq!(first.chunks_uploaded, before.len());
    assert!(before.len() > 8, "{} chunks", before.len());
    // Nothing changed: nothing to upload.
    assert_eq!(
        g.render(&mut r, &c, &v, &opts).unwrap().1.chunks_uploaded,
        0
    );

    let next = paint(&c, &hard(10.0, RED, &[(480.0, 470.0), (530.0, 520.0)]));
    let old: HashSet<ChunkId> = before.iter().copied().collect();
    let changed: Vec<ChunkId> = chunk_ids(&next)
        .into_iter()
        .filter(|id| !old.contains(id))
        .collect();
    let mut changed_tris = 0;
    next.triangulation().each_chunk(CHUNK_LEVEL, |ch| {
        if !old.contains(&ch.id()) {
            changed_tris += ch.triangles().count();
        }
    });
    let stats = g.render(&mut r, &next, &v, &opts).unwrap().1;
    eprintln!(
        "{} of {} chunks changed: {stats:?}",
        changed.len(),
        stats.chunks_total
    );
    assert!(!changed.is_empty() && changed.len() < stats.chunks_total / 2);
    assert_eq!(stats.chunks_uploaded, changed.len());
    // 3 vertices of 16 bytes a triangle.
    assert_eq!(stats.bytes_uploaded, changed_tris as u64 * 48);
    // Both snapshots' chunks are resident now; the unchanged ones once.
    assert_eq!(stats.resident_chunks, old.len() + changed.len());
    assert!(changed.iter().all(|&id| r.is_resident(id)));
}

#[test]
fn jumping_between_snapshots_uploads_only_what_is_not_resident() {
    let Some(g) = gpu() else { return };
    let mut h = History::new(blank());
    let mut ids = vec![h.current_id()];
    for i in 0..12 {
        let y = 80.0 + 70.0 * i as f64;
        h.paint(soft(
            25.0,
            0.5,
            Rgba::new(0.8, 0.4, 0.1, 0.9),
            &[(100.0, y), (900.0, y + 30.0)],
        ))
        .unwrap();
        ids.push(h.current_id());
    }
    let snap = |i: usize| h.canvas(ids[i]).unwrap().clone();
    let v = view((500.0, 500.0), 0.5, 64, 64);
    let mut r = g.renderer();
    let opts = DrawOptions::default();
    let last = snap(12);
    let s = g.render(&mut r, &last, &v, &opts).unwrap().1;
    assert_eq!(s.chunks_uploaded, chunk_ids(&last).len());
    let mut resident: HashSet<ChunkId> = chunk_ids(&last).into_iter().collect();
    // To an adjacent snapshot, to the first stroke, and back to the last.
    for i in [11, 1, 12, 6] {
        let c = snap(i);
        let expected = chunk_ids(&c)
            .iter()
            .filter(|id| !resident.contains(id))
            .count();
        let s = g.render(&mut r, &c, &v, &opts).unwrap().1;
        assert_eq!(s.chunks_uploaded, expected, "jump to snapshot {i}");
        resident.extend(chunk_ids(&c));
        assert_eq!(s.resident_chunks, resident.len());
    }
    // Back to the last: all resident.
    assert_eq!(
        g.render(&mut r, &last, &v, &opts)
            .unwrap()
            .1
            .chunks_uploaded,
        0
    );

    // Under a budget of nothing, only the current frame's chunks stay.
    let mut small = g.renderer();
    small.set_budget(0);
    g.render(&mut small, &snap(12), &v, &opts).unwrap();
    let s = g.render(&mut small, &snap(3), &v, &opts).unwrap().1;
    assert_eq!(s.resident_chunks, chunk_ids(&snap(3)).len());
    let shared = chunk_ids(&snap(3))
        .iter()
        .filter(|id| chunk_ids(&snap(12)).contains(id))
        .count();
    assert_eq!(s.chunks_uploaded, chunk_ids(&snap(3)).len() - shared);
    assert_eq!(s.chunks_evicted, chunk_ids(&snap(12)).len() - shared);
}

#[test]
fn chunks_outside_the_view_are_not_drawn() {
    let Some(g) = gpu() else { return };
    let c = hard_and_soft(false);
    let mut r = g.renderer();
    let opts = DrawOptions::default();
    let all = g
        .render(&mut r, &c, &view((500.0, 500.0), 0.2, 200, 200), &opts)
        .unwrap()
        .1;
    let corner = g
        .render(&mut r, &c, &view((30.0, 30.0), 8.0, 64, 64), &opts)
        .unwrap()
        .1;
    assert_eq!((all.chunks_drawn, all.chunks_direct), (all.chunks_total, 0));
    assert!(
        corner.chunks_drawn + corner.chunks_direct < all.chunks_total / 2,
        "{corner:?}"
    );
    assert!(corner.chunks_drawn + corner.chunks_direct > 0);
    assert_eq!(corner.chunks_uploaded, 0);
}

#[test]
fn a_big_image_is_drawn_in_tiles_that_meet_exactly() {
    let Some(g) = gpu() else { return };
    let c = hard_and_soft(false);
    let mut r = g.renderer();
    let v = view((500.0, 500.0), 2.2, 2200, 300);
    let (image, _) = g.render(&mut r, &c, &v, &DrawOptions::default()).unwrap();
    // The pixels on both sides of the tile seam (x = 2048) against a view centred on it.
    let seam = view((500.0 + (2048.0 - 1100.0) / 2.2, 500.0), 2.2, 64, 300);
    let (small, _) = g
        .render(&mut r, &c, &seam, &DrawOptions::default())
        .unwrap();
    for y in 0..300 {
        for x in 0..64 {
            let (a, b) = (image.get(2048 - 32 + x, y), small.get(x, y));
            assert!(
                (0..4).all(|i| a[i].abs_diff(b[i]) <= 2),
                "({x}, {y}): {a:?} vs {b:?}"
            );
        }
    }
}

#[test]
fn render_gpu_writes_the_png_the_cpu_path_writes_and_fails_in_one_line_without_an_adapter() {
    use std::process::Command;
    let dir = crate::common::Scratch::new("gpu-cli");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let file = dir.join("hello.tri");
    let run = |args: &[&std::ffi::OsStr], env: Option<(&str, &str)>| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_tripaint"));
        c.args(args);
        if let Some((k, v)) = env {
            c.env(k, v);
        }
        c.output().expect("the binary runs")
    };
    let script = root.join("examples/scripts/hello.json");
    let out = run(
        &[
            "paint".as_ref(),
            script.as_os_str(),
            "-o".as_ref(),
            file.as_os_str(),
        ],
        None,
    );
    assert!(out.status.success(), "{out:?}");
    let render_args = |png: &PathBuf| -> Vec<std::ffi::OsString> {
        [
            "render",
            file.to_str().unwrap(),
            "-o",
            png.to_str().unwrap(),
            "--view",
            "500,500,0.3",
            "--size",
            "300,300",
        ]
        .map(Into::into)
        .to_vec()
    };
    // With no adapter (no Metal on this machine, or anywhere but macOS): one line, status 2.
    let none = dir.join("none.png");
    let mut args = render_args(&none);
    args.push("--gpu".into());
    let refs: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
    if cfg!(not(target_os = "macos")) {
        let out = run(&refs, Some(("WGPU_BACKEND", "metal")));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.starts_with("tripaint: no GPU adapter available"),
            "{err}"
        );
        assert!(!none.exists());
    }
    if gpu().is_none() {
        return;
    }
    let (gpu_png, cpu_png) = (dir.join("gpu.png"), dir.join("cpu.png"));
    let mut args = render_args(&gpu_png);
    args.push("--gpu".into());
    let refs: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
    assert!(run(&refs, None).status.success());
    let args = render_args(&cpu_png);
    let refs: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
    assert!(run(&refs, None).status.success());
    let (a, b) = (
        Image::read_png(&gpu_png).unwrap(),
        Image::read_png(&cpu_png).unwrap(),
    );
    let d = away_from_edges(&a, &b);
    assert!(d.mean_255 < 1.0 && d.compared > 0.5, "{d:?}");
    // --wireframe reaches the GPU path too.
    let wire_png = dir.join("wire.png");
    let mut args = render_args(&wire_png);
    args.extend(["--gpu".into(), "--wireframe".into()]);
    let refs: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
    assert!(run(&refs, None).status.success());
    let w = Image::read_png(&wire_png).unwrap();
    let changed = (0..w.pixels.len())
        .filter(|&i| w.pixels[i] != a.pixels[i])
        .count();
    assert!(
        changed > w.pixels.len() / 20,
        "{changed} pixels show the wireframe"
    );
}
