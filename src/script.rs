//! Stroke scripts: the JSON input for headless painting, tests and benchmarks.
//!
//! ```json
//! {"version": 1,
//!  "canvas": {"width": 1000.0, "height": 1000.0, "background": [1, 1, 1, 1]},
//!  "events": [
//!    {"stroke": {"brush": {"kind": "hard", "radius": 6.0, "color": [0.9, 0.1, 0.1, 0.6]},
//!                "view": {"center": [500.0, 500.0], "zoom": 1.0, "width": 1000, "height": 1000},
//!                "points": [[100.0, 100.0], [180.5, 120.0, 0.8]]}},
//!    {"stroke": {"brush": {"kind": "soft", "radius": 40.0, "hardness": 0.3,
//!                          "color": [0.2, 0.4, 0.9, 1.0]},
//!                "view": {"center": [500.0, 500.0], "zoom": 1.0, "width": 1000, "height": 1000},
//!                "points": [[300.0, 300.0], [700.0, 320.0]]}},
//!    {"undo": 1}, {"redo": 1}, {"jump": 3}
//!  ]}
//! ```
//!
//! * A point is `[x, y]` or `[x, y, pressure]` in canvas units; pressure is in `[0, 1]` and
//!   defaults to 1.
//! * The brush radius is in screen pixels of the stroke's `view` (see [`crate::stroke`]).
//! * `undo` / `redo` take a count of at least 1; `jump` takes a snapshot id (0 is the blank
//!   canvas).
//! * Colours are straight-alpha `[r, g, b, a]`, each channel in `[0, 1]`.
//!
//! `schema/stroke-script.schema.json` describes the same format as a JSON Schema. The format is an
//! interface users' scripts rely on: fields may be added, never renamed or removed.
//!
//! Parsing goes through private "wire" types that mirror the JSON exactly (unknown fields are
//! errors) and are then converted to the model types and validated. Every error is one line that
//! names where the problem is: a JSON path such as `events[2].stroke.brush` (indices count from
//! 0) and, for errors found while reading the JSON, its line and column.

use std::fmt;
use std::io;
use std::path::{Path, PathBuf};

use glam::DVec2;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::ser::{SerializeTuple, Serializer};
use serde::{Deserialize, Serialize};

use crate::color::Rgba;
use crate::stroke::{Brush, BrushKind, Sample, Stroke, StrokeError, View};

/// The script format version this build reads and writes.
pub const SCRIPT_VERSION: u32 = 1;
/// Largest canvas width or height, in canvas units.
pub const MAX_CANVAS_SIZE: f64 = 1e9;

/// The canvas a script paints on.
#[derive(Clone, Debug, PartialEq)]
pub struct CanvasSpec {
    pub width: f64,
    pub height: f64,
    pub background: Rgba,
}

/// One step of a script, applied in order.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// Paint a stroke.
    Stroke(Stroke),
    /// Undo this many steps (at least 1).
    Undo(u32),
    /// Redo this many steps (at least 1).
    Redo(u32),
    /// Go to the snapshot with this id; 0 is the blank canvas.
    Jump(u64),
}

/// A parsed and validated stroke script.
#[derive(Clone, Debug, PartialEq)]
pub struct Script {
    pub canvas: CanvasSpec,
    pub events: Vec<Event>,
}

