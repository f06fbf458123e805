//! The painting as flat-shaded SVG triangles (`tripaint export FILE.tri -o OUT.svg`).
//!
//! The document is `width x height` user units (one per canvas unit, y down like the canvas),
//! with the background as a rectangle (when it is opaque) and then one `<polygon>` per triangle.
//!
//! **Colour.** SVG has no Gouraud shading (SVG 2's mesh gradients were dropped and no renderer
//! supports them), and a gradient triangle cannot be drawn exactly with linear gradients
//! either. So each triangle is filled with one colour: its corner colours' average in
//! premultiplied space, which is the painting's colour at the triangle's centroid and its mean
//! colour over the triangle (the field is affine across it). Where the three corners agree (solid
//! regions, hard strokes) this is exact; across a soft stroke's falloff the gradient becomes
//! facets whose size is the mesh's. Use the PDF export for the exact colour field.
//!
//! **Seams.** Anti-aliased renderers draw each polygon on its own, so along a shared edge each
//! of the two triangles covers about half of a pixel and the composite lets a quarter of what
//! is beneath show through: hairline seams across the whole painting. `shape-rendering=
//! "crispEdges"` removes them but aliases every stroke outline, a far worse look. Instead each
//! opaque polygon is also stroked in its own fill colour, one screen pixel wide
//! (`vector-effect: non-scaling-stroke`, round joins so slivers grow no miter spikes). Checked
//! with librsvg against `tripaint render`: a half-pixel stroke (a quarter-pixel overhang) only
//! thins the seams, a one-pixel stroke removes them, and its half-pixel overhang moves an outline
//! where a later triangle overlaps an earlier one by half a pixel at most, which does not show.
//! (Renderers without `vector-effect`, librsvg among them, scale the stroke with the drawing:
//! one canvas unit wide.) Translucent polygons (only on a translucent background) are not
//! stroked, since the overlap would show as darker lines there; their seams remain.

use std::io::{self, Write};

use crate::canvas::Canvas;
use crate::color::Rgba;

/// Width of the seam-closing stroke of opaque polygons, in screen pixels.
pub const SEAM_STROKE_PX: f64 = 1.0;

/// The flat colour a triangle is filled with: the premultiplied mean of its corners.
pub fn flat_color(c: [Rgba; 3]) -> Rgba {
    Rgba::mix(&c, &[1.0 / 3.0; 3])
}

fn hex(c: Rgba) -> String {
    let [r, g, b, _] = c.to_rgba8();
    format!("#{r:02x}{g:02x}{b:02x}")
}

/// Writes `canvas` as SVG. `progress(done, total)` counts triangles.
pub fn write(
    canvas: &Canvas,
    mut w: impl Write,
    mut progress: impl FnMut(u64, u64),
) -> io::Result<()> {
    let (width, height) = (canvas.width(), canvas.height());
    writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#)?;
    writeln!(
        w,
        r#"<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{width}" height="{height}" viewBox="0 0 {width} {height}">"#
    )?;
    writeln!(
        w,
        "<!-- tripaint {}: flat-shaded triangles; gradients are approximated by each \
         triangle's mean colour. -->",
        env!("CARGO_PKG_VERSION")
    )?;
    writeln!(
        w,
        "<style>polygon{{stroke-width:{SEAM_STROKE_PX}px;stroke-linejoin:round;\
         vector-effect:non-scaling-stroke}}</style>"
    )?;
    let bg = canvas.background();
    if bg.to_rgba8()[3] == 255 {
        writeln!(
            w,
            r#"<rect width="{width}" height="{height}" fill="{}"/>"#,
            hex(bg)
        )?;
    }
    let tris = canvas.triangulation().triangles();
    let total = tris.len() as u64;
    for (i, t) in tris.iter().enumerate() {
        let c = flat_color(t.c);
        let a = c.to_rgba8()[3];
        if a > 0 {
            let [p, q, r] = t.p;
            write!(
                w,
                r#"<polygon points="{},{} {},{} {},{}" fill="{}""#,
                p.x,
                p.y,
                q.x,
                q.y,
                r.x,
                r.y,
                hex(c)
            )?;
            if a == 255 {
                writeln!(w, r#" stroke="{}"/>"#, hex(c))?;
            } else {
                writeln!(w, r#" fill-opacity="{:.4}"/>"#, a as f64 / 255.0)?;
            }
        }
        if i % 4096 == 4095 {
            progress(i as u64 + 1, total);
        }
    }
    writeln!(w, "</svg>")?;
    w.flush()?;
    progress(total, total);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_colour_is_the_premultiplied_mean() {
        let red = Rgba::new(1.0, 0.0, 0.0, 1.0);
        assert_eq!(flat_color([red; 3]), red);
        let c = flat_color([red, Rgba::TRANSPARENT, Rgba::TRANSPARENT]);
        assert_eq!(c.0[0], 1.0);
        assert!((c.alpha() - 1.0 / 3.0).abs() < 1e-6);
        assert_eq!(hex(Rgba::new(1.0, 0.5, 0.0, 1.0)), "#ff8000");
    }

    #[test]
    fn blank_canvas() {
        let canvas = Canvas::blank(300.0, 200.5, Rgba::new(0.0, 0.0, 1.0, 1.0)).unwrap();
        let mut out = Vec::new();
        write(&canvas, &mut out, |_, _| {}).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains(r#"viewBox="0 0 300 200.5""#), "{text}");
        assert!(text.contains(r##"<rect width="300" height="200.5" fill="#0000ff"/>"##));
        assert_eq!(text.matches("<polygon ").count(), canvas.stats().triangles);
        assert!(text.trim_end().ends_with("</svg>"));
    }
}
