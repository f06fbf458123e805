//! The compare view (see [`crate::app::compare`]): the shown snapshot against another, side by
//! side through the GPU renderer, or as an onion skin, a per-pixel difference (both from CPU
//! renders of the two snapshots, cached until the view or the pair changes), or the changed
//! triangles tinted over a greyed-out picture. Pan and zoom work as on the canvas; painting is
//! off while comparing.

use std::sync::{Arc, Mutex};

use egui::{Color32, Pos2, Rect, Sense, TextureHandle, TextureOptions};
use glam::DVec2;

use super::canvas::{OUTSIDE, color32, navigate};
use super::paint_callback::{CanvasCallback, PrepareReport, Slot};
use super::plural;
use crate::app::compare::{Compare, CompareMode, Source, difference, onion};
use crate::app::state::Editor;
use crate::app::view::Viewport;
use crate::canvas::{Canvas, RenderTri};
use crate::diff::{DiffCounts, changed_triangles, diff};
use crate::gpu::DrawOptions;
use crate::history::SnapshotId;
use crate::render::{Image, RenderOptions, render};
use crate::stroke::View;

/// Most changed triangles the highlight draws (beyond, the rest are left out and said so).
const MAX_HIGHLIGHT: usize = 400_000;
const TINT: [f32; 3] = [1.0, 0.45, 0.0];

/// Which two snapshots a cached result is of: the document (its `opened` count) and a snapshot
/// of it, and the other history (0 for the document's own, else the second file's serial) and
/// a snapshot of that.
type Pair = (u64, SnapshotId, u64, SnapshotId);

/// What the compare view keeps between frames.
#[derive(Default)]
pub struct CompareCache {
    images: Option<(ImageKey, TextureHandle, usize)>,
    changed: Option<(Pair, Highlight)>,
}

impl CompareCache {
    /// Whether the changed triangles of a pair are still being found.
    pub fn is_computing(&self) -> bool {
        matches!(self.changed, Some((_, Highlight::Computing(_))))
    }
}

/// The changed triangles of a pair. They are found on a thread of their own: between two
/// snapshots far apart in a large history they take seconds, and the window must not wait.
enum Highlight {
    Computing(std::sync::mpsc::Receiver<Changed>),
    Ready(Arc<Changed>),
}

