//! The compare view (see [`crate::app::compare`]): the shown snapshot against another, side by
//! side through the GPU renderer, or as an onion skin, a per-pixel difference (both from CPU
//! renders of the two snapshots, made on a thread and kept until the view or the pair
//! changes), or the changed triangles tinted over a greyed-out picture. Pan and zoom work as
//! on the canvas; painting is off while comparing.

use std::sync::{Arc, Mutex};

use egui::{Color32, Pos2, Rect, Sense, TextureHandle, TextureOptions};
use glam::DVec2;

use super::canvas::{OUTSIDE, color32, navigate};
use super::paint_callback::{CanvasCallback, PrepareReport, Slot};
use super::plural;
use crate::app::background::{Latest, Wanted};
use crate::app::compare::{Compare, CompareMode, Source, difference};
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

/// What the compare view keeps between frames. Both of its results are computed off the UI
/// thread ([`Latest`]): CPU renders of a large painting, or the changed triangles between
/// snapshots far apart, take from a tenth of a second to seconds, and the window must not wait.
#[derive(Default)]
pub struct CompareCache {
    pictures: Latest<(Pair, View), Pictures>,
    /// The textures of the pictures last shown, and the result they were made from.
    textures: Option<(Arc<Pictures>, Textures)>,
    changed: Latest<Pair, Changed>,
}

impl CompareCache {
    /// Whether pictures or changed triangles are still being computed.
    pub fn is_computing(&self) -> bool {
        self.pictures.is_running() || self.changed.is_running()
    }
}

/// What the highlight shows of a pair: the changed triangles and the structural diff's counts.
struct Changed {
    triangles: Vec<RenderTri>,
    counts: DiffCounts,
}

/// The CPU renders of a pair through a view, for the onion skin and the difference.
struct Pictures {
    pair: Pair,
    view: View,
    a: Image,
    b: Image,
    difference: Image,
    /// How many pixels differ.
    changed: usize,
}

struct Textures {
    a: TextureHandle,
    b: TextureHandle,
    difference: TextureHandle,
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

    /// Onion skin or difference, from CPU renders of both snapshots. The onion's mix is the
    /// second picture drawn over the first at the slider's opacity, so moving the slider
    /// renders nothing. Until the renders for this view are there, the last ones are drawn
    /// where their view puts them (a pan or zoom goes on smoothly), or the shown snapshot.
    fn pictures(&self, compare: Compare, cache: &mut CompareCache) {
        let (a, b, view, pair) = (self.a.clone(), self.b.clone(), self.view, self.pair);
        let ctx = self.ui.ctx().clone();
        let wanted = cache.pictures.request(
            &(pair, view),
            move || render_pictures(&a, &b, view, pair),
            move || ctx.request_repaint(),
        );
        let (pictures, current) = match wanted {
            Wanted::Ready(p) => (p.clone(), true),
            Wanted::Pending(Some(p)) if p.pair == self.pair => (p.clone(), false),
            Wanted::Pending(_) => return self.rendering(),
            Wanted::Failed => {
                self.label("Could not render the snapshots".into(), self.area.min);
                return;
            }
        };
        let Some(rect) = self.rect_of(&pictures.view) else {
            return self.rendering();
        };
        let textures = self.textures(cache, &pictures);
        let painter = self.ui.painter_at(self.area);
        let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
        if compare.mode == CompareMode::Onion {
            painter.image(textures.a.id(), rect, uv, Color32::WHITE);
            let t = (compare.onion.clamp(0.0, 1.0) * 255.0).round() as u8;
            painter.image(textures.b.id(), rect, uv, Color32::from_white_alpha(t));
        } else {
            painter.image(textures.difference.id(), rect, uv, Color32::WHITE);
            let (_, a_id, _, _) = self.pair;
            self.label(
                format!(
                    "#{a_id} against {}: {} differ",
                    self.b_name,
                    plural(pictures.changed, "pixel")
                ),
                self.area.min,
            );
        }
        if !current {
            self.label("Rendering...".into(), self.area.min + egui::vec2(0.0, 20.0));
        }
    }

