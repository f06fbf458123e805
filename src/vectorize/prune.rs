//! Crossing-free greedy pruning of the dense marching-squares loops (paper 4.1).
//!
//! Every loop is walked from an anchor; the next anchor is the farthest vertex such that
//! * every elided vertex lies within the tolerance of the chord anchor -> candidate,
//! * no elided vertex is pinned (a vertex where the contour joins or leaves the canvas border),
//! * the chord neither crosses nor touches any other current segment of any loop (found through
//!   a uniform bucket grid; orientation tests with a floating-point error bound, where an
//!   uncertain answer counts as "touches", so a doubtful case keeps the vertex), and
//! * no vertex of anything else lies inside the sliver between the elided chain and the chord
//!   (so a small loop cannot end up on the wrong side of a pruned one).
//!
//! Candidates come from an angular cone (the directions from the anchor that pass within the
//! tolerance of every vertex so far), the exact checks run only on the cone's farthest
//! candidate and on a few shorter ones if it fails. All geometry is computed on the delivered
//! canvas coordinates (differences, scaled by the zoom into local pixels), so what is checked
//! is exactly what the compositor receives.

use glam::DVec2;

use crate::stroke::distance_to_segment;

use super::Level;

/// Vertex-to-chord tolerance, in grid steps (the paper's 0.5 pixel).
pub(crate) const TOLERANCE_STEPS: f64 = 0.5;
/// Loops with less area than this, in grid cells, are dropped.
pub(crate) const MIN_AREA_CELLS: f64 = 0.05;
/// Longest run of vertices one chord may replace.
const MAX_RUN: usize = 4096;
/// Relative error bound of [`orient`] (Shewchuk's `ccwerrboundA` is 3.33e-16; this is looser).
const ORIENT_EPS: f64 = 1e-15;

pub(crate) struct Params {
    pub zoom: f64,
    /// Grid step in local pixels.
    pub h: f64,
    pub canvas: DVec2,
}

/// Sign of the turn a -> b -> c, or None when it is zero or within rounding error.
fn orient(a: DVec2, b: DVec2, c: DVec2) -> Option<bool> {
    let l = (b.x - a.x) * (c.y - a.y);
    let r = (b.y - a.y) * (c.x - a.x);
    let det = l - r;
    let bound = ORIENT_EPS * (l.abs() + r.abs());
    if det > bound {
        Some(true)
    } else if det < -bound {
        Some(false)
    } else {
        None
    }
}

/// Whether closed segments ab and cd may share a point (true when in doubt).
fn may_touch(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let (o1, o2) = (orient(a, b, c), orient(a, b, d));
    if o1.is_some() && o1 == o2 {
        return false;
    }
    let (o3, o4) = (orient(c, d, a), orient(c, d, b));
    if o3.is_some() && o3 == o4 {
        return false;
    }
    if o1.is_some() && o2.is_some() && o3.is_some() && o4.is_some() {
        return true; // proper crossing
    }
    // Near-collinear: overlap of the closed boxes decides, conservatively.
    a.x.min(b.x) <= c.x.max(d.x)
        && c.x.min(d.x) <= a.x.max(b.x)
        && a.y.min(b.y) <= c.y.max(d.y)
        && c.y.min(d.y) <= a.y.max(b.y)
}

/// Whether segments s->t and s->u, which share `s`, may overlap beyond it.
fn may_overlap(s: DVec2, t: DVec2, u: DVec2) -> bool {
    orient(s, t, u).is_none() && (t - s).dot(u - s) > 0.0
}

/// Signed shoelace area of a loop, in the units of `scale * (p - p0)`.
pub(crate) fn signed_area(pts: &[DVec2], scale: f64) -> f64 {
    let Some(&o) = pts.first() else { return 0.0 };
    let n = pts.len();
    (0..n)
        .map(|i| ((pts[i] - o) * scale).perp_dot((pts[(i + 1) % n] - o) * scale))
        .sum::<f64>()
        * 0.5
}

