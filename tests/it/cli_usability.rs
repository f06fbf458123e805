//! The command line as a new user meets it (issue 24), through the real binary: help for every
//! argument, messages that say what to do, one rule for every script step, one spelling per
//! concept in JSON (checked against `schema/cli-output.schema.json`), nothing left behind by an
//! interrupt, and no painting replaced by accident.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::json_schema::{Required, check_schema, validate_def};

use crate::cli_kit::{Scratch, ok, one_line_error};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn undo_script() -> PathBuf {
    root().join("examples/scripts/undo.json")
}

/// undo.json painted: snapshots 0 (blank), 1, 2, 3 and 4, where 3 and 4 are siblings on 2.
fn painted(dir: &Scratch) -> PathBuf {
    let tri = dir.path("undo.tri");
    ok(&[&"paint", &undo_script(), &"-o", &tri]);
    tri
}

const SUBCOMMANDS: [&str; 7] = [
    "paint", "render", "export", "diff", "stats", "check", "history",
];

/// The entries of the `Arguments:` and `Options:` lists of a help text, each as its name (with
/// its value) and its description. Wrapping does not matter: clap indents an entry by two
/// spaces (six for a long option without a short one) and puts its description after a gap of
/// two or more, and a description that goes on (wrapped to the terminal, as clap's `wrap_help`
/// feature does, which another crate of the workspace may turn on) or that stands on the next
/// line is indented further, to its column.
fn help_entries(help: &str) -> Vec<(String, String)> {
    let mut entries: Vec<(String, String)> = Vec::new();
    let mut in_list = false;
    for line in help.lines() {
        if line == "Arguments:" || line == "Options:" {
            in_list = true;
        } else if line.trim().is_empty() || !line.starts_with("  ") {
            in_list = false;
        } else if in_list {
            let text = line.trim();
            if line.len() - line.trim_start().len() > 6 {
                if let Some((_, description)) = entries.last_mut() {
                    description.push_str(if description.is_empty() { "" } else { " " });
                    description.push_str(text);
                }
            } else {
                let (name, description) = text.split_once("  ").unwrap_or((text, ""));
                entries.push((name.trim().to_string(), description.trim().to_string()));
            }
        }
    }
    entries
}

#[test]
fn help_entries_are_read_however_clap_wraps_them() {
    let narrow = [
        "Usage: tripaint x [OPTIONS] <FILE>",
        "",
        "Arguments:",
        "  <FILE>  The painting",
        "",
        "Options:",
        "  -o, --out <OUT>    Where it goes: a long description that",
        "                     wraps onto a second line",
        "      --a-very-long-option-name <WITH_A_LONG_VALUE>",
        "          Its description on the next line",
        "  -h, --help  Print help",
    ]
    .join("\n");
    let entries = help_entries(&narrow);
    let names: Vec<&str> = entries.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "<FILE>",
            "-o, --out <OUT>",
            "--a-very-long-option-name <WITH_A_LONG_VALUE>",
            "-h, --help"
        ]
    );
    assert_eq!(
        entries[1].1,
        "Where it goes: a long description that wraps onto a second line"
    );
    assert_eq!(entries[2].1, "Its description on the next line");
    assert!(
        help_entries("Options:\n  --bare\n")
            .iter()
            .all(|(_, d)| d.is_empty())
    );
}

#[test]
fn every_argument_has_a_description_and_every_subcommand_an_example() {
    for sub in SUBCOMMANDS {
        let help = ok(&[&sub, &"-h"]);
        let entries = help_entries(&help);
        for (name, description) in &entries {
            assert!(
                !description.is_empty(),
                "`tripaint {sub} -h`: no description for {name}:\n{help}"
            );
        }
        assert!(entries.len() >= 3, "{sub}: {help}");
        let long = ok(&[&sub, &"--help"]);
        assert!(long.contains("Example"), "{sub} --help has no example");
        assert!(long.contains(&format!("tripaint {sub} ")), "{sub}: {long}");
    }
}

