//! A persistent map from dense integer ids to values: the store of every collection of the
//! canvas whose keys are ids handed out `0, 1, 2, ...` (points, their colour arcs, triangles,
//! vertex entries).
//!
//! It is a radix trie: leaves of [`LEAF`] slots, branches of [`BRANCH`] children, every node
//! behind an `Arc`. A key's slot is found by its bits alone (no comparisons, no search inside
//! a node), a clone is O(1), and a write copies only the nodes on its key's path that are still
//! shared with another version (`Arc::make_mut`), so consecutive writes into one leaf copy it
//! once. Two versions that share a subtree share it by pointer, which [`Dense::diff`] uses to
//! skip it: a diff costs what differs.
//!
//! Why not `imbl::OrdMap` (which these collections were before): a B-tree has to search each
//! node by comparing keys and keeps every key beside its value, while a trie over dense keys
//! indexes straight into each level and its leaves are full, not half full after splits. A
//! painting's file loads by rebuilding every snapshot (see `delta`), a million triangle writes
//! and several million lookups; the trie makes both several times cheaper, and the walks of
//! compositing, which look up a triangle per step, get the same saving.

use std::fmt;
use std::sync::Arc;

const LEAF_BITS: u32 = 4;
const BRANCH_BITS: u32 = 4;
/// Slots per leaf. Sixteen, as `imbl`'s B-tree nodes: a write into a snapshot's shared leaf
/// copies the whole leaf, so larger leaves would make each stroke's history cost more memory.
pub const LEAF: usize = 1 << LEAF_BITS;
/// Children per branch. Sixteen rather than 32: a stroke's writes copy the branch above each
/// leaf they copy, and with 32 children those copies were 24 MB of the 1000-stroke history's
/// 313 (massif); the tries are no deeper for the benchmark's 600,000 triangles, and commits
/// and loading took the same time.
pub const BRANCH: usize = 1 << BRANCH_BITS;
const LEAF_MASK: usize = LEAF - 1;
const BRANCH_MASK: usize = BRANCH - 1;

/// A key of a [`Dense`] map: a small non-negative integer.
pub trait DenseKey: Copy {
    fn index(self) -> usize;
    fn from_index(i: usize) -> Self;
}

impl DenseKey for u32 {
    fn index(self) -> usize {
        self as usize
    }
    fn from_index(i: usize) -> u32 {
        i as u32
    }
}

impl DenseKey for u64 {
    fn index(self) -> usize {
        self as usize
    }
    fn from_index(i: usize) -> u64 {
        i as u64
    }
}

type Leaf<T> = [Option<T>; LEAF];
type Branch<T> = [Option<Child<T>>; BRANCH];

enum Child<T> {
    Leaf(Arc<Leaf<T>>),
    Branch(Arc<Branch<T>>),
}

impl<T> Clone for Child<T> {
    fn clone(&self) -> Self {
        match self {
            Child::Leaf(l) => Child::Leaf(l.clone()),
            Child::Branch(b) => Child::Branch(b.clone()),
        }
    }
}

impl<T> Child<T> {
    fn ptr_eq(&self, other: &Child<T>) -> bool {
        match (self, other) {
            (Child::Leaf(a), Child::Leaf(b)) => Arc::ptr_eq(a, b),
            (Child::Branch(a), Child::Branch(b)) => Arc::ptr_eq(a, b),
            _ => false,
        }
    }
}

fn empty_leaf<T>() -> Leaf<T> {
    std::array::from_fn(|_| None)
}

fn empty_branch<T>() -> Branch<T> {
    std::array::from_fn(|_| None)
}

/// Whether key `i` is among those a node at `level` (0: a leaf) with first key `base` holds:
/// the same bits above the node's span (every key, for a span of the whole word).
fn within(i: usize, base: usize, level: u32) -> bool {
    let span = LEAF_BITS + level * BRANCH_BITS;
    span >= usize::BITS || i >> span == base >> span
}

/// The slot of key `i` in a branch whose children are at `level` (0: leaves).
fn slot(i: usize, level: u32) -> usize {
    (i >> (LEAF_BITS + level * BRANCH_BITS)) & BRANCH_MASK
}

/// A persistent map from dense ids `K` to `T` (see the module docs).
pub struct Dense<K, T> {
    root: Option<Child<T>>,
    /// Branch levels above the leaves.
    depth: u32,
    len: usize,
    key: std::marker::PhantomData<K>,
}

impl<K, T> Clone for Dense<K, T> {
    fn clone(&self) -> Self {
        Dense {
            root: self.root.clone(),
            depth: self.depth,
            len: self.len,
            key: std::marker::PhantomData,
        }
    }
}

impl<K, T> Default for Dense<K, T> {
    fn default() -> Self {
        Dense {
            root: None,
            depth: 0,
            len: 0,
            key: std::marker::PhantomData,
        }
    }
}

