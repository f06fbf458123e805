//! Soak harness (issue 6, item 2): a seeded random mix of strokes, undo, redo, jump, save and
//! load, with degenerate input on purpose, checking every invariant after every step.
//!
//! ```text
//! cargo test --test it soak::soak                          # the default: 400 strokes, seed 1 (about 30 s)
//! SEED=7 STROKES=100000 cargo test --release --test it soak::soak -- --nocapture
//! ```
//!
//! Environment:
//! * `SEED` (default 1) and `STROKES` (default 400): the run is a function of these two only.
//! * `SOAK_DOC_STROKES` (default 250): a document is started afresh (a new blank canvas, of a
//!   size drawn from a small list) after at most this many strokes, because geometry grows
//!   quadratically with overlap; so a long run is many documents.
//! * `SOAK_SECONDS`: stop early after this much wall time (the run reports how far it got).
//! * `SOAK_SHRINK` (default 1): on a failure, drop earlier strokes one run at a time while the
//!   failure persists, to get a small reproduction.
//! * `SOAK_WATCHDOG` (default 600 s; 0 turns it off): a step that takes longer is taken for a
//!   hang: the stroke it was painting is written as a script (`seedN-stepM-hang.json`, the
//!   document's strokes plus that stroke) and the process aborts, so a hang is reproducible
//!   instead of a process that stops reporting.
//!
//! Each step is one of: a valid stroke (plain, or one of the degenerate kinds below), a stroke
//! with a NaN or infinite value injected (it must be rejected with an error and the document
//! left exactly as it was), undo, redo, jump, or save and load through `tripaint::io` (the
//! loaded history must have the same snapshots and an equal current snapshot). After every step
//! the current snapshot passes `Canvas::check`.
//!
//! Degenerate kinds: a single sample, repeated samples, thousands of samples within one pixel,
//! radius near the 0.5 px minimum, radius 10^6 px (covers everything), samples outside the
//! canvas, strokes wholly outside, strokes along the canvas border, strokes exactly through
//! existing points, strokes along existing boundary edges (their two end points as consecutive
//! samples), pressure 0, zooms 10^0 to 10^12.
//!
//! A failure is printed with its seed and step, and the document's strokes (the path from the
//! blank canvas to the failing snapshot, plus the failing stroke) are written as a stroke
//! script under `out/soak/` (`tripaint paint` replays it). Every failure found becomes a plain
//! regression test at the end of this file.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use glam::DVec2;
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::history::History;
use tripaint::script::{CanvasSpec, Event, Script};
use tripaint::stroke::{Brush, BrushKind, Sample, Stroke, View};

use tripaint::testing::Rng;

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    match std::env::var(name) {
        Ok(v) => v
            .parse()
            .unwrap_or_else(|_| panic!("{name}={v} is not a valid value")),
        Err(_) => default,
    }
}

/// Canvas sizes a document is drawn on.
const SIZES: [(f64, f64); 5] = [
    (1000.0, 1000.0),
    (1000.0, 1000.0),
    (640.0, 480.0),
    (1500.0, 300.0),
    (10.0, 10.0),
];

/// The degenerate (and plain) kinds of valid stroke, with their weights.
const KINDS: [(&str, u32); 14] = [
    ("plain", 40),
    ("single", 5),
    ("repeated", 4),
    ("pixel-cloud", 2),
    ("thin", 5),
    ("huge", 1),
    ("partly-outside", 5),
    ("outside", 3),
    ("border", 5),
    ("corner", 2),
    ("through-points", 6),
    ("along-boundary", 6),
    ("pressure-zero", 2),
    ("dense", 2),
];

/// A random point exactly on the canvas border, and the outward normal of its side.
fn border_point(rng: &mut Rng, size: DVec2) -> (DVec2, DVec2) {
    let t = rng.range(0.0, 1.0);
    match rng.below(4) {
        0 => (DVec2::new(0.0, t * size.y), DVec2::NEG_X),
        1 => (DVec2::new(size.x, t * size.y), DVec2::X),
        2 => (DVec2::new(t * size.x, 0.0), DVec2::NEG_Y),
        _ => (DVec2::new(t * size.x, size.y), DVec2::Y),
    }
}

