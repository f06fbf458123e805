//! A small JSON Schema (draft 2020-12) validator for exactly the keywords the project's schemas
//! use (`schema/*.schema.json`), shared by the tests of the stroke-script and the mesh-export
//! formats. No validator crate is available offline; this one panics on any other keyword, so a
//! schema cannot quietly rely on something that is not checked.

// Each test binary that includes this uses part of it.
#![allow(dead_code)]

use serde_json::{Value, json};

/// How strict [`check_schema`] is about `required`.
#[derive(Clone, Copy, PartialEq)]
pub enum Required {
    /// Every property of an object schema must be required (a format that always writes every
    /// field).
    All,
    /// `required` may list a subset (optional fields exist).
    Some,
}

/// Every object schema is closed and requires only properties it defines (and, with
/// [`Required::All`], every one of them); every `$ref` resolves.
pub fn check_schema(root: &Value, s: &Value, at: &str, required: Required) {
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
        let listed = obj["required"].as_array().unwrap();
        for r in listed {
            assert!(
                props.contains_key(r.as_str().unwrap()),
                "{at}: requires undefined {r}"
            );
        }
        if required == Required::All {
            for p in props.keys() {
                assert!(
                    listed.contains(&json!(p)),
                    "{at}: {p} is optional, but the format always writes every field"
                );
            }
        }
    }
    if let Some(r) = obj.get("$ref") {
        resolve(root, r.as_str().unwrap());
    }
    for (key, value) in obj {
        match key.as_str() {
            "properties" | "$defs" => {
                for (k, v) in value.as_object().unwrap() {
                    check_schema(root, v, &format!("{at}/{key}/{k}"), required);
                }
            }
            "oneOf" | "prefixItems" => {
                for (i, v) in value.as_array().unwrap().iter().enumerate() {
                    check_schema(root, v, &format!("{at}/{key}/{i}"), required);
                }
            }
            "items" | "additionalProperties" => {
                check_schema(root, value, &format!("{at}/{key}"), required)
            }
            _ => {}
        }
    }
}

/// The schema a local `$ref` (`#/...`) points at.
pub fn resolve<'a>(root: &'a Value, reference: &str) -> &'a Value {
    let pointer = reference
        .strip_prefix('#')
        .unwrap_or_else(|| panic!("non-local $ref {reference}"));
    root.pointer(pointer)
        .unwrap_or_else(|| panic!("unresolved $ref {reference}"))
}

/// Validates `doc` against schema `s` (`root` holds the `$defs`); the error names the JSON
/// pointer of the first violation.
pub fn validate(root: &Value, s: &Value, doc: &Value, at: &str) -> Result<(), String> {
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
                let types: Vec<&str> = match k {
                    Value::String(t) => vec![t.as_str()],
                    Value::Array(ts) => ts.iter().map(|t| t.as_str().unwrap()).collect(),
                    _ => panic!("{at}: bad type"),
                };
                let ok = types.iter().any(|t| match *t {
                    "object" => doc.is_object(),
                    "array" => doc.is_array(),
                    "string" => doc.is_string(),
                    "number" => doc.is_number(),
                    "integer" => doc.as_f64().is_some_and(|v| v.fract() == 0.0),
                    "null" => doc.is_null(),
                    "boolean" => doc.is_boolean(),
                    t => panic!("{at}: type {t}"),
                });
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
