//! The painting as SVG with real gradients (`tripaint export FILE.tri -o OUT.svg`).
//!
//! The document is the [`Frame`]: the whole canvas at one user unit per canvas unit, or a view
//! at one unit per pixel (`--view`, `--size`). It holds the background as a rectangle (when it
//! is opaque), then each triangle of the painting, clipped to the frame.
//!
//! **Colour.** A triangle's colour is affine over it in premultiplied RGBA: `c(x) = c0 + G x`,
//! `G` a 4x2 matrix. SVG has no triangle (Gouraud) shading, but a `linearGradient` in user space
//! is exactly a colour that changes along one direction only: `G` of rank one, which is what a
//! triangle has when its corner colours lie on one line in colour space (most of a soft
//! stroke's falloff: two corners on one contour). So each triangle is split by the singular
//! value decomposition of `G`: `G = s1 u1 v1' + s2 u2 v2'`, `v1` the direction the colour changes
//! most along, `v2` the one it changes least along, `s2 <= s1`; `G v2` is how much each
//! channel changes per unit along `v2`.
//!
//! * A triangle whose colour changes by less than [`TOLERANCE`] across it is one flat polygon.
//! * Otherwise it is cut across `v2` into `n` strips (`n = 1` for a rank-one triangle), each
//!   filled with one gradient along `v1` with the exact colours of the strip's centre line. A
//!   point is at most half a strip's width `w / 2n` from that line, so each channel is off by at
//!   most `|G v2| w / 2n`, and `n` is the smallest count that keeps that within [`TOLERANCE`]
//!   (1/255). The error is against the exact field, before the 8-bit stops and the renderer's
//!   rounding.
//!
//! SVG interpolates stops in straight (not premultiplied) colour, so where alpha changes along a
//! gradient, stops are added (by bisection) until straight interpolation between them is within
//! [`TOLERANCE`] of the premultiplied one; the stops lie on the exact premultiplied line, so a
//! renderer that interpolates premultiplied is exact too.
//!
//! **Sharing.** A gradient is its stops (shared: a soft stroke's falloff repeats the same
//! colours over and over) plus where it lies (one per strip). Each distinct stop list is written
//! once in `<defs>`, and each strip's gradient refers to it with `xlink:href`, adding only its
//! two end points. Coordinates are written with the decimals the painting's finest triangle
//! needs ([`decimals`]); in a view they are relative to it, so they stay short at any zoom.
//!
//! **Seams.** Anti-aliased renderers draw each polygon on its own, so along a shared edge each
//! of the two covers about half of a pixel and a quarter of what is beneath shows through:
//! hairline seams across the whole painting, worst where fans of slivers meet.
//! `shape-rendering="crispEdges"` removes them but aliases every stroke outline. So the shapes
//! are written twice. The *underlay* strokes each opaque polygon with its own paint (the same
//! gradient, whose colour line carries on past the edge), one screen pixel wide
//! (`vector-effect: non-scaling-stroke`; renderers without it draw one user unit), round joins
//! so that slivers grow no miter spikes: no seams, but each later polygon's overhang lies over
//! its neighbours by half a pixel. The *cover* (`<g class="cover">`) fills the opaque polygons
//! again, unstroked: inside each polygon the colour is its own exact one again, and at its
//! edges its partial coverage blends with the seam-free underlay instead of with the background.
//! Checked with resvg against `tripaint render` (`tests/it/export.rs`). Translucent polygons (only
//! on a translucent background) are drawn once, unstroked, since overlap would show as darker
//! lines there; their seams remain.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::io::{self, Write};

use glam::DVec2;

use super::frame::{Frame, Piece, clip, pieces};
use crate::canvas::Canvas;
use crate::color::Rgba;

