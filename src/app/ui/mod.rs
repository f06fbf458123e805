//! The editor window: menus, shortcuts, panels, dialogs and the canvas area, over the
//! widget-free [`Editor`] state.
//!
//! Each frame: apply the worker's events, handle shortcuts and dropped files, then lay out the
//! menu bar, status bar, tool panel, history panel and the canvas. Every action that would
//! replace an unsaved document (new, open, drop, close) first asks Save / Discard / Cancel.

pub mod canvas;
pub mod compare;
pub mod history_panel;
pub mod paint_callback;
pub mod panels;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use egui::{Key, KeyboardShortcut, Modifiers, ViewportCommand};

use super::AppOptions;
use super::state::Editor;
use super::tools::Tool;
use crate::color::Rgba;
use canvas::CanvasFrame;
use history_panel::HistoryPanel;
use paint_callback::PrepareReport;

pub use super::plural;

/// Default size of a new canvas, in canvas units.
pub const NEW_CANVAS: (f64, f64) = (1200.0, 800.0);

/// What to do once the unsaved-changes question is answered.
#[derive(Clone, Debug, PartialEq)]
enum Then {
    New,
    /// Open this file, or ask for one.
    Open(Option<PathBuf>),
    Close,
}

#[derive(Clone, Debug, PartialEq)]
enum Dialog {
    New {
        width: f64,
        height: f64,
        background: [u8; 3],
    },
    Unsaved(Then),
    /// A recovery file from a session that did not end cleanly.
    Recovery {
        belongs_to: Option<PathBuf>,
    },
}

pub struct TripaintApp {
    pub editor: Editor,
    history_panel: HistoryPanel,
    compare_cache: compare::CompareCache,
    dialog: Option<Dialog>,
    /// Close the window once the save in flight has finished.
    close_after_save: bool,
    allow_close: bool,
    title: String,
    report: Arc<Mutex<PrepareReport>>,
    preview: canvas::PreviewTexture,
    /// Where the canvas area was last frame (egui points), for tests that aim at it.
    pub canvas_frame: Option<CanvasFrame>,
    /// The wgpu adapter eframe renders with, for benchmark reports.
    adapter: Option<String>,
}

impl TripaintApp {
    pub fn new(cc: &eframe::CreationContext<'_>, options: AppOptions) -> TripaintApp {
        let adapter = cc.wgpu_render_state.as_ref().map(|state| {
            paint_callback::install(state);
            state.adapter.get_info().name
        });
        let ctx = cc.egui_ctx.clone();
        let wake = Arc::new(move || ctx.request_repaint());
        let (w, h) = NEW_CANVAS;
        let blank = Editor::blank(w, h, Rgba::WHITE).expect("the default canvas is valid");
        let mut editor = Editor::new(blank, None, options.recovery.clone(), wake);
        let mut dialog = None;
        if let Some(belongs_to) = options.recovery.as_ref().and_then(|r| r.pending()) {
            dialog = Some(Dialog::Recovery { belongs_to });
        }
        if let Some(path) = options.open {
            editor.open(path);
        }
        TripaintApp {
            editor,
            history_panel: HistoryPanel::default(),
            compare_cache: compare::CompareCache::default(),
            dialog,
            close_after_save: false,
            allow_close: false,
            title: String::new(),
            report: Arc::new(Mutex::new(PrepareReport::default())),
            preview: canvas::PreviewTexture::default(),
            canvas_frame: None,
            adapter,
        }
    }

    /// The CPU time the renderer's last prepare took (for the frame-time measurement).
    pub fn last_prepare(&self) -> PrepareReport {
        self.report.lock().map(|r| *r).unwrap_or_default()
    }

    /// The name of the GPU adapter (`llvmpipe` for Mesa's lavapipe), if rendering on wgpu.
    pub fn gpu_adapter(&self) -> Option<String> {
        self.adapter.clone()
    }

    /// Whether the compare view is still computing, off the UI thread, a pair's changed
    /// triangles or its pictures (onion skin, difference).
    pub fn is_finding_changes(&self) -> bool {
        self.compare_cache.is_computing()
    }

    // ----- file actions -----

    /// Runs `then`, first asking about unsaved changes.
    fn guarded(&mut self, then: Then) {
        if self.editor.is_dirty() {
            self.dialog = Some(Dialog::Unsaved(then));
        } else {
            self.run(then);
        }
    }

    fn run(&mut self, then: Then) {
        match then {
            Then::New => {
                let (width, height) = NEW_CANVAS;
                self.dialog = Some(Dialog::New {
                    width,
                    height,
                    background: [255, 255, 255],
                });
            }
            Then::Open(Some(path)) => self.editor.open(path),
            Then::Open(None) => {
                if let Some(path) = rfd::FileDialog::new()
                    .add_filter("tripaint painting", &["tri"])
                    .pick_file()
                {
                    self.editor.open(path);
                }
            }
            Then::Close => {
                self.allow_close = true;
                self.editor.discard_recovery();
            }
        }
    }

