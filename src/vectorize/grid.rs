//! The sample grid: the view's pixel centres over the stroke's box, the canvas border lines, the
//! adaptive step, and the stroke's polyline in the view's local pixel coordinates.

use glam::DVec2;

use crate::stroke::Stroke;

/// Most samples the raster may have (about 4 million): beyond it the step is doubled.
pub(crate) const SAMPLE_BUDGET: f64 = (1u64 << 22) as f64;
/// Most segment-sample evaluations the splat may do before the step is doubled.
pub(crate) const SPLAT_BUDGET: f64 = (1u64 << 25) as f64;
/// How far, in grid steps, the raster box extends beyond the stroke's bounds (and each segment's
/// splat beyond its capsule).
pub(crate) const MARGIN_STEPS: f64 = 2.0;
/// A grid line of the canvas is at least this many ulps of the largest canvas coordinate from
/// its neighbours, so that every grid edge has interior f64 values for crossings.
const MIN_GAP_ULPS: f64 = 5.0;
/// A pixel-centre line closer than this many steps to a canvas border line is left out (the
/// border line replaces it), so no cell is a sliver.
const BORDER_GAP_STEPS: f64 = 0.25;

/// One polyline segment in local pixel coordinates `q = (p - center) * zoom`, radii in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Seg {
    pub a: DVec2,
    pub b: DVec2,
    pub ra: f64,
    pub rb: f64,
}

/// Grid lines along one axis, increasing: `q` (local pixels, where the field is sampled) and `g`
/// (the canvas coordinate every vertex on that line gets: exactly `0` or the canvas size on the
/// border lines).
#[derive(Clone, Debug, Default)]
pub(crate) struct Axis {
    pub q: Vec<f64>,
    pub g: Vec<f64>,
}

impl Axis {
    pub fn len(&self) -> usize {
        self.q.len()
    }

    /// Index range of the lines with `lo <= q <= hi`.
    pub fn range(&self, lo: f64, hi: f64) -> std::ops::Range<usize> {
        let a = self.q.partition_point(|&q| q < lo);
        let b = self.q.partition_point(|&q| q <= hi);
        a..b.max(a)
    }
}

#[derive(Clone, Debug)]
pub(crate) struct Grid {
    /// Step in local pixels (a power of two, 1 unless adaptive).
    pub h: f64,
    pub x: Axis,
    pub y: Axis,
}

/// What the raster needs: the step, the grid (None when no sample can be covered) and the
/// polyline (merged at 1/16 step).
#[derive(Clone, Debug)]
pub(crate) struct Plan {
    pub h: f64,
    pub grid: Option<Grid>,
    pub segs: Vec<Seg>,
}

/// Distance from `x` to the next larger f64 magnitude.
fn ulp(x: f64) -> f64 {
    let x = x.abs();
    x.next_up() - x
}

/// One axis of the problem: the view centre and window size along it, the canvas extent, and the
/// stroke's bounds in local pixels.
struct AxisSpec {
    center: f64,
    size: f64,
    /// Local coordinate of pixel centre 0: `0.5 - window / 2`.
    origin: f64,
    /// Stroke bounds (without margin), local pixels.
    lo: f64,
    hi: f64,
    /// Canvas borders, local pixels.
    b0: f64,
    b1: f64,
}

/// The raster's extent along one axis at step `h`, clipped to the canvas:
/// `(lo, hi, clipped at lo, clipped at hi)`.
type Extent = (f64, f64, bool, bool);

impl AxisSpec {
    fn new(center: f64, window: u32, size: f64, zoom: f64, lo: f64, hi: f64) -> AxisSpec {
        AxisSpec {
            center,
            size,
            origin: 0.5 - window as f64 * 0.5,
            lo: (lo - center) * zoom,
            hi: (hi - center) * zoom,
            b0: (0.0 - center) * zoom,
            b1: (size - center) * zoom,
        }
    }

    /// True when the stroke's (open) bounds miss the canvas rectangle along this axis.
    fn misses(&self) -> bool {
        self.hi <= self.b0 || self.lo >= self.b1
    }

    fn extent(&self, h: f64) -> Option<Extent> {
        let blo = self.lo - MARGIN_STEPS * h;
        let bhi = self.hi + MARGIN_STEPS * h;
        let (clip_lo, clip_hi) = (blo <= self.b0, bhi >= self.b1);
        let (lo, hi) = (blo.max(self.b0), bhi.min(self.b1));
        (lo < hi).then_some((lo, hi, clip_lo, clip_hi))
    }

