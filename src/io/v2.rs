//! Format versions 2 and 3 (3 is current): the chunked container (`container.rs`) holding the
//! whole history tree, each snapshot as its delta against its parent. See `schema/FORMAT.md`.
//! Version 3 ([`super::v3`]) adds the removed points and the next point id at the end of every
//! delta; this module reads both (a `Layout` says which) and writes version 3, or version 2
//! for a history that removed nothing ([`encode_v2`]).
//!
//! Chunks, in this order: `HEAD` ([`HeadV2`]), one `SNAP` ([`SnapV2`]) per snapshot in id
//! order, `END `. Each payload is one bincode-2 value (standard configuration: little-endian
//! varints, serde). The structs here are frozen: a change is a new format version.
//!
//! Sorted id lists are stored as gaps (`id - previous id - 1`, the first id as itself), and
//! point ids inside a delta relative to a nearby id, so that they take a byte or two each; all
//! of it with wrapping arithmetic, so the encoding is lossless for any values.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use glam::DVec2;
use serde::{Deserialize, Serialize};

use super::container::{self, Chunk, Reader, Writer};
use super::v0::StrokeV0;
use super::v3::{self, BodyV3, DeltaV3, SnapV3};
use super::wire::Wire;
use super::{FileError, MAGIC};
use crate::canvas::delta::{Model, Prepared, SnapshotDelta};
use crate::canvas::{Canvas, ColorArcs, Edge, PointId, TriId};
use crate::color::Rgba;
use crate::history::{History, Node, SharedBytes, SnapshotId};
use crate::stroke::Stroke;

pub const VERSION: u32 = 2;

/// Largest bincode value read from one chunk, so a damaged length can never ask for absurd
/// memory (chunk payloads are also bounded by the file).
const DECODE_LIMIT: usize = 1 << 30;

/// `HEAD`: what a reader needs before the snapshots.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeadV2 {
    pub width: f64,
    pub height: f64,
    pub background: [f32; 4],
    /// Number of `SNAP` chunks that follow (the root included).
    pub snapshots: u64,
    /// The current snapshot (where undo and redo start).
    pub current: u64,
}

/// `SNAP`: one snapshot of the tree.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SnapV2 {
    /// Equal to its position among the `SNAP` chunks.
    pub id: u64,
    /// `None` for the root (snapshot 0) only; otherwise an earlier snapshot.
    pub parent: Option<u64>,
    /// The child that redo follows, if any.
    pub redo_child: Option<u64>,
    /// The stroke that made it from its parent (`None` for the root only).
    pub stroke: Option<StrokeV0>,
    pub body: BodyV2,
}

/// How a snapshot's canvas is stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum BodyV2 {
    /// Its changes against its parent: the normal case.
    Delta(DeltaV2),
    /// The whole canvas, as a delta from nothing: the root, or a snapshot that is not a
    /// painting of its parent.
    Whole {
        width: f64,
        height: f64,
        background: [f32; 4],
        delta: DeltaV2,
    },
    /// Only the stroke, replayed on the parent when loading (this build does not write it; a
    /// reader must accept it).
    Replay,
}

/// One point's colour arcs as stored: (key minus the point id, palette index).
pub type ArcsV2 = Vec<(Option<i64>, u32)>;

/// A [`SnapshotDelta`] as stored.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DeltaV2 {
    /// (id gap, position).
    pub points: Vec<(u32, [f64; 2])>,
    /// (gap to the previous edge's first point, second point minus first).
    pub edges_removed: Vec<(u32, i64)>,
    pub edges_added: Vec<(u32, i64)>,
    /// The distinct colours of `arcs`, in first-use order.
    pub palette: Vec<[f32; 4]>,
    /// (point id gap, arcs: (key minus the point id, palette index)).
    pub arcs: Vec<(u32, ArcsV2)>,
    /// Triangle id gaps.
    pub tris_removed: Vec<u64>,
    /// (triangle id gap, corners: first minus the previous triangle's first, the other two
    /// minus the first).
    pub tris_added: Vec<(u64, [i64; 3])>,
    /// (point id gap, `next_tri` minus the entry triangle's id).
    pub vertex_tri: Vec<(u32, i64)>,
    pub next_tri: u64,
}

/// Which version's payloads a file holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Layout {
    V2,
    V3,
}

/// Gap encoding of strictly increasing ids (lossless for any sequence).
pub(super) struct Gaps(pub(super) Option<u64>);

impl Gaps {
    pub(super) fn put(&mut self, id: u64) -> u64 {
        let g = self.0.map_or(id, |p| id.wrapping_sub(p).wrapping_sub(1));
        self.0 = Some(id);
        g
    }

    pub(super) fn take(&mut self, g: u64) -> u64 {
        let id = self.0.map_or(g, |p| p.wrapping_add(1).wrapping_add(g));
        self.0 = Some(id);
        id
    }
}

fn rel(id: PointId, base: PointId) -> i64 {
    i64::from(id.0) - i64::from(base.0)
}

fn unrel(r: i64, base: PointId) -> PointId {
    PointId(r.wrapping_add(i64::from(base.0)) as u32)
}

