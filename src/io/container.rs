//! The chunked container of format version 2 and later (see `schema/FORMAT.md`):
//!
//! ```text
//! magic "TRIPAINT" | version: u32 LE | chunk* | "END " chunk
//! chunk = tag: [u8; 4] | len: u64 LE | crc32: u32 LE | payload: [u8; len]
//! ```
//!
//! The CRC-32 (IEEE 802.3, the one zip and PNG use) covers the tag, the length and the payload,
//! so a damaged chunk header is caught as surely as a damaged payload. A reader skips the chunks
//! whose tag it does not know (after checking their CRC).

/// Bytes of the file header: magic and version.
pub const HEADER_BYTES: usize = 12;
/// Bytes of a chunk header: tag, length, CRC.
pub const CHUNK_HEADER_BYTES: usize = 16;

pub const HEAD: [u8; 4] = *b"HEAD";
pub const SNAP: [u8; 4] = *b"SNAP";
/// The optional preview picture (see [`super::preview`]), right after `HEAD`.
pub const PREV: [u8; 4] = *b"PREV";
pub const END: [u8; 4] = *b"END ";

/// Continues a CRC-32 over more bytes: start from `0`, feed every part in order. `crc32fast`
/// folds 64 bytes per step with carry-less multiplication where the CPU has it (about 6x the
/// slicing-by-8 tables this replaced: the 20 MB benchmark file in 2.9 ms instead of 14.5),
/// and falls back to tables.
pub fn crc32_update(crc: u32, bytes: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new_with_initial(crc);
    h.update(bytes);
    h.finalize()
}

pub fn crc32(bytes: &[u8]) -> u32 {
    crc32_update(0, bytes)
}

/// A chunk's CRC: over its tag, its length and its payload (given in `parts`, in order).
pub fn chunk_crc(tag: [u8; 4], len: u64, parts: &[&[u8]]) -> u32 {
    let crc = crc32_update(0, &tag);
    let crc = crc32_update(crc, &len.to_le_bytes());
    parts.iter().fold(crc, |crc, p| crc32_update(crc, p))
}

/// One chunk's bytes (tag, length, CRC, payload), the payload being the concatenation of
/// `parts`.
pub fn encode_chunk(tag: [u8; 4], parts: &[&[u8]]) -> Vec<u8> {
    let len: usize = parts.iter().map(|p| p.len()).sum();
    let crc = chunk_crc(tag, len as u64, parts);
    let mut out = Vec::with_capacity(16 + len);
    out.extend_from_slice(&tag);
    out.extend_from_slice(&(len as u64).to_le_bytes());
    out.extend_from_slice(&crc.to_le_bytes());
    for p in parts {
        out.extend_from_slice(p);
    }
    out
}

/// Builds a file in memory: header, chunks, then `END `.
pub struct Writer {
    bytes: Vec<u8>,
}

impl Writer {
    pub fn new(magic: &[u8; 8], version: u32) -> Writer {
        let mut bytes = Vec::with_capacity(1 << 16);
        bytes.extend_from_slice(magic);
        bytes.extend_from_slice(&version.to_le_bytes());
        Writer { bytes }
    }

    pub fn chunk(&mut self, tag: [u8; 4], payload: &[u8]) {
        self.bytes.extend(encode_chunk(tag, &[payload]));
    }

    /// Appends chunks encoded elsewhere with [`encode_chunk`] (on another thread, say).
    pub fn encoded_chunks(&mut self, chunks: &[u8]) {
        self.bytes.extend_from_slice(chunks);
    }

    pub fn finish(mut self) -> Vec<u8> {
        self.chunk(END, &[]);
        self.bytes
    }
}

/// One chunk as read: its position in the file (for error messages) and its payload.
#[derive(Clone, Copy, Debug)]
pub struct Chunk<'a> {
    /// 0 for the first chunk.
    pub index: usize,
    /// Byte offset of the chunk header in the file.
    pub offset: usize,
    pub tag: [u8; 4],
    pub payload: &'a [u8],
}

impl Chunk<'_> {
    /// "chunk 3 (SNAP) at byte 1234", for error messages.
    pub fn name(&self) -> String {
        format!(
            "chunk {} ({}) at byte {}",
            self.index,
            tag_name(self.tag),
            self.offset
        )
    }
}

/// A tag as text when it is printable ASCII, else as hex.
pub fn tag_name(tag: [u8; 4]) -> String {
    if tag.iter().all(|b| b.is_ascii_graphic() || *b == b' ') {
        String::from_utf8_lossy(&tag).trim_end().to_string()
    } else {
        format!(
            "0x{}",
            tag.iter().map(|b| format!("{b:02x}")).collect::<String>()
        )
    }
}

/// The chunks after the file header, each with its CRC verified, up to and including `END `,
/// which must be the last bytes of the file. Each error is one line saying what is wrong where.
pub struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
    index: usize,
    done: bool,
}

