//! Diffs between two versions of a painting: what was added, removed and changed, and where.
//!
//! [`diff`] walks the persistent maps of two snapshots with their `diff` (the dense tries',
//! the boundary edges' trie by lower end included), which skips every subtree the two share,
//! so two snapshots of one history cost time in proportion to what differs, not to the canvas.
//! [`naive_diff`] compares everything; tests check the two agree and that
//! [`CanvasDiff::apply`] turns `a` into `b` exactly.
//!
//! Points never move: a stroke only adds and removes points. But point ids are per history
//! and reused, so in two sibling branches (or two unrelated paintings) one id may name two
//! different points. Such a point is reported as what it is: the old one removed and the new
//! one added. The boundary edges and colour arcs hanging on that id name other geometry too, so
//! they are reported as removed and added as well, even where their ids compare equal
//! (`split_reused_ids`). Every list is sorted, so the fast and the naive diff agree exactly.

use crate::canvas::dense::DiffItem as MapItem;
use crate::canvas::edge_set::DiffItem as SetItem;
use glam::DVec2;
use serde::Serialize;

use crate::canvas::{Canvas, CheckError, ColorArcs, Edge, PointId, RenderTri};
use crate::color::Rgba;
use crate::export::frame;
use crate::history::{History, SnapshotId};

/// Everything that differs between two snapshots, with the values of `b`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CanvasDiff {
    pub points_added: Vec<(PointId, DVec2)>,
    pub points_removed: Vec<PointId>,
    pub edges_added: Vec<Edge>,
    pub edges_removed: Vec<Edge>,
    pub arcs_added: Vec<(PointId, ColorArcs)>,
    pub arcs_removed: Vec<PointId>,
    /// Arcs of a point both snapshots have, with other colours.
    pub arcs_changed: Vec<(PointId, ColorArcs)>,
}

/// Counts of a diff, as `tripaint diff --json` prints them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct DiffCounts {
    pub points_added: usize,
    pub points_removed: usize,
    pub edges_added: usize,
    pub edges_removed: usize,
    pub arcs_added: usize,
    pub arcs_removed: usize,
    pub arcs_changed: usize,
}

/// The structural diff from `a` to `b`, skipping shared structure.
pub fn diff(a: &Canvas, b: &Canvas) -> CanvasDiff {
    let mut d = CanvasDiff::default();
    a.points().diff_each(b.points(), |item| match item {
        MapItem::Add(k, &p) => d.points_added.push((k, p)),
        MapItem::Remove(k, _) => d.points_removed.push(k),
        MapItem::Update { key, new, .. } => {
            d.points_removed.push(key);
            d.points_added.push((key, *new));
        }
    });
    for item in a.edges().diff(b.edges()) {
        match item {
            SetItem::Add(e) => d.edges_added.push(e),
            SetItem::Remove(e) => d.edges_removed.push(e),
        }
    }
    a.arcs().diff_each(b.arcs(), |item| match item {
        MapItem::Add(k, v) => d.arcs_added.push((k, v.clone())),
        MapItem::Remove(k, _) => d.arcs_removed.push(k),
        MapItem::Update { key, new, .. } => d.arcs_changed.push((key, new.clone())),
    });
    split_reused_ids(&mut d, a, b);
    d
}

/// The same diff by comparing every element: the reference for tests and benchmarks.
pub fn naive_diff(a: &Canvas, b: &Canvas) -> CanvasDiff {
    let mut d = CanvasDiff::default();
    let (pa, pb) = (a.points(), b.points());
    for (k, &p) in pb.iter() {
        match pa.get(&k) {
            None => d.points_added.push((k, p)),
            Some(&q) if q != p => {
                d.points_removed.push(k);
                d.points_added.push((k, p));
            }
            Some(_) => {}
        }
    }
    d.points_removed
        .extend(pa.keys().filter(|k| !pb.contains_key(k)));
    d.edges_added = b
        .edges()
        .iter()
        .filter(|e| !a.edges().contains(e))
        .collect();
    d.edges_removed = a
        .edges()
        .iter()
        .filter(|e| !b.edges().contains(e))
        .collect();
    let (aa, ab) = (a.arcs(), b.arcs());
    for (k, v) in ab.iter() {
        match aa.get(&k) {
            None => d.arcs_added.push((k, v.clone())),
            Some(w) if w != v => d.arcs_changed.push((k, v.clone())),
            Some(_) => {}
        }
    }
    d.arcs_removed = aa.keys().filter(|k| !ab.contains_key(k)).collect();
    split_reused_ids(&mut d, a, b);
    d
}

