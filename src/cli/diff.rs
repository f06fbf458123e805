//! `tripaint diff`: compare two versions of a painting, as numbers or as a picture.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use glam::DVec2;
use serde_json::{Value, json};

use tripaint::canvas::Canvas;
use tripaint::diff::{CanvasDiff, common_snapshot, diff, merge_boxes, stroke_path};
use tripaint::export::png;
use tripaint::history::{History, SnapshotId};
use tripaint::render::cpu::{RenderOptions, render_rows};
use tripaint::render::image::Image;
use tripaint::stroke::View;

use super::output::{count, number, stroke_json};

#[derive(Args)]
#[command(after_long_help = "Examples:\n  \
    tripaint diff painting.tri painting.tri --at-a 3 --at-b 5\n  \
    tripaint diff old.tri new.tri --json\n  \
    tripaint diff a.tri b.tri --image d.png --view 500,500,0.5 --size 800,600 --mode onion")]
pub struct DiffArgs {
    /// The painting before (.tri).
    a: PathBuf,
    /// The painting after (.tri); may be A itself, compared at other snapshots.
    b: PathBuf,
    /// Snapshot of A (default: its current one).
    #[arg(long, value_name = "ID")]
    at_a: Option<SnapshotId>,
    /// Snapshot of B (default: its current one).
    #[arg(long, value_name = "ID")]
    at_b: Option<SnapshotId>,
    /// Print counts, strokes in between and changed regions as JSON.
    #[arg(long)]
    json: bool,
    /// Draw the comparison to this PNG (needs --view and --size).
    #[arg(long, value_name = "PNG", requires_all = ["view", "size"])]
    image: Option<PathBuf>,
    /// View centre and zoom for --image: CX,CY,ZOOM.
    #[arg(long, value_parser = super::parse_view, allow_hyphen_values = true)]
    view: Option<(f64, f64, f64)>,
    /// Image size for --image: W,H (side-by-side doubles the width).
    #[arg(long, value_parser = super::parse_size, allow_hyphen_values = true)]
    size: Option<(u32, u32)>,
    /// How --image shows the difference [default: highlight].
    #[arg(long, value_enum)]
    mode: Option<Mode>,
    /// Opacity of B over A in onion mode, within [0, 1] [default: 0.5].
    #[arg(long)]
    opacity: Option<f32>,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Mode {
    /// B, with what changed from A tinted and everything else greyed out.
    Highlight,
    /// A and B next to each other.
    SideBySide,
    /// B over A at --opacity.
    Onion,
    /// Per-pixel difference, amplified four times.
    Difference,
}

/// `--mode` and `--opacity` checked: they, `--view` and `--size` only go with `--image`.
fn picture_options(args: &DiffArgs) -> Result<(Mode, f32)> {
    if args.image.is_none() {
        let given = [
            ("--mode", args.mode.is_some()),
            ("--opacity", args.opacity.is_some()),
            ("--view", args.view.is_some()),
            ("--size", args.size.is_some()),
        ];
        if let Some((name, _)) = given.iter().find(|(_, g)| *g) {
            bail!("{name} applies only to a picture: add --image PNG (with --view and --size)");
        }
    }
    let mode = args.mode.unwrap_or(Mode::Highlight);
    let opacity = match args.opacity {
        Some(_) if mode != Mode::Onion => bail!("--opacity applies only to --mode onion"),
        Some(o) if !(0.0..=1.0).contains(&o) => bail!("--opacity {o} must be within [0, 1]"),
        Some(o) => o,
        None => 0.5,
    };
    Ok((mode, opacity))
}

pub fn run(args: DiffArgs, load: impl Fn(&Path) -> Result<&'static History>) -> Result<()> {
    let (mode, opacity) = picture_options(&args)?;
    let same_file = args.a == args.b;
    let ha = load(&args.a)?;
    let hb = if same_file { ha } else { load(&args.b)? };
    let ia = args.at_a.unwrap_or(ha.current_id());
    let ib = args.at_b.unwrap_or(hb.current_id());
    let (ca, cb) = (ha.canvas(ia)?, hb.canvas(ib)?);
    if ca.size() != cb.size() {
        bail!(
            "the canvases differ in size ({}x{} and {}x{})",
            ca.width(),
            ca.height(),
            cb.width(),
            cb.height()
        );
    }
    let d = diff(ca, cb);

    // The strokes in between: through the common ancestor, within one history or across two.
    let (undone, applied, common) = if same_file {
        let p = stroke_path(ha, ia, ib);
        (
            p.undone,
            p.applied,
            Some((p.common_ancestor, p.common_ancestor)),
        )
    } else {
        match common_snapshot(ha, hb, ib) {
            Some((ca_id, cb_id)) => {
                let up = stroke_path(ha, ia, ca_id);
                let down = stroke_path(hb, cb_id, ib);
                // Only meaningful when A's snapshot descends from the shared one.
                (up.undone, down.applied, Some((ca_id, cb_id)))
            }
            None => (Vec::new(), Vec::new(), None),
        }
    };
    let stroke_bounds = |h: &History, ids: &[SnapshotId]| -> Vec<[f64; 4]> {
        ids.iter()
            .filter_map(|&id| h.node(id).ok()?.stroke.as_ref().map(|s| s.bounds()))
            .map(|(lo, hi)| {
                [
                    lo.x.max(0.0),
                    lo.y.max(0.0),
                    hi.x.min(ca.width()),
                    hi.y.min(ca.height()),
                ]
            })
            .filter(|r| r[0] <= r[2] && r[1] <= r[3])
            .collect()
    };
    let regions = if common.is_some() && !(undone.is_empty() && applied.is_empty()) {
        let mut boxes = stroke_bounds(ha, &undone);
        boxes.extend(stroke_bounds(hb, &applied));
        merge_boxes(boxes)
    } else {
        d.regions(ca, cb, 0.005 * ca.size().length())
    };

    if let (Some(path), Some((cx, cy, zoom)), Some((w, h))) = (&args.image, args.view, args.size) {
        let view = View {
            center: DVec2::new(cx, cy),
            zoom,
            width: w,
            height: h,
        };
        write_picture(path, ca, cb, &view, mode, opacity)?;
    }

    let summary = |h: &History, ids: &[SnapshotId]| -> Vec<Value> {
        ids.iter()
            .map(|&id| {
                let stroke = h.node(id).ok().and_then(|n| n.stroke.as_deref());
                json!({
                    "snapshot": id,
                    "stroke": stroke.map(stroke_json),
                })
            })
            .collect()
    };
    if args.json {
        let v = json!({
            "a": {"file": args.a, "snapshot": ia},
            "b": {"file": args.b, "snapshot": ib},
            "common": common.map(|(x, y)| json!({"a": x, "b": y})),
            "identical": d.is_empty(),
            "counts": d.counts(),
            "strokes": {"undone": summary(ha, &undone), "applied": summary(hb, &applied)},
            "regions": regions,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print_text(&d, ia, ib, common, undone.len(), applied.len(), &regions);
    }
    Ok(())
}

fn print_text(
    d: &CanvasDiff,
    ia: SnapshotId,
    ib: SnapshotId,
    common: Option<(SnapshotId, SnapshotId)>,
    undone: usize,
    applied: usize,
    regions: &[[f64; 4]],
) {
    let c = d.counts();
    if d.is_empty() {
        println!("snapshots {ia} and {ib} are identical");
        return;
    }
    match common {
        Some((x, y)) => {
            let shared = if x == y {
                format!("snapshot {x}")
            } else {
                format!("snapshot {x} of A, {y} of B")
            };
            println!(
                "last shared state: {shared}; {} only in A, {} only in B",
                count(undone, "stroke"),
                count(applied, "stroke")
            );
        }
        None => println!("unrelated paintings: compared as wholes"),
    }
    println!("points  +{} -{}", c.points_added, c.points_removed);
    println!("edges   +{} -{}", c.edges_added, c.edges_removed);
    println!(
        "arcs    +{} -{} changed {}",
        c.arcs_added, c.arcs_removed, c.arcs_changed
    );
    for r in regions {
        println!(
            "changed region [{}, {}] - [{}, {}]",
            number(r[0]),
            number(r[1]),
            number(r[2]),
            number(r[3])
        );
    }
}

/// Draws the comparison into the PNG `path`, streamed in bands like `tripaint render`, so memory
/// stays flat in the image size: each band of A and of B is rendered, combined and encoded before
/// the next.
fn write_picture(
    path: &Path,
    a: &Canvas,
    b: &Canvas,
    view: &View,
    mode: Mode,
    opacity: f32,
) -> Result<()> {
    let opts = RenderOptions::default();
    let (ta, tb) = (a.triangulation().triangles(), b.triangulation().triangles());
    let (w, h) = (view.width, view.height);
    let band = |y0: u32, rows: u32| -> Image {
        let ra = render_rows(ta, view, &opts, y0, rows);
        let rb = render_rows(tb, view, &opts, y0, rows);
        combine(&ra, &rb, mode, opacity)
    };
    let out_width = if mode == Mode::SideBySide { w * 2 } else { w };
    super::interrupt::clean_on_interrupt(path);
    let bar = super::progress(h as usize, "drawing");
    let result = png::save_bands(path, (out_width, h), None, band, |done, _| {
        bar.set_position(u64::from(done));
    });
    bar.finish_and_clear();
    Ok(result?)
}

/// One band of the side-by-side, onion or difference picture from the same band of A and B.
fn combine(ra: &Image, rb: &Image, mode: Mode, opacity: f32) -> Image {
    let (w, h) = (ra.width, ra.height);
    match mode {
        Mode::SideBySide => {
            let mut out = Image::new(w * 2, h);
            for y in 0..h {
                let row = &mut out.pixels[(y * 2 * w) as usize..((y + 1) * 2 * w) as usize];
                row[..w as usize].copy_from_slice(ra.row(y));
                row[w as usize..].copy_from_slice(rb.row(y));
            }
            out
        }
        Mode::Onion | Mode::Difference | Mode::Highlight => {
            let mut out = Image::new(w, h);
            for (o, (&pa, &pb)) in out.pixels.iter_mut().zip(ra.pixels.iter().zip(&rb.pixels)) {
                *o = match mode {
                    Mode::Onion => std::array::from_fn(|i| {
                        (f32::from(pa[i]) * (1.0 - opacity) + f32::from(pb[i]) * opacity).round()
                            as u8
                    }),
                    Mode::Highlight if pa != pb => tint(pb),
                    Mode::Highlight => grey(pb),
                    _ => {
                        let d = |i: usize| (u32::from(pa[i].abs_diff(pb[i])) * 4).min(255) as u8;
                        [d(0), d(1), d(2), 255]
                    }
                };
            }
            out
        }
    }
}

/// A changed pixel of B: 40% of the way to magenta, at least half opaque so that it shows on a
/// transparent canvas too.
fn tint(p: [u8; 4]) -> [u8; 4] {
    let mix = |v: u8, m: f32| (f32::from(v) + (m - f32::from(v)) * 0.4).round() as u8;
    [
        mix(p[0], 255.0),
        mix(p[1], 0.0),
        mix(p[2], 204.0),
        p[3].max(128),
    ]
}

/// An unchanged pixel: its luma, pulled towards mid grey, so that the painting stays
/// recognisable but carries no hue.
fn grey(p: [u8; 4]) -> [u8; 4] {
    let luma = 0.299 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.114 * f32::from(p[2]);
    let v = (90.0 + 0.4 * luma).round() as u8;
    [v, v, v, p[3]]
}