/// Uniform bucket grid over segments, with lazy deletion (an entry `(s, t)` is current only
/// while `t` is still the successor of `s`).
struct Buckets {
    origin: DVec2,
    /// Bucket coordinates per canvas unit.
    scale: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<(u32, u32)>>,
}

impl Buckets {
    fn to_cell(&self, p: DVec2) -> DVec2 {
        (p - self.origin) * self.scale
    }

    /// Calls `f` for every bucket that may hold a point within `e` bucket units of segment ab.
    fn for_cells(&self, a: DVec2, b: DVec2, e: f64, mut f: impl FnMut(usize)) {
        let (u0, u1) = (self.to_cell(a), self.to_cell(b));
        let clamp = |v: f64, n: usize| (v.floor().max(0.0) as usize).min(n - 1);
        let (xmin, xmax) = (u0.x.min(u1.x) - e, u0.x.max(u1.x) + e);
        let (c0, c1) = (clamp(xmin, self.nx), clamp(xmax, self.nx));
        let dx = u1.x - u0.x;
        for cx in c0..=c1 {
            let (sx0, sx1) = ((cx as f64).max(xmin) - e, ((cx + 1) as f64).min(xmax) + e);
            let (ylo, yhi) = if dx.abs() < 1e-9 {
                (u0.y.min(u1.y), u0.y.max(u1.y))
            } else {
                let t0 = ((sx0 - u0.x) / dx).clamp(0.0, 1.0);
                let t1 = ((sx1 - u0.x) / dx).clamp(0.0, 1.0);
                let (y0, y1) = (u0.y + (u1.y - u0.y) * t0, u0.y + (u1.y - u0.y) * t1);
                (y0.min(y1), y0.max(y1))
            };
            let (r0, r1) = (clamp(ylo - e, self.ny), clamp(yhi + e, self.ny));
            for cy in r0..=r1 {
                f(cy * self.nx + cx);
            }
        }
    }
}

/// Bits of the canvas border lines a point lies on exactly: x=0, x=w, y=0, y=h.
fn border_mask(p: DVec2, canvas: DVec2) -> u8 {
    u8::from(p.x == 0.0)
        | u8::from(p.x == canvas.x) << 1
        | u8::from(p.y == 0.0) << 2
        | u8::from(p.y == canvas.y) << 3
}

struct Pruner {
    zoom: f64,
    tol: f64,
    pos: Vec<DVec2>,
    mask: Vec<u8>,
    next: Vec<u32>,
    prev: Vec<u32>,
    alive: Vec<bool>,
    pinned: Vec<bool>,
    loop_of: Vec<u32>,
    level: Vec<Level>,
    count: Vec<usize>,
    buckets: Buckets,
    /// Bucket margin for queries: the tolerance plus slack, bucket units.
    query_margin: f64,
    stamp: u32,
    chain_mark: Vec<u32>,
    seen_seg: Vec<u32>,
    seen_pt: Vec<u32>,
    chain: Vec<u32>,
    points: Vec<u32>,
}

const INSERT_MARGIN: f64 = 1e-3;

impl Pruner {
    fn insert(&mut self, s: u32, t: u32) {
        let (a, b) = (self.pos[s as usize], self.pos[t as usize]);
        let mut cells = Vec::new();
        self.buckets
            .for_cells(a, b, INSERT_MARGIN, |c| cells.push(c));
        for c in cells {
            self.buckets.cells[c].push((s, t));
        }
    }

    /// Local pixels of `v` relative to `o`.
    fn local(&self, v: u32, o: DVec2) -> DVec2 {
        (self.pos[v as usize] - o) * self.zoom
    }

