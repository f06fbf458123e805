//! Colours: straight-alpha RGBA in sRGB values, composited with the ordinary "over" operator.
//!
//! The model stores straight (non-premultiplied) colour, as the paper and every painting program's
//! colour picker do. Interpolation across a triangle happens in *premultiplied* space
//! ([`Rgba::premultiplied`]), so a gradient from opaque red to fully transparent never darkens
//! through black. Compositing is done in sRGB values without linearisation, matching the default
//! blending of Krita and Photoshop ("regular RGB alpha blending", paper 5.2).

use serde::{Deserialize, Serialize};

/// A straight-alpha colour, each channel in `[0, 1]`.
#[derive(
    Clone, Copy, Debug, PartialEq, Serialize, Deserialize, bincode::Encode, bincode::Decode,
)]
pub struct Rgba(pub [f32; 4]);

impl Rgba {
    pub const TRANSPARENT: Rgba = Rgba([0.0, 0.0, 0.0, 0.0]);
    pub const WHITE: Rgba = Rgba([1.0, 1.0, 1.0, 1.0]);
    pub const BLACK: Rgba = Rgba([0.0, 0.0, 0.0, 1.0]);

    pub fn new(r: f32, g: f32, b: f32, a: f32) -> Rgba {
        Rgba([r, g, b, a])
    }

    pub fn alpha(self) -> f32 {
        self.0[3]
    }

    /// True when every channel is finite and within `[0, 1]`.
    pub fn is_valid(self) -> bool {
        self.0
            .iter()
            .all(|c| c.is_finite() && (0.0..=1.0).contains(c))
    }

    /// This colour with its alpha multiplied by `coverage` (a brush's alpha field).
    pub fn with_coverage(self, coverage: f32) -> Rgba {
        let [r, g, b, a] = self.0;
        Rgba([r, g, b, a * coverage.clamp(0.0, 1.0)])
    }

    /// `self` composited over `dst` ("source over").
    pub fn over(self, dst: Rgba) -> Rgba {
        let sa = self.alpha();
        if sa <= 0.0 {
            return dst;
        }
        if sa >= 1.0 {
            return self;
        }
        let da = dst.alpha() * (1.0 - sa);
        let a = sa + da;
        if a <= 0.0 {
            return Rgba::TRANSPARENT;
        }
        let mut out = [0.0; 4];
        for (i, o) in out.iter_mut().take(3).enumerate() {
            *o = ((self.0[i] * sa + dst.0[i] * da) / a).clamp(0.0, 1.0);
        }
        out[3] = a.clamp(0.0, 1.0);
        Rgba(out)
    }

    /// Premultiplied `[r*a, g*a, b*a, a]`, the space colours are interpolated in.
    pub fn premultiplied(self) -> [f32; 4] {
        let [r, g, b, a] = self.0;
        [r * a, g * a, b * a, a]
    }

    /// Back from premultiplied space; a fully transparent colour becomes [`Rgba::TRANSPARENT`].
    pub fn from_premultiplied(p: [f32; 4]) -> Rgba {
        let a = p[3].clamp(0.0, 1.0);
        if a <= 0.0 {
            return Rgba::TRANSPARENT;
        }
        Rgba([
            (p[0] / a).clamp(0.0, 1.0),
            (p[1] / a).clamp(0.0, 1.0),
            (p[2] / a).clamp(0.0, 1.0),
            a,
        ])
    }

    /// Weighted sum of colours in premultiplied space (weights need not be normalised here;
    /// barycentric weights sum to one).
    pub fn mix(colors: &[Rgba], weights: &[f64]) -> Rgba {
        let mut acc = [0.0f64; 4];
        for (c, w) in colors.iter().zip(weights) {
            let p = c.premultiplied();
            for i in 0..4 {
                acc[i] += p[i] as f64 * w;
            }
        }
        Rgba::from_premultiplied(acc.map(|v| v as f32))
    }

    /// 8-bit straight RGBA, rounded.
    pub fn to_rgba8(self) -> [u8; 4] {
        self.0.map(|c| (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8)
    }

    /// Largest per-channel difference, in units of 1/255.
    pub fn max_diff_255(self, other: Rgba) -> f32 {
        (0..4)
            .map(|i| (self.0[i] - other.0[i]).abs() * 255.0)
            .fold(0.0, f32::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn over_opaque_replaces() {
        let red = Rgba::new(1.0, 0.0, 0.0, 1.0);
        assert_eq!(red.over(Rgba::WHITE), red);
    }

    #[test]
    fn over_translucent_blends_in_straight_alpha() {
        let half_red = Rgba::new(1.0, 0.0, 0.0, 0.5);
        let blue = Rgba::new(0.0, 0.0, 1.0, 1.0);
        assert_eq!(half_red.over(blue), Rgba::new(0.5, 0.0, 0.5, 1.0));
        // Over a transparent canvas the source comes through unchanged.
        assert_eq!(half_red.over(Rgba::TRANSPARENT), half_red);
        // Two half-transparent layers give 75% alpha.
        let c = half_red.over(Rgba::new(0.0, 0.0, 1.0, 0.5));
        assert!((c.alpha() - 0.75).abs() < 1e-6);
        assert!((c.0[0] - 2.0 / 3.0).abs() < 1e-6);
    }

    #[test]
    fn zero_alpha_source_is_identity() {
        let c = Rgba::new(0.2, 0.3, 0.4, 0.7);
        assert_eq!(Rgba::new(1.0, 0.0, 0.0, 0.0).over(c), c);
    }

    #[test]
    fn mix_interpolates_premultiplied() {
        let red = Rgba::new(1.0, 0.0, 0.0, 1.0);
        let mid = Rgba::mix(&[red, Rgba::TRANSPARENT], &[0.5, 0.5]);
        // Premultiplied interpolation keeps the hue: half-transparent red, not dark red.
        assert_eq!(mid, Rgba::new(1.0, 0.0, 0.0, 0.5));
    }
}