    /// Upper bound on the number of lines at step `h`.
    fn count(&self, e: Extent, h: f64) -> f64 {
        ((e.1 - e.0) / h).floor() + 3.0
    }

    fn lines(&self, e: Extent, h: f64, zoom: f64, min_gap: f64) -> Axis {
        let (lo, hi, clip_lo, clip_hi) = e;
        let border_gap = min_gap.max(BORDER_GAP_STEPS * h / zoom);
        let mut axis = Axis::default();
        if clip_lo {
            axis.q.push(self.b0);
            axis.g.push(0.0);
        }
        let k0 = ((lo - self.origin) / h).ceil();
        let k1 = ((hi - self.origin) / h).floor();
        let mut k = k0;
        while k <= k1 {
            let q = self.origin + k * h;
            let g = self.center + q / zoom;
            k += 1.0;
            let fits = g > 0.0
                && g < self.size
                && !(clip_lo && g < border_gap)
                && !(clip_hi && self.size - g < border_gap)
                && axis.g.last().is_none_or(|&last| g - last >= min_gap);
            if fits {
                axis.q.push(q);
                axis.g.push(g);
            }
        }
        if clip_hi {
            while axis
                .g
                .last()
                .is_some_and(|&last| last != 0.0 && self.size - last < min_gap)
            {
                axis.q.pop();
                axis.g.pop();
            }
            axis.q.push(self.b1);
            axis.g.push(self.size);
        }
        axis
    }
}

/// The stroke's samples in local pixels with radii in pixels, consecutive samples closer than
/// `h / 16` merged (keeping the larger radius).
fn merged_samples(stroke: &Stroke, h: f64) -> Vec<(DVec2, f64)> {
    let (c, z) = (stroke.view.center, stroke.view.zoom);
    let threshold = h / 16.0;
    let mut out: Vec<(DVec2, f64)> = Vec::new();
    for s in &stroke.samples {
        let q = (s.pos - c) * z;
        let r = stroke.brush.radius * s.pressure;
        if let Some(last) = out.last_mut()
            && (q - last.0).length() < threshold
        {
            last.1 = last.1.max(r);
            continue;
        }
        out.push((q, r));
    }
    out
}

fn segments(samples: &[(DVec2, f64)]) -> Vec<Seg> {
    match samples {
        [] => Vec::new(),
        [(a, r)] => vec![Seg {
            a: *a,
            b: *a,
            ra: *r,
            rb: *r,
        }],
        _ => samples
            .windows(2)
            .map(|w| Seg {
                a: w[0].0,
                b: w[1].0,
                ra: w[0].1,
                rb: w[1].1,
            })
            .collect(),
    }
}

/// Samples the splat will evaluate at step `h` (each segment over its capsule's box).
fn splat_cost(segs: &[Seg], h: f64, nx: f64, ny: f64) -> f64 {
    segs.iter()
        .map(|s| {
            let pad = 2.0 * (s.ra.max(s.rb) + MARGIN_STEPS * h);
            let wx = (((s.a.x - s.b.x).abs() + pad) / h + 1.0).min(nx);
            let wy = (((s.a.y - s.b.y).abs() + pad) / h + 1.0).min(ny);
            wx * wy
        })
        .sum()
}

