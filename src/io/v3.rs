//! Format version 3 (current): version 2's chunks and payloads (see [`super::v2`], which reads
//! and writes both), with two fields more at the end of every delta: the points it removes
//! (an opaque stroke removes what it covers fully) and the next point id. See
//! `schema/FORMAT.md`. The structs here are frozen: a change is a new format version.
//!
//! Every version-2 body is a version-3 body without removals, so a version-2 file migrates by
//! reading its deltas as they are (the next save writes version 3).

use serde::{Deserialize, Serialize};

use super::v0::StrokeV0;
use super::v2::{DeltaV2, Gaps};
use crate::canvas::PointId;
use crate::canvas::delta::SnapshotDelta;

pub const VERSION: u32 = 3;

/// `SNAP` in version 3: [`super::v2::SnapV2`] with a [`BodyV3`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SnapV3 {
    pub id: u64,
    pub parent: Option<u64>,
    pub redo_child: Option<u64>,
    pub stroke: Option<StrokeV0>,
    pub body: BodyV3,
}

/// [`super::v2::BodyV2`] with [`DeltaV3`]s.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum BodyV3 {
    Delta(DeltaV3),
    Full {
        width: f64,
        height: f64,
        background: [f32; 4],
        delta: DeltaV3,
    },
    Replay,
}

/// A [`SnapshotDelta`] as version 3 stores it: version 2's fields, then the removed points and
/// the next point id. bincode writes a struct's fields in order with nothing in between, so
/// this is the flat list of all of them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DeltaV3 {
    pub delta: DeltaV2,
    /// Removed point ids, as gaps.
    pub points_removed: Vec<u32>,
    /// The next point id (`None`: the parent's plus the points added, or for a snapshot stored
    /// whole one above its last point's).
    pub next_point: Option<u32>,
}

impl DeltaV3 {
    pub fn of(d: &SnapshotDelta) -> DeltaV3 {
        let mut g = Gaps(None);
        DeltaV3 {
            delta: DeltaV2::of(d),
            points_removed: d
                .points_removed
                .iter()
                .map(|&v| g.put(v.0.into()) as u32)
                .collect(),
            next_point: d.next_point.map(|p| p.0),
        }
    }

    /// The delta this encodes; an error only for a palette index out of range.
    pub fn to_delta(&self) -> Result<SnapshotDelta, String> {
        let mut d = self.delta.to_delta()?;
        let mut g = Gaps(None);
        d.points_removed = self
            .points_removed
            .iter()
            .map(|&gap| PointId(g.take(gap.into()) as u32))
            .collect();
        d.next_point = self.next_point.map(PointId);
        Ok(d)
    }
}

pub use super::v2::{decode, encode};