/// Completes a diff whose points were compared by id: for every id that names one point in `a`
/// and another in `b` (already listed as removed and added), the edges and arcs on that id are
/// other geometry too, so they become removed and added even where they compare equal by id.
/// Then every list is sorted. [`CanvasDiff::apply`] removes before it adds, so the result still
/// turns `a` into `b`.
fn split_reused_ids(d: &mut CanvasDiff, a: &Canvas, b: &Canvas) {
    let added: std::collections::HashSet<PointId> =
        d.points_added.iter().map(|&(k, _)| k).collect();
    let reused: std::collections::HashSet<PointId> = d
        .points_removed
        .iter()
        .copied()
        .filter(|k| added.contains(k))
        .collect();
    if !reused.is_empty() {
        let touches = |&(x, y): &Edge| reused.contains(&x) || reused.contains(&y);
        for e in a.edges().iter().filter(touches) {
            if b.edges().contains(&e) {
                d.edges_removed.push(e);
                d.edges_added.push(e);
            }
        }
        let changed: Vec<(PointId, ColorArcs)> = std::mem::take(&mut d.arcs_changed);
        for (k, v) in changed {
            if reused.contains(&k) {
                d.arcs_removed.push(k);
                d.arcs_added.push((k, v));
            } else {
                d.arcs_changed.push((k, v));
            }
        }
        for &k in &reused {
            if let (Some(v), Some(w)) = (a.arcs().get(&k), b.arcs().get(&k))
                && v == w
            {
                d.arcs_removed.push(k);
                d.arcs_added.push((k, v.clone()));
            }
        }
    }
    d.points_added.sort_by_key(|&(k, _)| k);
    d.points_removed.sort_unstable();
    d.edges_added.sort_unstable();
    d.edges_removed.sort_unstable();
    d.arcs_added.sort_by_key(|&(k, _)| k);
    d.arcs_removed.sort_unstable();
    d.arcs_changed.sort_by_key(|&(k, _)| k);
}

impl CanvasDiff {
    pub fn is_empty(&self) -> bool {
        self.counts() == DiffCounts::default()
    }

    pub fn counts(&self) -> DiffCounts {
        DiffCounts {
            points_added: self.points_added.len(),
            points_removed: self.points_removed.len(),
            edges_added: self.edges_added.len(),
            edges_removed: self.edges_removed.len(),
            arcs_added: self.arcs_added.len(),
            arcs_removed: self.arcs_removed.len(),
            arcs_changed: self.arcs_changed.len(),
        }
    }

    /// `a` with this diff applied: equal to `b` when the diff came from `diff(a, b)`. The
    /// triangulation is rebuilt and every invariant checked.
    pub fn apply(&self, a: &Canvas) -> Result<Canvas, CheckError> {
        let mut points = a.points().clone();
        for k in &self.points_removed {
            points.remove(k);
        }
        for &(k, p) in &self.points_added {
            points.insert(k, p);
        }
        let mut edges = a.edges().clone();
        for e in &self.edges_removed {
            edges.remove(e);
        }
        edges.extend(self.edges_added.iter().copied());
        let mut arcs = a.arcs().clone();
        for k in &self.arcs_removed {
            arcs.remove(k);
        }
        for (k, v) in self.arcs_added.iter().chain(&self.arcs_changed) {
            arcs.insert(*k, v.clone());
        }
        // Ids are never reused: the next one is past both canvases' points.
        let next_point = points
            .last_key()
            .map_or(PointId(0), |k| PointId(k.0.saturating_add(1)))
            .max(a.next_point());
        Canvas::from_parts_by_id(
            a.size(),
            a.background(),
            points.iter().map(|(k, &p)| (k, p)).collect(),
            edges.iter().collect(),
            arcs.iter().map(|(k, v)| (k, v.clone())).collect(),
            next_point,
        )
    }

    /// Where the painting changed, as canvas-space rectangles `[x0, y0, x1, y1]`: the boxes of
    /// every changed point in `a` or `b` (the ends of changed edges included), grown by `margin`
    /// and merged while any two overlap.
    pub fn regions(&self, a: &Canvas, b: &Canvas, margin: f64) -> Vec<[f64; 4]> {
        let mut pts: Vec<DVec2> = Vec::new();
        let at = |c: &Canvas, k: PointId| c.points().get(&k).copied();
        pts.extend(self.points_added.iter().map(|&(_, p)| p));
        pts.extend(self.points_removed.iter().filter_map(|&k| at(a, k)));
        for &(x, y) in self.edges_added.iter() {
            pts.extend([at(b, x), at(b, y)].into_iter().flatten());
        }
        for &(x, y) in self.edges_removed.iter() {
            pts.extend([at(a, x), at(a, y)].into_iter().flatten());
        }
        pts.extend(self.arcs_changed.iter().filter_map(|&(k, _)| at(b, k)));
        merge_boxes(
            pts.into_iter()
                .map(|p| [p.x - margin, p.y - margin, p.x + margin, p.y + margin])
                .collect(),
        )
    }
}