/// A random valid stroke of a random kind, on `canvas`.
fn random_stroke(rng: &mut Rng, canvas: &Canvas) -> (Stroke, &'static str) {
    let weights: Vec<u32> = KINDS.iter().map(|k| k.1).collect();
    let kind = KINDS[rng.weighted(&weights)].0;
    let size = canvas.size();
    let exp = if rng.chance(0.6) {
        0
    } else {
        1 + rng.below(12) as i32
    };
    let mut zoom = 10f64.powi(exp);
    let random_point =
        |rng: &mut Rng| DVec2::new(rng.range(-0.1, 1.1) * size.x, rng.range(-0.1, 1.1) * size.y);
    let existing_point = |rng: &mut Rng| {
        // Ids have gaps where strokes removed points: the `i`-th point in id order.
        let n = canvas.points().len();
        let i = rng.below(n);
        *canvas.points().values().nth(i).expect("a point")
    };
    // Where the stroke is: a random spot, mostly; deep strokes often on existing points so they
    // land on earlier geometry.
    let mut center = if exp > 0 && rng.chance(0.7) {
        existing_point(rng)
    } else {
        random_point(rng)
    };
    let mut radius = rng.range(2.0, 40.0);
    let offset = |rng: &mut Rng, zoom: f64| {
        DVec2::new(rng.range(-120.0, 120.0), rng.range(-120.0, 120.0)) / zoom
    };
    let pressure = |rng: &mut Rng| {
        if rng.chance(0.5) {
            1.0
        } else {
            rng.range(0.2, 1.0)
        }
    };
    let polyline = |rng: &mut Rng, center: DVec2, zoom: f64, n: usize| -> Vec<Sample> {
        (0..n)
            .map(|_| {
                let p = center + offset(rng, zoom);
                Sample::with_pressure(p.x, p.y, pressure(rng))
            })
            .collect()
    };
    let samples: Vec<Sample> = match kind {
        "single" => vec![Sample::with_pressure(center.x, center.y, pressure(rng))],
        "repeated" => {
            let p = center + offset(rng, zoom);
            let mut s = {
                let n = 1 + rng.below(3);
                polyline(rng, center, zoom, n)
            };
            let k = rng.below(s.len() + 1);
            let copies = 2 + rng.below(50);
            s.splice(k..k, std::iter::repeat_n(Sample::new(p.x, p.y), copies));
            s
        }
        "pixel-cloud" => {
            let n = 1000 + rng.below(4000);
            (0..n)
                .map(|_| {
                    let d = DVec2::new(rng.range(0.0, 1.0), rng.range(0.0, 1.0)) / zoom;
                    Sample::with_pressure(center.x + d.x, center.y + d.y, pressure(rng))
                })
                .collect()
        }
        "thin" => {
            radius = rng.range(0.3, 0.8);
            {
                let n = 1 + rng.below(8);
                polyline(rng, center, zoom, n)
            }
        }
        "huge" => {
            radius = 1e6;
            {
                let n = 1 + rng.below(3);
                polyline(rng, center, zoom, n)
            }
        }
        "partly-outside" => {
            // From just outside one side of the canvas to just inside it.
            let (b, out) = border_point(rng, size);
            let along = DVec2::new(-out.y, out.x);
            let outside = b + out * rng.range(1.0, 100.0) / zoom;
            let inside =
                b - out * rng.range(1.0, 100.0) / zoom + along * rng.range(-50.0, 50.0) / zoom;
            center = b;
            vec![
                Sample::new(outside.x, outside.y),
                Sample::new(inside.x, inside.y),
            ]
        }
        "outside" => {
            zoom = 1.0;
            center = DVec2::new(
                -200.0 - rng.range(0.0, 500.0),
                rng.range(-500.0, size.y + 500.0),
            );
            if rng.chance(0.5) {
                center = DVec2::new(size.x, size.y) - center;
            }
            {
                let n = 1 + rng.below(6);
                polyline(rng, center, 1e3, n)
            }
        }
        "border" => {
            // Samples exactly on one border line, a few px apart.
            let (b, out) = border_point(rng, size);
            let along = DVec2::new(-out.y, out.x).abs();
            center = b;
            let n = 2 + rng.below(6);
            let mut p = b;
            (0..n)
                .map(|_| {
                    let s = Sample::new(p.x, p.y);
                    p += along * rng.range(-60.0, 60.0) / zoom;
                    p = p.clamp(DVec2::ZERO, size);
                    s
                })
                .collect()
        }
        "corner" => {
            let c = DVec2::new(
                if rng.chance(0.5) { 0.0 } else { size.x },
                if rng.chance(0.5) { 0.0 } else { size.y },
            );
            center = c;
            let mut s = vec![Sample::new(c.x, c.y)];
            s.extend({
                let n = rng.below(3);
                polyline(rng, c, zoom, n)
            });
            s
        }
        "through-points" => {
            // Through consecutive point ids (neighbours along a contour, mostly), at a zoom that
            // makes the polyline at most a few hundred px long.
            let n = canvas.points().len();
            let first = rng.below(n);
            let k = 1 + rng.below(5);
            let pts: Vec<DVec2> = canvas
                .points()
                .values()
                .skip(first)
                .take(k)
                .copied()
                .collect();
            center = pts[0];
            let extent = pts
                .iter()
                .map(|p| (*p - center).length())
                .fold(0.0, f64::max);
            if extent > 0.0 {
                zoom = zoom.min(300.0 / extent).max(1e-3);
            }
            pts.iter()
                .map(|p| Sample::with_pressure(p.x, p.y, pressure(rng)))
                .collect()
        }
        "along-boundary" => {
            let edges = canvas.edges();
            let k = rng.below(edges.len());
            let (a, b) = edges.iter().nth(k).expect("a canvas has boundary edges");
            let (pa, pb) = (canvas.points()[&a], canvas.points()[&b]);
            let len = (pb - pa).length();
            if len > 0.0 {
                zoom = zoom.min(400.0 / len).max(1e-3);
            }
            center = pa;
            radius = rng.range(1.0, 20.0);
            let mut s = vec![Sample::new(pa.x, pa.y), Sample::new(pb.x, pb.y)];
            if rng.chance(0.3) {
                s.push(Sample::new(pa.x, pa.y));
            }
            s
        }
        "pressure-zero" => {
            let mut s = {
                let n = 2 + rng.below(5);
                polyline(rng, center, zoom, n)
            };
            let k = rng.below(s.len());
            s[k].pressure = 0.0;
            if rng.chance(0.3) {
                for x in &mut s {
                    x.pressure = 0.0;
                }
            }
            s
        }
        "dense" => {
            // Many samples along a short path, like a slow pen.
            let a = center;
            let b = center + offset(rng, zoom);
            let n = 50 + rng.below(400);
            (0..n)
                .map(|i| {
                    let p = a.lerp(b, i as f64 / (n - 1) as f64);
                    Sample::with_pressure(p.x, p.y, pressure(rng))
                })
                .collect()
        }
        _ => {
            let n = 1 + rng.below(9);
            polyline(rng, center, zoom, n)
        }
    };
    let kind_of_brush = match rng.below(5) {
        0 | 1 => BrushKind::Hard,
        2 => BrushKind::Soft { hardness: 0.0 },
        3 => BrushKind::Soft {
            hardness: rng.range(0.0, 1.0),
        },
        _ => BrushKind::Soft {
            hardness: if rng.chance(0.5) { 1.0 } else { 0.95 },
        },
    };
    let alpha = match rng.below(6) {
        0 => 0.0,
        1 | 2 => 1.0,
        _ => rng.range(0.05, 1.0) as f32,
    };
    let color = Rgba::new(
        rng.range(0.0, 1.0) as f32,
        rng.range(0.0, 1.0) as f32,
        rng.range(0.0, 1.0) as f32,
        alpha,
    );
    let view = View {
        center,
        zoom,
        width: 200 + rng.below(1000) as u32,
        height: 200 + rng.below(1000) as u32,
    };
    let stroke = Stroke {
        brush: Brush {
            kind: kind_of_brush,
            radius,
            color,
        },
        view,
        samples,
    };
    (stroke, kind)
}

/// `stroke` with one NaN or infinite value put in a random place, and where.
fn poisoned(rng: &mut Rng, mut stroke: Stroke) -> (Stroke, &'static str) {
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][rng.below(3)];
    let i = rng.below(stroke.samples.len());
    let what = match rng.below(9) {
        0 => {
            stroke.samples[i].pos.x = bad;
            "sample x"
        }
        1 => {
            stroke.samples[i].pos.y = bad;
            "sample y"
        }
        2 => {
            stroke.samples[i].pressure = bad;
            "pressure"
        }
        3 => {
            stroke.brush.radius = bad;
            "radius"
        }
        4 => {
            stroke.brush.kind = BrushKind::Soft { hardness: bad };
            "hardness"
        }
        5 => {
            stroke.view.zoom = bad;
            "zoom"
        }
        6 => {
            stroke.view.center.y = bad;
            "view centre"
        }
        7 => {
            stroke.brush.color.0[rng.below(4)] = bad as f32;
            "colour"
        }
        _ => {
            stroke.samples[i].pos = DVec2::splat(bad);
            "sample position"
        }
    };
    (stroke, what)
}

/// One problem found: what happened, and the strokes that reproduce it.
struct Failure {
    step: u64,
    what: String,
    spec: CanvasSpec,
    /// From the blank canvas to the snapshot the failing step started from.
    path: Vec<Stroke>,
    stroke: Option<Stroke>,
    script: Option<PathBuf>,
}

/// The strokes from the blank canvas to the current snapshot, shared with the history.
fn path_arcs(history: &History) -> Vec<Arc<Stroke>> {
    let mut id = history.current_id();
    let mut out = Vec::new();
    while let Ok(node) = history.node(id) {
        match (node.parent, &node.stroke) {
            (Some(p), Some(s)) => {
                out.push(Arc::clone(s));
                id = p;
            }
            _ => break,
        }
    }
    out.reverse();
    out
}

/// The strokes from the blank canvas to the current snapshot.
fn path_strokes(history: &History) -> Vec<Stroke> {
    path_arcs(history)
        .iter()
        .map(|s| Stroke::clone(s))
        .collect()
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(non-string panic)".into())
}

/// Paints `strokes` in order on a blank canvas of `spec`, checking after each; the first
/// problem, if any.
fn replay_problem(spec: &CanvasSpec, strokes: &[Stroke]) -> Option<String> {
    catch_unwind(AssertUnwindSafe(|| {
        let mut canvas = Canvas::blank(spec.width, spec.height, spec.background).ok()?;
        for (i, s) in strokes.iter().enumerate() {
            match canvas.paint(s) {
                Ok(c) => canvas = c,
                Err(e) => return Some(format!("stroke {i} rejected: {e}")),
            }
            if let Err(e) = canvas.check() {
                return Some(format!("after stroke {i}: check failed: {e}"));
            }
        }
        None
    }))
    .unwrap_or_else(|p| Some(format!("panic: {}", panic_message(&*p))))
}

