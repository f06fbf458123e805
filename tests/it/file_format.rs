//! The `.tri` file (format version 2 and the migration from 0 and 1): exact round trips of
//! random histories with branches, golden files of every version, and a mutation test that
//! flips, truncates and splices the bytes of saved files.
//!
//! `SEED` chooses the random histories and mutations; `MUTATIONS` sets how many byte-level
//! variants the mutation test tries (default 1200, plus the chunk-level ones).

use std::path::{Path, PathBuf};

use crate::common::*;
use glam::DVec2;
use tripaint::canvas::delta::SnapshotDelta;
use tripaint::canvas::{Canvas, ColorArcs, PointId, TriId};
use tripaint::color::Rgba;
use tripaint::history::History;
use tripaint::io::{self, container};
use tripaint::stroke::{BrushKind, Sample, Stroke, StrokeBuilder, View};

/// Hard or soft, opaque or translucent, at zoom 1, 10^3 or 10^9 (exactness at deep zoom).
fn random_stroke(rng: &mut Rng) -> Stroke {
    let zoom = [1.0, 1.0, 1.0, 1e3, 1e9][rng.below(5)];
    let center = DVec2::new(rng.range(100.0, 900.0), rng.range(100.0, 900.0));
    let samples: Vec<Sample> = (0..1 + rng.below(6))
        .map(|_| {
            Sample::with_pressure(
                center.x + rng.range(-80.0, 80.0) / zoom,
                center.y + rng.range(-80.0, 80.0) / zoom,
                rng.range(0.3, 1.0),
            )
        })
        .collect();
    let kind = rng.brush_kind(0.5);
    let color = rng.colour();
    StrokeBuilder::new(kind, rng.range(3.0, 30.0), color)
        .at(center, zoom)
        .samples(samples)
}

/// A history of `strokes` strokes with undos, redos and jumps in between, so it branches.
fn random_history(rng: &mut Rng, strokes: usize) -> History {
    let mut h = History::new(blank());
    let mut painted = 0;
    while painted < strokes {
        match rng.below(10) {
            0 => {
                for _ in 0..1 + rng.below(3) {
                    h.undo();
                }
            }
            1 => {
                h.redo();
            }
            2 => {
                let id = rng.below(h.len()) as u64;
                h.jump(id).unwrap();
            }
            _ => {
                h.paint(random_stroke(rng)).unwrap();
                painted += 1;
            }
        }
    }
    h
}

/// Every snapshot identical (triangle ids, adjacency and spatial index included), and the same
/// tree, strokes, redo children and current snapshot.
fn assert_same(a: &History, b: &History) {
    assert_eq!(a.len(), b.len(), "snapshot count");
    assert_eq!(a.current_id(), b.current_id(), "current snapshot");
    for ((id, x), (_, y)) in a.timeline().zip(b.timeline()) {
        assert_eq!(x.parent, y.parent, "snapshot {id} parent");
        assert_eq!(x.children, y.children, "snapshot {id} children");
        assert_eq!(x.redo_child, y.redo_child, "snapshot {id} redo child");
        assert_eq!(
            x.stroke.as_deref(),
            y.stroke.as_deref(),
            "snapshot {id} stroke"
        );
        assert!(x.canvas == y.canvas, "snapshot {id} model differs");
        assert!(
            x.canvas.identical(&y.canvas),
            "snapshot {id} triangulation differs"
        );
    }
}

fn check_all(h: &History) -> Result<(), String> {
    for (id, n) in h.timeline() {
        n.canvas
            .check()
            .map_err(|e| format!("snapshot {id}: {e}"))?;
    }
    Ok(())
}

