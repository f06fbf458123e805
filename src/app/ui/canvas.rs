//! The canvas area: the snapshot drawn by the GPU renderer, the live preview of the stroke
//! being painted and of strokes waiting for their commit, the brush outline, and the pointer
//! input that pans, zooms and paints.
//!
//! Input is turned into screen pixels of the canvas area (egui points times pixels per point,
//! origin at the area's top-left), the units of [`View`], so brush sizes are physical pixels.
//! The preview is drawn with egui shapes through the *current* view, so it stays under the
//! pointer while the camera moves; it is the stroke the brush model defines (round caps and
//! joins, the soft brush's opaque core and falloff ring), which is what the engine vectorizes.

use std::sync::{Arc, Mutex};

use egui::{
    Color32, CursorIcon, Key, PointerButton, Pos2, Sense, Shape, Stroke as Line, TextureHandle,
};
use glam::DVec2;

use super::paint_callback::{CanvasCallback, PrepareReport, Slot};
use crate::app::state::Editor;
use crate::app::tools::Tool;
use crate::app::view::Viewport;
use crate::color::Rgba;
use crate::gpu::DrawOptions;
use crate::stroke::{BrushKind, Stroke, View};

/// Zoom per wheel notch.
const WHEEL_ZOOM: f64 = 1.2;
/// Screen radius past which a preview disc is not drawn (it covers the whole area anyway and
/// huge coordinates only strain the tessellator).
const MAX_PREVIEW_RADIUS: f32 = 1e5;
/// Colour outside the canvas.
pub const OUTSIDE: Rgba = Rgba([0.16, 0.16, 0.18, 1.0]);

/// Per-frame facts the rest of the window shows (status bar).
#[derive(Clone, Copy, Debug)]
pub struct CanvasFrame {
    /// Where the canvas area is in the window (egui points).
    pub rect: egui::Rect,
    /// The canvas point under the pointer, if it is over the canvas area.
    pub cursor: Option<DVec2>,
}

pub fn color32(c: Rgba) -> Color32 {
    let [r, g, b, a] = c.to_rgba8();
    Color32::from_rgba_unmultiplied(r, g, b, a)
}

/// The texture of the preview picture of the file being opened, kept while that open lasts.
#[derive(Default)]
pub struct PreviewTexture(Option<(u64, TextureHandle)>);

/// Shows the canvas area filling `ui`, handling its input.
pub fn show(
    ui: &mut egui::Ui,
    editor: &mut Editor,
    report: &Arc<Mutex<PrepareReport>>,
    preview: &mut PreviewTexture,
) -> CanvasFrame {
    let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
    let ppp = ui.ctx().pixels_per_point() as f64;
    editor.set_viewport(Viewport::of(
        rect.width() as f64 * ppp,
        rect.height() as f64 * ppp,
    ));
    let to_px = |p: Pos2| DVec2::new((p.x - rect.min.x) as f64, (p.y - rect.min.y) as f64) * ppp;

    handle_input(ui, editor, &response, &to_px, ppp);

    let view = editor.view();
    let painter = ui.painter_at(rect);
    let to_pt = |p: DVec2| {
        let s = view.to_screen(p) / ppp;
        Pos2::new(rect.min.x + s.x as f32, rect.min.y + s.y as f32)
    };
    if editor.opening.is_some() {
        // The document on screen is about to be replaced: the file's preview, if it has one,
        // stands for it until its history is built.
        painter.rect_filled(rect, 0.0, color32(OUTSIDE));
        if let Some(o) = &editor.opening
            && let Some(p) = &o.preview
        {
            let texture = preview_texture(ui.ctx(), preview, o.serial, &p.image);
            let at = egui::Rect::from_min_max(to_pt(DVec2::ZERO), to_pt(p.canvas_size));
            let uv = egui::Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
            painter.image(texture.id(), at, uv, Color32::WHITE);
        }
        opening_progress(ui, editor, rect);
        return CanvasFrame { rect, cursor: None };
    }
    preview.0 = None;
    ui.painter().add(egui_wgpu::Callback::new_paint_callback(
        rect,
        CanvasCallback {
            slot: Slot::Main,
            canvas: editor.shown_canvas().clone(),
            view,
            options: DrawOptions {
                wireframe: editor.wireframe,
                outside: OUTSIDE,
            },
            report: report.clone(),
        },
    ));
    for p in &editor.pending {
        painter.extend(stroke_shapes(&p.stroke, &view, ppp, &to_pt));
    }
    if let Some(stroke) = editor.gesture.as_ref().and_then(|g| g.stroke()) {
        painter.extend(stroke_shapes(&stroke, &view, ppp, &to_pt));
    }

    let hover = response.hover_pos();
    if let Some(pos) = hover {
        draw_cursor(ui, editor, pos, ppp);
    }
    CanvasFrame {
        rect,
        cursor: hover.map(|p| editor.to_canvas(to_px(p))),
    }
}

