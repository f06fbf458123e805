//! What the CPU computes for the GPU: chunk vertex data, and per frame the geometry that must
//! be placed in f64 (the canvas outside, the triangles of chunks too coarse for the zoom, the
//! wireframe's boundary edges and points). Everything here is plain data, testable without a
//! GPU.
//!
//! Positions that reach the GPU are always small: chunk vertices are f32 offsets from their
//! chunk's origin, and everything else is in pixels from the target's centre.

use crate::render::cpu::clip_segment;
use bytemuck::{Pod, Zeroable};
use glam::DVec2;

use crate::canvas::{Bounds, Canvas, ChunkRef, RenderTri};
use crate::color::Rgba;
use crate::render::cpu::{BOUNDARY_EDGE_COLOR, POINT_COLOR, POINT_RADIUS_PX};
use crate::stroke::View;

/// Largest position error, in pixels, that a chunk drawn from its f32 offsets may have; a
/// chunk that would have more at the current zoom is drawn from f64 positions instead. The
/// rasterizer snaps to 1/256 px, so this is below anything it can show.
pub(crate) const MAX_ERROR_PX: f64 = 1.0 / 512.0;

/// One corner of a resident chunk's triangle: its f32 offset from the chunk's origin and its
/// premultiplied colour in 16-bit fixed point.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub(crate) struct ChunkVertex {
    pub offset: [f32; 2],
    pub color: [u16; 4],
}

/// One corner of a triangle placed on the CPU: pixels from the target's centre, premultiplied
/// colour, and its barycentric coordinates in the original triangle (for the wireframe).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub(crate) struct DirectVertex {
    pub px: [f32; 2],
    pub color: [f32; 4],
    pub bary: [f32; 3],
}

/// One wireframe segment or point (`a == b`, `radius > 0`), in pixels from the target centre.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub(crate) struct OverlayInstance {
    pub a: [f32; 2],
    pub b: [f32; 2],
    pub color: [f32; 4],
    pub radius: f32,
}

/// The pixels being drawn: a rectangle of a [`View`]'s window (the whole window, or one tile
/// of an offscreen render).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Target {
    pub center: DVec2,
    pub zoom: f64,
    /// The target's centre in pixels from the view's centre.
    pub shift: DVec2,
    /// Half the target's size in pixels.
    pub half: DVec2,
}

impl Target {
    /// The rectangle `[x0, x0 + w) x [y0, y0 + h)` of `view`'s window.
    pub fn tile(view: &View, x0: u32, y0: u32, w: u32, h: u32) -> Target {
        let half = DVec2::new(w as f64, h as f64) * 0.5;
        let view_half = DVec2::new(view.width as f64, view.height as f64) * 0.5;
        Target {
            center: view.center,
            zoom: view.zoom,
            shift: DVec2::new(x0 as f64, y0 as f64) + half - view_half,
            half,
        }
    }

    pub fn whole(view: &View) -> Target {
        Target::tile(view, 0, 0, view.width, view.height)
    }

    /// Canvas point -> pixels from the target's centre, in f64.
    pub fn px(&self, p: DVec2) -> DVec2 {
        (p - self.center) * self.zoom - self.shift
    }

    /// The canvas area the target shows, widened by `margin_px` pixels on every side.
    pub fn canvas_bounds(&self, margin_px: f64) -> Bounds {
        let r = (self.half + margin_px) / self.zoom;
        let c = self.center + self.shift / self.zoom;
        Bounds {
            min: c - r,
            max: c + r,
        }
    }
}

/// Triangles per cluster: a chunk's triangles are drawn in spatially coherent groups of this
/// many (the last one smaller), each with its own origin and bounds. The mesh shader's
/// `CLUSTER_VERTICES` is three times this.
pub(crate) const CLUSTER_TRIANGLES: usize = 32;

