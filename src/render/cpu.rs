//! The CPU reference renderer of a triangle mesh (paper 3.4).
//!
//! Every triangle is transformed to the view's pixel coordinates first ([`View::to_screen`],
//! relative to the view centre, so zoom 10^12 loses nothing) and everything after happens in
//! that pixel space in f64:
//!
//! * coverage by stratified supersampling: `n x n` samples per pixel at
//!   `(x + (i + 0.5) / n, y + (j + 0.5) / n)`, averaged in premultiplied space;
//! * inside tests are exact orientation tests on the f64 pixel coordinates
//!   (`render::exact`); a sample exactly on an edge belongs to the triangle on the side the
//!   sample would fall if moved by an infinitesimal `(e, e^2)`. So in a tiling every sample is
//!   counted by exactly one triangle: shared edges show no seam and no double coverage;
//! * each triangle is rasterized only over its pixel bounding box clipped to the window, row by
//!   row over a conservative span; pixels fully inside are shaded once at their centre, the rest
//!   sample by sample;
//! * colours are interpolated barycentrically in premultiplied space; since that is affine, the
//!   sum over the covered samples of a pixel is the count times the colour at their centroid.
//!
//! Pixels (or parts of pixels) outside every triangle show [`RenderOptions::outside`]. The
//! optional [`Wireframe`] is drawn over the result with 1 px anti-aliased lines.

use glam::DVec2;

use super::RenderTri;
use super::exact::{CCW_ERRBOUND_A, orient2d_exact, orient2d_sign};
use super::image::Image;
use crate::color::Rgba;
use crate::stroke::{View, distance_to_segment};

/// Default supersampling: 4 x 4 samples per pixel.
pub const DEFAULT_SAMPLES_PER_AXIS: u32 = 4;
/// Largest supersampling accepted; larger requests are clamped to it (and 0 to 1).
pub const MAX_SAMPLES_PER_AXIS: u32 = 16;
/// Wireframe colour of triangle edges: thin grey-red.
pub const TRIANGLE_EDGE_COLOR: Rgba = Rgba([0.80, 0.40, 0.40, 0.75]);
/// Wireframe colour of boundary edges: blue.
pub const BOUNDARY_EDGE_COLOR: Rgba = Rgba([0.10, 0.30, 1.00, 1.00]);
/// Wireframe colour of points: dark.
pub const POINT_COLOR: Rgba = Rgba([0.08, 0.08, 0.10, 1.00]);
/// Radius of a wireframe point in pixels.
pub const POINT_RADIUS_PX: f64 = 1.5;

/// Pixel coordinates beyond this magnitude are treated as unusable and the triangle skipped
/// (keeps every product in the exact predicates far from overflow).
const COORD_LIMIT: f64 = 1e60;
/// Rows rendered per work item.
const CHUNK_ROWS: usize = 16;

/// Overlay for the paper's figures, in canvas units.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Wireframe {
    /// Triangle edges, drawn thin grey-red.
    pub triangle_edges: Vec<[DVec2; 2]>,
    /// Boundary (constrained) edges, drawn blue over the triangle edges.
    pub boundary_edges: Vec<[DVec2; 2]>,
    /// Mesh points, drawn as small dark dots on top.
    pub points: Vec<DVec2>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Supersampling: `samples_per_axis^2` samples per pixel (clamped to 1..=16).
    pub samples_per_axis: u32,
    /// Optional wireframe overlay.
    pub wireframe: Option<Wireframe>,
    /// Colour where no triangle covers the window.
    pub outside: Rgba,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            samples_per_axis: DEFAULT_SAMPLES_PER_AXIS,
            wireframe: None,
            outside: Rgba::TRANSPARENT,
        }
    }
}

/// The supersampling actually used for a requested `samples_per_axis`.
pub fn effective_samples_per_axis(requested: u32) -> u32 {
    requested.clamp(1, MAX_SAMPLES_PER_AXIS)
}

/// Sample offsets within a pixel along one axis: `(i + 0.5) / n`. Shared with the reference
/// raster so both use exactly the same sample positions.
pub(crate) fn sample_offsets(n: u32) -> Vec<f64> {
    (0..n).map(|i| (i as f64 + 0.5) / n as f64).collect()
}

/// Renders `tris` as seen through `view` (the window is view.width x view.height pixels).
pub fn render(tris: &[RenderTri], view: &View, opts: &RenderOptions) -> Image {
    render_rows(tris, view, opts, 0, view.height)
}