/// The preview's texture, uploaded once per open.
fn preview_texture(
    ctx: &egui::Context,
    cache: &mut PreviewTexture,
    serial: u64,
    image: &crate::render::Image,
) -> TextureHandle {
    match &cache.0 {
        Some((s, t)) if *s == serial => t.clone(),
        _ => {
            let t = ctx.load_texture(
                "tripaint-preview",
                egui::ColorImage::from_rgba_unmultiplied(
                    [image.width as usize, image.height as usize],
                    image.pixels.as_flattened(),
                ),
                egui::TextureOptions::LINEAR,
            );
            cache.0 = Some((serial, t.clone()));
            t
        }
    }
}

/// A progress bar over the canvas area while a file opens.
fn opening_progress(ui: &mut egui::Ui, editor: &Editor, rect: egui::Rect) {
    let name = editor
        .opening
        .as_ref()
        .and_then(|o| o.path.file_name())
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let progress = editor.busy().and_then(|b| b.progress);
    let (fraction, text) = match progress {
        Some((done, total)) if total > 0 => (
            done as f32 / total as f32,
            format!("Opening {name}: {done} of {total} snapshots"),
        ),
        _ => (0.0, format!("Opening {name}")),
    };
    let at = egui::Rect::from_center_size(
        Pos2::new(rect.center().x, rect.max.y - 40.0),
        egui::vec2(rect.width().min(420.0), 22.0),
    );
    ui.put(
        at,
        egui::ProgressBar::new(fraction)
            .text(text)
            .animate(progress.is_none()),
    );
}

/// Wheel events of this frame as notches (lines), whatever unit the platform sent.
fn wheel_notches(i: &egui::InputState) -> f64 {
    i.events
        .iter()
        .filter_map(|e| match e {
            egui::Event::MouseWheel { unit, delta, .. } => Some(match unit {
                egui::MouseWheelUnit::Line => delta.y as f64,
                egui::MouseWheelUnit::Point => delta.y as f64 / 50.0,
                egui::MouseWheelUnit::Page => delta.y as f64 * 10.0,
            }),
            _ => None,
        })
        .sum()
}

/// Pan (middle-drag, Space-drag, or any primary drag when `primary_pans`) and zoom about the
/// cursor (wheel, pinch).
pub fn navigate(
    ui: &egui::Ui,
    editor: &mut Editor,
    response: &egui::Response,
    to_px: &dyn Fn(Pos2) -> DVec2,
    ppp: f64,
    primary_pans: bool,
) {
    let (space, wheel, pinch) = ui.input(|i| {
        (
            i.key_down(Key::Space),
            wheel_notches(i),
            i.zoom_delta() as f64,
        )
    });
    let primary = response.dragged_by(PointerButton::Primary) && (space || primary_pans);
    if response.dragged_by(PointerButton::Middle) || primary {
        let d = response.drag_delta();
        editor.pan(DVec2::new(d.x as f64, d.y as f64) * ppp);
    }
    if let Some(pos) = response.hover_pos() {
        let mut factor = WHEEL_ZOOM.powf(wheel);
        if pinch != 1.0 && wheel == 0.0 {
            factor *= pinch;
        }
        if factor != 1.0 && factor.is_finite() {
            let _ = editor.zoom_about(to_px(pos), factor);
        }
    }
}

fn handle_input(
    ui: &egui::Ui,
    editor: &mut Editor,
    response: &egui::Response,
    to_px: &dyn Fn(Pos2) -> DVec2,
    ppp: f64,
) {
    navigate(ui, editor, response, to_px, ppp, false);
    let (space, alt, moves, primary_down, primary_pressed, press_origin) = ui.input(|i| {
        (
            i.key_down(Key::Space),
            i.modifiers.alt,
            pointer_moves(&i.events, &mut editor.pen_force),
            i.pointer.primary_down(),
            i.pointer.primary_pressed(),
            i.pointer.press_origin(),
        )
    });
    // Where the platform reports no force (a mouse, X11 tablets), full pressure.
    let pressure = editor.pen_force.map_or(1.0, f64::from);

    // Paint: from the press on the canvas until the button comes up.
    let painting_tool = editor.tools.tool != Tool::Eyedropper && !alt;
    if editor.gesture.is_none() {
        let pressed_here = response.is_pointer_button_down_on() && primary_down && !space;
        if pressed_here && primary_pressed {
            if let Some(origin) = press_origin.or(response.interact_pointer_pos()) {
                if painting_tool {
                    editor.begin_stroke(to_px(origin), pressure);
                } else {
                    editor.pick_color(to_px(origin));
                }
            }
        } else if pressed_here
            && !painting_tool
            && let Some(p) = response.interact_pointer_pos()
        {
            editor.pick_color(to_px(p));
        }
    }
    if editor.gesture.is_some() {
        for (p, force) in moves {
            editor.extend_stroke(to_px(p), force.map_or(1.0, f64::from));
        }
        if !primary_down {
            editor.end_stroke();
            editor.pen_force = None;
        } else if ui.input(|i| i.key_pressed(Key::Escape)) {
            editor.abort_stroke();
            editor.info("Stroke abandoned".into());
        }
    }
}

