//! What a snapshot costs in memory beyond its parent when both are kept (a history): the trie
//! nodes of each collection that the parent does not share, which a stroke's writes copied or
//! made, and the colour arc lists it made. The benchmarks report it per stroke, by collection.

use std::sync::Arc;

use super::Canvas;
use super::dense::{DiffItem, Unshared};

/// The nodes of each collection of a snapshot that its parent does not share (see
/// [`Canvas::footprint_beyond`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Footprint {
    pub triangles: Usage,
    pub points: Usage,
    pub arcs: Usage,
    /// Bytes of the new colour arc lists (each an `Arc<[..]>` of its own).
    pub arc_lists_bytes: usize,
    pub edges: Usage,
    pub entries: Usage,
}

/// One collection's unshared trie nodes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Usage {
    pub leaves: usize,
    pub branches: usize,
    pub bytes: usize,
    /// Occupied slots of those leaves, and how many of them hold a new value.
    pub live: usize,
    pub changed: usize,
}

impl From<Unshared> for Usage {
    fn from(u: Unshared) -> Usage {
        Usage {
            leaves: u.leaves,
            branches: u.branches,
            bytes: u.bytes,
            live: u.live,
            changed: u.changed,
        }
    }
}

impl Footprint {
    /// Every byte counted.
    pub fn bytes(&self) -> usize {
        self.triangles.bytes
            + self.points.bytes
            + self.arcs.bytes
            + self.arc_lists_bytes
            + self.edges.bytes
            + self.entries.bytes
    }
}

impl Canvas {
    /// What keeping this snapshot costs beyond keeping `parent` (see [`Footprint`]). The
    /// spatial index (an `imbl` map of one point in eight) is not counted.
    pub fn footprint_beyond(&self, parent: &Canvas) -> Footprint {
        let mut arc_lists_bytes = 0;
        parent.arcs.diff_each(&self.arcs, |item| {
            let new = match item {
                DiffItem::Add(_, new) => new,
                DiffItem::Update { old, new, .. } if !Arc::ptr_eq(&old.0, &new.0) => new,
                _ => return,
            };
            arc_lists_bytes += 2 * std::mem::size_of::<usize>() + std::mem::size_of_val(&*new.0);
        });
        Footprint {
            triangles: self.mesh.tris.unshared(&parent.mesh.tris).into(),
            points: self.points.unshared(&parent.points).into(),
            arcs: self.arcs.unshared(&parent.arcs).into(),
            arc_lists_bytes,
            edges: self.edges.unshared(&parent.edges).into(),
            entries: self
                .mesh
                .vertex_tri
                .unshared(&parent.mesh.vertex_tri)
                .into(),
        }
    }
}
