//! The editor: an egui window on eframe's wgpu backend, painting through the library.
//!
//! Data flow, one direction:
//!
//! ```text
//! ui (widgets, input) --Command--> worker (owns the History, commits, loads, saves, autosaves)
//!          ^                               |
//!          +--------- Event (Document) ----+        ui --paint callback--> gpu::MeshRenderer
//! ```
//!
//! * [`view`]: the camera (pan, zoom about the cursor to the engine's limit, fit).
//! * [`tools`]: tools and brush settings; a drag's samples become a [`crate::stroke::Stroke`].
//! * [`worker`]: the thread that owns the document, so the UI thread never commits a stroke.
//! * [`state`]: the editor's state apart from widgets ([`state::Editor`]), testable headless.
//! * [`tree`]: layout of the undo tree.
//! * [`background`]: results the window asks for every frame, computed off its thread.
//! * [`compare`]: the pictures of the compare view (onion skin, difference, changed triangles).
//! * [`ui`]: the window ([`ui::TripaintApp`]) and its widgets.
//!
//! The model modules never import this one.

pub mod background;
pub mod compare;
pub mod state;
pub mod tools;
pub mod tree;
pub mod ui;
pub mod view;
pub mod worker;

use std::path::PathBuf;

pub use ui::TripaintApp;
pub use worker::Recovery;

/// A count and its noun for the window's words: "1 snapshot", "2 snapshots".
pub fn plural(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

/// How the editor starts.
#[derive(Clone, Debug, Default)]
pub struct AppOptions {
    /// A file to open at start.
    pub open: Option<PathBuf>,
    /// Where autosave keeps unsaved work; `None` turns autosave off.
    pub recovery: Option<Recovery>,
}

/// Opens the editor window and runs until it is closed.
pub fn run(options: AppOptions) -> Result<(), eframe::Error> {
    let native = eframe::NativeOptions {
        renderer: eframe::Renderer::Wgpu,
        viewport: egui::ViewportBuilder::default()
            .with_title("tripaint")
            .with_inner_size([1280.0, 800.0])
            .with_drag_and_drop(true),
        ..eframe::NativeOptions::default()
    };
    eframe::run_native(
        "tripaint",
        native,
        Box::new(move |cc| Ok(Box::new(TripaintApp::new(cc, options)))),
    )
}
