//! Strokes and the brush model: what a gesture paints, defined exactly, independent of any mesh.
//!
//! A [`Stroke`] is a polyline of samples in canvas units (each with an optional pressure that
//! scales the radius), a [`Brush`] and the [`View`] it was painted through. Brush sizes are
//! *screen pixels of that view*: the same gesture at zoom 10^9 paints a stroke 10^9 times smaller
//! with the same detail.
//!
//! # The brush model
//! For a point `p` and each polyline segment `a -> b` (a single sample is a segment of length 0),
//! let `t` be the parameter of the point of the segment nearest to `p` (clamped to `[0, 1]`),
//! `c = lerp(a, b, t)` that point, and `r = lerp(r_a, r_b, t)` the radius there
//! (`r_i = radius * pressure_i / zoom`, canvas units). With `d = |p - c|`:
//!
//! * hard brush: coverage 1 where `d <= r` for some segment (round caps and joins), else 0;
//! * soft brush: coverage 1 where `d <= hardness * r`, falling linearly to 0 at `d = r`
//!   (the paper's inner and outer contours, section 4.3), the maximum over segments.
//!
//! The painted colour is the brush colour with its alpha multiplied by the coverage, composited
//! over the canvas. [`Stroke::coverage`] evaluates the model at a point; it is what the
//! vectorizer approximates and what the reference raster in the tests paints directly.

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::color::Rgba;

/// Largest zoom (screen pixels per canvas unit) a stroke may be painted at. Beyond about 10^12
/// a pixel of a 1000-unit canvas is only a few f64 ulps wide and geometry stops being exact.
pub const MAX_ZOOM: f64 = 1e13;
/// Smallest zoom accepted (a whole 10^9-unit canvas on one screen pixel).
pub const MIN_ZOOM: f64 = 1e-9;

/// Brush shape.
#[derive(
    Clone, Copy, Debug, PartialEq, Serialize, Deserialize, bincode::Encode, bincode::Decode,
)]
pub enum BrushKind {
    /// Sharp edge at `radius`.
    Hard,
    /// Airbrush: fully opaque within `hardness * radius`, linear falloff to zero at `radius`.
    Soft { hardness: f64 },
}

#[derive(
    Clone, Copy, Debug, PartialEq, Serialize, Deserialize, bincode::Encode, bincode::Decode,
)]
pub struct Brush {
    pub kind: BrushKind,
    /// Radius in screen pixels of the stroke's view.
    pub radius: f64,
    pub color: Rgba,
}

/// The view a stroke was painted through: what the artist saw.
#[derive(
    Clone, Copy, Debug, PartialEq, Serialize, Deserialize, bincode::Encode, bincode::Decode,
)]
pub struct View {
    /// Canvas point at the centre of the window.
    #[bincode(with_serde)]
    pub center: DVec2,
    /// Screen pixels per canvas unit.
    pub zoom: f64,
    /// Window size in pixels.
    pub width: u32,
    pub height: u32,
}

impl View {
    /// A 1000 x 1000 window at zoom 1 centred on (500, 500): the whole of a default canvas.
    pub const DEFAULT: View = View {
        center: DVec2::new(500.0, 500.0),
        zoom: 1.0,
        width: 1000,
        height: 1000,
    };

    /// Canvas point -> screen pixel coordinates (origin top-left, y down), computed relative to
    /// the view centre so that a view at zoom 10^12 keeps full precision.
    pub fn to_screen(&self, p: DVec2) -> DVec2 {
        (p - self.center) * self.zoom + DVec2::new(self.width as f64, self.height as f64) * 0.5
    }

    /// Screen pixel coordinates -> canvas point.
    pub fn to_canvas(&self, s: DVec2) -> DVec2 {
        self.center + (s - DVec2::new(self.width as f64, self.height as f64) * 0.5) / self.zoom
    }

    /// Canvas units per screen pixel.
    pub fn pixel_size(&self) -> f64 {
        1.0 / self.zoom
    }

    pub fn validate(&self) -> Result<(), StrokeError> {
        if !(self.center.is_finite()) {
            return Err(StrokeError::NonFinite("view centre"));
        }
        if !self.zoom.is_finite() || !(MIN_ZOOM..=MAX_ZOOM).contains(&self.zoom) {
            return Err(StrokeError::Zoom(self.zoom));
        }
        if self.width == 0 || self.height == 0 || self.width > 1 << 16 || self.height > 1 << 16 {
            return Err(StrokeError::ViewSize(self.width, self.height));
        }
        Ok(())
    }
}