/// One cluster of a chunk: where its offsets are measured from, and what it covers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Cluster {
    /// The centre of the cluster's bounds: its vertices' offsets are relative to it.
    pub origin: DVec2,
    pub bounds: Bounds,
    /// The largest offset magnitude of any corner (what f32 rounding is relative to).
    pub extent: f64,
}

/// A chunk's vertex data, built once when it becomes resident.
pub(crate) struct ChunkMesh {
    /// Cluster by cluster, three vertices per triangle, so that vertex `i` is corner `i % 3`
    /// of a triangle of cluster `i / (3 * CLUSTER_TRIANGLES)`.
    pub vertices: Vec<ChunkVertex>,
    pub bounds: Bounds,
    pub clusters: Vec<Cluster>,
    /// The chunk slots of each cluster's triangles (for drawing a cluster from f64).
    pub slots: Vec<Vec<u16>>,
}

/// Builds the vertex data of `chunk`. Triangle ids follow creation and reuse, not space, so a
/// chunk's triangles can lie all over the canvas: they are sorted along a Z-order curve of
/// their centroids and cut into clusters of [`CLUSTER_TRIANGLES`], whose bounds are tight
/// enough to cull and whose offsets are small enough to stay precise. `None` for a chunk
/// without triangles.
pub(crate) fn chunk_mesh(chunk: ChunkRef<'_>) -> Option<ChunkMesh> {
    let bounds = chunk.bounds()?;
    let mut tris: Vec<RenderTri> = Vec::new();
    let mut slot_of: Vec<u16> = Vec::new();
    chunk.for_each_triangle(|s, t| {
        tris.push(t);
        // Chunks hold 16^(level + 1) slots, at most 2^16 (`MAX_CHUNK_LEVEL`).
        slot_of.push(s as u16);
    });
    let span = (bounds.max - bounds.min).max(DVec2::splat(f64::MIN_POSITIVE));
    let key = |t: &RenderTri| {
        let c = (t.p[0] + t.p[1] + t.p[2]) / 3.0;
        let q = ((c - bounds.min) / span).clamp(DVec2::ZERO, DVec2::ONE) * 65535.0;
        interleave(q.x as u16) | (interleave(q.y as u16) << 1)
    };
    // Keyed once each: a comparison sort would compute a key per comparison.
    let mut order: Vec<(u32, usize)> = tris.iter().enumerate().map(|(i, t)| (key(t), i)).collect();
    order.sort_unstable();
    let mut vertices = Vec::with_capacity(3 * tris.len());
    let mut clusters = Vec::with_capacity(order.len().div_ceil(CLUSTER_TRIANGLES));
    let mut slots = Vec::with_capacity(clusters.capacity());
    for keyed in order.chunks(CLUSTER_TRIANGLES) {
        let group = || keyed.iter().map(|&(_, i)| i);
        let corners = group().flat_map(|i| tris[i].p);
        let b = Bounds::of(corners).expect("a cluster has triangles");
        let origin = (b.min + b.max) * 0.5;
        clusters.push(Cluster {
            origin,
            bounds: b,
            extent: (b.max - origin).max_element(),
        });
        slots.push(group().map(|i| slot_of[i]).collect());
        for i in group() {
            let t = &tris[i];
            for c in 0..3 {
                let d = t.p[c] - origin;
                vertices.push(ChunkVertex {
                    offset: [d.x as f32, d.y as f32],
                    color: t.c[c].premultiplied().map(unorm16),
                });
            }
        }
    }
    Some(ChunkMesh {
        vertices,
        bounds,
        clusters,
        slots,
    })
}

/// Bit `i` of `x` at bit `2 i`.
fn interleave(x: u16) -> u32 {
    let mut r = u32::from(x);
    r = (r | (r << 8)) & 0x00FF_00FF;
    r = (r | (r << 4)) & 0x0F0F_0F0F;
    r = (r | (r << 2)) & 0x3333_3333;
    r = (r | (r << 1)) & 0x5555_5555;
    r
}

fn unorm16(v: f32) -> u16 {
    (v.clamp(0.0, 1.0) * 65535.0 + 0.5) as u16
}