/// One difference between two maps, in key order (see [`Dense::diff`]).
#[derive(Debug, PartialEq)]
pub enum DiffItem<'a, K, T> {
    Add(K, &'a T),
    Update { key: K, old: &'a T, new: &'a T },
    Remove(K, &'a T),
}

impl<K: DenseKey, T: Clone> Dense<K, T> {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    #[inline]
    pub fn get(&self, k: &K) -> Option<&T> {
        let i = k.index();
        self.leaf_of(i)?.1[i & LEAF_MASK].as_ref()
    }

    /// A reader that keeps the leaf of its last lookup, so that lookups of nearby keys (a sorted
    /// list of ids, a run of new ones) descend the trie once per leaf rather than once per key.
    pub fn cursor(&self) -> Cursor<'_, K, T> {
        Cursor {
            map: self,
            leaf: None,
        }
    }

    /// The leaf that holds key `i`, if any, with its first key.
    #[inline]
    fn leaf_of(&self, i: usize) -> Option<(usize, &Leaf<T>)> {
        if !within(i, 0, self.depth) {
            return None;
        }
        let mut child = self.root.as_ref()?;
        let mut level = self.depth;
        loop {
            match child {
                Child::Branch(b) => {
                    level -= 1;
                    child = b[slot(i, level)].as_ref()?;
                }
                Child::Leaf(l) => return Some((i & !LEAF_MASK, &**l)),
            }
        }
    }

    /// Whether the two are the very same tree (a clone not written since), not merely equal.
    pub fn ptr_eq(&self, other: &Dense<K, T>) -> bool {
        self.depth == other.depth
            && match (&self.root, &other.root) {
                (None, None) => true,
                (Some(a), Some(b)) => a.ptr_eq(b),
                _ => false,
            }
    }

    pub fn contains_key(&self, k: &K) -> bool {
        self.get(k).is_some()
    }

    /// The value at `k` to change in place: the path to it is copied first where another
    /// version shares it.
    pub fn get_mut(&mut self, k: &K) -> Option<&mut T> {
        self.get(k)?;
        let i = k.index();
        let mut child = self.root.as_mut()?;
        let mut level = self.depth;
        loop {
            match child {
                Child::Branch(b) => {
                    level -= 1;
                    child = Arc::make_mut(b)[slot(i, level)].as_mut()?;
                }
                Child::Leaf(l) => return Arc::make_mut(l)[i & LEAF_MASK].as_mut(),
            }
        }
    }

    /// Sets `k` to `v`, returning the value it replaced.
    pub fn insert(&mut self, k: K, v: T) -> Option<T> {
        let i = k.index();
        self.grow_to(i);
        let mut here = &mut self.root;
        let mut level = self.depth;
        while level > 0 {
            level -= 1;
            let node = here.get_or_insert_with(|| Child::Branch(Arc::new(empty_branch())));
            let Child::Branch(b) = node else {
                unreachable!("a trie's nodes above the leaf level are branches")
            };
            here = &mut Arc::make_mut(b)[slot(i, level)];
        }
        let node = here.get_or_insert_with(|| Child::Leaf(Arc::new(empty_leaf())));
        let Child::Leaf(l) = node else {
            unreachable!("a trie's nodes at the leaf level are leaves")
        };
        let old = Arc::make_mut(l)[i & LEAF_MASK].replace(v);
        if old.is_none() {
            self.len += 1;
        }
        old
    }

    /// Applies `writes` in one pass: `Some` sets a key, `None` removes it. Keys must be strictly
    /// increasing (a key out of order is written by a pass of its own, so the result is right
    /// either way); each node on their paths is copied (where shared) and visited once, not
    /// once per write.
    pub fn write_sorted(&mut self, writes: impl IntoIterator<Item = (K, Option<T>)>) {
        let mut writes = writes.into_iter().peekable();
        while let Some(&(k, _)) = writes.peek() {
            self.grow_to(k.index());
            let mut last = None;
            write_in(
                &mut self.root,
                self.depth,
                0,
                &mut writes,
                &mut self.len,
                &mut last,
            );
        }
    }

    /// Adds levels above the root until key `i` fits.
    fn grow_to(&mut self, i: usize) {
        while !within(i, 0, self.depth) {
            if let Some(root) = self.root.take() {
                let mut b = empty_branch();
                b[0] = Some(root);
                self.root = Some(Child::Branch(Arc::new(b)));
            }
            self.depth += 1;
        }
    }

    /// Removes `k`, returning its value; a leaf or branch left empty is dropped.
    pub fn remove(&mut self, k: &K) -> Option<T> {
        let old = self.get(k)?.clone();
        self.write_sorted([(*k, None)]);
        Some(old)
    }

    /// Every entry in key order.
    pub fn iter(&self) -> Iter<'_, K, T> {
        let mut it = Iter {
            stack: Vec::new(),
            leaf: None,
            remaining: self.len,
            key: std::marker::PhantomData,
        };
        match &self.root {
            Some(Child::Leaf(l)) => it.leaf = Some((&**l, 0, 0)),
            Some(Child::Branch(b)) => it.stack.push((&**b, 0, 0, self.depth - 1)),
            None => {}
        }
        it
    }

    pub fn keys(&self) -> impl Iterator<Item = K> + '_ {
        self.iter().map(|(k, _)| k)
    }

    pub fn values(&self) -> impl Iterator<Item = &T> + '_ {
        self.iter().map(|(_, v)| v)
    }

    /// The largest key, if any.
    pub fn last_key(&self) -> Option<K> {
        let mut child = self.root.as_ref()?;
        let mut base = 0usize;
        let mut level = self.depth;
        loop {
            match child {
                Child::Branch(b) => {
                    level -= 1;
                    let s = (0..BRANCH).rev().find(|&s| b[s].is_some())?;
                    base += s << (LEAF_BITS + level * BRANCH_BITS);
                    child = b[s].as_ref()?;
                }
                Child::Leaf(l) => {
                    let s = (0..LEAF).rev().find(|&s| l[s].is_some())?;
                    return Some(K::from_index(base + s));
                }
            }
        }
    }
}

