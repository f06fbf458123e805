//! How the command line writes values: one spelling per concept in every JSON output (the
//! fields are documented in `schema/cli-output.schema.json`), and numbers rounded for humans in
//! text output.

use serde_json::{Value, json};

use tripaint::stroke::{BrushKind, Stroke};

/// A brush kind as every JSON output and the stroke script spell it.
pub fn brush_name(kind: BrushKind) -> &'static str {
    match kind {
        BrushKind::Hard => "hard",
        BrushKind::Soft { .. } => "soft",
    }
}

/// An `f32` as the shortest decimal that reads back as it (`0.15`, not `0.15000000596046448`).
pub fn f32_value(v: f32) -> Value {
    // The f32's shortest round-trip text, read as f64, is the decimal the user wrote.
    let shortest: f64 = v.to_string().parse().unwrap_or(f64::from(v));
    json!(shortest)
}

/// A stroke's brush and view, as `history --json` and `diff --json` print it.
pub fn stroke_json(s: &Stroke) -> Value {
    let hardness = match s.brush.kind {
        BrushKind::Soft { hardness } => json!(hardness),
        BrushKind::Hard => Value::Null,
    };
    json!({
        "brush": brush_name(s.brush.kind),
        "hardness": hardness,
        "radius": s.brush.radius,
        "color": s.brush.color.0.map(f32_value),
        "zoom": s.view.zoom,
        "samples": s.samples.len(),
    })
}

/// A stroke in one line for people: `soft brush (hardness 0.4), radius 120 px at zoom 1, 24
/// samples`.
pub fn stroke_text(s: &Stroke) -> String {
    let brush = match s.brush.kind {
        BrushKind::Hard => "hard brush".to_string(),
        BrushKind::Soft { hardness } => format!("soft brush (hardness {})", number(hardness)),
    };
    format!(
        "{brush}, radius {} px at zoom {}, {}",
        number(s.brush.radius),
        number(s.view.zoom),
        count(s.samples.len(), "sample")
    )
}

/// `v` for people: at most four significant digits, in scientific notation (`1e9`, `2.5e-7`)
/// when plain notation would be long.
pub fn number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return v.to_string();
    }
    let magnitude = v.abs();
    if (1e-3..1e6).contains(&magnitude) {
        // Four significant digits, trailing zeros dropped.
        let decimals = (3 - magnitude.log10().floor() as i32).max(0) as usize;
        let text = format!("{v:.decimals$}");
        if text.contains('.') {
            text.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            text
        }
    } else {
        let text = format!("{v:.3e}");
        let (mantissa, exponent) = text.split_once('e').unwrap_or((&text, "0"));
        let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
        format!("{mantissa}e{exponent}")
    }
}

/// `n` and the noun, plural where it must be: `1 stroke`, `2 strokes`.
pub fn count(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_for_people() {
        assert_eq!(number(1.0), "1");
        assert_eq!(number(120.0), "120");
        assert_eq!(number(0.4), "0.4");
        assert_eq!(number(0.15000000596046448), "0.15");
        assert_eq!(number(1234.5678), "1235");
        assert_eq!(number(1e9), "1e9");
        assert_eq!(number(1e20), "1e20");
        assert_eq!(number(2.5e-7), "2.5e-7");
        assert_eq!(number(-3.25), "-3.25");
        assert_eq!(number(0.0), "0");
    }

    #[test]
    fn counts_and_colours() {
        assert_eq!(count(1, "stroke"), "1 stroke");
        assert_eq!(count(0, "stroke"), "0 strokes");
        assert_eq!(f32_value(0.15).to_string(), "0.15");
        assert_eq!(f32_value(1.0).to_string(), "1.0");
    }
}
