//! Fidelity of a large painting: mesh rendering against the brush model's reference raster.
//!
//! ```text
//! cargo run --release --example fidelity [-- --strokes N --seed S --size W --out DIR]
//! cargo run --release --example fidelity -- --test-painting   # the 40 strokes of tests/it/fidelity.rs
//! ```
//!
//! Paints `N` (default 300) random hard and soft, opaque and translucent strokes on a W x W
//! canvas (default 1000), each at a random zoom 10^0 .. 10^12 (deep strokes sit on a few anchor
//! points, so they land on each other and on coarser paint), then renders every distinct view a
//! stroke was painted through (at that stroke's own zoom) with the CPU mesh renderer and with the
//! reference raster of the brush model, and compares them away from hard edges (1.5 px), as in
//! tests/it/fidelity.rs. Prints one JSON object: per view and pooled over all views, the share of
//! far pixels within 3/255, the 99th percentile and the maximum error, and for the pixels off by
//! more than 3/255 how many soft-brush falloffs ("ramps") cover them: 0 (flat paint), 1 (one
//! falloff over flat paint) or 2+ (a falloff over another falloff, where the exact colour is
//! a product of two linear functions that no linear triangle can represent).
//!
//! With `--out DIR` the mesh, reference and difference images of every view that misses a target
//! are written there as PNG, named by the view's index in `views` (difference: red, full
//! intensity at 8/255; near-edge pixels grey).
//!
//! To isolate an error: `FIDELITY_ONLY=3,17` paints only those strokes of the painting,
//! `FIDELITY_PROBE=x,y` prints the strokes covering pixel (x, y) of the first view with the
//! model's and the mesh's colour there, and `FIDELITY_SCRIPT=file.json` writes the painting as
//! a stroke script.

use std::path::PathBuf;
use std::time::Instant;

use glam::DVec2;
use serde_json::json;
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::render::cpu::{RenderOptions, render};
use tripaint::render::fidelity::{FidelityReport, compare, pixel_diff};
use tripaint::render::image::Image;
use tripaint::render::reference::reference_image;
use tripaint::stroke::{Stroke, View};

#[path = "../tests/it/fidelity_common.rs"]
mod fidelity_common;
use fidelity_common::*;

struct Args {
    strokes: usize,
    seed: u64,
    size: f64,
    out: Option<PathBuf>,
    test_painting: bool,
}

fn args() -> Args {
    let mut a = Args {
        strokes: 300,
        seed: 0x7A1_F1DE,
        size: 1000.0,
        out: None,
        test_painting: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().unwrap_or_else(|| panic!("{flag} needs a value"));
        match flag.as_str() {
            "--strokes" => a.strokes = value().parse().expect("--strokes N"),
            "--seed" => a.seed = value().parse().expect("--seed S"),
            "--size" => a.size = value().parse().expect("--size W"),
            "--out" => a.out = Some(PathBuf::from(value())),
            "--test-painting" => a.test_painting = true,
            other => panic!("unknown argument {other}"),
        }
    }
    a
}

/// The painting and the distinct views its strokes were painted through.
fn painting(a: &Args) -> (f64, Vec<Stroke>, Vec<View>) {
    if a.test_painting {
        // tests/it/fidelity.rs, forty_overlapping_strokes_match_the_brush_model.
        let mut rng = Rng::new(0xF1DE_1175);
        let view = View {
            center: DVec2::splat(250.0),
            zoom: 1.0,
            width: 500,
            height: 500,
        };
        let strokes = (0..40)
            .map(|_| random_stroke(&mut rng, view, 120.0, 0.5))
            .collect();
        return (500.0, strokes, vec![view]);
    }
    let size = a.size;
    let mut rng = Rng::new(a.seed);
    let anchors = [
        DVec2::new(0.5 * size, 0.5 * size),
        DVec2::new(0.25 * size, 0.73 * size),
        DVec2::new(0.71 * size, 0.3 * size),
    ];
    let full = View {
        center: DVec2::splat(size / 2.0),
        zoom: 1.0,
        width: size.round() as u32,
        height: size.round() as u32,
    };
    let mut views = vec![full];
    let mut strokes = Vec::with_capacity(a.strokes);
    for _ in 0..a.strokes {
        let exp = rng.below(13) as i32;
        let view = if exp == 0 {
            full
        } else {
            View {
                center: anchors[rng.below(anchors.len())],
                zoom: 10f64.powi(exp),
                width: 600,
                height: 600,
            }
        };
        if !views.contains(&view) {
            views.push(view);
        }
        strokes.push(random_stroke(&mut rng, view, 120.0, 0.5));
    }
    (size, strokes, views)
}