impl<K: DenseKey, T: Clone + PartialEq> Dense<K, T> {
    /// What changed from `self` to `other`, in key order. Subtrees the two share are skipped, so
    /// this costs what differs (and the leaves it lies in), not the size of the maps.
    pub fn diff<'a>(&'a self, other: &'a Dense<K, T>) -> std::vec::IntoIter<DiffItem<'a, K, T>> {
        let mut out = Vec::new();
        self.diff_each(other, |item| out.push(item));
        out.into_iter()
    }

    /// [`Dense::diff`], each difference handed to `f` as it is found (nothing collected).
    pub fn diff_each<'a>(&'a self, other: &'a Dense<K, T>, mut f: impl FnMut(DiffItem<'a, K, T>)) {
        diff_levels(
            self.root.as_ref(),
            self.depth,
            other.root.as_ref(),
            other.depth,
            0,
            &mut f,
        );
    }
}

/// The writes of [`Dense::write_sorted`] whose keys fall in `here` (at `level`, its keys from
/// `base`), up to the first that is not above `last` (the key written before).
fn write_in<K: DenseKey, T: Clone>(
    here: &mut Option<Child<T>>,
    level: u32,
    base: usize,
    writes: &mut std::iter::Peekable<impl Iterator<Item = (K, Option<T>)>>,
    len: &mut usize,
    last: &mut Option<usize>,
) {
    let next_here = |writes: &mut std::iter::Peekable<_>, last: &Option<usize>| {
        let w: Option<&(K, Option<T>)> = writes.peek();
        w.map(|(k, _)| k.index())
            .filter(|&i| within(i, base, level) && last.is_none_or(|l| i > l))
    };
    if level == 0 {
        while let Some(i) = next_here(writes, last) {
            // A removal of a key that is not there changes nothing: the leaf is not copied.
            let absent = !matches!(here, Some(Child::Leaf(l)) if l[i & LEAF_MASK].is_some());
            if absent && writes.peek().is_some_and(|w| w.1.is_none()) {
                writes.next();
                *last = Some(i);
                continue;
            }
            // Any other write changes the leaf: it is made unique once (copied if shared, one
            // atomic test), and takes every write that falls in it.
            let node = here.get_or_insert_with(|| Child::Leaf(Arc::new(empty_leaf())));
            let Child::Leaf(l) = node else {
                unreachable!("a trie's nodes at the leaf level are leaves")
            };
            let leaf = Arc::make_mut(l);
            while let Some(i) = next_here(writes, last) {
                let Some((_, v)) = writes.next() else { break };
                *last = Some(i);
                let slot = &mut leaf[i & LEAF_MASK];
                match v {
                    Some(v) => {
                        if slot.replace(v).is_none() {
                            *len += 1;
                        }
                    }
                    None => {
                        if slot.take().is_some() {
                            *len -= 1;
                        }
                    }
                }
            }
        }
        if let Some(Child::Leaf(l)) = here
            && l.iter().all(Option::is_none)
        {
            *here = None;
        }
        return;
    }
    let node = here.get_or_insert_with(|| Child::Branch(Arc::new(empty_branch())));
    let Child::Branch(b) = node else {
        unreachable!("a trie's nodes above the leaf level are branches")
    };
    let b = Arc::make_mut(b);
    while let Some(i) = next_here(writes, last) {
        let s = slot(i, level - 1);
        let child_base = base + (s << (LEAF_BITS + (level - 1) * BRANCH_BITS));
        write_in(&mut b[s], level - 1, child_base, writes, len, last);
    }
    if b.iter().all(Option::is_none) {
        *here = None;
    }
}

/// What the nodes of one map that another does not share cost (see [`Dense::unshared`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Unshared {
    pub leaves: usize,
    pub branches: usize,
    /// The nodes' own bytes (leaves and branches as allocated, with their reference counts).
    pub bytes: usize,
    /// Occupied slots of those leaves, and how many of them differ from the other map's.
    pub live: usize,
    pub changed: usize,
}

impl std::ops::AddAssign for Unshared {
    fn add_assign(&mut self, o: Unshared) {
        self.leaves += o.leaves;
        self.branches += o.branches;
        self.bytes += o.bytes;
        self.live += o.live;
        self.changed += o.changed;
    }
}

