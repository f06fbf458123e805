//! Issue 2's done criterion: the mesh rendering of a painting matches the brush model.
//!
//! About 40 overlapping hard and soft, opaque and translucent strokes are painted on a 500 x 500
//! canvas; the CPU mesh renderer's image of the snapshot's triangles is compared with the
//! reference raster of the same strokes (no mesh), leaving out pixels within 1.5 px of a hard
//! edge. Targets: at least 99.5% of the other ("far") pixels within 3/255, and their 99th
//! percentile error at most 8/255. The deep-zoom variant does the same for strokes painted at
//! zoom 10^9 and 10^12, each viewed at its own zoom. (Hard edges of strokes painted at a
//! coarser zoom are left out within 1.5 px *of their own view*: their outline is only defined to
//! the vectorizer's half pixel there.)
//!
//! Smaller tests pin down the soft-falloff cases that once missed (a clamped thin core, pruning
//! chords across a narrow falloff, a dip inside the opaque core); `cargo run --release --example
//! fidelity` measures a 300-stroke painting and attributes the bad pixels.
//!
//! On failure the mesh, reference and difference images are written to `out/fidelity-*.png`.

use glam::DVec2;
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::render::cpu::{RenderOptions, render};
use tripaint::render::fidelity::{FidelityReport, compare, pixel_diff};
use tripaint::render::image::Image;
use tripaint::render::reference::reference_image;
use tripaint::stroke::{Stroke, View};

const SIZE: f64 = 500.0;
use crate::fidelity_common::*;

fn view_at(center: DVec2, zoom: f64) -> View {
    View {
        center,
        zoom,
        width: 500,
        height: 500,
    }
}

fn paint_all(strokes: &[Stroke]) -> Canvas {
    let mut canvas = Canvas::blank(SIZE, SIZE, Rgba::WHITE).unwrap();
    for (i, s) in strokes.iter().enumerate() {
        canvas = canvas
            .paint(s)
            .unwrap_or_else(|e| panic!("stroke {i}: {e}\n{s:?}"));
    }
    canvas.check().expect("the painting passes every check");
    canvas
}

/// Renders `canvas` and the reference raster of `strokes` through `view` and compares them;
/// writes the images under `out/` (named by `name`) when a target is missed.
fn measure(name: &str, canvas: &Canvas, strokes: &[Stroke], view: &View) -> FidelityReport {
    let opts = RenderOptions::default();
    let mesh = render(canvas.triangulation().triangles(), view, &opts);
    let reference = reference_image(
        canvas.size(),
        canvas.background(),
        strokes,
        view,
        opts.samples_per_axis,
    );
    let near = near_edges(canvas.size(), strokes, view);
    let report = compare(&mesh, &reference, &near);
    eprintln!("{name}: {}", serde_json::to_string(&report).unwrap());
    if !meets_targets(&report) {
        write_images(name, &mesh, &reference, &near);
    }
    report
}

fn meets_targets(r: &FidelityReport) -> bool {
    r.far_within_3 >= WITHIN_3_TARGET && r.p99_far <= P99_TARGET
}

fn write_images(name: &str, mesh: &Image, reference: &Image, near: &[bool]) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("out");
    if std::fs::create_dir_all(&dir).is_err() {
        return;
    }
    // Difference: grey for near-edge pixels, red scaled so 8/255 is full intensity elsewhere.
    let mut diff = Image::new(mesh.width, mesh.height);
    for (i, px) in diff.pixels.iter_mut().enumerate() {
        let d = pixel_diff(mesh.pixels[i], reference.pixels[i]);
        *px = if near[i] {
            [60, 60, 60, 255]
        } else {
            let v = (d / 8.0 * 255.0).min(255.0) as u8;
            [v, 0, 0, 255]
        };
    }
    let _ = mesh.write_png(&dir.join(format!("fidelity-{name}-mesh.png")));
    let _ = reference.write_png(&dir.join(format!("fidelity-{name}-reference.png")));
    let _ = diff.write_png(&dir.join(format!("fidelity-{name}-diff.png")));
}

fn assert_targets(name: &str, r: &FidelityReport) {
    assert!(
        r.pixels_far_from_edges as f64 > 0.5 * r.pixels_compared as f64,
        "{name}: too few pixels compared: {r:?}"
    );
    assert!(
        r.far_within_3 >= WITHIN_3_TARGET,
        "{name}: only {:.4}% of far pixels within 3/255 (target {}%): {r:?}",
        r.far_within_3 * 100.0,
        WITHIN_3_TARGET * 100.0
    );
    assert!(
        r.p99_far <= P99_TARGET,
        "{name}: 99th percentile error {}/255 (target {P99_TARGET}): {r:?}",
        r.p99_far
    );
}