/// Chooses the step and builds the grid for `stroke` on the canvas `[0, size.x] x [0, size.y]`.
pub(crate) fn plan(stroke: &Stroke, size: DVec2) -> Plan {
    let v = &stroke.view;
    let z = v.zoom;
    let (lo, hi) = stroke.bounds();
    let ax = AxisSpec::new(v.center.x, v.width, size.x, z, lo.x, hi.x);
    let ay = AxisSpec::new(v.center.y, v.height, size.y, z, lo.y, hi.y);
    // Canvas coordinates are within [0, max(w, h)]: a canvas grid edge must span several ulps.
    let min_gap = MIN_GAP_ULPS * ulp(size.x.max(size.y));
    let mut h = 1.0;
    while h / z < min_gap {
        h *= 2.0;
    }
    let empty = |h| Plan {
        h,
        grid: None,
        segs: Vec::new(),
    };
    if ax.misses() || ay.misses() {
        return empty(h);
    }
    loop {
        let (Some(ex), Some(ey)) = (ax.extent(h), ay.extent(h)) else {
            return empty(h);
        };
        let qmax = [ex.0, ex.1, ey.0, ey.1]
            .iter()
            .fold(0.0f64, |m, q| m.max(q.abs()));
        let (nx, ny) = (ax.count(ex, h), ay.count(ey, h));
        if h < 4.0 * ulp(qmax) || nx * ny > SAMPLE_BUDGET {
            h *= 2.0;
            continue;
        }
        let samples = merged_samples(stroke, h);
        let segs = segments(&samples);
        if splat_cost(&segs, h, nx, ny) > SPLAT_BUDGET && (nx > 8.0 || ny > 8.0) {
            h *= 2.0;
            continue;
        }
        let grid = Grid {
            h,
            x: ax.lines(ex, h, z, min_gap),
            y: ay.lines(ey, h, z, min_gap),
        };
        if grid.x.len() < 2 || grid.y.len() < 2 {
            return empty(h);
        }
        return Plan {
            h,
            grid: Some(grid),
            segs,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::color::Rgba;
    use crate::stroke::{Brush, BrushKind, Sample, View};

    fn stroke(zoom: f64, center: DVec2, radius: f64, pts: &[(f64, f64)]) -> Stroke {
        Stroke {
            brush: Brush {
                kind: BrushKind::Hard,
                radius,
                color: Rgba::BLACK,
            },
            view: View {
                center,
                zoom,
                width: 801,
                height: 600,
            },
            samples: pts.iter().map(|&(x, y)| Sample::new(x, y)).collect(),
        }
    }

    #[test]
    fn grid_lines_are_the_views_pixel_centres() {
        let s = stroke(2.0, DVec2::new(500.0, 500.0), 10.0, &[(400.0, 450.0)]);
        let p = plan(&s, DVec2::new(1000.0, 1000.0));
        let g = p.grid.unwrap();
        assert_eq!(p.h, 1.0);
        for (&q, &gx) in g.x.q.iter().zip(&g.x.g) {
            let screen = q + 801.0 * 0.5;
            assert_eq!(
                screen.fract(),
                0.5,
                "x line at screen {screen} is not a pixel centre"
            );
            let expect = s.view.to_canvas(DVec2::new(screen, 0.0)).x;
            assert!((gx - expect).abs() < 1e-12);
        }
        for &q in &g.y.q {
            assert_eq!((q + 300.0).fract(), 0.5);
        }
        // Box: 400 +- 5 canvas units = 20 px, plus 2 px margin each side.
        let (gx0, gx1) = (g.x.g[0], *g.x.g.last().unwrap());
        assert!((394.0..=394.5).contains(&gx0), "{gx0}");
        assert!((405.5..=406.0).contains(&gx1), "{gx1}");
    }

    #[test]
    fn border_lines_are_exact_and_separated() {
        let s = stroke(1.0, DVec2::new(0.3, 0.7), 10.0, &[(0.0, 1000.0)]);
        let p = plan(&s, DVec2::new(1000.0, 1000.0));
        let g = p.grid.unwrap();
        assert_eq!(g.x.g[0], 0.0);
        assert!(g.x.g[1] >= 0.25);
        assert_eq!(*g.y.g.last().unwrap(), 1000.0);
        assert!(g.y.g.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn adaptive_step_keeps_the_budget() {
        let s = stroke(1.0, DVec2::new(0.0, 0.0), 1e6, &[(5e6, 5e6)]);
        let p = plan(&s, DVec2::new(1e7, 1e7));
        let g = p.grid.unwrap();
        assert_eq!(p.h, 1024.0);
        assert!((g.x.len() * g.y.len()) as f64 <= SAMPLE_BUDGET);
    }

    #[test]
    fn merging_keeps_the_larger_pressure() {
        let mut s = stroke(
            1.0,
            DVec2::ZERO,
            10.0,
            &[(1.0, 1.0), (1.01, 1.0), (5.0, 1.0)],
        );
        s.samples[1].pressure = 1.0;
        s.samples[0].pressure = 0.5;
        let m = merged_samples(&s, 1.0);
        assert_eq!(
            m,
            vec![(DVec2::new(1.0, 1.0), 10.0), (DVec2::new(5.0, 1.0), 10.0)]
        );
    }
}
