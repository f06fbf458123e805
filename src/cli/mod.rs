//! Subcommands of the `tripaint` binary. Each one is a small function over the library.

mod diff;
mod interrupt;
mod output;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use glam::DVec2;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use tripaint::canvas::Canvas;
use tripaint::history::{History, SnapshotId};
use tripaint::render::RenderTri;
use tripaint::render::cpu::{RenderOptions, Wireframe};
use tripaint::script::{Event, Script};
use tripaint::stroke::View;

#[derive(Parser)]
#[command(
    name = "tripaint",
    version,
    about = "Vector painting with triangles",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// A painting to open in the editor (with no subcommand and no file: a new canvas).
    file: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// Open the editor window, on FILE or on a new canvas.
    #[command(after_long_help = "Examples:\n  tripaint edit\n  tripaint edit hello.tri")]
    Edit {
        /// The painting to open (.tri); a new canvas when left out.
        file: Option<PathBuf>,
    },
    /// Apply a stroke script and save the painting with its whole history.
    #[command(after_long_help = "Example:\n  \
        tripaint paint examples/scripts/hello.json -o hello.tri --report timings.json")]
    Paint {
        /// The stroke script to apply (JSON, see schema/stroke-script.schema.json).
        script: PathBuf,
        /// Where to save the painting (.tri).
        #[arg(short, long, value_name = "TRI")]
        output: PathBuf,
        /// Replace the output if it exists (and with it, its whole history).
        #[arg(long)]
        force: bool,
        /// Write per-stroke timings and counts as JSON.
        #[arg(long, value_name = "JSON")]
        report: Option<PathBuf>,
    },
    /// Render a snapshot to PNG.
    #[command(after_long_help = "Example:\n  \
        tripaint render hello.tri -o hello.png --view 500,500,0.8 --size 800,800")]
    Render {
        /// The painting (.tri).
        file: PathBuf,
        /// Where to write the image (.png).
        #[arg(short, long, value_name = "PNG")]
        output: PathBuf,
        /// View centre and zoom (screen pixels per canvas unit): CX,CY,ZOOM.
        #[arg(long, value_parser = parse_view, allow_hyphen_values = true)]
        view: (f64, f64, f64),
        /// Image size in pixels: W,H.
        #[arg(long, value_parser = parse_size, allow_hyphen_values = true)]
        size: (u32, u32),
        /// Draw triangles, boundary edges and points over the painting.
        #[arg(long)]
        wireframe: bool,
        /// Snapshot id (default: the current one).
        #[arg(long, value_name = "ID")]
        at: Option<SnapshotId>,
        /// Render with the GPU renderer (wgpu) instead of the CPU reference renderer.
        #[arg(long)]
        gpu: bool,
    },
    /// Export a snapshot: mesh JSON (.json), Gouraud-shaded PDF (.pdf) or SVG with gradients
    /// (.svg), chosen by the output's extension.
    #[command(after_long_help = "Examples:\n  \
        tripaint export hello.tri -o hello.svg\n  \
        tripaint export hello.tri -o mesh.json --at 2\n  \
        tripaint export deep.tri -o detail.pdf --view 500,500,1e9 --size 800,600")]
    Export {
        /// The painting (.tri).
        file: PathBuf,
        /// Where to write it: .json, .pdf or .svg.
        #[arg(short, long, value_name = "OUT")]
        output: PathBuf,
        /// Snapshot id (default: the current one).
        #[arg(long, value_name = "ID")]
        at: Option<SnapshotId>,
        /// SVG and PDF: export only what this view shows, CX,CY,ZOOM (with --size).
        ///
        /// The page is then one unit per pixel of the view, its coordinates relative to it, so a
        /// detail painted at zoom 1e9 keeps its precision.
        #[arg(long, value_parser = parse_view, allow_hyphen_values = true, requires = "size")]
        view: Option<(f64, f64, f64)>,
        /// With --view: the page size, W,H view pixels.
        #[arg(long, value_parser = parse_size, allow_hyphen_values = true, requires = "view")]
        size: Option<(u32, u32)>,
    },
    /// Compare two versions of a painting (two files, or one file at two snapshots).
    Diff(diff::DiffArgs),
    /// Print counts for a snapshot.
    #[command(after_long_help = "Example:\n  tripaint stats hello.tri --json --at 1")]
    Stats {
        /// The painting (.tri).
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Snapshot id (default: the current one).
        #[arg(long, value_name = "ID")]
        at: Option<SnapshotId>,
    },
    /// Validate every invariant of a snapshot (exit 1 naming the first violation).
    #[command(after_long_help = "Example:\n  tripaint check hello.tri --all")]
    Check {
        /// The painting (.tri).
        file: PathBuf,
        /// Snapshot id (default: the current one).
        #[arg(long, value_name = "ID")]
        at: Option<SnapshotId>,
        /// Check every snapshot in the file.
        #[arg(long, conflicts_with = "at")]
        all: bool,
    },
    /// Print the history tree.
    #[command(after_long_help = "Example:\n  tripaint history hello.tri --json")]
    History {
        /// The painting (.tri).
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// A failed invariant, as opposed to bad input: exit status 1.
#[derive(Debug)]
struct Violation(String);

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Violation {}

pub fn main() -> ExitCode {
    // Panics the library catches and handles stay silent; any other is one line, like every error.
    tripaint::canvas::install_quiet_hook("tripaint");
    let cli = match Cli::try_parse().and_then(not_a_mistyped_subcommand) {
        Ok(cli) => cli,
        // Help and version go to stdout as usual; a usage error is one line, like every error.
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            eprintln!("tripaint: {} (see --help)", one_line(&e.to_string()));
            return ExitCode::from(2);
        }
    };
    let command = cli.command.unwrap_or(Command::Edit { file: cli.file });
    // The editor keeps its own recovery file; the handler is for the commands that write one.
    if !matches!(command, Command::Edit { .. }) {
        interrupt::install();
    }
    match run(command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let line = format!("{e:#}").replace('\n', " ");
            eprintln!("tripaint: {line}");
            if e.downcast_ref::<Violation>().is_some() {
                ExitCode::from(1)
            } else {
                ExitCode::from(2)
            }
        }
    }
}