impl DeltaV2 {
    pub fn of(d: &SnapshotDelta) -> DeltaV2 {
        let mut g = Gaps(None);
        let points = d
            .points_added
            .iter()
            .map(|&(id, p)| (g.put(id.0.into()) as u32, p.to_array()))
            .collect();
        let edges = |list: &[Edge]| {
            let mut prev = PointId(0);
            list.iter()
                .map(|&(a, b)| {
                    let gap = a.0.wrapping_sub(prev.0);
                    prev = a;
                    (gap, rel(b, a))
                })
                .collect()
        };
        let mut palette = Vec::new();
        let mut index: HashMap<[u32; 4], u32> = HashMap::new();
        let mut g = Gaps(None);
        let arcs = d
            .arcs_changed
            .iter()
            .map(|(id, a)| {
                let list =
                    a.0.iter()
                        .map(|&(key, c)| {
                            let i = *index.entry(c.0.map(f32::to_bits)).or_insert_with(|| {
                                palette.push(c.0);
                                palette.len() as u32 - 1
                            });
                            (key.map(|k| rel(k, *id)), i)
                        })
                        .collect();
                (g.put(id.0.into()) as u32, list)
            })
            .collect();
        let mut g = Gaps(None);
        let tris_removed = d.tris_removed.iter().map(|&id| g.put(id.0)).collect();
        let (mut g, mut first) = (Gaps(None), PointId(0));
        let tris_added = d
            .tris_added
            .iter()
            .map(|&(id, v)| {
                let c = [rel(v[0], first), rel(v[1], v[0]), rel(v[2], v[0])];
                first = v[0];
                (g.put(id.0), c)
            })
            .collect();
        let mut g = Gaps(None);
        let vertex_tri = d
            .vertex_tri
            .iter()
            .map(|&(v, t)| {
                (
                    g.put(v.0.into()) as u32,
                    (d.next_tri.0 as i64).wrapping_sub(t.0 as i64),
                )
            })
            .collect();
        DeltaV2 {
            points,
            edges_removed: edges(&d.edges_removed),
            edges_added: edges(&d.edges_added),
            palette,
            arcs,
            tris_removed,
            tris_added,
            vertex_tri,
            next_tri: d.next_tri.0,
        }
    }

    /// The delta this encodes; an error only for a palette index out of range.
    pub fn to_delta(&self) -> Result<SnapshotDelta, String> {
        let mut g = Gaps(None);
        let points_added = self
            .points
            .iter()
            .map(|&(gap, p)| (PointId(g.take(gap.into()) as u32), DVec2::from(p)))
            .collect();
        let edges = |list: &[(u32, i64)]| {
            let mut prev = PointId(0);
            list.iter()
                .map(|&(gap, r)| {
                    prev = PointId(prev.0.wrapping_add(gap));
                    (prev, unrel(r, prev))
                })
                .collect()
        };
        let mut g = Gaps(None);
        let mut arcs_changed = Vec::with_capacity(self.arcs.len());
        for (gap, list) in &self.arcs {
            let id = PointId(g.take((*gap).into()) as u32);
            if let Some(&(_, i)) = list.iter().find(|a| a.1 as usize >= self.palette.len()) {
                return Err(format!(
                    "colour {i} of point {id} is outside its palette of {}",
                    self.palette.len()
                ));
            }
            // Straight into the shared list: one allocation (a list of known length).
            let arcs = list
                .iter()
                .map(|&(key, i)| (key.map(|k| unrel(k, id)), Rgba(self.palette[i as usize])))
                .collect();
            arcs_changed.push((id, ColorArcs(arcs)));
        }
        let mut g = Gaps(None);
        let tris_removed = self
            .tris_removed
            .iter()
            .map(|&gap| TriId(g.take(gap)))
            .collect();
        let (mut g, mut first) = (Gaps(None), PointId(0));
        let tris_added = self
            .tris_added
            .iter()
            .map(|&(gap, c)| {
                let v0 = unrel(c[0], first);
                first = v0;
                (TriId(g.take(gap)), [v0, unrel(c[1], v0), unrel(c[2], v0)])
            })
            .collect();
        let mut g = Gaps(None);
        let vertex_tri = self
            .vertex_tri
            .iter()
            .map(|&(gap, r)| {
                (
                    PointId(g.take(gap.into()) as u32),
                    TriId((self.next_tri as i64).wrapping_sub(r) as u64),
                )
            })
            .collect();
        Ok(SnapshotDelta {
            points_added,
            edges_removed: edges(&self.edges_removed),
            edges_added: edges(&self.edges_added),
            arcs_changed,
            tris_removed,
            tris_added,
            vertex_tri,
            next_tri: TriId(self.next_tri),
            ..SnapshotDelta::default()
        })
    }
}

/// An empty list with room for `n` elements, or for as many as a list of 1 MiB holds where `n`
/// is more (a length is only known to fit the bytes left, and a list may be many times the size
/// of its encoding): what serde reserves.
fn room<T>(n: usize) -> Vec<T> {
    Vec::with_capacity(n.min((1 << 20) / std::mem::size_of::<T>().max(1)))
}