/// Why a script cannot be used. Each message is one line that says where the problem is.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    /// The file could not be read.
    #[error("cannot read {}: {error}", file.display())]
    Read { file: PathBuf, error: io::Error },
    /// Any error in a script read from `file`.
    #[error("{}: {error}", file.display())]
    File {
        file: PathBuf,
        error: Box<ScriptError>,
    },
    /// Invalid JSON, a missing or unknown field, or a value of the wrong type. `path` is where in
    /// the document it happened (empty at the top level); `message` is serde_json's.
    #[error("{}{message} at line {line} column {column}", path_prefix(path))]
    Json {
        path: String,
        message: String,
        line: usize,
        column: usize,
    },
    #[error("unsupported script version {0} (this build reads version {SCRIPT_VERSION})")]
    Version(u64),
    /// `field` is `width` or `height`.
    #[error(
        "canvas.{field}: {} must be finite, greater than 0 and at most {MAX_CANVAS_SIZE:e}",
        short_number(*value)
    )]
    CanvasSize { field: &'static str, value: f64 },
    #[error("canvas.background: colour {0:?} must have every channel within [0, 1]")]
    Background([f32; 4]),
    /// An `undo` or `redo` (`kind`) with a count of 0.
    #[error("events[{event}].{kind}: count must be at least 1")]
    ZeroCount { event: usize, kind: &'static str },
    /// A stroke that [`Stroke::validate`] rejects.
    #[error("{}", stroke_message(*event, error))]
    Stroke { event: usize, error: StrokeError },
}

/// `v` in plain notation when that is short, else in scientific notation (`1e300`).
fn short_number(v: f64) -> String {
    if v == 0.0 || (1e-4..1e16).contains(&v.abs()) || !v.is_finite() {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

fn path_prefix(path: &str) -> String {
    if path.is_empty() {
        String::new()
    } else {
        format!("{path}: ")
    }
}

fn stroke_message(event: usize, error: &StrokeError) -> String {
    let at = match error {
        StrokeError::Empty => {
            return format!(
                "events[{event}].stroke.points is empty: a stroke needs at least one point"
            );
        }
        StrokeError::Pressure { index, .. } => format!(".points[{index}]"),
        StrokeError::TooManySamples(_) => ".points".to_string(),
        StrokeError::NonFinite("view centre") => ".view.center".to_string(),
        StrokeError::Zoom(_) | StrokeError::ViewSize(..) => ".view".to_string(),
        StrokeError::Color(_) => ".brush.color".to_string(),
        StrokeError::Radius(_) | StrokeError::RadiusTooLarge(_) | StrokeError::Hardness(_) => {
            ".brush".to_string()
        }
        _ => String::new(),
    };
    format!("events[{event}].stroke{at}: {error}")
}

impl Script {
    /// Parses and validates a script.
    pub fn from_json(text: &str) -> Result<Script, ScriptError> {
        // A newer script may use fields this build does not know: report its version rather than
        // the first unknown field. Anything this quick look cannot read is left to the full parse,
        // which reports it with its path.
        if let Ok(probe) = serde_json::from_str::<VersionProbe>(text)
            && probe.version != u64::from(SCRIPT_VERSION)
        {
            return Err(ScriptError::Version(probe.version));
        }
        let wire = parse_wire(text)?;
        wire.into_script()
    }

    /// Reads, parses and validates the script in `path`; every error names the file.
    pub fn load(path: &Path) -> Result<Script, ScriptError> {
        let text = std::fs::read_to_string(path).map_err(|error| ScriptError::Read {
            file: path.to_path_buf(),
            error,
        })?;
        Script::from_json(&text).map_err(|error| ScriptError::File {
            file: path.to_path_buf(),
            error: Box::new(error),
        })
    }

    /// The script as pretty-printed JSON (small arrays such as points and colours on one line),
    /// ending with a newline. For a valid script, [`Script::from_json`] of the result is equal to
    /// `self`; `to_json` of that is the same text again.
    ///
    /// Numbers are written as their shortest round-trip decimals, but serde_json reads decimals
    /// exactly only with its `float_roundtrip` feature. Without it, a number with at most 15
    /// significant digits and none past the 22nd decimal place (anything typed, or generated
    /// with rounding) still comes back bit for bit; one that needs 16 or 17 digits (such as a
    /// recorded deep-zoom coordinate) may come back one or two ulps off.
    pub fn to_json(&self) -> String {
        let wire = WireScript::from_script(self);
        let mut out = Vec::new();
        let mut ser = serde_json::Serializer::with_formatter(&mut out, ScriptFormatter::default());
        wire.serialize(&mut ser)
            .expect("serializing a script to memory cannot fail");
        out.push(b'\n');
        String::from_utf8(out).expect("serde_json writes UTF-8")
    }
}

// ---------------------------------------------------------------------------------------------
// Wire types: exactly the JSON format.

#[derive(Deserialize)]
struct VersionProbe {
    version: u64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct WireScript {
    version: u32,
    canvas: WireCanvas,
    events: Vec<WireEvent>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct WireCanvas {
    width: f64,
    height: f64,
    background: [f32; 4],
}

#[derive(Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
enum WireEvent {
    Stroke(WireStroke),
    Undo(u32),
    Redo(u32),
    Jump(u64),
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct WireStroke {
    brush: WireBrush,
    view: WireView,
    points: Vec<WirePoint>,
}

#[derive(Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum WireBrush {
    Hard {
        radius: f64,
        color: [f32; 4],
    },
    Soft {
        radius: f64,
        hardness: f64,
        color: [f32; 4],
    },
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct WireView {
    center: [f64; 2],
    zoom: f64,
    width: u32,
    height: u32,
}

/// `[x, y]` or `[x, y, pressure]`.
struct WirePoint {
    x: f64,
    y: f64,
    pressure: f64,
}

impl Serialize for WirePoint {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let full = self.pressure != 1.0;
        let mut t = serializer.serialize_tuple(if full { 3 } else { 2 })?;
        t.serialize_element(&self.x)?;
        t.serialize_element(&self.y)?;
        if full {
            t.serialize_element(&self.pressure)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for WirePoint {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct PointVisitor;
        const EXPECTED: &str = "a point [x, y] or [x, y, pressure]";
        impl<'de> Visitor<'de> for PointVisitor {
            type Value = WirePoint;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(EXPECTED)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<WirePoint, A::Error> {
                let x = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(0, &self))?;
                let y = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(1, &self))?;
                let Some(pressure) = seq.next_element()? else {
                    return Ok(WirePoint {
                        x,
                        y,
                        pressure: 1.0,
                    });
                };
                let mut len = 3;
                while seq.next_element::<de::IgnoredAny>()?.is_some() {
                    len += 1;
                }
                if len > 3 {
                    return Err(de::Error::invalid_length(len, &self));
                }
                Ok(WirePoint { x, y, pressure })
            }
        }
        deserializer.deserialize_seq(PointVisitor)
    }
}

/// Parses the wire types; an error names the innermost part of the document that failed (a path
/// such as `events[2].stroke.brush`, empty at the top level) and its line and column.
fn parse_wire(text: &str) -> Result<WireScript, ScriptError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let wire = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let mut segments: Vec<_> = e.path().iter().cloned().collect();
        let inner = e.into_inner();
        // An unknown field is a fault of the object that holds it; the message names the field.
        if let Some(serde_path_to_error::Segment::Map { key }) = segments.last()
            && inner
                .to_string()
                .starts_with(&format!("unknown field `{key}`"))
        {
            segments.pop();
        }
        json_error(json_path(&segments), &inner)
    })?;
    de.end().map_err(|e| json_error(String::new(), &e))?;
    Ok(wire)
}

/// `events[2].stroke.brush`: keys joined by dots, list indices in brackets.
fn json_path(segments: &[serde_path_to_error::Segment]) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for segment in segments {
        match segment {
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key: name } | Segment::Enum { variant: name } => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(name);
            }
            Segment::Unknown => out.push_str(if out.is_empty() { "?" } else { ".?" }),
        }
    }
    out
}