    fn save(&mut self) -> bool {
        match self.editor.doc.path.clone() {
            Some(path) => {
                self.editor.save_to(path);
                true
            }
            None => self.save_as(),
        }
    }

    fn save_as(&mut self) -> bool {
        let mut dialog = rfd::FileDialog::new().add_filter("tripaint painting", &["tri"]);
        if let Some(name) = self.editor.doc.path.as_ref().and_then(|p| p.file_name()) {
            dialog = dialog.set_file_name(name.to_string_lossy());
        } else {
            dialog = dialog.set_file_name("painting.tri");
        }
        match dialog.save_file() {
            Some(path) => {
                self.editor.save_to(path);
                true
            }
            None => false,
        }
    }

    fn export(&mut self) {
        if let Some(path) = rfd::FileDialog::new()
            .add_filter("PNG image", &["png"])
            .add_filter("PDF", &["pdf"])
            .add_filter("SVG", &["svg"])
            .add_filter("mesh JSON", &["json"])
            .set_file_name("painting.png")
            .save_file()
        {
            self.editor.export(path);
        }
    }

    // ----- input -----

    fn shortcuts(&mut self, ctx: &egui::Context) {
        let cmd = Modifiers::COMMAND;
        let shift_cmd = Modifiers::COMMAND | Modifiers::SHIFT;
        let take = |m: Modifiers, k: Key| {
            ctx.input_mut(|i| i.consume_shortcut(&KeyboardShortcut::new(m, k)))
        };
        // The most specific first: Ctrl+Shift+Z would also match Ctrl+Z.
        if take(shift_cmd, Key::Z) || take(cmd, Key::Y) {
            self.editor.redo();
        }
        if take(cmd, Key::Z) {
            self.editor.undo();
        }
        if take(shift_cmd, Key::S) {
            self.save_as();
        }
        if take(cmd, Key::S) {
            self.save();
        }
        if take(cmd, Key::O) {
            self.guarded(Then::Open(None));
        }
        if take(cmd, Key::N) {
            self.guarded(Then::New);
        }
        if take(cmd, Key::Num0) || take(Modifiers::NONE, Key::Home) {
            self.editor.fit();
        }
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let plain = |k: Key| ctx.input(|i| i.modifiers.is_none() && i.key_pressed(k));
        let tools = [
            (Key::B, Tool::Brush),
            (Key::A, Tool::SoftBrush),
            (Key::E, Tool::Eraser),
            (Key::I, Tool::Eyedropper),
        ];
        for (key, tool) in tools {
            if plain(key) {
                self.editor.tools.tool = tool;
            }
        }
        if plain(Key::W) {
            self.editor.wireframe = !self.editor.wireframe;
        }
        if plain(Key::OpenBracket) {
            self.editor.tools.grow(-1);
        }
        if plain(Key::CloseBracket) {
            self.editor.tools.grow(1);
        }
    }

