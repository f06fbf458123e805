//! The history of a painting as a tree of immutable snapshots.
//!
//! Snapshot ids are integers in creation order; 0 is the blank canvas. Painting after an undo
//! starts a new branch: no snapshot is ever lost. Undo moves to the parent, redo to the most
//! recently visited child, jump to any snapshot; each is O(1), a pointer moves, because every
//! snapshot is a complete [`Canvas`] value that shares its structure with its parent.

use std::sync::{Arc, Mutex, OnceLock};

use crate::canvas::delta::DeltaIds;
use crate::canvas::{Canvas, CanvasError, SnapshotDelta};
use crate::stroke::Stroke;

pub type SnapshotId = u64;

/// One snapshot in the tree.
#[derive(Clone, Debug)]
pub struct Node {
    pub canvas: Canvas,
    pub parent: Option<SnapshotId>,
    /// The stroke that made this snapshot from its parent (`None` for the root).
    pub stroke: Option<Arc<Stroke>>,
    pub children: Vec<SnapshotId>,
    /// The child that redo follows.
    pub redo_child: Option<SnapshotId>,
    /// The file format's encoding of this snapshot's canvas against its parent, kept once a
    /// save computed it or a load read it, so that the next save encodes only the snapshots
    /// made since (see `io::v2`). A node's canvas and parent never change, so it never goes
    /// stale.
    pub(crate) encoded: EncodedBody,
    /// The delta against the parent that compositing recorded while painting this snapshot,
    /// until a save encodes it (a save would otherwise find it with a structural diff).
    pub(crate) recorded: RecordedDelta,
}

/// A painted snapshot's delta, kept for the first save that encodes it; see [`Node`]. Kept as
/// the ids of what changed ([`DeltaIds`]: the values are in the snapshot), which keeps a long
/// history's memory within twice its last snapshot's. Each clone of a history holds its own
/// (sharing the data).
#[derive(Default)]
pub(crate) struct RecordedDelta(Mutex<Option<Arc<DeltaIds>>>);

impl RecordedDelta {
    fn new(delta: &SnapshotDelta) -> RecordedDelta {
        RecordedDelta(Mutex::new(DeltaIds::of(delta).map(Arc::new)))
    }

    /// The delta of `canvas` (this node's snapshot), once: its encoding takes its place.
    pub(crate) fn take(&self, canvas: &Canvas) -> Option<SnapshotDelta> {
        let ids = self.0.lock().unwrap_or_else(|e| e.into_inner()).take()?;
        ids.expand(canvas)
    }

    fn get(&self) -> Option<Arc<DeltaIds>> {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

impl Clone for RecordedDelta {
    fn clone(&self) -> RecordedDelta {
        RecordedDelta(Mutex::new(self.get()))
    }
}

impl std::fmt::Debug for RecordedDelta {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.get() {
            Some(_) => f.write_str("RecordedDelta(kept)"),
            None => f.write_str("RecordedDelta(none)"),
        }
    }
}

/// Bytes cached by the file format for one snapshot (see [`Node`]); empty until a save or load.
#[derive(Clone, Default)]
pub(crate) struct EncodedBody(pub(crate) OnceLock<SharedBytes>);

/// Bytes in a shared buffer: an encoding a save made, whole, or a body a load read, in place in
/// the bytes of its file. A load so keeps every body for the next save without copying the
/// file (20 MB for the benchmark's painting) into a list per snapshot; the file's buffer lives
/// while any of its bodies does.
#[derive(Clone)]
pub(crate) struct SharedBytes {
    buf: Arc<Vec<u8>>,
    from: usize,
    to: usize,
}

impl SharedBytes {
    pub(crate) fn whole(buf: Vec<u8>) -> SharedBytes {
        let to = buf.len();
        SharedBytes {
            buf: Arc::new(buf),
            from: 0,
            to,
        }
    }

    /// `buf[from..to]`, sharing `buf`; `None` if that is not inside it.
    pub(crate) fn part(buf: &Arc<Vec<u8>>, from: usize, to: usize) -> Option<SharedBytes> {
        (from <= to && to <= buf.len()).then(|| SharedBytes {
            buf: buf.clone(),
            from,
            to,
        })
    }
}

#[cfg(test)]
impl SharedBytes {
    /// Whether these bytes lie in `buf` itself (not in a copy of it).
    pub(crate) fn lies_in(&self, buf: &Arc<Vec<u8>>) -> bool {
        Arc::ptr_eq(&self.buf, buf)
    }
}

impl std::ops::Deref for SharedBytes {
    type Target = [u8];

    fn deref(&self) -> &[u8] {
        &self.buf[self.from..self.to]
    }
}

impl std::fmt::Debug for SharedBytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Debug::fmt(&**self, f)
    }
}

