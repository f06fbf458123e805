//! Seeded randomness for tests, benchmarks and the soak (feature `testing`).
//!
//! [`Rng`] is the one seeded generator (`rand`'s `SmallRng`, the same stream on every machine)
//! that every test, benchmark and the soak draw from. [`StrokeGen`] paints "random strokes" on it
//! from the same documented distributions:
//!
//! * [`StrokeGen::short`]: the history benchmark's stroke, 15-60 samples 2-8 px apart on a smooth
//!   random walk (30-480 px on screen), pressure 0.5-1, somewhere on the canvas;
//! * [`StrokeGen::long`]: the way people overpaint, a gentle arc 150-2400 px long on screen at
//!   full pressure, samples 4 px apart, through the canvas centre (at zoom 1) or through a random
//!   point;
//!
//! both with radius 4-40 px, hard or soft (hardness 0-0.9) with even odds, opaque or translucent
//! (alpha 0.2-0.9) with even odds, and a random colour; "zooming" picks a log-uniform zoom in
//! 1..10^4 for each stroke, otherwise zoom 1. A seed gives the same strokes on every machine.

use glam::DVec2;
use rand::rngs::SmallRng;
use rand::{Rng as _, RngExt, SeedableRng};

use crate::color::Rgba;
use crate::stroke::{BrushKind, Sample, Stroke, StrokeBuilder, View};

/// Where a generated stroke is painted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Zooms {
    /// Every stroke at zoom 1.
    One,
    /// Each stroke at a log-uniform zoom in 1..10^4.
    UpTo1e4,
}

/// A seeded random number generator: the same numbers for the same seed on every machine.
pub struct Rng(SmallRng);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(SmallRng::seed_from_u64(seed))
    }

    /// 64 uniform bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in `[lo, hi)`; `lo` when the range is empty.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        if hi > lo {
            self.0.random_range(lo..hi)
        } else {
            lo
        }
    }

    /// Uniform in `0..n`; 0 when `n` is 0.
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { self.0.random_range(0..n) }
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.0.random_bool(p.clamp(0.0, 1.0))
    }

    /// Soft (hardness 0-0.9) with probability `soft_share`, otherwise hard.
    pub fn brush_kind(&mut self, soft_share: f64) -> BrushKind {
        if self.chance(1.0 - soft_share) {
            BrushKind::Hard
        } else {
            BrushKind::Soft {
                hardness: self.range(0.0, 0.9),
            }
        }
    }

    /// A random colour, opaque or translucent (alpha 0.2-0.9) with even odds.
    pub fn colour(&mut self) -> Rgba {
        let alpha = if self.chance(0.5) {
            1.0
        } else {
            self.range(0.2, 0.9) as f32
        };
        Rgba::new(
            self.range(0.0, 1.0) as f32,
            self.range(0.0, 1.0) as f32,
            self.range(0.0, 1.0) as f32,
            alpha,
        )
    }

    /// An index into `weights`, drawn in proportion to them (0 when they are all 0).
    pub fn weighted(&mut self, weights: &[u32]) -> usize {
        let total: u64 = weights.iter().map(|&w| u64::from(w)).sum();
        let mut x = self.below(total as usize) as u64;
        for (i, &w) in weights.iter().enumerate() {
            if x < u64::from(w) {
                return i;
            }
            x -= u64::from(w);
        }
        0
    }
}

/// A seeded generator of random strokes on a `size` x `size` canvas.
pub struct StrokeGen {
    rng: Rng,
    size: f64,
}

impl StrokeGen {
    pub fn new(seed: u64, size: f64) -> StrokeGen {
        StrokeGen {
            rng: Rng::new(seed),
            size,
        }
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        self.rng.range(lo, hi)
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.rng.chance(p)
    }

    /// A short stroke on a random walk somewhere on the canvas (see the module doc).
    pub fn short(&mut self, zooms: Zooms) -> Stroke {
        let zoom = self.zoom(zooms);
        let center = self.point();
        let n = self.range(15.0, 61.0) as usize;
        let mut p = DVec2::new(self.range(-300.0, 300.0), self.range(-250.0, 250.0));
        let mut heading = self.range(0.0, std::f64::consts::TAU);
        let step = self.range(2.0, 8.0);
        let samples: Vec<Sample> = (0..n)
            .map(|_| {
                heading += self.range(-0.4, 0.4);
                p += DVec2::new(heading.cos(), heading.sin()) * step;
                let q = center + p / zoom;
                Sample::with_pressure(q.x, q.y, self.range(0.5, 1.0))
            })
            .collect();
        self.brush().at(center, zoom).samples(samples)
    }