/// One input sample: a canvas position and a pen pressure in `[0, 1]` that scales the radius.
#[derive(
    Clone, Copy, Debug, PartialEq, Serialize, Deserialize, bincode::Encode, bincode::Decode,
)]
pub struct Sample {
    #[bincode(with_serde)]
    pub pos: DVec2,
    pub pressure: f64,
}

impl Sample {
    pub fn new(x: f64, y: f64) -> Sample {
        Sample {
            pos: DVec2::new(x, y),
            pressure: 1.0,
        }
    }

    pub fn with_pressure(x: f64, y: f64, pressure: f64) -> Sample {
        Sample {
            pos: DVec2::new(x, y),
            pressure,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, bincode::Encode, bincode::Decode)]
pub struct Stroke {
    pub brush: Brush,
    pub view: View,
    pub samples: Vec<Sample>,
}

impl Stroke {
    /// A stroke of the hard brush; finish it with [`StrokeBuilder::through`].
    pub fn hard(radius: f64, color: Rgba) -> StrokeBuilder {
        StrokeBuilder::new(BrushKind::Hard, radius, color)
    }

    /// A stroke of the soft brush (opaque within `hardness * radius`).
    pub fn soft(radius: f64, hardness: f64, color: Rgba) -> StrokeBuilder {
        StrokeBuilder::new(BrushKind::Soft { hardness }, radius, color)
    }
}

/// Builds a [`Stroke`]: `Stroke::hard(6.0, colour).at(centre, 1e9).through([(x, y), ...])`.
///
/// The view defaults to [`View::DEFAULT`], a 1000 x 1000 window at zoom 1 centred on
/// (500, 500): the whole of a default canvas.
#[derive(Clone, Copy, Debug)]
pub struct StrokeBuilder {
    brush: Brush,
    view: View,
}

impl StrokeBuilder {
    pub fn new(kind: BrushKind, radius: f64, color: Rgba) -> StrokeBuilder {
        StrokeBuilder {
            brush: Brush {
                kind,
                radius,
                color,
            },
            view: View::DEFAULT,
        }
    }

    /// Painted through a view centred on `center` at `zoom` (the window size is kept).
    pub fn at(mut self, center: DVec2, zoom: f64) -> StrokeBuilder {
        self.view.center = center;
        self.view.zoom = zoom;
        self
    }

    /// Painted through `view`.
    pub fn view(mut self, view: View) -> StrokeBuilder {
        self.view = view;
        self
    }

    /// The stroke through `points` at full pressure.
    pub fn through(self, points: impl IntoIterator<Item = (f64, f64)>) -> Stroke {
        self.samples(points.into_iter().map(|(x, y)| Sample::new(x, y)))
    }