/// Width of the seam-closing stroke of opaque polygons, in screen pixels.
pub const SEAM_STROKE_PX: f64 = 1.0;
/// The largest difference from the exact colour, per premultiplied channel in `[0, 1]`, that the
/// shapes may make (before the 8-bit stops and the renderer's rounding).
pub const TOLERANCE: f64 = 1.0 / 255.0;
/// Most strips one triangle is cut into. A triangle needing more would have its colour swing
/// over the whole range within a fraction of a pixel, so this is never reached in practice;
/// where it is, the strips are just wider than the tolerance asks.
pub const MAX_STRIPS: usize = 512;
/// How far a gradient may reach past the colours of its polygon, in lengths of that polygon's
/// colour range, when the colour line stays within the colour cube longer.
const LINE_REACH: f64 = 8.0;
/// How far straight interpolation between stops may stray from the premultiplied line: half
/// the tolerance, so that with the strips' error and the stops' 8-bit rounding a colour stays
/// within 2/255 of the exact one before the renderer's own rounding.
const STOP_TOLERANCE: f64 = TOLERANCE / 2.0;
/// Deepest bisection of a gradient's stops (at most `2^MAX_STOP_DEPTH + 1` stops).
const MAX_STOP_DEPTH: u32 = 6;

/// How one polygon is filled.
#[derive(Clone, Debug, PartialEq)]
pub enum Paint {
    /// One premultiplied colour.
    Flat([f64; 4]),
    /// A linear gradient from `from` to `to` (user space), its stops as `(offset, straight
    /// RGBA8)`.
    Linear {
        from: DVec2,
        to: DVec2,
        stops: Vec<(f64, [u8; 4])>,
    },
}

/// One polygon of the document and its paint.
#[derive(Clone, Debug, PartialEq)]
pub struct Shape {
    pub poly: Vec<DVec2>,
    pub paint: Paint,
}

impl Shape {
    /// Whether every colour of the paint is opaque (then the seam stroke is drawn).
    fn is_opaque(&self) -> bool {
        match &self.paint {
            Paint::Flat(q) => straight8(*q)[3] == 255,
            Paint::Linear { stops, .. } => stops.iter().all(|(_, c)| c[3] == 255),
        }
    }
}

/// Straight 8-bit RGBA of a premultiplied colour.
fn straight8(q: [f64; 4]) -> [u8; 4] {
    Rgba::from_premultiplied(q.map(|v| v as f32)).to_rgba8()
}

/// The flat colour of the old export, kept for callers that want one colour per triangle: the
/// premultiplied mean of the corners (the colour at the centroid).
pub fn flat_color(c: [Rgba; 3]) -> Rgba {
    Rgba::mix(&c, &[1.0 / 3.0; 3])
}

/// The right singular directions of a field's 4x2 matrix `G = [gx gy]`: `(v1, v2)`, `v1` the
/// unit direction along which the colour changes most, `v2` perpendicular to it (least).
fn singular(gx: [f64; 4], gy: [f64; 4]) -> (DVec2, DVec2) {
    let dot = |a: [f64; 4], b: [f64; 4]| (0..4).map(|i| a[i] * b[i]).sum::<f64>();
    // Eigen-decomposition of the symmetric 2x2 G'G.
    let (a, b, d) = (dot(gx, gx), dot(gx, gy), dot(gy, gy));
    let half_trace = (a + d) / 2.0;
    let root = (((a - d) / 2.0).powi(2) + b * b).sqrt();
    let l1 = half_trace + root;
    let v1 = if b.abs() > 1e-300 {
        DVec2::new(l1 - d, b).normalize()
    } else if a >= d {
        DVec2::X
    } else {
        DVec2::Y
    };
    (v1, v1.perp())
}

/// Range of `u . p` over the polygon.
fn extent(poly: &[DVec2], u: DVec2) -> (f64, f64) {
    poly.iter()
        .map(|p| u.dot(*p))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}