    /// Farthest step count the cone allows from anchor `i`, not past `stop` or a pinned vertex.
    fn scan(&self, i: u32, stop: u32, max_k: usize) -> usize {
        let a = self.pos[i as usize];
        let mut cone: Option<(f64, f64, f64)> = None; // (theta0, lo, hi)
        let mut best = 1;
        let mut v = self.next[i as usize];
        let mut k = 1;
        loop {
            let d = self.local(v, a);
            let len = d.length();
            if k >= 2 {
                let ok = match cone {
                    None => true,
                    Some((t0, lo, hi)) => {
                        let off = wrap(d.y.atan2(d.x) - t0);
                        len > 0.0 && off >= lo && off <= hi
                    }
                };
                if ok {
                    best = k;
                }
            }
            if v == stop || self.pinned[v as usize] || k >= max_k {
                break;
            }
            if len > self.tol {
                let phi = d.y.atan2(d.x);
                let w = (self.tol / len).asin();
                cone = match cone {
                    None => Some((phi, -w, w)),
                    Some((t0, lo, hi)) => {
                        let off = wrap(phi - t0);
                        let (lo, hi) = (lo.max(off - w), hi.min(off + w));
                        if lo > hi {
                            break;
                        }
                        Some((t0, lo, hi))
                    }
                };
            }
            v = self.next[v as usize];
            k += 1;
        }
        best
    }

    /// Whether replacing the `k` segments from `i` by the chord `i -> next^k(i)` is allowed.
    fn chord_ok(&mut self, i: u32, k: usize) -> bool {
        self.chain.clear();
        let mut v = i;
        self.chain.push(v);
        for _ in 0..k {
            v = self.next[v as usize];
            self.chain.push(v);
        }
        let j = v;
        let (pa, pb) = (self.pos[i as usize], self.pos[j as usize]);
        let b = self.local(j, pa);
        for &m in &self.chain[1..k] {
            if self.pinned[m as usize]
                || distance_to_segment(self.local(m, pa), DVec2::ZERO, b) > self.tol
            {
                return false;
            }
        }
        self.stamp = self.stamp.wrapping_add(1);
        let stamp = self.stamp;
        for &m in &self.chain {
            self.chain_mark[m as usize] = stamp;
        }
        let mut cells = Vec::new();
        self.buckets
            .for_cells(pa, pb, self.query_margin, |c| cells.push(c));
        self.points.clear();
        let my_level = self.level[self.loop_of[i as usize] as usize];
        for c in cells {
            for e in 0..self.buckets.cells[c].len() {
                let (s, t) = self.buckets.cells[c][e];
                let (su, tu) = (s as usize, t as usize);
                if !self.alive[su] || self.next[su] != t || self.seen_seg[su] == stamp {
                    continue;
                }
                self.seen_seg[su] = stamp;
                for p in [s, t] {
                    if self.chain_mark[p as usize] != stamp && self.seen_pt[p as usize] != stamp {
                        self.seen_pt[p as usize] = stamp;
                        self.points.push(p);
                    }
                }
                if self.chain_mark[su] == stamp && s != j {
                    continue; // a segment of the chain being replaced
                }
                let (ps, pt) = (self.pos[su], self.pos[tu]);
                let conflict = if s == j {
                    may_overlap(pb, pa, pt)
                } else if t == i {
                    may_overlap(pa, pb, ps)
                } else if self.level[self.loop_of[su] as usize] != my_level
                    && self.border_contact(i, j, s, t)
                {
                    false
                } else {
                    may_touch(pa, pb, ps, pt)
                };
                if conflict {
                    return false;
                }
            }
        }
        // Nothing may lie in the sliver between the chain and the chord.
        for n in 0..self.points.len() {
            let x = self.local(self.points[n], pa);
            if distance_to_segment(x, DVec2::ZERO, b) <= self.tol * 1.01
                && self.in_chain_polygon(x, pa)
            {
                return false;
            }
        }
        true
    }

    /// Contact between the chord and a segment of the other level that is inherent to clipping:
    /// both on one canvas border line, or one on a border line and the other ending on it.
    fn border_contact(&self, i: u32, j: u32, s: u32, t: u32) -> bool {
        let m = |v: u32| self.mask[v as usize];
        let on_chord = m(i) & m(j);
        let on_other = m(s) & m(t);
        on_chord & on_other != 0 || on_chord & (m(s) | m(t)) != 0 || on_other & (m(i) | m(j)) != 0
    }