/// What the highlight shows of a pair: the changed triangles and the structural diff's counts.
struct Changed {
    triangles: Vec<RenderTri>,
    counts: DiffCounts,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct ImageKey {
    pair: Pair,
    view: View,
    mode: CompareMode,
    onion: f32,
}

/// The controls, in the history panel.
pub fn controls(ui: &mut egui::Ui, editor: &mut Editor) {
    let mut on = editor.compare.is_some();
    if ui
        .checkbox(&mut on, "Compare with another snapshot")
        .changed()
    {
        let other = editor.history().current_id().saturating_sub(1);
        // The view changes shape (two halves for side by side): fit it again.
        editor.camera = None;
        editor.compare = on.then_some(Compare {
            source: Source::ThisHistory,
            other,
            mode: CompareMode::SideBySide,
            onion: 0.5,
        });
    }
    file_controls(ui, editor);
    let Some(c) = editor.compare else {
        return;
    };
    let Some(history) = editor.compare_history(c.source) else {
        return;
    };
    let last = history.len().saturating_sub(1) as SnapshotId;
    // Changed triangles mean something only between snapshots that share their history.
    let related = c.source == Source::ThisHistory
        || editor
            .other
            .loaded
            .as_ref()
            .is_some_and(|f| f.grafted.related());
    let Some(c) = &mut editor.compare else {
        return;
    };
    ui.add(egui::Slider::new(&mut c.other, 0..=last.max(1)).text("other snapshot"));
    c.other = c.other.min(last);
    for mode in CompareMode::ALL {
        let enabled = mode != CompareMode::Highlight || related;
        ui.add_enabled_ui(enabled, |ui| {
            ui.radio_value(&mut c.mode, mode, mode.label())
        })
        .response
        .on_disabled_hover_text("Another painting: it shares no triangles with this one");
    }
    if !related && c.mode == CompareMode::Highlight {
        c.mode = CompareMode::SideBySide;
    }
    if c.mode == CompareMode::Onion {
        ui.add(egui::Slider::new(&mut c.onion, 0.0..=1.0).text("onion"));
    }
}

/// Comparing with a second file: pick it, see its load progress, choose which history the
/// other snapshot comes from.
fn file_controls(ui: &mut egui::Ui, editor: &mut Editor) {
    if let Some((what, done, total)) = editor.other.progress() {
        let fraction = if total > 0 {
            done as f32 / total as f32
        } else {
            0.0
        };
        ui.add(egui::ProgressBar::new(fraction).text(format!("{what} {done}/{total}")));
    } else if ui
        .button("Compare with a file...")
        .on_hover_text("A snapshot of another .tri file: a version saved apart, say")
        .clicked()
        && let Some(path) = rfd::FileDialog::new()
            .add_filter("tripaint painting", &["tri"])
            .pick_file()
    {
        editor.compare_with_file(path);
    }
    let Some(file) = editor.other.loaded.clone() else {
        return;
    };
    let before_current = editor.history().current_id().saturating_sub(1);
    let Some(c) = &mut editor.compare else {
        return;
    };
    let name = file.path.file_name().unwrap_or_default().to_string_lossy();
    let before = c.source;
    ui.horizontal(|ui| {
        ui.label("Against");
        ui.radio_value(&mut c.source, Source::ThisHistory, "this painting");
        ui.radio_value(&mut c.source, Source::OtherFile, name.to_string());
    });
    if c.source != before {
        c.other = match c.source {
            Source::OtherFile => file.history().current_id(),
            Source::ThisHistory => before_current,
        };
    }
    if c.source == Source::OtherFile {
        ui.label(if file.grafted.related() {
            format!(
                "shares {} of its {} with this painting",
                plural(file.shared(), "snapshot"),
                file.history().len()
            )
        } else {
            "another painting: compared as pictures".to_string()
        });
    }
}

/// The compare view filling `ui`; returns the area the shown snapshot's view is in (the left
/// half, side by side).
pub fn show(
    ui: &mut egui::Ui,
    editor: &mut Editor,
    compare: Compare,
    cache: &mut CompareCache,
    report: &Arc<Mutex<PrepareReport>>,
) -> Rect {
    let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
    let ppp = ui.ctx().pixels_per_point() as f64;
    let side = compare.mode == CompareMode::SideBySide;
    let area = if side {
        Rect::from_min_size(rect.min, egui::vec2(rect.width() / 2.0, rect.height()))
    } else {
        rect
    };
    editor.set_viewport(Viewport::of(
        area.width() as f64 * ppp,
        area.height() as f64 * ppp,
    ));
    // Both halves of side by side map the pointer to the same view.
    let local = |p: Pos2| {
        let x = if side && p.x > area.max.x {
            p.x - area.width()
        } else {
            p.x
        };
        DVec2::new((x - area.min.x) as f64, (p.y - area.min.y) as f64) * ppp
    };
    navigate(ui, editor, &response, &local, ppp, true);
    let (a_id, b_id) = (editor.shown_id(), compare.other);
    let other_key = match compare.source {
        Source::ThisHistory => 0,
        Source::OtherFile => editor.other.loaded.as_ref().map_or(0, |f| f.serial),
    };
    let Some(b) = editor
        .compare_history(compare.source)
        .and_then(|h| h.canvas(b_id).ok())
    else {
        return area;
    };
    let Ok(a) = editor.history().canvas(a_id) else {
        return area;
    };
    let b_name = match compare.source {
        Source::ThisHistory => format!("#{b_id}"),
        Source::OtherFile => format!("#{b_id} of the other file"),
    };
    let f = Frame {
        ui,
        area,
        view: editor.view(),
        ppp,
        wireframe: editor.wireframe,
        report,
        pair: (editor.doc.opened, a_id, other_key, b_id),
        b_name,
        a: a.clone(),
        b: b.clone(),
    };
    match compare.mode {
        CompareMode::SideBySide => {
            let right = Rect::from_min_size(area.right_top(), area.size());
            f.draw(Slot::Main, &f.a, area);
            f.draw(Slot::Second, &f.b, right);
            f.label(format!("#{a_id}"), area.min);
            f.label(f.b_name.clone(), right.min);
        }
        CompareMode::Onion | CompareMode::Difference => f.pictures(compare, cache),
        CompareMode::Highlight => f.changed(cache),
    }
    area
}

/// One frame of the compare view: where it draws and the two snapshots.
struct Frame<'a> {
    ui: &'a egui::Ui,
    area: Rect,
    view: View,
    ppp: f64,
    wireframe: bool,
    report: &'a Arc<Mutex<PrepareReport>>,
    pair: Pair,
    /// How labels name the other snapshot.
    b_name: String,
    a: Canvas,
    b: Canvas,
}

