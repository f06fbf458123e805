//! The `.tri` file: a painting's whole history.
//!
//! Provisional format (version 0; see README "File format"): the magic bytes `TRIPAINT`, a
//! little-endian `u32` format version, then one bincode-2 (standard configuration) payload with
//! the canvas size and background, every snapshot's parent and the stroke that made it, and
//! the current snapshot. Loading replays the strokes, which the pipeline does deterministically,
//! and `tripaint check` validates every snapshot. Saving writes a temporary file in the same folder, flushes it
//! to disk and renames it over the target, so a crash never leaves a half-written painting.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::canvas::{Canvas, CanvasError, CheckError};
use crate::color::Rgba;
use crate::history::{History, HistoryError, SnapshotId};
use crate::stroke::Stroke;

pub const MAGIC: &[u8; 8] = b"TRIPAINT";
pub const FORMAT_VERSION: u32 = 0;
/// Largest file accepted, so a corrupted length can never ask for absurd memory.
const MAX_FILE_BYTES: u64 = 4 << 30;

#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{0}: not a tripaint file (bad magic bytes)")]
    Magic(PathBuf),
    #[error("{path}: file format version {found} is not supported (this build reads {FORMAT_VERSION})")]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: corrupted or truncated: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    #[error("{path}: snapshot {snapshot} does not replay: {source}")]
    Replay { path: PathBuf, snapshot: SnapshotId, source: CanvasError },
    #[error("{path}: snapshot {snapshot} fails its check: {source}")]
    Check { path: PathBuf, snapshot: SnapshotId, source: CheckError },
}

#[derive(Serialize, Deserialize)]
struct FileV0 {
    width: f64,
    height: f64,
    background: Rgba,
    /// Snapshots 1.. in id order: (parent, stroke). Snapshot 0 is the blank canvas.
    nodes: Vec<(SnapshotId, Stroke)>,
    current: SnapshotId,
}

/// Writes `history` to `path` atomically (temporary file, flush, rename).
pub fn save(history: &History, path: &Path) -> Result<(), FileError> {
    let blank = history.canvas(0).expect("the root always exists");
    let nodes = history
        .timeline()
        .skip(1)
        .map(|(_, n)| (n.parent.unwrap_or(0), n.stroke.as_deref().cloned().expect("non-root has a stroke")))
        .collect();
    let file = FileV0 {
        width: blank.width(),
        height: blank.height(),
        background: blank.background(),
        nodes,
        current: history.current_id(),
    };
    let payload = bincode::serde::encode_to_vec(&file, bincode::config::standard())
        .map_err(|e| FileError::Corrupt { path: path.into(), reason: e.to_string() })?;
    let mut bytes = Vec::with_capacity(payload.len() + 12);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&payload);
    write_atomically(path, &bytes)
}

/// Writes `bytes` to a temporary file beside `path`, syncs it and renames it over `path`.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    let io = |source| FileError::Io { path: path.into(), source };
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io)
}

/// Reads a history; `on_snapshot(done, total)` reports progress while strokes replay.
pub fn load(path: &Path, mut on_snapshot: impl FnMut(usize, usize)) -> Result<History, FileError> {
    let corrupt = |reason: String| FileError::Corrupt { path: path.into(), reason };
    let len = std::fs::metadata(path).map_err(|source| FileError::Io { path: path.into(), source })?.len();
    if len > MAX_FILE_BYTES {
        return Err(corrupt(format!("{len} bytes is larger than any painting")));
    }
    let bytes = std::fs::read(path).map_err(|source| FileError::Io { path: path.into(), source })?;
    if bytes.len() < 12 || &bytes[..8] != MAGIC {
        return Err(FileError::Magic(path.into()));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(FileError::Version { path: path.into(), found: version });
    }
    let config = bincode::config::standard().with_limit::<{ 1 << 30 }>();
    let (file, used): (FileV0, usize) =
        bincode::serde::decode_from_slice(&bytes[12..], config).map_err(|e| corrupt(e.to_string()))?;
    if used != bytes.len() - 12 {
        return Err(corrupt(format!("{} unexpected bytes after the history", bytes.len() - 12 - used)));
    }
    let blank = Canvas::blank(file.width, file.height, file.background)
        .map_err(|e| corrupt(e.to_string()))?;
    let mut history = History::new(blank);
    let total = file.nodes.len();
    for (i, (parent, stroke)) in file.nodes.into_iter().enumerate() {
        let id = i as SnapshotId + 1;
        if parent >= id {
            return Err(corrupt(format!("snapshot {id} names parent {parent}, which comes after it")));
        }
        history.jump(parent).map_err(|e| corrupt(e.to_string()))?;
        let canvas = history
            .current()
            .paint(&stroke)
            .map_err(|source| FileError::Replay { path: path.into(), snapshot: id, source })?;
        history.push(canvas, Some(Arc::new(stroke)));
        on_snapshot(i + 1, total);
    }
    history.jump(file.current).map_err(|e| match e {
        HistoryError::NoSnapshot(..) => corrupt(format!("current snapshot {} does not exist", file.current)),
        other => corrupt(other.to_string()),
    })?;
    Ok(history)
}