#[test]
fn usage_errors_keep_clap_tips_on_one_line() {
    let line = one_line_error(&[&"rendr"], &["rendr", "render"]);
    assert!(line.starts_with("tripaint: "), "{line}");
    let dir = Scratch::new("tips");
    let tri = painted(&dir);
    let png = dir.path("o.png");
    one_line_error(
        &[&"render", &tri, &"-o", &png, &"--veiw", &"1,1,1"],
        &["--veiw", "--view"],
    );
    // A negative number is a value, not an unknown option.
    one_line_error(
        &[
            &"render", &tri, &"-o", &png, &"--view", &"1,1,1", &"--size", &"-5,5",
        ],
        &["--size", "whole numbers from 1 to 65536"],
    );
    ok(&[
        &"render",
        &tri,
        &"-o",
        &png,
        &"--view",
        &"-5,-5,0.1",
        &"--size",
        &"4,4",
    ]);
    assert!(png.exists());
}

#[test]
fn messages_say_what_to_do() {
    let dir = Scratch::new("messages");
    let tri = painted(&dir);
    // A painting given to paint.
    one_line_error(
        &[&"paint", &tri, &"-o", &dir.path("x.tri")],
        &["undo.tri is a painting", "stroke script"],
    );
    // An image asked of export.
    one_line_error(
        &[&"export", &tri, &"-o", &dir.path("x.png")],
        &["x.png", "tripaint render"],
    );
    // Zoom in human notation, and the same range as scripts.
    one_line_error(
        &[
            &"render",
            &tri,
            &"-o",
            &dir.path("z.png"),
            &"--view",
            &"1,1,1e20",
            &"--size",
            &"4,4",
        ],
        &["zoom 1e20 is outside the supported range 1e-9 to 1e13"],
    );
    let script = std::fs::read_to_string(undo_script()).unwrap();
    let v: Value = serde_json::from_str(&script).unwrap();
    let mut big_zoom = v.clone();
    big_zoom["events"][0]["stroke"]["view"]["zoom"] = json!(1e20);
    let path = dir.write("zoom.json", big_zoom.to_string());
    one_line_error(
        &[&"paint", &path, &"-o", &dir.path("z.tri")],
        &["zoom.json: ", "zoom 1e20 is outside"],
    );
    // Every script error starts with the file name, the jump's too.
    let mut jump = v.clone();
    jump["events"] = json!([{"jump": 9}]);
    let path = dir.write("jump.json", jump.to_string());
    one_line_error(
        &[&"paint", &path, &"-o", &dir.path("j.tri")],
        &["jump.json: events[0]: ", "no snapshot 9"],
    );
    // Singular and plural.
    let f = &tri;
    let out = ok(&[&"diff", f, f, &"--at-a", &"1", &"--at-b", &"2"]);
    assert!(
        out.contains("0 strokes only in A, 1 stroke only in B"),
        "{out}"
    );
    let out = ok(&[&"check", f, &"--at", &"4"]);
    assert_eq!(out.trim(), "ok: snapshot 4 passes every check");
    let out = ok(&[&"check", f, &"--all"]);
    assert_eq!(out.trim(), "ok: all 5 snapshots pass every check");
}

#[test]
fn every_script_step_must_be_possible() {
    let dir = Scratch::new("steps");
    let script: Value =
        serde_json::from_str(&std::fs::read_to_string(undo_script()).unwrap()).unwrap();
    let first_stroke = script["events"][0].clone();
    for (name, events, expect) in [
        (
            "undo-blank",
            json!([{"undo": 5}]),
            "undo 5: only 0 steps to undo",
        ),
        (
            "undo-past",
            json!([first_stroke, {"undo": 2}]),
            "undo 2: only 1 step to undo from snapshot 1",
        ),
        (
            "redo-tip",
            json!([first_stroke, {"undo": 1}, {"redo": 2}]),
            "redo 2: only 1 step to redo from snapshot 0",
        ),
        ("jump", json!([{"jump": 9}]), "no snapshot 9"),
    ] {
        let mut s = script.clone();
        s["events"] = events;
        let path = dir.write(&format!("{name}.json"), s.to_string());
        let out = dir.path(&format!("{name}.tri"));
        one_line_error(&[&"paint", &path, &"-o", &out], &[expect, "events["]);
        assert!(!out.exists(), "{name}");
    }
}

