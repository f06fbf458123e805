//! `tripaint export` (JSON, PDF, SVG) and the streamed PNG of `tripaint render`, end to end
//! through the binary.
//!
//! The SVG is rasterized with the `resvg` crate and the PDF with poppler's `pdftoppm`, and both
//! are compared with `tripaint render` of the same snapshot and view: at least 99% of the pixels
//! away from hard edges within 3/255, a 99th percentile of at most 8/255. `.ci/run` installs
//! pdftoppm; without it (outside CI) only the PDF's structure and mesh stream are checked and a
//! notice says so, and under `CI=true` its absence is a failure.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use glam::DVec2;
use serde_json::{Value, json};
use tripaint::canvas::{Canvas, Edge, PointId};
use tripaint::color::Rgba;
use tripaint::export::pdf;
use tripaint::history::History;
use tripaint::render::cpu::{self, RenderOptions};
use tripaint::render::fidelity;
use tripaint::render::image::Image;
use tripaint::render::reference::near_hard_edge_mask;
use tripaint::stroke::{Stroke, View};

use crate::cli_kit::{one_line_error, tripaint, usage_error};
use crate::common::Scratch;
use crate::json_schema::{Required, check_schema, validate};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh, empty folder for one test, removed when the test ends.
fn scratch(name: &str) -> Scratch {
    Scratch::new(&format!("export-{name}"))
}

/// A fresh, empty folder under cargo's scratch space for the tests' shared paintings, which live
/// as long as the test process (made anew by the next run).
fn fixture_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("export-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs the binary and asserts it succeeds without a panic; returns stdout.
fn ok(args: &[&str]) -> String {
    let args: Vec<&dyn AsRef<std::ffi::OsStr>> = args.iter().map(|a| a as _).collect();
    crate::cli_kit::ok(&args)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `examples/scripts/hello.json` painted once per test run (opaque white background).
fn hello() -> &'static Path {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let dir = fixture_dir("hello");
        let tri = dir.join("hello.tri");
        ok(&[
            "paint",
            s(&root().join("examples/scripts/hello.json")),
            "-o",
            s(&tri),
        ]);
        tri
    })
}

/// A small painting on a translucent background with translucent hard and soft strokes, so
/// the PDF's colours are composited over white.
fn translucent() -> &'static Path {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let dir = fixture_dir("translucent");
        let view = json!({"center": [200.0, 150.0], "zoom": 1.0, "width": 400, "height": 300});
        let script = json!({
            "version": 1,
            "canvas": {"width": 400.0, "height": 300.0, "background": [0.2, 0.6, 0.3, 0.4]},
            "events": [
                {"stroke": {"brush": {"kind": "soft", "radius": 60.0, "hardness": 0.2,
                                      "color": [0.9, 0.2, 0.1, 0.8]},
                            "view": view, "points": [[40.0, 60.0], [200.0, 120.0], [360.0, 80.0]]}},
                {"stroke": {"brush": {"kind": "hard", "radius": 25.0, "color": [0.1, 0.2, 0.9, 0.6]},
                            "view": view, "points": [[80.0, 250.0], [220.0, 140.0], [330.0, 230.0]]}},
                {"stroke": {"brush": {"kind": "hard", "radius": 12.0, "color": [1.0, 0.95, 0.2, 1.0]},
                            "view": view, "points": [[300.0, 40.0], [310.0, 280.0]]}}
            ]
        });
        let path = dir.join("translucent.json");
        std::fs::write(&path, script.to_string()).unwrap();
        let tri = dir.join("translucent.tri");
        ok(&["paint", s(&path), "-o", s(&tri)]);
        tri
    })
}

fn load(path: &Path) -> History {
    tripaint::io::load(path, |_, _| {}).unwrap()
}

