//! Format version 0 (frozen): the provisional stroke-replay file.
//!
//! After the 12-byte header, one bincode-2 (standard configuration, serde) payload, [`FileV0`],
//! to the end of the file. Loading replays the strokes. These structs must never change: they
//! are what version-0 files contain. Version 1 (`v1.rs`) is the same payload with a checksum,
//! and version 2 keeps [`StrokeV0`] as its stroke encoding.

use serde::{Deserialize, Serialize};

use crate::color::Rgba;
use crate::history::History;
use crate::stroke::{Brush, BrushKind, Sample, Stroke, View};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FileV0 {
    pub width: f64,
    pub height: f64,
    pub background: [f32; 4],
    /// Snapshots 1.. in id order: (parent, stroke). Snapshot 0 is the blank canvas.
    pub nodes: Vec<(u64, StrokeV0)>,
    pub current: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum BrushKindV0 {
    Hard,
    Soft { hardness: f64 },
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BrushV0 {
    pub kind: BrushKindV0,
    pub radius: f64,
    pub color: [f32; 4],
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewV0 {
    pub center: [f64; 2],
    pub zoom: f64,
    pub width: u32,
    pub height: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampleV0 {
    pub pos: [f64; 2],
    pub pressure: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StrokeV0 {
    pub brush: BrushV0,
    pub view: ViewV0,
    pub samples: Vec<SampleV0>,
}

impl From<&Stroke> for StrokeV0 {
    fn from(s: &Stroke) -> StrokeV0 {
        StrokeV0 {
            brush: BrushV0 {
                kind: match s.brush.kind {
                    BrushKind::Hard => BrushKindV0::Hard,
                    BrushKind::Soft { hardness } => BrushKindV0::Soft { hardness },
                },
                radius: s.brush.radius,
                color: s.brush.color.0,
            },
            view: ViewV0 {
                center: s.view.center.to_array(),
                zoom: s.view.zoom,
                width: s.view.width,
                height: s.view.height,
            },
            samples: s
                .samples
                .iter()
                .map(|x| SampleV0 {
                    pos: x.pos.to_array(),
                    pressure: x.pressure,
                })
                .collect(),
        }
    }
}

impl From<StrokeV0> for Stroke {
    fn from(s: StrokeV0) -> Stroke {
        Stroke {
            brush: Brush {
                kind: match s.brush.kind {
                    BrushKindV0::Hard => BrushKind::Hard,
                    BrushKindV0::Soft { hardness } => BrushKind::Soft { hardness },
                },
                radius: s.brush.radius,
                color: Rgba(s.brush.color),
            },
            view: View {
                center: s.view.center.into(),
                zoom: s.view.zoom,
                width: s.view.width,
                height: s.view.height,
            },
            samples: s
                .samples
                .into_iter()
                .map(|x| Sample {
                    pos: x.pos.into(),
                    pressure: x.pressure,
                })
                .collect(),
        }
    }
}

impl FileV0 {
    /// The version-0 description of a history (its redo children are not recorded).
    pub fn of(history: &History) -> FileV0 {
        let blank = history.canvas(0).expect("the root always exists");
        FileV0 {
            width: blank.width(),
            height: blank.height(),
            background: blank.background().0,
            nodes: history
                .timeline()
                .skip(1)
                .map(|(_, n)| {
                    (
                        n.parent.unwrap_or(0),
                        n.stroke
                            .as_deref()
                            .map(StrokeV0::from)
                            .expect("non-root has a stroke"),
                    )
                })
                .collect(),
            current: history.current_id(),
        }
    }
}
