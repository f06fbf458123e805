//! The example scripts parse, and the JSON Schema describes the format the parser reads.
//!
//! No JSON Schema validator crate is available, so this file has a small one for exactly the
//! keywords the schema uses; it rejects any other keyword, so the schema cannot quietly rely on
//! something that is not checked here.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};
use tripaint::script::{Event, Script};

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
        if let Err(e) = validate(&schema, &schema, &doc, "") {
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
    check_schema(&schema, &schema, "#");
}

/// Every object schema is closed and requires only properties it defines; every `$ref`
/// resolves.
fn check_schema(root: &Value, s: &Value, at: &str) {
    let Some(obj) = s.as_object() else {
        assert!(
            s.is_boolean(),
            "{at}: a schema must be an object or a boolean"
        );
        return;
    };
    if obj.get("type") == Some(&json!("object")) {
        assert_eq!(
            obj.get("additionalProperties"),
            Some(&json!(false)),
            "{at}: not closed"
        );
        let props = obj["properties"].as_object().unwrap();
        for r in obj["required"].as_array().unwrap() {
            assert!(
                props.contains_key(r.as_str().unwrap()),
                "{at}: requires undefined {r}"
            );
        }
    }
    if let Some(r) = obj.get("$ref") {
        resolve(root, r.as_str().unwrap());
    }
    for (key, value) in obj {
        match key.as_str() {
            "properties" | "$defs" => {
                for (k, v) in value.as_object().unwrap() {
                    check_schema(root, v, &format!("{at}/{key}/{k}"));
                }
            }
            "oneOf" | "prefixItems" => {
                for (i, v) in value.as_array().unwrap().iter().enumerate() {
                    check_schema(root, v, &format!("{at}/{key}/{i}"));
                }
            }
            "items" | "additionalProperties" => check_schema(root, value, &format!("{at}/{key}")),
            _ => {}
        }
    }
}

fn resolve<'a>(root: &'a Value, reference: &str) -> &'a Value {
    let pointer = reference
        .strip_prefix('#')
        .unwrap_or_else(|| panic!("non-local $ref {reference}"));
    root.pointer(pointer)
        .unwrap_or_else(|| panic!("unresolved $ref {reference}"))
}