/// clap's message on one line: everything before its usage block, its tips ("a similar
/// subcommand exists: 'render'") included, the parts joined with "; " and a list (after "the
/// following required arguments were not provided:") with ", ".
fn one_line(text: &str) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut list: Option<Vec<&str>> = None;
    for line in text.lines().map(str::trim) {
        if line.starts_with("Usage:") || line.starts_with("For more information") {
            break;
        }
        if line.is_empty() {
            if let (Some(items), Some(last)) = (list.take(), parts.last_mut()) {
                last.push(' ');
                last.push_str(&items.join(", "));
            }
            continue;
        }
        match &mut list {
            Some(items) => items.push(line),
            None => {
                let line = line
                    .trim_start_matches("error: ")
                    .trim_start_matches("tip: ");
                parts.push(line.to_string());
                if line.ends_with(':') {
                    list = Some(Vec::new());
                }
            }
        }
    }
    if let (Some(items), Some(last)) = (list, parts.last_mut()) {
        last.push(' ');
        last.push_str(&items.join(", "));
    }
    parts.join("; ")
}

/// A bare argument opens that painting in the editor, but a word that is neither an existing
/// file nor a `.tri` name (`tripaint rendr`) is a mistyped subcommand: it gets clap's own
/// error, with its "a similar subcommand exists" tip, from the subcommands alone.
fn not_a_mistyped_subcommand(cli: Cli) -> Result<Cli, clap::Error> {
    use clap::CommandFactory;
    let Some(file) = cli.file.as_ref().filter(|_| cli.command.is_none()) else {
        return Ok(cli);
    };
    if file.exists() || file.extension().is_some_and(|e| e == "tri") {
        return Ok(cli);
    }
    let subcommands = clap::Command::new("tripaint")
        .subcommands(Cli::command().get_subcommands().cloned())
        .subcommand_required(true);
    match subcommands.try_get_matches_from([std::ffi::OsStr::new("tripaint"), file.as_os_str()]) {
        Err(e) => Err(e),
        Ok(_) => Ok(cli),
    }
}

