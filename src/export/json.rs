//! The mesh as JSON (`tripaint export FILE.tri -o OUT.json`), described by
//! `schema/mesh.schema.json`.
//!
//! ```text
//! {"version": 1,
//!  "canvas": {"width": W, "height": H, "background": [r, g, b, a]},
//!  "points": [{"id": 0, "x": 0, "y": 0}, ...],
//!  "boundary_edges": [[a, b], ...],
//!  "arcs": [{"point": id, "arcs": [{"from": neighbour id or null, "color": [r, g, b, a]}, ...]}, ...],
//!  "triangles": [{"points": [a, b, c], "colors": [[r, g, b, a], [..], [..]]}, ...]}
//! ```
//!
//! * **Coordinates** are canvas units, `x` right and `y` down on screen: the canvas is the
//!   rectangle `[0, width] x [0, height]`. They are the model's f64 values, written as the
//!   shortest decimal that reads back as the same f64, so they round-trip exactly.
//! * **Colours** are straight-alpha (not premultiplied) sRGB values in `[0, 1]`, as the model
//!   stores them: 32-bit floats, written as the shortest decimal that reads back as the same f32
//!   (read them as f32 to get the model's value exactly).
//! * **Points** are listed by id, increasing (creation order: `0, 1, 2, ...`, with gaps where an
//!   opaque stroke removed the points it covered); every other field refers to points by id.
//! * **Boundary edges** are the constraints no triangle crosses, smaller id first, sorted.
//! * **Arcs** (paper 3.3): for each point, its colour arcs. Around a point, its boundary edges cut
//!   the full turn into sectors; the arc with `"from": n` is the sector that starts at the
//!   boundary edge to point `n` and turns counter-clockwise in (x, y) coordinates (clockwise as
//!   seen on a y-down screen) up to the next boundary edge of that point. `"from": null` is the
//!   single arc of a point that has no boundary edge: it covers the whole turn.
//! * **Triangles** are one valid constrained triangulation of the points (not part of the model:
//!   any triangulation that respects the boundary edges renders the same painting), each with its
//!   three point ids counter-clockwise in (x, y) and each corner's resolved colour: the colour of
//!   the arc of that point that contains the triangle. Colours are interpolated linearly across a
//!   triangle in premultiplied space.

use std::io::{self, Write};

use serde::Serialize;

use crate::canvas::{Canvas, PointId};

/// The `version` field written.
pub const MESH_VERSION: u32 = 1;

#[derive(Serialize)]
struct CanvasJson {
    width: f64,
    height: f64,
    background: [f32; 4],
}

#[derive(Serialize)]
struct PointJson {
    id: PointId,
    x: f64,
    y: f64,
}

#[derive(Serialize)]
struct ArcJson {
    from: Option<PointId>,
    color: [f32; 4],
}

#[derive(Serialize)]
struct PointArcsJson {
    point: PointId,
    arcs: Vec<ArcJson>,
}

#[derive(Serialize)]
struct TriangleJson {
    points: [PointId; 3],
    colors: [[f32; 4]; 3],
}

/// Writes `canvas` as mesh JSON, one point, edge, arc list or triangle per line.
/// `progress(done, total)` counts triangles.
pub fn write(
    canvas: &Canvas,
    mut w: impl Write,
    mut progress: impl FnMut(u64, u64),
) -> io::Result<()> {
    let w = &mut w;
    write!(w, "{{\"version\":{MESH_VERSION},\"canvas\":")?;
    serde_json::to_writer(
        &mut *w,
        &CanvasJson {
            width: canvas.width(),
            height: canvas.height(),
            background: canvas.background().0,
        },
    )?;
    list(w, "points", canvas.points().iter(), |w, (id, p)| {
        serde_json::to_writer(w, &PointJson { id, x: p.x, y: p.y })
    })?;
    list(w, "boundary_edges", canvas.edges().iter(), |w, (a, b)| {
        serde_json::to_writer(w, &[a, b])
    })?;
    list(w, "arcs", canvas.arcs().iter(), |w, (point, arcs)| {
        let arcs = arcs
            .0
            .iter()
            .map(|&(from, c)| ArcJson { from, color: c.0 })
            .collect();
        serde_json::to_writer(w, &PointArcsJson { point, arcs })
    })?;
    let tri = canvas.triangulation();
    let total = tri.num_triangles() as u64;
    let mut done = 0u64;
    list(w, "triangles", tri.indexed_triangles(), |w, (points, c)| {
        done += 1;
        if done.is_multiple_of(4096) {
            progress(done, total);
        }
        serde_json::to_writer(
            w,
            &TriangleJson {
                points,
                colors: c.map(|c| c.0),
            },
        )
    })?;
    progress(total, total);
    w.write_all(b"}\n")
}

/// Writes `,"name":[` then the items, one per line, then `]`.
fn list<W: Write, T>(
    w: &mut W,
    name: &str,
    items: impl Iterator<Item = T>,
    mut item: impl FnMut(&mut W, T) -> serde_json::Result<()>,
) -> io::Result<()> {
    write!(w, ",\n\"{name}\":[")?;
    for (i, x) in items.enumerate() {
        w.write_all(if i == 0 { b"\n" } else { b",\n" })?;
        item(w, x)?;
    }
    w.write_all(b"]")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::color::Rgba;

    #[test]
    fn blank_canvas_round_trips() {
        let bg = Rgba::new(0.1, 0.2, 0.3, 1.0);
        let canvas = Canvas::blank(640.5, 480.0, bg).unwrap();
        let mut out = Vec::new();
        write(&canvas, &mut out, |_, _| {}).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["version"], 1);
        assert_eq!(v["canvas"]["width"], 640.5);
        let bg_back: Vec<f32> = v["canvas"]["background"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_f64().unwrap() as f32)
            .collect();
        assert_eq!(bg_back, bg.0);
        assert_eq!(v["points"].as_array().unwrap().len(), 8);
        assert_eq!(v["boundary_edges"].as_array().unwrap().len(), 8);
        assert_eq!(
            v["points"][2],
            serde_json::json!({"id": 2, "x": 640.5, "y": 0.0})
        );
        // Point 0 (the top-left corner): inside from point 1 on, transparent from point 7 on.
        let arcs = &v["arcs"][0];
        assert_eq!(arcs["point"], 0);
        assert_eq!(arcs["arcs"][0]["from"], 1);
        assert_eq!(arcs["arcs"][1]["from"], 7);
        assert_eq!(
            arcs["arcs"][1]["color"],
            serde_json::json!([0.0, 0.0, 0.0, 0.0])
        );
        assert_eq!(
            v["triangles"].as_array().unwrap().len(),
            canvas.stats().triangles
        );
    }
}