impl<K: DenseKey, T: Clone + PartialEq> Dense<K, T> {
    /// The nodes of `self` that `base` does not hold at the same place: what keeping `self`
    /// costs beyond `base` (a snapshot beyond its parent), values' own heap data not counted.
    pub fn unshared(&self, base: &Dense<K, T>) -> Unshared {
        let mut out = Unshared::default();
        unshared_levels(
            self.root.as_ref(),
            self.depth,
            base.root.as_ref(),
            base.depth,
            &mut out,
        );
        out
    }
}

/// [`Dense::unshared`] of `a` (at level `la`) against `b` (at `lb`), as [`diff_levels`] pairs
/// them.
fn unshared_levels<T: PartialEq>(
    a: Option<&Child<T>>,
    la: u32,
    b: Option<&Child<T>>,
    lb: u32,
    out: &mut Unshared,
) {
    const ARC_HEADER: usize = 2 * std::mem::size_of::<usize>();
    let Some(a) = a else { return };
    let (mut b, mut lb) = (b, lb);
    while lb > la {
        b = match b {
            Some(Child::Branch(y)) => y[0].as_ref(),
            _ => None,
        };
        lb -= 1;
    }
    if let Some(b) = b
        && la == lb
        && a.ptr_eq(b)
    {
        return;
    }
    match a {
        Child::Leaf(x) => {
            let y = match b {
                Some(Child::Leaf(y)) if la == lb => Some(&**y),
                _ => None,
            };
            out.leaves += 1;
            out.bytes += ARC_HEADER + std::mem::size_of::<Leaf<T>>();
            for s in 0..LEAF {
                if let Some(v) = &x[s] {
                    out.live += 1;
                    if y.is_none_or(|y| y[s].as_ref() != Some(v)) {
                        out.changed += 1;
                    }
                }
            }
        }
        Child::Branch(x) => {
            out.branches += 1;
            out.bytes += ARC_HEADER + std::mem::size_of::<Branch<T>>();
            if la > lb {
                unshared_levels(x[0].as_ref(), la - 1, b, lb, out);
                for c in &x[1..] {
                    unshared_levels(c.as_ref(), la - 1, None, 0, out);
                }
            } else {
                let y = match b {
                    Some(Child::Branch(y)) if la == lb => Some(&**y),
                    _ => None,
                };
                for (s, c) in x.iter().enumerate() {
                    let other = y.and_then(|y| y[s].as_ref());
                    unshared_levels(c.as_ref(), la - 1, other, la - 1, out);
                }
            }
        }
    }
}

/// Pushes every entry of `child` (at `level`, its keys from `base`) as made by `item`.
fn all_of<'a, K: DenseKey, T>(
    child: Option<&'a Child<T>>,
    level: u32,
    base: usize,
    item: fn(K, &'a T) -> DiffItem<'a, K, T>,
    out: &mut impl FnMut(DiffItem<'a, K, T>),
) {
    match child {
        None => {}
        Some(Child::Leaf(l)) => {
            for (s, v) in l.iter().enumerate() {
                if let Some(v) = v {
                    out(item(K::from_index(base + s), v));
                }
            }
        }
        Some(Child::Branch(b)) => {
            for (s, c) in b.iter().enumerate() {
                let base = base + (s << (LEAF_BITS + (level - 1) * BRANCH_BITS));
                all_of(c.as_ref(), level - 1, base, item, out);
            }
        }
    }
}

/// The diff of `a` (at level `la`) and `b` (at `lb`), both holding keys from `base`: a node
/// higher than the other holds the other's keys in its first slot.
fn diff_levels<'a, K: DenseKey, T: PartialEq>(
    a: Option<&'a Child<T>>,
    la: u32,
    b: Option<&'a Child<T>>,
    lb: u32,
    base: usize,
    out: &mut impl FnMut(DiffItem<'a, K, T>),
) {
    let branch = |c: Option<&'a Child<T>>| match c {
        Some(Child::Branch(x)) => Some(&**x),
        _ => None,
    };
    if la > lb {
        let x = branch(a);
        let first = x.and_then(|x| x[0].as_ref());
        diff_levels(first, la - 1, b, lb, base, out);
        for s in 1..BRANCH {
            let child = x.and_then(|x| x[s].as_ref());
            let base = base + (s << (LEAF_BITS + (la - 1) * BRANCH_BITS));
            all_of(child, la - 1, base, DiffItem::Remove, out);
        }
        return;
    }
    if lb > la {
        let y = branch(b);
        let first = y.and_then(|y| y[0].as_ref());
        diff_levels(a, la, first, lb - 1, base, out);
        for s in 1..BRANCH {
            let child = y.and_then(|y| y[s].as_ref());
            let base = base + (s << (LEAF_BITS + (lb - 1) * BRANCH_BITS));
            all_of(child, lb - 1, base, DiffItem::Add, out);
        }
        return;
    }
    match (a, b) {
        (None, None) => {}
        (Some(x), Some(y)) if x.ptr_eq(y) => {}
        (Some(_), None) => all_of(a, la, base, DiffItem::Remove, out),
        (None, Some(_)) => all_of(b, lb, base, DiffItem::Add, out),
        (Some(Child::Leaf(x)), Some(Child::Leaf(y))) => {
            for s in 0..LEAF {
                let key = K::from_index(base + s);
                match (&x[s], &y[s]) {
                    (Some(old), None) => out(DiffItem::Remove(key, old)),
                    (None, Some(new)) => out(DiffItem::Add(key, new)),
                    (Some(old), Some(new)) if old != new => out(DiffItem::Update { key, old, new }),
                    _ => {}
                }
            }
        }
        (Some(Child::Branch(x)), Some(Child::Branch(y))) => {
            for s in 0..BRANCH {
                let base = base + (s << (LEAF_BITS + (la - 1) * BRANCH_BITS));
                diff_levels(x[s].as_ref(), la - 1, y[s].as_ref(), lb - 1, base, out);
            }
        }
        (Some(_), Some(_)) => unreachable!("nodes at one level are of one kind"),
    }
}