/// Whether a chunk of `extent` whose origin lies `origin_px` from the target centre is drawn
/// from its f32 offsets with more than [`MAX_ERROR_PX`] error at `zoom`. The vertex shader
/// computes `offset * zoom + origin_px` in f32: the offset was rounded once (half an ulp of
/// the extent), the product and the sum once each, and `origin_px` once, each error relative
/// to the magnitudes, which for a visible chunk are at most the extent in pixels plus the
/// distance of its origin.
pub(crate) fn too_coarse(extent: f64, zoom: f64, origin_px: DVec2) -> bool {
    const ULP: f64 = f32::EPSILON as f64;
    let extent_px = extent * zoom;
    let error = ULP * (1.5 * extent_px + 2.0 * origin_px.abs().max_element());
    // A NaN extent or position is too coarse too.
    error.is_nan() || error > MAX_ERROR_PX
}

/// A polygon corner while clipping: pixels and barycentric coordinates in the triangle.
#[derive(Clone, Copy)]
struct Corner {
    px: DVec2,
    bary: [f64; 3],
}

impl Corner {
    fn lerp(self, other: Corner, t: f64) -> Corner {
        Corner {
            px: self.px.lerp(other.px, t),
            bary: std::array::from_fn(|k| self.bary[k] + (other.bary[k] - self.bary[k]) * t),
        }
    }
}

/// Adds `t` in pixels from the target's centre, if it reaches the target: clipped to a band
/// around the target in f64 first, so that no far corner reaches f32 (where its rounding
/// would move a long edge across the target).
pub(crate) fn push_direct(t: &RenderTri, target: &Target, out: &mut Vec<DirectVertex>) {
    let px = t.p.map(|p| target.px(p));
    if !px.iter().all(|p| p.is_finite()) {
        return;
    }
    let lo = px[0].min(px[1]).min(px[2]);
    let hi = px[0].max(px[1]).max(px[2]);
    let reach = target.half + 1.0;
    if lo.cmpgt(reach).any() || hi.cmplt(-reach).any() {
        return;
    }
    let premul = t.c.map(|c| c.premultiplied());
    let guard = target.half * 2.0 + 4.0;
    if lo.cmpge(-guard).all() && hi.cmple(guard).all() {
        // Within the band already (most triangles at deep zoom): nothing to clip.
        for k in 0..3 {
            out.push(DirectVertex {
                px: [px[k].x as f32, px[k].y as f32],
                color: premul[k],
                bary: std::array::from_fn(|j| f32::from(u8::from(j == k))),
            });
        }
        return;
    }
    let mut poly: Vec<Corner> = (0..3)
        .map(|k| Corner {
            px: px[k],
            bary: std::array::from_fn(|j| f64::from(u8::from(j == k))),
        })
        .collect();
    for axis in 0..2 {
        for sign in [1.0, -1.0] {
            poly = clip(&poly, axis, sign, guard[axis]);
        }
    }
    let vertex = |c: &Corner| DirectVertex {
        px: [c.px.x as f32, c.px.y as f32],
        color: std::array::from_fn(|i| {
            (0..3).map(|k| c.bary[k] * premul[k][i] as f64).sum::<f64>() as f32
        }),
        bary: c.bary.map(|b| b as f32),
    };
    for i in 1..poly.len().saturating_sub(1) {
        out.extend([&poly[0], &poly[i], &poly[i + 1]].map(vertex));
    }
}

/// Sutherland-Hodgman: the part of `poly` where `sign * px[axis] <= limit`.
fn clip(poly: &[Corner], axis: usize, sign: f64, limit: f64) -> Vec<Corner> {
    let inside = |c: &Corner| sign * c.px[axis] <= limit;
    let mut out = Vec::with_capacity(poly.len() + 1);
    for (i, cur) in poly.iter().enumerate() {
        let prev = &poly[(i + poly.len() - 1) % poly.len()];
        match (inside(prev), inside(cur)) {
            (true, true) => out.push(*cur),
            (true, false) => out.push(prev.lerp(*cur, cross(prev, cur, axis, sign, limit))),
            (false, true) => {
                out.push(prev.lerp(*cur, cross(prev, cur, axis, sign, limit)));
                out.push(*cur);
            }
            (false, false) => {}
        }
    }
    out
}