fn run(command: Command) -> Result<()> {
    match command {
        Command::Edit { file } => edit(file),
        Command::Paint {
            script,
            output,
            force,
            report,
        } => paint(&script, &output, force, report.as_deref()),
        Command::Render {
            file,
            output,
            view,
            size,
            wireframe,
            at,
            gpu,
        } => render(&file, &output, view, size, (wireframe, gpu), at),
        Command::Export {
            file,
            output,
            at,
            view,
            size,
        } => {
            let view = view
                .zip(size)
                .map(|((cx, cy, zoom), (width, height))| View {
                    center: DVec2::new(cx, cy),
                    zoom,
                    width,
                    height,
                });
            export(&file, &output, at, view)
        }
        Command::Diff(args) => diff::run(args, load),
        Command::Stats { file, json, at } => stats(&file, json, at),
        Command::Check { file, at, all } => check(&file, at, all),
        Command::History { file, json } => history(&file, json),
    }
}

fn edit(file: Option<PathBuf>) -> Result<()> {
    let options = tripaint::app::AppOptions {
        open: file,
        recovery: tripaint::app::Recovery::default_location(),
    };
    tripaint::app::run(options).map_err(|e| anyhow::anyhow!("cannot open the editor window: {e}"))
}

/// `CX,CY,ZOOM`, the zoom within the range strokes may be painted at, so everything that
/// takes a view accepts the same ones.
pub(crate) fn parse_view(s: &str) -> Result<(f64, f64, f64), String> {
    use tripaint::stroke::{MAX_ZOOM, MIN_ZOOM};
    let v: Vec<f64> = parse_list(s, 3)?;
    if v[2] <= 0.0 {
        return Err("zoom must be greater than 0".into());
    }
    if !(MIN_ZOOM..=MAX_ZOOM).contains(&v[2]) {
        return Err(format!(
            "zoom {} is outside the supported range {} to {}",
            output::number(v[2]),
            output::number(MIN_ZOOM),
            output::number(MAX_ZOOM)
        ));
    }
    Ok((v[0], v[1], v[2]))
}

pub(crate) fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let v: Vec<f64> = parse_list(s, 2)?;
    let ok = |x: f64| (1.0..=65536.0).contains(&x) && x.fract() == 0.0;
    if !ok(v[0]) || !ok(v[1]) {
        return Err("width and height must be whole numbers from 1 to 65536".into());
    }
    Ok((v[0] as u32, v[1] as u32))
}

fn parse_list(s: &str, n: usize) -> Result<Vec<f64>, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .map_err(|_| format!("`{p}` is not a number"))
        })
        .collect::<Result<_, _>>()?;
    if v.len() != n {
        return Err(format!(
            "expected {n} comma-separated numbers, got {}",
            v.len()
        ));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err("numbers must be finite".into());
    }
    Ok(v)
}

fn progress(len: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    if let Ok(style) =
        ProgressStyle::with_template(&format!("{what} {{bar:40}} {{pos}}/{{len}} {{eta}}"))
    {
        bar.set_style(style);
    }
    bar
}

/// Loads a painting for the rest of this run. It is never dropped: the process exits right
/// after the command, and the system takes the memory back at once, where dropping a long
/// history node by node takes a noticeable fraction of the load time.
fn load(path: &Path) -> Result<&'static History> {
    let bar = progress(0, "loading");
    let history = tripaint::io::load(path, |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    Ok(Box::leak(Box::new(history)))
}

fn snapshot(history: &History, at: Option<SnapshotId>) -> Result<&Canvas> {
    Ok(history.canvas(at.unwrap_or(history.current_id()))?)
}

#[derive(Serialize)]
struct StrokeReport {
    index: usize,
    ms: f64,
    points: usize,
    boundary_edges: usize,
    triangles: usize,
}

#[derive(Serialize)]
struct PaintReport {
    strokes: Vec<StrokeReport>,
    total_ms: f64,
}

fn paint(script_path: &Path, output: &Path, force: bool, report: Option<&Path>) -> Result<()> {
    refuse_painting_as_script(script_path)?;
    if !force && output.exists() {
        bail!(
            "{} exists; paint writes a new painting with its own history, so it would replace \
             that one and its whole history (pass --force to replace it)",
            output.display()
        );
    }
    let script = Script::load(script_path)?;
    let spec = &script.canvas;
    let blank = Canvas::blank(spec.width, spec.height, spec.background)?;
    let mut history = History::new(blank);
    let strokes_total = script
        .events
        .iter()
        .filter(|e| matches!(e, Event::Stroke(_)))
        .count();
    let bar = progress(strokes_total, "painting");
    let mut reports = Vec::new();
    let started = Instant::now();
    for (i, event) in script.events.into_iter().enumerate() {
        let at = || format!("{}: events[{i}]", script_path.display());
        if let Event::Stroke(stroke) = event {
            let t = Instant::now();
            history.paint(stroke).with_context(at)?;
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let s = history.current().stats();
            reports.push(StrokeReport {
                index: i,
                ms,
                points: s.points,
                boundary_edges: s.boundary_edges,
                triangles: s.triangles,
            });
            bar.inc(1);
        } else {
            apply_step(&mut history, &event).with_context(at)?;
        }
    }
    let total_ms = started.elapsed().as_secs_f64() * 1e3;
    bar.finish_and_clear();
    interrupt::clean_on_interrupt(output);
    tripaint::io::save(&history, output)?;
    if let Some(path) = report {
        let json = serde_json::to_string_pretty(&PaintReport {
            strokes: reports,
            total_ms,
        })?;
        interrupt::clean_on_interrupt(path);
        tripaint::io::write_atomically(path, json.as_bytes())?;
    }
    Ok(())
}

