//! The `tripaint` binary on bad input (issue 6, item 3) and on the happy path end to end.
//!
//! Every class of bad input must exit with status 2 and print exactly one line on stderr that
//! names the problem, and never panic.

use std::path::PathBuf;

use serde_json::Value;

use crate::cli_kit::{Scratch, example, ok, one_line_error, usage_error};

/// Runs the binary on bad input: status 2, one line on stderr containing every one of
/// `expect`, no panic.
fn bad_input(args: &[&dyn AsRef<std::ffi::OsStr>], expect: &[&str]) {
    one_line_error(args, expect);
}

/// The text of examples/scripts/undo.json with `from` replaced by `to` (once, checked).
fn edited(from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(example("undo.json")).unwrap();
    assert!(text.contains(from), "undo.json has no `{from}`");
    text.replacen(from, to, 1)
}

/// A good painting: undo.json painted into `dir`.
fn good_file(dir: &Scratch) -> PathBuf {
    let tri = dir.path("good.tri");
    ok(&[&"paint", &example("undo.json"), &"-o", &tri]);
    tri
}

#[test]
fn bad_scripts_are_one_line_errors() {
    let dir = Scratch::new("scripts");
    let out = dir.path("out.tri");
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "json",
            "{\"version\": 1,".to_string(),
            vec!["json.json", "EOF while parsing"],
        ),
        ("empty", String::new(), vec!["EOF while parsing"]),
        (
            "kind",
            edited(r#""kind": "hard""#, r#""kind": "spray""#),
            vec!["events[0].stroke.brush", "unknown variant `spray`"],
        ),
        (
            "field",
            edited(r#""radius": 30.0,"#, ""),
            vec!["events[0].stroke.brush", "missing field `radius`"],
        ),
        (
            "huge",
            edited("[100.0, 371.7]", "[1e400, 371.7]"),
            vec!["events[0].stroke.points[0]", "number out of range"],
        ),
        (
            "nan",
            edited("[100.0, 371.7]", "[NaN, 371.7]"),
            vec!["events[0].stroke.points[0]", "expected value"],
        ),
        (
            "radius0",
            edited(r#""radius": 30.0"#, r#""radius": 0"#),
            vec!["events[0].stroke.brush", "radius 0 px"],
        ),
        (
            "radius1e9",
            edited(r#""radius": 30.0"#, r#""radius": 1e9"#),
            vec!["events[0].stroke.brush", "radius 1000000000 px", "maximum"],
        ),
        (
            "points",
            edited(
                r#""points": [
          [320.0, 620.0],
          [420.0, 660.0]
        ]"#,
                r#""points": []"#,
            ),
            vec!["events[1].stroke.points is empty"],
        ),
        (
            "version",
            edited(r#""version": 1"#, r#""version": 2"#),
            vec!["unsupported script version 2"],
        ),
        (
            "hardness",
            edited(r#""hardness": 0.4"#, r#""hardness": 1.5"#),
            vec!["events[1].stroke.brush", "hardness 1.5"],
        ),
    ];
    for (name, text, expect) in cases {
        let script = dir.write(&format!("{name}.json"), text);
        let mut expect = expect;
        expect.push("tripaint: ");
        bad_input(&[&"paint", &script, &"-o", &out], &expect);
        assert!(
            !out.exists(),
            "{name}: a failed paint wrote {}",
            out.display()
        );
    }
    bad_input(
        &[&"paint", &dir.path("missing.json"), &"-o", &out],
        &["cannot read", "missing.json", "No such file"],
    );
}

/// Every .tri-reading subcommand reports every kind of bad file in one line.
#[test]
fn bad_files_are_one_line_errors() {
    let dir = Scratch::new("files");
    let good = good_file(&dir);
    let bytes = std::fs::read(&good).unwrap();
    let png = dir.path("image.png");
    ok(&[
        &"render",
        &good,
        &"-o",
        &png,
        &"--view",
        &"500,500,0.1",
        &"--size",
        &"20,10",
    ]);
    let mut cases: Vec<(PathBuf, Vec<&str>)> = vec![
        (dir.path("missing.tri"), vec!["missing.tri", "No such file"]),
        (
            dir.write("empty.tri", b""),
            vec!["empty.tri", "not a tripaint file"],
        ),
        (png.clone(), vec!["image.png", "not a tripaint file"]),
        (
            dir.write("header.tri", &bytes[..14]),
            vec!["header.tri", "corrupted or truncated"],
        ),
        (
            dir.write("truncated.tri", &bytes[..bytes.len() / 2]),
            vec!["truncated.tri", "corrupted or truncated"],
        ),
        (
            dir.write("tail.tri", &bytes[..bytes.len() - 1]),
            vec!["tail.tri", "corrupted or truncated"],
        ),
        (
            dir.write("longer.tri", [&bytes[..], b"x"].concat()),
            vec!["longer.tri", "corrupted or truncated"],
        ),
    ];
    let mut version = bytes.clone();
    version[8..12].copy_from_slice(&7u32.to_le_bytes());
    cases.push((
        dir.write("version.tri", version),
        vec!["version.tri", "version 7 is not supported"],
    ));
    for at in [
        0,
        9,
        12,
        20,
        bytes.len() / 3,
        bytes.len() / 2,
        bytes.len() - 9,
        bytes.len() - 1,
    ] {
        let mut flipped = bytes.clone();
        flipped[at] ^= 0x10;
        let name = format!("flip{at}.tri");
        let path = dir.write(&name, flipped);
        let problem = match at {
            0..8 => "not a tripaint file",
            8..12 => "is not supported",
            _ => "corrupted or truncated",
        };
        cases.push((path, vec![problem]));
    }
    for (file, expect) in &cases {
        let name = file.file_name().unwrap().to_string_lossy().into_owned();
        let mut expect = expect.clone();
        expect.push(&name);
        bad_input(&[&"check", file], &expect);
        bad_input(&[&"stats", file, &"--json"], &expect);
        bad_input(&[&"history", file], &expect);
        bad_input(
            &[
                &"render",
                file,
                &"-o",
                &dir.path("o.png"),
                &"--view",
                &"500,500,1",
                &"--size",
                &"8,8",
            ],
            &expect,
        );
    }
    assert!(!dir.path("o.png").exists());
    assert!(ok(&[&"check", &good]).starts_with("ok: "));
}

/// In process: a flip of any single bit anywhere in a file is reported, never loaded as another
/// painting.
#[test]
fn every_flipped_byte_is_reported() {
    let dir = Scratch::new("flips");
    let good = good_file(&dir);
    let bytes = std::fs::read(&good).unwrap();
    let original = tripaint::io::load(&good, |_, _| {}).unwrap();
    assert_eq!(original.len(), 5);
    let path = dir.path("flipped.tri");
    // Every byte of the header and first chunk, then a spread sample of the rest: this checks the
    // command line's message path; tests/it/file_format.rs mutates files in memory by the thousand.
    let offsets = (0..bytes.len().min(256)).chain((256..bytes.len()).step_by(41));
    for at in offsets {
        for bit in [0x01, 0x80] {
            let mut flipped = bytes.clone();
            flipped[at] ^= bit;
            std::fs::write(&path, &flipped).unwrap();
            match tripaint::io::load(&path, |_, _| {}) {
                Ok(_) => panic!(
                    "byte {at} of {} flipped ({bit:#x}) still loads",
                    bytes.len()
                ),
                Err(e) => {
                    let msg = e.to_string();
                    assert!(!msg.contains('\n'), "{msg}");
                    assert!(msg.starts_with(&path.display().to_string()), "{msg}");
                }
            }
        }
    }
}

#[test]
fn missing_file_is_named_once() {
    let dir = Scratch::new("missing");
    let missing = dir.path("nothing.tri");
    let err = usage_error(&[&"stats", &missing], &["nothing.tri"]);
    assert_eq!(
        err.matches("No such file").count(),
        1,
        "the OS error is repeated: {err}"
    );
}

#[test]
fn bad_view_and_size_arguments_are_usage_errors() {
    let dir = Scratch::new("args");
    let good = good_file(&dir);
    let png = dir.path("o.png");
    for (view, expect) in [
        ("1,2", "expected 3 comma-separated numbers"),
        ("a,b,c", "`a` is not a number"),
        ("500,500,0", "zoom must be greater than 0"),
        ("500,500,-1", "zoom must be greater than 0"),
        ("500,500,inf", "finite"),
        ("500,500,NaN", "finite"),
        ("500,500,1e400", "finite"),
        ("", "not a number"),
    ] {
        usage_error(
            &[
                &"render", &good, &"-o", &png, &"--view", &view, &"--size", &"8,8",
            ],
            &["--view", expect],
        );
    }
    for (size, expect) in [
        ("0,10", "whole numbers from 1 to 65536"),
        ("10", "expected 2 comma-separated numbers"),
        ("10.5,10", "whole numbers"),
        ("70000,10", "whole numbers"),
        ("x,y", "`x` is not a number"),
        ("10,1e400", "finite"),
    ] {
        usage_error(
            &[
                &"render",
                &good,
                &"-o",
                &png,
                &"--view",
                &"500,500,1",
                &"--size",
                &size,
            ],
            &["--size", expect],
        );
    }
    // A missing argument is named on the second line (clap's format).
    let err = usage_error(
        &[&"render", &good, &"-o", &png, &"--size", &"8,8"],
        &["required"],
    );
    assert!(err.contains("--view"), "{err}");
    assert!(!png.exists());
}

#[test]
fn bad_view_and_size_arguments_are_one_line() {
    let dir = Scratch::new("args-one-line");
    let good = good_file(&dir);
    let png = dir.path("o.png");
    bad_input(
        &[
            &"render",
            &good,
            &"-o",
            &png,
            &"--view",
            &"500,500,0",
            &"--size",
            &"8,8",
        ],
        &["zoom must be greater than 0"],
    );
    bad_input(
        &[
            &"render",
            &good,
            &"-o",
            &png,
            &"--view",
            &"500,500,1",
            &"--size",
            &"0,8",
        ],
        &["whole numbers"],
    );
    bad_input(
        &[&"render", &good, &"-o", &png, &"--size", &"8,8"],
        &["--view"],
    );
}

#[test]
fn snapshots_that_do_not_exist_are_one_line_errors() {
    let dir = Scratch::new("at");
    let good = good_file(&dir);
    let png = dir.path("o.png");
    for at in ["5", "99", "18446744073709551615"] {
        let expect = [format!("no snapshot {at}"), "the history has 5".to_string()];
        let expect: Vec<&str> = expect.iter().map(|s| s.as_str()).collect();
        bad_input(&[&"stats", &good, &"--at", &at], &expect);
        bad_input(&[&"check", &good, &"--at", &at], &expect);
        bad_input(
            &[
                &"render",
                &good,
                &"-o",
                &png,
                &"--view",
                &"500,500,1",
                &"--size",
                &"8,8",
                &"--at",
                &at,
            ],
            &expect,
        );
    }
    assert!(!png.exists());
    for at in ["0", "3", "4"] {
        ok(&[&"check", &good, &"--at", &at]);
    }
}

#[test]
fn paint_render_stats_history_check_end_to_end() {
    let dir = Scratch::new("happy");
    let tri = dir.path("undo.tri");
    let report = dir.path("report.json");
    ok(&[
        &"paint",
        &example("undo.json"),
        &"-o",
        &tri,
        &"--report",
        &report,
    ]);

    // undo.json: strokes 1, 2, 3; undo 2 (to 1); redo 1 (to 2); stroke 4 on 2; undo; redo.
    let stats: Value = serde_json::from_str(&ok(&[&"stats", &tri, &"--json"])).unwrap();
    for field in ["points", "boundary_edges", "triangles", "strokes"] {
        assert!(
            stats[field].as_u64().is_some(),
            "stats has no {field}: {stats}"
        );
    }
    assert_eq!(stats["strokes"], 3, "{stats}");
    assert!(stats["points"].as_u64().unwrap() > 8, "{stats}");
    assert!(
        stats["triangles"].as_u64().unwrap() >= stats["points"].as_u64().unwrap(),
        "{stats}"
    );
    let blank: Value =
        serde_json::from_str(&ok(&[&"stats", &tri, &"--json", &"--at", &"0"])).unwrap();
    assert_eq!(blank["strokes"], 0);
    assert_eq!(blank["points"], 8);
    assert_eq!(blank["boundary_edges"], 8);
    assert_eq!(blank["triangles"], 6);

    let png = dir.path("undo.png");
    ok(&[
        &"render",
        &tri,
        &"-o",
        &png,
        &"--view",
        &"500,500,0.2",
        &"--size",
        &"300,200",
    ]);
    let image = tripaint::render::image::Image::read_png(&png).unwrap();
    assert_eq!((image.width, image.height), (300, 200));
    // The canvas is white where nothing is painted, and transparent outside it.
    assert_eq!(image.get(150, 100)[3], 255);
    assert_eq!(image.get(0, 0), [0, 0, 0, 0]);
    let wire = dir.path("wire.png");
    ok(&[
        &"render",
        &tri,
        &"-o",
        &wire,
        &"--view",
        &"500,500,0.2",
        &"--size",
        &"64,48",
        &"--wireframe",
        &"--at",
        &"1",
    ]);
    let wire = tripaint::render::image::Image::read_png(&wire).unwrap();
    assert_eq!((wire.width, wire.height), (64, 48));

    let history: Value = serde_json::from_str(&ok(&[&"history", &tri, &"--json"])).unwrap();
    let snaps = history["snapshots"].as_array().unwrap();
    assert_eq!(snaps.len(), 5, "{history}");
    let parents: Vec<(u64, Option<u64>)> = snaps
        .iter()
        .map(|s| (s["id"].as_u64().unwrap(), s["parent"].as_u64()))
        .collect();
    assert_eq!(
        parents,
        [
            (0, None),
            (1, Some(0)),
            (2, Some(1)),
            (3, Some(2)),
            (4, Some(2))
        ]
    );
    assert_eq!(history["current"], 4);
    let text = ok(&[&"history", &tri]);
    assert_eq!(text.lines().count(), 5, "{text}");

    let all = ok(&[&"check", &tri, &"--all"]);
    assert!(all.contains("all 5 snapshots"), "{all}");

    let report: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let strokes = report["strokes"].as_array().unwrap();
    let indices: Vec<u64> = strokes
        .iter()
        .map(|s| s["index"].as_u64().unwrap())
        .collect();
    assert_eq!(
        indices,
        [0, 1, 2, 5],
        "event indices of the strokes: {report}"
    );
    for s in strokes {
        assert!(s["ms"].as_f64().unwrap() >= 0.0, "{s}");
        for field in ["points", "boundary_edges", "triangles"] {
            assert!(s[field].as_u64().unwrap() > 0, "{s}");
        }
    }
    let last = &strokes[3];
    assert_eq!(
        last["points"], stats["points"],
        "the last stroke made the current snapshot"
    );
    assert!(report["total_ms"].as_f64().unwrap() >= 0.0);
}
