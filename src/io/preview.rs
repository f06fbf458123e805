//! The preview picture a file may carry (the optional `PREV` chunk, see `schema/FORMAT.md`),
//! so that a program opening a large painting can show it at once, before the history is
//! built, as Krita keeps `mergedimage.png` beside its layers.
//!
//! The chunk comes right after `HEAD`, so [`read`] finds it by reading the file's first bytes
//! only: the header, `HEAD`, then chunks up to the first `SNAP` (each checked against its
//! CRC), whatever the size of the rest. Its payload is the pictured snapshot's id (`u64` LE)
//! followed by a PNG stream of the whole canvas, at most [`MAX_SIDE`] pixels a side. Readers
//! that do not know the chunk skip it, as they skip any unknown chunk.

use std::fs::File;
use std::io::{BufReader, Cursor, Read};
use std::path::Path;

use glam::DVec2;

use super::container::{self, CHUNK_HEADER_BYTES, HEADER_BYTES, tag_name};
use super::{FileError, MAGIC, v2};
use crate::history::SnapshotId;
use crate::render::Image;

/// The longest side of a stored preview, in pixels.
pub const MAX_SIDE: u32 = 1024;
/// Largest `PREV` payload [`read`] accepts (a PNG of `MAX_SIDE` squared is far smaller).
const MAX_PAYLOAD: u64 = 64 << 20;

/// A file's preview: which snapshot it pictures, the canvas size (from `HEAD`) and the picture
/// of the whole canvas.
#[derive(Clone, Debug, PartialEq)]
pub struct Preview {
    pub snapshot: SnapshotId,
    pub canvas_size: DVec2,
    pub image: Image,
}

/// The pixel size of the preview of a `size` canvas: the canvas scaled to fit [`MAX_SIDE`],
/// never up, at least one pixel a side.
pub fn pixel_size(size: DVec2) -> (u32, u32) {
    let scale = (f64::from(MAX_SIDE) / size.max_element()).min(1.0);
    let side = |v: f64| (v * scale).round().clamp(1.0, f64::from(MAX_SIDE)) as u32;
    (side(size.x), side(size.y))
}

/// The `PREV` payload of `image`, picturing snapshot `snapshot`.
pub fn encode_payload(snapshot: SnapshotId, image: &Image) -> Result<Vec<u8>, String> {
    let mut out = snapshot.to_le_bytes().to_vec();
    image.encode_png(&mut out)?;
    Ok(out)
}

fn decode_payload(payload: &[u8]) -> Result<(SnapshotId, Image), String> {
    let (id, png) = payload
        .split_first_chunk::<8>()
        .ok_or("the preview chunk is shorter than its snapshot id")?;
    let image = Image::decode_png(Cursor::new(png)).map_err(|e| format!("preview PNG: {e}"))?;
    Ok((u64::from_le_bytes(*id), image))
}