/// A painting handed to `paint`, which takes a stroke script: say so, rather than that the file
/// is not valid UTF-8 or JSON.
fn refuse_painting_as_script(path: &Path) -> Result<()> {
    use std::io::Read;
    let mut head = [0u8; 8];
    let is_painting = std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok()
        && &head == tripaint::io::MAGIC;
    if is_painting {
        bail!(
            "{} is a painting (.tri), but paint takes a stroke script (.json); to look at a \
             painting use render, export, stats or history",
            path.display()
        );
    }
    Ok(())
}

/// An undo, redo or jump of a script. Every step must be possible in full, as a jump to a
/// snapshot that does not exist already was: `undo N` needs N strokes above the blank canvas,
/// `redo N` N steps to redo. A script that asks for more is a mistake worth reporting, not a
/// step to skip in silence.
fn apply_step(history: &mut History, event: &Event) -> Result<()> {
    let (n, verb, step): (u32, &str, fn(&mut History) -> bool) = match *event {
        Event::Undo(n) => (n, "undo", History::undo),
        Event::Redo(n) => (n, "redo", History::redo),
        Event::Jump(id) => return Ok(history.jump(id)?),
        Event::Stroke(_) => return Ok(()),
    };
    let from = history.current_id();
    for done in 0..n {
        if !step(history) {
            bail!(
                "{verb} {n}: only {} to {verb} from snapshot {from}",
                output::count(done as usize, "step")
            );
        }
    }
    Ok(())
}