/// Drops strokes before the last one while the replay still fails (runs of halving length,
/// then single strokes), then samples of every stroke.
fn shrink(spec: &CanvasSpec, mut strokes: Vec<Stroke>) -> Vec<Stroke> {
    if replay_problem(spec, &strokes).is_none() {
        return strokes;
    }
    let mut chunk = (strokes.len() / 2).max(1);
    loop {
        let mut i = 0;
        while i + 1 < strokes.len() {
            let end = (i + chunk).min(strokes.len() - 1);
            let mut trial = strokes[..i].to_vec();
            trial.extend_from_slice(&strokes[end..]);
            if replay_problem(spec, &trial).is_some() {
                strokes = trial;
            } else {
                i = end;
            }
        }
        if chunk == 1 {
            break;
        }
        chunk /= 2;
    }
    // Then samples, one at a time, in every stroke.
    for k in 0..strokes.len() {
        let mut i = 0;
        while i < strokes[k].samples.len() && strokes[k].samples.len() > 1 {
            let mut trial = strokes.clone();
            trial[k].samples.remove(i);
            if replay_problem(spec, &trial).is_some() {
                strokes = trial;
            } else {
                i += 1;
            }
        }
    }
    strokes
}

fn out_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("out/soak")
}

fn write_script(name: &str, spec: &CanvasSpec, strokes: &[Stroke]) -> Option<PathBuf> {
    let script = Script {
        canvas: spec.clone(),
        events: strokes.iter().cloned().map(Event::Stroke).collect(),
    };
    let dir = out_dir();
    std::fs::create_dir_all(&dir).ok()?;
    let path = dir.join(name);
    std::fs::write(&path, script.to_json()).ok()?;
    Some(path)
}

struct Soak {
    rng: Rng,
    seed: u64,
    spec: CanvasSpec,
    history: History,
    doc_strokes: usize,
    doc_limit: usize,
    step: u64,
    file: PathBuf,
    shrink: bool,
    /// `SOAK_TRACE=1`: one line per step with its time.
    trace: bool,
    last_kind: &'static str,
    failures: Vec<Failure>,
    watch: Arc<Watch>,
    // Counters for the summary.
    strokes: usize,
    changed: usize,
    rejected_poison: usize,
    undos: usize,
    redos: usize,
    jumps: usize,
    saves: usize,
    docs: usize,
    by_kind: std::collections::BTreeMap<&'static str, usize>,
}

impl Soak {
    fn new(seed: u64, file: PathBuf) -> Soak {
        let spec = CanvasSpec {
            width: 1000.0,
            height: 1000.0,
            background: Rgba::WHITE,
        };
        let history = History::new(Canvas::blank(1000.0, 1000.0, Rgba::WHITE).unwrap());
        Soak {
            rng: Rng::new(seed ^ 0x50A4_0000),
            seed,
            spec,
            history,
            doc_strokes: 0,
            doc_limit: 0,
            step: 0,
            file,
            shrink: env_or("SOAK_SHRINK", 1) != 0,
            trace: env_or("SOAK_TRACE", 0) != 0,
            last_kind: "",
            failures: Vec::new(),
            watch: Arc::new(Watch::default()),
            strokes: 0,
            changed: 0,
            rejected_poison: 0,
            undos: 0,
            redos: 0,
            jumps: 0,
            saves: 0,
            docs: 0,
            by_kind: Default::default(),
        }
    }

    fn new_document(&mut self) {
        let (w, h) = SIZES[self.rng.below(SIZES.len())];
        let background = if self.rng.chance(0.8) {
            Rgba::WHITE
        } else {
            Rgba::new(
                self.rng.range(0.0, 1.0) as f32,
                self.rng.range(0.0, 1.0) as f32,
                self.rng.range(0.0, 1.0) as f32,
                self.rng.range(0.0, 1.0) as f32,
            )
        };
        self.spec = CanvasSpec {
            width: w,
            height: h,
            background,
        };
        self.history = History::new(Canvas::blank(w, h, background).unwrap());
        self.doc_strokes = 0;
        let max: usize = env_or("SOAK_DOC_STROKES", 250);
        self.doc_limit = max / 4 + self.rng.below(max - max / 4 + 1);
        self.docs += 1;
    }

    fn fail(&mut self, what: String, stroke: Option<Stroke>) {
        let path = path_strokes(&self.history);
        eprintln!(
            "SOAK FAILURE seed {} step {} (document {}, {} strokes deep): {what}",
            self.seed,
            self.step,
            self.docs,
            path.len()
        );
        let mut all = path.clone();
        all.extend(stroke.clone());
        let name = format!("seed{}-step{}.json", self.seed, self.step);
        let script = write_script(&name, &self.spec, &all);
        if let Some(s) = &script {
            eprintln!("  the document's strokes: {}", s.display());
        }
        if self.shrink && stroke.is_some() {
            self.watch.shrinking.store(true, Ordering::Relaxed);
            let small = shrink(&self.spec, all);
            self.watch.shrinking.store(false, Ordering::Relaxed);
            let name = format!("seed{}-step{}-shrunk.json", self.seed, self.step);
            if let Some(s) = write_script(&name, &self.spec, &small) {
                eprintln!(
                    "  shrunk to {} strokes ({}): {}",
                    small.len(),
                    replay_problem(&self.spec, &small).unwrap_or_else(|| "no longer fails".into()),
                    s.display()
                );
            }
        }
        self.failures.push(Failure {
            step: self.step,
            what,
            spec: self.spec.clone(),
            path,
            stroke,
            script,
        });
        // Carry on with a fresh document.
        self.new_document();
    }

    fn check_current(&mut self, after: &str) {
        if let Err(e) = self.history.current().check() {
            self.fail(format!("check failed after {after}: {e}"), None);
        }
    }

    fn paint(&mut self) {
        let (stroke, kind) = random_stroke(&mut self.rng, self.history.current());
        *self.by_kind.entry(kind).or_default() += 1;
        self.last_kind = kind;
        self.strokes += 1;
        self.doc_strokes += 1;
        if let Err(e) = stroke.validate() {
            self.fail(
                format!("the generator made an invalid {kind} stroke: {e}"),
                Some(stroke),
            );
            return;
        }
        if let Ok(mut pending) = self.watch.pending.lock() {
            // Shared with the history, not copied: this runs before every stroke.
            let mut strokes = path_arcs(&self.history);
            strokes.push(Arc::new(stroke.clone()));
            *pending = Some((self.spec.clone(), strokes));
        }
        let before = self.history.current().clone();
        match self.history.paint(stroke.clone()) {
            Ok(_) => {
                if let Err(e) = self.history.current().check() {
                    // Report from the snapshot the stroke was painted on.
                    self.history.undo();
                    self.fail(
                        format!("check failed after a {kind} stroke: {e}"),
                        Some(stroke),
                    );
                    return;
                }
                if *self.history.current() != before {
                    self.changed += 1;
                }
                // The snapshot painted on is a value: painting never changed it.
                if self.rng.chance(0.05) && before.check().is_err() {
                    self.history.undo();
                    self.fail(
                        format!("a {kind} stroke changed the snapshot under it"),
                        Some(stroke),
                    );
                }
            }
            Err(e) => self.fail(
                format!("a valid {kind} stroke was rejected: {e}"),
                Some(stroke),
            ),
        }
    }

