//! An independent raster of the brush model: no mesh, no vectorizer, just [`Stroke::coverage`]
//! evaluated at every supersample and composited in order. The mesh renderer's output is
//! compared against it ([`super::fidelity`]).
//!
//! Same sample positions and pixel mapping as [`super::cpu::render`]: sample `(i, j)` of pixel
//! `(x, y)` is the screen point `(x + (i + 0.5) / n, y + (j + 0.5) / n)`, mapped to the canvas by
//! [`View::to_canvas`]. For speed, each 16 x 16 pixel tile only looks at the strokes whose bounds
//! reach it, and of those only at the runs of segments that can reach it; the runs are strokes of
//! their own with the same brush and view, so the maximum of their coverages is exactly the
//! whole stroke's coverage in the tile.

use std::borrow::Cow;

use glam::DVec2;

use super::cpu::{effective_samples_per_axis, sample_offsets};
use super::image::Image;
use crate::color::Rgba;
use crate::stroke::{Stroke, View};

/// Tile size in pixels for culling.
const TILE: u32 = 16;

/// Paints `strokes` in order over a canvas of `canvas_size` (the rectangle `[0,w] x [0,h]`)
/// filled with `background`, by evaluating [`Stroke::coverage`] directly at each supersample
/// (sample colour = `brush.color.with_coverage(coverage).over(previous)`). Outside the canvas
/// rectangle the sample is transparent (the default [`super::cpu::RenderOptions::outside`]).
/// The canvas is taken half-open, `[0, w) x [0, h)`, the same tie rule the mesh renderer
/// applies to the canvas border. Same supersampling pattern and pixel mapping as `cpu::render`.
pub fn reference_image(
    canvas_size: DVec2,
    background: Rgba,
    strokes: &[Stroke],
    view: &View,
    samples_per_axis: u32,
) -> Image {
    reference_image_with_outside(
        canvas_size,
        background,
        Rgba::TRANSPARENT,
        strokes,
        view,
        samples_per_axis,
    )
}

/// [`reference_image`] with the samples outside the canvas rectangle set to `outside` (to match
/// a mesh rendering with that [`super::cpu::RenderOptions::outside`]).
pub fn reference_image_with_outside(
    canvas_size: DVec2,
    background: Rgba,
    outside: Rgba,
    strokes: &[Stroke],
    view: &View,
    samples_per_axis: u32,
) -> Image {
    let n = effective_samples_per_axis(samples_per_axis);
    let offsets = sample_offsets(n);
    let total = (n * n) as f64;
    let mut img = Image::new(view.width, view.height);
    let w = view.width as usize;
    super::par_row_chunks(&mut img.pixels, w, 0, TILE as usize, |ty0, chunk| {
        let rows = (chunk.len() / w) as u32;
        for tx0 in (0..view.width).step_by(TILE as usize) {
            let tx1 = (tx0 + TILE).min(view.width);
            let (lo, hi) = tile_rect(view, tx0, ty0, tx1, ty0 + rows, 0.0);
            let parts = tile_strokes(strokes.iter(), lo, hi, 0.0);
            for py in ty0..ty0 + rows {
                for px in tx0..tx1 {
                    let mut sum = [0.0f64; 4];
                    for &oy in &offsets {
                        for &ox in &offsets {
                            let s = DVec2::new(px as f64 + ox, py as f64 + oy);
                            let c = sample_color(
                                view.to_canvas(s),
                                canvas_size,
                                background,
                                outside,
                                &parts,
                            );
                            for (a, v) in sum.iter_mut().zip(c.premultiplied()) {
                                *a += v as f64;
                            }
                        }
                    }
                    let c = Rgba::from_premultiplied(sum.map(|v| (v / total) as f32));
                    chunk[((py - ty0) * view.width + px) as usize] = c.to_rgba8();
                }
            }
        }
    });
    img
}