/// Merges overlapping rectangles until none overlap.
pub fn merge_boxes(mut boxes: Vec<[f64; 4]>) -> Vec<[f64; 4]> {
    loop {
        boxes.sort_by(|p, q| p[0].total_cmp(&q[0]));
        let mut out: Vec<[f64; 4]> = Vec::with_capacity(boxes.len());
        let mut merged_any = false;
        'next: for b in boxes {
            for o in out.iter_mut().rev() {
                if b[0] <= o[2] && o[1] <= b[3] && b[1] <= o[3] {
                    *o = [
                        o[0].min(b[0]),
                        o[1].min(b[1]),
                        o[2].max(b[2]),
                        o[3].max(b[3]),
                    ];
                    merged_any = true;
                    continue 'next;
                }
            }
            out.push(b);
        }
        boxes = out;
        if !merged_any {
            return boxes;
        }
    }
}

/// The strokes between two snapshots of one history: the ones undone on the way from `a` up to
/// their common ancestor, and the ones applied from there down to `b`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct StrokePath {
    pub common_ancestor: SnapshotId,
    /// Snapshots from `a` up to (not including) the ancestor, whose strokes `b` lacks.
    pub undone: Vec<SnapshotId>,
    /// Snapshots from the ancestor (not included) down to `b`, whose strokes `a` lacks.
    pub applied: Vec<SnapshotId>,
}

/// The path between `a` and `b` in the history tree.
pub fn stroke_path(history: &History, a: SnapshotId, b: SnapshotId) -> StrokePath {
    let ancestors = |mut id: SnapshotId| {
        let mut v = vec![id];
        while let Some(p) = history.node(id).ok().and_then(|n| n.parent) {
            v.push(p);
            id = p;
        }
        v
    };
    let (ua, ub) = (ancestors(a), ancestors(b));
    let in_b: std::collections::HashSet<SnapshotId> = ub.iter().copied().collect();
    let common = ua.iter().copied().find(|id| in_b.contains(id)).unwrap_or(0);
    let undone = ua.into_iter().take_while(|&id| id != common).collect();
    let mut applied: Vec<SnapshotId> = ub.into_iter().take_while(|&id| id != common).collect();
    applied.reverse();
    StrokePath {
        common_ancestor: common,
        undone,
        applied,
    }
}