impl std::fmt::Debug for EncodedBody {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0.get() {
            Some(b) => write!(f, "EncodedBody({} bytes)", b.len()),
            None => f.write_str("EncodedBody(not yet)"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum HistoryError {
    #[error("no snapshot {0} (the history has {1})")]
    NoSnapshot(SnapshotId, usize),
    #[error(transparent)]
    Canvas(#[from] CanvasError),
}

/// The tree of snapshots: every stroke adds a child of the current snapshot, undo and redo move
/// along the tree, and nothing is ever dropped.
///
/// ```
/// use tripaint::canvas::Canvas;
/// use tripaint::color::Rgba;
/// use tripaint::history::History;
/// use tripaint::stroke::Stroke;
///
/// let mut h = History::new(Canvas::blank(1000.0, 1000.0, Rgba::WHITE)?);
/// let blue = Rgba::new(0.0, 0.0, 1.0, 1.0);
/// let first = h.paint(Stroke::hard(10.0, blue).through([(100.0, 100.0), (900.0, 100.0)]))?;
/// assert!(h.undo()); // back on the blank canvas
/// let branch = h.paint(Stroke::soft(30.0, 0.5, blue).through([(500.0, 500.0)]))?;
/// assert_eq!(h.branches().len(), 2); // the first stroke is kept on its own branch
/// h.jump(first)?;
/// assert_eq!(h.current_id(), first);
/// assert_ne!(first, branch);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
pub struct History {
    nodes: Vec<Node>,
    current: SnapshotId,
}

impl History {
    pub fn new(blank: Canvas) -> History {
        let root = Node {
            canvas: blank,
            parent: None,
            stroke: None,
            children: Vec::new(),
            redo_child: None,
            encoded: EncodedBody::default(),
            recorded: RecordedDelta::default(),
        };
        History {
            nodes: vec![root],
            current: 0,
        }
    }

    pub fn current_id(&self) -> SnapshotId {
        self.current
    }

    pub fn current(&self) -> &Canvas {
        &self.nodes[self.current as usize].canvas
    }

    pub fn node(&self, id: SnapshotId) -> Result<&Node, HistoryError> {
        self.nodes
            .get(id as usize)
            .ok_or(HistoryError::NoSnapshot(id, self.nodes.len()))
    }

    pub fn canvas(&self, id: SnapshotId) -> Result<&Canvas, HistoryError> {
        Ok(&self.node(id)?.canvas)
    }

    /// Seeds the file format's cache of snapshot `id` (see [`Node`]); kept if already set.
    pub(crate) fn cache_encoded(&self, id: SnapshotId, bytes: SharedBytes) {
        if let Some(n) = self.nodes.get(id as usize) {
            let _ = n.encoded.0.set(bytes);
        }
    }

    /// Empties every snapshot's cached file encoding, so the next save computes them all (the
    /// benchmark's cold save; deltas recorded while painting are kept, as in a painting never
    /// saved).
    #[doc(hidden)]
    pub fn forget_encodings(&mut self) {
        for n in &mut self.nodes {
            n.encoded = EncodedBody::default();
        }
    }

    /// Drops the deltas recorded while painting, so the next save finds every delta by a
    /// structural diff (for tests comparing the two).
    #[doc(hidden)]
    pub fn forget_recorded_deltas(&mut self) {
        for n in &mut self.nodes {
            n.recorded = RecordedDelta::default();
        }
    }

    /// Number of snapshots, the blank canvas included.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    /// All snapshots in creation order, for scrubbing.
    pub fn timeline(&self) -> impl Iterator<Item = (SnapshotId, &Node)> {
        self.nodes
            .iter()
            .enumerate()
            .map(|(i, n)| (i as SnapshotId, n))
    }

    /// The tips of all branches (snapshots with no children), in creation order.
    pub fn branches(&self) -> Vec<SnapshotId> {
        self.timeline()
            .filter(|(_, n)| n.children.is_empty())
            .map(|(i, _)| i)
            .collect()
    }

    /// Paints `stroke` on the current snapshot; the result becomes a new child and current.
    /// On error nothing changes.
    pub fn paint(&mut self, stroke: Stroke) -> Result<SnapshotId, HistoryError> {
        let (canvas, delta) = self.current().paint_with_delta(&stroke)?;
        let id = self.push(canvas, Some(Arc::new(stroke)));
        self.nodes[id as usize].recorded = RecordedDelta::new(&delta);
        Ok(id)
    }

    /// Adds an already computed snapshot as a child of the current one (used by file loading).
    pub fn push(&mut self, mut canvas: Canvas, stroke: Option<Arc<Stroke>>) -> SnapshotId {
        let id = self.nodes.len() as SnapshotId;
        let parent = self.current;
        // A loaded snapshot learns the scale its stroke's points were painted at (painting
        // recorded it already).
        if let Some(s) = &stroke {
            canvas.note_painted(&self.nodes[parent as usize].canvas, s.view.zoom);
        }
        self.nodes.push(Node {
            canvas,
            parent: Some(parent),
            stroke,
            children: Vec::new(),
            redo_child: None,
            encoded: EncodedBody::default(),
            recorded: RecordedDelta::default(),
        });
        let p = &mut self.nodes[parent as usize];
        p.children.push(id);
        p.redo_child = Some(id);
        self.current = id;
        id
    }

    /// Moves to the parent. Returns false at the blank canvas.
    pub fn undo(&mut self) -> bool {
        match self.nodes[self.current as usize].parent {
            Some(p) => {
                self.nodes[p as usize].redo_child = Some(self.current);
                self.current = p;
                true
            }
            None => false,
        }
    }

    /// Moves to the most recently visited child. Returns false at a branch tip.
    pub fn redo(&mut self) -> bool {
        match self.nodes[self.current as usize].redo_child {
            Some(c) => {
                self.current = c;
                true
            }
            None => false,
        }
    }

    /// Makes `id` current; redo from its parent then leads back to it.
    pub fn jump(&mut self, id: SnapshotId) -> Result<(), HistoryError> {
        let parent = self.node(id)?.parent;
        if let Some(p) = parent {
            self.nodes[p as usize].redo_child = Some(id);
        }
        self.current = id;
        Ok(())
    }
}