/// The strokes that made the current snapshot, oldest first.
fn strokes(history: &History) -> Vec<Stroke> {
    let mut out = vec![];
    let mut id = history.current_id();
    while let Ok(node) = history.node(id) {
        match (&node.stroke, node.parent) {
            (Some(st), Some(p)) => {
                out.push((**st).clone());
                id = p;
            }
            _ => break,
        }
    }
    out.reverse();
    out
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn color(v: &Value) -> [f32; 4] {
    let a = v.as_array().unwrap();
    assert_eq!(a.len(), 4);
    std::array::from_fn(|i| a[i].as_f64().unwrap() as f32)
}

fn id(v: &Value) -> PointId {
    PointId(u32::try_from(v.as_u64().unwrap()).unwrap())
}

/// Checks the mesh JSON against the canvas it was exported from, field by field and exactly.
fn check_mesh_json(doc: &Value, canvas: &Canvas, stats: &Value) {
    assert_eq!(doc["version"], 1);
    assert_eq!(doc["canvas"]["width"].as_f64().unwrap(), canvas.width());
    assert_eq!(doc["canvas"]["height"].as_f64().unwrap(), canvas.height());
    assert_eq!(color(&doc["canvas"]["background"]), canvas.background().0);

    let points = doc["points"].as_array().unwrap();
    let edges = doc["boundary_edges"].as_array().unwrap();
    let tris = doc["triangles"].as_array().unwrap();
    let arcs = doc["arcs"].as_array().unwrap();
    // Counts equal `tripaint stats`.
    assert_eq!(points.len() as u64, stats["points"].as_u64().unwrap());
    assert_eq!(
        edges.len() as u64,
        stats["boundary_edges"].as_u64().unwrap()
    );
    assert_eq!(tris.len() as u64, stats["triangles"].as_u64().unwrap());
    assert_eq!(arcs.len(), points.len());

    // Points: the canvas's ids in order (with gaps where points were removed), coordinates
    // bit for bit.
    let ids: Vec<PointId> = canvas.points().keys().collect();
    for (i, p) in points.iter().enumerate() {
        assert_eq!(id(&p["id"]), ids[i]);
        let q = canvas.points()[&ids[i]];
        assert_eq!(
            (
                p["x"].as_f64().unwrap().to_bits(),
                p["y"].as_f64().unwrap().to_bits()
            ),
            (q.x.to_bits(), q.y.to_bits()),
            "point {i}"
        );
    }
    let n = canvas.next_point();

    // Boundary edges: the canvas's, sorted, smaller id first.
    let got: Vec<Edge> = edges
        .iter()
        .map(|e| {
            let e = e.as_array().unwrap();
            assert_eq!(e.len(), 2);
            (id(&e[0]), id(&e[1]))
        })
        .collect();
    let want: Vec<Edge> = canvas.edges().iter().collect();
    assert_eq!(got, want);
    let mut neighbours: BTreeMap<PointId, BTreeSet<PointId>> = BTreeMap::new();
    for &(a, b) in &got {
        assert!(a < b && b < n, "edge ({a}, {b})");
        neighbours.entry(a).or_default().insert(b);
        neighbours.entry(b).or_default().insert(a);
    }

    // Arcs: one entry per point; keys are exactly the point's boundary neighbours (or the one
    // null key of a point without boundary edges); colours exact.
    for (i, entry) in arcs.iter().enumerate() {
        let point = id(&entry["point"]);
        assert_eq!(point, ids[i]);
        let model = &canvas.arcs()[&point];
        let list = entry["arcs"].as_array().unwrap();
        assert_eq!(list.len(), model.len());
        let mut keys = BTreeSet::new();
        for (a, &(key, c)) in list.iter().zip(model.0.iter()) {
            let from = a["from"].as_u64().map(|k| PointId(k as u32));
            assert_eq!(from, key, "point {point}");
            assert_eq!(color(&a["color"]), c.0, "point {point} arc {key:?}");
            keys.insert(from);
        }
        match neighbours.get(&point) {
            Some(nb) => assert_eq!(keys, nb.iter().map(|&k| Some(k)).collect()),
            None => assert_eq!(keys, BTreeSet::from([None])),
        }
    }

    // Triangles: exactly `indexed_triangles`, ids valid, counter-clockwise in (x, y).
    let indexed: Vec<([PointId; 3], [Rgba; 3])> =
        canvas.triangulation().indexed_triangles().collect();
    assert_eq!(indexed.len(), tris.len());
    for (k, (t, (ids, colors))) in tris.iter().zip(&indexed).enumerate() {
        let pts: Vec<PointId> = t["points"].as_array().unwrap().iter().map(id).collect();
        assert_eq!(pts, ids, "triangle {k}");
        let cs: Vec<[f32; 4]> = t["colors"].as_array().unwrap().iter().map(color).collect();
        assert_eq!(cs, colors.map(|c| c.0), "triangle {k}");
        let p = ids.map(|i| {
            assert!(i < n);
            canvas.points()[&i]
        });
        assert!(
            (p[1] - p[0]).perp_dot(p[2] - p[0]) > 0.0,
            "triangle {k} is not ccw"
        );
    }
}

#[test]
fn json_export_is_the_mesh_exactly() {
    let dir = scratch("json");
    let out = dir.join("hello.json");
    ok(&["export", s(hello()), "-o", s(&out)]);
    let doc = read_json(&out);
    let stats: Value = serde_json::from_str(&ok(&["stats", s(hello()), "--json"])).unwrap();
    let history = load(hello());
    check_mesh_json(&doc, history.current(), &stats);
    let schema = schema();
    if let Err(e) = validate(&schema, &doc) {
        panic!("the export does not match schema/mesh.schema.json: {e}");
    }
    // Only the output file was left in the folder.
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
}

#[test]
fn json_export_of_an_earlier_snapshot() {
    let dir = scratch("json-at");
    let out = dir.join("at.json");
    let tri = translucent();
    ok(&["export", s(tri), "-o", s(&out), "--at", "1"]);
    let stats: Value =
        serde_json::from_str(&ok(&["stats", s(tri), "--json", "--at", "1"])).unwrap();
    let history = load(tri);
    let doc = read_json(&out);
    check_mesh_json(&doc, history.canvas(1).unwrap(), &stats);
    let schema = schema();
    validate(&schema, &doc).unwrap();
    // The current snapshot is a different mesh.
    assert_ne!(
        doc["triangles"].as_array().unwrap().len(),
        history.current().stats().triangles
    );
}

#[test]
fn export_errors_are_one_line_and_leave_no_file() {
    let dir = scratch("errors");
    one_line_error(
        &[&"export", &s(hello()), &"-o", &s(&dir.join("x.png"))],
        &["x.png", ".json, .pdf or .svg"],
    );
    usage_error(
        &[
            &"export",
            &s(hello()),
            &"-o",
            &"/nonexistent-tripaint-dir/x.pdf",
        ],
        &["cannot write /nonexistent-tripaint-dir/x.pdf"],
    );
    tripaint([
        "export",
        s(hello()),
        "-o",
        s(&dir.join("x.json")),
        "--at",
        "999",
    ])
    .code(2);
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
}

fn schema() -> Value {
    read_json(&root().join("schema/mesh.schema.json"))
}

#[test]
fn schema_is_well_formed() {
    let schema = schema();
    assert_eq!(
        schema["$schema"],
        "https://json-schema.org/draft/2020-12/schema"
    );
    assert_eq!(schema["type"], "object");
    assert_eq!(
        schema["required"],
        json!([
            "version",
            "canvas",
            "points",
            "boundary_edges",
            "arcs",
            "triangles"
        ])
    );
    let props: Vec<&String> = schema["properties"].as_object().unwrap().keys().collect();
    assert_eq!(props.len(), 6);
    assert_eq!(
        schema["properties"]["version"]["const"],
        json!(tripaint::export::json::MESH_VERSION)
    );
    assert_eq!(
        schema["properties"]["canvas"]["properties"]["width"]["maximum"],
        json!(tripaint::canvas::MAX_CANVAS_SIZE)
    );
    check_schema(&schema, &schema, "#", Required::All);
    // The schema rejects what the format never contains.
    let base = json!({"version": 1, "canvas": {"width": 1, "height": 1, "background": [1, 1, 1, 1]},
                      "points": [{"id": 0, "x": 0, "y": 0}], "boundary_edges": [[0, 1]],
                      "arcs": [{"point": 0, "arcs": [{"from": null, "color": [0, 0, 0, 0]}]}],
                      "triangles": [{"points": [0, 1, 2], "colors": [[0, 0, 0, 1], [0, 0, 0, 1], [0, 0, 0, 1]]}]});
    validate(&schema, &base).unwrap();
    let edits: [(&str, Value); 9] = [
        ("/version", json!(2)),
        ("/points/0/id", json!(-1)),
        ("/points/0/z", json!(0)),
        ("/boundary_edges/0", json!([0, 1, 2])),
        ("/arcs/0/arcs", json!([])),
        ("/arcs/0/arcs/0/from", json!("a")),
        ("/arcs/0/arcs/0/color/3", json!(1.5)),
        ("/triangles/0/points", json!([0, 1])),
        ("/extra", json!(1)),
    ];
    for (at, v) in edits {
        let mut doc = base.clone();
        let (parent, key) = at.rsplit_once('/').unwrap();
        match doc.pointer_mut(parent).unwrap() {
            Value::Object(m) => {
                m.insert(key.to_string(), v);
            }
            Value::Array(a) => a[key.parse::<usize>().unwrap()] = v,
            _ => unreachable!(),
        }
        assert!(validate(&schema, &doc).is_err(), "accepts {at}");
    }
}

/// A parsed PDF: the objects by number (their text up to `endobj`, binary stream included).
struct Pdf {
    bytes: Vec<u8>,
    objects: BTreeMap<usize, (usize, usize)>,
}

impl Pdf {
    /// Parses the file's cross-reference table and checks every offset in it.
    fn parse(bytes: Vec<u8>) -> Pdf {
        assert!(bytes.starts_with(b"%PDF-1."), "no PDF header");
        assert!(
            bytes[9..].starts_with(b"%\xe2\xe3\xcf\xd3\n"),
            "no binary marker"
        );
        assert!(bytes.ends_with(b"%%EOF\n"), "no %%EOF at the end");
        let tail = String::from_utf8_lossy(&bytes[bytes.len() - 64..]).into_owned();
        let start = tail.rfind("startxref\n").expect("startxref");
        let xref: usize = tail[start + 10..].lines().next().unwrap().parse().unwrap();
        let table = String::from_utf8_lossy(&bytes[xref..]).into_owned();
        let mut lines = table.lines();
        assert_eq!(lines.next(), Some("xref"));
        let header: Vec<usize> = lines
            .next()
            .unwrap()
            .split(' ')
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(header[0], 0);
        let count = header[1];
        // Entries are exactly 20 bytes each.
        let entries = &table[table.find("0000000000 65535 f \n").expect("free entry 0")..];
        let mut offsets = BTreeMap::new();
        for i in 1..count {
            let e = &entries[i * 20..(i + 1) * 20];
            assert!(e.ends_with(" 00000 n \n"), "entry {i}: {e:?}");
            let off: usize = e[..10].parse().unwrap();
            let head = format!("{i} 0 obj\n");
            assert!(
                bytes[off..].starts_with(head.as_bytes()),
                "xref offset {off} of object {i} is wrong"
            );
            offsets.insert(off, (i, off + head.len()));
        }
        // Each object runs up to the next one (or the table) and ends in `endobj`.
        let mut objects = BTreeMap::new();
        let ends = offsets.keys().skip(1).copied().chain([xref]);
        for ((_, &(i, body)), end) in offsets.iter().zip(ends) {
            assert!(
                bytes[..end].ends_with(b"\nendobj\n"),
                "object {i} has no endobj"
            );
            objects.insert(i, (body, end - 8));
        }
        let trailer = &entries[count * 20..];
        assert!(trailer.starts_with("trailer\n"), "{trailer}");
        assert!(trailer.contains(&format!("/Size {count} ")), "{trailer}");
        assert!(trailer.contains("/Root 1 0 R"), "{trailer}");
        Pdf { bytes, objects }
    }

    fn object(&self, i: usize) -> &[u8] {
        let (a, b) = self.objects[&i];
        &self.bytes[a..b]
    }

    /// The dictionary of object `i` (as text) and its stream, checked against `/Length`.
    fn stream(&self, i: usize) -> (String, &[u8]) {
        let obj = self.object(i);
        let at = find(obj, b">>\nstream\n").expect("a stream");
        let dict = String::from_utf8_lossy(&obj[..at + 2]).into_owned();
        let len: usize = dict[dict.find("/Length ").unwrap() + 8..]
            .split([' ', '>'])
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let data = &obj[at + 10..];
        assert_eq!(
            data.len(),
            len + "\nendstream".len(),
            "object {i}: /Length is wrong"
        );
        assert!(data.ends_with(b"\nendstream"));
        (dict, &data[..len])
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// Checks the PDF's structure and that its mesh stream holds every triangle of `canvas`.
fn check_pdf(bytes: Vec<u8>, canvas: &Canvas) {
    let pdf = Pdf::parse(bytes);
    let (w, h) = (canvas.width(), canvas.height());
    let page = String::from_utf8_lossy(pdf.object(3)).into_owned();
    assert!(page.contains(&format!("/MediaBox [0 0 {w} {h}]")), "{page}");
    let (_, content) = pdf.stream(4);
    let content = String::from_utf8_lossy(content).into_owned();
    assert!(
        content.contains(&format!("1 0 0 -1 0 {h} cm\n/Sh0 sh")),
        "{content}"
    );
    let (dict, mesh) = pdf.stream(5);
    for key in [
        "/ShadingType 4",
        "/ColorSpace /DeviceRGB",
        "/BitsPerCoordinate 32",
        "/BitsPerComponent 16",
        "/BitsPerFlag 8",
        &format!("/Decode [0 {w} 0 {h} 0 1 0 1 0 1]"),
    ] {
        assert!(dict.contains(key), "{key} missing from {dict}");
    }
    let tris = canvas.triangulation().triangles();
    assert_eq!(mesh.len(), tris.len() * 45);
    let backdrop = pdf::backdrop(canvas.background());
    for (t, data) in tris.iter().zip(mesh.chunks_exact(45)) {
        for (k, v) in data.chunks_exact(15).enumerate() {
            assert_eq!(v[0], 0, "flag");
            let coord = |b: &[u8], range: f64| {
                u32::from_be_bytes(b.try_into().unwrap()) as f64 / u32::MAX as f64 * range
            };
            let p = DVec2::new(coord(&v[1..5], w), coord(&v[5..9], h));
            assert!(
                (p - t.p[k]).abs().max_element() <= 1e-6 * w.max(h),
                "{p} vs {}",
                t.p[k]
            );
            let want = pdf::flatten(t.c[k], backdrop);
            for j in 0..3 {
                let c = u16::from_be_bytes([v[9 + 2 * j], v[10 + 2 * j]]) as f64 / 65535.0;
                assert!(
                    (c - want[j]).abs() <= 0.5 / 65535.0 + 1e-12,
                    "{c} vs {} ({:?})",
                    want[j],
                    t.c[k]
                );
            }
        }
    }
}

/// `tripaint render` of the whole canvas at 1:1 (one pixel per canvas unit), composited over
/// the PDF's backdrop, as RGB.
fn render_flat(tri: &Path, canvas: &Canvas, dir: &Path, zoom: f64) -> Image {
    let (w, h) = (canvas.width(), canvas.height());
    let png = dir.join("render.png");
    ok(&[
        "render",
        s(tri),
        "-o",
        s(&png),
        "--view",
        &format!("{},{},{zoom}", w / 2.0, h / 2.0),
        "--size",
        &format!("{},{}", (w * zoom).round(), (h * zoom).round()),
    ]);
    let mut img = Image::read_png(&png).unwrap();
    let b = pdf::backdrop(canvas.background())
        .to_rgba8()
        .map(|v| v as f64);
    for p in &mut img.pixels {
        let a = p[3] as f64 / 255.0;
        for i in 0..3 {
            p[i] = (p[i] as f64 * a + b[i] * (1.0 - a)).round() as u8;
        }
        p[3] = 255;
    }
    img
}

fn pdftoppm_available() -> bool {
    Command::new("pdftoppm")
        .arg("-v")
        .output()
        .is_ok_and(|o| o.status.success() || !o.stderr.is_empty())
}

/// Exports `tri` as PDF, checks its structure and, with poppler at `dpi`, that it looks like the
/// render at the same scale.
fn pdf_matches_render(tri: &Path, name: &str, dpi: u32) {
    let dir = scratch(name);
    let out = dir.join("painting.pdf");
    ok(&["export", s(tri), "-o", s(&out)]);
    let history = load(tri);
    let canvas = history.current();
    check_pdf(std::fs::read(&out).unwrap(), canvas);
    if !pdftoppm_available() {
        // CI installs poppler (.ci/run): there, a missing pdftoppm is a failure, not a pass.
        assert!(
            std::env::var("CI").is_err(),
            "pdftoppm (Debian package poppler-utils) is not installed under CI=true"
        );
        eprintln!(
            "notice: pdftoppm (Debian package poppler-utils) is not installed; the PDF's \
             structure was checked but it was not rendered"
        );
        return;
    }
    let status = Command::new("pdftoppm")
        .args(["-r", &dpi.to_string(), "-png", "-singlefile"])
        .args([s(&out), s(&dir.join("poppler"))])
        .status()
        .unwrap();
    assert!(status.success());
    let poppler = Image::read_png(&dir.join("poppler.png")).unwrap();
    let zoom = f64::from(dpi) / 72.0;
    let ours = render_flat(tri, canvas, &dir, zoom);
    assert_eq!((poppler.width, poppler.height), (ours.width, ours.height));
    let view = View {
        center: canvas.size() / 2.0,
        zoom,
        width: ours.width,
        height: ours.height,
    };
    let near = near_hard_edge_mask(canvas.size(), &strokes(&history), &view, 2.0);
    let report = fidelity::compare(&poppler, &ours, &near);
    let mean = poppler
        .pixels
        .iter()
        .zip(&ours.pixels)
        .map(|(a, b)| (0..3).map(|i| a[i].abs_diff(b[i]) as f64).sum::<f64>() / 3.0)
        .sum::<f64>()
        / ours.pixels.len() as f64;
    eprintln!("{name}: poppler vs tripaint render: mean |diff| {mean:.3}/255, {report:?}");
    assert!(mean < 2.0, "mean difference {mean}/255");
    assert!(report.p99_far <= 8.0, "{report:?}");
    assert!(report.far_within_3 >= 0.99, "{report:?}");
}

/// The resolution the whole-canvas PDFs are checked at: two pixels per point. At one pixel per
/// point poppler's Gouraud fill (it splits a triangle until the colours of the parts differ by
/// less than 3/256, at most 6 levels deep) leaves the overlapping strokes at 98.3% within
/// 3/255, below the bar; at 144 dpi every painting here is above 99.7%.
const PDF_DPI: u32 = 144;

#[test]
fn pdf_export_on_an_opaque_background() {
    pdf_matches_render(hello(), "pdf-hello", PDF_DPI);
}

#[test]
fn pdf_export_on_a_translucent_background_is_composited_over_white() {
    pdf_matches_render(translucent(), "pdf-translucent", PDF_DPI);
}

#[test]
fn pdf_export_of_overlapping_strokes() {
    pdf_matches_render(overlapping(), "pdf-overlapping", PDF_DPI);
}

/// A view of the deep-zoom painting at 10^9 as a normal-sized page, through pdftoppm.
#[test]
fn pdf_export_of_a_deep_view() {
    let dir = scratch("pdf-deep");
    let out = dir.join("detail.pdf");
    let view = View {
        center: DVec2::new(500.0, 500.0),
        zoom: 1e9,
        width: 320,
        height: 240,
    };
    let mut args = vec![
        "export".to_string(),
        s(deep_zoom()).into(),
        "-o".into(),
        s(&out).into(),
    ];
    args.extend(view_args(&view));
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let text = String::from_utf8_lossy(&std::fs::read(&out).unwrap()).into_owned();
    assert!(text.contains("/MediaBox [0 0 320 240]"), "{text}");
    if !pdftoppm_available() {
        assert!(
            std::env::var("CI").is_err(),
            "pdftoppm missing under CI=true"
        );
        return;
    }
    let status = Command::new("pdftoppm")
        .args([
            "-r",
            "72",
            "-png",
            "-singlefile",
            s(&out),
            s(&dir.join("poppler")),
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let poppler = Image::read_png(&dir.join("poppler.png")).unwrap();
    let history = load(deep_zoom());
    let canvas = history.current();
    let (mut cpu, view) = cpu_render(deep_zoom(), canvas, Some(view), &dir);
    // The page is opaque: composite the render over the PDF's backdrop.
    let b = pdf::backdrop(canvas.background()).to_rgba8().map(f64::from);
    for p in &mut cpu.pixels {
        let a = f64::from(p[3]) / 255.0;
        for i in 0..3 {
            p[i] = (f64::from(p[i]) * a + b[i] * (1.0 - a)).round() as u8;
        }
        p[3] = 255;
    }
    let near = near_hard_edge_mask(canvas.size(), &strokes(&history), &view, 2.0);
    let report = fidelity::compare(&poppler, &cpu, &near);
    eprintln!("pdf-deep: poppler vs tripaint render: {report:?}");
    assert_meets_the_bar(&report);
}

/// A painting on an opaque background with hard, soft, translucent and overlapping strokes, so
/// that many triangles carry colours a single gradient cannot fill.
fn overlapping() -> &'static Path {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let dir = fixture_dir("overlapping");
        let view = json!({"center": [200.0, 150.0], "zoom": 1.0, "width": 400, "height": 300});
        let stroke = |kind: Value, color: [f64; 4], points: Value| {
            let mut brush = kind;
            brush["color"] = json!(color);
            json!({"stroke": {"brush": brush, "view": view, "points": points}})
        };
        let script = json!({
            "version": 1,
            "canvas": {"width": 400.0, "height": 300.0, "background": [0.95, 0.93, 0.88, 1.0]},
            "events": [
                stroke(json!({"kind": "soft", "radius": 70.0, "hardness": 0.1}),
                       [0.9, 0.2, 0.1, 0.8], json!([[40.0, 60.0], [200.0, 140.0], [360.0, 80.0]])),
                stroke(json!({"kind": "hard", "radius": 28.0}),
                       [0.1, 0.2, 0.9, 0.6], json!([[80.0, 260.0], [220.0, 120.0], [330.0, 240.0]])),
                stroke(json!({"kind": "soft", "radius": 55.0, "hardness": 0.5}),
                       [0.2, 0.8, 0.3, 1.0], json!([[120.0, 20.0], [160.0, 280.0]])),
                stroke(json!({"kind": "soft", "radius": 90.0, "hardness": 0.0}),
                       [0.5, 0.1, 0.6, 0.5], json!([[20.0, 200.0], [380.0, 170.0]])),
                stroke(json!({"kind": "hard", "radius": 12.0}),
                       [1.0, 0.95, 0.2, 1.0], json!([[300.0, 30.0], [290.0, 280.0]]))
            ]
        });
        let path = dir.join("overlapping.json");
        std::fs::write(&path, script.to_string()).unwrap();
        let tri = dir.join("overlapping.tri");
        ok(&["paint", s(&path), "-o", s(&tri)]);
        tri
    })
}

/// `examples/scripts/deep-zoom.json` painted: details at zoom 1 to 10^12 around (500, 500).
fn deep_zoom() -> &'static Path {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let tri = fixture_dir("deep-zoom").join("deep-zoom.tri");
        ok(&[
            "paint",
            s(&root().join("examples/scripts/deep-zoom.json")),
            "-o",
            s(&tri),
        ]);
        tri
    })
}

