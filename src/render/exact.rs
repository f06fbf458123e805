//! Exact orientation test on f64 points, for the rasterizer's inside tests.
//!
//! The rasterizer decides "is this sample inside this triangle edge" with these tests, so the
//! answer is the sign of the *exact* determinant of the (already rounded) f64 pixel coordinates:
//! two triangles sharing an edge always see a sample on opposite sides, and a sample exactly on
//! the edge is settled by the tie rule alone. The exact part is Shewchuk's adaptive predicate
//! from the `robust` crate; the rasterizer inlines the cheap filter itself (with
//! [`CCW_ERRBOUND_A`]) because it evaluates edge functions incrementally along a row.

use glam::DVec2;

/// Half an ulp of 1.0 (Shewchuk's `epsilon`).
const EPS: f64 = f64::EPSILON * 0.5;
/// Relative error bound of the plain f64 evaluation of the orientation determinant.
pub(crate) const CCW_ERRBOUND_A: f64 = (3.0 + 16.0 * EPS) * EPS;

/// Sign (1, 0 or -1) of `(b - a) x (p - a)`: positive when `p` lies to the left of `a -> b`
/// (counter-clockwise in x-right, y-up axes). Exact for finite inputs whose pairwise products
/// neither overflow nor underflow (pixel coordinates between about 1e-140 and 1e150).
#[inline]
pub fn orient2d_sign(a: DVec2, b: DVec2, p: DVec2) -> i8 {
    let l = (b.x - a.x) * (p.y - a.y);
    let r = (b.y - a.y) * (p.x - a.x);
    let det = l - r;
    let bound = CCW_ERRBOUND_A * (l.abs() + r.abs());
    if det > bound {
        1
    } else if det < -bound {
        -1
    } else {
        orient2d_exact(a, b, p)
    }
}

/// The exact sign of the orientation determinant. Slow path of [`orient2d_sign`].
#[cold]
pub fn orient2d_exact(a: DVec2, b: DVec2, p: DVec2) -> i8 {
    let c = |q: DVec2| robust::Coord { x: q.x, y: q.y };
    let det = robust::orient2d(c(a), c(b), c(p));
    if det > 0.0 {
        1
    } else if det < 0.0 {
        -1
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact determinant for integer coordinates.
    fn det_i128(a: (i64, i64), b: (i64, i64), p: (i64, i64)) -> i128 {
        (b.0 - a.0) as i128 * (p.1 - a.1) as i128 - (b.1 - a.1) as i128 * (p.0 - a.0) as i128
    }

    #[test]
    fn matches_integer_arithmetic() {
        // A small deterministic generator; coordinates up to 2^52 so that the f64 values are
        // exact integers and the plain f64 determinant is often wrong or zero.
        let mut s = 0x9e3779b97f4a7c15u64;
        let mut next = |bits: u32| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> (64 - bits)) as i64 - (1i64 << (bits - 1))
        };
        for i in 0..20000 {
            let bits = [8, 30, 52][i % 3];
            let a = (next(bits), next(bits));
            let b = (next(bits), next(bits));
            // Points on or next to the line through a and b.
            let t = next(4);
            let mut p = (a.0 + (b.0 - a.0) / 8 * t, a.1 + (b.1 - a.1) / 8 * t);
            if i % 2 == 0 {
                p.0 += next(2);
            }
            let f = |q: (i64, i64)| DVec2::new(q.0 as f64, q.1 as f64);
            let want = det_i128(a, b, p).signum() as i8;
            assert_eq!(orient2d_exact(f(a), f(b), f(p)), want, "{a:?} {b:?} {p:?}");
            assert_eq!(orient2d_sign(f(a), f(b), f(p)), want, "{a:?} {b:?} {p:?}");
        }
    }

    #[test]
    fn nearly_collinear_fractions() {
        // p on the segment from a to b up to rounding: only the exact test knows the side.
        let a = DVec2::new(0.1, 0.1);
        let b = DVec2::new(1e15 + 0.3, 1e15 + 0.7);
        for k in 0..1000 {
            let t = k as f64 / 1000.0;
            let p = a + (b - a) * t;
            let s = orient2d_sign(a, b, p);
            assert_eq!(s, orient2d_exact(a, b, p));
            // Antisymmetry holds exactly.
            assert_eq!(orient2d_sign(b, a, p), -s);
            assert_eq!(orient2d_sign(p, b, a), -s);
        }
        assert_eq!(orient2d_sign(DVec2::ZERO, DVec2::ONE, DVec2::splat(0.5)), 0);
    }
}