    fn poison(&mut self) {
        let (stroke, _) = random_stroke(&mut self.rng, self.history.current());
        let (stroke, what) = poisoned(&mut self.rng, stroke);
        let (id, len) = (self.history.current_id(), self.history.len());
        let before = self.history.current().clone();
        if stroke.validate().is_ok() {
            self.fail(
                format!("a stroke with a non-finite {what} validates"),
                Some(stroke),
            );
            return;
        }
        match self.history.paint(stroke.clone()) {
            Ok(_) => {
                self.history.undo();
                self.fail(
                    format!("a stroke with a non-finite {what} was painted"),
                    Some(stroke),
                );
            }
            Err(_) => {
                self.rejected_poison += 1;
                let intact = self.history.current_id() == id
                    && self.history.len() == len
                    && *self.history.current() == before;
                if !intact {
                    self.fail(
                        format!("rejecting a non-finite {what} changed the document"),
                        None,
                    );
                }
            }
        }
    }

    fn save_load(&mut self) {
        self.saves += 1;
        if let Err(e) = tripaint::io::save(&self.history, &self.file) {
            self.fail(format!("save failed: {e}"), None);
            return;
        }
        let loaded = match tripaint::io::load(&self.file, |_, _| {}) {
            Ok(h) => h,
            Err(e) => {
                self.fail(format!("load failed: {e}"), None);
                return;
            }
        };
        let same_shape = loaded.len() == self.history.len()
            && loaded.current_id() == self.history.current_id()
            && loaded
                .timeline()
                .zip(self.history.timeline())
                .all(|((_, a), (_, b))| a.parent == b.parent && a.stroke == b.stroke);
        if !same_shape {
            self.fail("the loaded history differs from the saved one".into(), None);
            return;
        }
        if loaded.current() != self.history.current() {
            self.fail(
                format!(
                    "snapshot {} after save and load is not equal to the one saved",
                    loaded.current_id()
                ),
                None,
            );
            return;
        }
        // One more snapshot, at random.
        let other = self.rng.below(loaded.len()) as u64;
        if loaded.canvas(other).unwrap() != self.history.canvas(other).unwrap() {
            self.fail(
                format!("snapshot {other} after save and load differs"),
                None,
            );
            return;
        }
        self.history = loaded;
    }

    fn step(&mut self) {
        self.step += 1;
        self.watch.step.store(self.step, Ordering::Relaxed);
        if let Ok(mut pending) = self.watch.pending.lock() {
            *pending = None;
        }
        if self.doc_strokes >= self.doc_limit {
            // Every document ends with a save and load.
            self.save_load();
            self.new_document();
        }
        // stroke, poisoned stroke, undo, redo, jump, save+load
        let op = self.rng.weighted(&[80, 4, 6, 5, 3, 1]);
        let label = [
            "stroke",
            "poisoned stroke",
            "undo",
            "redo",
            "jump",
            "save and load",
        ][op];
        let t = Instant::now();
        let result = catch_unwind(AssertUnwindSafe(|| match op {
            0 => self.paint(),
            1 => self.poison(),
            2 => {
                self.undos += 1;
                for _ in 0..1 + self.rng.below(3) {
                    self.history.undo();
                }
            }
            3 => {
                self.redos += 1;
                for _ in 0..1 + self.rng.below(3) {
                    self.history.redo();
                }
            }
            4 => {
                self.jumps += 1;
                let id = self.rng.below(self.history.len()) as u64;
                self.history.jump(id).unwrap();
            }
            _ => self.save_load(),
        }));
        if let Err(p) = result {
            let msg = panic_message(&*p);
            self.fail(format!("panic during {label}: {msg}"), None);
            return;
        }
        let t_op = t.elapsed();
        self.check_current(label);
        if self.trace {
            let stats = self.history.current().stats();
            eprintln!(
                "step {} {label} {}: {:.3} s + check {:.3} s; {} points",
                self.step,
                if op == 0 { self.last_kind } else { "" },
                t_op.as_secs_f64(),
                (t.elapsed() - t_op).as_secs_f64(),
                stats.points
            );
        }
    }
}

/// What the watchdog thread sees of the run: the step in progress and, while a stroke is being
/// painted, the script that reproduces it.
#[derive(Default)]
struct Watch {
    step: AtomicU64,
    pending: Mutex<Option<(CanvasSpec, Vec<Arc<Stroke>>)>>,
    /// Set while a failure is being shrunk (many replays in one step, not a hang).
    shrinking: AtomicBool,
}

/// Aborts the process when one step takes longer than `limit`, after writing the stroke in
/// progress as a script.
fn start_watchdog(watch: Arc<Watch>, seed: u64, limit: Duration) {
    std::thread::spawn(move || {
        let mut seen = watch.step.load(Ordering::Relaxed);
        let mut since = Instant::now();
        loop {
            std::thread::sleep(Duration::from_secs(1).min(limit));
            let now = watch.step.load(Ordering::Relaxed);
            if now != seen || watch.shrinking.load(Ordering::Relaxed) {
                (seen, since) = (now, Instant::now());
                continue;
            }
            if since.elapsed() < limit {
                continue;
            }
            eprintln!(
                "SOAK HANG seed {seed} step {now}: no progress for {:.0} s",
                since.elapsed().as_secs_f64()
            );
            let pending = watch.pending.lock().ok().and_then(|p| p.clone());
            match pending {
                Some((spec, strokes)) => {
                    let name = format!("seed{seed}-step{now}-hang.json");
                    let strokes: Vec<Stroke> = strokes.iter().map(|s| Stroke::clone(s)).collect();
                    match write_script(&name, &spec, &strokes) {
                        Some(path) => eprintln!("  the stroke in progress: {}", path.display()),
                        None => eprintln!("  the script could not be written"),
                    }
                }
                None => eprintln!("  (the step was not a stroke)"),
            }
            std::process::abort();
        }
    });
}

#[test]
fn soak() {
    let seed: u64 = env_or("SEED", 1);
    let strokes: usize = env_or("STROKES", 400);
    // Spade's assertions, caught and handled by compositing, stay silent; anything else prints
    // one line (and the step that panicked reports it as a failure).
    tripaint::canvas::install_quiet_hook("soak");
    let limit = std::env::var("SOAK_SECONDS")
        .ok()
        .map(|s| Duration::from_secs_f64(s.parse().expect("SOAK_SECONDS")));
    let file =
        std::env::temp_dir().join(format!("tripaint-soak-{}-{seed}.tri", std::process::id()));
    let mut soak = Soak::new(seed, file.clone());
    let watchdog: u64 = env_or("SOAK_WATCHDOG", 600);
    if watchdog > 0 {
        start_watchdog(soak.watch.clone(), seed, Duration::from_secs(watchdog));
    }
    soak.new_document();
    let started = Instant::now();
    let mut last_report = Instant::now();
    while soak.strokes < strokes {
        soak.step();
        if limit.is_some_and(|l| started.elapsed() > l) {
            eprintln!("soak: SOAK_SECONDS reached");
            break;
        }
        if last_report.elapsed() > Duration::from_secs(60) {
            last_report = Instant::now();
            eprintln!(
                "soak: seed {seed}: {} strokes, {} steps, {} documents, {} failures, {:.0} s",
                soak.strokes,
                soak.step,
                soak.docs,
                soak.failures.len(),
                started.elapsed().as_secs_f64()
            );
        }
    }
    soak.save_load();
    let _ = std::fs::remove_file(&file);
    eprintln!(
        "soak: seed {seed}: {} strokes ({} changed the canvas; by kind {:?}), {} poisoned strokes \
         rejected, {} undo, {} redo, {} jump, {} save+load, {} documents, {} steps in {:.1} s; \
         {} failures",
        soak.strokes,
        soak.changed,
        soak.by_kind,
        soak.rejected_poison,
        soak.undos,
        soak.redos,
        soak.jumps,
        soak.saves,
        soak.docs,
        soak.step,
        started.elapsed().as_secs_f64(),
        soak.failures.len()
    );
    let report: Vec<String> = soak
        .failures
        .iter()
        .map(|f| {
            format!(
                "step {}: {} ({} strokes deep, canvas {}x{}, script {})",
                f.step,
                f.what,
                f.path.len() + usize::from(f.stroke.is_some()),
                f.spec.width,
                f.spec.height,
                f.script
                    .as_ref()
                    .map_or("not written".into(), |p| p.display().to_string())
            )
        })
        .collect();
    assert!(
        report.is_empty(),
        "seed {seed}: {} failures:\n{}",
        report.len(),
        report.join("\n")
    );
}

