//! The persistent set of boundary edges, stored by their lower end in a [`Dense`] trie.
//!
//! An edge `(a, b)` (`a < b`) is in the list of point `a`; most points are on no boundary or
//! the lower end of one or two boundary edges, so the lists are held inline up to three ids. A lookup is a trie lookup and a scan of a few ids, and a snapshot shares
//! every list a stroke did not change, as with the other collections of the canvas. It replaced
//! an `imbl::OrdSet<Edge>`, whose inserts were a fifth of the instructions of loading a file.
//! The order of iteration is the same: by lower end, then by upper end.

use std::fmt;
use std::sync::Arc;

use super::Edge;
use super::dense::{self, Dense};
use super::ids::PointId;

/// Upper ends a list holds without an allocation.
const INLINE: usize = 3;
/// An unused inline slot (no point has this id: a canvas has fewer than `u32::MAX` points).
const NONE: PointId = PointId(u32::MAX);

/// The upper ends of the edges at one lower end, sorted, never empty in a set.
#[derive(Clone, PartialEq)]
enum Uppers {
    Inline([PointId; INLINE]),
    Heap(Arc<[PointId]>),
}

impl Uppers {
    fn of(ids: &[PointId]) -> Uppers {
        if ids.len() <= INLINE {
            let mut a = [NONE; INLINE];
            a[..ids.len()].copy_from_slice(ids);
            Uppers::Inline(a)
        } else {
            Uppers::Heap(ids.into())
        }
    }

    fn as_slice(&self) -> &[PointId] {
        match self {
            Uppers::Inline(a) => {
                let n = a.iter().position(|&b| b == NONE).unwrap_or(INLINE);
                &a[..n]
            }
            Uppers::Heap(list) => list,
        }
    }
}

/// A set of boundary edges (see the module docs).
#[derive(Clone, Default)]
pub struct EdgeSet {
    by_low: Dense<PointId, Uppers>,
    len: usize,
}

/// One difference between two sets, in order (see [`EdgeSet::diff`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DiffItem {
    Add(Edge),
    Remove(Edge),
}

impl EdgeSet {
    /// The set of `edges`, which are strictly increasing: built in one pass.
    pub(crate) fn from_sorted(edges: &[Edge]) -> EdgeSet {
        let by_low = edges
            .chunk_by(|a, b| a.0 == b.0)
            .map(|run| {
                let uppers: Vec<PointId> = run.iter().map(|e| e.1).collect();
                (run[0].0, Uppers::of(&uppers))
            })
            .collect();
        EdgeSet {
            by_low,
            len: edges.len(),
        }
    }