/// One subtree of a [`Dense`] map (see [`Dense::each_subtree`]): a node and every entry below
/// it, held by a strong reference. Its [`id`](Subtree::id) is the node's address, which two
/// versions of the map that share the node have in common; since the handle keeps the node
/// alive, no other node can take that address while the handle lives.
pub struct Subtree<T> {
    node: Child<T>,
    /// The node's height (0: a leaf).
    level: u32,
}

impl<T> Clone for Subtree<T> {
    fn clone(&self) -> Self {
        Subtree {
            node: self.node.clone(),
            level: self.level,
        }
    }
}

/// A borrowed [`Subtree`], as [`Dense::each_subtree`] hands them out: no reference count is
/// touched until [`SubtreeRef::to_owned`].
#[derive(Clone, Copy)]
pub struct SubtreeRef<'a, T> {
    node: &'a Child<T>,
    level: u32,
}

impl<'a, T> SubtreeRef<'a, T> {
    /// The node's address: equal for two versions that share the node.
    pub fn id(&self) -> usize {
        match self.node {
            Child::Leaf(l) => Arc::as_ptr(l) as *const () as usize,
            Child::Branch(b) => Arc::as_ptr(b) as *const () as usize,
        }
    }

    /// A handle that keeps the node alive.
    pub fn to_owned(&self) -> Subtree<T> {
        Subtree {
            node: self.node.clone(),
            level: self.level,
        }
    }

    /// The value at `slot` (its key less the subtree's first key), if any.
    pub fn get(&self, at: usize) -> Option<&'a T> {
        let mut node = self.node;
        let mut height = self.level;
        loop {
            match node {
                Child::Branch(b) => {
                    height -= 1;
                    node = b[slot(at, height)].as_ref()?;
                }
                Child::Leaf(l) => return l[at & LEAF_MASK].as_ref(),
            }
        }
    }

    /// Calls `f` with every entry's slot (its key less the subtree's first key) and value, in
    /// key order.
    pub fn for_each_entry(&self, mut f: impl FnMut(usize, &'a T)) {
        fn visit<'a, T>(
            node: &'a Child<T>,
            height: u32,
            base: usize,
            f: &mut impl FnMut(usize, &'a T),
        ) {
            match node {
                Child::Leaf(l) => {
                    for (s, v) in l.iter().enumerate() {
                        if let Some(v) = v {
                            f(base + s, v);
                        }
                    }
                }
                Child::Branch(b) => {
                    for (s, c) in b.iter().enumerate() {
                        if let Some(c) = c {
                            let base = base + (s << (LEAF_BITS + (height - 1) * BRANCH_BITS));
                            visit(c, height - 1, base, f);
                        }
                    }
                }
            }
        }
        visit(self.node, self.level, 0, &mut f);
    }

    /// The subtree's values in key order.
    pub fn values(&self) -> SubtreeValues<'a, T> {
        let mut it = SubtreeValues {
            stack: Vec::new(),
            leaf: None,
        };
        match self.node {
            Child::Leaf(l) => it.leaf = Some((&**l, 0)),
            Child::Branch(b) => it.stack.push((&**b, 0)),
        }
        it
    }
}

impl<T> Subtree<T> {
    /// This handle borrowed.
    pub fn as_ref(&self) -> SubtreeRef<'_, T> {
        SubtreeRef {
            node: &self.node,
            level: self.level,
        }
    }

    /// See [`SubtreeRef::id`].
    pub fn id(&self) -> usize {
        self.as_ref().id()
    }

    /// The subtree's values in key order.
    pub fn values(&self) -> SubtreeValues<'_, T> {
        self.as_ref().values()
    }
}