fn json_error(path: String, e: &serde_json::Error) -> ScriptError {
    let full = e.to_string();
    let suffix = format!(" at line {} column {}", e.line(), e.column());
    let message = full.strip_suffix(&suffix).unwrap_or(&full).to_string();
    ScriptError::Json {
        path,
        message,
        line: e.line(),
        column: e.column(),
    }
}

// ---------------------------------------------------------------------------------------------
// Conversion between the wire and model types, with validation.

impl WireScript {
    fn into_script(self) -> Result<Script, ScriptError> {
        if self.version != SCRIPT_VERSION {
            return Err(ScriptError::Version(self.version.into()));
        }
        let c = self.canvas;
        for (field, value) in [("width", c.width), ("height", c.height)] {
            if !(value.is_finite() && value > 0.0 && value <= MAX_CANVAS_SIZE) {
                return Err(ScriptError::CanvasSize { field, value });
            }
        }
        let background = Rgba(c.background);
        if !background.is_valid() {
            return Err(ScriptError::Background(c.background));
        }
        let canvas = CanvasSpec {
            width: c.width,
            height: c.height,
            background,
        };
        let events = self
            .events
            .into_iter()
            .enumerate()
            .map(|(event, e)| e.into_event(event))
            .collect::<Result<_, _>>()?;
        Ok(Script { canvas, events })
    }

    fn from_script(script: &Script) -> WireScript {
        let c = &script.canvas;
        WireScript {
            version: SCRIPT_VERSION,
            canvas: WireCanvas {
                width: c.width,
                height: c.height,
                background: c.background.0,
            },
            events: script.events.iter().map(WireEvent::from_event).collect(),
        }
    }
}

impl WireEvent {
    fn into_event(self, event: usize) -> Result<Event, ScriptError> {
        Ok(match self {
            WireEvent::Stroke(s) => {
                let stroke = s.into_stroke();
                stroke
                    .validate()
                    .map_err(|error| ScriptError::Stroke { event, error })?;
                Event::Stroke(stroke)
            }
            WireEvent::Undo(0) => {
                return Err(ScriptError::ZeroCount {
                    event,
                    kind: "undo",
                });
            }
            WireEvent::Redo(0) => {
                return Err(ScriptError::ZeroCount {
                    event,
                    kind: "redo",
                });
            }
            WireEvent::Undo(n) => Event::Undo(n),
            WireEvent::Redo(n) => Event::Redo(n),
            WireEvent::Jump(id) => Event::Jump(id),
        })
    }