/// `SOAK_SHRINK_FILE=script.json cargo test --release --test it soak::shrink_file -- --nocapture`:
/// shrinks a stroke script that fails (a stroke rejected, a check failing or a panic) and writes
/// `script-shrunk.json` beside it. Does nothing without the variable.
#[test]
fn shrink_file() {
    let Ok(path) = std::env::var("SOAK_SHRINK_FILE") else {
        return;
    };
    let script = Script::load(Path::new(&path)).unwrap();
    let strokes: Vec<Stroke> = script
        .events
        .iter()
        .filter_map(|e| match e {
            Event::Stroke(s) => Some(s.clone()),
            _ => None,
        })
        .collect();
    let spec = script.canvas.clone();
    let Some(problem) = replay_problem(&spec, &strokes) else {
        eprintln!("{path}: replays without a problem");
        return;
    };
    eprintln!("{path}: {problem}");
    // Everything after the first failing stroke is irrelevant; a prefix fails exactly when it
    // reaches that stroke, so bisect.
    let (mut good, mut bad) = (0, strokes.len());
    while bad - good > 1 {
        let mid = (good + bad) / 2;
        if replay_problem(&spec, &strokes[..mid]).is_some() {
            bad = mid;
        } else {
            good = mid;
        }
    }
    let first_bad = bad;
    let small = shrink(&spec, strokes[..first_bad].to_vec());
    let out = path.trim_end_matches(".json").to_string() + "-shrunk.json";
    let script = Script {
        canvas: spec.clone(),
        events: small.iter().cloned().map(Event::Stroke).collect(),
    };
    std::fs::write(&out, script.to_json()).unwrap();
    eprintln!(
        "shrunk to {} strokes ({}): {out}",
        small.len(),
        replay_problem(&spec, &small).unwrap_or_else(|| "no longer fails".into())
    );
}

// -------------------------------------------------------------------------------------------
// Regression tests: every failure the soak found, as a plain test (shrunk by the harness).
//
// All of them pass at cb7b55b (before the persistent triangulation, cbeccff) and fail from
// cbeccff on: a canvas border point (ids 0 to 7: the corners and side midpoints of the blank
// canvas) is no longer a corner of any triangle after a local retriangulation, or a stroke at
// zoom 10^9 or 10^12 leaves the triangulation with one point fewer than the model.

/// Paints `strokes` (a stroke script's JSON) in order, checking after every stroke.
fn replay_script(json: &str) {
    let script = Script::from_json(json).unwrap();
    let spec = &script.canvas;
    let mut history =
        History::new(Canvas::blank(spec.width, spec.height, spec.background).unwrap());
    for (i, e) in script.events.into_iter().enumerate() {
        if let Event::Stroke(s) = e {
            history
                .paint(s)
                .unwrap_or_else(|e| panic!("stroke {i}: {e}"));
            history
                .current()
                .check()
                .unwrap_or_else(|e| panic!("after stroke {i}: {e}"));
        }
    }
}

/// Soak SEED=2, step 3370.
#[test]
fn a_soft_dot_on_the_left_border_at_zoom_1e12() {
    replay_script(
        r#"{"version":1,"canvas":{"width":1500.0,"height":300.0,"background":[1.0,1.0,1.0,1.0]},"events":[
{"stroke":{"brush":{"kind":"soft","radius":36.535047059527436,"hardness":0.7126168502782672,"color":[0.40606168,0.44328952,0.5211827,0.46597275]},"view":{"center":[0.0,201.2414325621965],"zoom":1000000000000.0,"width":247,"height":1098},"points":[[0.0,201.24143256218883]]}}]}"#,
    );
}

/// Soak SEED=2, step 8349.
#[test]
fn two_strokes_inside_the_canvas_drop_a_far_corner() {
    replay_script(
        r#"{"version":1,"canvas":{"width":1000.0,"height":1000.0,"background":[0.3356105,0.4578207,0.11080148,0.98027927]},"events":[
{"stroke":{"brush":{"kind":"soft","radius":23.997741725337015,"hardness":0.8880737677967551,"color":[0.7194958,0.4384247,0.7053798,0.50716686]},"view":{"center":[425.3645669162685,682.8363708982386],"zoom":1.0,"width":820,"height":945},"points":[[522.3206524880977,750.6611503864405],[312.80544245760757,563.267893930922,0.28037144533586345],[424.7126547184739,597.6310240289852,0.31468719093473524]]}},
{"stroke":{"brush":{"kind":"hard","radius":0.5107795262889692,"color":[0.19322921,0.77813923,0.21698867,1.0]},"view":{"center":[390.7018940540867,638.7967803767766],"zoom":1.0,"width":376,"height":404},"points":[[324.02715323097743,522.3155249907187,0.25675428646195564],[403.3060406228914,679.8373537408424,0.3505587696224141],[285.20489881279104,650.5087651777133]]}}]}"#,
    );
}

/// Soak SEED=2, step 9154.
#[test]
fn a_soft_stroke_from_a_corner_drops_the_corner() {
    replay_script(
        r#"{"version":1,"canvas":{"width":640.0,"height":480.0,"background":[1.0,1.0,1.0,1.0]},"events":[
{"stroke":{"brush":{"kind":"soft","radius":31.292605749721115,"hardness":0.0,"color":[0.5000746,0.98858577,0.66169703,0.3095075]},"view":{"center":[667.2421275980389,489.0465659596385],"zoom":1.0,"width":892,"height":911},"points":[[610.3872992326869,450.76791596751434,0.8483838493680613],[781.3106202241908,479.7330102526325,0.28474831208852863],[550.7250946525618,433.7175915907818],[641.2144129504328,587.9362896367293]]}},
{"stroke":{"brush":{"kind":"soft","radius":3.3332032238569305,"hardness":0.6800330125809579,"color":[0.09482255,0.30096754,0.57350737,1.0]},"view":{"center":[640.0,480.0],"zoom":1.0,"width":682,"height":911},"points":[[640.0,480.0],[654.7775884907983,418.48272670907284,0.2925054481027745],[541.8915234209253,450.3792726607122,0.9176345822082814]]}}]}"#,
    );
}