/// The SVG at `path` rasterized by resvg at one pixel per user unit, as straight RGBA8.
fn resvg_render(path: &Path) -> Image {
    use resvg::{tiny_skia, usvg};
    let data = std::fs::read(path).unwrap();
    let tree = usvg::Tree::from_data(&data, &usvg::Options::default(), &Default::default())
        .expect("resvg parses the SVG");
    let size = tree.size().to_int_size();
    let mut pixmap = tiny_skia::Pixmap::new(size.width(), size.height()).unwrap();
    resvg::render(&tree, tiny_skia::Transform::default(), &mut pixmap.as_mut());
    let bytes = pixmap.take_demultiplied();
    Image {
        width: size.width(),
        height: size.height(),
        pixels: bytes
            .chunks_exact(4)
            .map(|c| [c[0], c[1], c[2], c[3]])
            .collect(),
    }
}

/// `tripaint render` of `tri` through `view` (the whole canvas at 1:1 when `None`).
fn cpu_render(tri: &Path, canvas: &Canvas, view: Option<View>, dir: &Path) -> (Image, View) {
    let view = view.unwrap_or(View {
        center: canvas.size() / 2.0,
        zoom: 1.0,
        width: canvas.width() as u32,
        height: canvas.height() as u32,
    });
    let png = dir.join("cpu.png");
    ok(&[
        "render",
        s(tri),
        "-o",
        s(&png),
        "--view",
        &format!("{},{},{}", view.center.x, view.center.y, view.zoom),
        "--size",
        &format!("{},{}", view.width, view.height),
    ]);
    (Image::read_png(&png).unwrap(), view)
}