/// The 40-stroke painting: half hard, half soft; half opaque, half translucent.
fn forty_strokes(soft_share: f64) -> (View, Vec<Stroke>) {
    let mut rng = Rng::new(0xF1DE_1175);
    let view = view_at(DVec2::splat(SIZE / 2.0), 1.0);
    let strokes: Vec<Stroke> = (0..40)
        .map(|_| random_stroke(&mut rng, view, 120.0, soft_share))
        .collect();
    (view, strokes)
}

#[test]
fn forty_overlapping_strokes_match_the_brush_model() {
    let (view, strokes) = forty_strokes(0.5);
    let soft = strokes.iter().filter(|s| s.hardness() < 1.0).count();
    assert!((10..=30).contains(&soft), "{soft} soft strokes");
    let canvas = paint_all(&strokes);
    let r = measure("zoom1", &canvas, &strokes, &view);
    assert_targets("zoom 1", &r);
}

/// What holds today: the same kind of painting with hard brushes only (opaque and translucent,
/// overlapping) meets the targets.
#[test]
fn forty_overlapping_hard_strokes_match_the_brush_model() {
    let (view, strokes) = forty_strokes(0.0);
    let canvas = paint_all(&strokes);
    let r = measure("zoom1-hard", &canvas, &strokes, &view);
    assert_targets("zoom 1, hard strokes", &r);
}

/// A few strokes at zoom 1 under everything (one big one through the centre, so the deep views
/// look at paint), then 12 strokes at each of zoom 10^9 and 10^12 around (250, 250).
///
/// The strokes of each view but the deepest keep their outlines 2 of their pixels away from the
/// centre: an outline is exact only to a pixel of the view it was painted in, so one through a
/// deeper view would mark every pixel there as near a hard edge and leave nothing to compare.
fn deep_painting(soft_share: f64) -> Vec<Stroke> {
    let mut rng = Rng::new(0xDEE9_2008);
    let center = DVec2::new(250.0, 250.0);
    let base = view_at(center, 1.0);
    let mut strokes: Vec<Stroke> = Vec::new();
    add_clear_of(&mut strokes, 6, center, || {
        random_stroke(&mut rng, base, 120.0, soft_share)
    });
    strokes.push(
        Stroke::hard(60.0, Rgba::new(0.2, 0.5, 0.8, 1.0))
            .view(base)
            .through([(200.0, 250.0), (300.0, 250.0)]),
    );
    for (i, zoom) in DEEP.into_iter().enumerate() {
        let view = view_at(center, zoom);
        let deeper = i + 1 < DEEP.len();
        if deeper {
            add_clear_of(&mut strokes, 12, center, || {
                random_stroke(&mut rng, view, 120.0, soft_share)
            });
        } else {
            strokes.extend((0..12).map(|_| random_stroke(&mut rng, view, 120.0, soft_share)));
        }
    }
    strokes
}

/// Adds `n` strokes from `make` whose outlines stay 2 pixels of their own view away from `p`
/// (the centre of the deeper views), dropping the others.
fn add_clear_of(strokes: &mut Vec<Stroke>, n: usize, p: DVec2, mut make: impl FnMut() -> Stroke) {
    let goal = strokes.len() + n;
    while strokes.len() < goal {
        let s = make();
        if distance_to_polyline(p, &s) * s.view.zoom > s.brush.radius + 2.0 {
            strokes.push(s);
        }
    }
}

const DEEP: [f64; 2] = [1e9, 1e12];

/// The distance from `p` to a stroke's sample polyline.
fn distance_to_polyline(p: DVec2, s: &Stroke) -> f64 {
    let pts: Vec<DVec2> = s.samples.iter().map(|q| q.pos).collect();
    if pts.len() == 1 {
        return p.distance(pts[0]);
    }
    pts.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let t = ((p - a).dot(b - a) / (b - a).length_squared().max(1e-300)).clamp(0.0, 1.0);
            p.distance(a + (b - a) * t)
        })
        .fold(f64::INFINITY, f64::min)
}

fn deep_zoom_targets(soft_share: f64, name: &str) {
    let strokes = deep_painting(soft_share);
    let canvas = paint_all(&strokes);
    let reports: Vec<(f64, FidelityReport)> = DEEP
        .into_iter()
        .map(|zoom| {
            let view = view_at(DVec2::new(250.0, 250.0), zoom);
            (
                zoom,
                measure(&format!("{name}{zoom:e}"), &canvas, &strokes, &view),
            )
        })
        .collect();
    for (zoom, r) in reports {
        assert_targets(&format!("{name} zoom {zoom:e}"), &r);
    }
}

#[test]
fn deep_zoom_strokes_match_the_brush_model_at_their_own_zoom() {
    deep_zoom_targets(0.5, "deep");
}