    pub fn new() -> EdgeSet {
        EdgeSet::default()
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn contains(&self, &(a, b): &Edge) -> bool {
        self.by_low
            .get(&a)
            .is_some_and(|u| u.as_slice().contains(&b))
    }

    /// Adds `e` (smaller id first); false if it was there already.
    pub fn insert(&mut self, (a, b): Edge) -> bool {
        let ids = self.by_low.get(&a).map_or(&[][..], Uppers::as_slice);
        let Err(i) = ids.binary_search(&b) else {
            return false;
        };
        let uppers = if ids.len() < INLINE {
            // The common case, without an allocation.
            let mut list = [NONE; INLINE];
            list[..i].copy_from_slice(&ids[..i]);
            list[i] = b;
            list[i + 1..=ids.len()].copy_from_slice(&ids[i..]);
            Uppers::Inline(list)
        } else {
            let mut list = ids.to_vec();
            list.insert(i, b);
            Uppers::Heap(list.into())
        };
        self.by_low.insert(a, uppers);
        self.len += 1;
        true
    }

    /// Removes `e`; false if it was not there.
    pub fn remove(&mut self, &(a, b): &Edge) -> bool {
        let Some(u) = self.by_low.get(&a) else {
            return false;
        };
        let ids = u.as_slice();
        let Ok(i) = ids.binary_search(&b) else {
            return false;
        };
        if ids.len() == 1 {
            self.by_low.remove(&a);
        } else {
            let mut ids = ids.to_vec();
            ids.remove(i);
            self.by_low.insert(a, Uppers::of(&ids));
        }
        self.len -= 1;
        true
    }

    /// Removes `removed` and adds `added`, each strictly increasing, where every removed edge
    /// is in the set and no added one is once the removals are done (what loading checks of a
    /// delta first). Each changed point's list is rewritten once, and the trie written in one
    /// pass: a delta's 184 edges one by one had cost about 490 instructions each.
    pub(crate) fn apply_sorted(&mut self, removed: &[Edge], added: &[Edge]) {
        let mut writes: Vec<(PointId, Option<Uppers>)> = Vec::new();
        let (mut r, mut a) = (removed, added);
        let mut list: Vec<PointId> = Vec::new();
        loop {
            let low = match (r.first(), a.first()) {
                (Some(x), Some(y)) => x.0.min(y.0),
                (Some(x), None) => x.0,
                (None, Some(y)) => y.0,
                (None, None) => break,
            };
            let run = |l: &[Edge]| l.iter().take_while(|e| e.0 == low).count();
            let (gone, new);
            (gone, r) = r.split_at(run(r));
            (new, a) = a.split_at(run(a));
            let now = self.by_low.get(&low).map_or(&[][..], Uppers::as_slice);
            list.clear();
            list.extend(now.iter().filter(|&&b| !gone.iter().any(|e| e.1 == b)));
            list.extend(new.iter().map(|e| e.1));
            list.sort_unstable();
            debug_assert!(
                list.windows(2).all(|w| w[0] < w[1]),
                "an added edge was there"
            );
            writes.push((low, (!list.is_empty()).then(|| Uppers::of(&list))));
        }
        debug_assert!(self.len >= removed.len());
        self.len = self.len + added.len() - removed.len();
        self.by_low.write_sorted(writes);
    }

    /// Every edge, by lower end and then upper end.
    pub fn iter(&self) -> impl Iterator<Item = Edge> + '_ {
        self.by_low
            .iter()
            .flat_map(|(a, u)| u.as_slice().iter().map(move |&b| (a, b)))
    }

    /// Whether the two are the very same tree (a clone not written since).
    pub fn ptr_eq(&self, other: &EdgeSet) -> bool {
        self.by_low.ptr_eq(&other.by_low)
    }

    /// What changed from `self` to `other`, in order; lists the two share are skipped.
    pub fn diff(&self, other: &EdgeSet) -> std::vec::IntoIter<DiffItem> {
        let mut out = Vec::new();
        self.by_low.diff_each(&other.by_low, |item| match item {
            dense::DiffItem::Add(a, u) => {
                out.extend(u.as_slice().iter().map(|&b| DiffItem::Add((a, b))))
            }
            dense::DiffItem::Remove(a, u) => {
                out.extend(u.as_slice().iter().map(|&b| DiffItem::Remove((a, b))))
            }
            dense::DiffItem::Update { key: a, old, new } => {
                let (mut x, mut y) = (
                    old.as_slice().iter().peekable(),
                    new.as_slice().iter().peekable(),
                );
                loop {
                    match (x.peek(), y.peek()) {
                        (Some(&&p), Some(&&q)) if p == q => {
                            x.next();
                            y.next();
                        }
                        (Some(&&p), Some(&&q)) if p < q => {
                            out.push(DiffItem::Remove((a, p)));
                            x.next();
                        }
                        (_, Some(&&q)) => {
                            out.push(DiffItem::Add((a, q)));
                            y.next();
                        }
                        (Some(&&p), None) => {
                            out.push(DiffItem::Remove((a, p)));
                            x.next();
                        }
                        (None, None) => break,
                    }
                }
            }
        });
        out.into_iter()
    }
}