/// Bad pixels (off by more than 3/255, away from hard edges) by how many soft falloffs cover
/// the pixel centre.
fn attribute(
    strokes: &[Stroke],
    view: &View,
    mesh: &Image,
    reference: &Image,
    near: &[bool],
) -> [usize; 3] {
    let mut by_ramps = [0usize; 3];
    let reach: Vec<(DVec2, DVec2)> = strokes.iter().map(|s| s.bounds()).collect();
    for (i, (a, b)) in mesh.pixels.iter().zip(&reference.pixels).enumerate() {
        if near[i] || pixel_diff(*a, *b) <= 3.0 {
            continue;
        }
        let x = (i % view.width as usize) as f64 + 0.5;
        let y = (i / view.width as usize) as f64 + 0.5;
        let p = view.to_canvas(DVec2::new(x, y));
        let ramps = strokes
            .iter()
            .zip(&reach)
            .filter(|(s, (lo, hi))| {
                s.hardness() < 1.0 && p.cmpge(*lo).all() && p.cmple(*hi).all() && {
                    let c = s.coverage(p);
                    c > 0.0 && c < 1.0
                }
            })
            .count();
        by_ramps[ramps.min(2)] += 1;
    }
    by_ramps
}

fn write_images(dir: &std::path::Path, name: &str, mesh: &Image, reference: &Image, near: &[bool]) {
    std::fs::create_dir_all(dir).expect("create the output folder");
    let mut diff = Image::new(mesh.width, mesh.height);
    for (i, px) in diff.pixels.iter_mut().enumerate() {
        *px = if near[i] {
            [60, 60, 60, 255]
        } else {
            let d = pixel_diff(mesh.pixels[i], reference.pixels[i]);
            [(d / 8.0 * 255.0).min(255.0) as u8, 0, 0, 255]
        };
    }
    mesh.write_png(&dir.join(format!("{name}-mesh.png")))
        .expect("write PNG");
    reference
        .write_png(&dir.join(format!("{name}-reference.png")))
        .expect("write PNG");
    diff.write_png(&dir.join(format!("{name}-diff.png")))
        .expect("write PNG");
}

/// `FIDELITY_PROBE=x,y`: to stderr, the strokes that cover pixel (x, y) of the first view, with
/// their coverage there, and the mesh's and the model's colour of the pixel centre.
fn probe(at: &str, canvas: &Canvas, strokes: &[Stroke], view: &View) {
    let v: Vec<f64> = at
        .split(',')
        .map(|t| t.trim().parse().expect("x,y"))
        .collect();
    let p = view.to_canvas(DVec2::new(v[0] + 0.5, v[1] + 0.5));
    let mut c = canvas.background();
    for (i, s) in strokes.iter().enumerate() {
        let cov = s.coverage(p);
        if cov > 0.0 {
            c = s.brush.color.with_coverage(cov as f32).over(c);
            eprintln!(
                "stroke {i}: coverage {cov:.4} hardness {} radius {:.2} colour {:?} -> {:?}",
                s.hardness(),
                s.brush.radius,
                s.brush.color.0,
                c.to_rgba8()
            );
        }
    }
    let mesh = canvas.color_at(p).map(|c| c.to_rgba8());
    eprintln!("at {p}: model {:?}, mesh {mesh:?}", c.to_rgba8());
}

fn report_json(r: &FidelityReport) -> serde_json::Value {
    json!({
        "pixels_compared": r.pixels_compared,
        "pixels_far_from_edges": r.pixels_far_from_edges,
        "far_within_3": r.far_within_3,
        "p99_far": r.p99_far,
        "max_far": r.max_far,
        "meets_targets": r.far_within_3 >= WITHIN_3_TARGET && r.p99_far <= P99_TARGET,
    })
}