/// Soak SEED=2, step 2402.
#[test]
fn two_soft_strokes_over_the_right_border() {
    replay_script(
        r#"{"version":1,"canvas":{"width":1500.0,"height":300.0,"background":[1.0,1.0,1.0,1.0]},"events":[
{"stroke":{"brush":{"kind":"soft","radius":5.885048315395614,"hardness":0.5413620607921591,"color":[0.1587179,0.37014985,0.8264594,0.72699547]},"view":{"center":[1436.2139614823907,166.90246231454648],"zoom":1.0,"width":996,"height":1037},"points":[[1374.4226754564704,199.60167922141937],[1509.9457513685313,183.95627405865767,0.21217462879246363],[1323.0487759479238,111.93258553074836]]}},
{"stroke":{"brush":{"kind":"soft","radius":19.924038416977552,"hardness":0.8499805158983397,"color":[0.544346,0.364454,0.7774653,0.6681941]},"view":{"center":[1455.6625790764606,241.1109256206503],"zoom":1.0,"width":541,"height":462},"points":[[1489.1646819634395,122.18128238876903,0.542653795868149],[1539.9684810999922,256.15651172054066,0.4173301598737079],[1448.1339280297784,218.12380944094954,0.8395260225660928]]}}]}"#,
    );
}

/// Soak SEED=2, step 5113.
#[test]
fn strokes_over_the_left_border_on_a_translucent_canvas() {
    replay_script(
        r#"{"version":1,"canvas":{"width":640.0,"height":480.0,"background":[0.7837798,0.37830985,0.98313713,0.29516584]},"events":[
{"stroke":{"brush":{"kind":"soft","radius":13.07938265225123,"hardness":0.4425272854737846,"color":[0.20185237,0.36065367,0.71583337,0.0]},"view":{"center":[187.82457853423523,134.09257775100716],"zoom":1.0,"width":912,"height":457},"points":[[130.42099722731217,158.06182332237518,0.8424486468482333]]}},
{"stroke":{"brush":{"kind":"hard","radius":14.107236978966098,"color":[0.99367833,0.53136677,0.56336427,0.85718906]},"view":{"center":[14.272692802640687,166.03631838579076],"zoom":1.0,"width":400,"height":563},"points":[[116.25851525977554,139.8178602741679,0.8426151940978199],[-104.39932264740864,285.5098804221818,0.41072848576276677],[-19.816985481547125,145.8670821629776,0.41272053564337796],[49.8869865590146,200.71484393991705,0.8228259373903481]]}},
{"stroke":{"brush":{"kind":"soft","radius":2.1156456995713055,"hardness":0.34094618046636593,"color":[0.4050935,0.26959208,0.40633819,0.0]},"view":{"center":[-2.7118493297733703,246.6124186390025],"zoom":1.0,"width":1087,"height":802},"points":[[85.39761317405032,325.0477598084566,0.4696113587679147],[-99.02730273846235,202.23449363167214],[34.796174273039554,150.5399171649144,0.46216742467528615]]}}]}"#,
    );
}

/// Soak SEED=1, step 714.
#[test]
fn strokes_covering_a_10x10_canvas() {
    replay_script(
        r#"{"version":1,"canvas":{"width":10.0,"height":10.0,"background":[1.0,1.0,1.0,1.0]},"events":[
{"stroke":{"brush":{"kind":"soft","radius":11.760318410070955,"hardness":0.7213722979518156,"color":[0.8141074,0.08627647,0.31880713,0.93965024]},"view":{"center":[10.0,3.6842105263157894],"zoom":1.0,"width":708,"height":463},"points":[[10.0,3.6842105263157894]]}},
{"stroke":{"brush":{"kind":"soft","radius":34.75961733381189,"hardness":0.0,"color":[0.8640191,0.18537815,0.035830382,0.54089516]},"view":{"center":[7.19492494703191,4.641202513974719],"zoom":1.0,"width":1073,"height":785},"points":[[104.44687531833738,3.2406954458642048],[-70.5898690079599,11.173241605120822]]}},
{"stroke":{"brush":{"kind":"soft","radius":24.051272428974276,"hardness":0.0,"color":[0.63354135,0.59392315,0.51258075,0.39074546]},"view":{"center":[2.140914556385653,3.494757941722347],"zoom":1.0,"width":1096,"height":830},"points":[[-32.748710055242256,-79.82761238835046],[120.14417149715935,123.07530627820837,0.5838472695837248]]}},
{"stroke":{"brush":{"kind":"soft","radius":27.48031679758093,"hardness":1.0,"color":[0.15510179,0.4240166,0.33349085,1.0]},"view":{"center":[5.8545726085898275,5.047941896197212],"zoom":100.0,"width":329,"height":896},"points":[[5.644345268210751,5.940074272213179],[5.7645760548131,4.026925304087436],[6.388810493630547,4.002728673164119]]}},
{"stroke":{"brush":{"kind":"hard","radius":16.530993369637006,"color":[0.5662244,0.03489383,0.8190384,0.5862618]},"view":{"center":[1.7508202475934789,3.397267390578187],"zoom":1.0,"width":208,"height":813},"points":[[15.13918087517183,80.86000335194181],[23.25061072787957,-32.6397804653322,0.43977565516910044],[-9.667185920502677,-10.250618185281503]]}}]}"#,
    );
}

/// Soak SEED=2, step 307.
#[test]
fn five_strokes_drop_corner_4() {
    replay_script(
        r#"{"version":1,"canvas":{"width":1500.0,"height":300.0,"background":[1.0,1.0,1.0,1.0]},"events":[
{"stroke":{"brush":{"kind":"hard","radius":17.046455278292612,"color":[0.12877563,0.28435588,0.4552433,0.8127519]},"view":{"center":[-3.938958832839075,60.12766137498674],"zoom":1.0,"width":703,"height":1079},"points":[[-12.766260069002325,51.7689336188465]]}},
{"stroke":{"brush":{"kind":"soft","radius":19.091716561745624,"hardness":0.0,"color":[0.50729686,0.94040585,0.9948141,0.0]},"view":{"center":[0.0,59.0787480373935],"zoom":1.0,"width":303,"height":666},"points":[[-52.437448115282606,59.0787480373935],[34.66376238880474,25.267145155852226]]}},
{"stroke":{"brush":{"kind":"hard","radius":15.53136878151091,"color":[0.024913752,0.9610939,0.2972158,1.0]},"view":{"center":[130.17860306421935,163.31458482876496],"zoom":1.0,"width":406,"height":293},"points":[[130.17978706067333,163.31255399298897,0.8609937696242427]]}},
{"stroke":{"brush":{"kind":"hard","radius":38.87739118218916,"color":[0.42655715,0.79051805,0.81620634,0.0741297]},"view":{"center":[0.0,43.689457707735194],"zoom":1.0,"width":334,"height":760},"points":[[0.0,26.93759587904521],[0.0,44.1087832943192]]}},
{"stroke":{"brush":{"kind":"soft","radius":11.574132913350534,"hardness":0.008520330687032285,"color":[0.4876877,0.53780264,0.6851892,0.57500833]},"view":{"center":[-70.57174234790857,110.87969196473985],"zoom":1.0,"width":221,"height":524},"points":[[-0.123143185891891,15.132212146498205,0.42691354393639963],[-68.42159218804166,72.96133511373863],[3.6810039047139327,192.8384265690235]]}}]}"#,
    );
}