/// For each pixel of the view (row-major): true when the pixel centre is within `px` screen
/// pixels of a hard edge of the painting: the outline of a hard stroke
/// (`|stroke.field(p, 1.0)| * zoom < px`; a soft brush of hardness 1 counts as hard) or the
/// canvas border.
pub fn near_hard_edge_mask(
    canvas_size: DVec2,
    strokes: &[Stroke],
    view: &View,
    px: f64,
) -> Vec<bool> {
    let mut mask = vec![false; view.width as usize * view.height as usize];
    let w = view.width as usize;
    let hard: Vec<&Stroke> = strokes.iter().filter(|s| s.hardness() >= 1.0).collect();
    let b0 = view.to_screen(DVec2::ZERO);
    let b1 = view.to_screen(canvas_size);
    let (blo, bhi) = (b0.min(b1), b0.max(b1));
    let reach = px.max(0.0) / view.zoom;
    super::par_row_chunks(&mut mask, w, 0, TILE as usize, |ty0, chunk| {
        let rows = (chunk.len() / w) as u32;
        for tx0 in (0..view.width).step_by(TILE as usize) {
            let tx1 = (tx0 + TILE).min(view.width);
            let (lo, hi) = tile_rect(view, tx0, ty0, tx1, ty0 + rows, reach);
            let parts = tile_strokes(hard.iter().copied(), lo, hi, reach);
            for py in ty0..ty0 + rows {
                for x in tx0..tx1 {
                    let s = DVec2::new(x as f64 + 0.5, py as f64 + 0.5);
                    let near = rect_border_distance(s, blo, bhi) < px
                        || parts.iter().any(|(_, parts)| {
                            let p = view.to_canvas(s);
                            let f = parts
                                .iter()
                                .map(|s| s.field(p, 1.0))
                                .fold(f64::NEG_INFINITY, f64::max);
                            f.abs() * view.zoom < px
                        });
                    chunk[((py - ty0) * view.width + x) as usize] = near;
                }
            }
        }
    });
    mask
}

/// Colour of one supersample at canvas point `p`.
fn sample_color(
    p: DVec2,
    canvas_size: DVec2,
    background: Rgba,
    outside: Rgba,
    parts: &[(&Stroke, Vec<Cow<'_, Stroke>>)],
) -> Rgba {
    if !(p.x >= 0.0 && p.x < canvas_size.x && p.y >= 0.0 && p.y < canvas_size.y) {
        return outside;
    }
    let mut c = background;
    for (stroke, parts) in parts {
        let cov = parts.iter().map(|s| s.coverage(p)).fold(0.0, f64::max);
        if cov > 0.0 {
            c = stroke.brush.color.with_coverage(cov as f32).over(c);
        }
    }
    c
}

/// The canvas rectangle covered by pixels `[x0, x1) x [y0, y1)`, widened by one pixel plus
/// `margin` canvas units (and a little for rounding).
fn tile_rect(view: &View, x0: u32, y0: u32, x1: u32, y1: u32, margin: f64) -> (DVec2, DVec2) {
    let a = view.to_canvas(DVec2::new(x0 as f64, y0 as f64));
    let b = view.to_canvas(DVec2::new(x1 as f64, y1 as f64));
    let (lo, hi) = (a.min(b), a.max(b));
    let m = margin + 1.0 / view.zoom + 1e-14 * lo.abs().max(hi.abs()).max_element();
    (lo - m, hi + m)
}

/// For each stroke (in order) that can reach `[lo, hi]` within `reach`: the stroke and its
/// relevant runs of segments as strokes of their own.
fn tile_strokes<'a>(
    strokes: impl Iterator<Item = &'a Stroke>,
    lo: DVec2,
    hi: DVec2,
    reach: f64,
) -> Vec<(&'a Stroke, Vec<Cow<'a, Stroke>>)> {
    strokes
        .filter_map(|s| {
            let parts = clip_stroke(s, lo, hi, reach);
            (!parts.is_empty()).then_some((s, parts))
        })
        .collect()
}

/// The parts of `stroke` whose segments (with their radius plus `reach`) can touch the
/// rectangle `[lo, hi]`: maximal runs of consecutive such segments, each as a stroke with the
/// same brush and view. Segments left out are farther than their radius plus `reach` from
/// every point of the rectangle, so there they add no coverage and `field` below `-reach`.
fn clip_stroke<'a>(stroke: &'a Stroke, lo: DVec2, hi: DVec2, reach: f64) -> Vec<Cow<'a, Stroke>> {
    let touches = |a: DVec2, b: DVec2, r: f64| {
        let r = r + reach;
        (a.min(b) - r).cmple(hi).all() && (a.max(b) + r).cmpge(lo).all()
    };
    let (blo, bhi) = stroke.bounds();
    let n = stroke.samples.len();
    if n == 0 || !touches(blo, bhi, 0.0) {
        return Vec::new();
    }
    if n == 1 {
        return vec![Cow::Borrowed(stroke)];
    }
    let mut runs = Vec::new();
    let mut start = None;
    for i in 0..n - 1 {
        let r = stroke.sample_radius(i).max(stroke.sample_radius(i + 1));
        let relevant = touches(stroke.samples[i].pos, stroke.samples[i + 1].pos, r);
        match (relevant, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                runs.push(s..=i);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        runs.push(s..=n - 1);
    }
    if runs.len() == 1 && runs[0] == (0..=n - 1) {
        return vec![Cow::Borrowed(stroke)];
    }
    runs.into_iter()
        .map(|r| {
            Cow::Owned(Stroke {
                brush: stroke.brush,
                view: stroke.view,
                samples: stroke.samples[r].to_vec(),
            })
        })
        .collect()
}