/// Renders only the rows `[y0, y0 + rows)` of that image (for tiled / streamed output). Rows
/// past the window's height are left out, so the result may have fewer rows. Stacking the
/// results of consecutive calls gives exactly [`render`]'s image.
pub fn render_rows(
    tris: &[RenderTri],
    view: &View,
    opts: &RenderOptions,
    y0: u32,
    rows: u32,
) -> Image {
    let width = view.width;
    let y_end = y0.saturating_add(rows).min(view.height);
    let y0 = y0.min(y_end);
    let mut out = Image::new(width, y_end - y0);
    if out.pixels.is_empty() {
        return out;
    }
    let n = effective_samples_per_axis(opts.samples_per_axis);
    let offsets = sample_offsets(n);
    let prepared = prepare(tris, view, y0, y_end);
    let wire = opts.wireframe.as_ref().map(|w| WireGeometry::new(w, view));
    let outside = opts.outside.premultiplied();
    let w = width as usize;
    super::par_row_chunks(&mut out.pixels, w, y0, CHUNK_ROWS, |cy0, chunk| {
        let rows = chunk.len() / w;
        let mut acc = vec![[0.0f64; 4]; chunk.len()];
        let mut cnt = vec![0u32; chunk.len()];
        let band = Band {
            width: w,
            y0: cy0 as i64,
            rows,
        };
        for t in &prepared {
            t.rasterize(&band, &offsets, &mut acc, &mut cnt);
        }
        let total = (n * n) as f64;
        let mut color: Vec<Rgba> = acc
            .iter()
            .zip(&cnt)
            .map(|(a, &c)| {
                let rest = (total - c as f64).max(0.0);
                Rgba::from_premultiplied(std::array::from_fn(|i| {
                    ((a[i] + rest * outside[i] as f64) / total) as f32
                }))
            })
            .collect();
        if let Some(wire) = &wire {
            wire.draw(&band, &mut color);
        }
        for (px, c) in chunk.iter_mut().zip(&color) {
            *px = c.to_rgba8();
        }
    });
    out
}

/// Rows `[y0, y0 + rows)` of a window `width` pixels wide.
struct Band {
    width: usize,
    y0: i64,
    rows: usize,
}

/// One directed triangle edge `a -> b`; the triangle's interior is on its left (positive
/// orientation).
#[derive(Clone, Copy, Debug)]
struct Edge {
    a: DVec2,
    b: DVec2,
    dx: f64,
    dy: f64,
    /// Half the variation of the edge function across a pixel: `(|dx| + |dy|) / 2`.
    r: f64,
    /// Whether a sample exactly on this edge is inside: the tie rule, as if the sample were
    /// moved by an infinitesimal `(e, e^2)`; of the two triangles sharing an edge exactly one
    /// owns it.
    owned: bool,
}

impl Edge {
    fn new(a: DVec2, b: DVec2) -> Edge {
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        Edge {
            a,
            b,
            dx,
            dy,
            r: 0.5 * (dx.abs() + dy.abs()),
            owned: dy < 0.0 || (dy == 0.0 && dx > 0.0),
        }
    }

    /// Exact inside test of the sample `(x, y)`, given `t1 = dx * (y - a.y)`.
    #[inline]
    fn contains(&self, t1: f64, x: f64, y: f64) -> bool {
        let t2 = self.dy * (x - self.a.x);
        let det = t1 - t2;
        let bound = CCW_ERRBOUND_A * (t1.abs() + t2.abs());
        if det > bound {
            true
        } else if det < -bound {
            false
        } else {
            match orient2d_exact(self.a, self.b, DVec2::new(x, y)) {
                0 => self.owned,
                s => s > 0,
            }
        }
    }
}

/// A triangle in pixel coordinates, positively oriented, with premultiplied corner colours.
struct ScreenTri {
    v: [DVec2; 3],
    e: [Edge; 3],
    c: [[f64; 4]; 3],
    flat: bool,
    /// Pixel bounding box clipped to the window (and the requested rows), half-open.
    x0: i64,
    x1: i64,
    y0: i64,
    y1: i64,
}