fn max_abs(v: [f64; 4]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

fn centroid(poly: &[DVec2]) -> DVec2 {
    poly.iter().copied().sum::<DVec2>() / poly.len() as f64
}

/// The shapes that draw `piece` within [`TOLERANCE`]: one flat polygon, one gradient, or strips.
pub fn shapes(piece: &Piece) -> Vec<Shape> {
    let f = &piece.field;
    let centre = f.at(centroid(&piece.poly));
    let off_centre = piece
        .poly
        .iter()
        .map(|&p| max_abs(std::array::from_fn(|i| f.at(p)[i] - centre[i])))
        .fold(0.0, f64::max);
    if f.is_flat() || off_centre <= TOLERANCE {
        return vec![Shape {
            poly: piece.poly.clone(),
            paint: Paint::Flat(centre),
        }];
    }
    let (v1, v2) = singular(f.gx, f.gy);
    // A point `d` off a strip's centre line is off its colour by `d (G v2)` in each channel.
    let across = max_abs(f.along(v2));
    let (lo2, hi2) = extent(&piece.poly, v2);
    let needed = (across * (hi2 - lo2) / (2.0 * TOLERANCE)).ceil();
    let n = if needed.is_finite() {
        (needed as usize).clamp(1, MAX_STRIPS)
    } else {
        1
    };
    let step = (hi2 - lo2) / n as f64;
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let poly = if n == 1 {
            piece.poly.clone()
        } else {
            let (a, b) = (lo2 + step * k as f64, lo2 + step * (k + 1) as f64);
            let strip = clip(&piece.poly, -v2, -a);
            clip(&strip, v2, b)
        };
        if poly.len() < 3 {
            continue;
        }
        let mid = lo2 + step * (k as f64 + 0.5);
        let (lo, hi) = extent(&poly, v1);
        let (from, to) = (v1 * lo + v2 * mid, v1 * hi + v2 * mid);
        let (qa, qb) = (f.at(from), f.at(to));
        let change = (0..4).map(|i| (qb[i] - qa[i]).abs()).fold(0.0, f64::max);
        let paint = if change <= TOLERANCE {
            Paint::Flat(f.at((from + to) / 2.0))
        } else {
            // The gradient runs along the whole colour line through the strip's colours, to
            // where it leaves the colour cube: triangles on one line (a soft stroke's falloff)
            // share its stops, and past the polygon (under the seam stroke) the colour goes on
            // changing as the painting's does instead of stopping at the polygon's last one.
            let (lo, hi) = colour_line(qa, qb);
            let along =
                |t: f64| -> [f64; 4] { std::array::from_fn(|i| qa[i] + (qb[i] - qa[i]) * t) };
            Paint::Linear {
                from: from + (to - from) * lo,
                to: from + (to - from) * hi,
                stops: stops(along(lo), along(hi)),
            }
        };
        out.push(Shape { poly, paint });
    }
    out
}

/// How far the premultiplied colour line `qa + t (qb - qa)` stays a colour (every channel in
/// `[0, 1]`, no colour channel above alpha): `(lo, hi)` with `lo <= 0` and `hi >= 1`, at most
/// [`LINE_REACH`] past either end.
fn colour_line(qa: [f64; 4], qb: [f64; 4]) -> (f64, f64) {
    let d: [f64; 4] = std::array::from_fn(|i| qb[i] - qa[i]);
    let (mut lo, mut hi) = (-LINE_REACH, 1.0 + LINE_REACH);
    // Each constraint f0 + t f1 >= 0.
    let mut limit = |f0: f64, f1: f64| {
        if f1 > 1e-12 {
            lo = lo.max(-f0 / f1);
        } else if f1 < -1e-12 {
            hi = hi.min(-f0 / f1);
        }
    };
    for i in 0..4 {
        limit(qa[i], d[i]);
        if i < 3 {
            limit(qa[3] - qa[i], d[3] - d[i]);
        }
    }
    limit(1.0 - qa[3], -d[3]);
    (lo.min(0.0), hi.max(1.0))
}

/// Stops from premultiplied `qa` (offset 0) to `qb` (offset 1) along which straight
/// interpolation stays within [`STOP_TOLERANCE`] of the premultiplied line.
fn stops(qa: [f64; 4], qb: [f64; 4]) -> Vec<(f64, [u8; 4])> {
    let at = |t: f64| -> [f64; 4] { std::array::from_fn(|i| qa[i] + (qb[i] - qa[i]) * t) };
    let mut offsets = vec![0.0];
    bisect(&at, 0.0, 1.0, 0, &mut offsets);
    offsets
        .into_iter()
        .map(|t| {
            let q = at(t);
            let mut c = straight8(q);
            // A transparent stop has no colour of its own: give it the colour it fades into,
            // so that straight interpolation does not pass through black.
            if c[3] == 0 {
                let other = straight8(if t < 0.5 { qb } else { qa });
                c = [other[0], other[1], other[2], 0];
            }
            (t, c)
        })
        .collect()
}