/// Distance from `s` to the border (the outline, not the area) of the rectangle `[lo, hi]`.
fn rect_border_distance(s: DVec2, lo: DVec2, hi: DVec2) -> f64 {
    if s.cmpge(lo).all() && s.cmple(hi).all() {
        (s - lo).min(hi - s).min_element()
    } else {
        (lo - s).max(s - hi).max(DVec2::ZERO).length()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::RenderTri;
    use crate::render::cpu::{RenderOptions, render};
    use crate::render::fidelity::compare;
    use crate::stroke::{Brush, BrushKind, Sample};

    fn view(w: u32, h: u32) -> View {
        View {
            center: DVec2::new(w as f64 / 2.0, h as f64 / 2.0),
            zoom: 1.0,
            width: w,
            height: h,
        }
    }

    fn dot(kind: BrushKind, radius: f64, at: DVec2, color: Rgba) -> Stroke {
        Stroke {
            brush: Brush {
                kind,
                radius,
                color,
            },
            view: view(100, 100),
            samples: vec![Sample::new(at.x, at.y)],
        }
    }

    const RED: Rgba = Rgba([1.0, 0.0, 0.0, 1.0]);

    #[test]
    fn hard_dot_has_brush_colour_inside_and_background_outside() {
        let size = DVec2::new(100.0, 100.0);
        let s = dot(BrushKind::Hard, 10.0, DVec2::new(50.0, 50.0), RED);
        let img = reference_image(
            size,
            Rgba::WHITE,
            std::slice::from_ref(&s),
            &view(100, 100),
            2,
        );
        assert_eq!(img.get(50, 50), [255, 0, 0, 255]);
        assert_eq!(img.get(45, 53), [255, 0, 0, 255]);
        assert_eq!(img.get(5, 5), [255; 4]);
        assert_eq!(img.get(50, 62), [255; 4]);
        // An edge pixel is a blend.
        let e = img.get(57, 56); // three of its four samples inside
        assert!(e[1] > 0 && e[1] < 255, "{e:?}");
        // Outside the canvas: transparent.
        let shifted = View {
            center: DVec2::new(0.0, 50.0),
            ..view(100, 100)
        };
        let img = reference_image(size, Rgba::WHITE, &[s], &shifted, 2);
        assert_eq!(img.get(10, 50), [0; 4]);
        assert_eq!(img.get(60, 50), [255; 4]);
        let black = Rgba::BLACK;
        let img = reference_image_with_outside(size, Rgba::WHITE, black, &[], &shifted, 2);
        assert_eq!(img.get(10, 50), [0, 0, 0, 255]);
    }

    #[test]
    fn soft_dot_ramps_and_strokes_composite_in_order() {
        let size = DVec2::new(100.0, 100.0);
        let soft = dot(
            BrushKind::Soft { hardness: 0.5 },
            20.0,
            DVec2::new(50.5, 50.5),
            RED,
        );
        let img = reference_image(
            size,
            Rgba::TRANSPARENT,
            std::slice::from_ref(&soft),
            &view(100, 100),
            1,
        );
        assert_eq!(img.get(50, 50), [255, 0, 0, 255]);
        // Pixel centre at distance 15 from the centre: half coverage.
        assert_eq!(img.get(65, 50), [255, 0, 0, 128]);
        assert_eq!(img.get(80, 49), [0; 4]);
        let blue = dot(
            BrushKind::Hard,
            5.0,
            DVec2::new(50.0, 50.0),
            Rgba::new(0.0, 0.0, 1.0, 0.5),
        );
        let img = reference_image(size, Rgba::WHITE, &[soft, blue], &view(100, 100), 1);
        assert_eq!(
            img.get(50, 50),
            Rgba::new(0.0, 0.0, 1.0, 0.5).over(RED).to_rgba8()
        );
    }

    #[test]
    fn long_strokes_are_clipped_per_tile_without_changing_coverage() {
        // A zig-zag polyline with pressure crossing many tiles; per-tile clipping must give the
        // same samples as evaluating the whole stroke.
        let samples: Vec<Sample> = (0..60)
            .map(|i| {
                Sample::with_pressure(
                    3.0 + i as f64 * 1.6,
                    50.0 + 30.0 * ((i as f64) * 0.7).sin(),
                    0.3 + 0.7 * ((i % 7) as f64 / 6.0),
                )
            })
            .collect();
        let s = Stroke {
            brush: Brush {
                kind: BrushKind::Soft { hardness: 0.3 },
                radius: 6.0,
                color: RED,
            },
            view: view(100, 100),
            samples,
        };
        let v = View {
            center: DVec2::new(48.0, 52.0),
            zoom: 1.7,
            width: 90,
            height: 80,
        };
        let img = reference_image(
            DVec2::new(100.0, 100.0),
            Rgba::WHITE,
            std::slice::from_ref(&s),
            &v,
            2,
        );
        let offsets = sample_offsets(2);
        for (y, x) in [
            (10u32, 10u32),
            (40, 45),
            (33, 70),
            (60, 20),
            (79, 89),
            (0, 0),
            (41, 12),
        ] {
            let mut sum = [0.0f64; 4];
            for &oy in &offsets {
                for &ox in &offsets {
                    let p = v.to_canvas(DVec2::new(x as f64 + ox, y as f64 + oy));
                    let c = RED.with_coverage(s.coverage(p) as f32).over(Rgba::WHITE);
                    for (a, b) in sum.iter_mut().zip(c.premultiplied()) {
                        *a += b as f64 / 4.0;
                    }
                }
            }
            assert_eq!(
                img.get(x, y),
                Rgba::from_premultiplied(sum.map(|v| v as f32)).to_rgba8(),
                "pixel ({x}, {y})"
            );
        }
    }

    #[test]
    fn edge_mask_marks_hard_outlines_and_the_canvas_border() {
        let size = DVec2::new(100.0, 100.0);
        let hard = dot(BrushKind::Hard, 10.0, DVec2::new(50.0, 50.0), RED);
        let soft = dot(
            BrushKind::Soft { hardness: 0.2 },
            10.0,
            DVec2::new(20.0, 20.0),
            RED,
        );
        let m = near_hard_edge_mask(size, &[hard, soft], &view(100, 100), 1.0);
        let at = |x: usize, y: usize| m[y * 100 + x];
        assert!(at(59, 50)); // centre (59.5, 50.5) is 9.51 px from the dot's centre
        assert!(at(40, 49));
        assert!(!at(50, 50));
        assert!(!at(56, 50));
        assert!(!at(75, 75));
        assert!(!at(29, 20)); // soft outline: no hard edge
        assert!(at(0, 50) && at(99, 30) && at(40, 0));
        assert!(!at(1, 50));
        let wide = near_hard_edge_mask(
            size,
            &[dot(BrushKind::Hard, 10.0, DVec2::new(50.0, 50.0), RED)],
            &view(100, 100),
            3.0,
        );
        assert!(wide[50 * 100 + 57] && !wide[50 * 100 + 56]);
    }

    /// The mesh renderer and the reference agree on the pixel mapping and sample pattern: the
    /// bare canvas gives identical images, and a finely tessellated hard dot matches away from
    /// its outline.
    #[test]
    fn mesh_render_of_a_tessellated_dot_matches_the_reference() {
        let size = DVec2::new(100.0, 100.0);
        let (c, r) = (DVec2::new(50.0, 50.0), 30.0);
        let m = 256;
        let ring: Vec<DVec2> = (0..m)
            .map(|j| c + DVec2::from_angle(std::f64::consts::TAU * j as f64 / m as f64) * r)
            .collect();
        let corners = [
            DVec2::new(100.0, 100.0),
            DVec2::new(0.0, 100.0),
            DVec2::new(0.0, 0.0),
            DVec2::new(100.0, 0.0),
        ];
        let mut tris = Vec::new();
        for j in 0..m {
            let k = (j + 1) % m;
            tris.push(RenderTri::flat([c, ring[j], ring[k]], RED));
            tris.push(RenderTri::flat(
                [corners[j / (m / 4)], ring[j], ring[k]],
                Rgba::WHITE,
            ));
        }
        for q in 0..4 {
            tris.push(RenderTri::flat(
                [
                    corners[q],
                    corners[(q + 1) % 4],
                    ring[((q + 1) * m / 4) % m],
                ],
                Rgba::WHITE,
            ));
        }
        let v = View {
            center: DVec2::new(47.3, 51.9),
            zoom: 1.37,
            width: 150,
            height: 140,
        };
        let mut s = dot(BrushKind::Hard, r, c, RED);
        s.view.zoom = 1.0;
        let reference = reference_image(size, Rgba::WHITE, std::slice::from_ref(&s), &v, 4);
        let mesh = render(&tris, &v, &RenderOptions::default());
        let mask = near_hard_edge_mask(size, &[s], &v, 1.5);
        let report = compare(&mesh, &reference, &mask);
        assert_eq!(report.far_within_3, 1.0, "{report:?}");
        assert_eq!(report.max_far, 0.0, "{report:?}");
        assert!(report.pixels_far_from_edges > 15000, "{report:?}");
        // Even on the outline, the 256-gon is within 0.003 px of the circle.
        let worst = mesh
            .pixels
            .iter()
            .zip(&reference.pixels)
            .map(|(&a, &b)| crate::render::fidelity::pixel_diff(a, b))
            .fold(0.0, f64::max);
        assert!(worst <= 20.0, "{worst}");
        // The bare canvas: identical, border pixels included.
        let reference = reference_image(size, Rgba::WHITE, &[], &v, 4);
        let bare = [
            RenderTri::flat([corners[2], corners[3], corners[0]], Rgba::WHITE),
            RenderTri::flat([corners[2], corners[0], corners[1]], Rgba::WHITE),
        ];
        assert_eq!(render(&bare, &v, &RenderOptions::default()), reference);
    }
}