impl Frame<'_> {
    /// Draws `canvas` in `r` through the GPU renderer of `slot`.
    fn draw(&self, slot: Slot, canvas: &Canvas, r: Rect) {
        self.ui
            .painter()
            .add(egui_wgpu::Callback::new_paint_callback(
                r,
                CanvasCallback {
                    slot,
                    canvas: canvas.clone(),
                    view: self.view,
                    options: DrawOptions {
                        wireframe: self.wireframe,
                        outside: OUTSIDE,
                    },
                    report: self.report.clone(),
                },
            ));
    }

    fn label(&self, text: String, at: Pos2) {
        self.ui.painter().text(
            at + egui::vec2(8.0, 8.0),
            egui::Align2::LEFT_TOP,
            text,
            egui::FontId::proportional(14.0),
            Color32::WHITE,
        );
    }

    /// Onion skin or difference: CPU renders of both snapshots, kept while nothing changes.
    fn pictures(&self, compare: Compare, cache: &mut CompareCache) {
        let (_, a_id, _, _) = self.pair;
        let key = ImageKey {
            pair: self.pair,
            view: self.view,
            mode: compare.mode,
            onion: compare.onion,
        };
        if cache.images.as_ref().is_none_or(|(k, _, _)| *k != key) {
            let (image, changed) = picture(&self.a, &self.b, &self.view, compare);
            let texture = self.ui.ctx().load_texture(
                "tripaint-compare",
                egui::ColorImage::from_rgba_unmultiplied(
                    [image.width as usize, image.height as usize],
                    image.pixels.as_flattened(),
                ),
                TextureOptions::NEAREST,
            );
            cache.images = Some((key, texture, changed));
        }
        if let Some((_, texture, changed)) = &cache.images {
            self.ui.painter().image(
                texture.id(),
                self.area,
                Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
                Color32::WHITE,
            );
            if compare.mode == CompareMode::Difference {
                self.label(
                    format!("#{a_id} against {}: {changed} pixels differ", self.b_name),
                    self.area.min,
                );
            }
        }
    }

    /// The other snapshot greyed out, with its triangles that the shown one lacks tinted.
    fn changed(&self, cache: &mut CompareCache) {
        let (_, a_id, _, _) = self.pair;
        self.draw(Slot::Main, &self.b, self.area);
        if cache.changed.as_ref().is_none_or(|(k, _)| *k != self.pair) {
            let (a, b) = (self.a.clone(), self.b.clone());
            let (tx, rx) = std::sync::mpsc::channel();
            let ctx = self.ui.ctx().clone();
            std::thread::spawn(move || {
                let changed = Changed {
                    triangles: changed_triangles(&a, &b),
                    counts: diff(&a, &b).counts(),
                };
                // The view may have moved on to another pair: then nobody listens.
                let _ = tx.send(changed);
                ctx.request_repaint();
            });
            cache.changed = Some((self.pair, Highlight::Computing(rx)));
        }
        let Some((_, state)) = &mut cache.changed else {
            return;
        };
        if let Highlight::Computing(rx) = state {
            match rx.try_recv() {
                Ok(changed) => *state = Highlight::Ready(Arc::new(changed)),
                Err(std::sync::mpsc::TryRecvError::Empty) => {
                    self.label(
                        format!("Finding what changed from #{a_id}..."),
                        self.area.min,
                    );
                    return;
                }
                // The thread panicked: say so rather than wait for ever.
                Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    self.label("Could not find the changed triangles".into(), self.area.min);
                    return;
                }
            }
        }
        let Highlight::Ready(changed) = state else {
            return;
        };
        let changed = changed.clone();
        let painter = self.ui.painter_at(self.area);
        painter.rect_filled(
            self.area,
            0.0,
            Color32::from_rgba_unmultiplied(110, 110, 110, 170),
        );
        let tris = &changed.triangles;
        let drawn = highlight(&painter, tris, &self.view, self.area, self.ppp);
        let partial = if drawn < tris.len() {
            format!(" ({drawn} in view drawn)")
        } else {
            String::new()
        };
        let c = changed.counts;
        self.label(
            format!(
                "{} of {} changed from #{a_id}{partial}; points +{} -{}, edges +{} -{}",
                plural(tris.len(), "triangle"),
                self.b_name,
                c.points_added,
                c.points_removed,
                c.edges_added,
                c.edges_removed,
            ),
            self.area.min,
        );
    }
}