fn main() {
    let a = args();
    let (size, mut strokes, views) = painting(&a);
    // `FIDELITY_ONLY=i,j,..`: paint only those strokes of the painting (to isolate an error).
    if let Ok(only) = std::env::var("FIDELITY_ONLY") {
        let keep: Vec<usize> = only
            .split(',')
            .map(|t| t.trim().parse().expect("i,j,.."))
            .collect();
        strokes = keep.iter().map(|&i| strokes[i].clone()).collect();
    }
    let started = Instant::now();
    let mut canvas = Canvas::blank(size, size, Rgba::WHITE).expect("canvas size");
    let mut rejected = 0;
    for s in &strokes {
        match canvas.paint(s) {
            Ok(c) => canvas = c,
            Err(e) => {
                eprintln!("stroke not painted: {e}");
                rejected += 1;
            }
        }
    }
    let paint_s = started.elapsed().as_secs_f64();
    // A failed check is reported (and the comparison still made), not a panic.
    let check = canvas.check().err().map(|e| e.to_string());
    if let Some(e) = &check {
        eprintln!("the painting fails its check: {e}");
    }
    // `FIDELITY_SCRIPT=path`: write the painting as a stroke script (to replay or shrink it).
    if let Ok(path) = std::env::var("FIDELITY_SCRIPT") {
        let script = tripaint::script::Script {
            canvas: tripaint::script::CanvasSpec {
                width: size,
                height: size,
                background: Rgba::WHITE,
            },
            events: strokes
                .iter()
                .cloned()
                .map(tripaint::script::Event::Stroke)
                .collect(),
        };
        std::fs::write(&path, script.to_json()).expect("write the script");
    }

    if let Ok(at) = std::env::var("FIDELITY_PROBE") {
        probe(&at, &canvas, &strokes, &views[0]);
    }
    let opts = RenderOptions::default();
    let tris = canvas.triangulation().triangles();
    let mut rows = Vec::new();
    // Pooled over all views: the images stacked into one.
    let mut all_mesh = Vec::new();
    let mut all_ref = Vec::new();
    let mut all_near = Vec::new();
    let mut totals = [0usize; 3];
    let started = Instant::now();
    for view in &views {
        let mesh = render(tris, view, &opts);
        let reference = reference_image(
            canvas.size(),
            canvas.background(),
            &strokes,
            view,
            opts.samples_per_axis,
        );
        let near = near_edges(canvas.size(), &strokes, view);
        let r = compare(&mesh, &reference, &near);
        let by_ramps = attribute(&strokes, view, &mesh, &reference, &near);
        for (t, n) in totals.iter_mut().zip(by_ramps) {
            *t += n;
        }
        let painted_here = strokes.iter().filter(|s| s.view == *view).count();
        rows.push(json!({
            "index": rows.len(),
            "center": [view.center.x, view.center.y],
            "zoom": view.zoom,
            "size": [view.width, view.height],
            "strokes_painted_in_view": painted_here,
            "fidelity": report_json(&r),
            "bad_pixels_by_ramps": {"0": by_ramps[0], "1": by_ramps[1], "2+": by_ramps[2]},
        }));
        if let Some(dir) = &a.out
            && !(r.far_within_3 >= WITHIN_3_TARGET && r.p99_far <= P99_TARGET)
        {
            let name = format!("view{:02}-zoom{:e}", rows.len() - 1, view.zoom);
            write_images(dir, &name, &mesh, &reference, &near);
        }
        all_mesh.push(mesh);
        all_ref.push(reference);
        all_near.push(near);
    }
    let compare_s = started.elapsed().as_secs_f64();

    // Pool the far-pixel statistics over all views: every pixel in one column.
    let column = |images: &[Image]| {
        let pixels: Vec<[u8; 4]> = images
            .iter()
            .flat_map(|i| i.pixels.iter().copied())
            .collect();
        let mut img = Image::new(1, 0);
        img.height = pixels.len() as u32;
        img.pixels = pixels;
        img
    };
    let pooled_m = column(&all_mesh);
    let pooled_r = column(&all_ref);
    let pooled_n: Vec<bool> = all_near.concat();
    let pooled = compare(&pooled_m, &pooled_r, &pooled_n);

    let stats = canvas.stats();
    let out = json!({
        "painting": if a.test_painting { "tests/it/fidelity.rs (40 strokes)" } else { "random" },
        "seed": a.seed,
        "strokes": strokes.len(),
        "strokes_rejected": rejected,
        "check": check,
        "soft_strokes": strokes.iter().filter(|s| s.hardness() < 1.0).count(),
        "canvas": [size, size],
        "points": stats.points,
        "boundary_edges": stats.boundary_edges,
        "triangles": stats.triangles,
        "paint_s": paint_s,
        "compare_s": compare_s,
        "targets": {"far_within_3": WITHIN_3_TARGET, "p99_far": P99_TARGET, "edge_px": EDGE_PX},
        "views_compared": views.len(),
        "views_meeting_targets": rows.iter().filter(|r| r["fidelity"]["meets_targets"] == true).count(),
        "pooled": report_json(&pooled),
        "bad_pixels_by_ramps": {"0": totals[0], "1": totals[1], "2+": totals[2]},
        "views": rows,
    });
    println!("{}", serde_json::to_string_pretty(&out).expect("JSON"));
}