/// Appends the offsets in `(t0, t1]` that straight interpolation from `t0` needs.
fn bisect(at: &impl Fn(f64) -> [f64; 4], t0: f64, t1: f64, depth: u32, out: &mut Vec<f64>) {
    let straight = |q: [f64; 4]| -> [f64; 4] {
        let a = q[3].max(1e-12);
        [q[0] / a, q[1] / a, q[2] / a, q[3]]
    };
    let (s0, s1) = (straight(at(t0)), straight(at(t1)));
    let within = [0.25, 0.5, 0.75].iter().all(|&u| {
        let exact = at(t0 + (t1 - t0) * u);
        let a = exact[3];
        // Straight interpolation, premultiplied again to compare what is drawn.
        (0..4).all(|i| {
            let s = s0[i] + (s1[i] - s0[i]) * u;
            let drawn = if i == 3 {
                s
            } else {
                s * (s0[3] + (s1[3] - s0[3]) * u)
            };
            (drawn - if i == 3 { a } else { exact[i] }).abs() <= STOP_TOLERANCE
        })
    });
    if within || depth >= MAX_STOP_DEPTH || at(t0)[3] <= 0.0 || at(t1)[3] <= 0.0 {
        out.push(t1);
        return;
    }
    let mid = (t0 + t1) / 2.0;
    bisect(at, t0, mid, depth + 1, out);
    bisect(at, mid, t1, depth + 1, out);
}

/// Decimals for coordinates: three (a thousandth of a unit) past the scale of the finest
/// triangles of `frame` (the shortest percent of their edges; single slivers do not count), at
/// least three and at most six: SVG renderers compute in 32-bit floats, about seven significant
/// digits, so finer detail takes a view (`--view`) rather than more digits.
pub fn decimals(canvas: &Canvas, frame: &Frame) -> usize {
    // Edges counted by decade of length, 10^-30 to 10^9 units.
    let mut decades = [0u64; 40];
    let mut total = 0u64;
    for p in pieces(canvas.triangulation().triangles(), frame) {
        let n = p.poly.len();
        for i in 0..n {
            let len = p.poly[i].distance(p.poly[(i + 1) % n]);
            if len > 0.0 && len.is_finite() {
                decades[(len.log10().floor() as i64 + 30).clamp(0, 39) as usize] += 1;
                total += 1;
            }
        }
    }
    let mut seen = 0u64;
    for (k, &count) in decades.iter().enumerate() {
        seen += count;
        if seen * 100 >= total.max(1) {
            let decade = k as i64 - 30;
            return (2 - decade).clamp(3, 6) as usize;
        }
    }
    3
}

/// `v` with at most `decimals` decimals, trailing zeros dropped; never exponent notation.
fn num(v: f64, decimals: usize) -> String {
    let text = format!("{v:.decimals$}");
    let text = if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.')
    } else {
        &text
    };
    if text == "-0" {
        "0".into()
    } else {
        text.into()
    }
}