/// Reads a [`DeltaV2`] straight into the [`SnapshotDelta`] it encodes: what serde and then
/// [`DeltaV2::to_delta`] give (`Some(Err)`: a palette index out of range, with that message),
/// without the stored lists in between. `None` where serde would fail to decode it.
fn read_delta(w: &mut Wire, layout: Layout) -> Option<Result<SnapshotDelta, String>> {
    // The least bytes each element takes: one per integer, four or eight per float.
    let mut g = Gaps(None);
    let n = w.len(17)?;
    let mut points_added = room(n);
    for _ in 0..n {
        let gap = w.u32()?;
        let p = DVec2::new(w.f64()?, w.f64()?);
        points_added.push((PointId(g.take(gap.into()) as u32), p));
    }
    let edges = |w: &mut Wire| {
        let n = w.len(2)?;
        let (mut list, mut prev) = (room(n), PointId(0));
        for _ in 0..n {
            prev = PointId(prev.0.wrapping_add(w.u32()?));
            list.push((prev, unrel(w.i64()?, prev)));
        }
        Some(list)
    };
    let edges_removed = edges(w)?;
    let edges_added = edges(w)?;
    let n = w.len(16)?;
    let mut palette = room(n);
    for _ in 0..n {
        palette.push(Rgba([w.f32()?, w.f32()?, w.f32()?, w.f32()?]));
    }
    let mut g = Gaps(None);
    let n = w.len(2)?;
    let mut arcs_changed = room(n);
    // `to_delta` reports the first arc outside the palette, once every byte has decoded.
    let mut outside = None;
    let mut list = Vec::new();
    for _ in 0..n {
        let id = PointId(g.take(w.u32()?.into()) as u32);
        list.clear();
        for _ in 0..w.len(2)? {
            let key = match w.some()? {
                true => Some(unrel(w.i64()?, id)),
                false => None,
            };
            let i = w.u32()?;
            let color = palette.get(i as usize).copied().unwrap_or_else(|| {
                outside.get_or_insert((i, id));
                Rgba::TRANSPARENT
            });
            list.push((key, color));
        }
        arcs_changed.push((id, ColorArcs(Arc::from(&list[..]))));
    }
    let mut g = Gaps(None);
    let n = w.len(1)?;
    let mut tris_removed = room(n);
    for _ in 0..n {
        tris_removed.push(TriId(g.take(w.u64()?)));
    }
    let (mut g, mut first) = (Gaps(None), PointId(0));
    let n = w.len(4)?;
    let mut tris_added = room(n);
    for _ in 0..n {
        let id = TriId(g.take(w.u64()?));
        let v0 = unrel(w.i64()?, first);
        first = v0;
        tris_added.push((id, [v0, unrel(w.i64()?, v0), unrel(w.i64()?, v0)]));
    }
    let mut g = Gaps(None);
    let n = w.len(2)?;
    // Entries are stored against `next_tri`, which comes after them.
    let mut vertex_tri = room(n);
    for _ in 0..n {
        vertex_tri.push((
            PointId(g.take(w.u32()?.into()) as u32),
            TriId(w.i64()? as u64),
        ));
    }
    let next_tri = TriId(w.u64()?);
    for e in &mut vertex_tri {
        e.1 = TriId((next_tri.0 as i64).wrapping_sub(e.1.0 as i64) as u64);
    }
    let (mut points_removed, mut next_point) = (Vec::new(), None);
    if layout == Layout::V3 {
        let mut g = Gaps(None);
        let n = w.len(1)?;
        points_removed = room(n);
        for _ in 0..n {
            points_removed.push(PointId(g.take(w.u32()?.into()) as u32));
        }
        next_point = match w.some()? {
            true => Some(PointId(w.u32()?)),
            false => None,
        };
    }
    if let Some((i, id)) = outside {
        return Some(Err(format!(
            "colour {i} of point {id} is outside its palette of {}",
            palette.len()
        )));
    }
    Some(Ok(SnapshotDelta {
        points_added,
        points_removed,
        edges_removed,
        edges_added,
        arcs_changed,
        tris_removed,
        tris_added,
        vertex_tri,
        next_tri,
        next_point,
    }))
}

/// A `SNAP` body ([`BodyV2`]) read by [`read_delta`]: `None` where serde would fail to decode
/// it.
fn read_body(bytes: &[u8], layout: Layout) -> Option<Body> {
    let mut w = Wire::new(bytes);
    let body = match w.u32()? {
        0 => Body::Delta(read_delta(&mut w, layout)?),
        1 => {
            let size = DVec2::new(w.f64()?, w.f64()?);
            let background = Rgba([w.f32()?, w.f32()?, w.f32()?, w.f32()?]);
            Body::Whole {
                size,
                background,
                delta: read_delta(&mut w, layout)?,
            }
        }
        2 => Body::Replay,
        _ => return None,
    };
    w.is_done().then_some(body)
}

fn encode_value(value: &impl Serialize) -> Vec<u8> {
    bincode::serde::encode_to_vec(value, bincode::config::standard())
        .expect("plain data always encodes")
}

/// How a snapshot is stored: its delta, or the whole canvas when it is not a painting of its
/// parent (another size, a moved point) or is the root. Not verified here, to keep saving fast:
/// a delta that does not apply when loading falls back to replaying the stroke, which the
/// pipeline does deterministically.
fn body(history: &History, node: &Node) -> BodyV3 {
    match delta_of(history, node) {
        Stored::Delta(delta) => BodyV3::Delta(DeltaV3::of(&delta)),
        Stored::Whole(whole) => {
            let c = &node.canvas;
            BodyV3::Whole {
                width: c.width(),
                height: c.height(),
                background: c.background().0,
                delta: DeltaV3::of(&whole),
            }
        }
    }
}

/// How a snapshot is stored: as a delta against its parent, or whole (a delta from nothing).
enum Stored {
    Delta(SnapshotDelta),
    Whole(SnapshotDelta),
}

/// `node`'s delta against its parent, or its whole canvas where it is not a painting of it.
fn delta_of(history: &History, node: &Node) -> Stored {
    if let Some(delta) = node.recorded.take(&node.canvas) {
        // Recorded by compositing when the snapshot was painted on its parent: no diff needed.
        return Stored::Delta(delta);
    }
    let parent = node.parent.and_then(|p| history.canvas(p).ok());
    match parent.and_then(|p| node.canvas.delta_from(p).ok()) {
        Some(delta) => Stored::Delta(delta),
        None => Stored::Whole(node.canvas.to_whole()),
    }
}

/// `node`'s body in version 2, which has no removals: `None` where it has some.
fn body_v2(history: &History, node: &Node) -> Option<BodyV2> {
    let dense = |d: &SnapshotDelta| {
        d.points_removed.is_empty()
            && d.next_point
                .is_none_or(|next| next.index() == d.points_added.len())
    };
    Some(match delta_of(history, node) {
        // Version 2 has no next point id: its new points must run on without gaps.
        Stored::Delta(delta)
            if delta.points_removed.is_empty()
                && delta.points_added.first().is_none_or(|first| {
                    delta.next_point == Some(PointId(first.0.0 + delta.points_added.len() as u32))
                }) =>
        {
            BodyV2::Delta(DeltaV2::of(&delta))
        }
        Stored::Delta(_) => return None,
        Stored::Whole(whole) if dense(&whole) => {
            let c = &node.canvas;
            BodyV2::Whole {
                width: c.width(),
                height: c.height(),
                background: c.background().0,
                delta: DeltaV2::of(&whole),
            }
        }
        Stored::Whole(_) => return None,
    })
}

