//! The painting as a one-page PDF (`tripaint export FILE.tri -o OUT.pdf`).
//!
//! The page is the [`Frame`]: the canvas, `width x height` points (one canvas unit is one PDF
//! point, 1/72 in), or a view (`--view`, `--size`), one point per view pixel, its triangles
//! clipped to the page and their coordinates relative to the view, so that a detail painted at
//! zoom 10^9 keeps its precision in the 32-bit mesh. The document's y-down coordinates are flipped into PDF's y-up page space by the content
//! stream's `cm`. A canvas wider or taller than 14400 units, the page-size limit of Acrobat and
//! PDF 1.6's implementation notes, is scaled down uniformly so its longer side is 14400 points.
//!
//! The page holds the background rectangle (when the background is opaque) and then **one
//! free-form Gouraud-shaded triangle mesh** (shading type 4), painted with `sh`: every triangle
//! of the snapshot's triangulation as three vertices, each `flag (8 bits) x (32) y (32) r g b
//! (16 each)`, in DeviceRGB, with a `Decode` array that maps the 32-bit coordinates onto the
//! mesh's bounding box (the canvas rectangle) and the colours onto `[0, 1]`. A PDF viewer
//! interpolates each triangle's corner colours linearly, which is exactly how the painting is
//! defined, so the page is the painting's true colour field at any zoom, up to the 32-bit grid
//! (canvas size / 2^32) and 16-bit colour.
//!
//! **Alpha.** Shading type 4 has no per-vertex alpha, so every corner colour is written
//! composited (premultiplied, "over") onto an opaque backdrop: the canvas background when it is
//! opaque, white otherwise. Because the painting is interpolated in premultiplied space and
//! "over" an opaque colour is affine in the premultiplied colour, compositing the corners first
//! gives exactly the interpolated-then-composited colour everywhere in the triangle: the page is
//! pixel for pixel `tripaint render` composited over that backdrop. (On an opaque background
//! every colour of the painting is opaque anyway, so there the page is exactly the render.)
//!
//! The mesh stream is binary and uncompressed (45 bytes per triangle) and written as it is
//! generated, so memory does not grow with the mesh; the stream's `/Length` is known in advance
//! from the triangle count, and the cross-reference table is built from the byte count.

use std::io::{self, Write};

use glam::DVec2;

use super::Counting;
use super::frame::{Frame, pieces};
use crate::canvas::Canvas;
use crate::color::Rgba;

/// Longest page side written, in points.
pub const MAX_PAGE_SIDE: f64 = 14400.0;
/// Bytes per triangle in the mesh stream: three vertices of 1 + 4 + 4 + 3 * 2 bytes.
pub const BYTES_PER_TRIANGLE: u64 = 45;

/// The opaque colour everything is composited onto: the background if it is opaque, else white.
pub fn backdrop(background: Rgba) -> Rgba {
    if background.alpha() >= 1.0 {
        background
    } else {
        Rgba::WHITE
    }
}

/// `c` composited over the opaque `backdrop`, as RGB in `[0, 1]`.
pub fn flatten(c: Rgba, backdrop: Rgba) -> [f64; 3] {
    let p = c.premultiplied();
    let a = p[3].clamp(0.0, 1.0) as f64;
    std::array::from_fn(|i| (p[i] as f64 + (1.0 - a) * backdrop.0[i] as f64).clamp(0.0, 1.0))
}

/// A PDF number: decimal, never exponent notation (Rust's `Display` for f64 never uses it).
fn num(v: f64) -> String {
    if v == 0.0 { "0".into() } else { format!("{v}") }
}

/// `c` (premultiplied, in `[0, 1]`) composited over the opaque `backdrop`, as RGB.
fn flatten_premultiplied(p: [f64; 4], backdrop: Rgba) -> [f64; 3] {
    let a = p[3].clamp(0.0, 1.0);
    std::array::from_fn(|i| (p[i] + (1.0 - a) * backdrop.0[i] as f64).clamp(0.0, 1.0))
}

/// Writes the one-page PDF of the whole `canvas`. `progress(done, total)` counts triangles.
pub fn write(canvas: &Canvas, w: impl Write, progress: impl FnMut(u64, u64)) -> io::Result<()> {
    write_frame(canvas, &Frame::whole(canvas), w, progress)
}