#[test]
fn random_histories_round_trip_exactly() {
    let seed = env("SEED", 7);
    let dir = Scratch::new("file-format-round-trip");
    let mut branched = false;
    for case in 0..3 {
        let mut rng = Rng::new(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (case + 1));
        let h = random_history(&mut rng, 14);
        branched |= h.branches().len() > 1;
        let path = dir.path(&format!("case{case}.tri"));
        io::save(&h, &path).unwrap();
        let mut progress = Vec::new();
        let back = io::load(&path, |done, total| progress.push((done, total))).unwrap();
        assert_same(&h, &back);
        check_all(&back).unwrap();
        assert_eq!(progress.last(), Some(&(h.len(), h.len())));
        // Every painted snapshot is stored as a delta, and each applies as it is (loading never
        // needed its fallback of replaying the stroke).
        let bytes = std::fs::read(&path).unwrap();
        for (i, &(at, len)) in chunk_spans(&bytes)
            .iter()
            .enumerate()
            .filter(|&(i, _)| i >= 2)
        {
            let payload = &bytes[at + container::CHUNK_HEADER_BYTES..at + len];
            if payload.is_empty() {
                continue; // END
            }
            let (snap, _): (io::v3::SnapV3, usize) =
                bincode::serde::decode_from_slice(payload, bincode::config::standard()).unwrap();
            assert!(
                matches!(snap.body, io::v3::BodyV3::Delta(_)),
                "case {case}: chunk {i} is not a delta"
            );
        }
        for (id, n) in h.timeline().skip(1) {
            let parent = h.canvas(n.parent.unwrap()).unwrap();
            let applied = parent.apply_delta(&n.canvas.delta_from(parent).unwrap());
            assert!(
                applied
                    .unwrap_or_else(|e| panic!("case {case} snapshot {id}: {e}"))
                    .identical(&n.canvas)
            );
        }
        // Saving the loaded history again gives the same bytes.
        let again = dir.path("again.tri");
        io::save(&back, &again).unwrap();
        assert_eq!(
            std::fs::read(&path).unwrap(),
            std::fs::read(&again).unwrap()
        );
        // Painting goes on identically after a reload.
        let s = random_stroke(&mut rng);
        let (a, b) = (
            h.current().paint(&s).unwrap(),
            back.current().paint(&s).unwrap(),
        );
        assert!(
            a.identical(&b),
            "case {case}: a stroke after reloading paints differently"
        );
        // Editing after a load (an undo changes a redo child, painting adds a branch): the
        // next save reuses the encodings the load cached for the old snapshots and writes
        // exactly what encoding everything afresh writes.
        let mut edited = back.clone();
        edited.undo();
        edited.paint(random_stroke(&mut rng)).unwrap();
        let warm = io::v3::encode(&edited);
        let mut cold = edited.clone();
        cold.forget_encodings();
        assert!(
            warm == io::v3::encode(&cold),
            "case {case}: a warm save differs"
        );
        assert_same(&edited, &io::v3::decode(&path, &warm, |_, _| {}).unwrap());
    }
    assert!(branched, "seed {seed}: no history branched");
    let leftovers: Vec<_> = std::fs::read_dir(dir.dir())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(
        leftovers.is_empty(),
        "temporary files left behind: {leftovers:?}"
    );
}

#[test]
fn loaded_snapshots_share_structure_with_their_parents() {
    let mut rng = Rng::new(99);
    let h = random_history(&mut rng, 6);
    let back = io::decode(
        Path::new("x.tri"),
        &io::encode_version(&h, io::FORMAT_VERSION).unwrap(),
        |_, _| {},
    )
    .unwrap();
    for (id, n) in back.timeline().skip(1) {
        let parent = back.canvas(n.parent.unwrap()).unwrap();
        // Maps that the stroke did not change are the parent's very trees.
        let (a, b) = (parent.points(), n.canvas.points());
        assert!(a.len() < b.len() || a.ptr_eq(b), "snapshot {id}");
        if parent.edges() == n.canvas.edges() {
            assert!(
                parent.edges().ptr_eq(n.canvas.edges()) || parent.edges().is_empty(),
                "snapshot {id} edges copied"
            );
        }
    }
}

#[test]
fn snapshots_that_are_not_paintings_of_their_parent_round_trip() {
    // A root that is not blank, and a child of another size pushed by hand.
    let mut rng = Rng::new(5);
    let mut painted = blank();
    for _ in 0..3 {
        painted = painted.paint(&random_stroke(&mut rng)).unwrap();
    }
    let mut h = History::new(painted);
    h.paint(random_stroke(&mut rng)).unwrap();
    let other = Canvas::blank(300.0, 200.0, Rgba::new(0.1, 0.2, 0.3, 1.0)).unwrap();
    h.push(other, Some(std::sync::Arc::new(random_stroke(&mut rng))));
    h.paint(hard(5.0, RED, &[(100.0, 100.0), (150.0, 120.0)]))
        .unwrap();
    h.undo();
    let back = io::decode(
        Path::new("x.tri"),
        &io::encode_version(&h, io::FORMAT_VERSION).unwrap(),
        |_, _| {},
    )
    .unwrap();
    assert_same(&h, &back);
    check_all(&back).unwrap();
}

#[test]
fn versions_0_and_1_migrate_by_replaying() {
    let mut rng = Rng::new(11);
    let h = random_history(&mut rng, 8);
    for version in [0, 1] {
        let bytes = io::encode_version(&h, version).unwrap();
        assert_eq!(&bytes[8..12], &version.to_le_bytes());
        let back = io::decode(Path::new("old.tri"), &bytes, |_, _| {}).unwrap();
        assert_eq!(back.len(), h.len());
        assert_eq!(back.current_id(), h.current_id());
        for ((id, x), (_, y)) in h.timeline().zip(back.timeline()) {
            assert_eq!(x.parent, y.parent, "v{version} snapshot {id}");
            assert_eq!(
                x.stroke.as_deref(),
                y.stroke.as_deref(),
                "v{version} snapshot {id}"
            );
            assert!(
                x.canvas == y.canvas,
                "v{version} snapshot {id}: replay differs"
            );
        }
        // Converted: the next save writes the current version, which round trips exactly.
        let now = io::encode_version(&back, io::FORMAT_VERSION).unwrap();
        assert_same(
            &back,
            &io::decode(Path::new("new.tri"), &now, |_, _| {}).unwrap(),
        );
    }
}