#[test]
fn diff_refuses_image_options_without_an_image() {
    let dir = Scratch::new("diff-options");
    let tri = painted(&dir);
    let f = &tri;
    one_line_error(
        &[&"diff", f, f, &"--mode", &"onion"],
        &["--mode", "--image"],
    );
    one_line_error(
        &[&"diff", f, f, &"--opacity", &"0.3"],
        &["--opacity", "--image"],
    );
    one_line_error(&[&"diff", f, f, &"--view", &"1,1,1"], &["--image"]);
    let png = dir.path("d.png");
    one_line_error(
        &[
            &"diff",
            f,
            f,
            &"--image",
            &png,
            &"--view",
            &"500,500,0.1",
            &"--size",
            &"10,10",
            &"--opacity",
            &"0.3",
        ],
        &["--opacity applies only to --mode onion"],
    );
    assert!(!png.exists());
}

#[test]
fn paint_never_replaces_a_painting_unasked() {
    let dir = Scratch::new("force");
    let tri = painted(&dir);
    let before = std::fs::read(&tri).unwrap();
    let hello = root().join("examples/scripts/hello.json");
    one_line_error(
        &[&"paint", &hello, &"-o", &tri],
        &["undo.tri exists", "--force"],
    );
    assert_eq!(std::fs::read(&tri).unwrap(), before);
    ok(&[&"paint", &hello, &"-o", &tri, &"--force"]);
    assert_ne!(std::fs::read(&tri).unwrap(), before);
}

fn schema() -> Value {
    serde_json::from_str(
        &std::fs::read_to_string(root().join("schema/cli-output.schema.json")).unwrap(),
    )
    .unwrap()
}

fn check_against(def: &str, doc: &Value) {
    let root = schema();
    if let Err(e) = validate_def(&root, def, doc) {
        panic!("{def}: {e}\n{doc:#}");
    }
}

#[test]
fn json_outputs_follow_their_schema_and_spell_things_one_way() {
    let root = schema();
    check_schema(&root, &root, "", Required::All);
    let dir = Scratch::new("json");
    let tri = painted(&dir);
    let f = &tri;
    let stats: Value = serde_json::from_str(&ok(&[&"stats", f, &"--json"])).unwrap();
    check_against("stats", &stats);
    let history: Value = serde_json::from_str(&ok(&[&"history", f, &"--json"])).unwrap();
    check_against("history", &history);
    let report = dir.path("report.json");
    ok(&[
        &"paint",
        &undo_script(),
        &"-o",
        &dir.path("r.tri"),
        &"--report",
        &report,
    ]);
    let report: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    check_against("paint_report", &report);
    // undo.json: a hard stroke in [0.15, 0.35, 0.8, 1.0], then a soft one of hardness 0.4.
    let first = &history["snapshots"][1]["stroke"];
    assert_eq!(first["brush"], "hard", "{first}");
    assert_eq!(first["hardness"], Value::Null);
    assert_eq!(
        first["color"].to_string(),
        "[0.15,0.35,0.8,1.0]",
        "colours as written"
    );
    let second = &history["snapshots"][2]["stroke"];
    assert_eq!(second["brush"], "soft", "{second}");
    assert_eq!(second["hardness"], 0.4);
    assert_eq!(second["color"].to_string(), "[0.2,0.75,0.35,0.8]");
    let diff: Value = serde_json::from_str(&ok(&[
        &"diff", f, f, &"--at-a", &"1", &"--at-b", &"2", &"--json",
    ]))
    .unwrap();
    check_against("diff", &diff);
    // The same stroke, spelt the same in both outputs.
    assert_eq!(diff["strokes"]["applied"][0]["stroke"], *second);
    // Sibling branches reuse point ids; points never move, so none are reported as moved.
    let siblings: Value = serde_json::from_str(&ok(&[
        &"diff", f, f, &"--at-a", &"3", &"--at-b", &"4", &"--json",
    ]))
    .unwrap();
    check_against("diff", &siblings);
    assert!(siblings["counts"].get("points_moved").is_none());
    assert!(siblings["counts"]["points_removed"].as_u64().unwrap() > 0);
    assert!(siblings["counts"]["points_added"].as_u64().unwrap() > 0);
}

