//! Typed ids of the canvas's points and triangles.
//!
//! Both are handed out `0, 1, 2, ...` in creation order and never reused. They are distinct
//! types so that a point id cannot be passed where a triangle id is meant; "no triangle" (across
//! a hull edge, say) is `Option<TriId>::None`, never a reserved value. Both print as their bare
//! number (`Display` and `Debug` alike), so messages and files read as they did when the ids
//! were plain integers, and serde sees the integer itself.

use std::fmt;

use serde::{Deserialize, Serialize};

use super::dense::DenseKey;

/// The id of a mesh point: stable for the point's life, in creation order.
#[derive(Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct PointId(pub u32);

/// The id of a triangle of a snapshot's cached triangulation, in creation order. Ids stay
/// below [`super::mesh::TRI_ID_LIMIT`], so that the mesh can store a neighbour in 32 bits.
#[derive(Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct TriId(pub u64);

impl PointId {
    /// The id as an index into a list by id.
    pub fn index(self) -> usize {
        self.0 as usize
    }

    /// How far this id is past `base`, if it is not below it: the index of a new point in a
    /// list of the points from `base` on.
    pub fn since(self, base: PointId) -> Option<usize> {
        self.0.checked_sub(base.0).map(|i| i as usize)
    }

    /// The ids `from, from + 1, ..` below `to`.
    pub fn range(from: PointId, to: PointId) -> impl DoubleEndedIterator<Item = PointId> + Clone {
        (from.0..to.0).map(PointId)
    }
}

impl TriId {
    /// The id `n` after this one.
    pub fn plus(self, n: u64) -> TriId {
        TriId(self.0 + n)
    }
}

macro_rules! id_impls {
    ($t:ident, $int:ty) => {
        impl fmt::Display for $t {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                fmt::Display::fmt(&self.0, f)
            }
        }

        impl fmt::Debug for $t {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                fmt::Debug::fmt(&self.0, f)
            }
        }

        impl From<$int> for $t {
            fn from(i: $int) -> $t {
                $t(i)
            }
        }

        impl From<$t> for $int {
            fn from(id: $t) -> $int {
                id.0
            }
        }

        impl DenseKey for $t {
            fn index(self) -> usize {
                self.0 as usize
            }
            fn from_index(i: usize) -> $t {
                $t(i as $int)
            }
        }
    };
}

id_impls!(PointId, u32);
id_impls!(TriId, u64);