/// Where the edge `a -> b` crosses `sign * px[axis] == limit`, as a fraction from `a`.
fn cross(a: &Corner, b: &Corner, axis: usize, sign: f64, limit: f64) -> f64 {
    let (da, db) = (sign * a.px[axis] - limit, sign * b.px[axis] - limit);
    (da / (da - db)).clamp(0.0, 1.0)
}

/// Adds the part of the target outside the canvas rectangle `[0, size]` in `outside` colour:
/// up to four rectangles around it (the mesh covers the rectangle exactly).
pub(crate) fn push_outside(
    size: DVec2,
    outside: Rgba,
    target: &Target,
    out: &mut Vec<DirectVertex>,
) {
    if outside.alpha() <= 0.0 {
        return;
    }
    // Everything is clamped to a little beyond the target, which keeps the rectangles'
    // intersections with it the same and their corners small.
    let v = target.half + 2.0;
    let clamp = |p: DVec2| p.clamp(-v, v);
    let (lo, hi) = (clamp(target.px(DVec2::ZERO)), clamp(target.px(size)));
    let color = outside.premultiplied();
    let mut rect = |a: DVec2, b: DVec2| {
        if a.x >= b.x || a.y >= b.y {
            return;
        }
        let c = [a, DVec2::new(b.x, a.y), b, DVec2::new(a.x, b.y)];
        for i in [0, 1, 2, 0, 2, 3] {
            out.push(DirectVertex {
                px: [c[i].x as f32, c[i].y as f32],
                color,
                // Far from every edge: no wireframe line.
                bary: [1.0; 3],
            });
        }
    };
    rect(-v, DVec2::new(v.x, lo.y));
    rect(DVec2::new(-v.x, hi.y), v);
    let (y0, y1) = (lo.y.max(-v.y), hi.y.min(v.y));
    rect(DVec2::new(-v.x, y0), DVec2::new(lo.x, y1));
    rect(DVec2::new(hi.x, y0), DVec2::new(v.x, y1));
}