#[test]
fn text_output_is_rounded_for_people() {
    let dir = Scratch::new("text");
    let tri = painted(&dir);
    let history = ok(&[&"history", &tri]);
    assert!(
        !history.contains("Soft {") && !history.contains("Hard"),
        "{history}"
    );
    assert!(
        history.contains("soft brush (hardness 0.4), radius 120 px at zoom 1,"),
        "{history}"
    );
    assert!(!history.contains("e0"), "{history}");
    let out = ok(&[&"diff", &tri, &tri, &"--at-a", &"1", &"--at-b", &"2"]);
    for line in out.lines().filter(|l| l.starts_with("changed region")) {
        assert!(!line.contains(".000000"), "{line}");
    }
}

/// Waits until `dir` holds a file whose name starts with `prefix`, for at most `limit`.
fn wait_for(dir: &Scratch, prefix: &str, limit: Duration) -> bool {
    let start = Instant::now();
    while start.elapsed() < limit {
        if dir.files().iter().any(|f| f.starts_with(prefix)) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

#[test]
fn an_interrupt_leaves_nothing_behind() {
    let dir = Scratch::new("interrupt");
    let tri = painted(&dir);
    // A stale temporary file of another process is ignored and left alone.
    let stale = dir.write(".big.png.tmp-1-0", "stale");
    let png = dir.path("big.png");
    let child = Command::new(env!("CARGO_BIN_EXE_tripaint"))
        .args(["render", tri.to_str().unwrap(), "-o", png.to_str().unwrap()])
        .args(["--view", "500,500,20", "--size", "20000,20000"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let prefix = format!(".big.png.tmp-{}-", child.id());
    assert!(
        wait_for(&dir, &prefix, Duration::from_secs(60)),
        "no temporary file appeared: {:?}",
        dir.files()
    );
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        dir.files(),
        [".big.png.tmp-1-0", "undo.tri"],
        "the interrupted render left files behind"
    );
    assert_eq!(std::fs::read_to_string(&stale).unwrap(), "stale");
    // And a render beside the stale file works.
    ok(&[
        &"render",
        &tri,
        &"-o",
        &png,
        &"--view",
        &"500,500,0.1",
        &"--size",
        &"8,8",
    ]);
    assert!(png.exists());
}

#[test]
fn interrupted_export_leaves_nothing_behind() {
    let dir = Scratch::new("interrupt-export");
    let tri = painted(&dir);
    let pdf = dir.path("p.pdf");
    // Interrupted as soon as the temporary file exists, however fast the export is: either
    // the export was done (the file is whole) or it left nothing.
    let mut child = Command::new(env!("CARGO_BIN_EXE_tripaint"))
        .args(["export", tri.to_str().unwrap(), "-o", pdf.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let prefix = format!(".p.pdf.tmp-{}-", child.id());
    let appeared = wait_for(&dir, &prefix, Duration::from_secs(30));
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let status = child.wait().unwrap();
    let files = dir.files();
    assert!(
        !files.iter().any(|f| f.contains(".tmp-")),
        "temporary file left: {files:?}"
    );
    if status.success() {
        assert!(pdf.exists());
    } else {
        assert!(appeared);
        assert!(!Path::new(&pdf).exists(), "{files:?}");
    }
}
