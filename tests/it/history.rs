//! The history tree (undo, redo, jump, branches) against a plain reference model, with seeded
//! random operation sequences in the style of zed's sum_tree tests: `SEED` and `OPERATIONS`
//! environment variables choose the run.

use crate::common::*;
use glam::DVec2;
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::history::History;
use tripaint::render::cpu::{RenderOptions, render};
use tripaint::stroke::{BrushKind, Stroke, View};

fn random_stroke(rng: &mut Rng) -> Stroke {
    let c = (rng.range(50.0, 950.0), rng.range(50.0, 950.0));
    let pts: Vec<(f64, f64)> = (0..1 + rng.next_u64() % 6)
        .map(|_| (c.0 + rng.range(-60.0, 60.0), c.1 + rng.range(-60.0, 60.0)))
        .collect();
    let color = Rgba::new(
        rng.range(0.0, 1.0) as f32,
        rng.range(0.0, 1.0) as f32,
        rng.range(0.0, 1.0) as f32,
        rng.range(0.3, 1.0) as f32,
    );
    let kind = if rng.next_u64().is_multiple_of(2) {
        BrushKind::Hard
    } else {
        BrushKind::Soft {
            hardness: rng.range(0.0, 0.9),
        }
    };
    stroke(kind, rng.range(3.0, 25.0), color, &pts)
}

/// The reference: every snapshot is the replay of its stroke path from the blank canvas.
struct Model {
    parent: Vec<Option<usize>>,
    stroke: Vec<Option<Stroke>>,
    redo: Vec<Option<usize>>,
    current: usize,
}

impl Model {
    fn replay(&self, mut id: usize) -> Canvas {
        let mut path = Vec::new();
        while let Some(p) = self.parent[id] {
            path.push(id);
            id = p;
        }
        let mut c = blank();
        for id in path.into_iter().rev() {
            c = c.paint(self.stroke[id].as_ref().unwrap()).unwrap();
        }
        c
    }
}

#[test]
fn random_histories_match_a_replayed_reference() {
    let seed = env("SEED", 0x7A1B);
    let ops = env("OPERATIONS", 160);
    let mut rng = Rng::new(seed | 1);
    let mut h = History::new(blank());
    let mut m = Model {
        parent: vec![None],
        stroke: vec![None],
        redo: vec![None],
        current: 0,
    };
    for op in 0..ops {
        match rng.next_u64() % 6 {
            0 | 1 => {
                let s = random_stroke(&mut rng);
                let id = h.paint(s.clone()).unwrap();
                m.parent.push(Some(m.current));
                m.stroke.push(Some(s));
                m.redo.push(None);
                m.redo[m.current] = Some(id as usize);
                m.current = id as usize;
            }
            2 => {
                let expected = m.parent[m.current].is_some();
                assert_eq!(h.undo(), expected, "seed {seed} op {op}: undo");
                if let Some(p) = m.parent[m.current] {
                    m.redo[p] = Some(m.current);
                    m.current = p;
                }
            }
            3 => {
                let expected = m.redo[m.current].is_some();
                assert_eq!(h.redo(), expected, "seed {seed} op {op}: redo");
                if let Some(c) = m.redo[m.current] {
                    m.current = c;
                }
            }
            _ => {
                let id = rng.next_u64() % m.parent.len() as u64;
                h.jump(id).unwrap();
                if let Some(p) = m.parent[id as usize] {
                    m.redo[p] = Some(id as usize);
                }
                m.current = id as usize;
            }
        }
        assert_eq!(h.current_id() as usize, m.current, "seed {seed} op {op}");
        assert_eq!(h.len(), m.parent.len());
        if op % 16 == 0 {
            let replayed = m.replay(m.current);
            assert_eq!(
                *h.current(),
                replayed,
                "seed {seed} op {op}: snapshot differs from its replay"
            );
            h.current().check().unwrap();
        }
    }
    // Nothing is ever lost: every snapshot still equals its replay.
    for id in 0..h.len() {
        assert_eq!(*h.canvas(id as u64).unwrap(), m.replay(id), "snapshot {id}");
        assert_eq!(
            h.node(id as u64).unwrap().parent,
            m.parent[id].map(|p| p as u64)
        );
    }
    assert!(h.branches().len() > 1, "the random run made branches");
}

#[test]
fn undo_restores_the_earlier_snapshot_point_for_point() {
    let mut h = History::new(blank());
    h.paint(hard(20.0, RED, &[(300.0, 300.0), (600.0, 400.0)]))
        .unwrap();
    let before = h.current().clone();
    h.paint(soft(40.0, 0.3, BLUE, &[(400.0, 200.0), (450.0, 600.0)]))
        .unwrap();
    assert_ne!(*h.current(), before);
    assert!(h.undo());
    assert_eq!(*h.current(), before);
    assert_eq!(h.current().points(), before.points());
    assert_eq!(h.current().edges(), before.edges());
    assert_eq!(h.current().arcs(), before.arcs());
    // Painting now starts a branch; the undone snapshot is still there.
    h.paint(hard(5.0, BLUE, &[(100.0, 100.0)])).unwrap();
    assert_eq!(h.len(), 4);
    assert_eq!(h.branches(), vec![2, 3]);
    h.jump(2).unwrap();
    assert_eq!(h.current().color_at(DVec2::new(425.0, 400.0)), Some(BLUE));
    // Redo follows the most recently visited child.
    h.undo();
    h.redo();
    assert_eq!(h.current_id(), 2);
}

#[test]
fn local_retriangulation_renders_like_a_full_one() {
    let mut rng = Rng::new(99);
    // Simplification leaves a triangulation that is deliberately not Delaunay, which a full
    // retriangulation of the same points would not find: this compares compositing alone.
    let mut c = blank().with_simplification(false);
    for _ in 0..40 {
        c = c.paint(&random_stroke(&mut rng)).unwrap();
    }
    c.check().unwrap();
    let full = Canvas::from_parts_by_id(
        c.size(),
        c.background(),
        c.points().iter().map(|(id, &p)| (id, p)).collect(),
        c.edges().iter().collect(),
        c.arcs().iter().map(|(id, a)| (id, a.clone())).collect(),
        c.next_point(),
    )
    .unwrap();
    assert_eq!(full, c);
    let view = View {
        center: DVec2::new(500.0, 500.0),
        zoom: 0.4,
        width: 400,
        height: 400,
    };
    let opts = RenderOptions::default();
    let a = render(c.triangulation().triangles(), &view, &opts);
    let b = render(full.triangulation().triangles(), &view, &opts);
    let mut diffs: Vec<u8> = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| (0..4).map(|i| p[i].abs_diff(q[i])).max().unwrap())
        .collect();
    diffs.sort_unstable();
    // The two triangulations differ only where soft gradients are split differently.
    let p999 = diffs[diffs.len() * 999 / 1000];
    assert!(p999 <= 3, "99.9th percentile difference {p999}/255");
    assert!(
        *diffs.last().unwrap() <= 16,
        "max difference {}/255",
        diffs.last().unwrap()
    );
}