/// Validates `doc` against schema `s` (draft 2020-12 semantics for the keywords used).
fn validate(root: &Value, s: &Value, doc: &Value, at: &str) -> Result<(), String> {
    let obj = match s {
        Value::Bool(true) => return Ok(()),
        Value::Bool(false) => return Err(format!("{at}: not allowed")),
        Value::Object(obj) => obj,
        _ => panic!("{at}: bad schema"),
    };
    let fail = |why: String| Err(format!("{at}: {why}"));
    for (key, k) in obj {
        match key.as_str() {
            "$schema" | "$id" | "title" | "description" | "$defs" => {}
            "$ref" => validate(root, resolve(root, k.as_str().unwrap()), doc, at)?,
            "type" => {
                let ok = match k.as_str().unwrap() {
                    "object" => doc.is_object(),
                    "array" => doc.is_array(),
                    "string" => doc.is_string(),
                    "number" => doc.is_number(),
                    "integer" => doc.as_f64().is_some_and(|v| v.fract() == 0.0),
                    t => panic!("{at}: type {t}"),
                };
                if !ok {
                    return fail(format!("expected {k}, got {doc}"));
                }
            }
            "const" => {
                let equal = match (k.as_f64(), doc.as_f64()) {
                    (Some(a), Some(b)) => a == b,
                    _ => k == doc,
                };
                if !equal {
                    return fail(format!("expected {k}, got {doc}"));
                }
            }
            "minimum" | "maximum" | "exclusiveMinimum" => {
                let (Some(limit), Some(v)) = (k.as_f64(), doc.as_f64()) else {
                    continue;
                };
                let ok = match key.as_str() {
                    "minimum" => v >= limit,
                    "maximum" => v <= limit,
                    _ => v > limit,
                };
                if !ok {
                    return fail(format!("{doc} violates {key} {k}"));
                }
            }
            "required" => {
                let Some(d) = doc.as_object() else { continue };
                for r in k.as_array().unwrap() {
                    if !d.contains_key(r.as_str().unwrap()) {
                        return fail(format!("missing {r}"));
                    }
                }
            }
            "properties" => {
                let Some(d) = doc.as_object() else { continue };
                for (name, sub) in k.as_object().unwrap() {
                    if let Some(v) = d.get(name) {
                        validate(root, sub, v, &format!("{at}/{name}"))?;
                    }
                }
            }
            "additionalProperties" => {
                let Some(d) = doc.as_object() else { continue };
                let props = obj.get("properties").and_then(Value::as_object);
                for (name, v) in d {
                    if !props.is_some_and(|p| p.contains_key(name)) {
                        validate(root, k, v, &format!("{at}/{name}"))?;
                    }
                }
            }
            "prefixItems" | "items" | "minItems" | "maxItems" => {
                let Some(d) = doc.as_array() else { continue };
                let prefix = obj.get("prefixItems").and_then(Value::as_array);
                match key.as_str() {
                    "prefixItems" => {
                        for (i, (sub, v)) in prefix.unwrap().iter().zip(d).enumerate() {
                            validate(root, sub, v, &format!("{at}/{i}"))?;
                        }
                    }
                    "items" => {
                        let skip = prefix.map_or(0, Vec::len);
                        for (i, v) in d.iter().enumerate().skip(skip) {
                            validate(root, k, v, &format!("{at}/{i}"))?;
                        }
                    }
                    "minItems" if (d.len() as u64) < k.as_u64().unwrap() => {
                        return fail(format!("{} items, fewer than {k}", d.len()));
                    }
                    "maxItems" if d.len() as u64 > k.as_u64().unwrap() => {
                        return fail(format!("{} items, more than {k}", d.len()));
                    }
                    _ => {}
                }
            }
            "oneOf" => {
                let results: Vec<_> = k
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|sub| validate(root, sub, doc, at))
                    .collect();
                let passed = results.iter().filter(|r| r.is_ok()).count();
                if passed != 1 {
                    let why: Vec<_> = results.into_iter().filter_map(Result::err).collect();
                    return fail(format!("matches {passed} of oneOf ({})", why.join("; ")));
                }
            }
            other => panic!("{at}: keyword {other} is not supported by this test's validator"),
        }
    }
    Ok(())
}

const BASE: &str = r#"{"version": 1,
 "canvas": {"width": 1000.0, "height": 1000.0, "background": [1, 1, 1, 1]},
 "events": [
   {"stroke": {"brush": {"kind": "hard", "radius": 6.0, "color": [0.9, 0.1, 0.1, 0.6]},
               "view": {"center": [500.0, 500.0], "zoom": 1.0, "width": 1000, "height": 1000},
               "points": [[100.0, 100.0], [180.5, 120.0, 0.8]]}},
   {"stroke": {"brush": {"kind": "soft", "radius": 40.0, "hardness": 0.3, "color": [0.2, 0.4, 0.9, 1.0]},
               "view": {"center": [500.0, 500.0], "zoom": 1.0, "width": 1000, "height": 1000},
               "points": [[300.0, 300.0], [700.0, 320.0]]}},
   {"undo": 1}, {"redo": 1}, {"jump": 3}
 ]}"#;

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
        assert!(
            validate(&schema, &schema, doc, "").is_ok(),
            "schema rejects {text}"
        );
        if let Err(e) = Script::from_json(&text) {
            panic!("parser rejects {text}: {e}");
        }
    }
    for doc in &invalid {
        let text = doc.to_string();
        assert!(
            validate(&schema, &schema, doc, "").is_err(),
            "schema accepts {text}"
        );
        assert!(Script::from_json(&text).is_err(), "parser accepts {text}");
    }
}

#[test]
fn load_reports_the_file_name() {
    let missing = Path::new("examples/scripts/no-such-script.json");
    let e = Script::load(missing).unwrap_err().to_string();
    assert!(e.contains("no-such-script.json"), "{e}");
}