fn render(
    file: &Path,
    output: &Path,
    (cx, cy, zoom): (f64, f64, f64),
    (width, height): (u32, u32),
    (wireframe, gpu): (bool, bool),
    at: Option<SnapshotId>,
) -> Result<()> {
    let history = load(file)?;
    let canvas = snapshot(history, at)?;
    let view = View {
        center: DVec2::new(cx, cy),
        zoom,
        width,
        height,
    };
    if gpu {
        let opts = tripaint::gpu::DrawOptions {
            wireframe,
            ..Default::default()
        };
        let image = tripaint::gpu::render_offscreen(canvas, &view, &opts)?;
        interrupt::clean_on_interrupt(output);
        return Ok(image.write_png(output)?);
    }
    let tris = canvas.triangulation().triangles();
    let opts = RenderOptions {
        wireframe: wireframe.then(|| wireframe_of(canvas, tris)),
        ..RenderOptions::default()
    };
    // Rendered in bands streamed into the PNG encoder: memory stays at a few bands.
    interrupt::clean_on_interrupt(output);
    let bar = progress(height as usize, "rendering");
    let result = tripaint::export::png::save(output, tris, &view, &opts, None, |done, _| {
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    Ok(result?)
}

fn export(file: &Path, output: &Path, at: Option<SnapshotId>, view: Option<View>) -> Result<()> {
    use tripaint::export::{ExportError, Format};
    let format = Format::from_path(output).ok_or_else(|| ExportError::UnknownFormat {
        path: output.to_path_buf(),
    })?;
    let history = load(file)?;
    let canvas = snapshot(history, at)?;
    interrupt::clean_on_interrupt(output);
    let bar = progress(canvas.stats().triangles, "exporting");
    let result = tripaint::export::export_view(canvas, output, format, view, |done, total| {
        bar.set_length(total);
        bar.set_position(done);
    });
    bar.finish_and_clear();
    Ok(result?)
}

fn wireframe_of(canvas: &Canvas, tris: &[RenderTri]) -> Wireframe {
    let mut triangle_edges = Vec::with_capacity(tris.len() * 3);
    for t in tris {
        for k in 0..3 {
            let (a, b) = (t.p[k], t.p[(k + 1) % 3]);
            // Each interior edge appears in two triangles; keep one copy.
            if (a.x, a.y) < (b.x, b.y) || is_hull(canvas, a, b) {
                triangle_edges.push([a, b]);
            }
        }
    }
    let points = canvas.points();
    let boundary_edges = canvas
        .edges()
        .iter()
        .map(|(a, b)| [points[&a], points[&b]])
        .collect();
    Wireframe {
        triangle_edges,
        boundary_edges,
        points: points.values().copied().collect(),
    }
}

fn is_hull(canvas: &Canvas, a: DVec2, b: DVec2) -> bool {
    let (w, h) = (canvas.width(), canvas.height());
    (a.x == b.x && (a.x == 0.0 || a.x == w)) || (a.y == b.y && (a.y == 0.0 || a.y == h))
}

fn stats(file: &Path, json: bool, at: Option<SnapshotId>) -> Result<()> {
    let history = load(file)?;
    let id = at.unwrap_or(history.current_id());
    let canvas = snapshot(history, Some(id))?;
    let s = canvas.stats();
    let strokes = path_to_root(history, id).len();
    if json {
        let v = serde_json::json!({
            "points": s.points,
            "boundary_edges": s.boundary_edges,
            "triangles": s.triangles,
            "strokes": strokes,
            "snapshot": id,
            "snapshots": history.len(),
            "width": canvas.width(),
            "height": canvas.height(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("snapshot        {id} of {}", history.len());
        println!("strokes         {strokes}");
        println!("points          {}", s.points);
        println!("boundary edges  {}", s.boundary_edges);
        println!("triangles       {}", s.triangles);
    }
    Ok(())
}

/// The snapshots from `id` up to (not including) the blank canvas: one per stroke.
fn path_to_root(history: &History, mut id: SnapshotId) -> Vec<SnapshotId> {
    let mut path = Vec::new();
    while let Ok(node) = history.node(id) {
        match node.parent {
            Some(p) => {
                path.push(id);
                id = p;
            }
            None => break,
        }
    }
    path
}

fn check(file: &Path, at: Option<SnapshotId>, all: bool) -> Result<()> {
    let history = load(file)?;
    let ids: Vec<SnapshotId> = if all {
        (0..history.len() as SnapshotId).collect()
    } else {
        vec![at.unwrap_or(history.current_id())]
    };
    let bar = progress(ids.len(), "checking");
    for &id in &ids {
        let canvas = snapshot(history, Some(id))?;
        if let Err(e) = canvas.check() {
            bar.finish_and_clear();
            bail!(Violation(format!("snapshot {id}: {e}")));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let what = if all {
        format!("all {} snapshots", ids.len())
    } else {
        format!("snapshot {}", ids[0])
    };
    let verb = if ids.len() == 1 { "passes" } else { "pass" };
    println!("ok: {what} {verb} every check");
    Ok(())
}

fn history(file: &Path, json: bool) -> Result<()> {
    let history = load(file)?;
    let rows: Vec<serde_json::Value> = history
        .timeline()
        .map(|(id, node)| {
            let s = node.canvas.stats();
            let stroke = node.stroke.as_deref().map(output::stroke_json);
            serde_json::json!({
                "id": id,
                "parent": node.parent,
                "children": node.children,
                "stroke": stroke,
                "points": s.points,
                "boundary_edges": s.boundary_edges,
                "triangles": s.triangles,
            })
        })
        .collect();
    if json {
        let v = serde_json::json!({ "current": history.current_id(), "branches": history.branches(), "snapshots": rows });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        for (id, node) in history.timeline() {
            let depth = path_to_root(history, id).len();
            let mark = if id == history.current_id() { "*" } else { " " };
            let what = match &node.stroke {
                None => "blank canvas".to_string(),
                Some(st) => output::stroke_text(st),
            };
            let s = node.canvas.stats();
            println!(
                "{mark}{:indent$}{id}: {what}  ({}, {}, {})",
                "",
                output::count(s.points, "point"),
                output::count(s.boundary_edges, "edge"),
                output::count(s.triangles, "triangle"),
                indent = depth.min(40)
            );
        }
    }
    Ok(())
}
