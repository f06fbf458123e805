//! The page the vector exports (SVG, PDF) draw on, and the painting's triangles on it.
//!
//! A [`Frame`] is either the whole canvas, one document unit per canvas unit, or a view
//! (`--view CX,CY,ZOOM --size W,H`): then the document is `W x H` units, one per pixel of that
//! view, and every coordinate is taken relative to the view ([`View::to_screen`]), so a detail
//! painted at zoom 10^9 comes out as ordinary numbers with nothing lost to precision.
//!
//! [`pieces`] turns each triangle that reaches the frame into a [`Piece`]: its corners in
//! document coordinates, clipped to the frame grown by [`MARGIN`] (so that at deep zoom a
//! triangle a billion units across does not put a billion-unit coordinate in the file), and
//! its colour as the affine field it is (paper 3.4: corner colours interpolated linearly in
//! premultiplied space), so a clipped corner gets exactly the colour the painting has there.

use glam::DVec2;

use crate::canvas::Canvas;
use crate::render::RenderTri;
use crate::stroke::View;

/// How far past the frame triangles are kept, in document units: anti-aliasing at the page
/// edge sees the same colours as inside.
pub const MARGIN: f64 = 2.0;

/// Where the exported document lies on the canvas.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// `None`: the whole canvas, at one document unit per canvas unit.
    pub view: Option<View>,
    /// Document size in its units.
    pub width: f64,
    pub height: f64,
}

impl Frame {
    /// The whole canvas.
    pub fn whole(canvas: &Canvas) -> Frame {
        Frame {
            view: None,
            width: canvas.width(),
            height: canvas.height(),
        }
    }

    /// The part of the canvas `view` shows, one document unit per view pixel.
    pub fn of_view(view: View) -> Frame {
        Frame {
            view: Some(view),
            width: f64::from(view.width),
            height: f64::from(view.height),
        }
    }

    /// A canvas point in document coordinates.
    pub fn to_doc(&self, p: DVec2) -> DVec2 {
        match &self.view {
            Some(v) => v.to_screen(p),
            None => p,
        }
    }

    /// Document units per canvas unit.
    pub fn scale(&self) -> f64 {
        self.view.map_or(1.0, |v| v.zoom)
    }
}

/// A colour field that is affine over the plane: premultiplied RGBA
/// `at(x) = base + gx * (x - origin).x + gy * (x - origin).y`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Field {
    pub origin: DVec2,
    pub base: [f64; 4],
    pub gx: [f64; 4],
    pub gy: [f64; 4],
}

impl Field {
    /// The field of a triangle with corners `p` and premultiplied corner colours `q`; `None` for
    /// a degenerate triangle (no area, nothing to draw).
    pub fn of_triangle(p: [DVec2; 3], q: [[f64; 4]; 3]) -> Option<Field> {
        let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
        let det = e1.perp_dot(e2);
        if !det.is_finite() || det == 0.0 {
            return None;
        }
        // G [e1 e2] = [d1 d2], so G = [d1 d2] [e1 e2]^-1.
        let (mut gx, mut gy) = ([0.0; 4], [0.0; 4]);
        for i in 0..4 {
            let (d1, d2) = (q[1][i] - q[0][i], q[2][i] - q[0][i]);
            gx[i] = (d1 * e2.y - d2 * e1.y) / det;
            gy[i] = (d2 * e1.x - d1 * e2.x) / det;
        }
        Some(Field {
            origin: p[0],
            base: q[0],
            gx,
            gy,
        })
    }

    /// The premultiplied colour at `x`.
    pub fn at(&self, x: DVec2) -> [f64; 4] {
        let d = x - self.origin;
        std::array::from_fn(|i| self.base[i] + self.gx[i] * d.x + self.gy[i] * d.y)
    }

    /// The colour's change along the unit direction `u`, per document unit.
    pub fn along(&self, u: DVec2) -> [f64; 4] {
        std::array::from_fn(|i| self.gx[i] * u.x + self.gy[i] * u.y)
    }

    /// Whether the colour does not change at all.
    pub fn is_flat(&self) -> bool {
        self.gx.iter().chain(&self.gy).all(|&g| g == 0.0)
    }
}

/// One triangle of the painting on the page: a convex polygon in document coordinates
/// (counter-clockwise in the y-down document, three corners unless clipped) and its colour.
#[derive(Clone, Debug, PartialEq)]
pub struct Piece {
    pub poly: Vec<DVec2>,
    pub field: Field,
    /// The triangle's own premultiplied corner colours when `poly` is the whole triangle
    /// (unclipped): exact, where the field evaluated at a corner of a sliver is not.
    pub corners: Option<[[f64; 4]; 3]>,
}

impl Piece {
    /// The premultiplied colour at corner `k` of `poly`.
    pub fn at_corner(&self, k: usize) -> [f64; 4] {
        match self.corners {
            Some(q) if k < 3 => q[k],
            _ => self.field.at(self.poly[k]),
        }
    }
}

