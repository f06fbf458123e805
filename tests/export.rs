//! `tripaint export` (JSON, PDF, SVG) and the streamed PNG of `tripaint render`, end to end
//! through the binary.
//!
//! The PDF is also rendered with poppler's `pdftoppm` when it is installed (`.ci/run` installs
//! it) and compared with `tripaint render`; without it only the file's structure and the mesh
//! stream's contents are checked, and a notice says so.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use glam::DVec2;
use serde_json::{Value, json};
use tripaint::canvas::Canvas;
use tripaint::color::Rgba;
use tripaint::export::{pdf, svg};
use tripaint::history::History;
use tripaint::render::cpu::{self, RenderOptions};
use tripaint::render::fidelity;
use tripaint::render::image::Image;
use tripaint::render::reference::near_hard_edge_mask;
use tripaint::stroke::{Stroke, View};

#[path = "support/json_schema.rs"]
mod json_schema;
use json_schema::{Required, check_schema, validate};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh, empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tripaint-export-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn tripaint(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tripaint"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn ok(args: &[&str]) -> Output {
    let out = tripaint(args);
    assert!(
        out.status.success(),
        "tripaint {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `examples/scripts/hello.json` painted once per test run (opaque white background).
fn hello() -> &'static Path {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let dir = scratch("hello");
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
        let dir = scratch("translucent");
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

fn id(v: &Value) -> u32 {
    u32::try_from(v.as_u64().unwrap()).unwrap()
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
    let ids: Vec<u32> = canvas.points().keys().collect();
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
    let got: Vec<(u32, u32)> = edges
        .iter()
        .map(|e| {
            let e = e.as_array().unwrap();
            assert_eq!(e.len(), 2);
            (id(&e[0]), id(&e[1]))
        })
        .collect();
    let want: Vec<(u32, u32)> = canvas.edges().iter().collect();
    assert_eq!(got, want);
    let mut neighbours: BTreeMap<u32, BTreeSet<u32>> = BTreeMap::new();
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
            let from = a["from"].as_u64().map(|k| k as u32);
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
    let indexed: Vec<([u32; 3], [Rgba; 3])> = canvas.triangulation().indexed_triangles().collect();
    assert_eq!(indexed.len(), tris.len());
    for (k, (t, (ids, colors))) in tris.iter().zip(&indexed).enumerate() {
        let pts: Vec<u32> = t["points"].as_array().unwrap().iter().map(id).collect();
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
    let stats: Value =
        serde_json::from_slice(&ok(&["stats", s(hello()), "--json"]).stdout).unwrap();
    let history = load(hello());
    check_mesh_json(&doc, history.current(), &stats);
    let schema = schema();
    if let Err(e) = validate(&schema, &schema, &doc, "") {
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
        serde_json::from_slice(&ok(&["stats", s(tri), "--json", "--at", "1"]).stdout).unwrap();
    let history = load(tri);
    let doc = read_json(&out);
    check_mesh_json(&doc, history.canvas(1).unwrap(), &stats);
    let schema = schema();
    validate(&schema, &schema, &doc, "").unwrap();
    // The current snapshot is a different mesh.
    assert_ne!(
        doc["triangles"].as_array().unwrap().len(),
        history.current().stats().triangles
    );
}

#[test]
fn export_errors_are_one_line_and_leave_no_file() {
    let dir = scratch("errors");
    let out = tripaint(&["export", s(hello()), "-o", s(&dir.join("x.png"))]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("x.png") && err.contains(".json, .pdf or .svg"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    let out = tripaint(&[
        "export",
        s(hello()),
        "-o",
        "/nonexistent-tripaint-dir/x.pdf",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cannot write /nonexistent-tripaint-dir/x.pdf"),
        "{err}"
    );
    let out = tripaint(&[
        "export",
        s(hello()),
        "-o",
        s(&dir.join("x.json")),
        "--at",
        "999",
    ]);
    assert_eq!(out.status.code(), Some(2));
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
    validate(&schema, &schema, &base, "").unwrap();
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
        assert!(
            validate(&schema, &schema, &doc, "").is_err(),
            "accepts {at}"
        );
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
                assert!((c - want[j]).abs() <= 0.5 / 65535.0 + 1e-12);
            }
        }
    }
}

/// `tripaint render` of the whole canvas at 1:1 (one pixel per canvas unit), composited over
/// the PDF's backdrop, as RGB.
fn render_flat(tri: &Path, canvas: &Canvas, dir: &Path) -> Image {
    let (w, h) = (canvas.width(), canvas.height());
    let png = dir.join("render.png");
    ok(&[
        "render",
        s(tri),
        "-o",
        s(&png),
        "--view",
        &format!("{},{},1", w / 2.0, h / 2.0),
        "--size",
        &format!("{w},{h}"),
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

/// Exports `tri` as PDF, checks its structure and, with poppler, that it looks like the render.
fn pdf_matches_render(tri: &Path, name: &str) {
    let dir = scratch(name);
    let out = dir.join("painting.pdf");
    ok(&["export", s(tri), "-o", s(&out)]);
    let history = load(tri);
    let canvas = history.current();
    check_pdf(std::fs::read(&out).unwrap(), canvas);
    if !pdftoppm_available() {
        eprintln!(
            "notice: pdftoppm (Debian package poppler-utils) is not installed; the PDF's \
             structure was checked but it was not rendered"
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
    let ours = render_flat(tri, canvas, &dir);
    assert_eq!((poppler.width, poppler.height), (ours.width, ours.height));
    let view = View {
        center: canvas.size() / 2.0,
        zoom: 1.0,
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
}

#[test]
fn pdf_export_on_an_opaque_background() {
    pdf_matches_render(hello(), "pdf-hello");
}

#[test]
fn pdf_export_on_a_translucent_background_is_composited_over_white() {
    pdf_matches_render(translucent(), "pdf-translucent");
}

#[test]
fn svg_export_is_one_flat_polygon_per_triangle() {
    for tri in [hello(), translucent()] {
        let dir = scratch("svg");
        let out = dir.join("painting.svg");
        ok(&["export", s(tri), "-o", s(&out)]);
        let text = std::fs::read_to_string(&out).unwrap();
        let history = load(tri);
        let canvas = history.current();
        let (w, h) = (canvas.width(), canvas.height());
        assert!(text.starts_with("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg "));
        assert!(text.ends_with("</svg>\n"));
        assert!(text.contains(&format!(
            r#"width="{w}" height="{h}" viewBox="0 0 {w} {h}">"#
        )));
        let opaque_bg = canvas.background().alpha() >= 1.0;
        assert_eq!(text.contains("<rect "), opaque_bg);
        let polygons: Vec<&str> = text
            .lines()
            .filter(|l| l.starts_with("<polygon "))
            .collect();
        let tris: Vec<_> = canvas
            .triangulation()
            .triangles()
            .iter()
            .filter(|t| svg::flat_color(t.c).to_rgba8()[3] > 0)
            .collect();
        assert_eq!(polygons.len(), tris.len());
        for (line, t) in polygons.iter().zip(tris) {
            let attr = |name: &str| {
                let at = line
                    .find(&format!(" {name}=\""))
                    .map(|i| i + name.len() + 3)?;
                Some(&line[at..at + line[at..].find('"').unwrap()])
            };
            let pts: Vec<f64> = attr("points")
                .unwrap()
                .split([' ', ','])
                .map(|v| v.parse().unwrap())
                .collect();
            let want: Vec<f64> = t.p.iter().flat_map(|p| [p.x, p.y]).collect();
            assert_eq!(pts, want, "{line}");
            let c = svg::flat_color(t.c).to_rgba8();
            let hex = format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2]);
            assert_eq!(attr("fill"), Some(hex.as_str()), "{line}");
            if c[3] == 255 {
                assert_eq!(attr("stroke"), Some(hex.as_str()), "{line}");
                assert_eq!(attr("fill-opacity"), None);
            } else {
                assert_eq!(attr("stroke"), None, "{line}");
                let a: f64 = attr("fill-opacity").unwrap().parse().unwrap();
                assert!((a - c[3] as f64 / 255.0).abs() < 1e-4, "{line}");
            }
        }
    }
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