/// The wireframe's boundary edges (blue) and then its points (dark dots) that reach the
/// target, as the CPU renderer draws them.
pub(crate) fn overlay_instances(canvas: &Canvas, target: &Target, out: &mut Vec<OverlayInstance>) {
    let reach = target.half + 4.0;
    let points = canvas.points();
    let f = |p: DVec2| [p.x as f32, p.y as f32];
    for (a, b) in canvas.edges().iter() {
        let (Some(&pa), Some(&pb)) = (points.get(&a), points.get(&b)) else {
            continue;
        };
        if let Some((a, b)) = clip_segment(target.px(pa), target.px(pb), -reach, reach) {
            out.push(OverlayInstance {
                a: f(a),
                b: f(b),
                color: BOUNDARY_EDGE_COLOR.0,
                radius: 0.0,
            });
        }
    }
    for &p in points.values() {
        let q = target.px(p);
        if q.cmpge(-reach).all() && q.cmple(reach).all() {
            out.push(OverlayInstance {
                a: f(q),
                b: f(q),
                color: POINT_COLOR.0,
                radius: POINT_RADIUS_PX as f32,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(zoom: f64) -> View {
        View {
            center: DVec2::new(500.0, 500.0),
            zoom,
            width: 200,
            height: 100,
        }
    }

    #[test]
    fn a_tile_places_points_as_the_whole_view_does() {
        let v = view(3.0);
        let whole = Target::whole(&v);
        let tile = Target::tile(&v, 100, 50, 50, 50);
        let p = DVec2::new(510.0, 505.0);
        // Whole: (30, 15) from the centre; the tile's centre is at (25, 25) from it.
        assert_eq!(whole.px(p), DVec2::new(30.0, 15.0));
        assert_eq!(tile.px(p), DVec2::new(5.0, -10.0));
        let b = whole.canvas_bounds(0.0);
        assert_eq!(b.min, v.to_canvas(DVec2::ZERO));
        assert_eq!(b.max, v.to_canvas(DVec2::new(200.0, 100.0)));
    }

    #[test]
    fn a_chunk_is_too_coarse_once_its_extent_in_pixels_passes_the_f32_budget() {
        // 1000 units at zoom 1: 1000 px, error ~1e-4 px.
        assert!(!too_coarse(1000.0, 1.0, DVec2::ZERO));
        // The same chunk at zoom 1e6: 1e9 px wide, far too coarse.
        assert!(too_coarse(1000.0, 1e6, DVec2::ZERO));
        // A stroke painted at 1e12, seen at 1e12: ~100 px across.
        assert!(!too_coarse(1e-10, 1e12, DVec2::new(300.0, 0.0)));
        assert!(too_coarse(f64::NAN, 1.0, DVec2::ZERO));
    }

    #[test]
    fn a_far_triangle_is_clipped_in_f64_and_keeps_its_colours_and_barycentrics() {
        let t = Target::whole(&view(1.0));
        let tri = RenderTri {
            p: [
                DVec2::new(500.0 - 1e9, 500.0),
                DVec2::new(500.0 + 1e9, 500.0 - 1e9),
                DVec2::new(500.0 + 1e9, 500.0 + 1e9),
            ],
            c: [Rgba::new(1.0, 0.0, 0.0, 1.0), Rgba::WHITE, Rgba::WHITE],
        };
        let mut out = Vec::new();
        push_direct(&tri, &t, &mut out);
        assert!(!out.is_empty() && out.len() % 3 == 0);
        let guard = (t.half * 2.0 + 4.0).as_vec2();
        for v in &out {
            assert!(
                v.px[0].abs() <= guard.x && v.px[1].abs() <= guard.y,
                "{v:?}"
            );
            // Colour is the barycentric mix of the corners: green and blue follow corners 1, 2.
            let g = v.bary[1] + v.bary[2];
            assert!((v.color[1] - g).abs() < 1e-5, "{v:?}");
            assert!((v.bary.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        // Out of view entirely: nothing.
        let mut none = Vec::new();
        let far = RenderTri::flat(
            [
                DVec2::new(1e6, 0.0),
                DVec2::new(1e6 + 1.0, 0.0),
                DVec2::new(1e6, 1.0),
            ],
            Rgba::WHITE,
        );
        push_direct(&far, &t, &mut none);
        assert!(none.is_empty());
    }

    #[test]
    fn the_outside_is_the_target_less_the_canvas_rectangle() {
        // The view shows x in [400, 600], y in [450, 550] of a 550 x 520 canvas.
        let t = Target::whole(&view(1.0));
        let mut out = Vec::new();
        push_outside(DVec2::new(550.0, 520.0), Rgba::BLACK, &t, &mut out);
        let area: f64 = out
            .chunks(3)
            .map(|v| {
                let p = v
                    .iter()
                    .map(|v| DVec2::new(v.px[0] as f64, v.px[1] as f64))
                    .collect::<Vec<_>>();
                ((p[1] - p[0]).perp_dot(p[2] - p[0]) / 2.0).abs()
            })
            .sum();
        // Target widened by 2 px a side: 204 x 104; the canvas covers 152 x 72 of it.
        assert!(
            (area - (204.0 * 104.0 - 152.0 * 72.0)).abs() < 1e-6,
            "{area}"
        );
        let mut none = Vec::new();
        push_outside(DVec2::new(550.0, 520.0), Rgba::TRANSPARENT, &t, &mut none);
        assert!(none.is_empty());
    }
}
