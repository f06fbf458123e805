//! The tool panel (tools, brush sliders, colour picker and recent colours) and the status bar.

use egui::{Color32, RichText};

use super::canvas::{CanvasFrame, color32};
use crate::app::state::Editor;
use crate::app::tools::{MAX_SIZE_PX, MIN_SIZE_PX, Tool};
use crate::color::Rgba;

pub fn tools(ui: &mut egui::Ui, editor: &mut Editor) {
    ui.heading("Tools");
    for tool in Tool::ALL {
        ui.selectable_value(&mut editor.tools.tool, tool, tool.label());
    }
    ui.separator();
    let t = &mut editor.tools;
    ui.add(
        egui::Slider::new(&mut t.size, MIN_SIZE_PX..=MAX_SIZE_PX)
            .logarithmic(true)
            .text("size px"),
    )
    .on_hover_text("[ and ] change the size");
    ui.add(egui::Slider::new(&mut t.hardness, 0.0..=1.0).text("hardness"))
        .on_hover_text("The soft brush's fully opaque core, as a fraction of its radius");
    ui.add(egui::Slider::new(&mut t.opacity, 0.0..=1.0).text("opacity"));
    ui.separator();
    ui.label("Colour");
    let mut rgba = t.color.0;
    // The picker edits an sRGB byte colour; convert exactly back and forth.
    let mut srgb = [
        (rgba[0] * 255.0).round() as u8,
        (rgba[1] * 255.0).round() as u8,
        (rgba[2] * 255.0).round() as u8,
    ];
    if ui.color_edit_button_srgb(&mut srgb).changed() {
        rgba = [
            srgb[0] as f32 / 255.0,
            srgb[1] as f32 / 255.0,
            srgb[2] as f32 / 255.0,
            1.0,
        ];
        t.color = Rgba(rgba);
    }
    ui.horizontal_wrapped(|ui| {
        let recent = t.recent.clone();
        for c in recent {
            let (rect, r) = ui.allocate_exact_size(egui::vec2(18.0, 18.0), egui::Sense::click());
            ui.painter().rect_filled(rect, 2.0, color32(c).to_opaque());
            ui.painter().rect_stroke(
                rect,
                2.0,
                egui::Stroke::new(1.0, Color32::from_black_alpha(150)),
                egui::StrokeKind::Inside,
            );
            if r.clicked() {
                t.color = Rgba([c.0[0], c.0[1], c.0[2], 1.0]);
            }
        }
    });
    ui.separator();
    ui.checkbox(&mut editor.wireframe, "Wireframe (W)");
}

fn zoom_text(zoom: f64) -> String {
    if (0.01..10_000.0).contains(&zoom) {
        format!("{:.1}%", zoom * 100.0)
    } else {
        format!("{zoom:.3e}x")
    }
}

pub fn status_bar(ui: &mut egui::Ui, editor: &mut Editor, frame: Option<CanvasFrame>) {
    ui.horizontal(|ui| {
        let view = editor.view();
        ui.label(format!("zoom {}", zoom_text(view.zoom)));
        ui.separator();
        match frame.and_then(|f| f.cursor) {
            // Enough digits to tell neighbouring pixels apart at any zoom.
            Some(p) => {
                let digits = (view.zoom.log10().ceil().max(0.0) as usize + 1).min(15);
                ui.label(format!("x {:.*}  y {:.*}", digits, p.x, digits, p.y))
            }
            None => ui.label("x -  y -"),
        };
        ui.separator();
        let s = editor.shown_canvas().stats();
        ui.label(format!(
            "{} points  {} edges  {} triangles",
            s.points, s.boundary_edges, s.triangles
        ));
        ui.separator();
        if let Some(t) = editor.last_commit {
            ui.label(format!("last commit {:.1} ms", t.as_secs_f64() * 1e3));
            ui.separator();
        }
        if !editor.pending.is_empty() {
            ui.label(format!(
                "{} committing",
                super::plural(editor.pending.len(), "stroke")
            ));
            ui.separator();
        }
        if let Some(busy) = editor.busy()
            && busy.started.elapsed().as_secs_f64() > 0.3
        {
            ui.spinner();
            match busy.progress {
                Some((done, total)) if total > 0 => {
                    ui.add(
                        egui::ProgressBar::new(done as f32 / total as f32)
                            .desired_width(120.0)
                            .text(format!("{} {done}/{total}", busy.what)),
                    );
                }
                _ => {
                    ui.label(format!(
                        "{} ({:.1} s)",
                        busy.what,
                        busy.started.elapsed().as_secs_f64()
                    ));
                }
            }
            if busy.ticket.is_some() && ui.button("Cancel stroke").clicked() {
                editor.cancel_commit();
            }
            ui.separator();
        }
        if editor.is_dirty() {
            ui.label(RichText::new("* unsaved").color(Color32::from_rgb(230, 160, 60)));
            ui.separator();
        }
        if let Some(s) = &editor.status {
            let text = RichText::new(&s.text);
            ui.label(if s.error {
                text.color(Color32::from_rgb(240, 90, 80))
            } else {
                text
            });
        }
    });
}