/// The frame's pointer moves in order, each with the pen force last reported before it. A pen
/// or a touch screen reports its force as an [`egui::Event::Touch`] ahead of the pointer move
/// egui-winit makes of it; `force` carries the last one over from frame to frame.
fn pointer_moves(events: &[egui::Event], force: &mut Option<f32>) -> Vec<(Pos2, Option<f32>)> {
    let mut moves = Vec::new();
    for e in events {
        match e {
            egui::Event::Touch { force: f, .. } if f.is_some() => *force = *f,
            egui::Event::PointerMoved(p) => moves.push((*p, *force)),
            _ => {}
        }
    }
    moves
}

/// The brush outline under the pointer (a crosshair for the eyedropper).
fn draw_cursor(ui: &egui::Ui, editor: &Editor, pos: Pos2, ppp: f64) {
    let painter = ui.painter();
    let alt = ui.input(|i| i.modifiers.alt);
    if editor.tools.tool == Tool::Eyedropper || alt {
        ui.ctx().set_cursor_icon(CursorIcon::Crosshair);
        return;
    }
    ui.ctx().set_cursor_icon(CursorIcon::None);
    let r = (editor.tools.size / ppp) as f32;
    let r = r.clamp(0.5, MAX_PREVIEW_RADIUS);
    painter.circle_stroke(pos, r + 1.0, Line::new(1.0, Color32::from_black_alpha(200)));
    painter.circle_stroke(pos, r, Line::new(1.0, Color32::from_white_alpha(220)));
    if editor.tools.tool == Tool::SoftBrush {
        let inner = (r * editor.tools.hardness as f32).max(0.5);
        painter.circle_stroke(pos, inner, Line::new(1.0, Color32::from_white_alpha(120)));
    }
    painter.circle_filled(pos, 1.0, Color32::from_black_alpha(200));
}

/// The preview of `stroke` through `view`: discs at the samples and thick segments between them
/// (the hard brush's round caps and joins); a soft brush adds its falloff ring at a lower alpha.
pub fn stroke_shapes(
    stroke: &Stroke,
    view: &View,
    ppp: f64,
    to_pt: &dyn Fn(DVec2) -> Pos2,
) -> Vec<Shape> {
    let color = stroke.brush.color;
    let layers = match stroke.brush.kind {
        BrushKind::Hard => vec![(1.0, 1.0)],
        // The falloff ring (mean coverage about one half) under the opaque core.
        BrushKind::Soft { hardness } => vec![(1.0, 0.4), (hardness.max(0.05), 1.0)],
    };
    let mut shapes = Vec::new();
    for (fraction, alpha) in layers {
        let c = color32(color.with_coverage(alpha as f32));
        let radius = |i: usize| (stroke.sample_radius(i) * view.zoom / ppp * fraction) as f32;
        let pts: Vec<Pos2> = stroke.samples.iter().map(|s| to_pt(s.pos)).collect();
        for (i, &p) in pts.iter().enumerate() {
            let r = radius(i);
            if r.is_finite() && r <= MAX_PREVIEW_RADIUS && p.x.abs() < 1e6 && p.y.abs() < 1e6 {
                shapes.push(Shape::circle_filled(p, r.max(0.5), c));
            }
            if i > 0 {
                let (q, rq) = (pts[i - 1], radius(i - 1));
                let w = (r + rq).max(1.0);
                if w.is_finite()
                    && w <= 2.0 * MAX_PREVIEW_RADIUS
                    && q.x.abs() < 1e6
                    && p.x.abs() < 1e6
                {
                    shapes.push(Shape::line_segment([q, p], Line::new(w, c)));
                }
            }
        }
    }
    shapes
}
