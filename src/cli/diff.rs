//! `tripaint diff`: compare two versions of a painting, as numbers or as a picture.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use glam::DVec2;
use serde_json::{Value, json};

use tripaint::canvas::Canvas;
use tripaint::diff::{CanvasDiff, common_snapshot, diff, merge_boxes, stroke_path};
use tripaint::history::{History, SnapshotId};
use tripaint::render::cpu::{RenderOptions, render};
use tripaint::render::image::Image;
use tripaint::stroke::View;

#[derive(Args)]
pub struct DiffArgs {
    a: PathBuf,
    b: PathBuf,
    /// Snapshot of A (default: its current one).
    #[arg(long)]
    at_a: Option<SnapshotId>,
    /// Snapshot of B (default: its current one).
    #[arg(long)]
    at_b: Option<SnapshotId>,
    /// Print counts, strokes in between and changed regions as JSON.
    #[arg(long)]
    json: bool,
    /// Draw the comparison to this PNG (needs --view and --size).
    #[arg(long, requires_all = ["view", "size"])]
    image: Option<PathBuf>,
    /// View centre and zoom for --image: CX,CY,ZOOM.
    #[arg(long, value_parser = super::parse_view)]
    view: Option<(f64, f64, f64)>,
    /// Image size for --image: W,H (side-by-side doubles the width).
    #[arg(long, value_parser = super::parse_size)]
    size: Option<(u32, u32)>,
    /// How --image shows the difference.
    #[arg(long, value_enum, default_value_t = Mode::Highlight)]
    mode: Mode,
    /// Opacity of B over A in onion mode.
    #[arg(long, default_value_t = 0.5)]
    opacity: f32,
}

#[derive(Clone, Copy, ValueEnum)]
enum Mode {
    /// B, with the changed regions outlined and everything else dimmed.
    Highlight,
    /// A and B next to each other.
    SideBySide,
    /// B over A at --opacity.
    Onion,
    /// Per-pixel difference, amplified four times.
    Difference,
}

pub fn run(args: DiffArgs, load: impl Fn(&Path) -> Result<&'static History>) -> Result<()> {
    if !(0.0..=1.0).contains(&args.opacity) {
        bail!("--opacity {} must be within [0, 1]", args.opacity);
    }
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
        picture(ca, cb, &view, &regions, args.mode, args.opacity).write_png(path)?;
    }

    let summary = |h: &History, ids: &[SnapshotId]| -> Vec<Value> {
        ids.iter()
            .map(|&id| {
                let s = h.node(id).ok().and_then(|n| n.stroke.clone());
                json!({
                    "snapshot": id,
                    "brush": s.as_ref().map(|s| format!("{:?}", s.brush.kind)),
                    "radius": s.as_ref().map(|s| s.brush.radius),
                    "zoom": s.as_ref().map(|s| s.view.zoom),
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
        Some((x, y)) => println!(
            "common snapshot {x} (B: {y}); {undone} strokes only in A, {applied} strokes only in B"
        ),
        None => println!("unrelated paintings: compared as wholes"),
    }
    println!(
        "points  +{} -{} moved {}",
        c.points_added, c.points_removed, c.points_moved
    );
    println!("edges   +{} -{}", c.edges_added, c.edges_removed);
    println!(
        "arcs    +{} -{} changed {}",
        c.arcs_added, c.arcs_removed, c.arcs_changed
    );
    for r in regions {
        println!(
            "changed region [{:.6}, {:.6}] - [{:.6}, {:.6}]",
            r[0], r[1], r[2], r[3]
        );
    }
}

fn picture(
    a: &Canvas,
    b: &Canvas,
    view: &View,
    regions: &[[f64; 4]],
    mode: Mode,
    opacity: f32,
) -> Image {
    let opts = RenderOptions::default();
    let ra = render(a.triangulation().triangles(), view, &opts);
    let rb = render(b.triangulation().triangles(), view, &opts);
    let (w, h) = (view.width, view.height);
    match mode {
        Mode::SideBySide => {
            let mut out = Image::new(w * 2, h);
            for y in 0..h {
                for x in 0..w {
                    out.pixels[(y * 2 * w + x) as usize] = ra.get(x, y);
                    out.pixels[(y * 2 * w + w + x) as usize] = rb.get(x, y);
                }
            }
            out
        }
        Mode::Onion => {
            let mut out = Image::new(w, h);
            for (o, (pa, pb)) in out.pixels.iter_mut().zip(ra.pixels.iter().zip(&rb.pixels)) {
                *o = std::array::from_fn(|i| {
                    (f32::from(pa[i]) * (1.0 - opacity) + f32::from(pb[i]) * opacity).round() as u8
                });
            }
            out
        }
        Mode::Difference => {
            let mut out = Image::new(w, h);
            for (o, (pa, pb)) in out.pixels.iter_mut().zip(ra.pixels.iter().zip(&rb.pixels)) {
                let d = |i: usize| (pa[i].abs_diff(pb[i]) as u32 * 4).min(255) as u8;
                *o = [d(0), d(1), d(2), 255];
            }
            out
        }
        Mode::Highlight => {
            let screen: Vec<[f64; 4]> = regions
                .iter()
                .map(|r| {
                    let lo = view.to_screen(DVec2::new(r[0], r[1]));
                    let hi = view.to_screen(DVec2::new(r[2], r[3]));
                    // At least a few pixels, so a change at deep zoom is still visible.
                    let c = (lo + hi) * 0.5;
                    let half = ((hi - lo) * 0.5).max(DVec2::splat(3.0));
                    [c.x - half.x, c.y - half.y, c.x + half.x, c.y + half.y]
                })
                .collect();
            let mut out = rb;
            for y in 0..h {
                for x in 0..w {
                    let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                    let inside = |r: &[f64; 4], m: f64| {
                        px >= r[0] - m && px <= r[2] + m && py >= r[1] - m && py <= r[3] + m
                    };
                    let p = &mut out.pixels[(y * w + x) as usize];
                    if screen.iter().any(|r| inside(r, 0.0)) {
                        continue;
                    }
                    if screen.iter().any(|r| inside(r, 2.0)) {
                        *p = [255, 0, 200, 255];
                    } else {
                        // Dim: towards mid grey, keeping a hint of the painting.
                        *p = [p[0] / 3 + 85, p[1] / 3 + 85, p[2] / 3 + 85, p[3].max(128)];
                    }
                }
            }
            out
        }
    }
}
