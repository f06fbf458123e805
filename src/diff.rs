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

/// The triangles of `b` that `a` does not have (corners and colours compared exactly): what a
/// stroke rewrote, not a bounding box. Snapshots of one history share their unchanged
/// triangles exactly, so this marks only the changed areas however far apart they are.
pub fn changed_triangles(a: &Canvas, b: &Canvas) -> Vec<RenderTri> {
    let old: std::collections::HashSet<[u64; 12]> =
        a.triangulation().triangles().iter().map(key).collect();
    b.triangulation()
        .triangles()
        .iter()
        .filter(|t| !old.contains(&key(t)))
        .copied()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::color::Rgba;
    use crate::stroke::{Brush, BrushKind, Sample, Stroke, View};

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
        let contains = |t: &RenderTri, p: DVec2| {
            let side = |a: DVec2, b: DVec2| (b - a).perp_dot(p - a);
            let s = [
                side(t.p[0], t.p[1]),
                side(t.p[1], t.p[2]),
                side(t.p[2], t.p[0]),
            ];
            s.iter().all(|&v| v >= 0.0) || s.iter().all(|&v| v <= 0.0)
        };
        assert!(changed.iter().any(|t| contains(t, DVec2::new(80.0, 80.0))));
        assert!(!changed.iter().any(|t| contains(t, DVec2::new(24.0, 20.0))));
        let black = changed
            .iter()
            .filter(|t| t.c.iter().all(|c| *c == Rgba::BLACK))
            .count();
        assert!(black > 0);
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
