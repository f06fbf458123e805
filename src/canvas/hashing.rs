//! The hash maps and sets of compositing's and loading's local work, keyed by small integers
//! (point and triangle ids, directed edges): `foldhash`'s fast hasher, seeded at random once per
//! process.
//!
//! The seed matters because loading fills these maps with ids a file chooses. FxHash (rustc's
//! hasher, used here before) leaves the low bits of a hash, which pick a key's bucket, to the low
//! bits of the key's last word, so a crafted file could make every directed edge of a delta
//! collide: 80,000 such edges took 0.45 s to insert and each doubling four times as long (a
//! 20 MB file would have kept a load busy for minutes), where foldhash takes 2 ms. No painting
//! and no loaded document depends on the maps' iteration order, so the random seed changes none:
//! the same script paints byte-identical files in every process (`tests/it/determinism.rs` runs it
//! in two). Only which fault a broken file is reported for, when it has several, may differ
//! between runs (some checks walk a map).

use std::collections::{HashMap, HashSet};

pub(crate) type FastMap<K, V> = HashMap<K, V, foldhash::fast::RandomState>;
pub(crate) type FastSet<K> = HashSet<K, foldhash::fast::RandomState>;

#[cfg(test)]
mod tests {
    use std::hash::BuildHasher;

    use super::*;

    /// Directed edges a crafted file could choose so that FxHash sends them all to one bucket
    /// (the low 20 bits of `rotl(a * K, 5) ^ b` are zero): here they spread over the buckets
    /// of a table their size, as random keys would.
    #[test]
    fn keys_crafted_against_fxhash_spread_over_the_buckets() {
        const K: u64 = 0x51_7c_c1_b7_27_22_0a_95;
        let fx = |(a, b): (u32, u32)| {
            let s = u64::from(a).wrapping_mul(K);
            (s.rotate_left(5) ^ u64::from(b)).wrapping_mul(K)
        };
        let keys: Vec<(u32, u32)> = (0..1u32 << 16)
            .map(|a| {
                let b = (u64::from(a).wrapping_mul(K).rotate_left(5) & 0xf_ffff) as u32;
                (a, b)
            })
            .collect();
        let buckets = |hash: &dyn Fn((u32, u32)) -> u64| {
            let mut used: FastSet<u64> = FastSet::default();
            used.extend(keys.iter().map(|&k| hash(k) & 0xffff));
            used.len()
        };
        // The attack: under FxHash, all 65,536 keys share one of 65,536 buckets.
        assert_eq!(buckets(&fx), 1);
        let state = FastMap::<(u32, u32), ()>::default().hasher().clone();
        let spread = buckets(&|k| state.hash_one(k));
        // Random keys would fill 1 - 1/e of them (41,427); allow for chance.
        assert!(spread > 39_000, "{spread} buckets");
    }
}