/// The values of a subtree in key order.
pub struct SubtreeValues<'a, T> {
    /// Branches being walked: (children, next slot).
    stack: Vec<(&'a Branch<T>, usize)>,
    /// The leaf being walked: (slots, next slot).
    leaf: Option<(&'a Leaf<T>, usize)>,
}

impl<'a, T> Iterator for SubtreeValues<'a, T> {
    type Item = &'a T;

    fn next(&mut self) -> Option<&'a T> {
        loop {
            if let Some((l, next)) = &mut self.leaf {
                while *next < LEAF {
                    let s = *next;
                    *next += 1;
                    if let Some(v) = &l[s] {
                        return Some(v);
                    }
                }
                self.leaf = None;
            }
            let (b, next) = self.stack.last_mut()?;
            if *next == BRANCH {
                self.stack.pop();
                continue;
            }
            let s = *next;
            *next += 1;
            match &b[s] {
                None => {}
                Some(Child::Leaf(l)) => self.leaf = Some((&**l, 0)),
                Some(Child::Branch(c)) => self.stack.push((&**c, 0)),
            }
        }
    }
}

impl<K: DenseKey, T: Clone> Dense<K, T> {
    /// Calls `f` with every subtree of height `level` (0: leaves, 1: branches of leaves, ...),
    /// in key order; when the whole trie is lower than `level`, with its root alone. The
    /// subtrees together hold every entry once, and two versions of the map that share a
    /// subtree hand out the same node, so a cache keyed by [`SubtreeRef::id`] holds it once.
    pub fn each_subtree<'a>(&'a self, level: u32, mut f: impl FnMut(SubtreeRef<'a, T>)) {
        fn visit<'a, T>(
            node: &'a Child<T>,
            height: u32,
            level: u32,
            f: &mut impl FnMut(SubtreeRef<'a, T>),
        ) {
            match node {
                Child::Branch(b) if height > level => {
                    for c in b.iter().flatten() {
                        visit(c, height - 1, level, f);
                    }
                }
                _ => f(SubtreeRef {
                    node,
                    level: height,
                }),
            }
        }
        if let Some(root) = &self.root {
            visit(root, self.depth, level, &mut f);
        }
    }
}

/// Lookups that reuse the last leaf (see [`Dense::cursor`]).
pub struct Cursor<'a, K, T> {
    map: &'a Dense<K, T>,
    leaf: Option<(usize, &'a Leaf<T>)>,
}

impl<'a, K: DenseKey, T: Clone> Cursor<'a, K, T> {
    /// What [`Dense::get`] gives.
    pub fn get(&mut self, k: &K) -> Option<&'a T> {
        let i = k.index();
        let leaf = match self.leaf {
            Some((base, l)) if i & !LEAF_MASK == base => l,
            _ => {
                let (base, l) = self.map.leaf_of(i)?;
                self.leaf = Some((base, l));
                l
            }
        };
        leaf[i & LEAF_MASK].as_ref()
    }
}