/// The fields of a [`SnapV2`] before its body. bincode encodes a struct as its fields in order,
/// so a `SNAP` payload is this encoding followed by the body's (a unit test holds this).
#[derive(Serialize, Deserialize)]
struct SnapPrefixV2 {
    id: u64,
    parent: Option<u64>,
    redo_child: Option<u64>,
    stroke: Option<StrokeV0>,
}

/// The encoded body of `node`, computed once per node and kept in the node's cache, where a
/// load also leaves the bytes it read. A painted snapshot's delta was recorded when it was
/// painted; any other's is found by a structural diff against its parent (the expensive part).
fn cached_body<'a>(history: &History, node: &'a Node) -> &'a [u8] {
    node.encoded
        .0
        .get_or_init(|| SharedBytes::whole(encode_value(&body(history, node))))
}

/// The whole history in format version 2, for tests and golden files: `None` if a snapshot
/// removed points, which version 2 cannot say. Nothing is cached.
pub fn encode_v2(history: &History) -> Option<Vec<u8>> {
    let root = history.canvas(0).expect("the root always exists");
    let mut w = Writer::new(MAGIC, VERSION);
    w.chunk(container::HEAD, &encode_value(&head_of(history, root)));
    for (id, node) in history.timeline() {
        let prefix = encode_value(&prefix_of(id, node));
        let body = encode_value(&body_v2(history, node)?);
        w.encoded_chunks(&container::encode_chunk(container::SNAP, &[&prefix, &body]));
    }
    Some(w.finish())
}

/// The canvas size a `HEAD` payload records.
pub(crate) fn head_size(payload: &[u8]) -> Result<DVec2, String> {
    let config = bincode::config::standard().with_limit::<DECODE_LIMIT>();
    let (head, _): (HeadV2, usize) = bincode::serde::decode_from_slice(payload, config)
        .map_err(|e| format!("HEAD chunk: {e}"))?;
    Ok(DVec2::new(head.width, head.height))
}

fn head_of(history: &History, root: &Canvas) -> HeadV2 {
    HeadV2 {
        width: root.width(),
        height: root.height(),
        background: root.background().0,
        snapshots: history.len() as u64,
        current: history.current_id(),
    }
}

fn prefix_of(id: SnapshotId, node: &Node) -> SnapPrefixV2 {
    SnapPrefixV2 {
        id,
        parent: node.parent,
        redo_child: node.redo_child,
        stroke: node.stroke.as_deref().map(StrokeV0::from),
    }
}

/// The whole history in format version 3 (the current one). The snapshots are independent of
/// one another here, so they are encoded on several threads; a snapshot already saved or
/// loaded once costs only a copy of its cached body.
pub fn encode(history: &History) -> Vec<u8> {
    encode_with_preview(history, None)
}

/// [`encode`] with a `PREV` chunk (a payload of [`super::preview::encode_payload`]) after
/// `HEAD` when `preview` is given.
pub fn encode_with_preview(history: &History, preview: Option<&[u8]>) -> Vec<u8> {
    let root = history.canvas(0).expect("the root always exists");
    let mut w = Writer::new(MAGIC, v3::VERSION);
    w.chunk(container::HEAD, &encode_value(&head_of(history, root)));
    if let Some(payload) = preview {
        w.chunk(container::PREV, payload);
    }
    let nodes: Vec<(SnapshotId, &Node)> = history.timeline().collect();
    // The chunks of a run of snapshots, back to back.
    let encode_run = |run: &[(SnapshotId, &Node)]| {
        let mut out = Vec::new();
        for &(id, node) in run {
            let prefix = encode_value(&prefix_of(id, node));
            let body = cached_body(history, node);
            out.extend(container::encode_chunk(container::SNAP, &[&prefix, body]));
        }
        out
    };
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(8)
        .min(nodes.len() / 32)
        .max(1);
    if threads == 1 {
        w.encoded_chunks(&encode_run(&nodes));
    } else {
        // Runs of similar cost: new snapshots (no cached body yet) dominate.
        let per = nodes.len().div_ceil(threads);
        std::thread::scope(|s| {
            let parts: Vec<_> = nodes
                .chunks(per)
                .map(|run| s.spawn(move || encode_run(run)))
                .collect();
            for part in parts {
                w.encoded_chunks(&part.join().expect("encoding plain data does not panic"));
            }
        });
    }
    w.finish()
}

fn decode_value<T: serde::de::DeserializeOwned>(chunk: &Chunk<'_>) -> Result<T, String> {
    let config = bincode::config::standard().with_limit::<DECODE_LIMIT>();
    let (value, used) = bincode::serde::decode_from_slice(chunk.payload, config)
        .map_err(|e| format!("{}: {e}", chunk.name()))?;
    if used != chunk.payload.len() {
        return Err(format!(
            "{}: {} unexpected bytes after its contents",
            chunk.name(),
            chunk.payload.len() - used
        ));
    }
    Ok(value)
}

/// A chunk as the decoding thread hands it over: checked, decoded and its delta unpacked.
enum Item {
    Head { name: String, head: HeadV2 },
    Snap { name: String, snap: Box<Decoded> },
}