/// Soak SEED=2, step 4772.
#[test]
fn seven_strokes_drop_border_midpoint_1() {
    replay_script(
        r#"{"version":1,"canvas":{"width":10.0,"height":10.0,"background":[1.0,1.0,1.0,1.0]},"events":[
{"stroke":{"brush":{"kind":"hard","radius":4.111671608610992,"color":[0.19976929,0.34114492,0.45786518,1.0]},"view":{"center":[7.518382279346399,8.53228136136641],"zoom":1.0,"width":655,"height":572},"points":[[8.08529907806076,9.042634357997017]]}},
{"stroke":{"brush":{"kind":"hard","radius":10.77224115046101,"color":[0.8103104,0.4182889,0.87016577,1.0]},"view":{"center":[5.891759693378846,2.9344271275376044],"zoom":1.0,"width":594,"height":760},"points":[[38.53171007777573,-5.653199925321244],[-28.906313697885523,-8.132779180468672]]}},
{"stroke":{"brush":{"kind":"soft","radius":18.098533382027725,"hardness":0.0,"color":[0.52155226,0.732826,0.88486207,0.0]},"view":{"center":[0.8980898964646733,10.0],"zoom":1.0,"width":1122,"height":470},"points":[[0.8980898964646733,103.94699054037277],[4.937555956026591,-62.74859913695495]]}},
{"stroke":{"brush":{"kind":"soft","radius":2.701643436541917,"hardness":0.0,"color":[0.41134992,0.993744,0.97423184,1.0]},"view":{"center":[2.6374965547321727,2.662151026879366],"zoom":1.0,"width":358,"height":769},"points":[[2.6374965522186917,2.662151029708158]]}},
{"stroke":{"brush":{"kind":"soft","radius":23.227353700018647,"hardness":1.0,"color":[0.6718987,0.49085382,0.091588855,0.0]},"view":{"center":[10.0,2.1741323765699576],"zoom":10000000.0,"width":1145,"height":995},"points":[[10.000001746775148,2.1741433071402017]]}},
{"stroke":{"brush":{"kind":"soft","radius":37.07885453710751,"hardness":1.0,"color":[0.9204394,0.47859117,0.108670376,0.5476015]},"view":{"center":[2.637496611160893,2.6621510753442954],"zoom":10.0,"width":284,"height":1150},"points":[[9.224007597933447,1.8452228182155928,0.5723843645175056],[-0.42694181532011255,11.704926510438117,0.9906310834864356]]}},
{"stroke":{"brush":{"kind":"soft","radius":11.391097440960618,"hardness":0.0,"color":[0.12230646,0.28225526,0.098331995,1.0]},"view":{"center":[2.637496661316374,2.6621511665550894],"zoom":10.0,"width":219,"height":784},"points":[[8.22283679001126,10.167437364122659],[-2.24147365290654,1.809000825582056],[-5.711146732560183,-7.490362448840974,0.5499306250392936],[6.6681635534690376,-0.8279999621815652]]}}]}"#,
    );
}

/// Soak SEED=2, step 24011.
#[test]
fn a_deep_soft_dot_on_an_existing_point() {
    replay_script(
        r#"{"version":1,"canvas":{"width":1500.0,"height":300.0,"background":[1.0,1.0,1.0,1.0]},"events":[
{"stroke":{"brush":{"kind":"hard","radius":0.38757751204579954,"color":[0.19803111,0.5144939,0.4365259,0.4061261]},"view":{"center":[224.79271347495632,140.6709585047407],"zoom":10.0,"width":516,"height":706},"points":[[220.614206864931,141.04167099656442,0.8359872740557812],[219.19431536167122,151.93616355500907,0.6546138931048154]]}},
{"stroke":{"brush":{"kind":"soft","radius":12.123608089064714,"hardness":0.0,"color":[0.11999318,0.22425751,0.061212894,0.85355073]},"view":{"center":[219.84271347495633,147.1812308924979],"zoom":1000000000.0,"width":877,"height":923},"points":[[219.84271347495633,147.1812308924979,0.6821240244497904]]}}]}"#,
    );
}

/// From the 300-stroke painting of `cargo run --release --example fidelity` (default seed; its
/// check failed after stroke 278), shrunk with `shrink_file` to two of its strokes.
#[test]
fn two_soft_strokes_at_zoom_1e11() {
    replay_script(
        r#"{"version":1,"canvas":{"width":1000.0,"height":1000.0,"background":[1.0,1.0,1.0,1.0]},"events":[
{"stroke":{"brush":{"kind":"soft","radius":7.72443628674197,"hardness":0.6568385830860147,"color":[0.73515105,0.2330615,0.46994436,0.7454751]},"view":{"center":[500.0,500.0],"zoom":100000000000.0,"width":600,"height":600},"points":[[499.9999999990794,500.0000000009456,0.7849204430909176],[499.99999999931987,500.0000000000843,0.8887898933430997]]}},
{"stroke":{"brush":{"kind":"soft","radius":14.859896486973728,"hardness":0.2828810771267411,"color":[0.7382533,0.24860819,0.1344217,0.79725015]},"view":{"center":[500.0,500.0],"zoom":100000000000.0,"width":600,"height":600},"points":[[499.9999999994587,500.0000000003279,0.9045628590619468],[499.99999999923267,500.0000000006834],[499.9999999981149,500.00000000045696]]}}]}"#,
    );
}

/// Soak SEED=4, step 1820 (41 long strokes; the shrinker could not reduce it without changing
/// the failure). Spade routed a new boundary through a point on the retriangulated region's
/// ring, whose arcs then lost a boundary edge; the compositor now redoes such a stroke over the
/// whole canvas.
#[test]
fn a_boundary_routed_through_the_region_ring() {
    replay_script(include_str!("../regressions/soak-seed4-step1820.json"));
}

/// Soak SEED=5, step 1204, shrunk to two strokes at zoom 10^4 and 10^5: spade's splitting call
/// failed its assertion `!previous_region.is_empty() || from == final_vertex` (also seen by the
/// shrinker at SEED=4). The compositor now catches that, drops the half-edited triangulation
/// and redoes the stroke with its contours nudged (or walked the other way).
#[test]
fn a_deep_soft_stroke_over_a_dot_trips_spades_split() {
    replay_script(
        r#"{"version":1,"canvas":{"width":1000.0,"height":1000.0,"background":[1.0,1.0,1.0,1.0]},"events":[
{"stroke":{"brush":{"kind":"soft","radius":8.055039920086815,"hardness":0.7299742544864304,"color":[0.6025018,0.5804456,0.17771624,0.0]},"view":{"center":[614.9657731857117,983.090843551607],"zoom":10000.0,"width":266,"height":472},"points":[[614.965784791536,983.0908326315684]]}},
{"stroke":{"brush":{"kind":"soft","radius":19.519475133067942,"hardness":0.0,"color":[0.052367948,0.3944998,0.09908764,1.0]},"view":{"center":[614.9657232513933,983.0909415624448],"zoom":100000.0,"width":789,"height":751},"points":[[614.9649181831065,983.0908854198134],[614.9668457099951,983.0908300205136,0.22214295330461617]]}}]}"#,
    );
}