impl<'a> Reader<'a> {
    /// `bytes` is the whole file; reading starts after its header.
    pub fn new(bytes: &'a [u8]) -> Reader<'a> {
        Reader {
            bytes,
            at: HEADER_BYTES.min(bytes.len()),
            index: 0,
            done: false,
        }
    }

    /// The next chunk; `Ok(None)` after `END `.
    pub fn next_chunk(&mut self) -> Result<Option<Chunk<'a>>, String> {
        if self.done {
            return Ok(None);
        }
        let (index, offset) = (self.index, self.at);
        let rest = &self.bytes[offset..];
        if rest.is_empty() {
            return Err(match index {
                0 => "the file ends after its header, without chunks".to_string(),
                _ => format!(
                    "the file ends after chunk {} without its END chunk",
                    index - 1
                ),
            });
        }
        if rest.len() < CHUNK_HEADER_BYTES {
            return Err(format!(
                "the file ends inside the header of chunk {index} at byte {offset}"
            ));
        }
        let tag: [u8; 4] = rest[0..4].try_into().expect("4 bytes");
        let len = u64::from_le_bytes(rest[4..12].try_into().expect("8 bytes"));
        let crc = u32::from_le_bytes(rest[12..16].try_into().expect("4 bytes"));
        let available = (rest.len() - CHUNK_HEADER_BYTES) as u64;
        let what = format!("chunk {index} ({}) at byte {offset}", tag_name(tag));
        if len > available {
            return Err(format!(
                "{what} is truncated: it claims {len} bytes, {available} remain"
            ));
        }
        let payload = &rest[CHUNK_HEADER_BYTES..CHUNK_HEADER_BYTES + len as usize];
        if chunk_crc(tag, len, &[payload]) != crc {
            return Err(format!("{what}: checksum mismatch"));
        }
        self.at = offset + CHUNK_HEADER_BYTES + len as usize;
        self.index += 1;
        if tag == END {
            self.done = true;
            if !payload.is_empty() {
                return Err(format!(
                    "{what} has {len} bytes of contents, it must have none"
                ));
            }
            let after = self.bytes.len() - self.at;
            if after > 0 {
                return Err(format!("{after} unexpected bytes after the END chunk"));
            }
        }
        Ok(Some(Chunk {
            index,
            offset,
            tag,
            payload,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_matches_the_standard_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32_update(crc32(b"1234"), b"56789"), 0xCBF4_3926);
        assert_eq!(
            crc32(b"The quick brown fox jumps over the lazy dog"),
            0x414F_A339
        );
        // Slicing by 8 agrees with the bit-by-bit definition at every length and split.
        let data: Vec<u8> = (0..300u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        let bitwise = |bytes: &[u8]| {
            let mut c = !0u32;
            for &b in bytes {
                c ^= u32::from(b);
                for _ in 0..8 {
                    c = if c & 1 != 0 {
                        0xEDB8_8320 ^ (c >> 1)
                    } else {
                        c >> 1
                    };
                }
            }
            !c
        };
        for n in [0, 1, 7, 8, 9, 15, 16, 17, 63, 300] {
            assert_eq!(crc32(&data[..n]), bitwise(&data[..n]), "length {n}");
            let (a, b) = data[..n].split_at(n / 3);
            assert_eq!(
                crc32_update(crc32(a), b),
                bitwise(&data[..n]),
                "length {n} split"
            );
        }
    }

    #[test]
    fn chunks_round_trip_and_unknown_tags_are_returned() {
        let mut w = Writer::new(b"TRIPAINT", 9);
        w.chunk(*b"ABCD", b"hello");
        w.chunk(*b"\x00\x01\x02\x03", b"");
        let bytes = w.finish();
        let mut r = Reader::new(&bytes);
        let a = r.next_chunk().unwrap().unwrap();
        assert_eq!(
            (a.tag, a.payload, a.index, a.offset),
            (*b"ABCD", &b"hello"[..], 0, 12)
        );
        let b = r.next_chunk().unwrap().unwrap();
        assert_eq!(tag_name(b.tag), "0x00010203");
        assert_eq!(r.next_chunk().unwrap().unwrap().tag, END);
        assert!(r.next_chunk().unwrap().is_none());
    }

    #[test]
    fn damage_is_named() {
        let mut w = Writer::new(b"TRIPAINT", 9);
        w.chunk(*b"ABCD", b"hello");
        let bytes = w.finish();
        let first = |b: &[u8]| Reader::new(b).next_chunk().map(|_| ());
        let mut flipped = bytes.clone();
        flipped[30] ^= 1;
        assert!(
            first(&flipped)
                .unwrap_err()
                .contains("chunk 0 (ABCD) at byte 12: checksum mismatch")
        );
        assert!(
            first(&bytes[..20])
                .unwrap_err()
                .contains("inside the header of chunk 0")
        );
        assert!(first(&bytes[..30]).unwrap_err().contains("truncated"));
        let mut longer = bytes.clone();
        longer.push(0);
        let mut r = Reader::new(&longer);
        r.next_chunk().unwrap();
        assert!(
            r.next_chunk()
                .unwrap_err()
                .contains("1 unexpected bytes after the END chunk")
        );
        let mut r = Reader::new(&bytes[..bytes.len() - 16]);
        r.next_chunk().unwrap();
        assert!(
            r.next_chunk()
                .unwrap_err()
                .contains("without its END chunk")
        );
    }
}
