//! The example scripts parse, and the JSON Schema describes the format the parser reads.
//!
//! The schema is checked with the small validator in `support/json_schema.rs`.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};
use tripaint::script::{Event, Script};

use crate::json_schema::{Required, check_schema, validate};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn schema() -> Value {
    let path = root().join("schema/stroke-script.schema.json");
    let text = std::fs::read_to_string(&path).unwrap();
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn examples() -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(root().join("examples/scripts"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    out.sort();
    out
}

#[test]
fn every_example_parses_round_trips_and_matches_the_schema() {
    let examples = examples();
    let names: Vec<_> = examples
        .iter()
        .map(|p| p.file_name().unwrap().to_owned())
        .collect();
    for expected in ["deep-zoom.json", "hello.json", "undo.json"] {
        assert!(
            names.iter().any(|n| n == expected),
            "missing example {expected}"
        );
    }
    let schema = schema();
    for path in &examples {
        let script = Script::load(path).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            script.events.iter().any(|e| matches!(e, Event::Stroke(_))),
            "{}",
            path.display()
        );
        assert_eq!(
            Script::from_json(&script.to_json()).unwrap(),
            script,
            "{}",
            path.display()
        );
        let doc: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        if let Err(e) = validate(&schema, &doc) {
            panic!("{}: not valid under the schema: {e}", path.display());
        }
        let size = std::fs::metadata(path).unwrap().len();
        assert!(size < 200_000, "{} is {size} bytes", path.display());
    }
}

#[test]
fn deep_zoom_example_spans_twelve_orders_of_magnitude() {
    let script = Script::load(&root().join("examples/scripts/deep-zoom.json")).unwrap();
    let mut zooms = vec![];
    for e in &script.events {
        let Event::Stroke(s) = e else { continue };
        // Every point is inside its view's window.
        for p in &s.samples {
            let q = s.view.to_screen(p.pos);
            assert!(q.x >= 0.0 && q.y >= 0.0, "{q}");
            assert!(
                q.x <= s.view.width as f64 && q.y <= s.view.height as f64,
                "{q}"
            );
        }
        if !zooms.contains(&s.view.zoom) {
            zooms.push(s.view.zoom);
        }
    }
    assert_eq!(zooms, [1.0, 1e3, 1e6, 1e9, 1e12]);
}

#[test]
fn schema_is_well_formed() {
    let schema = schema();
    assert_eq!(
        schema["$schema"],
        "https://json-schema.org/draft/2020-12/schema"
    );
    assert_eq!(schema["type"], "object");
    assert_eq!(schema["required"], json!(["version", "canvas", "events"]));
    assert_eq!(
        schema["properties"]["version"]["const"],
        json!(tripaint::script::SCRIPT_VERSION)
    );
    let kinds: Vec<_> = schema["$defs"]["brush"]["oneOf"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| &b["properties"]["kind"]["const"])
        .collect();
    assert_eq!(kinds, [&json!("hard"), &json!("soft")]);
    let events: Vec<_> = schema["$defs"]["event"]["oneOf"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["required"][0].as_str().unwrap())
        .collect();
    assert_eq!(events, ["stroke", "undo", "redo", "jump"]);
    // The ranges are the ones the code enforces.
    let defs = &schema["$defs"];
    assert_eq!(
        defs["view"]["properties"]["zoom"]["minimum"],
        json!(tripaint::stroke::MIN_ZOOM)
    );
    assert_eq!(
        defs["view"]["properties"]["zoom"]["maximum"],
        json!(tripaint::stroke::MAX_ZOOM)
    );
    assert_eq!(
        defs["radius"]["maximum"],
        json!(tripaint::stroke::MAX_RADIUS_PX)
    );
    assert_eq!(
        defs["stroke"]["properties"]["points"]["maxItems"],
        json!(tripaint::stroke::MAX_SAMPLES)
    );
    assert_eq!(
        schema["properties"]["canvas"]["properties"]["width"]["maximum"],
        json!(tripaint::script::MAX_CANVAS_SIZE)
    );
    check_schema(&schema, &schema, "#", Required::Some);
}

/// The format's example, shared with the unit tests in `src/script.rs`.
const BASE: &str = include_str!("script-example.json");

/// `BASE` with the value at JSON pointer `at` replaced (`None` removes it).
fn edit(at: &str, value: Option<Value>) -> Value {
    let mut doc: Value = serde_json::from_str(BASE).unwrap();
    let (parent, key) = at.rsplit_once('/').unwrap();
    let parent = doc.pointer_mut(parent).unwrap_or_else(|| panic!("{at}"));
    match (parent, value) {
        (Value::Object(m), Some(v)) => {
            m.insert(key.to_string(), v);
        }
        (Value::Object(m), None) => {
            m.remove(key).unwrap();
        }
        (Value::Array(a), Some(v)) => a[key.parse::<usize>().unwrap()] = v,
        (Value::Array(a), None) => {
            a.remove(key.parse::<usize>().unwrap());
        }
        _ => panic!("{at}"),
    }
    doc
}

#[test]
fn schema_and_parser_agree() {
    let schema = schema();
    let valid = [
        serde_json::from_str(BASE).unwrap(),
        edit("/events/0/stroke/points/0", Some(json!([1, 2, 1]))),
        edit("/events/0/stroke/points/0", Some(json!([1, 2, 0]))),
        edit("/events/4", Some(json!({"jump": 0}))),
        edit("/events", Some(json!([]))),
        edit("/events/1/stroke/brush/hardness", Some(json!(0))),
        edit("/events/1/stroke/view/zoom", Some(json!(1e13))),
        edit("/events/1/stroke/view/zoom", Some(json!(1e-9))),
        edit("/events/0/stroke/brush/radius", Some(json!(1e7))),
        edit("/canvas/width", Some(json!(1e9))),
        edit("/canvas/background", Some(json!([0, 0, 0, 0]))),
    ];
    let invalid = [
        edit("/version", Some(json!(2))),
        edit("/version", None),
        edit("/canvas/width", Some(json!(0))),
        edit("/canvas/height", Some(json!(2e9))),
        edit("/canvas/background", Some(json!([1, 1, 1]))),
        edit("/canvas/background/2", Some(json!(1.5))),
        edit("/canvas/depth", Some(json!(1))),
        edit("/author", Some(json!("me"))),
        edit("/events/0/stroke/brush/radius", None),
        edit("/events/0/stroke/brush/radius", Some(json!(0))),
        edit("/events/0/stroke/brush/radius", Some(json!(-1))),
        edit("/events/0/stroke/brush/radius", Some(json!(2e7))),
        edit("/events/0/stroke/brush/kind", Some(json!("spray"))),
        edit("/events/0/stroke/brush/hardness", Some(json!(0.5))),
        edit("/events/1/stroke/brush/hardness", None),
        edit("/events/1/stroke/brush/hardness", Some(json!(1.5))),
        edit("/events/0/stroke/brush/color/3", Some(json!(-0.1))),
        edit("/events/0/stroke/points", Some(json!([]))),
        edit("/events/0/stroke/points/0", Some(json!([1]))),
        edit("/events/0/stroke/points/0", Some(json!([1, 2, 0.5, 4]))),
        edit("/events/0/stroke/points/1/2", Some(json!(1.5))),
        edit("/events/0/stroke/points/0/0", Some(json!("1"))),
        edit("/events/0/stroke/view/zoom", Some(json!(1e14))),
        edit("/events/0/stroke/view/width", Some(json!(0))),
        edit("/events/0/stroke/view/height", Some(json!(65537))),
        edit("/events/0/stroke/view/center", Some(json!([1, 2, 3]))),
        edit("/events/0/stroke/view", None),
        edit("/events/0/stroke/extra", Some(json!(1))),
        edit("/events/2", Some(json!({"undo": 0}))),
        edit("/events/3", Some(json!({"redo": -1}))),
        edit("/events/4", Some(json!({"jump": 1.5}))),
        edit("/events/4", Some(json!({"paint": 1}))),
        edit("/events/4", Some(json!({"undo": 1, "redo": 1}))),
        edit("/events/4", Some(json!({}))),
    ];
    for doc in &valid {
        let text = doc.to_string();
        assert!(validate(&schema, doc).is_ok(), "schema rejects {text}");
        if let Err(e) = Script::from_json(&text) {
            panic!("parser rejects {text}: {e}");
        }
    }
    for doc in &invalid {
        let text = doc.to_string();
        assert!(validate(&schema, doc).is_err(), "schema accepts {text}");
        assert!(Script::from_json(&text).is_err(), "parser accepts {text}");
    }
}

#[test]
fn load_reports_the_file_name() {
    let missing = Path::new("examples/scripts/no-such-script.json");
    let e = Script::load(missing).unwrap_err().to_string();
    assert!(e.contains("no-such-script.json"), "{e}");
}