    fn from_event(event: &Event) -> WireEvent {
        match event {
            Event::Stroke(s) => WireEvent::Stroke(WireStroke::from_stroke(s)),
            Event::Undo(n) => WireEvent::Undo(*n),
            Event::Redo(n) => WireEvent::Redo(*n),
            Event::Jump(id) => WireEvent::Jump(*id),
        }
    }
}

impl WireStroke {
    fn into_stroke(self) -> Stroke {
        let brush = match self.brush {
            WireBrush::Hard { radius, color } => Brush {
                kind: BrushKind::Hard,
                radius,
                color: Rgba(color),
            },
            WireBrush::Soft {
                radius,
                hardness,
                color,
            } => Brush {
                kind: BrushKind::Soft { hardness },
                radius,
                color: Rgba(color),
            },
        };
        let v = self.view;
        let view = View {
            center: DVec2::from_array(v.center),
            zoom: v.zoom,
            width: v.width,
            height: v.height,
        };
        let samples = self
            .points
            .iter()
            .map(|p| Sample::with_pressure(p.x, p.y, p.pressure))
            .collect();
        Stroke {
            brush,
            view,
            samples,
        }
    }

    fn from_stroke(s: &Stroke) -> WireStroke {
        let (radius, color) = (s.brush.radius, s.brush.color.0);
        let brush = match s.brush.kind {
            BrushKind::Hard => WireBrush::Hard { radius, color },
            BrushKind::Soft { hardness } => WireBrush::Soft {
                radius,
                hardness,
                color,
            },
        };
        let v = &s.view;
        WireStroke {
            brush,
            view: WireView {
                center: v.center.to_array(),
                zoom: v.zoom,
                width: v.width,
                height: v.height,
            },
            points: s
                .samples
                .iter()
                .map(|p| WirePoint {
                    x: p.pos.x,
                    y: p.pos.y,
                    pressure: p.pressure,
                })
                .collect(),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Output.

/// Pretty-prints like serde_json's `PrettyFormatter` (two-space indent), except that an array
/// whose first element is a number or string stays on one line (`[100.0, 120.5, 0.8]`).
#[derive(Default)]
struct ScriptFormatter {
    stack: Vec<Frame>,
}

enum Frame {
    Object {
        empty: bool,
    },
    Array {
        inline: Option<bool>,
        pending: Option<bool>,
    },
}

impl ScriptFormatter {
    fn indent<W: ?Sized + io::Write>(&self, w: &mut W, depth: usize) -> io::Result<()> {
        w.write_all(b"\n")?;
        for _ in 0..depth {
            w.write_all(b"  ")?;
        }
        Ok(())
    }

    /// Called before every value: writes the separator an array element needs, deciding the
    /// array's layout at its first element.
    fn value<W: ?Sized + io::Write>(&mut self, w: &mut W, container: bool) -> io::Result<()> {
        let depth = self.stack.len();
        let Some(Frame::Array { inline, pending }) = self.stack.last_mut() else {
            return Ok(());
        };
        let Some(first) = pending.take() else {
            return Ok(());
        };
        let inline = *inline.get_or_insert(!container);
        if inline {
            if !first {
                w.write_all(b", ")?;
            }
            Ok(())
        } else {
            if !first {
                w.write_all(b",")?;
            }
            self.indent(w, depth)
        }
    }
}

macro_rules! scalar {
    ($($name:ident: $t:ty),*) => {$(
        fn $name<W: ?Sized + io::Write>(&mut self, w: &mut W, value: $t) -> io::Result<()> {
            self.value(w, false)?;
            serde_json::ser::CompactFormatter.$name(w, value)
        }
    )*};
}

impl serde_json::ser::Formatter for ScriptFormatter {
    scalar!(write_bool: bool, write_i8: i8, write_i16: i16, write_i32: i32, write_i64: i64,
        write_i128: i128, write_u8: u8, write_u16: u16, write_u32: u32, write_u64: u64,
        write_u128: u128, write_f32: f32, write_f64: f64, write_number_str: &str);

    fn write_null<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.value(w, false)?;
        w.write_all(b"null")
    }

    fn begin_string<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.value(w, false)?;
        w.write_all(b"\"")
    }

    fn begin_array<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.value(w, true)?;
        self.stack.push(Frame::Array {
            inline: None,
            pending: None,
        });
        w.write_all(b"[")
    }

    fn begin_array_value<W: ?Sized + io::Write>(
        &mut self,
        _: &mut W,
        first: bool,
    ) -> io::Result<()> {
        if let Some(Frame::Array { pending, .. }) = self.stack.last_mut() {
            *pending = Some(first);
        }
        Ok(())
    }

    fn end_array_value<W: ?Sized + io::Write>(&mut self, _: &mut W) -> io::Result<()> {
        Ok(())
    }