/// Soak SEED=4, step 1820, as the shrinker left it (three strokes): the same spade assertion,
/// which nudging alone does not get past; with the contours walked the other way it does.
#[test]
fn three_strokes_trip_spades_split_from_one_end() {
    replay_script(
        r#"{"version":1,"canvas":{"width":1000.0,"height":1000.0,"background":[1.0,1.0,1.0,1.0]},"events":[
{"stroke":{"brush":{"kind":"soft","radius":29.63254205672249,"hardness":0.0,"color":[0.46656176,0.4739576,0.40952417,0.4611686]},"view":{"center":[493.2421955544578,427.7855733261714],"zoom":1.0,"width":1081,"height":936},"points":[[430.62950077726845,472.80711406761134,0.26129097383575667],[533.0278271352659,479.8443179153504]]}},
{"stroke":{"brush":{"kind":"soft","radius":10.039083906190426,"hardness":0.8504041512830876,"color":[0.35506687,0.5503886,0.006421914,0.0]},"view":{"center":[450.7171869766183,474.59498115554726],"zoom":100000000000.0,"width":901,"height":1055},"points":[[450.71718697730466,474.59498115490686],[450.71718697664306,474.5949811546958,0.9817462603150704],[450.7171869758714,474.5949811544017]]}},
{"stroke":{"brush":{"kind":"soft","radius":4.755833485382137,"hardness":1.0,"color":[0.32628626,0.43982235,0.48178568,0.68415856]},"view":{"center":[450.71718697652415,474.5949811550793],"zoom":1000000000.0,"width":308,"height":591},"points":[[450.71718700017675,474.5949811100294,0.506093282405278],[450.71718687523713,474.59498117190077]]}}]}"#,
    );
}

/// Soak SEED=2, step 6690 (the full script failed at its 16th stroke), shrunk to one thin soft
/// stroke on a blank canvas: at its 0.5 px tip the two contours meet in a sliver whose two
/// boundary edges at one corner are parallel to the last bit, so the check's angle rule could
/// not place the corner; the rule is now exact (`arcs::arc_key_of_corner`).
#[test]
fn a_thin_soft_tip_makes_a_sliver_between_parallel_boundaries() {
    replay_script(
        r#"{"version":1,"canvas":{"width":640.0,"height":480.0,"background":[1.0,1.0,1.0,1.0]},"events":[
{"stroke":{"brush":{"kind":"soft","radius":2.420722408490172,"hardness":0.29025174949195,"color":[0.7627916,0.7421669,0.5363412,0.0]},"view":{"center":[253.6150206392636,21.386176677594012],"zoom":1.0,"width":867,"height":533},"points":[[353.2481317833847,33.17520165321831,0.20137434095480566],[226.9008648398754,2.20576956217565]]}}]}"#,
    );
}

/// Soak SEED=5, step 13579, shrunk to two soft strokes at zoom 1: where the second stroke's
/// contour crosses a nearly straight run of the first one's, spade's split point rounded onto
/// the wrong side of the run and folded a sliver over (exact area -8.8e-14). The compositor now
/// tests every new triangle with the exact predicate and retries with the contours nudged by
/// 10^-4 of a raster step.
#[test]
fn a_crossing_on_a_straight_run_folds_a_sliver() {
    replay_script(
        r#"{"version":1,"canvas":{"width":640.0,"height":480.0,"background":[1.0,1.0,1.0,1.0]},"events":[
{"stroke":{"brush":{"kind":"soft","radius":31.004711350475823,"hardness":0.0,"color":[0.93582004,0.769788,0.72102445,1.0]},"view":{"center":[628.3495942714466,265.66182795517625],"zoom":1.0,"width":316,"height":794},"points":[[548.4606820009741,155.70351650723276,0.3543228441061785],[590.4690924317908,155.24211067340087,0.8458379887757876],[571.7885706848161,248.22940611675892]]}},
{"stroke":{"brush":{"kind":"soft","radius":30.664705715788454,"hardness":0.0,"color":[0.81141967,0.10007708,0.2858458,1.0]},"view":{"center":[567.7245452326454,194.45462614129264],"zoom":1.0,"width":313,"height":458},"points":[[599.3589745704896,248.62455438919105],[550.3172698073224,121.62561614477214],[547.3833125653816,275.31455950901363,0.5429672815163131],[579.6596048520433,153.3486792072908,0.39249821644698557]]}}]}"#,
    );
}

/// More soak failures, shrunk, of the two classes above: a sliver between parallel boundaries
/// (SEED=5 steps 14475, 19198; SEED=7 step 47, where the sliver's first edge is not a boundary,
/// which made the check's rule exact; SEED=12 step 26109, a contour spike on a 10 x 10 canvas
/// whose two boundary edges differ by 1.8e-17 in cross product, which a naive one rounded to an
/// "empty arc") and spade's split assertion (SEED=5 steps 26209, 27492).
#[test]
fn more_slivers_and_split_assertions() {
    for script in [
        include_str!("../regressions/soak-seed12-step26109.json"),
        include_str!("../regressions/soak-seed7-step47.json"),
        include_str!("../regressions/soak-seed5-step14475.json"),
        include_str!("../regressions/soak-seed5-step19198.json"),
        include_str!("../regressions/soak-seed5-step26209.json"),
        include_str!("../regressions/soak-seed5-step27492.json"),
    ] {
        replay_script(script);
    }
}

/// Soak SEED=13, step 31270, shrunk to two strokes at zoom 10^12: the second stroke's new
/// triangles folded over at every try, because nudges of 10^-4..10^-2 raster steps are below one
/// ulp there; the nudges now move points by at least 1, 2, 4 ulps.
#[test]
fn a_fold_at_zoom_1e12_needs_nudges_of_whole_ulps() {
    replay_script(include_str!("../regressions/soak-seed13-step31270.json"));
}

/// Soak SEED=67, step 2876, shrunk to four strokes: a 0.5 px hard line at zoom 1 across a
/// canvas whose points at the right border fan out far (after a soft stroke at zoom 10^11). Its
/// local triangulation left one old point's whole fan uncovered, and the triangles outside still
/// named the neighbours that had gone (`check`: adjacency). The replacement's boundary is now
/// compared with the region's, as loading compares it, and a mismatch redoes the stroke.
#[test]
fn a_thin_line_whose_replacement_left_a_fan_uncovered() {
    replay_script(include_str!("../regressions/soak-seed67-step2876.json"));
}

/// Soak SEED=16, step 2108, shrunk to five strokes: a zoom-10^8 dot over strokes painted at
/// 10^11 and 10^12 on the left border; spade's split assertion fired at every try until the
/// contour segments were cut into 8 pieces.
#[test]
fn a_dot_over_much_deeper_strokes_needs_shorter_segments() {
    replay_script(include_str!("../regressions/soak-seed16-step2108.json"));
}

/// Soak SEED=21, step 30168: a soft stroke over a hard one at zoom 1, where spade's point
/// location walked in circles in a valid triangulation during the falloff's refinement and
/// gave up with a panic (the stroke was refused).
#[test]
fn spades_point_location_giving_up_during_refinement() {
    replay_script(include_str!("../regressions/soak-seed21-step30168.json"));
}

/// Soak SEED=38, step 25157, shrunk to two strokes: a soft stroke at zoom 4.4 * 10^10 over one
/// at 10^9 along the bottom border. In the second try spade split an old boundary a few ulps
/// from the new segment's own end, a sliver folded over, and spade's tracing of the next segment
/// rotated around a vertex forever, with no panic to catch. A retry now runs on a worker thread
/// and is given up after its time limit (30 s here), and the stroke is redone nudged. The replay
/// runs on its own thread too, so that a regression fails this test instead of hanging the
/// suite.
#[test]
fn a_try_that_never_finishes_is_given_up_and_redone() {
    let (done, finished) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        replay_script(include_str!("../regressions/soak-seed38-step25157.json"));
        let _ = done.send(());
    });
    match finished.recv_timeout(std::time::Duration::from_secs(180)) {
        Ok(()) => {}
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => panic!("the replay hangs"),
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => panic!("the replay failed"),
    }
}