    fn window_events(&mut self, ctx: &egui::Context) {
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .filter(|p| !p.as_os_str().is_empty())
                .collect()
        });
        if let Some(path) = dropped.into_iter().next() {
            self.guarded(Then::Open(Some(path)));
        }
        if ctx.input(|i| i.viewport().close_requested()) && !self.allow_close {
            if self.editor.is_dirty() {
                ctx.send_viewport_cmd(ViewportCommand::CancelClose);
                self.dialog = Some(Dialog::Unsaved(Then::Close));
            } else {
                self.run(Then::Close);
            }
        }
        if self.close_after_save && !self.editor.is_dirty() && self.editor.busy().is_none() {
            self.close_after_save = false;
            self.allow_close = true;
            ctx.send_viewport_cmd(ViewportCommand::Close);
        }
        let name = self
            .editor
            .doc
            .path
            .as_ref()
            .map_or("untitled".to_string(), |p| {
                p.file_name()
                    .map_or(p.display().to_string(), |n| n.to_string_lossy().into())
            });
        let title = format!(
            "{}{name} - tripaint",
            if self.editor.is_dirty() { "* " } else { "" }
        );
        if title != self.title {
            ctx.send_viewport_cmd(ViewportCommand::Title(title.clone()));
            self.title = title;
        }
    }

    // ----- widgets -----

    fn menu(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui.button("New...  Ctrl+N").clicked() {
                    self.guarded(Then::New);
                }
                if ui.button("Open...  Ctrl+O").clicked() {
                    self.guarded(Then::Open(None));
                }
                if ui.button("Save  Ctrl+S").clicked() {
                    self.save();
                }
                if ui.button("Save as...  Ctrl+Shift+S").clicked() {
                    self.save_as();
                }
                if ui.button("Export shown snapshot...").clicked() {
                    self.export();
                }
            });
            ui.menu_button("Edit", |ui| {
                if ui.button("Undo  Ctrl+Z").clicked() {
                    self.editor.undo();
                }
                if ui.button("Redo  Ctrl+Shift+Z").clicked() {
                    self.editor.redo();
                }
            });
            ui.menu_button("View", |ui| {
                if ui.button("Fit canvas  Ctrl+0").clicked() {
                    self.editor.fit();
                }
                ui.checkbox(&mut self.editor.wireframe, "Wireframe  W");
            });
        });
    }

    fn dialogs(&mut self, ctx: &egui::Context) {
        let Some(dialog) = self.dialog.clone() else {
            return;
        };
        let mut close = false;
        let modal = egui::Modal::new(egui::Id::unique("tripaint-dialog")).show(ctx, |ui| {
            match dialog.clone() {
                Dialog::New {
                    mut width,
                    mut height,
                    mut background,
                } => {
                    ui.heading("New painting");
                    ui.horizontal(|ui| {
                        ui.label("Width");
                        ui.add(egui::DragValue::new(&mut width).range(1.0..=1e9));
                        ui.label("Height");
                        ui.add(egui::DragValue::new(&mut height).range(1.0..=1e9));
                    });
                    ui.horizontal(|ui| {
                        ui.label("Background");
                        ui.color_edit_button_srgb(&mut background);
                    });
                    self.dialog = Some(Dialog::New {
                        width,
                        height,
                        background,
                    });
                    ui.horizontal(|ui| {
                        if ui.button("Create").clicked() {
                            let bg = Rgba::new(
                                background[0] as f32 / 255.0,
                                background[1] as f32 / 255.0,
                                background[2] as f32 / 255.0,
                                1.0,
                            );
                            match Editor::blank(width, height, bg) {
                                Ok(h) => self.editor.new_document(h),
                                Err(e) => self.editor.error(e),
                            }
                            close = true;
                        }
                        if ui.button("Cancel").clicked() {
                            close = true;
                        }
                    });
                }
                Dialog::Unsaved(then) => {
                    ui.heading("Unsaved changes");
                    ui.label("The painting has changes that are not saved.");
                    ui.horizontal(|ui| {
                        if ui.button("Save").clicked() {
                            close = true;
                            if self.save() {
                                match then.clone() {
                                    Then::Close => self.close_after_save = true,
                                    other => self.run(other),
                                }
                            }
                        }
                        if ui.button("Discard").clicked() {
                            close = true;
                            self.run(then.clone());
                            if then == Then::Close {
                                ctx.send_viewport_cmd(ViewportCommand::Close);
                            }
                        }
                        if ui.button("Cancel").clicked() {
                            close = true;
                        }
                    });
                }
                Dialog::Recovery { belongs_to } => {
                    ui.heading("Restore unsaved work?");
                    ui.label(match &belongs_to {
                        Some(p) => format!("tripaint kept unsaved changes to {}.", p.display()),
                        None => "tripaint kept an unsaved painting from the last session.".into(),
                    });
                    ui.horizontal(|ui| {
                        if ui.button("Restore").clicked() {
                            self.editor.restore();
                            close = true;
                        }
                        if ui.button("Discard").clicked() {
                            self.editor.discard_recovery();
                            close = true;
                        }
                    });
                }
            }
        });
        // An answer may have opened the next dialog (Unsaved then New): keep that one.
        let same = self
            .dialog
            .as_ref()
            .is_some_and(|d| std::mem::discriminant(d) == std::mem::discriminant(&dialog));
        if (close || modal.should_close()) && same {
            self.dialog = None;
        }
    }
}

impl eframe::App for TripaintApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.editor.poll();
        if self.dialog.is_none() {
            self.shortcuts(&ctx);
        }
        self.window_events(&ctx);
        egui::Panel::top("menu").show(ui, |ui| self.menu(ui));
        let frame = self.canvas_frame;
        egui::Panel::bottom("status")
            .show(ui, |ui| panels::status_bar(ui, &mut self.editor, frame));
        egui::Panel::left("tools")
            .resizable(false)
            .default_size(170.0)
            .show(ui, |ui| panels::tools(ui, &mut self.editor));
        egui::Panel::right("history")
            .resizable(true)
            .default_size(230.0)
            .show(ui, |ui| {
                egui::CollapsingHeader::new("Compare")
                    .default_open(false)
                    .show(ui, |ui| compare::controls(ui, &mut self.editor));
                ui.separator();
                history_panel::show(ui, &mut self.editor, &mut self.history_panel)
            });
        egui::CentralPanel::no_frame().show(ui, |ui| match self.editor.compare {
            Some(c) => {
                let rect = compare::show(
                    ui,
                    &mut self.editor,
                    c,
                    &mut self.compare_cache,
                    &self.report,
                );
                self.canvas_frame = Some(CanvasFrame { rect, cursor: None });
            }
            None => {
                self.canvas_frame = Some(canvas::show(
                    ui,
                    &mut self.editor,
                    &self.report,
                    &mut self.preview,
                ))
            }
        });
        self.dialogs(&ctx);
        // Keep frames coming while something is in flight, so progress shows.
        if !self.editor.pending.is_empty()
            || self.editor.busy().is_some()
            || self.editor.other.is_loading()
        {
            ctx.request_repaint_after(std::time::Duration::from_millis(50));
        }
    }
}