impl FromIterator<Edge> for EdgeSet {
    fn from_iter<I: IntoIterator<Item = Edge>>(iter: I) -> EdgeSet {
        let mut set = EdgeSet::new();
        set.extend(iter);
        set
    }
}

impl Extend<Edge> for EdgeSet {
    fn extend<I: IntoIterator<Item = Edge>>(&mut self, iter: I) {
        for e in iter {
            self.insert(e);
        }
    }
}

impl PartialEq for EdgeSet {
    fn eq(&self, other: &EdgeSet) -> bool {
        self.len == other.len && self.by_low == other.by_low
    }
}

impl Eq for EdgeSet {}

impl fmt::Debug for EdgeSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_set().entries(self.iter()).finish()
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;

    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

    use super::*;

    #[test]
    fn the_edge_set_behaves_as_an_ordered_set_and_diffs_as_one() {
        let config = Config {
            cases: 200,
            failure_persistence: None,
            ..Config::default()
        };
        let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[11; 32]);
        let mut runner = TestRunner::new_with_rng(config, rng);
        // Few lower ends, so that lists grow past the inline size and shrink back.
        let edge = (0u32..40, 0u32..40)
            .prop_filter("a < b", |(a, b)| a < b)
            .prop_map(|(a, b)| (PointId(a), PointId(b)));
        let op = (any::<bool>(), any::<bool>(), edge);
        runner
            .run(&proptest::collection::vec(op, 1..400), |ops| {
                let mut s = EdgeSet::new();
                let mut m: BTreeSet<Edge> = BTreeSet::new();
                let mut forks = Vec::new();
                for (add, fork, e) in ops {
                    if add {
                        prop_assert_eq!(s.insert(e), m.insert(e));
                    } else {
                        prop_assert_eq!(s.remove(&e), m.remove(&e));
                    }
                    prop_assert_eq!(s.contains(&e), m.contains(&e));
                    if fork {
                        forks.push((s.clone(), m.clone()));
                    }
                }
                prop_assert_eq!(s.len(), m.len());
                prop_assert_eq!(
                    s.iter().collect::<Vec<_>>(),
                    m.iter().copied().collect::<Vec<_>>()
                );
                // A batch as loading applies one: some edges out, others in, on a fork.
                let mut batch = s.clone();
                let removed: Vec<Edge> = m.iter().copied().step_by(3).collect();
                let added: Vec<Edge> = (0..40u32)
                    .flat_map(|a| (a + 1..40).map(move |b| (PointId(a), PointId(b))))
                    .filter(|e| !m.contains(e) || removed.contains(e))
                    .step_by(5)
                    .collect();
                batch.apply_sorted(&removed, &added);
                let mut want = m.clone();
                removed.iter().for_each(|e| assert!(want.remove(e)));
                want.extend(added.iter().copied());
                prop_assert_eq!(batch.len(), want.len());
                prop_assert_eq!(
                    batch.iter().collect::<Vec<_>>(),
                    want.iter().copied().collect::<Vec<_>>()
                );
                prop_assert_eq!(
                    s.iter().collect::<Vec<_>>(),
                    m.iter().copied().collect::<Vec<_>>()
                );
                for (fs, fm) in &forks {
                    let want: Vec<DiffItem> = fm
                        .union(&m)
                        .filter_map(|e| match (fm.contains(e), m.contains(e)) {
                            (true, false) => Some(DiffItem::Remove(*e)),
                            (false, true) => Some(DiffItem::Add(*e)),
                            _ => None,
                        })
                        .collect();
                    prop_assert_eq!(fs.diff(&s).collect::<Vec<_>>(), want);
                    prop_assert_eq!(fs == &s, fm == &m);
                    prop_assert_eq!(
                        fs.iter().collect::<Vec<_>>(),
                        fm.iter().copied().collect::<Vec<_>>()
                    );
                }
                Ok(())
            })
            .unwrap();
    }
}
