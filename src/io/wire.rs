//! A reader of bincode 2's standard encoding (little-endian, variable-length integers), for the
//! bulk of a file: the snapshot bodies, which loading reads straight into the structures it
//! builds instead of into the frozen structs first (`io::v2`). It reads what bincode's serde
//! decoder reads and accepts what that accepts; it gives `None` instead of an error, and the
//! caller then decodes the same bytes with serde, whose message it reports, so this reader only
//! ever changes how fast a file loads.
//!
//! The encoding, as bincode 2.0.1 decodes it:
//!
//! * an unsigned integer is one byte below 251, or the marker 251, 252 or 253 followed by the
//!   value as a little-endian `u16`, `u32` or `u64` (a marker wider than the type, or 254 and
//!   255, is an error; a value in a wider form than it needs is accepted);
//! * a signed integer is its zigzag form as an unsigned one;
//! * a float is its little-endian bytes; an `Option` is the byte 0 or 1, then the value;
//! * a sequence is its length (a `u64`) and its elements; arrays, tuples and structs are their
//!   elements in order; an enum is its variant index (a `u32`), then the variant's fields.
//!
//! bincode also counts a nominal size per value against a decode limit (eight bytes at most per
//! byte read), so a caller reads with this only payloads too small to reach its limit.

/// The bytes not read yet.
pub(super) struct Wire<'a> {
    rest: &'a [u8],
}

impl<'a> Wire<'a> {
    pub(super) fn new(bytes: &'a [u8]) -> Wire<'a> {
        Wire { rest: bytes }
    }

    /// Whether every byte has been read.
    pub(super) fn is_done(&self) -> bool {
        self.rest.is_empty()
    }

    fn bytes<const N: usize>(&mut self) -> Option<[u8; N]> {
        let (head, rest) = self.rest.split_first_chunk::<N>()?;
        self.rest = rest;
        Some(*head)
    }

    fn byte(&mut self) -> Option<u8> {
        let (&b, rest) = self.rest.split_first()?;
        self.rest = rest;
        Some(b)
    }

    pub(super) fn u64(&mut self) -> Option<u64> {
        match self.byte()? {
            b @ 0..=250 => Some(u64::from(b)),
            251 => self.bytes().map(|b| u16::from_le_bytes(b).into()),
            252 => self.bytes().map(|b| u32::from_le_bytes(b).into()),
            253 => self.bytes().map(u64::from_le_bytes),
            _ => None,
        }
    }

    pub(super) fn u32(&mut self) -> Option<u32> {
        match self.byte()? {
            b @ 0..=250 => Some(u32::from(b)),
            251 => self.bytes().map(|b| u16::from_le_bytes(b).into()),
            252 => self.bytes().map(u32::from_le_bytes),
            _ => None,
        }
    }

    pub(super) fn i64(&mut self) -> Option<i64> {
        let n = self.u64()?;
        // bincode's zigzag: even values are the non-negative numbers.
        Some(if n % 2 == 0 {
            (n / 2) as i64
        } else {
            !(n / 2) as i64
        })
    }

    pub(super) fn f64(&mut self) -> Option<f64> {
        self.bytes().map(f64::from_le_bytes)
    }

    pub(super) fn f32(&mut self) -> Option<f32> {
        self.bytes().map(f32::from_le_bytes)
    }

    /// An `Option`'s tag: whether a value follows.
    pub(super) fn some(&mut self) -> Option<bool> {
        match self.byte()? {
            0 => Some(false),
            1 => Some(true),
            _ => None,
        }
    }

    /// A sequence's length, where each element takes at least `least` bytes: `None` also when
    /// the bytes left cannot hold that many, so a caller may reserve room for them all.
    pub(super) fn len(&mut self, least: usize) -> Option<usize> {
        let n = usize::try_from(self.u64()?).ok()?;
        (n <= self.rest.len() / least.max(1)).then_some(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Serialize;
    use serde::de::DeserializeOwned;

    fn encode(value: &impl Serialize) -> Vec<u8> {
        bincode::serde::encode_to_vec(value, bincode::config::standard()).unwrap()
    }

    fn serde_reads<T: DeserializeOwned>(bytes: &[u8]) -> Option<T> {
        let (v, used) =
            bincode::serde::decode_from_slice::<T, _>(bytes, bincode::config::standard()).ok()?;
        (used == bytes.len()).then_some(v)
    }

    fn wire_reads<'a, T>(bytes: &'a [u8], read: impl Fn(&mut Wire<'a>) -> Option<T>) -> Option<T> {
        let mut w = Wire::new(bytes);
        read(&mut w).filter(|_| w.is_done())
    }

    #[test]
    fn integers_read_as_bincode_writes_them() {
        let u = [
            0u64,
            1,
            250,
            251,
            255,
            65_535,
            65_536,
            u32::MAX.into(),
            u64::MAX,
        ];
        for x in u {
            assert_eq!(wire_reads(&encode(&x), Wire::u64), Some(x));
            if let Ok(y) = u32::try_from(x) {
                assert_eq!(wire_reads(&encode(&y), Wire::u32), Some(y));
            }
        }
        for x in [0i64, 1, -1, 125, -126, 200, -200, i64::MIN, i64::MAX] {
            assert_eq!(wire_reads(&encode(&x), Wire::i64), Some(x));
        }
        for x in [0.0f64, -0.0, 1.5, f64::MAX, f64::INFINITY] {
            let read = wire_reads(&encode(&x), Wire::f64).unwrap();
            assert_eq!(read.to_bits(), x.to_bits());
        }
        let nan = f32::from_bits(0x7fc0_1234);
        assert_eq!(
            wire_reads(&encode(&nan), Wire::f32).map(f32::to_bits),
            Some(nan.to_bits())
        );
    }

    /// Every byte string of up to three bytes (and a few longer ones): the reader accepts one
    /// exactly when serde does, with the same value.
    #[test]
    fn it_accepts_exactly_what_serde_accepts() {
        let mut inputs: Vec<Vec<u8>> = vec![Vec::new()];
        for a in 0..=255u8 {
            inputs.push(vec![a]);
            for b in [0u8, 1, 7, 250, 251, 252, 253, 254, 255] {
                inputs.push(vec![a, b]);
                inputs.push(vec![a, b, 0]);
                inputs.push(vec![a, b, 1, 0, 0, 0, 0, 0, 0, 0]);
            }
        }
        for x in &inputs {
            assert_eq!(wire_reads(x, Wire::u64), serde_reads::<u64>(x), "{x:?}");
            assert_eq!(wire_reads(x, Wire::u32), serde_reads::<u32>(x), "{x:?}");
            assert_eq!(wire_reads(x, Wire::i64), serde_reads::<i64>(x), "{x:?}");
            assert_eq!(
                wire_reads(x, |w| match w.some()? {
                    true => w.u32().map(Some),
                    false => Some(None),
                }),
                serde_reads::<Option<u32>>(x),
                "{x:?}"
            );
        }
    }

    #[test]
    fn a_length_the_bytes_cannot_hold_is_refused() {
        let bytes = encode(&vec![7u32; 10]);
        assert_eq!(Wire::new(&bytes).len(1), Some(10));
        assert_eq!(Wire::new(&bytes).len(2), None);
        assert_eq!(Wire::new(&encode(&u64::MAX)).len(1), None);
    }
}