    /// A long stroke at full pressure (see the module doc): through the canvas centre at zoom 1,
    /// through a random point when zooming.
    pub fn long(&mut self, zooms: Zooms) -> Stroke {
        let zoom = self.zoom(zooms);
        let center = match zooms {
            Zooms::One => DVec2::splat(self.size / 2.0),
            Zooms::UpTo1e4 => self.point(),
        };
        let length = self.range(150.0, 2400.0);
        let heading = self.range(0.0, std::f64::consts::TAU);
        let bend = self.range(-1.0, 1.0) / length;
        let n = (length / 4.0).ceil() as usize + 1;
        // From -length/2 to +length/2 along the arc, so that the middle sample is the centre.
        let samples: Vec<Sample> = (0..n)
            .map(|i| {
                let s = (i as f64 / (n - 1) as f64 - 0.5) * length;
                let a = heading + bend * s;
                let q = center + DVec2::new(a.cos(), a.sin()) * s / zoom;
                Sample::new(q.x, q.y)
            })
            .collect();
        self.brush().at(center, zoom).samples(samples)
    }

    fn zoom(&mut self, zooms: Zooms) -> f64 {
        match zooms {
            Zooms::One => 1.0,
            Zooms::UpTo1e4 => 10f64.powf(self.range(0.0, 4.0)),
        }
    }

    fn point(&mut self) -> DVec2 {
        DVec2::new(self.range(0.0, self.size), self.range(0.0, self.size))
    }

    /// Radius 4-40 px, hard or soft, opaque or translucent, a random colour; the view is the
    /// default 1000 x 1000 window, placed by the caller.
    fn brush(&mut self) -> StrokeBuilder {
        let kind = self.rng.brush_kind(0.5);
        let color = self.rng.colour();
        StrokeBuilder::new(kind, self.range(4.0, 40.0), color).view(View::DEFAULT)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_gives_the_same_strokes_and_they_are_valid() {
        let mut a = StrokeGen::new(7, 1000.0);
        let mut b = StrokeGen::new(7, 1000.0);
        for zooms in [Zooms::One, Zooms::UpTo1e4] {
            for _ in 0..50 {
                let (s, t) = (a.short(zooms), b.short(zooms));
                assert_eq!(s, t);
                s.validate().expect("a valid stroke");
                assert!((15..=60).contains(&s.samples.len()));
                let l = a.long(zooms);
                assert_eq!(l, b.long(zooms));
                l.validate().expect("a valid stroke");
                assert!((4.0..40.0).contains(&l.brush.radius));
                assert!(l.samples.iter().all(|p| p.pressure == 1.0));
                // The middle sample is the stroke's centre, which is its view's centre.
                let mid = l.samples[l.samples.len() / 2].pos;
                assert!((mid - l.view.center).length() * l.view.zoom < 4.0);
                if zooms == Zooms::One {
                    assert_eq!(l.view.center, DVec2::splat(500.0));
                    assert_eq!(l.view.zoom, 1.0);
                } else {
                    assert!((1.0..1e4).contains(&l.view.zoom));
                }
            }
        }
        assert_ne!(
            StrokeGen::new(8, 1000.0).short(Zooms::One),
            StrokeGen::new(7, 1000.0).short(Zooms::One)
        );
    }

    #[test]
    fn the_generator_stays_in_its_ranges_and_follows_its_weights() {
        let mut rng = Rng::new(3);
        let mut counts = [0usize; 3];
        for _ in 0..3000 {
            let x = rng.range(-2.0, 5.0);
            assert!((-2.0..5.0).contains(&x));
            assert!(rng.below(7) < 7);
            counts[rng.weighted(&[1, 0, 2])] += 1;
        }
        assert_eq!(counts[1], 0);
        // 1:2 odds: about 1000 and 2000 of 3000.
        assert!((850..1150).contains(&counts[0]), "{counts:?}");
        assert_eq!(rng.below(0), 0);
        assert_eq!(rng.range(4.0, 4.0), 4.0);
        assert_eq!(Rng::new(9).next_u64(), Rng::new(9).next_u64());
    }
}
