//! Exporting a snapshot to other programs' formats.
//!
//! * [`json`]: the mesh itself (points, boundary edges, colour arcs and the resolved triangles),
//!   lossless, described by `schema/mesh.schema.json`.
//! * [`pdf`]: a one-page PDF whose page is the canvas, filled with a single free-form
//!   Gouraud-shaded triangle mesh (shading type 4): the exact colour field of the painting, as
//!   vector data any PDF viewer draws.
//! * [`svg`]: each triangle as flat colours and linear gradients that reproduce its colour field
//!   within 1/255 (see the module for how).
//! * [`frame`]: the page of the vector exports: the whole canvas or a view of it
//!   (`--view CX,CY,ZOOM --size W,H`), with the triangles clipped to it.
//! * [`png`]: the CPU renderer's image, rendered in bands and streamed into the PNG encoder, so
//!   a very large image never has to fit in memory.
//!
//! Every writer streams: output goes to a temporary file beside the target, one triangle at a
//! time, and is renamed over the target only once it is complete and synced, so a failure never
//! leaves a half-written file behind and the memory used does not grow with the output.

pub mod frame;
pub mod json;
pub mod pdf;
pub mod png;
pub mod svg;

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use crate::canvas::Canvas;
pub(crate) use crate::io::atomic::AtomicFile;
use crate::stroke::View;

/// The formats `tripaint export` writes, chosen by the output file's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Json,
    Pdf,
    Svg,
}

impl Format {
    /// The format named by `path`'s extension (`.json`, `.pdf`, `.svg`, any letter case).
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "json" => Some(Format::Json),
            "pdf" => Some(Format::Pdf),
            "svg" => Some(Format::Svg),
            _ => None,
        }
    }
}

/// Why an export failed. Each message is one line naming the file.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(
        "cannot tell the export format of {}: the name must end in .json, .pdf or .svg{}",
        path.display(),
        format_hint(path)
    )]
    UnknownFormat { path: PathBuf },
    #[error(
        "{}: the mesh export (.json) is always the whole canvas; --view and --size apply to \
         .svg and .pdf",
        path.display()
    )]
    ViewOfMesh { path: PathBuf },
    #[error("cannot write {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Where the user asked for a raster image, the command that makes one.
fn format_hint(path: &Path) -> &'static str {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png" | "jpg" | "jpeg" | "webp" | "tif" | "tiff" | "bmp") => {
            " (for an image, use `tripaint render FILE -o IMAGE.png --view CX,CY,ZOOM --size W,H`)"
        }
        _ => "",
    }
}

/// Writes `canvas` to `path` in `format`, atomically. `progress(done, total)` is called as
/// triangles are written.
pub fn export(
    canvas: &Canvas,
    path: &Path,
    format: Format,
    progress: impl FnMut(u64, u64),
) -> Result<(), ExportError> {
    export_view(canvas, path, format, None, progress)
}

/// [`export`] of what `view` shows (SVG and PDF; the JSON mesh is always the whole canvas and
/// refuses a view).
pub fn export_view(
    canvas: &Canvas,
    path: &Path,
    format: Format,
    view: Option<View>,
    progress: impl FnMut(u64, u64),
) -> Result<(), ExportError> {
    if view.is_some() && format == Format::Json {
        return Err(ExportError::ViewOfMesh {
            path: path.to_path_buf(),
        });
    }
    let frame = view.map_or_else(|| frame::Frame::whole(canvas), frame::Frame::of_view);
    let io = |source| ExportError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = AtomicFile::create(path).map_err(io)?;
    let w = file.writer();
    match format {
        Format::Json => json::write(canvas, w, progress),
        Format::Pdf => pdf::write_frame(canvas, &frame, w, progress),
        Format::Svg => svg::write_frame(canvas, &frame, w, progress),
    }
    .map_err(io)?;
    file.commit().map_err(io)
}

/// A writer that counts the bytes written through it (for the PDF cross-reference table).
pub(crate) struct Counting<W> {
    pub(crate) inner: W,
    pub(crate) count: u64,
}

impl<W: Write> Write for Counting<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.count += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_follows_the_extension() {
        assert_eq!(Format::from_path(Path::new("a/b.json")), Some(Format::Json));
        assert_eq!(Format::from_path(Path::new("b.PDF")), Some(Format::Pdf));
        assert_eq!(Format::from_path(Path::new("b.Svg")), Some(Format::Svg));
        assert_eq!(Format::from_path(Path::new("b.png")), None);
        assert_eq!(Format::from_path(Path::new("json")), None);
    }
}