    /// While no picture of this pair can be drawn: the shown snapshot, and a word that the
    /// pictures are on their way.
    fn rendering(&self) {
        self.draw(Slot::Main, &self.a, self.area);
        self.label("Rendering both snapshots...".into(), self.area.min);
    }

    /// Where the picture rendered through `view` lies in this frame's view, in points; `None`
    /// when too far out to draw.
    fn rect_of(&self, view: &View) -> Option<Rect> {
        let corner = |s: DVec2| {
            let p = self.view.to_screen(view.to_canvas(s)) / self.ppp;
            (p.abs().max_element() < 1e6)
                .then(|| self.area.min + egui::vec2(p.x as f32, p.y as f32))
        };
        let size = DVec2::new(view.width as f64, view.height as f64);
        Some(Rect::from_min_max(corner(DVec2::ZERO)?, corner(size)?))
    }

    /// The textures of `pictures`, uploaded the first time they are shown.
    fn textures<'c>(&self, cache: &'c mut CompareCache, pictures: &Arc<Pictures>) -> &'c Textures {
        let fresh = cache
            .textures
            .as_ref()
            .is_none_or(|(p, _)| !Arc::ptr_eq(p, pictures));
        if fresh {
            let load = |name: &str, image: &Image| {
                self.ui.ctx().load_texture(
                    name,
                    egui::ColorImage::from_rgba_unmultiplied(
                        [image.width as usize, image.height as usize],
                        image.pixels.as_flattened(),
                    ),
                    TextureOptions::NEAREST,
                )
            };
            let textures = Textures {
                a: load("tripaint-compare-a", &pictures.a),
                b: load("tripaint-compare-b", &pictures.b),
                difference: load("tripaint-compare-difference", &pictures.difference),
            };
            cache.textures = Some((pictures.clone(), textures));
        }
        &cache.textures.as_ref().expect("just set").1
    }

    /// The other snapshot greyed out, with its triangles that the shown one lacks tinted.
    fn changed(&self, cache: &mut CompareCache) {
        let (_, a_id, _, _) = self.pair;
        self.draw(Slot::Main, &self.b, self.area);
        let (a, b) = (self.a.clone(), self.b.clone());
        let ctx = self.ui.ctx().clone();
        let wanted = cache.changed.request(
            &self.pair,
            move || Changed {
                triangles: changed_triangles(&a, &b),
                counts: diff(&a, &b).counts(),
            },
            move || ctx.request_repaint(),
        );
        let changed = match wanted {
            Wanted::Ready(changed) => changed.clone(),
            Wanted::Pending(_) => {
                let text = format!("Finding what changed from #{a_id}...");
                self.label(text, self.area.min);
                return;
            }
            Wanted::Failed => {
                self.label("Could not find the changed triangles".into(), self.area.min);
                return;
            }
        };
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

/// The two snapshots rendered on the CPU through `view`, and their difference.
fn render_pictures(a: &Canvas, b: &Canvas, view: View, pair: Pair) -> Pictures {
    let opts = RenderOptions {
        samples_per_axis: 2,
        wireframe: None,
        outside: OUTSIDE,
    };
    // A render that panics fails the whole job, which the view then reports (`Wanted::Failed`),
    // rather than comparing against a blank picture.
    let (ia, ib) = std::thread::scope(|s| {
        let ja = s.spawn(|| render(a.triangulation().triangles(), &view, &opts));
        let ib = render(b.triangulation().triangles(), &view, &opts);
        (
            ja.join().unwrap_or_else(|e| std::panic::resume_unwind(e)),
            ib,
        )
    });
    let (difference, changed) = difference(&ia, &ib);
    Pictures {
        pair,
        view,
        a: ia,
        b: ib,
        difference,
        changed,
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