fn view_args(view: &View) -> [String; 4] {
    [
        "--view".into(),
        format!("{},{},{}", view.center.x, view.center.y, view.zoom),
        "--size".into(),
        format!("{},{}", view.width, view.height),
    ]
}

/// Exports `tri` as SVG (of `view`, or the whole canvas), rasterizes it with resvg and compares
/// it with `tripaint render`: the issue's bar is at least 99% of the pixels away from hard edges
/// within 3/255 and a 99th percentile of at most 8/255. Returns the comparison and the SVG.
fn svg_matches_render(
    tri: &Path,
    name: &str,
    view: Option<View>,
) -> (fidelity::FidelityReport, String) {
    let dir = scratch(name);
    let out = dir.join("painting.svg");
    let mut args: Vec<String> = vec!["export".into(), s(tri).into(), "-o".into(), s(&out).into()];
    if let Some(v) = &view {
        args.extend(view_args(v));
    }
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let history = load(tri);
    let canvas = history.current();
    let svg = resvg_render(&out);
    let (cpu, view) = cpu_render(tri, canvas, view, &dir);
    assert_eq!((svg.width, svg.height), (cpu.width, cpu.height));
    let near = near_hard_edge_mask(canvas.size(), &strokes(&history), &view, 2.0);
    let report = fidelity::compare(&svg, &cpu, &near);
    eprintln!(
        "{name}: resvg vs tripaint render: {report:?}, {} bytes",
        std::fs::metadata(&out).unwrap().len()
    );
    (report, std::fs::read_to_string(&out).unwrap())
}