/// A `SNAP` chunk with its deltas unpacked (or why they cannot be).
struct Decoded {
    /// The body as stored, kept as the snapshot's cached encoding when it applies as stored.
    body_bytes: Option<SharedBytes>,
    id: u64,
    parent: Option<u64>,
    redo_child: Option<u64>,
    stroke: Option<StrokeV0>,
    body: Body,
    /// The first part of applying the body, done on the reading thread (see [`read_chunks`]).
    prepared: Option<Prepared>,
    /// A body stored whole, built on the reading thread (so that the model it prepares the
    /// children on is the built snapshot's own).
    whole: Option<Canvas>,
}

#[derive(Debug, PartialEq)]
enum Body {
    Delta(Result<SnapshotDelta, String>),
    Whole {
        size: DVec2,
        background: Rgba,
        delta: Result<SnapshotDelta, String>,
    },
    Replay,
}

/// Checks the framing and CRC of every chunk first (a damaged file is reported before any
/// work is spent on it), then decodes them in file order; stops at the first error or when the
/// receiver hangs up.
fn read_chunks(
    file: &Arc<Vec<u8>>,
    layout: Layout,
    out: std::sync::mpsc::SyncSender<Result<Item, String>>,
) {
    let mut reader = Reader::new(file);
    let mut chunks = Vec::new();
    loop {
        match reader.next_chunk() {
            Ok(Some(chunk)) => chunks.push(chunk),
            Ok(None) => break,
            Err(e) => {
                let _ = out.send(Err(e));
                return;
            }
        }
    }
    let mut models = Vec::new();
    for chunk in chunks {
        let item = match chunk.tag {
            container::HEAD => decode_value(&chunk).map(|head| Item::Head {
                name: chunk.name(),
                head,
            }),
            container::SNAP => decode_snap(&chunk, Some(file), layout).map(|mut snap| {
                prepare_ahead(&mut models, &mut snap);
                Item::Snap {
                    name: chunk.name(),
                    snap: Box::new(snap),
                }
            }),
            _ => continue, // END, or a chunk of a later minor addition: skipped.
        };
        let stop = item.is_err();
        if out.send(item).is_err() || stop {
            return;
        }
    }
}

/// Does the first part of applying `snap`'s body (what needs only its parent's points, edges
/// and arcs, see [`Canvas::apply_prepared`]) here, while the other thread builds the snapshots
/// before it, and records the model it yields for the snapshot's children (`models`, by
/// snapshot id). A snapshot whose parent's model is not known here (its body did not fit, or it
/// is replayed) is left to the builder to apply in full; so is one the builder ends up building
/// otherwise than from this, which it tells by the model's trees not being its parent's.
fn prepare_ahead(models: &mut Vec<Option<Model>>, snap: &mut Decoded) {
    let model = match &snap.body {
        Body::Delta(Ok(d)) => {
            snap.prepared = snap
                .parent
                .and_then(|p| models.get(usize::try_from(p).ok()?)?.as_ref())
                .and_then(|m| Prepared::new(m, d).ok());
            snap.prepared.as_ref().map(Prepared::child_model)
        }
        Body::Whole {
            size,
            background,
            delta: Ok(d),
        } => {
            snap.whole = Canvas::from_whole(*size, *background, d).ok();
            snap.whole.as_ref().map(Canvas::model)
        }
        _ => None,
    };
    // Snapshots come in id order (the builder rejects a file where they do not).
    if u64::try_from(models.len()) == Ok(snap.id) {
        models.push(model);
    }
}

/// A `SNAP` payload's prefix, and where its body starts.
fn prefix(payload: &[u8]) -> Option<(SnapPrefixV2, usize)> {
    let config = bincode::config::standard().with_limit::<DECODE_LIMIT>();
    bincode::serde::decode_from_slice(payload, config).ok()
}

/// The body's bytes in a `SNAP` payload that decoded as a whole: what follows the prefix.
fn body_bytes(payload: &[u8]) -> Option<SharedBytes> {
    payload
        .get(prefix(payload)?.1..)
        .map(|b| SharedBytes::whole(b.to_vec()))
}

/// A `SNAP` chunk decoded: the prefix by serde and the body (the bulk of the file) by
/// [`read_body`]; where that gives up, the whole chunk by serde, for its error (the two agree
/// on every payload, a unit test holds).
fn decode_snap(
    chunk: &Chunk<'_>,
    file: Option<&Arc<Vec<u8>>>,
    layout: Layout,
) -> Result<Decoded, String> {
    match read_snap(chunk.payload, file, layout) {
        Some(snap) => Ok(snap),
        None => match layout {
            Layout::V2 => decode_value::<SnapV2>(chunk).map(|s| decoded(s, None)),
            Layout::V3 => {
                decode_value::<SnapV3>(chunk).map(|s| decoded_v3(s, body_bytes(chunk.payload)))
            }
        },
    }
}

/// [`decode_snap`]'s fast path: `None` where serde would fail.
fn read_snap(payload: &[u8], file: Option<&Arc<Vec<u8>>>, layout: Layout) -> Option<Decoded> {
    // Serde counts at most eight bytes per byte read against the limit, so a payload this
    // small cannot reach it.
    if payload.len() > DECODE_LIMIT / 8 {
        return None;
    }
    let (p, used) = prefix(payload)?;
    let bytes = &payload[used..];
    Some(Decoded {
        body: read_body(bytes, layout)?,
        // A version-2 body is not the encoding the next save writes.
        body_bytes: (layout == Layout::V3).then(|| shared(file, bytes)),
        id: p.id,
        parent: p.parent,
        redo_child: p.redo_child,
        stroke: p.stroke,
        prepared: None,
        whole: None,
    })
}