/// A content hash of every snapshot's stroke chain (FNV-1a over the strokes' encoding from the
/// root): two files that continue one history share the hashes of their shared snapshots.
pub fn chain_hashes(history: &History) -> Vec<u64> {
    let mut hashes: Vec<u64> = Vec::with_capacity(history.len());
    for (_, node) in history.timeline() {
        let parent = node
            .parent
            .map_or(0xcbf2_9ce4_8422_2325, |p| hashes[p as usize]);
        let bytes = match node.stroke.as_deref() {
            Some(s) => {
                bincode::serde::encode_to_vec(s, bincode::config::standard()).unwrap_or_default()
            }
            // The root: the blank canvas is its size and background.
            None => {
                let c = &node.canvas;
                let mut b: Vec<u8> = [c.width(), c.height()]
                    .iter()
                    .flat_map(|v| v.to_le_bytes())
                    .collect();
                b.extend(c.background().0.iter().flat_map(|v| v.to_le_bytes()));
                b
            }
        };
        let mut h = parent;
        for b in parent.to_le_bytes().iter().chain(&bytes) {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        hashes.push(h);
    }
    hashes
}

/// For each snapshot of `hb`, the snapshot of `ha` with the same stroke chain from the root
/// ([`chain_hashes`]), if there is one.
fn shared_snapshots(ha: &History, hb: &History) -> Vec<Option<SnapshotId>> {
    let in_a: std::collections::HashMap<u64, SnapshotId> = chain_hashes(ha)
        .into_iter()
        .enumerate()
        .map(|(i, h)| (h, i as SnapshotId))
        .collect();
    chain_hashes(hb)
        .iter()
        .map(|h| in_a.get(h).copied())
        .collect()
}

/// For snapshot `b` of history `hb`, the nearest ancestor (or itself) whose stroke chain also
/// occurs in history `ha`: `(id in ha, id in hb)`, or `None` for unrelated paintings.
pub fn common_snapshot(
    ha: &History,
    hb: &History,
    b: SnapshotId,
) -> Option<(SnapshotId, SnapshotId)> {
    let shared = shared_snapshots(ha, hb);
    let mut id = b;
    loop {
        if let Some(ia) = *shared.get(id as usize)? {
            return Some((ia, id));
        }
        id = hb.node(id).ok()?.parent?;
    }
}

/// A second history (another file) rebuilt on the structure of a first one, so that diffs
/// between the two skip what they share: see [`graft`].
#[derive(Clone, Debug)]
pub struct Grafted {
    /// `hb` with the same snapshot ids, parents and strokes, and equal canvases.
    pub history: History,
    /// For each snapshot of `history`, the snapshot of `ha` with the same stroke chain, whose
    /// canvas it holds (the very same structure).
    pub shared: Vec<Option<SnapshotId>>,
}

impl Grafted {
    /// Whether the two histories share a root (the same blank canvas), so that every snapshot
    /// of the graft descends from structure of `ha`.
    pub fn related(&self) -> bool {
        self.shared.first().is_some_and(Option::is_some)
    }
}

/// Rebuilds `hb` on `ha`'s structure: a snapshot whose stroke chain from the root
/// ([`chain_hashes`]) also occurs in `ha` takes `ha`'s canvas for it (the same persistent maps,
/// not a copy); a later one is its stroke painted again on its rebuilt parent (painting is
/// deterministic, so it equals `hb`'s own), which shares with the parent all the stroke left
/// alone. Then [`diff`] of a snapshot of `ha` and one of the graft walks only what differs
/// since their last shared snapshot, as within one history. Histories without a shared root
/// are returned as they are. `progress(done, total)` counts the snapshots rebuilt.
pub fn graft(ha: &History, hb: &History, mut progress: impl FnMut(usize, usize)) -> Grafted {
    let shared = shared_snapshots(ha, hb);
    let Some(root) = shared[0] else {
        return Grafted {
            history: hb.clone(),
            shared,
        };
    };
    let canvas_of = |id: SnapshotId| ha.canvas(id).expect("a shared id is in ha").clone();
    let mut history = History::new(canvas_of(root));
    let total = hb.len();
    for (id, node) in hb.timeline().skip(1) {
        let parent = node.parent.expect("only the root has no parent");
        history
            .jump(parent)
            .expect("parents come before their children");
        let canvas = match (shared[id as usize], node.stroke.as_deref()) {
            (Some(ia), _) => canvas_of(ia),
            // Painted before, so it paints again; should it not, `hb`'s own canvas is right.
            (None, Some(stroke)) => history
                .current()
                .paint(stroke)
                .unwrap_or_else(|_| node.canvas.clone()),
            (None, None) => node.canvas.clone(),
        };
        history.push(canvas, node.stroke.clone());
        progress(id as usize + 1, total);
    }
    history
        .jump(hb.current_id())
        .expect("the current snapshot exists");
    Grafted { history, shared }
}

/// How far apart two colours must be to count as a change: more than 1/255 in a premultiplied
/// channel. Simplification moves the picture by less than half of that.
const CHANGE: f64 = 1.0 / 255.0;

/// Where the picture of `b` differs from that of `a`, as triangles with `b`'s colours: what a
/// stroke changed, not a bounding box, and not the mesh that was merely redone around it.
///
/// The triangles of `b` that `a` holds too, under the same id with the same corners and
/// colours, are left out at once, from the triangle trie's structural diff: snapshots of one
/// history share their unchanged triangles, so this costs what differs, not the canvas. The rest
/// of `b` and the rest of `a` then cover the same part of the canvas, so each remaining triangle
/// of `b` is cut by the remaining triangles of `a` it overlaps. On each piece both colour fields
/// are linear (in premultiplied space), so they differ by more than 1/255 in a channel
/// somewhere on the piece exactly when they do at one of its corners: the comparison is exact,
/// with no sampling to miss a thin line. A triangle of `b` that differs on every piece (or
/// reaches past `a`'s canvas) is returned whole; one that differs on some pieces only, for
/// example a large triangle of paper in `b` across which `a` has a stroke, is returned as
/// those pieces; one that differs nowhere, such as background that simplification re-meshed
/// around a stroke (under new ids), is left out.
pub fn changed_triangles(a: &Canvas, b: &Canvas) -> Vec<RenderTri> {
    let (mut replaced, mut rewritten) = (Vec::new(), Vec::new());
    a.triangulation().each_changed(
        &b.triangulation(),
        |t| replaced.extend(Field::new(&t)),
        |t| rewritten.push(t),
    );
    if rewritten.is_empty() {
        return Vec::new();
    }
    let tree = BoxTree::new(&replaced);
    let mut out = Vec::new();
    let mut near = Vec::new();
    for t in &rewritten {
        let Some(f) = Field::new(t) else { continue };
        near.clear();
        tree.overlapping(&f.bounds, &mut near);
        changed_parts(t, &f, near.iter().map(|&i| &replaced[i]), &mut out);
    }
    out
}

/// Appends to `out` where triangle `t` of `b` (its field `f`) differs from the triangles `near`
/// of `a`: `t` itself, its changed pieces, or nothing.
fn changed_parts<'a>(
    t: &RenderTri,
    f: &Field,
    near: impl Iterator<Item = &'a Field>,
    out: &mut Vec<RenderTri>,
) {
    let mut covered = 0.0;
    let mut pieces: Vec<Vec<DVec2>> = Vec::new();
    let mut every = true;
    let meets =
        |s: &Field| s.bounds[0].cmple(f.bounds[1]).all() && f.bounds[0].cmple(s.bounds[1]).all();
    for s in near.filter(|s| meets(s)) {
        let piece = clip(&f.p, s);
        let area = polygon_area(&piece);
        // Triangles that only touch along an edge or at a corner share no picture.
        if area <= 1e-9 * f.area.min(s.area) {
            continue;
        }
        covered += area;
        if piece.iter().any(|&x| differs(f.at(x), s.at(x))) {
            pieces.push(piece);
        } else {
            every = false;
        }
    }
    // Changed all over, or partly off `a`'s canvas (another painting, of another size).
    if every || covered < (1.0 - 1e-6) * f.area {
        out.push(*t);
        return;
    }
    for piece in pieces {
        let colour = |x: DVec2| Rgba::from_premultiplied(f.at(x).map(|v| v as f32));
        for w in piece[1..].windows(2) {
            let p = [piece[0], w[0], w[1]];
            if polygon_area(&p) > 0.0 {
                out.push(RenderTri {
                    p,
                    c: p.map(colour),
                });
            }
        }
    }
}