fn hex(c: [u8; 4]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// The `<stop>` elements of a gradient: also its key among the shared ones.
fn stop_text(stops: &[(f64, [u8; 4])]) -> String {
    let mut s = String::new();
    for (t, c) in stops {
        let _ = write!(
            s,
            r#"<stop offset="{}" stop-color="{}""#,
            num(*t, 5),
            hex(*c)
        );
        if c[3] < 255 {
            let _ = write!(s, r#" stop-opacity="{}""#, num(f64::from(c[3]) / 255.0, 4));
        }
        s.push_str("/>");
    }
    s
}

/// Writes the whole canvas as SVG. `progress(done, total)` counts triangles, each twice.
pub fn write(canvas: &Canvas, w: impl Write, progress: impl FnMut(u64, u64)) -> io::Result<()> {
    write_frame(canvas, &Frame::whole(canvas), w, progress)
}

/// Writes what `frame` shows of `canvas` as SVG. `progress(done, total)` counts triangles, each
/// twice (the underlay and the cover).
pub fn write_frame(
    canvas: &Canvas,
    frame: &Frame,
    mut w: impl Write,
    mut progress: impl FnMut(u64, u64),
) -> io::Result<()> {
    let tris = canvas.triangulation().triangles();
    let d = decimals(canvas, frame);
    // First pass: the stop lists used more than once are shared, in <defs>.
    let mut uses: HashMap<String, usize> = HashMap::new();
    for piece in pieces(tris, frame) {
        for shape in shapes(&piece) {
            if let Paint::Linear { stops, .. } = &shape.paint {
                *uses.entry(stop_text(stops)).or_default() += 1;
            }
        }
    }
    let mut shared: HashMap<String, usize> = HashMap::new();
    let mut defs = String::new();
    for piece in pieces(tris, frame) {
        for shape in shapes(&piece) {
            if let Paint::Linear { stops, .. } = &shape.paint {
                let text = stop_text(stops);
                if uses[&text] > 1 && !shared.contains_key(&text) {
                    let id = shared.len();
                    let _ = writeln!(
                        defs,
                        r#"<linearGradient id="s{id}" gradientUnits="userSpaceOnUse">{text}</linearGradient>"#
                    );
                    shared.insert(text, id);
                }
            }
        }
    }
    drop(uses);
    write_header(canvas, frame, &mut w, d)?;
    writeln!(w, "<defs>\n{defs}</defs>")?;
    let total = tris.len() as u64;
    // The underlay: every shape, opaque ones stroked to close the seams; it defines the gradients.
    let mut gradients = 0usize;
    for (i, piece) in pieces(tris, frame).enumerate() {
        for shape in shapes(&piece) {
            write_shape(&mut w, &shape, Layer::Underlay, &shared, &mut gradients, d)?;
        }
        if i % 4096 == 4095 {
            progress(i as u64 + 1, 2 * total);
        }
    }
    // The cover: the opaque shapes again, unstroked, exact inside, over the seam-free underlay.
    writeln!(w, r#"<g class="cover">"#)?;
    let mut gradients = 0usize;
    for (i, piece) in pieces(tris, frame).enumerate() {
        for shape in shapes(&piece) {
            write_shape(&mut w, &shape, Layer::Cover, &shared, &mut gradients, d)?;
        }
        if i % 4096 == 4095 {
            progress(total + i as u64 + 1, 2 * total);
        }
    }
    writeln!(w, "</g>")?;
    writeln!(w, "</svg>")?;
    w.flush()?;
    progress(2 * total, 2 * total);
    Ok(())
}

fn write_header(canvas: &Canvas, frame: &Frame, w: &mut impl Write, d: usize) -> io::Result<()> {
    let (width, height) = (num(frame.width, d), num(frame.height, d));
    writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#)?;
    writeln!(
        w,
        r#"<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" version="1.1" width="{width}" height="{height}" viewBox="0 0 {width} {height}">"#
    )?;
    writeln!(
        w,
        "<!-- tripaint {}: each triangle filled with the painting's exact colour field, as flat \
         colours and linear gradients within 1/255. -->",
        env!("CARGO_PKG_VERSION")
    )?;
    writeln!(
        w,
        "<style>polygon{{stroke-width:{SEAM_STROKE_PX}px;stroke-linejoin:round;\
         vector-effect:non-scaling-stroke}}.cover polygon{{stroke:none}}</style>"
    )?;
    let bg = canvas.background();
    if bg.to_rgba8()[3] == 255 {
        // The canvas rectangle on the page, clipped to it (a deep view shows a tiny part).
        let m = super::frame::MARGIN;
        let lo = frame.to_doc(DVec2::ZERO).max(DVec2::splat(-m));
        let hi = frame
            .to_doc(canvas.size())
            .min(DVec2::new(frame.width, frame.height) + m);
        if lo.x < hi.x && lo.y < hi.y {
            writeln!(
                w,
                r#"<rect x="{}" y="{}" width="{}" height="{}" fill="{}"/>"#,
                num(lo.x, d),
                num(lo.y, d),
                num(hi.x - lo.x, d),
                num(hi.y - lo.y, d),
                hex(bg.to_rgba8())
            )?;
        }
    }
    Ok(())
}

/// Which of the two passes over the shapes is being written.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Layer {
    Underlay,
    Cover,
}

fn write_shape(
    w: &mut impl Write,
    shape: &Shape,
    layer: Layer,
    shared: &HashMap<String, usize>,
    gradients: &mut usize,
    d: usize,
) -> io::Result<()> {
    let opaque = shape.is_opaque();
    if layer == Layer::Cover {
        if let Paint::Linear { .. } = shape.paint {
            *gradients += 1;
        }
        if !opaque {
            return Ok(());
        }
    }
    // The paint, and the fill opacity of a translucent flat colour.
    let (paint, opacity) = match &shape.paint {
        Paint::Flat(q) => {
            let c = straight8(*q);
            if c[3] == 0 {
                return Ok(());
            }
            let opacity = (c[3] < 255).then(|| num(f64::from(c[3]) / 255.0, 4));
            (hex(c), opacity)
        }
        Paint::Linear { .. } if layer == Layer::Cover => {
            (format!("url(#g{})", *gradients - 1), None)
        }
        Paint::Linear { from, to, stops } => {
            let id = *gradients;
            *gradients += 1;
            let ends = format!(
                r#"x1="{}" y1="{}" x2="{}" y2="{}""#,
                num(from.x, d),
                num(from.y, d),
                num(to.x, d),
                num(to.y, d)
            );
            let text = stop_text(stops);
            // A shared stop list is referred to (its gradientUnits come with it); one used once
            // is written in place.
            match shared.get(&text) {
                Some(s) => writeln!(
                    w,
                    r##"<linearGradient id="g{id}" xlink:href="#s{s}" {ends}/>"##
                )?,
                None => writeln!(
                    w,
                    r#"<linearGradient id="g{id}" gradientUnits="userSpaceOnUse" {ends}>{text}</linearGradient>"#
                )?,
            }
            (format!("url(#g{id})"), None)
        }
    };
    let mut points = String::new();
    for (i, p) in shape.poly.iter().enumerate() {
        if i > 0 {
            points.push(' ');
        }
        let _ = write!(points, "{},{}", num(p.x, d), num(p.y, d));
    }
    write!(w, r#"<polygon points="{points}" fill="{paint}""#)?;
    if let Some(opacity) = opacity {
        write!(w, r#" fill-opacity="{opacity}""#)?;
    }
    if opaque && layer == Layer::Underlay {
        writeln!(w, r#" stroke="{paint}"/>"#)
    } else {
        writeln!(w, "/>")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::frame::Field;

    /// What a renderer draws for `shape` at `x`: the gradient's straight interpolation of its
    /// stops (pad beyond the ends), premultiplied.
    fn drawn(shape: &Shape, x: DVec2) -> [f64; 4] {
        let pre = |c: [u8; 4]| -> [f64; 4] {
            let a = f64::from(c[3]) / 255.0;
            let v = |i: usize| f64::from(c[i]) / 255.0 * a;
            [v(0), v(1), v(2), a]
        };
        match &shape.paint {
            Paint::Flat(q) => pre(straight8(*q)),
            Paint::Linear { from, to, stops } => {
                let d = *to - *from;
                let t = ((x - *from).dot(d) / d.length_squared()).clamp(0.0, 1.0);
                let k = stops
                    .iter()
                    .position(|s| s.0 >= t)
                    .unwrap_or(stops.len() - 1)
                    .max(1);
                let ((t0, c0), (t1, c1)) = (stops[k - 1], stops[k]);
                let u = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
                let s: [f64; 4] = std::array::from_fn(|i| {
                    (f64::from(c0[i]) + (f64::from(c1[i]) - f64::from(c0[i])) * u) / 255.0
                });
                [s[0] * s[3], s[1] * s[3], s[2] * s[3], s[3]]
            }
        }
    }

    fn inside(poly: &[DVec2], x: DVec2) -> bool {
        let n = poly.len();
        let signs: Vec<f64> = (0..n)
            .map(|i| (poly[(i + 1) % n] - poly[i]).perp_dot(x - poly[i]))
            .collect();
        signs.iter().all(|&s| s > 1e-9) || signs.iter().all(|&s| s < -1e-9)
    }

    /// Every point of the triangle is drawn within 1/255 (plus 8-bit stop rounding) of the exact
    /// field, whatever the corner colours: collinear, general, translucent.
    #[test]
    fn shapes_reproduce_the_field() {
        let p = [
            DVec2::new(3.0, 2.0),
            DVec2::new(40.0, 9.0),
            DVec2::new(12.0, 31.0),
        ];
        let cases: [[[f64; 4]; 3]; 4] = [
            // Collinear (a soft falloff): one gradient.
            [
                [0.2, 0.4, 0.8, 1.0],
                [1.0, 1.0, 1.0, 1.0],
                [1.0, 1.0, 1.0, 1.0],
            ],
            // Three unrelated opaque colours: strips.
            [
                [1.0, 0.0, 0.0, 1.0],
                [0.0, 1.0, 0.0, 1.0],
                [0.0, 0.0, 1.0, 1.0],
            ],
            // Translucent, premultiplied.
            [
                [0.5, 0.0, 0.0, 0.5],
                [0.0, 0.2, 0.0, 0.2],
                [0.0, 0.0, 0.9, 0.9],
            ],
            // Fading to nothing.
            [
                [0.0, 0.0, 0.0, 0.0],
                [0.3, 0.6, 0.1, 0.6],
                [0.0, 0.0, 0.0, 0.0],
            ],
        ];
        for q in cases {
            let field = Field::of_triangle(p, q).unwrap();
            let piece = Piece {
                poly: p.to_vec(),
                field,
                corners: Some(q),
            };
            let shapes = shapes(&piece);
            let collinear = q[1] == q[2];
            assert_eq!(
                shapes.len() == 1,
                collinear || q[0] == q[2],
                "{q:?}: {}",
                shapes.len()
            );
            let mut seen = 0;
            for i in 0..60 {
                for j in 0..60 {
                    let x = DVec2::new(i as f64 * 0.7 + 0.1, j as f64 * 0.55 + 0.1);
                    let Some(s) = shapes.iter().find(|s| inside(&s.poly, x)) else {
                        continue;
                    };
                    seen += 1;
                    let (want, got) = (field.at(x), drawn(s, x));
                    for c in 0..4 {
                        assert!(
                            (want[c] - got[c]).abs() <= TOLERANCE + 1.0 / 255.0,
                            "{q:?} at {x}: {want:?} drawn {got:?}"
                        );
                    }
                }
            }
            assert!(seen > 400, "{seen}");
        }
    }

    #[test]
    fn a_translucent_canvas_is_drawn_once_unstroked() {
        let canvas = Canvas::blank(30.0, 20.0, Rgba::new(0.0, 0.5, 0.0, 0.5)).unwrap();
        let mut out = Vec::new();
        write(&canvas, &mut out, |_, _| {}).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(!text.contains("<rect "), "{text}");
        let polygons: Vec<&str> = text
            .lines()
            .filter(|l| l.starts_with("<polygon "))
            .collect();
        assert_eq!(polygons.len(), canvas.stats().triangles);
        for p in polygons {
            assert!(
                p.ends_with(r##" fill="#008000" fill-opacity="0.502"/>"##),
                "{p}"
            );
        }
    }

    #[test]
    fn numbers_are_short_and_plain() {
        assert_eq!(num(1.5, 3), "1.5");
        assert_eq!(num(2.0, 6), "2");
        assert_eq!(num(-0.0001, 3), "0");
        assert_eq!(num(1e-7, 9), "0.0000001");
        assert_eq!(num(123456.7891, 3), "123456.789");
        assert_eq!(hex([255, 128, 0, 9]), "#ff8000");
    }

    #[test]
    fn blank_canvas() {
        let canvas = Canvas::blank(300.0, 200.5, Rgba::new(0.0, 0.0, 1.0, 1.0)).unwrap();
        let mut out = Vec::new();
        write(&canvas, &mut out, |_, _| {}).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains(r#"viewBox="0 0 300 200.5""#), "{text}");
        assert!(
            text.contains(r##"<rect x="0" y="0" width="300" height="200.5" fill="#0000ff"/>"##)
        );
        // Opaque: once stroked in the underlay, once in the cover.
        assert_eq!(
            text.matches("<polygon ").count(),
            2 * canvas.stats().triangles
        );
        assert_eq!(text.matches(" stroke=").count(), canvas.stats().triangles);
        assert_eq!(text.matches("<linearGradient").count(), 0);
        assert!(text.trim_end().ends_with("</svg>"));
    }
}
