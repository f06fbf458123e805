//! The `.tri` file: a painting's whole history tree, so undo survives saving and reopening.
//!
//! Every file starts with the magic bytes `TRIPAINT` and a little-endian `u32` format version;
//! `schema/FORMAT.md` documents the byte layout of each version, the version table and the
//! chunk tags. The current version, 3 ([`v3`], read and written by [`v2`]), is a sequence of
//! length-prefixed, tagged, CRC-32-checked chunks ([`container`]): a header, then one chunk per
//! snapshot holding the stroke that made it and its delta against its parent (points,
//! boundary edges, colour arcs and triangles added, removed or changed), so a file grows with what the strokes changed, not
//! with the number of snapshots times the canvas size. Loading applies each delta to a clone of
//! its parent, so the snapshots share their structure as they did when painted.
//!
//! Older versions keep loading through the migration chain in [`load`]: versions 0 and 1 (one
//! payload of strokes, without and with a checksum) are replayed stroke by stroke into a
//! [`History`]; version 2, whose deltas never remove a point, is read delta by delta as version
//! 3 without removals. The next save writes version 3.
//!
//! Saving never loses work: the file is written to a temporary file in the same folder, synced
//! and renamed over the old one. A truncated, corrupted or foreign file is a one-line error
//! naming the file and what is wrong with it, never a panic, and loading never writes.

pub mod atomic;
pub mod container;
pub mod preview;
pub mod v0;
pub mod v1;
pub mod v2;
pub mod v3;
mod wire;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::canvas::{Canvas, CanvasError, CheckError};
use crate::color::Rgba;
use crate::history::{History, SnapshotId};
use crate::stroke::Stroke;

pub const MAGIC: &[u8; 8] = b"TRIPAINT";
/// The version [`save`] writes.
pub const FORMAT_VERSION: u32 = v3::VERSION;
/// Every version [`load`] reads.
pub const READABLE_VERSIONS: [u32; 4] = [0, 1, 2, 3];
/// Largest file accepted, so a corrupted length can never ask for absurd memory.
const MAX_FILE_BYTES: u64 = 4 << 30;

#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{0}: not a tripaint file (bad magic bytes)")]
    Magic(PathBuf),
    #[error(
        "{path}: file format version {found} is not supported (this build reads 0 to {FORMAT_VERSION})"
    )]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: corrupted or truncated: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    #[error("{path}: cannot encode the preview picture: {reason}")]
    Preview { path: PathBuf, reason: String },
    #[error("{path}: snapshot {snapshot} does not replay: {error}")]
    Replay {
        path: PathBuf,
        snapshot: SnapshotId,
        error: CanvasError,
    },
    #[error("{path}: snapshot {snapshot} fails its check: {error}")]
    Check {
        path: PathBuf,
        snapshot: SnapshotId,
        error: CheckError,
    },
}

/// Writes `history` to `path` in the current format, atomically (temporary file, sync, rename):
/// on any error the file on disk is left as it was.
pub fn save(history: &History, path: &Path) -> Result<(), FileError> {
    write_atomically(path, &v2::encode(history))
}

/// [`save`] with a preview picture of the current snapshot (see [`preview`]) when `image` is
/// given: the editor's saves carry one, so that opening shows the painting at once.
pub fn save_with_preview(
    history: &History,
    path: &Path,
    image: Option<&crate::render::Image>,
) -> Result<(), FileError> {
    let payload = match image {
        Some(image) => Some(
            preview::encode_payload(history.current_id(), image).map_err(|reason| {
                FileError::Preview {
                    path: path.into(),
                    reason,
                }
            })?,
        ),
        None => None,
    };
    write_atomically(path, &v2::encode_with_preview(history, payload.as_deref()))
}

/// The bytes of `history` in format `version` (one of [`READABLE_VERSIONS`]), for tests and
/// golden files; versions 0 and 1 do not record redo children. `None` for other versions.
#[doc(hidden)]
pub fn encode_version(history: &History, version: u32) -> Option<Vec<u8>> {
    let old = || {
        bincode::serde::encode_to_vec(v0::FileV0::of(history), bincode::config::standard())
            .expect("plain data always encodes")
    };
    let mut bytes = MAGIC.to_vec();
    bytes.extend_from_slice(&version.to_le_bytes());
    match version {
        0 => bytes.extend(old()),
        1 => {
            let payload = old();
            bytes.extend_from_slice(&payload);
            bytes.extend_from_slice(&v1::fnv1a(&payload).to_le_bytes());
        }
        2 => return v2::encode_v2(history),
        3 => return Some(v2::encode(history)),
        _ => return None,
    }
    Some(bytes)
}

/// Writes `bytes` to a temporary file beside `path`, syncs it and renames it over `path` (see
/// [`atomic`]): on any error the file on disk is left as it was.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    atomic::write(path, bytes).map_err(|error| FileError::Io {
        path: path.into(),
        error,
    })
}