/// Whether two premultiplied colours differ by more than [`CHANGE`] in some channel.
fn differs(x: [f64; 4], y: [f64; 4]) -> bool {
    x.iter().zip(&y).any(|(a, b)| (a - b).abs() > CHANGE)
}

/// A triangle of one snapshot with its colour as the linear function of position it is in
/// premultiplied space.
struct Field {
    p: [DVec2; 3],
    colour: frame::Field,
    /// Whether the corners run counter-clockwise.
    ccw: bool,
    area: f64,
    bounds: [DVec2; 2],
}

impl Field {
    /// `None` for a triangle without area, which shows nothing.
    fn new(t: &RenderTri) -> Option<Field> {
        let colour = frame::Field::of_triangle(t.p, t.c.map(|c| c.premultiplied().map(f64::from)))?;
        let det = (t.p[1] - t.p[0]).perp_dot(t.p[2] - t.p[0]);
        Some(Field {
            p: t.p,
            colour,
            ccw: det > 0.0,
            area: det.abs() / 2.0,
            bounds: [
                t.p[0].min(t.p[1]).min(t.p[2]),
                t.p[0].max(t.p[1]).max(t.p[2]),
            ],
        })
    }

    /// The premultiplied colour at `x` (extended linearly past the triangle).
    fn at(&self, x: DVec2) -> [f64; 4] {
        self.colour.at(x)
    }
}

/// The part of triangle `t` inside triangle `s`: `t` clipped by the half-plane inside each of
/// `s`'s edges.
fn clip(t: &[DVec2; 3], s: &Field) -> Vec<DVec2> {
    let mut poly: Vec<DVec2> = t.to_vec();
    for k in 0..3 {
        let (e0, e1) = (s.p[k], s.p[(k + 1) % 3]);
        // Inside lies to the left of a counter-clockwise edge: `n . x <= n . e0`.
        let n = if s.ccw {
            -(e1 - e0).perp()
        } else {
            (e1 - e0).perp()
        };
        poly = frame::clip(&poly, n, n.dot(e0));
        if poly.len() < 3 {
            return Vec::new();
        }
    }
    poly
}

/// The unsigned area of a polygon.
fn polygon_area(poly: &[DVec2]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| poly[i].perp_dot(poly[(i + 1) % n]))
        .sum::<f64>()
        .abs()
        / 2.0
}

/// A bounding-box hierarchy over triangles, split at the median along the longer side, so
/// that it adapts to triangles of every scale (a stroke at zoom 10^9 beside one at zoom 1).
struct BoxTree {
    /// `(bounds, first, count)`: a leaf holds `order[first..first + count]`; an inner node
    /// (`count == 0`) has its children at `first` and `first + 1`.
    nodes: Vec<([DVec2; 2], usize, usize)>,
    order: Vec<usize>,
}