/// Transforms, culls and orients the triangles that can touch rows `[y0, y1)` of the window.
fn prepare(tris: &[RenderTri], view: &View, y0: u32, y1: u32) -> Vec<ScreenTri> {
    let w = view.width as f64;
    let mut out = Vec::new();
    for t in tris {
        let mut v = t.p.map(|p| view.to_screen(p));
        let mut c = t.c.map(|c| c.premultiplied().map(f64::from));
        // Also rejects NaN.
        if !v
            .iter()
            .all(|p| p.x.abs() < COORD_LIMIT && p.y.abs() < COORD_LIMIT)
        {
            continue;
        }
        let lo = v[0].min(v[1]).min(v[2]);
        let hi = v[0].max(v[1]).max(v[2]);
        if hi.x < 0.0 || lo.x > w || hi.y < y0 as f64 || lo.y > y1 as f64 {
            continue;
        }
        let x0 = lo.x.floor().max(0.0) as i64;
        let x1 = hi.x.ceil().min(w) as i64;
        let ty0 = lo.y.floor().max(y0 as f64) as i64;
        let ty1 = hi.y.ceil().min(y1 as f64) as i64;
        if x0 >= x1 || ty0 >= ty1 {
            continue;
        }
        match orient2d_sign(v[0], v[1], v[2]) {
            0 => continue,
            s if s < 0 => {
                v.swap(1, 2);
                c.swap(1, 2);
            }
            _ => {}
        }
        let e = [
            Edge::new(v[0], v[1]),
            Edge::new(v[1], v[2]),
            Edge::new(v[2], v[0]),
        ];
        let flat = c[0] == c[1] && c[1] == c[2];
        out.push(ScreenTri {
            v,
            e,
            c,
            flat,
            x0,
            x1,
            y0: ty0,
            y1: ty1,
        });
    }
    out
}

impl ScreenTri {
    /// Adds this triangle's covered samples of `band` to `acc` (premultiplied colour times
    /// sample count) and `cnt` (sample count).
    fn rasterize(&self, band: &Band, offsets: &[f64], acc: &mut [[f64; 4]], cnt: &mut [u32]) {
        let ty0 = self.y0.max(band.y0);
        let ty1 = self.y1.min(band.y0 + band.rows as i64);
        let n = offsets.len() as u32;
        let full = n * n;
        for py in ty0..ty1 {
            let (sx0, sx1) = self.row_span(py as f64, py as f64 + 1.0);
            if sx0 >= sx1 {
                continue;
            }
            let yc = py as f64 + 0.5;
            let t1c = self.e.map(|e| e.dx * (yc - e.a.y));
            let row = (py - band.y0) as usize * band.width;
            for px in sx0..sx1 {
                let xc = px as f64 + 0.5;
                // Classify the pixel: every sample strictly inside, strictly outside, or mixed.
                let mut inside = true;
                let mut outside = false;
                for (e, &t1) in self.e.iter().zip(&t1c) {
                    let t2 = e.dy * (xc - e.a.x);
                    let ec = t1 - t2;
                    let slack = 1e-15 * (t1.abs() + t2.abs() + e.r);
                    if ec + e.r < -slack {
                        outside = true;
                        break;
                    }
                    if ec - e.r <= slack {
                        inside = false;
                    }
                }
                if outside {
                    continue;
                }
                let (k, centroid) = if inside {
                    (full, DVec2::new(xc, yc))
                } else {
                    self.sample_pixel(px as f64, py as f64, offsets)
                };
                if k == 0 {
                    continue;
                }
                let col = if self.flat {
                    self.c[0]
                } else {
                    self.color_at(centroid)
                };
                let i = row + px as usize;
                let kf = k as f64;
                for (a, c) in acc[i].iter_mut().zip(col) {
                    *a += kf * c;
                }
                cnt[i] += k;
            }
        }
    }

    /// Counts the samples of pixel `(px, py)` inside the triangle; returns the count and their
    /// centroid.
    fn sample_pixel(&self, px: f64, py: f64, offsets: &[f64]) -> (u32, DVec2) {
        let mut k = 0;
        let mut sum = DVec2::ZERO;
        for &oy in offsets {
            let sy = py + oy;
            let t1 = self.e.map(|e| e.dx * (sy - e.a.y));
            for &ox in offsets {
                let sx = px + ox;
                if self.e[0].contains(t1[0], sx, sy)
                    && self.e[1].contains(t1[1], sx, sy)
                    && self.e[2].contains(t1[2], sx, sy)
                {
                    k += 1;
                    sum += DVec2::new(sx, sy);
                }
            }
        }
        (k, if k > 0 { sum / k as f64 } else { sum })
    }