/// `bytes` kept for the next save: in place where they lie inside `file` (the bytes being
/// loaded), else copied.
fn shared(file: Option<&Arc<Vec<u8>>>, bytes: &[u8]) -> SharedBytes {
    file.and_then(|f| {
        // Where `bytes` start in `f`, if they do: a range of addresses inside `f`'s own is a
        // part of it (live allocations do not overlap).
        let from = (bytes.as_ptr() as usize).checked_sub(f.as_ptr() as usize)?;
        SharedBytes::part(f, from, from.checked_add(bytes.len())?)
    })
    .unwrap_or_else(|| SharedBytes::whole(bytes.to_vec()))
}

fn decoded(s: SnapV2, body_bytes: Option<SharedBytes>) -> Decoded {
    Decoded {
        body_bytes,
        id: s.id,
        parent: s.parent,
        redo_child: s.redo_child,
        stroke: s.stroke,
        prepared: None,
        whole: None,
        body: match s.body {
            BodyV2::Delta(d) => Body::Delta(d.to_delta()),
            BodyV2::Whole {
                width,
                height,
                background,
                delta,
            } => Body::Whole {
                size: DVec2::new(width, height),
                background: Rgba(background),
                delta: delta.to_delta(),
            },
            BodyV2::Replay => Body::Replay,
        },
    }
}

fn decoded_v3(s: SnapV3, body_bytes: Option<SharedBytes>) -> Decoded {
    Decoded {
        body_bytes,
        id: s.id,
        parent: s.parent,
        redo_child: s.redo_child,
        stroke: s.stroke,
        prepared: None,
        whole: None,
        body: match s.body {
            BodyV3::Delta(d) => Body::Delta(d.to_delta()),
            BodyV3::Whole {
                width,
                height,
                background,
                delta,
            } => Body::Whole {
                size: DVec2::new(width, height),
                background: Rgba(background),
                delta: delta.to_delta(),
            },
            BodyV3::Replay => Body::Replay,
        },
    }
}

/// Reads a version-3 file (`bytes` is the whole file, header included). One thread checks and
/// decodes the chunks while this one rebuilds the snapshots.
pub fn decode(
    path: &Path,
    bytes: &[u8],
    on_snapshot: impl FnMut(usize, usize),
) -> Result<History, FileError> {
    decode_shared(path, &Arc::new(bytes.to_vec()), Layout::V3, on_snapshot)
}

/// [`decode`] of a file of either layout, whose bytes it keeps: each snapshot's version-3 body
/// stays in place in them for the next save.
pub(crate) fn decode_shared(
    path: &Path,
    file: &Arc<Vec<u8>>,
    layout: Layout,
    on_snapshot: impl FnMut(usize, usize),
) -> Result<History, FileError> {
    std::thread::scope(|s| {
        let (tx, rx) = std::sync::mpsc::sync_channel(64);
        s.spawn(move || read_chunks(file, layout, tx));
        build(path, rx, on_snapshot)
    })
}

fn build(
    path: &Path,
    items: std::sync::mpsc::Receiver<Result<Item, String>>,
    mut on_snapshot: impl FnMut(usize, usize),
) -> Result<History, FileError> {
    let corrupt = |reason: String| FileError::Corrupt {
        path: path.into(),
        reason,
    };
    let mut head: Option<HeadV2> = None;
    let mut history: Option<History> = None;
    let mut redo: Vec<(SnapshotId, SnapshotId)> = Vec::new();
    for item in items {
        match item.map_err(corrupt)? {
            Item::Head { name, head: h } => {
                if head.is_some() {
                    return Err(corrupt(format!("{name}: a second HEAD chunk")));
                }
                if h.snapshots == 0 {
                    return Err(corrupt(format!(
                        "{name}: a history has at least one snapshot"
                    )));
                }
                head = Some(h);
            }
            Item::Snap { name, snap } => {
                let Some(h) = &head else {
                    return Err(corrupt(format!("{name} comes before the HEAD chunk")));
                };
                let expected = history.as_ref().map_or(0, |h| h.len() as u64);
                if snap.id != expected {
                    return Err(corrupt(format!(
                        "{name} holds snapshot {}, expected {expected}",
                        snap.id
                    )));
                }
                if snap.id >= h.snapshots {
                    return Err(corrupt(format!(
                        "more snapshots than the {} the header announces",
                        h.snapshots
                    )));
                }
                if let Some(c) = snap.redo_child {
                    redo.push((snap.id, c));
                }
                history = Some(add_snapshot(path, h, history.take(), *snap)?);
                on_snapshot(expected as usize + 1, h.snapshots as usize);
            }
        }
    }
    let Some(h) = head else {
        return Err(corrupt("no HEAD chunk".into()));
    };
    let mut history = history.ok_or_else(|| corrupt("no snapshots".into()))?;
    if history.len() as u64 != h.snapshots {
        return Err(corrupt(format!(
            "{} snapshots, the header announces {}",
            history.len(),
            h.snapshots
        )));
    }
    for (id, child) in redo {
        if history.node(child).map_or(true, |n| n.parent != Some(id)) {
            return Err(corrupt(format!(
                "snapshot {id}: redo child {child} is not one of its children"
            )));
        }
        history.jump(child).map_err(|e| corrupt(e.to_string()))?;
    }
    history
        .jump(h.current)
        .map_err(|_| corrupt(format!("current snapshot {} does not exist", h.current)))?;
    Ok(history)
}