#[test]
fn frozen_v0_stroke_encoding_matches_the_live_one() {
    // Version-0 files were written with the live `Stroke` serde layout; the frozen copy must read
    // them byte for byte.
    let mut rng = Rng::new(3);
    for _ in 0..20 {
        let s = random_stroke(&mut rng);
        let cfg = bincode::config::standard();
        let live = bincode::serde::encode_to_vec(&s, cfg).unwrap();
        let frozen = bincode::serde::encode_to_vec(io::v0::StrokeV0::from(&s), cfg).unwrap();
        assert_eq!(live, frozen);
    }
}

// ---------------------------------------------------------------------------------------------
// Golden files.

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

/// The history every golden file holds: a 400x300 canvas, hard and soft strokes, a deep-zoom
/// stroke, an undo and a branch, ending one step back from a tip (so redo matters).
fn golden_history() -> History {
    let mut h = History::new(Canvas::blank(400.0, 300.0, Rgba::new(0.95, 0.94, 0.9, 1.0)).unwrap());
    let window = View {
        width: 800,
        height: 600,
        ..View::DEFAULT
    };
    let s = |kind, radius, color, zoom: f64, pts: &[(f64, f64)]| {
        StrokeBuilder::new(kind, radius, color)
            .view(window)
            .at(DVec2::new(200.0, 150.0), zoom)
            .through(pts.iter().copied())
    };
    h.paint(s(
        BrushKind::Hard,
        12.0,
        RED,
        1.0,
        &[(50.0, 60.0), (150.0, 90.0), (250.0, 70.0)],
    ))
    .unwrap();
    h.paint(s(
        BrushKind::Soft { hardness: 0.3 },
        20.0,
        Rgba::new(0.1, 0.3, 0.9, 0.6),
        1.0,
        &[(80.0, 200.0), (300.0, 120.0)],
    ))
    .unwrap();
    h.paint(s(
        BrushKind::Hard,
        10.0,
        Rgba::new(0.2, 0.8, 0.2, 1.0),
        1e6,
        &[(200.0, 150.0), (200.000004, 150.000002)],
    ))
    .unwrap();
    h.undo();
    h.undo();
    h.paint(s(
        BrushKind::Soft { hardness: 0.0 },
        30.0,
        Rgba::new(1.0, 0.8, 0.0, 0.8),
        2.0,
        &[(320.0, 220.0), (330.0, 60.0)],
    ))
    .unwrap();
    h.paint(s(
        BrushKind::Hard,
        6.0,
        BLUE,
        1.0,
        &[(20.0, 20.0), (380.0, 280.0)],
    ))
    .unwrap();
    h.undo();
    h
}

/// Run once per new format version (then commit the file):
/// `cargo test --test it file_format::write_golden_files -- --ignored`. Existing files are never
/// overwritten: a released version's golden file must load forever.
#[test]
#[ignore]
fn write_golden_files() {
    let h = golden_history();
    std::fs::create_dir_all(golden_dir()).unwrap();
    for version in io::READABLE_VERSIONS {
        let path = golden_dir().join(format!("v{version}.tri"));
        if !path.exists() {
            std::fs::write(&path, io::encode_version(&h, version).unwrap()).unwrap();
        }
    }
}

/// (points, boundary edges, triangles) of each snapshot of the golden history, as stored in the
/// version-2 file (so fixed forever). Versions 0 and 1 store only strokes, so their snapshots
/// are whatever the current painting pipeline makes of them: their tree and strokes are fixed,
/// and every snapshot must pass its check.
const GOLDEN_V2_STATS: [(usize, usize, usize); 6] = [
    (8, 8, 6),
    (23, 23, 36),
    (114, 114, 218),
    (125, 125, 240),
    (90, 90, 170),
    (106, 112, 202),
];

/// The same for the version-3 file (written by a later pipeline, which refines soft falloffs
/// further and removes what opaque paint covers fully).
const GOLDEN_V3_STATS: [(usize, usize, usize); 6] = [
    (8, 8, 6),
    (23, 23, 36),
    (319, 319, 628),
    (330, 330, 650),
    (540, 341, 1070),
    (556, 363, 1102),
];