    fn end_array<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        if let Some(Frame::Array {
            inline: Some(false),
            ..
        }) = self.stack.pop()
        {
            self.indent(w, self.stack.len())?;
        }
        w.write_all(b"]")
    }

    fn begin_object<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.value(w, true)?;
        self.stack.push(Frame::Object { empty: true });
        w.write_all(b"{")
    }

    fn begin_object_key<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        if let Some(Frame::Object { empty }) = self.stack.last_mut() {
            *empty = false;
        }
        if !first {
            w.write_all(b",")?;
        }
        self.indent(w, self.stack.len())
    }

    fn end_object_key<W: ?Sized + io::Write>(&mut self, _: &mut W) -> io::Result<()> {
        Ok(())
    }

    fn begin_object_value<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        w.write_all(b": ")
    }

    fn end_object_value<W: ?Sized + io::Write>(&mut self, _: &mut W) -> io::Result<()> {
        Ok(())
    }

    fn end_object<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        if let Some(Frame::Object { empty: false }) = self.stack.pop() {
            self.indent(w, self.stack.len())?;
        }
        w.write_all(b"}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The format's example (the README's, ending with a jump to snapshot 3), shared with
    /// `tests/it/script_examples.rs`.
    const PROMPT_EXAMPLE: &str = include_str!("../tests/it/script-example.json");

    fn view() -> View {
        View {
            center: DVec2::new(500.0, 500.0),
            zoom: 1.0,
            width: 1000,
            height: 1000,
        }
    }

    fn err(text: &str) -> String {
        match Script::from_json(text) {
            Ok(s) => panic!("expected an error, parsed {s:?}"),
            Err(e) => e.to_string(),
        }
    }

    /// The prompt example with `from` replaced by `to` (which must occur exactly once).
    fn edited(from: &str, to: &str) -> String {
        assert_eq!(PROMPT_EXAMPLE.matches(from).count(), 1, "{from}");
        PROMPT_EXAMPLE.replace(from, to)
    }

    #[test]
    fn parses_the_documented_example() {
        let s = Script::from_json(PROMPT_EXAMPLE).unwrap();
        assert_eq!(
            s.canvas,
            CanvasSpec {
                width: 1000.0,
                height: 1000.0,
                background: Rgba::WHITE
            }
        );
        let expected = vec![
            Event::Stroke(Stroke {
                brush: Brush {
                    kind: BrushKind::Hard,
                    radius: 6.0,
                    color: Rgba::new(0.9, 0.1, 0.1, 0.6),
                },
                view: view(),
                samples: vec![
                    Sample::new(100.0, 100.0),
                    Sample::with_pressure(180.5, 120.0, 0.8),
                ],
            }),
            Event::Stroke(Stroke {
                brush: Brush {
                    kind: BrushKind::Soft { hardness: 0.3 },
                    radius: 40.0,
                    color: Rgba::new(0.2, 0.4, 0.9, 1.0),
                },
                view: view(),
                samples: vec![Sample::new(300.0, 300.0), Sample::new(700.0, 320.0)],
            }),
            Event::Undo(1),
            Event::Redo(1),
            Event::Jump(3),
        ];
        assert_eq!(s.events, expected);
        let Event::Stroke(first) = &s.events[0] else {
            unreachable!()
        };
        assert_eq!(first.samples[0].pressure, 1.0);
        assert_eq!(first.samples[1].pressure, 0.8);
    }

    #[test]
    fn to_json_round_trips() {
        let s = Script::from_json(PROMPT_EXAMPLE).unwrap();
        let json = s.to_json();
        assert_eq!(Script::from_json(&json).unwrap(), s);
        // Stable: writing the re-read script gives the same text.
        assert_eq!(Script::from_json(&json).unwrap().to_json(), json);
        assert!(json.contains("\"points\": [\n"), "{json}");
        assert!(json.contains("[180.5, 120.0, 0.8]"), "{json}");
        assert!(json.contains("[100.0, 100.0],\n"), "{json}");
        assert!(json.contains("\"color\": [0.9, 0.1, 0.1, 0.6]"), "{json}");
        assert!(json.contains("\"kind\": \"soft\""), "{json}");
        assert!(json.ends_with("}\n"));
    }

    #[test]
    fn empty_events_round_trip() {
        let s = Script {
            canvas: CanvasSpec {
                width: 10.0,
                height: 20.5,
                background: Rgba::TRANSPARENT,
            },
            events: vec![],
        };
        let json = s.to_json();
        assert!(json.contains("\"events\": []"), "{json}");
        assert_eq!(Script::from_json(&json).unwrap(), s);
    }

    #[test]
    fn missing_field_names_the_path_and_position() {
        let e = err(&edited(
            r#""kind": "hard", "radius": 6.0, "#,
            r#""kind": "hard", "#,
        ));
        assert!(
            e.starts_with("events[0].stroke.brush: missing field `radius` at line 4"),
            "{e}"
        );
        let e = err(&edited(
            r#""zoom": 1.0, "width": 1000, "height": 1000},
               "points": [[300.0"#,
            r#""zoom": 1.0, "width": 1000},
               "points": [[300.0"#,
        ));
        assert!(
            e.starts_with("events[1].stroke.view: missing field `height` at line"),
            "{e}"
        );
        let e =
            err(r#"{"version": 1, "canvas": {"width": 1, "height": 1, "background": [1,1,1,1]}}"#);
        assert!(
            e.starts_with("missing field `events` at line 1 column"),
            "{e}"
        );
    }

    #[test]
    fn unknown_things_are_errors() {
        let e = err(&edited(r#""kind": "hard""#, r#""kind": "spray""#));
        assert!(
            e.contains("events[0].stroke.brush.kind: unknown variant `spray`"),
            "{e}"
        );
        assert!(e.contains("expected `hard` or `soft`"), "{e}");
        let e = err(&edited(r#"{"jump": 3}"#, r#"{"paint": 3}"#));
        assert!(e.contains("events[4]: unknown variant `paint`"), "{e}");
        let e = err(&edited(
            r#""zoom": 1.0, "width": 1000, "height": 1000},
               "points": [[300.0"#,
            r#""zoom": 1.0, "width": 1000, "height": 1000, "dpi": 2},
               "points": [[300.0"#,
        ));
        assert!(
            e.contains("events[1].stroke.view: unknown field `dpi`"),
            "{e}"
        );
        let e = err(&edited(
            r#""kind": "hard", "radius": 6.0"#,
            r#""kind": "hard", "hardness": 1, "radius": 6.0"#,
        ));
        assert!(
            e.contains("events[0].stroke.brush: unknown field `hardness`"),
            "{e}"
        );
        let e = err(&edited(r#"{"undo": 1}"#, r#"{"undo": 1, "redo": 1}"#));
        assert!(e.starts_with("events[2]: "), "{e}");
        let e = err(&edited(
            r#""version": 1,"#,
            r#""version": 1, "author": "me","#,
        ));
        assert!(e.starts_with("unknown field `author`"), "{e}");
    }

    #[test]
    fn version_is_checked_first() {
        let e = err(&edited(
            r#""version": 1,"#,
            r#""version": 2, "layers": [],"#,
        ));
        assert_eq!(
            e,
            "unsupported script version 2 (this build reads version 1)"
        );
        let e = err(&edited(r#""version": 1,"#, ""));
        assert!(e.starts_with("missing field `version`"), "{e}");
        let e = err(&edited(r#""version": 1,"#, r#""version": "1","#));
        assert!(e.contains("invalid type: string \"1\""), "{e}");
    }

    #[test]
    fn invalid_strokes_name_the_event() {
        let e = err(&edited(r#""radius": 40.0"#, r#""radius": 0"#));
        assert_eq!(
            e,
            "events[1].stroke.brush: brush radius 0 px must be finite and greater than 0"
        );
        let e = err(&edited("[[300.0, 300.0], [700.0, 320.0]]", "[]"));
        assert_eq!(
            e,
            "events[1].stroke.points is empty: a stroke needs at least one point"
        );
        let e = err(&edited("[180.5, 120.0, 0.8]", "[180.5, 120.0, 1.5]"));
        assert_eq!(
            e,
            "events[0].stroke.points[1]: sample 1 pressure 1.5 is outside [0, 1]"
        );
        let e = err(&edited(r#""hardness": 0.3"#, r#""hardness": 2"#));
        assert!(
            e.starts_with("events[1].stroke.brush: soft brush hardness 2"),
            "{e}"
        );
        let e = err(&edited("[0.9, 0.1, 0.1, 0.6]", "[0.9, 0.1, 0.1, 1e300]"));
        assert!(
            e.starts_with("events[0].stroke.brush.color: brush colour"),
            "{e}"
        );
        let e = err(&edited(
            r#""zoom": 1.0, "width": 1000, "height": 1000},
               "points": [[300.0"#,
            r#""zoom": 1e20, "width": 1000, "height": 1000},
               "points": [[300.0"#,
        ));
        assert!(
            e.starts_with("events[1].stroke.view: zoom 1e20 is outside"),
            "{e}"
        );
        let e = err(&edited(r#"{"undo": 1}"#, r#"{"undo": 0}"#));
        assert_eq!(e, "events[2].undo: count must be at least 1");
    }

    #[test]
    fn malformed_points() {
        let e = err(&edited("[100.0, 100.0]", "[100.0]"));
        assert!(
            e.contains("events[0].stroke.points[0]: invalid length 1, expected a point [x, y] or [x, y, pressure]"),
            "{e}"
        );
        let e = err(&edited("[100.0, 100.0]", "[100.0, 1, 1, 1]"));
        assert!(e.contains("points[0]: invalid length 4"), "{e}");
        let e = err(&edited("[100.0, 100.0]", r#"{"x": 1}"#));
        assert!(e.contains("points[0]: invalid type: map"), "{e}");
    }

    #[test]
    fn huge_numbers_are_clear_errors() {
        // serde_json rejects numbers that overflow f64 rather than reading infinity.
        let e = err(&edited("[100.0, 100.0]", "[1e400, 100.0]"));
        assert!(
            e.starts_with("events[0].stroke.points[0][0]: number out of range at line 6"),
            "{e}"
        );
        let e = err(&edited(r#""width": 1000.0"#, r#""width": -1e400"#));
        assert!(
            e.starts_with("canvas.width: number out of range at line 2"),
            "{e}"
        );
        let e = err(&edited(r#""width": 1000.0"#, r#""width": 1e300"#));
        assert_eq!(
            e,
            "canvas.width: 1e300 must be finite, greater than 0 and at most 1e9"
        );
        let e = err(&edited(r#""height": 1000.0"#, r#""height": 0"#));
        assert_eq!(
            e,
            "canvas.height: 0 must be finite, greater than 0 and at most 1e9"
        );
        // A colour channel that overflows f32 is rejected while parsing (serde_json's exact
        // float parsing reports it as out of range).
        let e = err(&edited("[1, 1, 1, 1]", "[1, 1, 1e300, 1]"));
        assert!(
            e.starts_with("canvas") && e.contains("number out of range at line 2"),
            "{e}"
        );
        let e = err(&edited("\"jump\": 3", "\"jump\": 1e30"));
        assert!(
            e.contains("events[4].jump: invalid type: floating point"),
            "{e}"
        );
        let e = err(&edited("\"jump\": 3", "\"jump\": NaN"));
        assert!(e.contains("events[4].jump: expected value at line"), "{e}");
    }

    #[test]
    fn syntax_errors_have_a_position() {
        let e = err(&format!("{PROMPT_EXAMPLE} x"));
        assert_eq!(e, "trailing characters at line 11 column 5");
        let e = err(&PROMPT_EXAMPLE.replace("[[300.0, 300.0], [700.0", "[[300.0, 300.0] [700.0"));
        // The separator belongs to the list, not to either element.
        assert_eq!(
            e,
            "events[1].stroke.points: expected `,` or `]` at line 9 column 42"
        );
        let e = err("");
        assert_eq!(e, "EOF while parsing a value at line 1 column 0");
        let e = err(&PROMPT_EXAMPLE[..300]);
        assert!(e.contains("EOF while parsing"), "{e}");
    }

    #[test]
    fn load_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.json");
        std::fs::write(&path, edited(r#""radius": 40.0"#, r#""radius": 0"#)).unwrap();
        let e = Script::load(&path).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "{}: events[1].stroke.brush: brush radius 0 px must be finite and greater than 0",
                path.display()
            )
        );
        let e = Script::load(&dir.path().join("missing.json"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("cannot read ") && e.contains("missing.json: "),
            "{e}"
        );
        std::fs::write(&path, PROMPT_EXAMPLE).unwrap();
        assert_eq!(
            Script::load(&path).unwrap(),
            Script::from_json(PROMPT_EXAMPLE).unwrap()
        );
    }

    mod props {
        use super::*;
        use proptest::prelude::*;

        fn sample() -> impl Strategy<Value = Sample> {
            let coord = prop_oneof![
                -1e9..1e9f64,
                // Deep-zoom coordinates: tiny offsets from one point, every bit significant.
                (0.0..1.0f64, -12i32..0).prop_map(|(f, e)| 500.0 + (f - 0.5) * 10f64.powi(e)),
            ];
            (coord.clone(), coord, prop_oneof![Just(1.0), 0.0..=1.0f64])
                .prop_map(|(x, y, p)| Sample::with_pressure(x, y, p))
        }

        fn stroke() -> impl Strategy<Value = Stroke> {
            (
                prop_oneof![
                    Just(BrushKind::Hard),
                    (0.0..=1.0f64).prop_map(|h| BrushKind::Soft { hardness: h })
                ],
                1e-6..1e7f64,
                proptest::array::uniform4(0.0..=1.0f32),
                (
                    -1e9..1e9f64,
                    -1e9..1e9f64,
                    -9.0..13.0f64,
                    1..=65536u32,
                    1..=65536u32,
                ),
                proptest::collection::vec(sample(), 1..20),
            )
                .prop_map(
                    |(kind, radius, color, (cx, cy, z, width, height), samples)| Stroke {
                        brush: Brush {
                            kind,
                            radius,
                            color: Rgba(color),
                        },
                        view: View {
                            center: DVec2::new(cx, cy),
                            zoom: 10f64.powf(z),
                            width,
                            height,
                        },
                        samples,
                    },
                )
        }

        fn script() -> impl Strategy<Value = Script> {
            let event = prop_oneof![
                4 => stroke().prop_map(Event::Stroke),
                1 => (1..=u32::MAX).prop_map(Event::Undo),
                1 => (1..=u32::MAX).prop_map(Event::Redo),
                1 => any::<u64>().prop_map(Event::Jump),
            ];
            (
                1e-6..=1e9f64,
                1e-6..=1e9f64,
                proptest::array::uniform4(0.0..=1.0f32),
                proptest::collection::vec(event, 0..8),
            )
                .prop_map(|(width, height, bg, events)| Script {
                    canvas: CanvasSpec {
                        width,
                        height,
                        background: Rgba(bg),
                    },
                    events,
                })
        }

        /// Calls `f` on every f64 in the script.
        fn each_f64(s: &mut Script, f: &mut impl FnMut(&mut f64)) {
            f(&mut s.canvas.width);
            f(&mut s.canvas.height);
            for e in &mut s.events {
                if let Event::Stroke(st) = e {
                    f(&mut st.brush.radius);
                    if let BrushKind::Soft { hardness } = &mut st.brush.kind {
                        f(hardness);
                    }
                    f(&mut st.view.center.x);
                    f(&mut st.view.center.y);
                    f(&mut st.view.zoom);
                    for p in &mut st.samples {
                        f(&mut p.pos.x);
                        f(&mut p.pos.y);
                        f(&mut p.pressure);
                    }
                }
            }
        }

        fn floats(s: &Script) -> Vec<f64> {
            let mut out = vec![];
            each_f64(&mut s.clone(), &mut |v| out.push(*v));
            out
        }

        /// `v` rounded to at most 15 significant digits and 22 decimal places.
        fn round_decimal(v: f64) -> f64 {
            if v == 0.0 {
                return v;
            }
            let e = v.abs().log10().floor() as i32;
            let digits = (e + 22).min(14);
            if digits < 0 {
                0.0
            } else {
                format!("{v:.0$e}", digits as usize).parse().unwrap()
            }
        }

        fn is_valid(s: &Script) -> bool {
            s.events
                .iter()
                .all(|e| !matches!(e, Event::Stroke(st) if st.validate().is_err()))
        }

        /// Whether serde_json reads every shortest round-trip decimal back exactly (only with its
        /// `float_roundtrip` feature; see `Script::to_json`).
        fn serde_json_reads_floats_exactly() -> bool {
            serde_json::from_str::<f64>("500.00000000208587").ok() == Some(500.00000000208587)
        }

        proptest! {
            /// Numbers with at most 15 significant digits and none beyond the 22nd decimal place
            /// (anything typed, or generated with rounding) come back bit for bit.
            #[test]
            fn scripts_round_trip_bit_for_bit(mut s in script()) {
                each_f64(&mut s, &mut |v| *v = round_decimal(*v));
                prop_assume!(is_valid(&s));
                let json = s.to_json();
                let back = Script::from_json(&json).unwrap();
                prop_assert_eq!(&back, &s);
                prop_assert_eq!(back.to_json(), json);
            }

            /// Full-precision numbers come back bit for bit where serde_json parses exactly, and
            /// otherwise within two ulps.
            #[test]
            fn full_precision_scripts_round_trip(s in script()) {
                prop_assume!(is_valid(&s));
                let back = Script::from_json(&s.to_json()).unwrap();
                if serde_json_reads_floats_exactly() {
                    prop_assert_eq!(&back, &s);
                }
                let mut skeleton = (s.clone(), back.clone());
                each_f64(&mut skeleton.0, &mut |v| *v = 0.0);
                each_f64(&mut skeleton.1, &mut |v| *v = 0.0);
                prop_assert_eq!(skeleton.0, skeleton.1);
                for (a, b) in floats(&s).into_iter().zip(floats(&back)) {
                    let ulps = (a.to_bits() as i64 - b.to_bits() as i64).abs();
                    prop_assert!(ulps <= 2, "{} came back as {}", a, b);
                }
            }
        }
    }
}