fn assert_meets_the_bar(report: &fidelity::FidelityReport) {
    assert!(report.pixels_far_from_edges > 1000, "{report:?}");
    assert!(report.far_within_3 >= 0.99, "{report:?}");
    assert!(report.p99_far <= 8.0, "{report:?}");
}

#[test]
fn svg_export_looks_like_the_render() {
    for (tri, name) in [(hello(), "svg-hello"), (overlapping(), "svg-overlapping")] {
        assert_meets_the_bar(&svg_matches_render(tri, name, None).0);
    }
}

#[test]
fn svg_export_of_a_deep_view_looks_like_the_render() {
    let view = View {
        center: DVec2::new(500.0, 500.0),
        zoom: 1e9,
        width: 320,
        height: 240,
    };
    let (report, text) = svg_matches_render(deep_zoom(), "svg-deep", Some(view));
    assert_meets_the_bar(&report);
    // Coordinates relative to the view: short numbers, never 500.000000001-style ones.
    assert!(text.contains(r#"viewBox="0 0 320 240""#));
    assert!(
        !text.contains("500.0000"),
        "coordinates are not relative to the view"
    );
}

#[test]
fn svg_is_well_formed_and_shares_its_gradients() {
    let dir = scratch("svg-structure");
    let out = dir.join("painting.svg");
    ok(&["export", s(overlapping()), "-o", s(&out)]);
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.starts_with("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg "));
    assert!(text.ends_with("</svg>\n"));
    assert!(text.contains(r#"width="400" height="300" viewBox="0 0 400 300">"#));
    let shared = text.matches(r#"<linearGradient id="s"#).count();
    let placed: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with(r#"<linearGradient id="g"#))
        .collect();
    let referring = placed.iter().filter(|l| l.contains("xlink:href")).count();
    assert!(
        shared > 0 && referring > 2 * shared,
        "{shared} shared, {referring} referring"
    );
    // Every reference resolves to a shared stop list; every other gradient has its own stops.
    for line in &placed {
        match line.find("xlink:href=\"#s") {
            Some(at) => {
                let at = at + 13;
                let id = &line[at..at + line[at..].find('"').unwrap()];
                let def = format!(r#"<linearGradient id="{id}" gradientUnits="userSpaceOnUse">"#);
                assert!(text.contains(&def), "{line}");
            }
            None => assert!(
                line.contains("<stop ") && line.contains("userSpaceOnUse"),
                "{line}"
            ),
        }
    }
    let (underlay, cover) = text.split_once(r#"<g class="cover">"#).unwrap();
    let polygons = |t: &str| -> Vec<String> {
        t.lines()
            .filter(|l| l.starts_with("<polygon "))
            .map(String::from)
            .collect()
    };
    let (under, over) = (polygons(underlay), polygons(cover));
    let tris = load(overlapping()).current().stats().triangles;
    assert!(
        under.len() >= tris,
        "{} polygons for {tris} triangles",
        under.len()
    );
    // Opaque background: every polygon is opaque, stroked with its own paint in the underlay
    // and drawn again unstroked in the cover.
    assert_eq!(under.len(), over.len());
    for (line, again) in under.iter().zip(&over) {
        let fill = &line[line.find(" fill=\"").unwrap() + 7..];
        let fill = &fill[..fill.find('"').unwrap()];
        assert!(line.contains(&format!(r#" stroke="{fill}""#)), "{line}");
        assert_eq!(again, &line.replace(&format!(r#" stroke="{fill}""#), ""));
    }
    // A view of a JSON mesh is refused.
    usage_error(
        &[
            &"export",
            &s(overlapping()),
            &"-o",
            &s(&dir.join("m.json")),
            &"--view",
            &"1,1,1",
            &"--size",
            &"9,9",
        ],
        &[".svg and .pdf"],
    );
    let svg = dir.join("v.svg");
    // --view without --size.
    tripaint(["export", s(overlapping()), "-o", s(&svg), "--view", "1,1,1"]).code(2);
}

#[test]
fn streamed_png_equals_the_in_memory_render() {
    let dir = scratch("png");
    let history = load(hello());
    let tris = history.current().triangulation().triangles();
    // Through the CLI, at an odd size and zoom.
    let out = dir.join("cli.png");
    ok(&[
        "render",
        s(hello()),
        "-o",
        s(&out),
        "--view",
        "431.5,520.25,0.37",
        "--size",
        "301,257",
    ]);
    let view = View {
        center: DVec2::new(431.5, 520.25),
        zoom: 0.37,
        width: 301,
        height: 257,
    };
    let expect = cpu::render(tris, &view, &RenderOptions::default());
    assert_eq!(Image::read_png(&out).unwrap(), expect);
    // Through the library, with bands that do not divide the height, on a translucent canvas.
    let history = load(translucent());
    let tris = history.current().triangulation().triangles();
    let view = View {
        center: DVec2::new(190.0, 160.0),
        zoom: 1.7,
        width: 500,
        height: 333,
    };
    let opts = RenderOptions {
        samples_per_axis: 3,
        ..RenderOptions::default()
    };
    let expect = cpu::render(tris, &view, &opts);
    for band in [7, 64, 1000] {
        let out = dir.join(format!("band{band}.png"));
        let mut last = (0, 0);
        tripaint::export::png::save(&out, tris, &view, &opts, Some(band), |d, t| last = (d, t))
            .unwrap();
        assert_eq!(last, (333, 333));
        assert_eq!(Image::read_png(&out).unwrap(), expect, "band {band}");
    }
    let err = tripaint::export::png::save(
        Path::new("/nonexistent-tripaint-dir/x.png"),
        tris,
        &view,
        &opts,
        None,
        |_, _| {},
    )
    .unwrap_err();
    assert!(
        err.to_string()
            .starts_with("cannot write PNG to /nonexistent-tripaint-dir/x.png: ")
    );
}