#[test]
fn golden_files_of_every_version_load() {
    let strokes: Vec<_> = golden_history()
        .timeline()
        .map(|(_, n)| n.stroke.as_deref().cloned())
        .collect();
    for version in io::READABLE_VERSIONS {
        let path = golden_dir().join(format!("v{version}.tri"));
        let h = io::load(&path, |_, _| {}).unwrap_or_else(|e| panic!("{e}"));
        let parents: Vec<_> = h.timeline().map(|(_, n)| n.parent).collect();
        assert_eq!(
            parents,
            [None, Some(0), Some(1), Some(2), Some(1), Some(4)],
            "v{version}"
        );
        assert_eq!(h.current_id(), 4, "v{version}");
        let loaded: Vec<_> = h
            .timeline()
            .map(|(_, n)| n.stroke.as_deref().cloned())
            .collect();
        assert_eq!(loaded, strokes, "v{version}");
        if version >= 2 {
            let stats = match version {
                2 => GOLDEN_V2_STATS,
                _ => GOLDEN_V3_STATS,
            };
            let found: Vec<_> = h
                .timeline()
                .map(|(_, n)| n.canvas.stats())
                .map(|st| (st.points, st.boundary_edges, st.triangles))
                .collect();
            assert_eq!(found, stats, "v{version}");
        }
        check_all(&h).unwrap_or_else(|e| panic!("v{version}: {e}"));
        if version >= 2 {
            // Redo children are recorded from version 2 on.
            assert_eq!(h.node(4).unwrap().redo_child, Some(5));
            assert_eq!(h.node(1).unwrap().redo_child, Some(4));
        }
        if version == io::FORMAT_VERSION {
            // Saved again, a file of the current version comes back byte for byte (the save
            // writes the snapshot bodies the load kept, behind freshly encoded headers).
            let bytes = std::fs::read(&path).unwrap();
            assert!(
                io::v3::encode(&h) == bytes,
                "v{version} saved again differs"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Damaged files.

/// The chunks of a version-2 file: (offset, total length with header).
fn chunk_spans(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut at = container::HEADER_BYTES;
    while at + container::CHUNK_HEADER_BYTES <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 4..at + 12].try_into().unwrap()) as usize;
        spans.push((at, container::CHUNK_HEADER_BYTES + len));
        at += container::CHUNK_HEADER_BYTES + len;
    }
    spans
}

/// A chunk with a correct checksum.
fn chunk(tag: [u8; 4], payload: &[u8]) -> Vec<u8> {
    let mut w = container::Writer::new(io::MAGIC, 2);
    w.chunk(tag, payload);
    let bytes = w.finish();
    bytes[container::HEADER_BYTES..bytes.len() - container::CHUNK_HEADER_BYTES].to_vec()
}

fn load_error(bytes: &[u8]) -> String {
    match io::decode(Path::new("damaged.tri"), bytes, |_, _| {}) {
        Ok(_) => panic!("loads"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn damage_is_a_one_line_error_naming_the_problem() {
    let h = golden_history();
    let bytes = io::encode_version(&h, io::FORMAT_VERSION).unwrap();
    let spans = chunk_spans(&bytes);
    let expect = |b: &[u8], want: &str| {
        let e = load_error(b);
        assert!(e.starts_with("damaged.tri: "), "{e}");
        assert!(e.contains(want), "{e:?} should say {want:?}");
        assert!(!e.contains('\n'), "{e}");
    };
    expect(b"", "not a tripaint file");
    expect(
        b"PNG\x0d\x0a\x1a\x0a\x00\x00\x00\x00\x00\x00",
        "not a tripaint file",
    );
    let mut v = bytes.clone();
    v[8..12].copy_from_slice(&9u32.to_le_bytes());
    expect(&v, "version 9 is not supported");
    expect(&bytes[..12], "ends after its header");
    expect(&bytes[..20], "ends inside the header of chunk 0");
    expect(&bytes[..bytes.len() - 1], "truncated");
    expect(&bytes[..spans[3].0], "without its END chunk");
    expect(
        &[&bytes[..], b"!"].concat(),
        "1 unexpected bytes after the END chunk",
    );
    let mut flipped = bytes.clone();
    flipped[spans[2].0 + 30] ^= 4;
    expect(
        &flipped,
        &format!("chunk 2 (SNAP) at byte {}: checksum mismatch", spans[2].0),
    );
    let mut tag = bytes.clone();
    tag[spans[1].0] ^= 1;
    expect(
        &tag,
        &format!("chunk 1 (RNAP) at byte {}: checksum mismatch", spans[1].0),
    );

    // Well-formed chunks in a wrong arrangement.
    let body = |order: &[usize]| {
        let mut b = bytes[..12].to_vec();
        for &i in order {
            let (at, len) = spans[i];
            b.extend_from_slice(&bytes[at..at + len]);
        }
        b
    };
    let n = spans.len();
    expect(
        &body(&[1, 0, 2, 3, 4, 5, 6, 7]),
        "comes before the HEAD chunk",
    );
    expect(
        &body(&[0, 1, 2, 4, 3, 5, 6, 7]),
        "holds snapshot 3, expected 2",
    );
    expect(
        &body(&[0, 1, 2, 3, 4, 5, 7]),
        "5 snapshots, the header announces 6",
    );
    expect(&body(&[0, 0, 1, 2, 3, 4, 5, 6, 7]), "a second HEAD chunk");
    assert_eq!(n, 8);
    // An unknown chunk is skipped.
    let mut extra = body(&[0, 1, 2]);
    extra.extend(chunk(*b"XTRA", b"later minor addition"));
    extra.extend(&body(&[3, 4, 5, 6, 7])[12..]);
    let back = io::decode(Path::new("x.tri"), &extra, |_, _| {}).unwrap();
    assert_same(&h, &back);

    // A snapshot whose parent comes after it, and a delta applied to the wrong parent.
    let snap = |id: u64, parent: Option<u64>, body: io::v3::BodyV3| {
        let s = io::v3::SnapV3 {
            id,
            parent,
            redo_child: None,
            stroke: h.node(1).unwrap().stroke.as_deref().map(Into::into),
            body,
        };
        chunk(
            container::SNAP,
            &bincode::serde::encode_to_vec(&s, bincode::config::standard()).unwrap(),
        )
    };
    let mut b = body(&[0, 1, 2]);
    b.extend(snap(2, Some(5), io::v3::BodyV3::Replay));
    b.extend(chunk(container::END, b""));
    expect(&b, "snapshot 2: parent 5 is missing");
    // A delta that does not fit its parent: the snapshot is rebuilt from its stroke instead.
    let mut lin = History::new(h.canvas(0).unwrap().clone());
    lin.paint(h.node(1).unwrap().stroke.as_deref().unwrap().clone())
        .unwrap();
    lin.paint(h.node(2).unwrap().stroke.as_deref().unwrap().clone())
        .unwrap();
    let lb = io::encode_version(&lin, io::FORMAT_VERSION).unwrap();
    let ls = chunk_spans(&lb);
    let wrong = io::v3::DeltaV3::of(
        &lin.canvas(1)
            .unwrap()
            .delta_from(lin.canvas(0).unwrap())
            .unwrap(),
    );
    let s2 = io::v3::SnapV3 {
        id: 2,
        parent: Some(1),
        redo_child: None,
        stroke: lin.node(2).unwrap().stroke.as_deref().map(Into::into),
        body: io::v3::BodyV3::Delta(wrong),
    };
    let mut b = lb[..ls[3].0].to_vec();
    b.extend(chunk(
        container::SNAP,
        &bincode::serde::encode_to_vec(&s2, bincode::config::standard()).unwrap(),
    ));
    b.extend_from_slice(&lb[ls[4].0..]);
    let back = io::decode(Path::new("x.tri"), &b, |_, _| {}).unwrap();
    assert_same(&lin, &back);
    check_all(&back).unwrap();
}

/// Flips, truncations and splices of saved files, plus well-formed chunks from other files put
/// in their place: each variant is an error or a document whose every snapshot passes its
/// check, never a panic.
#[test]
fn mutated_files_are_errors_or_valid_documents() {
    let seed = env("SEED", 1);
    let variants = env("MUTATIONS", 1200) as usize;
    let mut rng = Rng::new(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) | 1);
    let a = io::encode_version(&random_history(&mut rng, 6), io::FORMAT_VERSION).unwrap();
    let b = io::encode_version(&random_history(&mut rng, 6), io::FORMAT_VERSION).unwrap();
    let old = [
        io::encode_version(&golden_history(), 0).unwrap(),
        io::encode_version(&golden_history(), 1).unwrap(),
    ];
    let (sa, sb) = (chunk_spans(&a), chunk_spans(&b));
    let mut outcomes = [0usize; 2];
    let mut try_variant = |what: String, bytes: Vec<u8>| {
        let result =
            std::panic::catch_unwind(|| match io::decode(Path::new("m.tri"), &bytes, |_, _| {}) {
                Ok(h) => check_all(&h).map(|_| true),
                Err(e) => {
                    let msg = e.to_string();
                    assert!(msg.starts_with("m.tri: ") && !msg.contains('\n'), "{msg}");
                    Ok(false)
                }
            });
        match result {
            Ok(Ok(loaded)) => outcomes[loaded as usize] += 1,
            Ok(Err(e)) => panic!("seed {seed}, {what}: loads as an invalid document: {e}"),
            Err(_) => panic!("seed {seed}, {what}: panics"),
        }
    };
    for i in 0..variants {
        let src = match i % 8 {
            0 => &old[i / 8 % 2],
            1..4 => &b,
            _ => &a,
        };
        let mut v = src.clone();
        let what = match rng.below(5) {
            0 | 1 => {
                let flips = 1 + rng.below(3);
                for _ in 0..flips {
                    let at = rng.below(v.len());
                    v[at] ^= 1 << rng.below(8);
                }
                format!("variant {i}: {flips} bit flips")
            }
            2 => {
                let len = rng.below(v.len());
                v.truncate(len);
                format!("variant {i}: truncated to {len}")
            }
            3 => {
                let other = if rng.below(2) == 0 { &a } else { &b };
                let (from, len) = (rng.below(other.len()), 1 + rng.below(64));
                let piece = other[from..(from + len).min(other.len())].to_vec();
                let at = rng.below(v.len());
                v.splice(at..at, piece);
                format!("variant {i}: {len} bytes spliced in at {at}")
            }
            _ => {
                let (at, len) = (rng.below(v.len()), 1 + rng.below(32));
                let end = (at + len).min(v.len());
                let other = if rng.below(2) == 0 { &a } else { &b };
                let from = rng.below(other.len());
                let piece = other[from..(from + end - at).min(other.len())].to_vec();
                v.splice(at..end, piece);
                format!("variant {i}: bytes {at}..{end} replaced")
            }
        };
        try_variant(what, v);
    }
    // Chunk-level splices: checksums hold, so the deltas themselves must be judged.
    let body = |parts: &[(&Vec<u8>, (usize, usize))]| {
        let mut v = a[..12].to_vec();
        for (src, (at, len)) in parts {
            v.extend_from_slice(&src[*at..at + len]);
        }
        v
    };
    let mut count = 0;
    for i in 1..sa.len() - 1 {
        for (j, &span) in sb.iter().enumerate().take(sb.len() - 1).skip(1) {
            // Snapshot i of file a replaced by snapshot j of file b.
            let mut parts: Vec<_> = sa.iter().map(|&s| (&a, s)).collect();
            parts[i] = (&b, span);
            try_variant(
                format!("chunk {i} of a replaced by chunk {j} of b"),
                body(&parts),
            );
            count += 1;
        }
        // Chunk i moved one place later, and dropped.
        let mut parts: Vec<_> = sa.iter().map(|&s| (&a, s)).collect();
        if i + 2 < sa.len() {
            parts.swap(i, i + 1);
            try_variant(format!("chunks {i} and {} swapped", i + 1), body(&parts));
            count += 1;
        }
        let mut parts: Vec<_> = sa.iter().map(|&s| (&a, s)).collect();
        parts.remove(i);
        try_variant(format!("chunk {i} dropped"), body(&parts));
        count += 1;
    }
    assert!(variants + count >= 1000);
    eprintln!(
        "{} variants: {} errors, {} valid documents",
        variants + count,
        outcomes[0],
        outcomes[1]
    );
}

/// Deltas with one thing wrong, applied directly: an error or a valid canvas, never a panic.
#[test]
fn damaged_deltas_are_rejected_or_valid() {
    let mut rng = Rng::new(env("SEED", 21));
    let h = random_history(&mut rng, 8);
    let mut outcomes = [0usize; 2];
    for (id, node) in h.timeline().skip(1) {
        let parent = h.canvas(node.parent.unwrap()).unwrap();
        let delta = node.canvas.delta_from(parent).unwrap();
        let other = h.canvas(rng.below(h.len()) as u64).unwrap();
        for k in 0..60 {
            let mut d = delta.clone();
            mutate_delta(&mut d, &mut rng, other);
            let what = format!("snapshot {id} mutation {k}");
            let result = std::panic::catch_unwind(|| parent.apply_delta(&d).map(|c| c.check()));
            match result {
                Err(_) => panic!("{what}: panics"),
                Ok(Err(_)) => outcomes[0] += 1,
                Ok(Ok(Ok(()))) => outcomes[1] += 1,
                Ok(Ok(Err(e))) => panic!("{what}: applies to an invalid canvas: {e}\n{d:?}"),
            }
        }
    }
    // Every snapshot's delta applied to every other snapshot.
    let deltas: Vec<_> = h
        .timeline()
        .skip(1)
        .map(|(_, n)| {
            n.canvas
                .delta_from(h.canvas(n.parent.unwrap()).unwrap())
                .unwrap()
        })
        .collect();
    for (i, base) in h.timeline() {
        for (j, d) in deltas.iter().enumerate() {
            let j = j as u64 + 1;
            if h.node(j).unwrap().parent == Some(i) {
                continue;
            }
            let result = std::panic::catch_unwind(|| base.canvas.apply_delta(d).map(|c| c.check()));
            match result {
                Err(_) => panic!("delta of {j} on snapshot {i}: panics"),
                Ok(Err(_)) => outcomes[0] += 1,
                Ok(Ok(Ok(()))) => outcomes[1] += 1,
                Ok(Ok(Err(e))) => {
                    panic!("delta of {j} on snapshot {i}: applies to an invalid canvas: {e}")
                }
            }
        }
    }
    assert!(outcomes[0] > 0);
    eprintln!("{} rejected, {} valid", outcomes[0], outcomes[1]);
}

/// The delta compositing records while it paints is exactly the one the structural diff finds
/// afterwards (saves use the recorded one), for every stroke of random histories.
#[test]
fn recorded_deltas_are_the_structural_diff() {
    for seed in [env("SEED", 31), 32, 33] {
        let mut rng = Rng::new(seed);
        let h = random_history(&mut rng, 25);
        for (id, node) in h.timeline().skip(1) {
            let parent = h.canvas(node.parent.unwrap()).unwrap();
            let stroke = node.stroke.as_deref().unwrap();
            let (canvas, recorded) = parent.paint_with_delta(stroke).unwrap();
            assert!(canvas.identical(&node.canvas), "seed {seed} snapshot {id}");
            assert_eq!(
                recorded,
                canvas.delta_from(parent).unwrap(),
                "seed {seed} snapshot {id}"
            );
        }
        // And a save from the recorded deltas is the save from diffs, byte for byte.
        let mut diffed = h.clone();
        diffed.forget_encodings();
        diffed.forget_recorded_deltas();
        assert!(
            io::encode_version(&h, io::FORMAT_VERSION)
                == io::encode_version(&diffed, io::FORMAT_VERSION),
            "seed {seed}"
        );
    }
}

/// A delta that lays a second triangle over one that the parent keeps (a copy under a fresh id,
/// or the same id twice) is rejected: the tiling would overlap. Triangles hold their neighbours,
/// so this is the tiling check's to catch, not a map of directed edges.
#[test]
fn a_delta_adding_a_triangle_over_a_kept_one_is_rejected() {
    let mut rng = Rng::new(env("SEED", 5));
    let h = random_history(&mut rng, 4);
    let mut tried = 0;
    for (_, node) in h.timeline().skip(1) {
        let parent = h.canvas(node.parent.unwrap()).unwrap();
        let delta = node.canvas.delta_from(parent).unwrap();
        let before: Vec<[PointId; 3]> = parent
            .triangulation()
            .indexed_triangles()
            .map(|(v, _)| v)
            .collect();
        let after: std::collections::HashSet<[PointId; 3]> = node
            .canvas
            .triangulation()
            .indexed_triangles()
            .map(|(v, _)| v)
            .collect();
        // Triangles of the parent that the child still has.
        for v in before.into_iter().filter(|v| after.contains(v)).take(3) {
            let mut d = delta.clone();
            d.tris_added.push((d.next_tri, v));
            d.next_tri = d.next_tri.plus(1);
            let r = parent.apply_delta(&d);
            assert!(r.is_err(), "a copy of triangle {v:?} was accepted");
            tried += 1;
        }
    }
    assert!(tried > 0);
}

/// One small damage: an item dropped, duplicated or changed in one of the lists.
fn mutate_delta(d: &mut SnapshotDelta, rng: &mut Rng, other: &Canvas) {
    fn drop_one<T>(v: &mut Vec<T>, rng: &mut Rng) {
        if !v.is_empty() {
            let i = rng.below(v.len());
            v.remove(i);
        }
    }
    fn dup_one<T: Clone>(v: &mut Vec<T>, rng: &mut Rng) {
        if !v.is_empty() {
            let i = rng.below(v.len());
            v.insert(i, v[i].clone());
        }
    }
    let bump = |x: PointId, rng: &mut Rng| {
        PointId(match rng.below(3) {
            0 => x.0.wrapping_add(1),
            1 => x.0.wrapping_sub(1),
            _ => rng.below(other.points().len() + 2) as u32,
        })
    };
    match rng.below(16) {
        0 => drop_one(&mut d.points_added, rng),
        1 => drop_one(&mut d.edges_removed, rng),
        2 => drop_one(&mut d.edges_added, rng),
        3 => drop_one(&mut d.arcs_changed, rng),
        4 => drop_one(&mut d.tris_removed, rng),
        5 => drop_one(&mut d.tris_added, rng),
        6 => drop_one(&mut d.vertex_tri, rng),
        7 => dup_one(&mut d.tris_added, rng),
        8 => {
            if !d.tris_added.is_empty() {
                let i = rng.below(d.tris_added.len());
                let k = rng.below(3);
                d.tris_added[i].1[k] = bump(d.tris_added[i].1[k], rng);
            }
        }
        9 => {
            if !d.tris_added.is_empty() {
                let i = rng.below(d.tris_added.len());
                d.tris_added[i].1.swap(0, 1);
            }
        }
        10 => {
            if !d.arcs_changed.is_empty() {
                let i = rng.below(d.arcs_changed.len());
                let mut a = d.arcs_changed[i].1.0.to_vec();
                match rng.below(3) {
                    0 if !a.is_empty() => a[0].1 = Rgba::new(0.5, 0.5, 0.5, 0.5),
                    1 if !a.is_empty() => a[0].0 = a[0].0.map(|k| bump(k, rng)),
                    _ => a.reverse(),
                }
                d.arcs_changed[i].1 = ColorArcs::new(a);
            }
        }
        11 => {
            if !d.points_added.is_empty() {
                let i = rng.below(d.points_added.len());
                d.points_added[i].1 += DVec2::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
            }
        }
        12 => {
            if !d.edges_added.is_empty() {
                let i = rng.below(d.edges_added.len());
                d.edges_added[i].1 = bump(d.edges_added[i].1, rng);
            }
        }
        13 => {
            if !d.vertex_tri.is_empty() {
                let i = rng.below(d.vertex_tri.len());
                d.vertex_tri[i].1 = TriId(d.vertex_tri[i].1.0.wrapping_add(1));
            }
        }
        14 => d.next_tri = TriId(d.next_tri.0.wrapping_sub(1 + rng.below(3) as u64)),
        _ => d.tris_removed.reverse(),
    }
}

#[test]
fn saving_never_loses_the_old_file() {
    let dir = Scratch::new("file-format-atomic");
    let h = golden_history();
    let path = dir.path("painting.tri");
    io::save(&h, &path).unwrap();
    let before = std::fs::read(&path).unwrap();
    // A target whose folder does not exist: an error naming it, nothing written.
    let missing = dir.path("no/such/folder/p.tri");
    let e = io::save(&h, &missing).unwrap_err().to_string();
    assert!(e.contains("no/such/folder/p.tri"), "{e}");
    // Saving a different history over it replaces it whole; a failed load leaves it untouched.
    let mut h2 = golden_history();
    h2.paint(hard(8.0, BLUE, &[(10.0, 10.0), (30.0, 40.0)]))
        .unwrap();
    io::save(&h2, &path).unwrap();
    assert_same(&h2, &io::load(&path, |_, _| {}).unwrap());
    std::fs::write(&path, &before[..before.len() / 2]).unwrap();
    assert!(io::load(&path, |_, _| {}).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), &before[..before.len() / 2]);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o640)).unwrap();
        io::save(&h, &path).unwrap();
        assert_eq!(
            std::fs::metadata(&path).unwrap().permissions().mode() & 0o777,
            0o640
        );
    }
    let names: Vec<_> = std::fs::read_dir(dir.dir())
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(names, ["painting.tri"]);
}