/// Writes the one-page PDF of what `frame` shows of `canvas`: the page is the frame, one point
/// per document unit (scaled down to [`MAX_PAGE_SIDE`] if larger). Triangles are clipped to
/// the frame and the clipped polygons fanned into triangles, their new corners coloured by the
/// triangle's field, so the mesh is still the exact colour field.
pub fn write_frame(
    canvas: &Canvas,
    frame: &Frame,
    w: impl Write,
    mut progress: impl FnMut(u64, u64),
) -> io::Result<()> {
    let mut w = Counting { inner: w, count: 0 };
    let mut offsets = Vec::new();
    let (width, height) = (frame.width, frame.height);
    let scale = (MAX_PAGE_SIDE / width.max(height)).min(1.0);
    let (pw, ph) = (width * scale, height * scale);
    let tris = canvas.triangulation().triangles();
    let backdrop = backdrop(canvas.background());

    // The mesh's size and bounding box (the Decode range): the page, widened should any corner
    // lie outside it.
    let (mut x0, mut y0, mut x1, mut y1) = (0.0f64, 0.0f64, width, height);
    let mut count = 0u64;
    for piece in pieces(tris, frame) {
        count += piece.poly.len() as u64 - 2;
        for p in &piece.poly {
            (x0, y0, x1, y1) = (x0.min(p.x), y0.min(p.y), x1.max(p.x), y1.max(p.y));
        }
    }

    w.write_all(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")?;
    let mut obj = |w: &mut Counting<_>, body: &str| -> io::Result<()> {
        offsets.push(w.count);
        write!(w, "{} 0 obj\n{body}\nendobj\n", offsets.len())
    };
    obj(&mut w, "<< /Type /Catalog /Pages 2 0 R >>")?;
    obj(&mut w, "<< /Type /Pages /Kids [3 0 R] /Count 1 >>")?;
    obj(
        &mut w,
        &format!(
            "<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {} {}] \
             /Resources << /Shading << /Sh0 5 0 R >> >> /Contents 4 0 R >>",
            num(pw),
            num(ph)
        ),
    )?;
    let content = page_content(canvas, frame, scale, count > 0);
    obj(
        &mut w,
        &format!(
            "<< /Length {} >>\nstream\n{content}\nendstream",
            content.len()
        ),
    )?;

    // The shading, streamed.
    let length = count * BYTES_PER_TRIANGLE;
    offsets.push(w.count);
    write!(
        w,
        "5 0 obj\n<< /ShadingType 4 /ColorSpace /DeviceRGB /BitsPerCoordinate 32 \
         /BitsPerComponent 16 /BitsPerFlag 8 /Decode [{} {} {} {} 0 1 0 1 0 1] \
         /Length {length} >>\nstream\n",
        num(x0),
        num(x1),
        num(y0),
        num(y1)
    )?;
    let start = w.count;
    write_mesh(
        &mut w,
        tris,
        frame,
        backdrop,
        [x0, y0, x1, y1],
        &mut progress,
    )?;
    debug_assert_eq!(w.count - start, length);
    w.write_all(b"\nendstream\nendobj\n")?;
    offsets.push(w.count);
    write!(
        w,
        "6 0 obj\n<< /Producer (tripaint {}) >>\nendobj\n",
        env!("CARGO_PKG_VERSION")
    )?;

    write_trailer(&mut w, &offsets)?;
    w.flush()?;
    progress(tris.len() as u64, tris.len() as u64);
    Ok(())
}

/// The mesh stream's triangles: each piece fanned from its first corner (pieces are convex),
/// every vertex `flag x y r g b` with the coordinates quantized onto `bbox` (`[x0, y0, x1, y1]`).
fn write_mesh<W: Write>(
    w: &mut Counting<W>,
    tris: &[crate::render::RenderTri],
    frame: &Frame,
    backdrop: Rgba,
    [x0, y0, x1, y1]: [f64; 4],
    progress: &mut impl FnMut(u64, u64),
) -> io::Result<()> {
    let quantize = |v: f64, lo: f64, hi: f64| -> u32 {
        (((v - lo) / (hi - lo)) * u32::MAX as f64)
            .round()
            .clamp(0.0, u32::MAX as f64) as u32
    };
    let total = tris.len() as u64;
    let mut buf = [0u8; BYTES_PER_TRIANGLE as usize];
    for (i, piece) in pieces(tris, frame).enumerate() {
        for k in 1..piece.poly.len() - 1 {
            for (j, corner) in [0, k, k + 1].into_iter().enumerate() {
                let p = &piece.poly[corner];
                let v = &mut buf[j * 15..(j + 1) * 15];
                v[0] = 0; // Flag 0: every triangle is given by its own three vertices.
                v[1..5].copy_from_slice(&quantize(p.x, x0, x1).to_be_bytes());
                v[5..9].copy_from_slice(&quantize(p.y, y0, y1).to_be_bytes());
                let rgb = flatten_premultiplied(piece.at_corner(corner), backdrop);
                for (c, channel) in rgb.into_iter().enumerate() {
                    let c16 = (channel * 65535.0).round() as u16;
                    v[9 + 2 * c..11 + 2 * c].copy_from_slice(&c16.to_be_bytes());
                }
            }
            w.write_all(&buf)?;
        }
        if i % 4096 == 4095 {
            progress(i as u64 + 1, total);
        }
    }
    Ok(())
}

/// The cross-reference table of the objects at `offsets`, and the trailer.
fn write_trailer<W: Write>(w: &mut Counting<W>, offsets: &[u64]) -> io::Result<()> {
    let xref = w.count;
    write!(w, "xref\n0 {}\n0000000000 65535 f \n", offsets.len() + 1)?;
    for off in offsets {
        writeln!(w, "{off:010} 00000 n ")?;
    }
    write!(
        w,
        "trailer\n<< /Size {} /Root 1 0 R /Info 6 0 R >>\nstartxref\n{xref}\n%%EOF\n",
        offsets.len() + 1
    )?;
    Ok(())
}

/// The page's content stream: the background over the canvas's part of the page (when it is
/// opaque), then the mesh, in document coordinates flipped to PDF's y-up page.
fn page_content(canvas: &Canvas, frame: &Frame, scale: f64, mesh: bool) -> String {
    let (pw, ph) = (frame.width * scale, frame.height * scale);
    let mut content = String::from("q\n");
    if canvas.background().alpha() >= 1.0 {
        let [r, g, b] = flatten(canvas.background(), backdrop(canvas.background()));
        let lo = frame.to_doc(DVec2::ZERO).max(DVec2::ZERO) * scale;
        let hi = frame
            .to_doc(canvas.size())
            .min(DVec2::new(frame.width, frame.height))
            * scale;
        if lo.x < hi.x && lo.y < hi.y {
            content += &format!(
                "{} {} {} rg {} {} {} {} re f\n",
                num(r),
                num(g),
                num(b),
                num(lo.x),
                num(ph - hi.y),
                num(hi.x - lo.x),
                num(hi.y - lo.y)
            );
        }
    }
    if mesh {
        content += &format!(
            "0 0 {} {} re W n\n{} 0 0 {} 0 {} cm\n/Sh0 sh\n",
            num(pw),
            num(ph),
            num(scale),
            num(-scale),
            num(ph)
        );
    }
    content += "Q\n";
    content
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_are_composited_onto_an_opaque_backdrop() {
        let grey = Rgba::new(0.5, 0.5, 0.5, 1.0);
        assert_eq!(backdrop(grey), grey);
        assert_eq!(backdrop(Rgba::new(0.5, 0.5, 0.5, 0.99)), Rgba::WHITE);
        assert_eq!(backdrop(Rgba::TRANSPARENT), Rgba::WHITE);
        let half_red = Rgba::new(1.0, 0.0, 0.0, 0.5);
        assert_eq!(flatten(half_red, Rgba::WHITE), [1.0, 0.5, 0.5]);
        assert_eq!(flatten(half_red, Rgba::BLACK), [0.5, 0.0, 0.0]);
        assert_eq!(flatten(Rgba::TRANSPARENT, grey), [0.5, 0.5, 0.5]);
        assert_eq!(
            flatten(Rgba::new(0.2, 0.4, 0.6, 1.0), grey),
            [0.2f32 as f64, 0.4f32 as f64, 0.6f32 as f64]
        );
    }

    #[test]
    fn numbers_never_use_exponents() {
        assert_eq!(num(0.0), "0");
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(1000.0), "1000");
        assert_eq!(num(1e-7), "0.0000001");
        assert_eq!(num(1e9), "1000000000");
        assert_eq!(num(0.25), "0.25");
    }

    #[test]
    fn blank_canvas_is_a_well_formed_pdf() {
        let canvas = Canvas::blank(200.0, 100.0, Rgba::WHITE).unwrap();
        let mut out = Vec::new();
        write(&canvas, &mut out, |_, _| {}).unwrap();
        assert!(out.starts_with(b"%PDF-1.4\n"));
        assert!(out.ends_with(b"%%EOF\n"));
        let text = String::from_utf8_lossy(&out);
        assert!(text.contains("/MediaBox [0 0 200 100]"), "{text}");
        assert!(text.contains("1 0 0 -1 0 100 cm"), "{text}");
        assert!(text.contains("1 1 1 rg 0 0 200 100 re f"), "{text}");
        let n = canvas.stats().triangles as u64;
        assert!(text.contains(&format!("/Length {} >>", n * BYTES_PER_TRIANGLE)));
    }

    #[test]
    fn huge_canvases_are_scaled_to_the_page_limit() {
        let canvas = Canvas::blank(28800.0, 7200.0, Rgba::WHITE).unwrap();
        let mut out = Vec::new();
        write(&canvas, &mut out, |_, _| {}).unwrap();
        let text = String::from_utf8_lossy(&out);
        assert!(text.contains("/MediaBox [0 0 14400 3600]"), "{text}");
        assert!(text.contains("0.5 0 0 -0.5 0 3600 cm"), "{text}");
    }
}