    /// The stroke through `samples` (positions with pressures).
    pub fn samples(self, samples: impl IntoIterator<Item = Sample>) -> Stroke {
        Stroke {
            brush: self.brush,
            view: self.view,
            samples: samples.into_iter().collect(),
        }
    }
}

/// Why a stroke cannot be painted. Each message is one line a user can act on.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StrokeError {
    #[error("stroke has no samples")]
    Empty,
    #[error("{0} is not a finite number")]
    NonFinite(&'static str),
    #[error("sample {index} pressure {pressure} is outside [0, 1]")]
    Pressure { index: usize, pressure: f64 },
    #[error("brush radius {0} px must be finite and greater than 0")]
    Radius(f64),
    #[error("brush radius {0} px is larger than the supported maximum of 1e7 px")]
    RadiusTooLarge(f64),
    #[error("soft brush hardness {0} must be within [0, 1]")]
    Hardness(f64),
    #[error("brush colour {0:?} must have every channel within [0, 1]")]
    Color([f32; 4]),
    #[error("zoom {} is outside the supported range 1e-9 to 1e13", short_number(*.0))]
    Zoom(f64),
    #[error("view size {0}x{1} must be between 1 and 65536 pixels")]
    ViewSize(u32, u32),
    #[error("sample {index} lies farther than 1e15 canvas units from the origin")]
    FarAway { index: usize },
    #[error("stroke has {0} samples, more than the supported 1,000,000")]
    TooManySamples(usize),
}

/// `v` in plain notation when that is short, else in scientific notation (`1e20`).
fn short_number(v: f64) -> String {
    if v == 0.0 || (1e-4..1e16).contains(&v.abs()) || !v.is_finite() {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

/// Largest brush radius in screen pixels.
pub const MAX_RADIUS_PX: f64 = 1e7;
/// Largest sample coordinate accepted: far beyond any canvas, small enough that no arithmetic
/// on it overflows.
pub const MAX_COORDINATE: f64 = 1e15;
/// Most samples one stroke may carry.
pub const MAX_SAMPLES: usize = 1_000_000;

impl Stroke {
    /// Checks everything a user or a file can get wrong, so that the pipeline after it never sees
    /// NaN, infinity or an out-of-range parameter.
    pub fn validate(&self) -> Result<(), StrokeError> {
        self.view.validate()?;
        if self.samples.is_empty() {
            return Err(StrokeError::Empty);
        }
        if self.samples.len() > MAX_SAMPLES {
            return Err(StrokeError::TooManySamples(self.samples.len()));
        }
        let r = self.brush.radius;
        if !r.is_finite() || r <= 0.0 {
            return Err(StrokeError::Radius(r));
        }
        if r > MAX_RADIUS_PX {
            return Err(StrokeError::RadiusTooLarge(r));
        }
        if let BrushKind::Soft { hardness } = self.brush.kind
            && !(hardness.is_finite() && (0.0..=1.0).contains(&hardness))
        {
            return Err(StrokeError::Hardness(hardness));
        }
        if !self.brush.color.is_valid() {
            return Err(StrokeError::Color(self.brush.color.0));
        }
        for (index, s) in self.samples.iter().enumerate() {
            if !s.pos.is_finite() {
                return Err(StrokeError::NonFinite("sample position"));
            }
            if s.pos.abs().max_element() > MAX_COORDINATE {
                return Err(StrokeError::FarAway { index });
            }
            if !(s.pressure.is_finite() && (0.0..=1.0).contains(&s.pressure)) {
                return Err(StrokeError::Pressure {
                    index,
                    pressure: s.pressure,
                });
            }
        }
        Ok(())
    }

    /// Radius of sample `i` in canvas units.
    pub fn sample_radius(&self, i: usize) -> f64 {
        self.brush.radius * self.samples[i].pressure / self.view.zoom
    }

    /// Inner (fully opaque) radius as a fraction of the radius: 1 for a hard brush.
    pub fn hardness(&self) -> f64 {
        match self.brush.kind {
            BrushKind::Hard => 1.0,
            BrushKind::Soft { hardness } => hardness,
        }
    }

    /// The polyline as segments `(a, b, r_a, r_b)` in canvas units; one sample is one
    /// zero-length segment. Consecutive duplicate samples are kept (they are harmless).
    pub fn segments(&self) -> impl Iterator<Item = (DVec2, DVec2, f64, f64)> + '_ {
        let n = self.samples.len();
        let count = if n == 1 { 1 } else { n - 1 };
        (0..count).map(move |i| {
            let j = if n == 1 { 0 } else { i + 1 };
            (
                self.samples[i].pos,
                self.samples[j].pos,
                self.sample_radius(i),
                self.sample_radius(j),
            )
        })
    }

    /// Axis-aligned bounds of everything the stroke can cover, in canvas units: `(min, max)`.
    pub fn bounds(&self) -> (DVec2, DVec2) {
        let mut lo = DVec2::splat(f64::INFINITY);
        let mut hi = DVec2::splat(f64::NEG_INFINITY);
        for (i, s) in self.samples.iter().enumerate() {
            let r = self.sample_radius(i);
            lo = lo.min(s.pos - DVec2::splat(r));
            hi = hi.max(s.pos + DVec2::splat(r));
        }
        (lo, hi)
    }

    /// The brush model's coverage in `[0, 1]` at canvas point `p` (see the module docs).
    pub fn coverage(&self, p: DVec2) -> f64 {
        self.coverage_with(p, self.hardness())
    }

    /// Coverage with the fully opaque core at `inner_fraction` of the radius (1 = hard edge).
    pub fn coverage_with(&self, p: DVec2, inner_fraction: f64) -> f64 {
        max_coverage(p, self.segments(), inner_fraction)
    }

    /// Signed distance-like field for the contour at radius fraction `fraction` (1 for the outer
    /// contour, `hardness` for the inner one): the maximum over segments of `fraction * r - d`,
    /// in canvas units; positive inside. Its zero set is the contour the vectorizer extracts.
    pub fn field(&self, p: DVec2, fraction: f64) -> f64 {
        let mut best = f64::NEG_INFINITY;
        for (a, b, ra, rb) in self.segments() {
            let (d, r) = segment_distance(p, a, b, ra, rb);
            best = best.max(fraction * r - d);
        }
        best
    }
}

impl Stroke {
    /// The point on the contour at radius fraction `fraction` (the zero set of
    /// [`Stroke::field`]) nearest to `p`, found by moving `p` along the direction from the
    /// nearest point of the polyline (two Newton steps; exact for a constant radius). A point
    /// that lies on the polyline itself has no direction and is returned unchanged.
    pub fn project_to_contour(&self, p: DVec2, fraction: f64) -> DVec2 {
        project_with(p, fraction, |q| best_segment(q, fraction, self.segments()))
    }
}

/// Of `segments` (`(a, b, r_a, r_b)`), the one whose point nearest to `q` is deepest inside the
/// contour at radius `fraction`: `(fraction * r - d, that point, r there)`; the first of equals.
pub(crate) fn best_segment(
    q: DVec2,
    fraction: f64,
    segments: impl Iterator<Item = (DVec2, DVec2, f64, f64)>,
) -> Option<(f64, DVec2, f64)> {
    let mut best: Option<(f64, DVec2, f64)> = None;
    for (a, b, ra, rb) in segments {
        let t = nearest_on_segment(q, a, b);
        let c = a + (b - a) * t;
        let r = ra + (rb - ra) * t;
        let value = fraction * r - (q - c).length();
        if best.is_none_or(|(v, _, _)| value > v) {
            best = Some((value, c, r));
        }
    }
    best
}

/// [`Stroke::project_to_contour`] with the segment choice of each Newton step given by `best`
/// (which [`best_segment`] answers over all segments, or a caller over the few that can win).
pub(crate) fn project_with(
    p: DVec2,
    fraction: f64,
    mut best: impl FnMut(DVec2) -> Option<(f64, DVec2, f64)>,
) -> DVec2 {
    let mut q = p;
    for _ in 0..2 {
        let Some((_, c, r)) = best(q) else { return p };
        let d = q - c;
        let len = d.length();
        if len.is_nan() || len <= 0.0 || !len.is_finite() {
            return p;
        }
        q = c + d * (fraction * r / len);
    }
    q
}

/// The parameter `t` in `[0, 1]` of the point of the segment `a -> b` nearest to `p` (0 for a
/// segment of length 0).
#[inline]
pub fn nearest_on_segment(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let len2 = ab.length_squared();
    if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Distance from `p` to the segment `a -> b`.
#[inline]
pub fn distance_to_segment(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    (p - a.lerp(b, nearest_on_segment(p, a, b))).length()
}

/// Distance from `p` to the segment `a -> b`, and the interpolated radius at the nearest point.
pub fn segment_distance(p: DVec2, a: DVec2, b: DVec2, ra: f64, rb: f64) -> (f64, f64) {
    let t = nearest_on_segment(p, a, b);
    let c = a + (b - a) * t;
    ((p - c).length(), ra + (rb - ra) * t)
}

/// The brush model's coverage at `p` from `segments` (`(a, b, r_a, r_b)`, see
/// [`Stroke::segments`]) with the opaque core at `inner_fraction` of the radius: the maximum
/// over the segments, stopping at full coverage.
pub fn max_coverage(
    p: DVec2,
    segments: impl Iterator<Item = (DVec2, DVec2, f64, f64)>,
    inner_fraction: f64,
) -> f64 {
    let h = inner_fraction;
    let mut best: f64 = 0.0;
    for (a, b, ra, rb) in segments {
        let (d, r) = segment_distance(p, a, b, ra, rb);
        let c = if h >= 1.0 {
            if d <= r { 1.0 } else { 0.0 }
        } else {
            ramp(d, h * r, r)
        };
        best = best.max(c);
        if best >= 1.0 {
            break;
        }
    }
    best
}

/// 1 at `d <= inner`, 0 at `d >= outer`, linear between.
fn ramp(d: f64, inner: f64, outer: f64) -> f64 {
    if d <= inner {
        1.0
    } else if d >= outer {
        0.0
    } else {
        (outer - d) / (outer - inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builder_fills_every_field() {
        let red = Rgba::new(1.0, 0.0, 0.0, 0.5);
        let s = Stroke::soft(12.0, 0.25, red)
            .at(DVec2::new(3.0, 4.0), 1e9)
            .through([(3.0, 4.0), (3.0 + 1e-9, 4.0)]);
        assert_eq!(
            s,
            Stroke {
                brush: Brush {
                    kind: BrushKind::Soft { hardness: 0.25 },
                    radius: 12.0,
                    color: red,
                },
                view: View {
                    center: DVec2::new(3.0, 4.0),
                    zoom: 1e9,
                    width: 1000,
                    height: 1000,
                },
                samples: vec![Sample::new(3.0, 4.0), Sample::new(3.0 + 1e-9, 4.0)],
            }
        );
        let dot = Stroke::hard(5.0, red).samples([Sample::with_pressure(1.0, 2.0, 0.5)]);
        assert_eq!(dot.view, View::DEFAULT);
        assert_eq!(dot.brush.kind, BrushKind::Hard);
        assert_eq!(dot.samples, vec![Sample::with_pressure(1.0, 2.0, 0.5)]);
    }

    fn view() -> View {
        View {
            center: DVec2::new(50.0, 50.0),
            zoom: 1.0,
            width: 100,
            height: 100,
        }
    }

    fn stroke(kind: BrushKind, radius: f64, pts: &[(f64, f64)]) -> Stroke {
        Stroke {
            brush: Brush {
                kind,
                radius,
                color: Rgba::BLACK,
            },
            view: view(),
            samples: pts.iter().map(|&(x, y)| Sample::new(x, y)).collect(),
        }
    }

    #[test]
    fn hard_coverage_is_a_capsule() {
        let s = stroke(BrushKind::Hard, 5.0, &[(10.0, 10.0), (30.0, 10.0)]);
        assert_eq!(s.coverage(DVec2::new(20.0, 14.9)), 1.0);
        assert_eq!(s.coverage(DVec2::new(20.0, 15.1)), 0.0);
        assert_eq!(s.coverage(DVec2::new(6.0, 10.0)), 1.0); // round cap
        assert_eq!(s.coverage(DVec2::new(34.0, 14.0)), 0.0);
    }

    #[test]
    fn soft_coverage_ramps_between_contours() {
        let s = stroke(BrushKind::Soft { hardness: 0.5 }, 10.0, &[(50.0, 50.0)]);
        assert_eq!(s.coverage(DVec2::new(54.0, 50.0)), 1.0);
        assert!((s.coverage(DVec2::new(57.5, 50.0)) - 0.5).abs() < 1e-12);
        assert_eq!(s.coverage(DVec2::new(60.5, 50.0)), 0.0);
    }

    #[test]
    fn zoom_scales_radius() {
        let mut s = stroke(BrushKind::Hard, 5.0, &[(50.0, 50.0)]);
        s.view.zoom = 1e9;
        assert_eq!(s.sample_radius(0), 5e-9);
        assert_eq!(s.coverage(DVec2::new(50.0 + 4e-9, 50.0)), 1.0);
        assert_eq!(s.coverage(DVec2::new(50.0 + 6e-9, 50.0)), 0.0);
    }

    #[test]
    fn validation_rejects_bad_input() {
        let good = stroke(BrushKind::Hard, 5.0, &[(1.0, 1.0)]);
        assert!(good.validate().is_ok());
        let mut s = good.clone();
        s.samples[0].pos.x = f64::NAN;
        assert_eq!(s.validate(), Err(StrokeError::NonFinite("sample position")));
        let mut s = good.clone();
        s.brush.radius = 0.0;
        assert_eq!(s.validate(), Err(StrokeError::Radius(0.0)));
        let mut s = good.clone();
        s.brush.radius = 1e9;
        assert_eq!(s.validate(), Err(StrokeError::RadiusTooLarge(1e9)));
        let mut s = good.clone();
        s.samples.clear();
        assert_eq!(s.validate(), Err(StrokeError::Empty));
        let mut s = good.clone();
        s.view.zoom = 1e14;
        assert_eq!(s.validate(), Err(StrokeError::Zoom(1e14)));
        let mut s = good;
        s.brush.kind = BrushKind::Soft { hardness: 1.5 };
        assert_eq!(s.validate(), Err(StrokeError::Hardness(1.5)));
    }

    #[test]
    fn view_round_trips_at_extreme_zoom() {
        let v = View {
            center: DVec2::new(500.0, 500.0),
            zoom: 1e12,
            width: 800,
            height: 600,
        };
        let p = DVec2::new(500.0 + 1e-10, 500.0 - 2e-10);
        let s = v.to_screen(p);
        assert!((s - DVec2::new(500.0, 100.0)).length() < 0.1);
        assert!((v.to_canvas(s) - p).length() < 2e-13);
    }
}
