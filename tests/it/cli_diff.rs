//! `tripaint diff` end to end: JSON fields, strokes in between, images of every mode.

use std::path::{Path, PathBuf};

use tripaint::render::image::Image;

use crate::cli_kit::{Scratch, example, ok, one_line_error, tripaint};

/// undo.json painted into `dir`.
fn painted(dir: &Scratch) -> PathBuf {
    let file = dir.path("undo.tri");
    ok(&[&"paint", &example("undo.json"), &"-o", &file]);
    file
}

#[test]
fn json_names_counts_strokes_and_regions() {
    let dir = Scratch::new("diff-json");
    let file = painted(&dir);
    let f = file.to_str().unwrap();
    let out = ok(&[&"diff", &f, &f, &"--at-a", &"1", &"--at-b", &"2", &"--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["common"]["a"], 1);
    assert_eq!(v["strokes"]["applied"].as_array().unwrap().len(), 1);
    assert_eq!(v["strokes"]["applied"][0]["snapshot"], 2);
    assert_eq!(v["strokes"]["undone"].as_array().unwrap().len(), 0);
    assert!(v["counts"]["points_added"].as_u64().unwrap() > 0);
    assert_eq!(v["identical"], false);
    let r = &v["regions"][0];
    assert!(r[0].as_f64().unwrap() < r[2].as_f64().unwrap());
    // A snapshot against itself.
    let out = ok(&[&"diff", &f, &f, &"--at-a", &"2", &"--at-b", &"2", &"--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["identical"], true);
    assert_eq!(v["regions"].as_array().unwrap().len(), 0);
}

#[test]
fn every_image_mode_writes_a_png_of_the_right_size() {
    let dir = Scratch::new("diff-image");
    let file = painted(&dir);
    let f = file.to_str().unwrap();
    for (mode, width) in [
        ("highlight", 120),
        ("side-by-side", 240),
        ("onion", 120),
        ("difference", 120),
    ] {
        let png = dir.path(&format!("{mode}.png"));
        let img = diff_image(f, ("1", "3"), &png, ("500,500,0.12", "120,100"), mode);
        assert_eq!((img.width, img.height), (width, 100), "{mode}");
    }
}

#[test]
fn bad_arguments_are_one_line_errors() {
    let dir = Scratch::new("diff-bad");
    let file = painted(&dir);
    let f = file.to_str().unwrap();
    one_line_error(&[&"diff", &f, &f, &"--at-a", &"999"], &["999"]);
    tripaint(["diff", f, "/nonexistent/x.tri"]).code(2);
}

fn render(file: &str, at: &str, png: &Path, view: &str, size: &str) -> Image {
    ok(&[
        &"render",
        &file,
        &"--at",
        &at,
        &"-o",
        &png.to_str().unwrap(),
        &"--view",
        &view,
        &"--size",
        &size,
    ]);
    Image::read_png(png).unwrap()
}

/// `tripaint diff FILE FILE --image PNG` of snapshots `at` (a, b) through `view` at `size`, in
/// `mode`; the image it wrote.
fn diff_image(
    f: &str,
    at: (&str, &str),
    png: &Path,
    (view, size): (&str, &str),
    mode: &str,
) -> Image {
    ok(&[
        &"diff", &f, &f, &"--at-a", &at.0, &"--at-b", &at.1, &"--image", &png, &"--view", &view,
        &"--size", &size, &"--mode", &mode,
    ]);
    Image::read_png(png).unwrap()
}

fn is_grey(p: [u8; 4]) -> bool {
    p[0] == p[1] && p[1] == p[2]
}

/// Highlight tints what changed and greys out the rest: it differs from a plain render, every
/// pixel whose colour changed is tinted, and every other pixel is grey (the mesh around a
/// stroke is retriangulated, but where the colours stayed, nothing is marked).
#[test]
fn highlight_marks_only_what_changed() {
    let dir = Scratch::new("diff-highlight");
    let file = painted(&dir);
    let f = file.to_str().unwrap();
    let (view, size) = ("500,500,0.2", "200,200");
    let a = render(f, "1", &dir.path("hl-a.png"), view, size);
    let b = render(f, "2", &dir.path("hl-b.png"), view, size);
    let png = dir.path("hl.png");
    let hl = diff_image(f, ("1", "2"), &png, (view, size), "highlight");
    assert_eq!((hl.width, hl.height), (200, 200));
    assert_ne!(hl, b, "highlight is not a plain render");
    let (mut changed, mut unchanged) = (0, 0);
    for ((&pa, &pb), &ph) in a.pixels.iter().zip(&b.pixels).zip(&hl.pixels) {
        if pa != pb {
            changed += 1;
            assert!(
                !is_grey(ph),
                "a changed pixel is grey: {pa:?} -> {pb:?}, shown {ph:?}"
            );
            assert!(ph[3] >= 128, "{ph:?}");
        } else {
            unchanged += 1;
            assert!(is_grey(ph), "an unchanged pixel {pb:?} is marked: {ph:?}");
            assert_eq!(ph[3], pb[3]);
        }
    }
    // undo.json's second stroke is a soft one of radius 120 around (320..420, 620..660).
    assert!(changed > 500 && unchanged > 20000, "{changed} {unchanged}");
    assert!(!is_grey(hl.get(74, 128)), "the stroke's centre is marked");
}
