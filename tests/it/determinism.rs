//! Determinism (issue 6, item 4): the same script painted twice gives byte-identical `.tri`
//! files, in process and through two runs of the binary, and the same snapshots.

use std::path::{Path, PathBuf};

use crate::common::Scratch;
use glam::DVec2;
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::history::History;
use tripaint::script::{CanvasSpec, Event, Script};
use tripaint::stroke::{Brush, BrushKind, Sample, Stroke, View};

fn examples() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scripts");
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    out.sort();
    assert!(out.len() >= 3, "{out:?}");
    out
}

/// Applies a script the way `tripaint paint` does.
fn paint(script: &Script) -> History {
    let spec = &script.canvas;
    let mut history =
        History::new(Canvas::blank(spec.width, spec.height, spec.background).unwrap());
    for event in &script.events {
        match event {
            Event::Stroke(s) => {
                history.paint(s.clone()).unwrap();
            }
            Event::Undo(n) => {
                for _ in 0..*n {
                    history.undo();
                }
            }
            Event::Redo(n) => {
                for _ in 0..*n {
                    history.redo();
                }
            }
            Event::Jump(id) => history.jump(*id).unwrap(),
        }
    }
    history
}

/// A script with many overlapping hard and soft strokes at zooms 1 to 10^12, and a branch.
fn random_script() -> Script {
    let mut state = 0x0DE7_0001u64;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut events = Vec::new();
    for i in 0..40 {
        let zoom = if i % 4 == 3 {
            10f64.powi(1 + (next() * 12.0) as i32)
        } else {
            1.0
        };
        let center = if zoom > 1.0 {
            DVec2::new(500.0, 500.0)
        } else {
            DVec2::new(200.0 + 600.0 * next(), 200.0 + 600.0 * next())
        };
        let samples = (0..1 + (next() * 6.0) as usize)
            .map(|_| {
                let p = center + DVec2::new(next() - 0.5, next() - 0.5) * 240.0 / zoom;
                Sample::with_pressure(p.x, p.y, 0.3 + 0.7 * next())
            })
            .collect();
        let kind = if next() < 0.5 {
            BrushKind::Hard
        } else {
            BrushKind::Soft { hardness: next() }
        };
        events.push(Event::Stroke(Stroke {
            brush: Brush {
                kind,
                radius: 3.0 + 35.0 * next(),
                color: Rgba::new(next() as f32, next() as f32, next() as f32, next() as f32),
            },
            view: View {
                center,
                zoom,
                width: 800,
                height: 800,
            },
            samples,
        }));
        if i == 25 {
            events.push(Event::Undo(5));
        }
        if i == 30 {
            events.push(Event::Jump(12));
        }
    }
    // Every undo and redo must be possible in full (`tripaint paint` refuses one that is not).
    events.push(Event::Undo(2));
    events.push(Event::Redo(2));
    Script {
        canvas: CanvasSpec {
            width: 1000.0,
            height: 1000.0,
            background: Rgba::WHITE,
        },
        events,
    }
}

fn scripts(dir: &Scratch) -> Vec<(String, PathBuf, Script)> {
    let mut out: Vec<(String, PathBuf, Script)> = examples()
        .into_iter()
        .map(|p| {
            let name = p.file_stem().unwrap().to_string_lossy().into_owned();
            let script = Script::load(&p).unwrap();
            (name, p, script)
        })
        .collect();
    let script = random_script();
    let path = dir.path("random.json");
    std::fs::write(&path, script.to_json()).unwrap();
    // The file parses back to exactly this script.
    assert_eq!(Script::load(&path).unwrap(), script);
    out.push(("random".into(), path, script));
    out
}

fn assert_same_history(name: &str, a: &History, b: &History) {
    assert_eq!(a.len(), b.len(), "{name}");
    assert_eq!(a.current_id(), b.current_id(), "{name}");
    for ((id, x), (_, y)) in a.timeline().zip(b.timeline()) {
        assert_eq!(x.parent, y.parent, "{name} snapshot {id}");
        assert!(x.canvas == y.canvas, "{name}: snapshot {id} differs");
        assert_eq!(
            x.canvas.triangulation().triangles(),
            y.canvas.triangulation().triangles(),
            "{name}: the triangles of snapshot {id} differ"
        );
    }
}

#[test]
fn painting_twice_in_process_gives_identical_files() {
    let dir = Scratch::new("determinism-in-process");
    for (name, _, script) in scripts(&dir) {
        let a = paint(&script);
        let b = paint(&script);
        assert_same_history(&name, &a, &b);
        let (pa, pb) = (
            dir.path(&format!("{name}-a.tri")),
            dir.path(&format!("{name}-b.tri")),
        );
        tripaint::io::save(&a, &pa).unwrap();
        tripaint::io::save(&b, &pb).unwrap();
        let (ba, bb) = (std::fs::read(&pa).unwrap(), std::fs::read(&pb).unwrap());
        assert!(ba == bb, "{name}: the two files differ");
        // Saving the same history again, and saving what was loaded, give the same bytes.
        tripaint::io::save(&a, &pb).unwrap();
        assert!(
            std::fs::read(&pb).unwrap() == ba,
            "{name}: saving twice differs"
        );
        let loaded = tripaint::io::load(&pa, |_, _| {}).unwrap();
        assert_same_history(&name, &a, &loaded);
        tripaint::io::save(&loaded, &pb).unwrap();
        assert!(
            std::fs::read(&pb).unwrap() == ba,
            "{name}: saving the loaded history differs"
        );
    }
}

#[test]
fn two_runs_of_the_binary_give_identical_files() {
    let dir = Scratch::new("determinism-binary");
    for (name, path, script) in scripts(&dir) {
        let mut files = Vec::new();
        for run in 0..2 {
            let out = dir.path(&format!("{name}-{run}.tri"));
            crate::cli_kit::tripaint([
                "paint".as_ref(),
                path.as_os_str(),
                "-o".as_ref(),
                out.as_os_str(),
            ])
            .success();
            files.push(std::fs::read(&out).unwrap());
        }
        assert!(
            files[0] == files[1],
            "{name}: two runs of the binary differ"
        );
        // And the binary writes what the library writes.
        let lib = dir.path(&format!("{name}-lib.tri"));
        tripaint::io::save(&paint(&script), &lib).unwrap();
        assert!(
            std::fs::read(&lib).unwrap() == files[0],
            "{name}: the binary's file differs from the library's"
        );
    }
}
