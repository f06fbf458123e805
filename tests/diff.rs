//! Structural diffs between snapshots: agree with a naive full comparison, apply exactly, and
//! name the strokes in between (seeded random histories with branches).

mod common;

use common::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use std::collections::BTreeSet;
use tripaint::diff::{common_snapshot, diff, merge_boxes, naive_diff, stroke_path};

use glam::DVec2;
use tripaint::canvas::PointId;
use tripaint::history::History;
use tripaint::stroke::{BrushKind, Stroke};

fn op_strategy() -> impl Strategy<Value = (u8, (f64, f64), (f64, f64), f64, bool, u64)> {
    (
        0u8..4,
        (50.0f64..950.0, 50.0f64..950.0),
        (-80.0f64..80.0, -80.0f64..80.0),
        3.0f64..25.0,
        any::<bool>(),
        any::<u64>(),
    )
}

fn to_stroke(c: (f64, f64), d: (f64, f64), r: f64, is_soft: bool) -> Stroke {
    let kind = if is_soft {
        BrushKind::Soft { hardness: 0.4 }
    } else {
        BrushKind::Hard
    };
    let color = tripaint::color::Rgba::new((c.0 / 1000.0) as f32, 0.3, (c.1 / 1000.0) as f32, 0.8);
    stroke(kind, r, color, &[c, (c.0 + d.0, c.1 + d.1)])
}

proptest! {
    #![proptest_config(Config { cases: 12, rng_seed: RngSeed::Fixed(0xD1FF), failure_persistence: None, ..Config::default() })]

    #[test]
    fn diff_matches_naive_and_applies_exactly(ops in prop::collection::vec(op_strategy(), 4..24)) {
        let mut h = History::new(blank());
        for (kind, c, d, r, soft, pick) in ops {
            match kind {
                0 | 1 => { h.paint(to_stroke(c, d, r, soft)).unwrap(); }
                2 => { h.undo(); }
                _ => { h.jump(pick % h.len() as u64).unwrap(); }
            }
        }
        let n = h.len() as u64;
        for (a, b) in [(0, n - 1), (n / 2, n - 1), (n - 1, n / 3), (h.current_id(), 0)] {
            let (ca, cb) = (h.canvas(a).unwrap(), h.canvas(b).unwrap());
            let fast = diff(ca, cb);
            prop_assert_eq!(&fast, &naive_diff(ca, cb));
            prop_assert_eq!(&fast.apply(ca).unwrap(), cb);
            prop_assert_eq!(fast.is_empty(), ca == cb);
            // The stroke path goes up from a to the common ancestor and down to b.
            let path = stroke_path(&h, a, b);
            let mut id = b;
            for &s in path.applied.iter().rev() {
                prop_assert_eq!(s, id);
                id = h.node(id).unwrap().parent.unwrap();
            }
            prop_assert_eq!(id, path.common_ancestor);
        }
    }
}

#[test]
fn adjacent_snapshots_differ_by_one_stroke() {
    let mut h = History::new(blank());
    h.paint(hard(10.0, RED, &[(200.0, 200.0), (300.0, 220.0)]))
        .unwrap();
    h.paint(hard(10.0, BLUE, &[(600.0, 600.0)])).unwrap();
    let d = diff(h.canvas(1).unwrap(), h.canvas(2).unwrap());
    assert!(!d.points_added.is_empty());
    assert!(d.points_removed.is_empty());
    let regions = d.regions(h.canvas(1).unwrap(), h.canvas(2).unwrap(), 5.0);
    assert_eq!(regions.len(), 1, "{regions:?}");
    let [x0, y0, x1, y1] = regions[0];
    assert!(
        x0 > 580.0 && y0 > 580.0 && x1 < 620.0 && y1 < 620.0 && x1 - x0 > 20.0,
        "{regions:?}"
    );
    let path = stroke_path(&h, 1, 2);
    assert_eq!(
        (
            path.common_ancestor,
            path.undone.clone(),
            path.applied.clone()
        ),
        (1, vec![], vec![2])
    );
    assert_eq!(stroke_path(&h, 2, 0).undone, vec![2, 1]);
}

#[test]
fn a_continued_history_shares_its_snapshots() {
    let mut a = History::new(blank());
    a.paint(hard(10.0, RED, &[(200.0, 200.0)])).unwrap();
    a.paint(hard(10.0, BLUE, &[(300.0, 300.0)])).unwrap();
    let mut b = a.clone();
    b.undo();
    b.paint(hard(10.0, BLUE, &[(700.0, 300.0)])).unwrap();
    assert_eq!(common_snapshot(&a, &b, 3), Some((1, 1)));
    assert_eq!(common_snapshot(&a, &b, 2), Some((2, 2)));
    let other = History::new(tripaint::canvas::Canvas::blank(500.0, 500.0, RED).unwrap());
    assert_eq!(common_snapshot(&a, &other, 0), None);
}

#[test]
fn overlapping_boxes_merge() {
    let merged = merge_boxes(vec![
        [0.0, 0.0, 2.0, 2.0],
        [1.0, 1.0, 3.0, 3.0],
        [10.0, 10.0, 11.0, 11.0],
        [2.5, 2.5, 4.0, 4.0],
    ]);
    assert_eq!(merged, vec![[0.0, 0.0, 4.0, 4.0], [10.0, 10.0, 11.0, 11.0]]);
}

/// Sibling branches reuse point ids for different points: the diff reports those points as
/// removed and added (points never move), and what it reports as removed and added is exactly
/// the positions one snapshot has and the other lacks.
#[test]
fn sibling_branches_match_points_by_position() {
    let mut h = History::new(blank());
    h.paint(hard(10.0, RED, &[(200.0, 200.0)])).unwrap();
    h.paint(soft(12.0, 0.4, BLUE, &[(300.0, 300.0), (360.0, 320.0)]))
        .unwrap();
    h.undo();
    h.paint(hard(14.0, BLUE, &[(700.0, 300.0), (720.0, 380.0)]))
        .unwrap();
    let (a, b) = (h.canvas(2).unwrap(), h.canvas(3).unwrap());
    let d = diff(a, b);
    assert_eq!(d, naive_diff(a, b));
    assert_eq!(&d.apply(a).unwrap(), b);
    let key = |p: DVec2| (p.x.to_bits(), p.y.to_bits());
    let positions = |c: &tripaint::canvas::Canvas| -> BTreeSet<(u64, u64)> {
        c.points().values().map(|&p| key(p)).collect()
    };
    let (pa, pb) = (positions(a), positions(b));
    let removed: BTreeSet<(u64, u64)> = d
        .points_removed
        .iter()
        .map(|k| key(a.points()[k]))
        .collect();
    let added: BTreeSet<(u64, u64)> = d.points_added.iter().map(|&(_, p)| key(p)).collect();
    assert_eq!(removed, pa.difference(&pb).copied().collect());
    assert_eq!(added, pb.difference(&pa).copied().collect());
    assert_eq!(d.counts().points_removed, d.points_removed.len());
    // Ids really were reused, or this test would not test anything.
    let ids_a: BTreeSet<PointId> = d.points_removed.iter().copied().collect();
    assert!(d.points_added.iter().any(|(k, _)| ids_a.contains(k)));
}
