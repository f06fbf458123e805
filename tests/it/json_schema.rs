//! The project's JSON schemas (`schema/*.schema.json`) in tests: documents are validated with
//! the `jsonschema` crate, and [`check_schema`] holds the schemas themselves to the project's
//! rules (every object closed, required fields defined, every `$ref` resolving).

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

/// Validates `doc` against the schema `root` (draft 2020-12, with the `jsonschema` crate); the
/// error names the JSON pointer of each violation.
pub fn validate(root: &Value, doc: &Value) -> Result<(), String> {
    let validator = jsonschema::validator_for(root).expect("a valid schema");
    let errors: Vec<String> = validator
        .iter_errors(doc)
        .map(|e| format!("{}: {e}", e.instance_path()))
        .collect();
    if errors.is_empty() {
        Ok(())
    } else {
        Err(errors.join("; "))
    }
}

/// Validates `doc` against the definition `root.$defs[def]`.
pub fn validate_def(root: &Value, def: &str, doc: &Value) -> Result<(), String> {
    let schema = json!({
        "$schema": root["$schema"],
        "$defs": root["$defs"],
        "$ref": format!("#/$defs/{def}"),
    });
    validate(&schema, doc)
}
