//! The history panel: a timeline slider over every snapshot in creation order, which shows each
//! snapshot as it is dragged (scrubbing) and makes the last one current on release, and the undo
//! tree (see [`crate::app::tree`]) with a node per snapshot in its stroke's colour, a ring for the
//! soft brush, the current snapshot marked. Clicking a node jumps to it. Only the rows in view
//! are drawn, so a history of thousands of snapshots costs a screenful per frame.

use egui::{Color32, Pos2, Rect, Sense, Slider, Stroke as Line, Vec2};

use super::canvas::color32;
use super::plural;
use crate::app::state::Editor;
use crate::app::tree::TreeLayout;
use crate::history::SnapshotId;
use crate::stroke::BrushKind;

const ROW: f32 = 18.0;
const LANE: f32 = 18.0;
const NODE: f32 = 5.5;

/// The layout, kept while the history has the same snapshots.
#[derive(Default)]
pub struct HistoryPanel {
    layout: Option<((u64, usize), TreeLayout)>,
}

pub fn show(ui: &mut egui::Ui, editor: &mut Editor, panel: &mut HistoryPanel) {
    ui.heading("History");
    timeline(ui, editor);
    ui.horizontal(|ui| {
        if ui.button("Undo").on_hover_text("Ctrl+Z").clicked() {
            editor.undo();
        }
        if ui
            .button("Redo")
            .on_hover_text("Ctrl+Shift+Z / Ctrl+Y")
            .clicked()
        {
            editor.redo();
        }
    });
    ui.label(format!(
        "{}, {}",
        plural(editor.history().len(), "snapshot"),
        plural(editor.history().branches().len(), "branch tip")
    ));
    ui.separator();
    let key = (editor.doc.opened, editor.history().len());
    if panel.layout.as_ref().is_none_or(|(k, _)| *k != key) {
        panel.layout = Some((key, TreeLayout::of(editor.history())));
    }
    let Some((_, layout)) = &panel.layout else {
        return;
    };
    tree(ui, editor, layout);
}

fn timeline(ui: &mut egui::Ui, editor: &mut Editor) {
    let last = editor.history().len().saturating_sub(1) as SnapshotId;
    let mut shown = editor.shown_id();
    let response = ui.add(
        Slider::new(&mut shown, 0..=last.max(1))
            .text("snapshot")
            .clamping(egui::SliderClamping::Always)
            // Smart aim snaps a drag to round numbers within a pixel of the pointer, which
            // skips most snapshots of a long history: every snapshot must be reachable. For
            // the same reason an arrow key steps one snapshot, not one point of the rail.
            .smart_aim(false)
            .step_by(1.0),
    );
    let response = response.on_hover_text("Drag to scrub through every snapshot");
    if response.changed() {
        let shown = shown.min(last);
        if response.dragged() {
            editor.scrub_to(shown);
        } else {
            editor.jump(shown);
        }
    }
    if response.drag_stopped() {
        editor.jump(editor.shown_id());
    }
}

fn tree(ui: &mut egui::Ui, editor: &mut Editor, layout: &TreeLayout) {
    let current = editor.history().current_id();
    let shown = editor.shown_id();
    let size = Vec2::new(
        (layout.lanes as f32 + 1.0) * LANE,
        (layout.depth as f32 + 1.0) * ROW,
    );
    let mut clicked = None;
    egui::ScrollArea::both()
        .auto_shrink([false, false])
        .show_viewport(ui, |ui, viewport| {
            let (rect, response) = ui.allocate_exact_size(size, Sense::click());
            let at = |depth: u32, lane: u32| {
                Pos2::new(
                    rect.min.x + (lane as f32 + 0.5) * LANE,
                    rect.min.y + (depth as f32 + 0.5) * ROW,
                )
            };
            let first = (viewport.min.y / ROW).floor().max(0.0) as u32;
            let last = (viewport.max.y / ROW).ceil() as u32 + 1;
            let painter = ui.painter();
            let history = editor.history();
            let edge = Line::new(1.5, ui.visuals().weak_text_color());
            for (id, node) in history.timeline() {
                let place = layout.places[id as usize];
                let parent_depth = place.depth.saturating_sub(1);
                // A node is drawn if it or the edge up to its parent is in view.
                if place.depth < first || parent_depth > last {
                    continue;
                }
                let p = at(place.depth, place.lane);
                if let Some(parent) = node.parent {
                    let pp = layout.places[parent as usize];
                    let q = at(pp.depth, pp.lane);
                    painter.line_segment([Pos2::new(p.x, q.y), p], edge);
                    painter.line_segment([q, Pos2::new(p.x, q.y)], edge);
                }
                let fill = node
                    .stroke
                    .as_ref()
                    .map_or(Color32::GRAY, |s| color32(s.brush.color).to_opaque());
                painter.circle_filled(p, NODE, fill);
                if let Some(BrushKind::Soft { .. }) = node.stroke.as_ref().map(|s| s.brush.kind) {
                    painter.circle_stroke(p, NODE + 2.5, Line::new(1.5, fill.gamma_multiply(0.6)));
                }
                painter.circle_stroke(p, NODE, Line::new(1.0, Color32::from_black_alpha(160)));
                if id == current {
                    painter.circle_stroke(
                        p,
                        NODE + 4.0,
                        Line::new(2.0, ui.visuals().selection.stroke.color),
                    );
                }
                if id == shown && shown != current {
                    painter.circle_stroke(p, NODE + 4.0, Line::new(1.5, Color32::YELLOW));
                }
            }
            if let Some(pos) = response
                .interact_pointer_pos()
                .filter(|_| response.clicked())
            {
                clicked = nearest(layout, rect, pos);
            }
            if let Some(pos) = response.hover_pos()
                && let Some(id) = nearest(layout, rect, pos)
            {
                response.on_hover_text(describe(editor, id));
            }
        });
    if let Some(id) = clicked {
        editor.jump(id);
    }
}

/// The snapshot whose node is under `pos`, if any.
fn nearest(layout: &TreeLayout, rect: Rect, pos: Pos2) -> Option<SnapshotId> {
    let depth = ((pos.y - rect.min.y) / ROW).floor() as i64;
    let lane = ((pos.x - rect.min.x) / LANE).floor() as i64;
    layout
        .places
        .iter()
        .position(|p| p.depth as i64 == depth && p.lane as i64 == lane)
        .map(|i| i as SnapshotId)
}

fn describe(editor: &Editor, id: SnapshotId) -> String {
    let Ok(node) = editor.history().node(id) else {
        return String::new();
    };
    match &node.stroke {
        None => format!("#{id}: blank canvas"),
        Some(s) => {
            let kind = match s.brush.kind {
                BrushKind::Hard => "hard brush".to_string(),
                BrushKind::Soft { hardness } => format!("soft brush, hardness {hardness:.2}"),
            };
            let [r, g, b, a] = s.brush.color.to_rgba8();
            format!(
                "#{id}: {kind}, {:.1} px at zoom {:.3e}, colour #{r:02x}{g:02x}{b:02x}{a:02x}, {}",
                s.brush.radius,
                s.view.zoom,
                plural(s.samples.len(), "sample")
            )
        }
    }
}