impl BoxTree {
    const LEAF: usize = 8;

    fn new(fields: &[Field]) -> BoxTree {
        let mut tree = BoxTree {
            nodes: Vec::new(),
            order: (0..fields.len()).collect(),
        };
        if !fields.is_empty() {
            tree.nodes.push(([DVec2::ZERO; 2], 0, 0));
            tree.build(fields, 0, 0, fields.len());
        }
        tree
    }

    fn build(&mut self, fields: &[Field], node: usize, lo: usize, hi: usize) {
        let items = &mut self.order[lo..hi];
        let bounds = items
            .iter()
            .fold([DVec2::INFINITY, DVec2::NEG_INFINITY], |[a, b], &i| {
                [a.min(fields[i].bounds[0]), b.max(fields[i].bounds[1])]
            });
        if items.len() <= Self::LEAF {
            self.nodes[node] = (bounds, lo, items.len());
            return;
        }
        let extent = bounds[1] - bounds[0];
        let axis = usize::from(extent.y > extent.x);
        let centre = |i: usize| (fields[i].bounds[0] + fields[i].bounds[1])[axis];
        let mid = items.len() / 2;
        items.select_nth_unstable_by(mid, |&i, &j| centre(i).total_cmp(&centre(j)));
        let child = self.nodes.len();
        self.nodes[node] = (bounds, child, 0);
        self.nodes.push(([DVec2::ZERO; 2], 0, 0));
        self.nodes.push(([DVec2::ZERO; 2], 0, 0));
        self.build(fields, child, lo, lo + mid);
        self.build(fields, child + 1, lo + mid, hi);
    }

