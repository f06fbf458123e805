//! Format version 1 (frozen): version 0's payload ([`super::v0::FileV0`]) followed by a
//! little-endian `u64` FNV-1a hash of it, so that damage is reported instead of loading as a
//! different painting. An interim format; loading replays the strokes like version 0.

/// Bytes after the payload: the hash.
pub const TRAILER_BYTES: usize = 8;

/// 64-bit FNV-1a: every single-byte change of the input changes the hash (each step is a
/// bijection of the state).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The payload of a version-1 body (everything after the header), once its hash matches.
pub fn payload(body: &[u8]) -> Result<&[u8], String> {
    if body.len() < TRAILER_BYTES {
        return Err("the file ends inside its header".into());
    }
    let (payload, trailer) = body.split_at(body.len() - TRAILER_BYTES);
    if fnv1a(payload).to_le_bytes() != trailer {
        return Err("its contents do not match their checksum".into());
    }
    Ok(payload)
}