/// The two snapshots rendered on the CPU and combined as the mode says.
fn picture(a: &Canvas, b: &Canvas, view: &View, compare: Compare) -> (Image, usize) {
    let opts = RenderOptions {
        samples_per_axis: 2,
        wireframe: None,
        outside: OUTSIDE,
    };
    let (ia, ib) = std::thread::scope(|s| {
        let ja = s.spawn(|| render(a.triangulation().triangles(), view, &opts));
        let ib = render(b.triangulation().triangles(), view, &opts);
        (
            ja.join()
                .unwrap_or_else(|_| Image::new(view.width, view.height)),
            ib,
        )
    });
    match compare.mode {
        CompareMode::Onion => (onion(&ia, &ib, compare.onion), 0),
        _ => difference(&ia, &ib),
    }
}

/// Draws the triangles in view, tinted; returns how many it drew.
fn highlight(
    painter: &egui::Painter,
    tris: &[RenderTri],
    view: &View,
    area: Rect,
    ppp: f64,
) -> usize {
    let to_pt = |p: DVec2| {
        let s = view.to_screen(p) / ppp;
        Pos2::new(area.min.x + s.x as f32, area.min.y + s.y as f32)
    };
    let (lo, hi) = (
        view.to_canvas(DVec2::ZERO),
        view.to_canvas(DVec2::new(view.width as f64, view.height as f64)),
    );
    let mut mesh = egui::Mesh::default();
    let mut drawn = 0;
    for t in tris {
        let tlo = t.p[0].min(t.p[1]).min(t.p[2]);
        let thi = t.p[0].max(t.p[1]).max(t.p[2]);
        if thi.x < lo.x || thi.y < lo.y || tlo.x > hi.x || tlo.y > hi.y {
            continue;
        }
        if drawn == MAX_HIGHLIGHT {
            break;
        }
        drawn += 1;
        let base = mesh.vertices.len() as u32;
        for (&p, c) in t.p.iter().zip(&t.c) {
            let [r, g, b, _] = c.0;
            let tinted = crate::color::Rgba::new(
                r * 0.5 + TINT[0] * 0.5,
                g * 0.5 + TINT[1] * 0.5,
                b * 0.5 + TINT[2] * 0.5,
                1.0,
            );
            mesh.colored_vertex(to_pt(p), color32(tinted));
        }
        mesh.add_triangle(base, base + 1, base + 2);
    }
    painter.add(egui::Shape::mesh(mesh));
    drawn
}