    /// Appends to `out` every triangle whose bounds meet `b`.
    fn overlapping(&self, b: &[DVec2; 2], out: &mut Vec<usize>) {
        if self.nodes.is_empty() {
            return;
        }
        let meets = |n: &[DVec2; 2]| n[0].cmple(b[1]).all() && b[0].cmple(n[1]).all();
        let mut stack = vec![0];
        while let Some(n) = stack.pop() {
            let (bounds, first, count) = self.nodes[n];
            if !meets(&bounds) {
                continue;
            }
            if count == 0 {
                stack.extend([first, first + 1]);
            } else {
                out.extend(self.order[first..first + count].iter().copied());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stroke::{Brush, BrushKind, Sample, Stroke, View};

    /// A triangle's exact corners and colours, as bits.
    fn key(t: &RenderTri) -> [u64; 12] {
        let mut k = [0u64; 12];
        for i in 0..3 {
            k[2 * i] = t.p[i].x.to_bits();
            k[2 * i + 1] = t.p[i].y.to_bits();
            let c = t.c[i].0;
            k[6 + 2 * i] = ((c[0].to_bits() as u64) << 32) | c[1].to_bits() as u64;
            k[7 + 2 * i] = ((c[2].to_bits() as u64) << 32) | c[3].to_bits() as u64;
        }
        k
    }

    #[test]
    fn changed_triangles_are_only_where_the_stroke_went() {
        let a = Canvas::blank(100.0, 100.0, Rgba::WHITE).unwrap();
        let stroke = Stroke {
            brush: Brush {
                kind: BrushKind::Hard,
                radius: 4.0,
                color: Rgba::BLACK,
            },
            view: View {
                center: DVec2::new(50.0, 50.0),
                zoom: 1.0,
                width: 100,
                height: 100,
            },
            samples: vec![Sample::new(20.0, 20.0), Sample::new(30.0, 20.0)],
        };
        let b = a.paint(&stroke).unwrap();
        let c = b
            .paint(&Stroke {
                samples: vec![Sample::new(80.0, 80.0)],
                ..stroke.clone()
            })
            .unwrap();
        assert!(changed_triangles(&b, &b).is_empty());
        let changed = changed_triangles(&b, &c);
        assert!(!changed.is_empty());
        assert!(changed.len() < c.triangulation().num_triangles());
        // The second dab's centre lies in a changed triangle; the middle of the first stroke,
        // which the second does not reach, in none.
        assert!(changed.iter().any(|t| contains(t, DVec2::new(80.0, 80.0))));
        assert!(!changed.iter().any(|t| contains(t, DVec2::new(24.0, 20.0))));
        let black = changed
            .iter()
            .filter(|t| t.c.iter().all(|c| *c == Rgba::BLACK))
            .count();
        assert!(black > 0);
    }

    fn contains(t: &RenderTri, p: DVec2) -> bool {
        let side = |a: DVec2, b: DVec2| (b - a).perp_dot(p - a);
        let s = [
            side(t.p[0], t.p[1]),
            side(t.p[1], t.p[2]),
            side(t.p[2], t.p[0]),
        ];
        s.iter().all(|&v| v >= 0.0) || s.iter().all(|&v| v <= 0.0)
    }

    /// Points inside `t`: its centroid and its corners pulled towards it.
    fn sample_points(t: &RenderTri) -> Vec<DVec2> {
        let c = (t.p[0] + t.p[1] + t.p[2]) / 3.0;
        let mut v = vec![c];
        for f in [0.5, 0.9] {
            v.extend(t.p.iter().map(|&p| c + (p - c) * f));
        }
        v
    }

    /// Whether the pictures of `a` and `b` differ by more than 1/255 at one of `t`'s sample
    /// points (the eyedropper's query in both).
    fn changes_somewhere(a: &Canvas, b: &Canvas, t: &RenderTri) -> bool {
        sample_points(t).into_iter().any(|p| {
            let (x, y) = (a.color_at(p).unwrap(), b.color_at(p).unwrap());
            x.max_diff_255(y) > 1.0
        })
    }

    /// A canvas with soft and hard paint on it, painted with simplification on (the default).
    fn painted() -> Canvas {
        let mut c = Canvas::blank(200.0, 200.0, Rgba::WHITE).unwrap();
        assert!(c.simplifies());
        let soft = Stroke::soft(60.0, 0.2, Rgba::new(0.2, 0.5, 0.9, 1.0))
            .through([(20.0, 150.0), (180.0, 40.0)]);
        c = c.paint(&soft).unwrap();
        for (i, y) in [40.0, 90.0, 140.0].into_iter().enumerate() {
            let colour = Rgba::new(0.9, 0.3 * i as f32, 0.1, 1.0);
            c = c
                .paint(&Stroke::hard(4.0, colour).through([(30.0, y), (170.0, y + 10.0)]))
                .unwrap();
        }
        c
    }

    #[test]
    fn changed_triangles_skip_the_background_simplification_only_remeshed() {
        let a = painted();
        let path = [(40.0, 60.0), (100.0, 120.0), (160.0, 70.0)];
        let b = a
            .paint(&Stroke::hard(5.0, Rgba::new(0.1, 0.8, 0.2, 1.0)).through(path))
            .unwrap();
        // The mesh was redone where the picture did not change: triangles of `b` that `a`
        // lacks exactly, with the same colours at every sample point.
        let in_a: std::collections::HashSet<[u64; 12]> =
            a.triangulation().triangles().iter().map(key).collect();
        let remeshed = b
            .triangulation()
            .triangles()
            .iter()
            .filter(|t| !in_a.contains(&key(t)) && !changes_somewhere(&a, &b, t))
            .count();
        assert!(remeshed > 0, "the stroke re-meshed nothing it left alone");

        let changed = changed_triangles(&a, &b);
        for t in &changed {
            assert!(changes_somewhere(&a, &b, t), "{t:?} is marked, unchanged");
        }
        // The stroke itself is marked all along its centre line.
        for w in path.windows(2) {
            let (p, q) = (DVec2::from(w[0]), DVec2::from(w[1]));
            for i in 0..=20 {
                let x = p.lerp(q, f64::from(i) / 20.0);
                assert!(changed.iter().any(|t| contains(t, x)), "{x} is not marked");
            }
        }
        assert!(changed_triangles(&b, &b).is_empty());
    }

    #[test]
    fn a_triangle_across_a_change_is_marked_only_where_the_picture_changed() {
        // `b` lacks a thin line that `a` has: `b`'s large triangles of paper cross it.
        let b = Canvas::blank(100.0, 100.0, Rgba::WHITE).unwrap();
        let a = b
            .paint(&Stroke::hard(1.5, Rgba::BLACK).through([(20.0, 50.0), (80.0, 52.0)]))
            .unwrap();
        let changed = changed_triangles(&a, &b);
        for t in &changed {
            assert!(changes_somewhere(&a, &b, t), "{t:?} is marked, unchanged");
            assert!(t.c.iter().all(|&c| c == Rgba::WHITE), "b's colours: {t:?}");
        }
        for x in [20.0, 35.0, 50.0, 65.0, 80.0] {
            let p = DVec2::new(x, 50.0 + 2.0 * (x - 20.0) / 60.0);
            assert!(changed.iter().any(|t| contains(t, p)), "{p} is not marked");
        }
        for p in [
            DVec2::new(50.0, 20.0),
            DVec2::new(80.0, 80.0),
            DVec2::new(5.0, 50.0),
        ] {
            assert!(!changed.iter().any(|t| contains(t, p)), "{p} is marked");
        }
        let area: f64 = changed
            .iter()
            .map(|t| (t.p[1] - t.p[0]).perp_dot(t.p[2] - t.p[0]).abs() / 2.0)
            .sum();
        assert!(
            area < 400.0,
            "marked {area} square units for a line of about 180"
        );
        // The other way round, the line's own triangles are marked whole.
        let back = changed_triangles(&b, &a);
        assert!(
            back.iter()
                .all(|t| a.triangulation().triangles().contains(t))
        );
        assert!(back.iter().any(|t| t.c.iter().all(|&c| c == Rgba::BLACK)));
    }

    #[test]
    fn a_canvas_of_another_size_is_changed_where_the_other_does_not_reach() {
        let a = Canvas::blank(50.0, 100.0, Rgba::WHITE).unwrap();
        let b = Canvas::blank(100.0, 100.0, Rgba::WHITE).unwrap();
        let changed = changed_triangles(&a, &b);
        assert!(changed.iter().any(|t| contains(t, DVec2::new(90.0, 50.0))));
    }

    fn line(y: f64, color: Rgba) -> Stroke {
        Stroke::hard(3.0, color).through([(10.0, y), (90.0, y)])
    }

    /// Two files that continue one history: `a` paints 1, 2, 3; `b` is `a` after 2, with 4.
    fn two_files() -> (History, History) {
        let blank = Canvas::blank(100.0, 100.0, Rgba::WHITE).unwrap();
        let mut a = History::new(blank);
        for (i, y) in [20.0, 40.0, 60.0].into_iter().enumerate() {
            a.paint(line(y, Rgba::new(0.1 * i as f32, 0.2, 0.7, 1.0)))
                .unwrap();
        }
        let mut b = a.clone();
        b.jump(2).unwrap();
        b.paint(line(80.0, Rgba::new(0.9, 0.1, 0.1, 1.0))).unwrap();
        // Through a file, as the editor loads it: nothing is shared in memory any more.
        let bytes = crate::io::v2::encode(&b);
        let b = crate::io::decode(std::path::Path::new("b.tri"), &bytes, |_, _| {}).unwrap();
        assert!(
            !b.canvas(2)
                .unwrap()
                .points()
                .ptr_eq(a.canvas(2).unwrap().points())
        );
        (a, b)
    }

    #[test]
    fn a_graft_shares_the_common_snapshots_and_repaints_the_rest() {
        let (a, b) = two_files();
        let g = graft(&a, &b, |_, _| {});
        assert!(g.related());
        assert_eq!(g.shared, vec![Some(0), Some(1), Some(2), Some(3), None]);
        assert_eq!(g.history.len(), b.len());
        assert_eq!(g.history.current_id(), 4);
        for (id, node) in b.timeline() {
            let n = g.history.node(id).unwrap();
            assert_eq!(n.parent, node.parent);
            assert_eq!(n.stroke, node.stroke);
            assert!(n.canvas == node.canvas, "snapshot {id} differs");
        }
        // The shared snapshot is `a`'s own structure; the repainted one shares with it all
        // the stroke did not touch.
        let (sa, sb) = (a.canvas(2).unwrap(), g.history.canvas(2).unwrap());
        assert!(sa.points().ptr_eq(sb.points()) && sa.edges().ptr_eq(sb.edges()));
        let (a3, b4) = (a.canvas(3).unwrap(), g.history.canvas(4).unwrap());
        let d = diff(a3, b4);
        assert_eq!(d, naive_diff(a3, b4));
        assert!(!d.is_empty());
        assert_eq!(d.apply(a3).unwrap(), *b4);
        // Only the two lines that differ changed: the ones at y 20 and 40 are left alone.
        let changed = changed_triangles(a3, b4);
        let near = |y: f64| {
            changed
                .iter()
                .any(|t| t.p.iter().all(|p| (p.y - y).abs() < 4.0))
        };
        assert!(near(80.0) && !near(20.0) && !near(40.0));
    }

    #[test]
    fn unrelated_histories_are_not_grafted() {
        let (a, _) = two_files();
        let mut other = History::new(Canvas::blank(100.0, 100.0, Rgba::BLACK).unwrap());
        other.paint(line(20.0, Rgba::WHITE)).unwrap();
        let g = graft(&a, &other, |_, _| {});
        assert!(!g.related());
        assert_eq!(g.shared, vec![None, None]);
        assert!(g.history.current() == other.current());
    }
}