/// The entries of a [`Dense`] map in key order.
pub struct Iter<'a, K, T> {
    /// Branches being walked: (children, next slot, first key, the children's level).
    stack: Vec<(&'a Branch<T>, usize, usize, u32)>,
    /// The leaf being walked: (slots, next slot, first key).
    leaf: Option<(&'a Leaf<T>, usize, usize)>,
    remaining: usize,
    key: std::marker::PhantomData<K>,
}

impl<'a, K: DenseKey, T> Iterator for Iter<'a, K, T> {
    type Item = (K, &'a T);

    fn next(&mut self) -> Option<(K, &'a T)> {
        loop {
            if let Some((l, next, base)) = &mut self.leaf {
                while *next < LEAF {
                    let s = *next;
                    *next += 1;
                    if let Some(v) = &l[s] {
                        self.remaining -= 1;
                        return Some((K::from_index(*base + s), v));
                    }
                }
                self.leaf = None;
            }
            let (b, next, base, level) = self.stack.last_mut()?;
            if *next == BRANCH {
                self.stack.pop();
                continue;
            }
            let s = *next;
            *next += 1;
            let (b, level) = (*b, *level);
            let base = *base + (s << (LEAF_BITS + level * BRANCH_BITS));
            match &b[s] {
                None => {}
                Some(Child::Leaf(l)) => self.leaf = Some((&**l, 0, base)),
                Some(Child::Branch(c)) => self.stack.push((&**c, 0, base, level - 1)),
            }
        }
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        (self.remaining, Some(self.remaining))
    }
}

impl<K: DenseKey, T> ExactSizeIterator for Iter<'_, K, T> {}

impl<K: DenseKey, T: Clone> FromIterator<(K, T)> for Dense<K, T> {
    /// Built in one pass when the keys come in increasing order (see [`Dense::write_sorted`]);
    /// a later value for a key replaces an earlier one.
    fn from_iter<I: IntoIterator<Item = (K, T)>>(iter: I) -> Self {
        let mut map = Dense::new();
        map.write_sorted(iter.into_iter().map(|(k, v)| (k, Some(v))));
        map
    }
}

impl<K: DenseKey, T: Clone> std::ops::Index<&K> for Dense<K, T> {
    type Output = T;

    /// The value at `k`; panics if there is none (as `imbl`'s maps do), for callers that hold
    /// a key of this map.
    fn index(&self, k: &K) -> &T {
        self.get(k).expect("a key of this map")
    }
}

impl<K: DenseKey, T: Clone + PartialEq> PartialEq for Dense<K, T> {
    fn eq(&self, other: &Self) -> bool {
        self.len == other.len && self.diff(other).next().is_none()
    }
}

impl<K: DenseKey + fmt::Debug, T: Clone + fmt::Debug> fmt::Debug for Dense<K, T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_map().entries(self.iter()).finish()
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

    use super::*;

    #[derive(Clone, Debug)]
    enum Op {
        Insert(u64, u32),
        Remove(u64),
        /// Keep a copy of the map as it is now (a snapshot that shares its nodes).
        Fork,
        /// Several writes at once, in the given order (sorted or not).
        Batch(Vec<(u64, Option<u32>)>, bool),
    }

    fn op() -> impl Strategy<Value = Op> {
        // Keys mostly small (dense ids), some far out (a deeper trie), a few past 2^20.
        let key = prop_oneof![
            6 => 0u64..600,
            2 => 0u64..20_000,
            1 => 0u64..3_000_000,
        ];
        prop_oneof![
            6 => (key.clone(), any::<u32>()).prop_map(|(k, v)| Op::Insert(k, v)),
            3 => key.clone().prop_map(Op::Remove),
            1 => Just(Op::Fork),
            1 => (proptest::collection::vec((key.clone(), proptest::option::of(any::<u32>())), 0..40), any::<bool>())
                .prop_map(|(w, sorted)| Op::Batch(w, sorted)),
        ]
    }

    fn assert_same(d: &Dense<u64, u32>, m: &BTreeMap<u64, u32>) {
        assert_eq!(d.len(), m.len());
        let got: Vec<(u64, u32)> = d.iter().map(|(k, &v)| (k, v)).collect();
        let want: Vec<(u64, u32)> = m.iter().map(|(&k, &v)| (k, v)).collect();
        assert_eq!(got, want);
        assert_eq!(d.last_key(), m.keys().next_back().copied());
    }

    /// The diff a plain model gives.
    fn model_diff(
        a: &BTreeMap<u64, u32>,
        b: &BTreeMap<u64, u32>,
    ) -> Vec<(u64, Option<u32>, Option<u32>)> {
        let mut keys: Vec<u64> = a.keys().chain(b.keys()).copied().collect();
        keys.sort_unstable();
        keys.dedup();
        keys.into_iter()
            .filter(|k| a.get(k) != b.get(k))
            .map(|k| (k, a.get(&k).copied(), b.get(&k).copied()))
            .collect()
    }

    fn as_triples(
        items: std::vec::IntoIter<DiffItem<'_, u64, u32>>,
    ) -> Vec<(u64, Option<u32>, Option<u32>)> {
        items
            .map(|item| match item {
                DiffItem::Add(k, &v) => (k, None, Some(v)),
                DiffItem::Remove(k, &v) => (k, Some(v), None),
                DiffItem::Update { key, old, new } => (key, Some(*old), Some(*new)),
            })
            .collect()
    }

    #[test]
    fn the_trie_behaves_as_an_ordered_map_and_diffs_as_one() {
        let config = Config {
            cases: 200,
            failure_persistence: None,
            ..Config::default()
        };
        let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]);
        let mut runner = TestRunner::new_with_rng(config, rng);
        runner
            .run(&proptest::collection::vec(op(), 1..300), |ops| {
                let mut d: Dense<u64, u32> = Dense::new();
                let mut m: BTreeMap<u64, u32> = BTreeMap::new();
                let mut forks: Vec<(Dense<u64, u32>, BTreeMap<u64, u32>)> = Vec::new();
                for op in ops {
                    match op {
                        Op::Insert(k, v) => prop_assert_eq!(d.insert(k, v), m.insert(k, v)),
                        Op::Remove(k) => prop_assert_eq!(d.remove(&k), m.remove(&k)),
                        Op::Fork => forks.push((d.clone(), m.clone())),
                        Op::Batch(mut writes, sorted) => {
                            if sorted {
                                writes.sort_by_key(|w| w.0);
                                writes.dedup_by_key(|w| w.0);
                            }
                            for &(k, v) in &writes {
                                match v {
                                    Some(v) => m.insert(k, v),
                                    None => m.remove(&k),
                                };
                            }
                            d.write_sorted(writes);
                        }
                    }
                    let mut cursor = d.cursor();
                    for k in [0, 1, 15, 16, 17, 599, 598, 19_999, 2_999_999, 3, 4] {
                        prop_assert_eq!(d.get(&k), m.get(&k));
                        prop_assert_eq!(cursor.get(&k), m.get(&k));
                    }
                }
                assert_same(&d, &m);
                for (fd, fm) in &forks {
                    // Later writes did not reach the copies taken earlier.
                    assert_same(fd, fm);
                    prop_assert_eq!(as_triples(fd.diff(&d)), model_diff(fm, &m));
                    prop_assert_eq!(as_triples(d.diff(fd)), model_diff(&m, fm));
                    prop_assert_eq!(fd == &d, fm == &m);
                }
                Ok(())
            })
            .unwrap();
    }

    #[test]
    fn get_mut_copies_only_the_version_it_changes() {
        let a: Dense<u32, u32> = (0..1000u32).map(|i| (i, i)).collect();
        let mut b = a.clone();
        *b.get_mut(&500).unwrap() = 7;
        assert_eq!(a.get(&500), Some(&500));
        assert_eq!(b.get(&500), Some(&7));
        assert_eq!(b.get_mut(&1000), None);
        let d: Vec<_> = a.diff(&b).collect();
        assert_eq!(
            d,
            vec![DiffItem::Update {
                key: 500,
                old: &500,
                new: &7
            }]
        );
    }

    /// A file may name any id: the trie grows as deep as a key needs (15 levels for 64 bits)
    /// without a shift overflowing.
    #[test]
    fn keys_up_to_the_largest_u64_work() {
        let keys = [
            0,
            17,
            1 << 40,
            1 << 62,
            (1 << 63) + 5,
            u64::MAX - 1,
            u64::MAX,
        ];
        let mut a: Dense<u64, u64> = Dense::new();
        let empty = a.clone();
        for (i, &k) in keys.iter().enumerate() {
            assert_eq!(a.insert(k, i as u64), None);
        }
        for (i, &k) in keys.iter().enumerate() {
            assert_eq!(a.get(&k), Some(&(i as u64)));
        }
        assert_eq!(a.keys().collect::<Vec<_>>(), keys);
        assert_eq!(a.last_key(), Some(u64::MAX));
        assert_eq!(empty.diff(&a).count(), keys.len());
        let mut b = a.clone();
        b.write_sorted([(1 << 62, None), (u64::MAX, Some(9))]);
        let d: Vec<_> = a.diff(&b).collect();
        assert_eq!(
            d,
            vec![
                DiffItem::Remove(1 << 62, &3),
                DiffItem::Update {
                    key: u64::MAX,
                    old: &6,
                    new: &9
                }
            ]
        );
    }

    #[test]
    fn emptied_nodes_are_dropped_and_an_empty_map_equals_a_new_one() {
        let mut a: Dense<u64, u8> = (0..5000u64).map(|i| (i, 1)).collect();
        for i in 0..5000u64 {
            assert_eq!(a.remove(&i), Some(1));
        }
        assert!(a.is_empty());
        assert!(a.root.is_none());
        assert_eq!(a, Dense::new());
        assert_eq!(a.iter().next(), None);
        assert_eq!(a.last_key(), None);
    }

    #[test]
    fn subtrees_hold_every_value_once_and_a_write_changes_only_its_own() {
        let a: Dense<u64, u32> = (0..5000u64).map(|i| (i, i as u32)).collect();
        for level in 0..4 {
            let mut values = Vec::new();
            let mut count = 0;
            a.each_subtree(level, |t| {
                count += 1;
                values.extend(t.values().copied());
            });
            assert_eq!(values, (0..5000u32).collect::<Vec<_>>(), "level {level}");
            // 16 keys a leaf, 16 children a branch; the trie of 5000 keys is 3 levels high.
            let expected = [5000usize.div_ceil(16), 5000usize.div_ceil(256), 2, 1][level as usize];
            assert_eq!(count, expected, "level {level}");
        }
        let mut b = a.clone();
        b.insert(3000, 7);
        let ids = |m: &Dense<u64, u32>| {
            let mut v = Vec::new();
            m.each_subtree(1, |t| v.push(t.id()));
            v
        };
        let (ia, ib) = (ids(&a), ids(&b));
        assert_eq!(ia.len(), ib.len());
        let changed: Vec<usize> = (0..ia.len()).filter(|&i| ia[i] != ib[i]).collect();
        assert_eq!(changed, vec![3000 / 256]);
        // A handle keeps its node, and so its id, alive after every map holding it is gone.
        let mut kept = Vec::new();
        b.each_subtree(1, |t| kept.push(t.to_owned()));
        drop(b);
        assert_eq!(kept[3000 / 256].values().nth(3000 % 256), Some(&7));
        assert_eq!(kept[3000 / 256].id(), ib[3000 / 256]);
        // Slots are keys less the subtree's first key, for a lookup and a walk alike.
        let t = kept[3000 / 256].as_ref();
        assert_eq!(t.get(3000 % 256), Some(&7));
        assert_eq!(t.get(3001 % 256), Some(&3001));
        let mut entries = Vec::new();
        t.for_each_entry(|s, &v| entries.push((s, v)));
        assert_eq!(entries.len(), 256);
        assert!(entries.iter().all(|&(s, v)| t.get(s) == Some(&v)));
        let mut short = a.clone();
        short.remove(&4999);
        let mut last = None;
        short.each_subtree(1, |t| {
            t.for_each_entry(|s, &v| assert_eq!(t.get(s), Some(&v)));
            last = Some(t);
        });
        let last = last.unwrap();
        assert_eq!(last.get(4999 % 256), None);
        assert_eq!(last.get(4998 % 256), Some(&4998));
    }
}