/// Reads a history of any readable version; `on_snapshot(done, total)` reports progress.
///
/// ```
/// use tripaint::canvas::Canvas;
/// use tripaint::color::Rgba;
/// use tripaint::history::History;
/// use tripaint::stroke::Stroke;
///
/// let mut h = History::new(Canvas::blank(800.0, 600.0, Rgba::WHITE)?);
/// h.paint(Stroke::hard(8.0, Rgba::new(0.9, 0.2, 0.1, 0.7)).through([(100.0, 100.0), (700.0, 500.0)]))?;
/// h.undo();
/// let dir = tempfile::tempdir()?;
/// let path = dir.path().join("painting.tri");
/// tripaint::io::save(&h, &path)?;
/// let loaded = tripaint::io::load(&path, |_done, _total| {})?;
/// assert_eq!(loaded.len(), 2); // the whole history, the undone stroke included
/// assert_eq!(loaded.current_id(), 0); // and where it stood
/// assert_eq!(loaded.canvas(1)?, h.canvas(1)?); // snapshots round trip exactly
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn load(path: &Path, on_snapshot: impl FnMut(usize, usize)) -> Result<History, FileError> {
    let io = |error| FileError::Io {
        path: path.into(),
        error,
    };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_FILE_BYTES {
        return Err(FileError::Corrupt {
            path: path.into(),
            reason: format!("{len} bytes is larger than any painting"),
        });
    }
    let bytes = std::fs::read(path).map_err(io)?;
    decode_file(path, Arc::new(bytes), on_snapshot)
}

/// Reads a history from the bytes of a file; `path` only names it in errors.
pub fn decode(
    path: &Path,
    bytes: &[u8],
    on_snapshot: impl FnMut(usize, usize),
) -> Result<History, FileError> {
    decode_file(path, Arc::new(bytes.to_vec()), on_snapshot)
}

/// [`decode`] of bytes it may keep: a version-2 load keeps each snapshot's body for the next
/// save in place in them.
fn decode_file(
    path: &Path,
    file: Arc<Vec<u8>>,
    on_snapshot: impl FnMut(usize, usize),
) -> Result<History, FileError> {
    let bytes = &file[..];
    if bytes.len() < container::HEADER_BYTES || &bytes[..8] != MAGIC {
        return Err(FileError::Magic(path.into()));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    let body = &bytes[container::HEADER_BYTES..];
    let corrupt = |reason: String| FileError::Corrupt {
        path: path.into(),
        reason,
    };
    // The migration chain: each old version is read into the current in-memory form.
    match version {
        0 => replay(path, v0_file(body).map_err(corrupt)?, on_snapshot),
        1 => replay(
            path,
            v0_file(v1::payload(body).map_err(corrupt)?).map_err(corrupt)?,
            on_snapshot,
        ),
        // Version 2 is version 3 without removals: its deltas are read as they are.
        v2::VERSION => v2::decode_shared(path, &file, v2::Layout::V2, on_snapshot),
        v3::VERSION => v2::decode_shared(path, &file, v2::Layout::V3, on_snapshot),
        found => Err(FileError::Version {
            path: path.into(),
            found,
        }),
    }
}

fn v0_file(payload: &[u8]) -> Result<v0::FileV0, String> {
    let config = bincode::config::standard().with_limit::<{ 1 << 30 }>();
    let (file, used): (v0::FileV0, usize) =
        bincode::serde::decode_from_slice(payload, config).map_err(|e| e.to_string())?;
    if used != payload.len() {
        return Err(format!(
            "{} unexpected bytes after the history",
            payload.len() - used
        ));
    }
    Ok(file)
}

/// Versions 0 and 1: rebuilds the history by painting every stroke on its parent.
fn replay(
    path: &Path,
    file: v0::FileV0,
    mut on_snapshot: impl FnMut(usize, usize),
) -> Result<History, FileError> {
    let corrupt = |reason: String| FileError::Corrupt {
        path: path.into(),
        reason,
    };
    let blank = Canvas::blank(file.width, file.height, Rgba(file.background))
        .map_err(|e| corrupt(e.to_string()))?;
    let mut history = History::new(blank);
    let total = file.nodes.len();
    for (i, (parent, stroke)) in file.nodes.into_iter().enumerate() {
        let id = i as SnapshotId + 1;
        if parent >= id {
            return Err(corrupt(format!(
                "snapshot {id} names parent {parent}, which comes after it"
            )));
        }
        history.jump(parent).map_err(|e| corrupt(e.to_string()))?;
        let stroke = Stroke::from(stroke);
        let canvas = history
            .current()
            .paint(&stroke)
            .map_err(|error| FileError::Replay {
                path: path.into(),
                snapshot: id,
                error,
            })?;
        history.push(canvas, Some(Arc::new(stroke)));
        on_snapshot(i + 1, total);
    }
    history
        .jump(file.current)
        .map_err(|_| corrupt(format!("current snapshot {} does not exist", file.current)))?;
    Ok(history)
}