    /// Crossing-number test of local point `x` against the polygon chain + closing chord.
    fn in_chain_polygon(&self, x: DVec2, o: DVec2) -> bool {
        let n = self.chain.len();
        let mut inside = false;
        let mut p = self.local(self.chain[n - 1], o);
        for &v in &self.chain {
            let q = self.local(v, o);
            if (p.y > x.y) != (q.y > x.y) {
                let xi = p.x + (x.y - p.y) * (q.x - p.x) / (q.y - p.y);
                if x.x < xi {
                    inside = !inside;
                }
            }
            p = q;
        }
        inside
    }

    fn commit(&mut self, i: u32, k: usize) -> u32 {
        let mut v = self.next[i as usize];
        for _ in 1..k {
            self.alive[v as usize] = false;
            v = self.next[v as usize];
        }
        self.next[i as usize] = v;
        self.prev[v as usize] = i;
        self.count[self.loop_of[i as usize] as usize] -= k - 1;
        self.insert(i, v);
        v
    }

    /// One greedy step from anchor `i`; returns the next anchor.
    fn step(&mut self, i: u32, stop: u32) -> u32 {
        let count = self.count[self.loop_of[i as usize] as usize];
        let max_k = count.saturating_sub(2).min(MAX_RUN);
        if max_k < 2 {
            return self.next[i as usize];
        }
        let mut k = self.scan(i, stop, max_k);
        while k >= 2 {
            if self.chord_ok(i, k) {
                return self.commit(i, k);
            }
            k -= if k > 8 { k / 4 } else { 1 };
        }
        self.next[i as usize]
    }

    /// Prunes the loop through `start`; returns a vertex still on it.
    fn prune_loop(&mut self, start: u32) -> u32 {
        let mut i = start;
        loop {
            let j = self.step(i, start);
            if j == start {
                break;
            }
            i = j;
        }
        // The start vertex itself may go too.
        let l = self.loop_of[start as usize] as usize;
        if !self.pinned[start as usize] && self.count[l] > 3 {
            let p = self.prev[start as usize];
            if self.chord_ok(p, 2) {
                return self.commit(p, 2);
            }
        }
        start
    }
}

fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let a = a % TAU;
    if a > PI {
        a - TAU
    } else if a <= -PI {
        a + TAU
    } else {
        a
    }
}