/// A version-2 file migrates: its deltas load as they are, the next save writes version 3, and
/// that loads to the same history. Written as version 2 again (it removed nothing), the history
/// gives back the golden file's bytes.
#[test]
fn version_2_migrates_to_version_3() {
    let path = golden_dir().join("v2.tri");
    let v2 = io::load(&path, |_, _| {}).unwrap();
    let bytes = io::encode_version(&v2, io::FORMAT_VERSION).unwrap();
    assert_eq!(&bytes[8..12], &3u32.to_le_bytes());
    let back = io::decode(Path::new("v3.tri"), &bytes, |_, _| {}).unwrap();
    assert_same(&v2, &back);
    check_all(&back).unwrap();
    assert!(io::encode_version(&v2, 2).unwrap() == std::fs::read(&path).unwrap());
}

/// A history whose strokes remove points (an opaque stroke over dense dots) saves as version 3
/// with the removals in its deltas, and loads back identical, each delta applied as stored.
#[test]
fn removed_points_round_trip_through_a_file() {
    let mut h = History::new(blank());
    for i in 0..6 {
        for j in 0..6 {
            let at = (440.0 + 20.0 * i as f64, 440.0 + 20.0 * j as f64);
            h.paint(hard(6.0, Rgba::new(0.1 * i as f32, 0.2, 0.9, 1.0), &[at]))
                .unwrap();
        }
    }
    let before = h.current().points().len();
    h.paint(hard(90.0, RED, &[(495.0, 490.0), (500.0, 505.0)]))
        .unwrap();
    let (last, parent) = (h.current(), h.canvas(h.current_id() - 1).unwrap());
    let d = last.delta_from(parent).unwrap();
    assert!(
        d.points_removed.len() > 50,
        "{} removed",
        d.points_removed.len()
    );
    assert!(
        last.points().len() < before,
        "{} of {before}",
        last.points().len()
    );
    let bytes = io::encode_version(&h, io::FORMAT_VERSION).unwrap();
    // Version 2 cannot say it.
    assert!(io::encode_version(&h, 2).is_none());
    let back = io::decode(Path::new("removed.tri"), &bytes, |_, _| {}).unwrap();
    assert_same(&h, &back);
    check_all(&back).unwrap();
    for ((_, x), (_, y)) in h.timeline().zip(back.timeline()) {
        assert!(x.canvas.identical(&y.canvas));
    }
    // Saved again, the same bytes.
    assert!(io::encode_version(&back, io::FORMAT_VERSION).unwrap() == bytes);
}