/// Every triangle of `tris` that reaches `frame` (grown by [`MARGIN`]), clipped to it, in order.
pub fn pieces<'a>(tris: &'a [RenderTri], frame: &'a Frame) -> impl Iterator<Item = Piece> + 'a {
    let lo = DVec2::splat(-MARGIN);
    let hi = DVec2::new(frame.width, frame.height) + MARGIN;
    tris.iter().filter_map(move |t| {
        let p = t.p.map(|p| frame.to_doc(p));
        let q = t.c.map(|c| c.premultiplied().map(f64::from));
        let (min, max) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
        if max.x < lo.x || max.y < lo.y || min.x > hi.x || min.y > hi.y {
            return None;
        }
        let field = Field::of_triangle(p, q)?;
        let mut poly = p.to_vec();
        let mut corners = Some(q);
        if min.x < lo.x || min.y < lo.y || max.x > hi.x || max.y > hi.y {
            for (n, c) in [
                (DVec2::new(-1.0, 0.0), -lo.x),
                (DVec2::new(0.0, -1.0), -lo.y),
                (DVec2::new(1.0, 0.0), hi.x),
                (DVec2::new(0.0, 1.0), hi.y),
            ] {
                poly = clip(&poly, n, c);
            }
            if poly.len() < 3 {
                return None;
            }
            corners = None;
        }
        Some(Piece {
            poly,
            field,
            corners,
        })
    })
}

/// The part of the convex polygon `poly` where `n . x <= c` (Sutherland-Hodgman, one edge).
pub fn clip(poly: &[DVec2], n: DVec2, c: f64) -> Vec<DVec2> {
    let mut out = Vec::with_capacity(poly.len() + 1);
    for (i, &a) in poly.iter().enumerate() {
        let b = poly[(i + 1) % poly.len()];
        let (da, db) = (n.dot(a) - c, n.dot(b) - c);
        if da <= 0.0 {
            out.push(a);
        }
        if (da < 0.0 && db > 0.0) || (da > 0.0 && db < 0.0) {
            out.push(a + (b - a) * (da / (da - db)));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::color::Rgba;

    #[test]
    fn the_field_reproduces_the_corner_colours() {
        let p = [
            DVec2::new(1.0, 2.0),
            DVec2::new(11.0, 3.0),
            DVec2::new(4.0, 9.0),
        ];
        let q = [
            [0.1, 0.2, 0.3, 0.5],
            [0.9, 0.0, 0.1, 1.0],
            [0.0, 0.5, 0.5, 0.5],
        ];
        let f = Field::of_triangle(p, q).unwrap();
        for (pk, qk) in p.iter().zip(&q) {
            let at = f.at(*pk);
            assert!(
                (0..4).all(|i| (at[i] - qk[i]).abs() < 1e-12),
                "{at:?} {qk:?}"
            );
        }
        assert!(Field::of_triangle([p[0], p[1], p[0] * 2.0 - p[1]], q).is_none());
    }

    #[test]
    fn clipping_keeps_the_inside() {
        let square = [
            DVec2::new(0.0, 0.0),
            DVec2::new(4.0, 0.0),
            DVec2::new(4.0, 4.0),
            DVec2::new(0.0, 4.0),
        ];
        let half = clip(&square, DVec2::new(1.0, 0.0), 1.0);
        assert_eq!(
            half,
            [
                DVec2::new(0.0, 0.0),
                DVec2::new(1.0, 0.0),
                DVec2::new(1.0, 4.0),
                DVec2::new(0.0, 4.0)
            ]
        );
        assert!(clip(&square, DVec2::new(1.0, 0.0), -1.0).is_empty());
    }

    #[test]
    fn a_view_keeps_only_what_it_sees_in_small_numbers() {
        let canvas = Canvas::blank(1000.0, 1000.0, Rgba::WHITE).unwrap();
        let view = View {
            center: DVec2::new(500.0, 500.0),
            zoom: 1e9,
            width: 100,
            height: 50,
        };
        let frame = Frame::of_view(view);
        let tris = canvas.triangulation().triangles();
        let all: Vec<Piece> = pieces(tris, &frame).collect();
        assert!(!all.is_empty() && all.len() <= tris.len());
        for piece in &all {
            for p in &piece.poly {
                assert!(p.x >= -MARGIN - 1e-6 && p.x <= 100.0 + MARGIN + 1e-6, "{p}");
                assert!(p.y >= -MARGIN - 1e-6 && p.y <= 50.0 + MARGIN + 1e-6, "{p}");
                let c = piece.field.at(*p);
                assert!((c[0] - 1.0).abs() < 1e-9 && (c[3] - 1.0).abs() < 1e-9);
            }
        }
        let whole: Vec<Piece> = pieces(tris, &Frame::whole(&canvas)).collect();
        assert_eq!(whole.len(), tris.len());
        assert!(whole.iter().all(|p| p.poly.len() == 3));
    }
}