/// The preview of the file at `path`, reading only the chunks before the first snapshot.
/// `Ok(None)` for a file without one (written by the command line, or by an older version);
/// an error for a file that is not a readable tripaint file or whose leading chunks are
/// damaged (the full load would say the same).
pub fn read(path: &Path) -> Result<Option<Preview>, FileError> {
    let corrupt = |reason: String| FileError::Corrupt {
        path: path.into(),
        reason,
    };
    let file = File::open(path).map_err(|error| FileError::Io {
        path: path.into(),
        error,
    })?;
    let mut input = BufReader::new(file);
    let mut header = [0u8; HEADER_BYTES];
    if input.read_exact(&mut header).is_err() || &header[..8] != MAGIC {
        return Err(FileError::Magic(path.into()));
    }
    let version = u32::from_le_bytes(header[8..12].try_into().expect("4 bytes"));
    if version < v2::VERSION {
        // Versions 0 and 1 are one payload of strokes: no chunks, no preview.
        return Ok(None);
    }
    let mut canvas_size = None;
    loop {
        let mut head = [0u8; CHUNK_HEADER_BYTES];
        if input.read_exact(&mut head).is_err() {
            return Ok(None);
        }
        let tag: [u8; 4] = head[..4].try_into().expect("4 bytes");
        let len = u64::from_le_bytes(head[4..12].try_into().expect("8 bytes"));
        let crc = u32::from_le_bytes(head[12..16].try_into().expect("4 bytes"));
        if tag == container::SNAP || tag == container::END || len > MAX_PAYLOAD {
            return Ok(None);
        }
        let mut payload = vec![0u8; len as usize];
        input
            .read_exact(&mut payload)
            .map_err(|_| corrupt(format!("the file ends inside its {} chunk", tag_name(tag))))?;
        if container::chunk_crc(tag, len, &[&payload]) != crc {
            return Err(corrupt(format!(
                "the {} chunk fails its CRC check",
                tag_name(tag)
            )));
        }
        match tag {
            container::HEAD => canvas_size = Some(v2::head_size(&payload).map_err(corrupt)?),
            container::PREV => {
                let canvas_size = canvas_size
                    .ok_or_else(|| corrupt("the preview comes before the HEAD chunk".into()))?;
                let (snapshot, image) = decode_payload(&payload).map_err(corrupt)?;
                return Ok(Some(Preview {
                    snapshot,
                    canvas_size,
                    image,
                }));
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canvas::Canvas;
    use crate::color::Rgba;
    use crate::history::History;
    use crate::stroke::Stroke;

    fn painted() -> History {
        let mut h = History::new(Canvas::blank(300.0, 200.0, Rgba::WHITE).unwrap());
        h.paint(
            Stroke::hard(20.0, Rgba::new(0.9, 0.1, 0.1, 1.0))
                .through([(50.0, 100.0), (250.0, 100.0)]),
        )
        .unwrap();
        h
    }

    #[test]
    fn pixel_size_keeps_the_aspect_and_never_enlarges() {
        assert_eq!(pixel_size(DVec2::new(300.0, 200.0)), (300, 200));
        assert_eq!(pixel_size(DVec2::new(4096.0, 1024.0)), (1024, 256));
        assert_eq!(pixel_size(DVec2::new(1e9, 1.0)), (1024, 1));
    }

    #[test]
    fn a_saved_preview_reads_back_and_the_history_still_loads() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.tri");
        let h = painted();
        let mut image = Image::new(30, 20);
        image.set(3, 2, [1, 2, 3, 4]);
        super::super::save_with_preview(&h, &path, Some(&image)).unwrap();
        let p = read(&path).unwrap().expect("a preview");
        assert_eq!(p.snapshot, 1);
        assert_eq!(p.canvas_size, DVec2::new(300.0, 200.0));
        assert_eq!(p.image, image);
        let loaded = super::super::load(&path, |_, _| {}).unwrap();
        assert_eq!(loaded.len(), 2);
        assert_eq!(loaded.current(), h.current());

        // The same history without the preview: the chunk is all that differs.
        let plain = dir.path().join("plain.tri");
        super::super::save(&h, &plain).unwrap();
        assert_eq!(read(&plain).unwrap(), None);
        let (with, without) = (
            std::fs::read(&path).unwrap(),
            std::fs::read(&plain).unwrap(),
        );
        let chunk = encode_payload(1, &image).unwrap().len() + CHUNK_HEADER_BYTES;
        assert_eq!(with.len(), without.len() + chunk);
    }

    #[test]
    fn a_damaged_preview_is_an_error_and_other_files_have_none() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.tri");
        super::super::save_with_preview(&painted(), &path, Some(&Image::new(4, 4))).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        // The PREV chunk's payload starts after the header, HEAD and PREV's chunk header.
        let head_len = u64::from_le_bytes(bytes[16..24].try_into().unwrap()) as usize;
        let at = HEADER_BYTES + CHUNK_HEADER_BYTES + head_len + CHUNK_HEADER_BYTES + 9;
        bytes[at] ^= 0xff;
        std::fs::write(&path, &bytes).unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("PREV chunk fails its CRC check"), "{e}");
        std::fs::write(&path, b"not a painting").unwrap();
        assert!(matches!(read(&path), Err(FileError::Magic(_))));
        let old = dir.path().join("v1.tri");
        std::fs::write(&old, super::super::encode_version(&painted(), 1).unwrap()).unwrap();
        assert_eq!(read(&old).unwrap(), None);
    }

    /// The history reader knows nothing of `PREV` and skips it as any chunk it does not know,
    /// as builds from before the chunk do: a `PREV` holding no picture at all (its CRC intact)
    /// still loads the same history; only [`read`] finds fault with it.
    #[test]
    fn the_history_reader_skips_the_chunk_whatever_it_holds() {
        let dir = tempfile::tempdir().unwrap();
        let h = painted();
        let plain = super::super::v2::encode(&h);
        let head_len = u64::from_le_bytes(plain[16..24].try_into().unwrap()) as usize;
        let at = HEADER_BYTES + CHUNK_HEADER_BYTES + head_len;
        let mut odd = plain[..at].to_vec();
        odd.extend(container::encode_chunk(
            container::PREV,
            &[b"not a picture"],
        ));
        odd.extend(&plain[at..]);
        let path = dir.path().join("odd.tri");
        std::fs::write(&path, &odd).unwrap();
        let loaded = super::super::load(&path, |_, _| {}).unwrap();
        assert_eq!(loaded.len(), h.len());
        assert!(loaded.current() == h.current());
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("preview PNG"), "{e}");
    }
}