#[test]
fn deep_zoom_hard_strokes_match_the_brush_model_at_their_own_zoom() {
    deep_zoom_targets(0.0, "deep-hard");
}

fn soft_stroke(radius: f64, hardness: f64, pts: &[(f64, f64)]) -> Stroke {
    Stroke::soft(radius, hardness, Rgba::new(0.1, 0.2, 0.9, 1.0))
        .view(view_at(DVec2::splat(SIZE / 2.0), 1.0))
        .through(pts.iter().copied())
}

/// The mesh's colour and the brush model's colour at `p`, over white, as RGBA8.
fn mesh_and_model(s: &Stroke, p: DVec2) -> ([u8; 4], [u8; 4]) {
    let canvas = paint_all(std::slice::from_ref(s));
    let mesh = canvas.color_at(p).unwrap().to_rgba8();
    let model = s
        .brush
        .color
        .with_coverage(s.coverage(p) as f32)
        .over(Rgba::WHITE)
        .to_rgba8();
    (mesh, model)
}

#[test]
fn hardness_zero_falloff_follows_the_brush_model() {
    // A horizontal line: its contours are straight, so pruning moves nothing.
    let s = soft_stroke(10.0, 0.0, &[(100.0, 250.0), (400.0, 250.0)]);
    for dy in [1.5, 2.0, 3.0, 5.0, 8.0] {
        let p = DVec2::new(250.3, 250.0 + dy);
        let (mesh, model) = mesh_and_model(&s, p);
        assert!(
            pixel_diff(mesh, model) <= 3.0,
            "{dy} px from the centre line: mesh {mesh:?}, brush model {model:?}"
        );
    }
}

#[test]
fn one_slanted_soft_line_meets_the_targets() {
    let s = soft_stroke(40.0, 0.5, &[(100.0, 250.0), (400.0, 300.0)]);
    let canvas = paint_all(std::slice::from_ref(&s));
    let r = measure(
        "soft-line",
        &canvas,
        &[s],
        &view_at(DVec2::splat(SIZE / 2.0), 1.0),
    );
    assert_targets("one soft line", &r);
}

#[test]
fn a_soft_loop_dips_inside_its_opaque_core() {
    // A closed triangle of side 60: its inradius (17.3 px) is more than the opaque core's radius
    // (9 px) and less than the brush radius (30 px), so the core has a hole in the middle where
    // the brush model's coverage falls to (30 - 17.3) / (30 - 9) = 0.6.
    let s = soft_stroke(
        30.0,
        0.3,
        &[
            (200.0, 200.0),
            (260.0, 200.0),
            (230.0, 200.0 + 60.0 * 0.75f64.sqrt()),
            (200.0, 200.0),
        ],
    );
    let centre = DVec2::new(230.0, 200.0 + 60.0 * 0.75f64.sqrt() / 3.0);
    assert!(
        (s.coverage(centre) - 0.6).abs() < 0.01,
        "{}",
        s.coverage(centre)
    );
    let (mesh, model) = mesh_and_model(&s, centre);
    // The falloff refinement bounds the error at triangle centroids to 3/255; at the dip's exact
    // minimum, between refined points, it may reach a little more. A core filled flat would be
    // off by about 100/255 here.
    assert!(
        pixel_diff(mesh, model) <= 5.0,
        "mesh {mesh:?}, brush model {model:?}"
    );
}

/// Simplification leaves long triangles, and a stroke at zoom 10^12 over them once coloured a
/// wedge outside itself (up to 62/255): a sliver's centroid along its contour, rounded across
/// it, made an old point off the stroke look covered. Painted with simplification and without,
/// the deep hard painting renders the same at 10^12 but for sub-pixel shifts of edges.
#[test]
fn a_deep_stroke_over_simplified_geometry_colours_only_itself() {
    let strokes = deep_painting(0.0);
    let view = view_at(DVec2::new(250.0, 250.0), 1e12);
    let blank = Canvas::blank(SIZE, SIZE, Rgba::WHITE).unwrap();
    let (mut on, mut off) = (blank.clone(), blank.with_simplification(false));
    for s in &strokes {
        on = on.paint(s).unwrap();
        off = off.paint(s).unwrap();
    }
    assert!(on.stats().triangles < off.stats().triangles);
    let opts = RenderOptions::default();
    let a = render(on.triangulation().triangles(), &view, &opts);
    let b = render(off.triangulation().triangles(), &view, &opts);
    let far_off = (0..view.height)
        .flat_map(|y| (0..view.width).map(move |x| (x, y)))
        .filter(|&(x, y)| pixel_diff(a.get(x, y), b.get(x, y)) > 16.0)
        .count();
    assert_eq!(far_off, 0, "pixels more than 16/255 apart");
}