    /// A conservative half-open range of pixel columns of row `[ylo, yhi]` that may hold
    /// covered samples.
    fn row_span(&self, ylo: f64, yhi: f64) -> (i64, i64) {
        let mut lo = self.x0 as f64;
        let mut hi = self.x1 as f64;
        for e in &self.e {
            if e.dy == 0.0 {
                continue;
            }
            // x of the edge line at the row's top and bottom; NaN and infinities fall out of
            // min / max (which ignore NaN) or make the bound vacuous.
            let s = e.dx / e.dy;
            let (ta, tb) = (s * (ylo - e.a.y), s * (yhi - e.a.y));
            let (xa, xb) = (e.a.x + ta, e.a.x + tb);
            let margin = 1.0 + 1e-12 * (e.a.x.abs() + ta.abs() + tb.abs());
            if e.dy > 0.0 {
                hi = hi.min(xa.max(xb) + margin);
            } else {
                lo = lo.max(xa.min(xb) - margin);
            }
        }
        let lo = lo.floor().max(self.x0 as f64) as i64;
        let hi = hi.ceil().min(self.x1 as f64) as i64;
        (lo, hi)
    }

    /// Premultiplied colour at pixel point `q` (barycentric interpolation).
    fn color_at(&self, q: DVec2) -> [f64; 4] {
        let orient =
            |a: DVec2, b: DVec2| ((b.x - a.x) * (q.y - a.y) - (b.y - a.y) * (q.x - a.x)).max(0.0);
        let w = [
            orient(self.v[1], self.v[2]),
            orient(self.v[2], self.v[0]),
            orient(self.v[0], self.v[1]),
        ];
        let s = w[0] + w[1] + w[2];
        let w = if s > 0.0 && s.is_finite() {
            w.map(|x| x / s)
        } else {
            [1.0 / 3.0; 3]
        };
        std::array::from_fn(|i| w[0] * self.c[0][i] + w[1] * self.c[1][i] + w[2] * self.c[2][i])
    }
}

/// Wireframe overlay in pixel coordinates, clipped to a margin around the window.
struct WireGeometry {
    lines: Vec<(DVec2, DVec2, Rgba)>,
    points: Vec<DVec2>,
}

impl WireGeometry {
    fn new(w: &Wireframe, view: &View) -> WireGeometry {
        let lo = DVec2::splat(-4.0);
        let hi = DVec2::new(view.width as f64, view.height as f64) + 4.0;
        let edges = |list: &[[DVec2; 2]], color: Rgba| -> Vec<(DVec2, DVec2, Rgba)> {
            list.iter()
                .filter_map(|&[a, b]| clip_segment(view.to_screen(a), view.to_screen(b), lo, hi))
                .map(|(a, b)| (a, b, color))
                .collect()
        };
        let mut lines = edges(&w.triangle_edges, TRIANGLE_EDGE_COLOR);
        lines.extend(edges(&w.boundary_edges, BOUNDARY_EDGE_COLOR));
        let points = w
            .points
            .iter()
            .map(|&p| view.to_screen(p))
            .filter(|p| p.cmpge(lo).all() && p.cmple(hi).all())
            .collect();
        WireGeometry { lines, points }
    }

    /// Composites the overlay over the straight-alpha colours of `band`.
    fn draw(&self, band: &Band, color: &mut [Rgba]) {
        let w = band.width as i64;
        let (by0, by1) = (band.y0, band.y0 + band.rows as i64);
        let mut plot = |px: i64, py: i64, cov: f64, c: Rgba| {
            if cov > 0.0 && (0..w).contains(&px) && (by0..by1).contains(&py) {
                let i = (py - by0) as usize * band.width + px as usize;
                color[i] = c.with_coverage(cov as f32).over(color[i]);
            }
        };
        for &(a, b, c) in &self.lines {
            // Pixel centres within 1 px of the segment: per row, the part of the segment within
            // 1 px vertically, widened by 1 px.
            let d = b - a;
            let py0 = ((a.y.min(b.y) - 1.5).floor() as i64).max(by0);
            let py1 = ((a.y.max(b.y) + 0.5).ceil() as i64).min(by1 - 1);
            for py in py0..=py1 {
                let yc = py as f64 + 0.5;
                let (t0, t1) = if d.y == 0.0 {
                    if (a.y - yc).abs() > 1.0 {
                        continue;
                    }
                    (0.0, 1.0)
                } else {
                    let (u, v) = ((yc - 1.0 - a.y) / d.y, (yc + 1.0 - a.y) / d.y);
                    (u.min(v).max(0.0), u.max(v).min(1.0))
                };
                if t0 > t1 {
                    continue;
                }
                let (xa, xb) = (a.x + d.x * t0, a.x + d.x * t1);
                let px0 = ((xa.min(xb) - 1.5).floor() as i64).max(0);
                let px1 = ((xa.max(xb) + 0.5).ceil() as i64).min(w - 1);
                for px in px0..=px1 {
                    let dist = distance_to_segment(DVec2::new(px as f64 + 0.5, yc), a, b);
                    plot(px, py, 1.0 - dist, c);
                }
            }
        }
        let r = POINT_RADIUS_PX;
        for &p in &self.points {
            let py0 = ((p.y - r - 1.0).floor() as i64).max(by0);
            let py1 = ((p.y + r + 1.0).ceil() as i64).min(by1 - 1);
            let px0 = ((p.x - r - 1.0).floor() as i64).max(0);
            let px1 = ((p.x + r + 1.0).ceil() as i64).min(w - 1);
            for py in py0..=py1 {
                for px in px0..=px1 {
                    let dist = (DVec2::new(px as f64 + 0.5, py as f64 + 0.5) - p).length();
                    plot(px, py, (r + 0.5 - dist).min(1.0), POINT_COLOR);
                }
            }
        }
    }
}