/// Prunes `loops` (canvas units, dense, each simple and none touching another except along the
/// canvas border between the levels) and drops loops below [`MIN_AREA_CELLS`].
pub(crate) fn prune(loops: Vec<(Level, Vec<DVec2>)>, params: &Params) -> Vec<(Level, Vec<DVec2>)> {
    let zoom = params.zoom;
    let min_area = MIN_AREA_CELLS * params.h * params.h;
    let loops: Vec<_> = loops
        .into_iter()
        .filter(|(_, p)| p.len() >= 3 && signed_area(p, zoom).abs() >= min_area)
        .collect();
    if loops.is_empty() {
        return loops;
    }
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for p in loops.iter().flat_map(|(_, p)| p) {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    // Buckets of 8 steps, at most 2^20 of them.
    let extent = (hi - lo) * zoom;
    let mut bucket = 8.0 * params.h;
    while (extent.x / bucket + 1.0) * (extent.y / bucket + 1.0) > (1u64 << 20) as f64 {
        bucket *= 2.0;
    }
    let nbx = (extent.x / bucket).floor() as usize + 1;
    let nby = (extent.y / bucket).floor() as usize + 1;
    let n: usize = loops.iter().map(|(_, p)| p.len()).sum();
    let tol = TOLERANCE_STEPS * params.h;
    let mut pr = Pruner {
        zoom,
        tol,
        pos: Vec::with_capacity(n),
        mask: Vec::with_capacity(n),
        next: Vec::with_capacity(n),
        prev: Vec::with_capacity(n),
        alive: vec![true; n],
        pinned: Vec::with_capacity(n),
        loop_of: Vec::with_capacity(n),
        level: Vec::new(),
        count: Vec::new(),
        buckets: Buckets {
            origin: lo,
            scale: zoom / bucket,
            nx: nbx,
            ny: nby,
            cells: vec![Vec::new(); nbx * nby],
        },
        query_margin: tol / bucket + INSERT_MARGIN,
        stamp: 0,
        chain_mark: vec![0; n],
        seen_seg: vec![0; n],
        seen_pt: vec![0; n],
        chain: Vec::new(),
        points: Vec::new(),
    };
    let mut starts = Vec::new();
    for (l, (level, pts)) in loops.iter().enumerate() {
        let base = pr.pos.len() as u32;
        let m = pts.len() as u32;
        for (k, &p) in pts.iter().enumerate() {
            let k = k as u32;
            pr.pos.push(p);
            pr.mask.push(border_mask(p, params.canvas));
            pr.next.push(base + (k + 1) % m);
            pr.prev.push(base + (k + m - 1) % m);
            pr.loop_of.push(l as u32);
        }
        for k in 0..m {
            let v = (base + k) as usize;
            let own = pr.mask[v];
            let pinned =
                own != 0 && own & pr.mask[pr.prev[v] as usize] & pr.mask[pr.next[v] as usize] == 0;
            pr.pinned.push(pinned);
        }
        let start = (base..base + m)
            .find(|&v| pr.pinned[v as usize])
            .unwrap_or(base);
        pr.level.push(*level);
        pr.count.push(pts.len());
        starts.push(start);
    }
    for v in 0..n as u32 {
        pr.insert(v, pr.next[v as usize]);
    }
    for s in starts.iter_mut() {
        *s = pr.prune_loop(*s);
    }
    let mut out = Vec::new();
    for (l, (level, dense)) in loops.iter().enumerate() {
        let mut pts = Vec::with_capacity(pr.count[l]);
        let mut v = starts[l];
        loop {
            pts.push(pr.pos[v as usize]);
            v = pr.next[v as usize];
            if v == starts[l] {
                break;
            }
        }
        let area = signed_area(&pts, zoom);
        let before = signed_area(dense, zoom);
        if pts.len() >= 3 && area.abs() >= min_area && (area > 0.0) == (before > 0.0) {
            out.push((*level, pts));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> Params {
        Params {
            zoom: 1.0,
            h: 1.0,
            canvas: DVec2::new(100.0, 100.0),
        }
    }

    fn square(x0: f64, y0: f64, side: f64, per_side: usize, ccw: bool) -> Vec<DVec2> {
        let mut pts = Vec::new();
        let corners = [
            DVec2::new(x0, y0),
            DVec2::new(x0 + side, y0),
            DVec2::new(x0 + side, y0 + side),
            DVec2::new(x0, y0 + side),
        ];
        for c in 0..4 {
            let (a, b) = (corners[c], corners[(c + 1) % 4]);
            for k in 0..per_side {
                pts.push(a.lerp(b, k as f64 / per_side as f64));
            }
        }
        if !ccw {
            pts.reverse();
        }
        pts
    }

    #[test]
    fn collinear_runs_collapse_to_corners() {
        let out = prune(
            vec![(Level::Outer, square(10.0, 10.0, 20.0, 20, true))],
            &params(),
        );
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].1.len(), 4);
        assert!((signed_area(&out[0].1, 1.0) - 400.0).abs() < 1e-9);
    }

    #[test]
    fn a_nearby_loop_blocks_the_chord() {
        // A straight bottom edge with a 0.45-step dip outwards between x=28 and x=32 (alone it
        // would be elided), and a hole sitting in the dip, between it and the chord y=10.
        let dip = |x: f64| {
            if (29.0..=31.0).contains(&x) {
                9.55
            } else {
                10.0
            }
        };
        let mut outer: Vec<DVec2> = (0..=40)
            .map(|k| DVec2::new(10.0 + k as f64, dip(10.0 + k as f64)))
            .collect();
        outer.push(DVec2::new(50.0, 40.0));
        outer.push(DVec2::new(10.0, 40.0));
        let hole = vec![
            DVec2::new(29.0, 9.9),
            DVec2::new(31.0, 9.9),
            DVec2::new(31.0, 9.6),
            DVec2::new(29.0, 9.6),
        ];
        assert!(signed_area(&hole, 1.0) < -0.5);
        let alone = prune(vec![(Level::Outer, outer.clone())], &params());
        assert_eq!(alone[0].1.len(), 4, "{:?}", alone[0].1);
        let out = prune(vec![(Level::Outer, outer), (Level::Outer, hole)], &params());
        assert_eq!(out.len(), 2);
        // Part of the dip stays: with it gone the hole would be outside the outer loop.
        let o = &out[0].1;
        assert!(o.iter().any(|p| p.y == 9.55), "{o:?}");
        let inside = |x: DVec2| {
            let mut c = false;
            for i in 0..o.len() {
                let (a, b) = (o[i], o[(i + 1) % o.len()]);
                if (a.y > x.y) != (b.y > x.y) && x.x < a.x + (x.y - a.y) * (b.x - a.x) / (b.y - a.y)
                {
                    c = !c;
                }
            }
            c
        };
        assert!(
            out[1].1.len() >= 3 && out[1].1.iter().all(|&p| inside(p)),
            "{o:?} {:?}",
            out[1].1
        );
    }

    #[test]
    fn pinned_border_vertices_stay() {
        // A region touching the border x=0 between y=10 and y=30.
        let mut pts = Vec::new();
        for k in 0..=20 {
            pts.push(DVec2::new(0.0, 30.0 - k as f64));
        }
        for k in 1..20 {
            pts.push(DVec2::new(
                k as f64 * 0.5,
                10.0 + (k as f64 * 0.1).sin() * 0.1,
            ));
        }
        pts.push(DVec2::new(10.0, 20.0));
        for k in 1..20 {
            pts.push(DVec2::new(
                10.0 - k as f64 * 0.5,
                30.0 - (k as f64 * 0.1).sin() * 0.1,
            ));
        }
        let out = prune(vec![(Level::Outer, pts)], &params());
        let p = &out[0].1;
        assert!(p.contains(&DVec2::new(0.0, 10.0)) && p.contains(&DVec2::new(0.0, 30.0)));
        assert_eq!(p.iter().filter(|q| q.x == 0.0).count(), 2);
    }

    #[test]
    fn predicates() {
        let p = |x, y| DVec2::new(x, y);
        assert!(may_touch(
            p(0.0, 0.0),
            p(2.0, 2.0),
            p(0.0, 2.0),
            p(2.0, 0.0)
        ));
        assert!(!may_touch(
            p(0.0, 0.0),
            p(1.0, 0.0),
            p(0.0, 1.0),
            p(1.0, 1.0)
        ));
        assert!(may_touch(
            p(0.0, 0.0),
            p(2.0, 0.0),
            p(1.0, 0.0),
            p(1.0, 1.0)
        ));
        assert!(!may_touch(
            p(0.0, 0.0),
            p(1.0, 0.0),
            p(2.0, 0.0),
            p(3.0, 0.0)
        ));
        assert!(may_touch(
            p(0.0, 0.0),
            p(2.0, 0.0),
            p(1.0, 0.0),
            p(3.0, 0.0)
        ));
        assert!(may_overlap(p(0.0, 0.0), p(2.0, 0.0), p(1.0, 0.0)));
        assert!(!may_overlap(p(0.0, 0.0), p(2.0, 0.0), p(-1.0, 0.0)));
        assert!(!may_overlap(p(0.0, 0.0), p(2.0, 0.0), p(1.0, 1.0)));
    }
}