/// Rebuilds one snapshot on the history read so far (`None` before the root).
fn add_snapshot(
    path: &Path,
    head: &HeadV2,
    history: Option<History>,
    snap: Decoded,
) -> Result<History, FileError> {
    let id = snap.id;
    let corrupt = |reason: String| FileError::Corrupt {
        path: path.into(),
        reason: format!("snapshot {id}: {reason}"),
    };
    let mut prepared = snap.prepared;
    // Built whole on the reading thread, or here when it failed there (the same build, for the
    // error).
    let mut whole = snap.whole;
    let mut build_whole = |size: DVec2, background: Rgba, delta: Result<SnapshotDelta, String>| {
        let delta = delta?;
        match whole.take() {
            Some(canvas) => Ok(canvas),
            None => Canvas::from_whole(size, background, &delta),
        }
        .map_err(|e| format!("canvas invalid: {e}"))
    };
    let Some(mut history) = history else {
        if snap.parent.is_some() || snap.stroke.is_some() {
            return Err(corrupt("the root has a parent or a stroke".into()));
        }
        let Body::Whole {
            size,
            background,
            delta,
        } = snap.body
        else {
            return Err(corrupt("the root is not stored whole".into()));
        };
        if (size.x, size.y, background.0) != (head.width, head.height, head.background) {
            return Err(corrupt(
                "the root's size or background differs from the header's".into(),
            ));
        }
        let history = History::new(build_whole(size, background, delta).map_err(corrupt)?);
        if let Some(bytes) = snap.body_bytes {
            history.cache_encoded(0, bytes);
        }
        return Ok(history);
    };
    let parent = snap.parent.ok_or_else(|| corrupt("no parent".into()))?;
    if parent >= id {
        return Err(corrupt(format!(
            "parent {parent} is missing (it must come before)"
        )));
    }
    let stroke: Stroke = snap
        .stroke
        .ok_or_else(|| corrupt("no stroke".into()))?
        .into();
    stroke
        .validate()
        .map_err(|e| corrupt(format!("stroke invalid: {e}")))?;
    let base = history.canvas(parent).map_err(|e| corrupt(e.to_string()))?;
    // `None`: stored as its stroke alone, to replay.
    let stored = match snap.body {
        Body::Delta(delta) => Some(delta.and_then(|d| {
            base.apply_prepared(&d, prepared.take())
                .map_err(|e| format!("delta invalid: {e}"))
        })),
        Body::Whole {
            size,
            background,
            delta,
        } => Some(build_whole(size, background, delta)),
        Body::Replay => None,
    };
    // A stored canvas that does not fit is rebuilt from its stroke, which the pipeline paints
    // deterministically: only when that fails too is the snapshot lost, and then so is the load.
    let as_stored = matches!(stored, Some(Ok(_)));
    let canvas = match stored {
        Some(Ok(canvas)) => canvas,
        None => base.paint(&stroke).map_err(|error| FileError::Replay {
            path: path.into(),
            snapshot: id,
            error,
        })?,
        Some(Err(why)) => base
            .paint(&stroke)
            .map_err(|error| corrupt(format!("{why}, and its stroke does not replay: {error}")))?,
    };
    history.jump(parent).map_err(|e| corrupt(e.to_string()))?;
    let id = history.push(canvas, Some(Arc::new(stroke)));
    // A body that applied as stored is a valid encoding of this snapshot against its parent;
    // one that fell back to a replay is not, and the next save encodes it afresh.
    if let (true, Some(bytes)) = (as_stored, snap.body_bytes) {
        history.cache_encoded(id, bytes);
    }
    Ok(history)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stroke::{Brush, BrushKind, Sample, View};

    /// What the serde path makes of a `SNAP` payload of `layout` (`None`: an error).
    fn by_serde(payload: &[u8], layout: Layout) -> Option<Decoded> {
        let config = bincode::config::standard().with_limit::<DECODE_LIMIT>();
        match layout {
            Layout::V2 => {
                let (s, used) =
                    bincode::serde::decode_from_slice::<SnapV2, _>(payload, config).ok()?;
                (used == payload.len()).then(|| decoded(s, None))
            }
            Layout::V3 => {
                let (s, used) =
                    bincode::serde::decode_from_slice::<SnapV3, _>(payload, config).ok()?;
                (used == payload.len()).then(|| decoded_v3(s, body_bytes(payload)))
            }
        }
    }

    /// Equal decodings; compared as printed, so that a NaN a damaged payload decodes to (both
    /// ways) counts as equal to itself.
    fn same(a: &Option<Decoded>, b: &Option<Decoded>) -> bool {
        let fields = |d: &Option<Decoded>| {
            d.as_ref().map(|d| {
                format!(
                    "{:?}",
                    (
                        d.id,
                        d.parent,
                        d.redo_child,
                        &d.stroke,
                        &d.body,
                        &d.body_bytes
                    )
                )
            })
        };
        fields(a) == fields(b)
    }

    fn soft(x: f64, y: f64, radius: f64, color: Rgba) -> Stroke {
        Stroke {
            brush: Brush {
                kind: BrushKind::Soft { hardness: 0.3 },
                radius,
                color,
            },
            view: View {
                center: DVec2::new(50.0, 50.0),
                zoom: 1.0,
                width: 100,
                height: 100,
            },
            samples: vec![Sample::new(x, y), Sample::new(x + 30.0, y + 15.0)],
        }
    }

    /// The fast reader of `SNAP` bodies gives what serde and `to_delta` give, on the chunks of
    /// a saved painting and on thousands of damaged copies of them (seeded): the same value, or
    /// `None` exactly where serde fails.
    #[test]
    fn snap_chunks_read_as_serde_reads_them() {
        snap_chunks_of_layout_read_as_serde_reads_them(Layout::V2);
        snap_chunks_of_layout_read_as_serde_reads_them(Layout::V3);
    }

    fn snap_chunks_of_layout_read_as_serde_reads_them(layout: Layout) {
        let mut history = History::new(
            Canvas::blank(100.0, 100.0, Rgba::WHITE)
                .unwrap()
                .with_simplification(false),
        );
        for (i, c) in [Rgba::new(0.9, 0.1, 0.1, 1.0), Rgba::new(0.1, 0.3, 0.9, 0.6)]
            .into_iter()
            .enumerate()
        {
            history
                .paint(soft(20.0 + 10.0 * i as f64, 30.0, 9.0, c))
                .unwrap();
        }
        let bytes = match layout {
            Layout::V2 => encode_v2(&history).unwrap(),
            Layout::V3 => encode(&history),
        };
        let mut reader = Reader::new(&bytes);
        let mut payloads = Vec::new();
        while let Some(chunk) = reader.next_chunk().unwrap() {
            if chunk.tag == container::SNAP {
                payloads.push(chunk.payload.to_vec());
            }
        }
        assert_eq!(payloads.len(), 3);
        // A delta whose arcs name a colour beyond its palette: decodes, then fails to unpack.
        let (c0, c1) = (history.canvas(0).unwrap(), history.canvas(1).unwrap());
        let mut outside = DeltaV2::of(&c1.delta_from(c0).unwrap());
        outside.arcs[3].1[0].1 = 99;
        let mut p = encode_value(&SnapPrefixV2 {
            id: 1,
            parent: Some(0),
            redo_child: None,
            stroke: None,
        });
        p.extend(match layout {
            Layout::V2 => encode_value(&BodyV2::Delta(outside)),
            Layout::V3 => encode_value(&BodyV3::Delta(DeltaV3 {
                delta: outside,
                points_removed: vec![0, 2],
                next_point: Some(70),
            })),
        });
        payloads.push(p);

        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = |n: usize| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % n as u64) as usize
        };
        let (mut accepted, mut refused) = (0, 0);
        for payload in &payloads {
            let fast = read_snap(payload, None, layout);
            assert!(fast.is_some(), "an intact payload takes the fast path");
            assert!(same(&fast, &by_serde(payload, layout)));
            for _ in 0..1500 {
                let mut v = payload.clone();
                let at = next(v.len());
                match next(4) {
                    0 => v[at] = next(256) as u8,
                    1 => v.truncate(at),
                    2 => v.insert(at, next(256) as u8),
                    _ => {
                        v.remove(at);
                    }
                }
                let fast = read_snap(&v, None, layout);
                assert!(
                    same(&fast, &by_serde(&v, layout)),
                    "variant of {} bytes",
                    v.len()
                );
                match fast {
                    Some(_) => accepted += 1,
                    None => refused += 1,
                }
            }
        }
        assert!(matches!(
            read_snap(&payloads[3], None, layout).unwrap().body,
            Body::Delta(Err(ref e)) if e.contains("outside its palette")
        ));
        // Both outcomes are exercised.
        assert!(accepted > 100 && refused > 100, "{accepted} {refused}");
    }

    /// A load keeps every snapshot's body for the next save in place in the bytes it read, not
    /// as a copy, and the save writes them back unchanged.
    #[test]
    fn a_load_keeps_the_bodies_in_place_in_the_file() {
        let mut history = History::new(Canvas::blank(100.0, 100.0, Rgba::WHITE).unwrap());
        history
            .paint(soft(20.0, 30.0, 9.0, Rgba::new(0.9, 0.1, 0.1, 1.0)))
            .unwrap();
        history
            .paint(soft(40.0, 60.0, 7.0, Rgba::new(0.1, 0.3, 0.9, 0.6)))
            .unwrap();
        let file = Arc::new(encode(&history));
        let loaded = decode_shared(Path::new("t.tri"), &file, Layout::V3, |_, _| {}).unwrap();
        assert_eq!(loaded.len(), 3);
        for (id, node) in loaded.timeline() {
            let body = node.encoded.0.get().expect("a loaded body is kept");
            assert!(body.lies_in(&file), "snapshot {id}'s body was copied");
        }
        assert!(encode(&loaded) == *file);
        // Bytes from elsewhere are copied.
        let elsewhere = encode_value(&1u32);
        assert!(!shared(Some(&file), &elsewhere).lies_in(&file));
        assert_eq!(&*shared(Some(&file), &elsewhere), &elsewhere[..]);
    }

    /// The save writes a `SNAP` payload as the prefix's encoding followed by the body's; that
    /// must be exactly the encoding of the whole [`SnapV2`], which readers decode.
    #[test]
    fn a_snap_payload_is_its_prefix_then_its_body() {
        let blank = Canvas::blank(100.0, 100.0, Rgba::WHITE).unwrap();
        let stroke = Stroke {
            brush: Brush {
                kind: BrushKind::Soft { hardness: 0.3 },
                radius: 7.0,
                color: Rgba::new(0.2, 0.4, 0.6, 0.5),
            },
            view: View {
                center: DVec2::new(50.0, 50.0),
                zoom: 1.0,
                width: 100,
                height: 100,
            },
            samples: vec![Sample::new(30.0, 40.0), Sample::new(60.0, 55.0)],
        };
        let mut history = History::new(blank);
        history.paint(stroke.clone()).unwrap();
        history.undo();
        let node = history.node(1).unwrap();
        let body = body(&history, node);
        assert!(matches!(body, BodyV3::Delta(_)));
        for (id, parent, redo_child, stroke) in [
            (1, Some(0), None, Some(StrokeV0::from(&stroke))),
            (0, None, Some(1), None),
            (
                u64::MAX,
                Some(u64::MAX - 1),
                Some(7),
                Some(StrokeV0::from(&stroke)),
            ),
        ] {
            let whole = encode_value(&SnapV3 {
                id,
                parent,
                redo_child,
                stroke: stroke.clone(),
                body: body.clone(),
            });
            let mut parts = encode_value(&SnapPrefixV2 {
                id,
                parent,
                redo_child,
                stroke,
            });
            parts.extend(encode_value(&body));
            assert_eq!(whole, parts);
            assert_eq!(
                body_bytes(&whole).as_deref(),
                Some(&encode_value(&body)[..])
            );
        }
    }
}