/// Liang-Barsky clip of the segment `a -> b` to the rectangle `[lo, hi]` (the GPU overlay
/// clips its lines the same way).
pub(crate) fn clip_segment(a: DVec2, b: DVec2, lo: DVec2, hi: DVec2) -> Option<(DVec2, DVec2)> {
    if !(a.is_finite() && b.is_finite()) {
        return None;
    }
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-d.x, a.x - lo.x),
        (d.x, hi.x - a.x),
        (-d.y, a.y - lo.y),
        (d.y, hi.y - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| {
        if t <= 0.0 {
            a
        } else if t >= 1.0 {
            b
        } else {
            a + d * t
        }
    };
    Some((at(t0), at(t1)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A view whose pixel coordinates equal canvas coordinates.
    fn identity_view(w: u32, h: u32) -> View {
        View {
            center: DVec2::new(w as f64 / 2.0, h as f64 / 2.0),
            zoom: 1.0,
            width: w,
            height: h,
        }
    }

    fn v(x: f64, y: f64) -> DVec2 {
        DVec2::new(x, y)
    }

    /// The quad with corners `p` (in order around it), split along p[0]-p[2], corner colours `c`.
    fn quad(p: [DVec2; 4], c: [Rgba; 4]) -> [RenderTri; 2] {
        [
            RenderTri {
                p: [p[0], p[1], p[2]],
                c: [c[0], c[1], c[2]],
            },
            RenderTri {
                p: [p[0], p[2], p[3]],
                c: [c[0], c[2], c[3]],
            },
        ]
    }

    fn rect(x0: f64, y0: f64, x1: f64, y1: f64, c: [Rgba; 4]) -> [RenderTri; 2] {
        quad([v(x0, y0), v(x1, y0), v(x1, y1), v(x0, y1)], c)
    }

    /// Sample counts per pixel of the whole window.
    fn coverage_counts(tris: &[RenderTri], view: &View, n: u32) -> Vec<u32> {
        let w = view.width as usize;
        let band = Band {
            width: w,
            y0: 0,
            rows: view.height as usize,
        };
        let mut acc = vec![[0.0; 4]; w * band.rows];
        let mut cnt = vec![0; w * band.rows];
        for t in prepare(tris, view, 0, view.height) {
            t.rasterize(&band, &sample_offsets(n), &mut acc, &mut cnt);
        }
        cnt
    }

    /// A jittered grid tiling of `[x0, x0 + cells * step]^2`, its outline straight; interior
    /// vertices sit exactly on sample positions or at arbitrary fractions, cells split along
    /// alternating diagonals. Colours vary per vertex when `gradient`.
    fn grid_mesh(x0: f64, cells: usize, step: f64, base: Rgba, gradient: bool) -> Vec<RenderTri> {
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let n = cells + 1;
        let mut pts = vec![DVec2::ZERO; n * n];
        let mut cols = vec![base; n * n];
        for j in 0..n {
            for i in 0..n {
                let mut p = v(x0 + i as f64 * step, x0 + j as f64 * step);
                if i > 0 && j > 0 && i < cells && j < cells {
                    let jit = |r: f64| match (r * 4.0) as u32 {
                        0 => 0.0,
                        1 => 0.125,
                        2 => 0.375 - 0.25,
                        _ => r - 0.5,
                    } * step
                        * 0.6;
                    p += v(jit(rnd()), jit(rnd()));
                }
                pts[j * n + i] = p;
                if gradient {
                    cols[j * n + i] = Rgba::new(
                        rnd() as f32,
                        rnd() as f32,
                        rnd() as f32,
                        0.3 + 0.7 * rnd() as f32,
                    );
                }
            }
        }
        let mut tris = Vec::new();
        for j in 0..cells {
            for i in 0..cells {
                let k = [
                    j * n + i,
                    j * n + i + 1,
                    (j + 1) * n + i + 1,
                    (j + 1) * n + i,
                ];
                let k = if (i + j) % 2 == 0 {
                    k
                } else {
                    [k[1], k[2], k[3], k[0]]
                };
                tris.extend(quad(k.map(|k| pts[k]), k.map(|k| cols[k])));
            }
        }
        tris
    }

    #[test]
    fn flat_square_is_exact_inside_transparent_outside_and_half_at_half_pixel() {
        let c = Rgba::new(0.2, 0.6, 0.4, 1.0);
        let view = identity_view(40, 30);
        let img = render(
            &rect(10.0, 10.0, 20.5, 20.0, [c; 4]),
            &view,
            &RenderOptions::default(),
        );
        let [r, g, b, _] = c.to_rgba8();
        for y in 0..30 {
            for x in 0..40 {
                let want = match (x, y) {
                    (10..20, 10..20) => c.to_rgba8(),
                    (20, 10..20) => [r, g, b, 128],
                    _ => [0, 0, 0, 0],
                };
                assert_eq!(img.get(x, y), want, "pixel ({x}, {y})");
            }
        }
    }

    #[test]
    fn outside_colour_fills_uncovered_samples() {
        let c = Rgba::new(0.0, 0.0, 1.0, 1.0);
        let opts = RenderOptions {
            outside: Rgba::WHITE,
            ..Default::default()
        };
        let img = render(
            &rect(10.0, 10.0, 20.5, 20.0, [c; 4]),
            &identity_view(40, 30),
            &opts,
        );
        assert_eq!(img.get(5, 5), [255; 4]);
        assert_eq!(img.get(15, 15), [0, 0, 255, 255]);
        assert_eq!(img.get(20, 15), [128, 128, 255, 255]);
    }

    #[test]
    fn shared_diagonal_has_no_seam_and_no_double_coverage() {
        // Translucent, so double coverage would show as extra alpha; the diagonals pass exactly
        // through sample positions.
        let c = Rgba::new(0.9, 0.3, 0.1, 0.6);
        let view = identity_view(40, 40);
        let corners = [v(10.0, 10.0), v(30.0, 10.0), v(30.0, 30.0), v(10.0, 30.0)];
        for split in 0..2 {
            for reversed in [false, true] {
                let mut p = corners;
                p.rotate_left(split);
                let mut tris = quad(p, [c; 4]);
                if reversed {
                    for t in &mut tris {
                        t.p.swap(1, 2);
                    }
                }
                let img = render(&tris, &view, &RenderOptions::default());
                for y in 0..40 {
                    for x in 0..40 {
                        let inside = (10..30).contains(&x) && (10..30).contains(&y);
                        let want = if inside { c.to_rgba8() } else { [0; 4] };
                        assert_eq!(
                            img.get(x, y),
                            want,
                            "pixel ({x}, {y}), split {split}, reversed {reversed}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_tiling_counts_every_sample_exactly_once() {
        // Vertices on sample positions, edges through samples, fans meeting at samples.
        let view = identity_view(48, 48);
        let tris = grid_mesh(4.0, 10, 4.0, Rgba::new(0.1, 0.2, 0.3, 0.5), false);
        for n in [1, 2, 3, 4, 8] {
            let cnt = coverage_counts(&tris, &view, n);
            for y in 0..48 {
                for x in 0..48 {
                    let want = if (4..44).contains(&x) && (4..44).contains(&y) {
                        n * n
                    } else {
                        0
                    };
                    assert_eq!(cnt[y * 48 + x], want, "pixel ({x}, {y}) at {n}x{n}");
                }
            }
        }
        let img = render(&tris, &view, &RenderOptions::default());
        for y in 4..44 {
            for x in 4..44 {
                assert_eq!(img.get(x, y), Rgba::new(0.1, 0.2, 0.3, 0.5).to_rgba8());
            }
        }
        // A fan of eight triangles around a vertex that is itself a sample position.
        let o = v(15.125, 15.375);
        let ring: Vec<DVec2> = (0..8)
            .map(|k| o + DVec2::from_angle(k as f64 * std::f64::consts::FRAC_PI_4 + 0.1) * 6.0)
            .collect();
        let fan: Vec<RenderTri> = (0..8)
            .map(|k| RenderTri::flat([o, ring[k], ring[(k + 1) % 8]], Rgba::BLACK))
            .collect();
        let cnt = coverage_counts(&fan, &identity_view(32, 32), 4);
        assert_eq!(cnt[15 * 32 + 15], 16);
        assert!(cnt.iter().all(|&k| k <= 16));
    }

    #[test]
    fn gradient_pair_interpolates_linearly() {
        let (red, blue) = (Rgba::new(1.0, 0.0, 0.0, 1.0), Rgba::new(0.0, 0.0, 1.0, 1.0));
        let view = identity_view(101, 100);
        let img = render(
            &rect(0.5, 0.0, 100.5, 100.0, [red, blue, blue, red]),
            &view,
            &RenderOptions::default(),
        );
        for y in 0..100 {
            assert_eq!(img.get(50, y), [128, 0, 128, 255]);
            for x in 1..100 {
                let t = x as f32 / 100.0;
                let want = Rgba::new(1.0 - t, 0.0, t, 1.0).to_rgba8();
                let got = img.get(x, y);
                for i in 0..4 {
                    assert!(
                        got[i].abs_diff(want[i]) <= 1,
                        "pixel ({x}, {y}): {got:?} vs {want:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn interpolation_is_premultiplied() {
        let red = Rgba::new(1.0, 0.0, 0.0, 1.0);
        let t = Rgba::TRANSPARENT;
        let view = identity_view(101, 100);
        let img = render(
            &rect(0.5, 0.0, 100.5, 100.0, [red, t, t, red]),
            &view,
            &RenderOptions::default(),
        );
        // Half-transparent red, not half-transparent dark red.
        assert_eq!(img.get(50, 50), [255, 0, 0, 128]);
        assert_eq!(img.get(25, 50), [255, 0, 0, 191]);
    }

    #[test]
    fn zoom_1e12_is_as_exact_as_zoom_1() {
        // Corners a few 1e-10 canvas units from (500, 500), on multiples of 2^-44 (the f64 grid
        // there), so that both views below describe exactly the same pixel-space triangles.
        let ks = [
            (-1500.0, -1300.0),
            (1700.0, -1450.0),
            (1600.0, 1550.0),
            (-1400.0, 1650.0),
        ];
        let unit = 2f64.powi(-44);
        let cols = [
            Rgba::new(1.0, 0.0, 0.0, 1.0),
            Rgba::new(0.0, 1.0, 0.0, 0.5),
            Rgba::new(0.0, 0.0, 1.0, 1.0),
            Rgba::WHITE,
        ];
        let tiny = quad(ks.map(|(x, y)| v(500.0 + x * unit, 500.0 + y * unit)), cols);
        let deep = View {
            center: v(500.0, 500.0),
            zoom: 1e12,
            width: 500,
            height: 500,
        };
        // 1e12 * 2^-44 = 5^12 / 2^32 exactly.
        let px = 244140625.0 / 2f64.powi(32);
        let big = quad(ks.map(|(x, y)| v(250.0 + x * px, 250.0 + y * px)), cols);
        let opts = RenderOptions {
            wireframe: Some(Wireframe {
                points: tiny.iter().flat_map(|t| t.p).collect(),
                ..Default::default()
            }),
            ..Default::default()
        };
        let a = render(&tiny, &deep, &RenderOptions::default());
        let b = render(&big, &identity_view(500, 500), &RenderOptions::default());
        assert_eq!(a, b);
        // And it is a clean picture: the quad is about 180 px wide.
        assert!(a.get(250, 250)[3] > 200);
        assert_eq!(a.get(20, 20), [0; 4]);
        let a = render(&tiny, &deep, &opts);
        assert_eq!(
            a.get((250.0 - 1500.0 * px) as u32, (250.0 - 1300.0 * px) as u32),
            POINT_COLOR.to_rgba8()
        );
    }

    #[test]
    fn huge_pixel_coordinates_still_render_exactly() {
        // The canvas background seen at zoom 1e12: corners about 5e14 px away.
        let c = Rgba::new(0.25, 0.5, 0.75, 1.0);
        let view = View {
            center: v(123.456, 654.321),
            zoom: 1e12,
            width: 64,
            height: 48,
        };
        let mut tris = rect(0.0, 0.0, 1000.0, 1000.0, [c; 4]).to_vec();
        // Far away and culled.
        tris.push(RenderTri::flat(
            [v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)],
            Rgba::BLACK,
        ));
        let img = render(&tris, &view, &RenderOptions::default());
        assert!(img.pixels.iter().all(|&p| p == c.to_rgba8()));
    }

    #[test]
    fn degenerate_and_non_finite_triangles_are_skipped() {
        let view = identity_view(16, 16);
        let tris = [
            RenderTri::flat([v(1.0, 1.0), v(5.0, 5.0), v(9.0, 9.0)], Rgba::BLACK),
            RenderTri::flat([v(f64::NAN, 1.0), v(5.0, 5.0), v(9.0, 1.0)], Rgba::BLACK),
            RenderTri::flat(
                [v(f64::INFINITY, 1.0), v(5.0, 5.0), v(9.0, 1.0)],
                Rgba::BLACK,
            ),
        ];
        let img = render(
            &tris,
            &view,
            &RenderOptions {
                samples_per_axis: 0,
                ..Default::default()
            },
        );
        assert!(img.pixels.iter().all(|&p| p == [0; 4]));
    }

    #[test]
    fn render_rows_stacked_equals_render() {
        let tris = grid_mesh(3.3, 9, 5.1, Rgba::WHITE, true);
        let edges: Vec<[DVec2; 2]> = tris
            .iter()
            .flat_map(|t| [[t.p[0], t.p[1]], [t.p[1], t.p[2]], [t.p[2], t.p[0]]])
            .collect();
        let wire = Wireframe {
            triangle_edges: edges.clone(),
            boundary_edges: edges[..20].to_vec(),
            points: tris.iter().map(|t| t.p[0]).collect(),
        };
        let view = View {
            center: v(25.0, 26.0),
            zoom: 1.3,
            width: 70,
            height: 75,
        };
        let opts = RenderOptions {
            wireframe: Some(wire),
            samples_per_axis: 3,
            outside: Rgba::new(0.5, 0.5, 0.5, 1.0),
        };
        let whole = render(&tris, &view, &opts);
        let mut stacked = Vec::new();
        for (y0, rows) in [(0, 7), (7, 1), (8, 33), (41, 1000)] {
            let part = render_rows(&tris, &view, &opts, y0, rows);
            assert_eq!(part.width, 70);
            assert_eq!(part.height, rows.min(75 - y0));
            stacked.extend(part.pixels);
        }
        assert_eq!(stacked, whole.pixels);
        assert_eq!(render_rows(&tris, &view, &opts, 80, 5).pixels.len(), 0);
    }

    #[test]
    fn wireframe_draws_edges_and_points() {
        let view = identity_view(40, 40);
        let tris = rect(0.0, 0.0, 40.0, 40.0, [Rgba::WHITE; 4]);
        let wire = Wireframe {
            triangle_edges: vec![[v(5.0, 10.5), v(35.0, 10.5)]],
            boundary_edges: vec![[v(5.0, 20.5), v(35.0, 20.5)], [v(30.5, -1e9), v(30.5, 1e9)]],
            points: vec![v(10.5, 30.5)],
        };
        let img = render(
            &tris,
            &view,
            &RenderOptions {
                wireframe: Some(wire),
                ..Default::default()
            },
        );
        assert_eq!(img.get(15, 20), BOUNDARY_EDGE_COLOR.to_rgba8());
        assert_eq!(img.get(30, 5), BOUNDARY_EDGE_COLOR.to_rgba8());
        assert_eq!(img.get(15, 19), [255; 4]);
        assert_eq!(
            img.get(15, 10),
            TRIANGLE_EDGE_COLOR.over(Rgba::WHITE).to_rgba8()
        );
        assert_eq!(img.get(10, 30), POINT_COLOR.to_rgba8());
        assert_eq!(img.get(10, 27), [255; 4]);
        // Anti-aliased: a line between two pixel centres covers both halfway.
        let wire = Wireframe {
            boundary_edges: vec![[v(5.0, 20.0), v(35.0, 20.0)]],
            ..Default::default()
        };
        let img = render(
            &tris,
            &view,
            &RenderOptions {
                wireframe: Some(wire),
                ..Default::default()
            },
        );
        let half = BOUNDARY_EDGE_COLOR
            .with_coverage(0.5)
            .over(Rgba::WHITE)
            .to_rgba8();
        assert_eq!(img.get(15, 19), half);
        assert_eq!(img.get(15, 20), half);
    }
}
