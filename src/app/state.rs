//! The editor's state apart from any widget: the document as the worker last published it,
//! the camera, the tools, the stroke being drawn and the strokes waiting for their commit.
//!
//! The widgets in [`super::ui`] read this and call its methods; nothing here draws, so the
//! editor's behaviour (what a drag paints, what undo does while commits are queued, how the
//! timeline picks a snapshot) is testable without a window. Input arrives in screen pixels of
//! the canvas area (origin at its top-left corner).
//!
//! A stroke's preview lives in `pending` from mouse-up until the worker publishes the snapshot
//! that holds it (or drops it), so the stroke never blinks out between release and commit.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::DVec2;

use super::compare::{Compare, CompareMode, LoadedFile, OtherFile, Source};
use super::tools::{Gesture, Tool, ToolSettings};
use super::view::{Camera, CameraError, Viewport};
use super::worker::{Busy, Command, Document, Event, Recovery, Ticket, WorkerHandle};
use crate::canvas::Canvas;
use crate::color::Rgba;
use crate::history::{History, SnapshotId};
use crate::io::{self, preview::Preview};
use crate::stroke::{Stroke, View};

/// How long an information message stays in the status bar (errors stay until the next one).
const INFO_SECONDS: f64 = 6.0;

/// A line for the status bar.
#[derive(Clone, Debug, PartialEq)]
pub struct StatusLine {
    pub text: String,
    pub error: bool,
    pub at: Instant,
}

/// A file being opened: its preview (if it has one) is shown while the worker builds the
/// history, and painting waits for it.
#[derive(Clone, Debug)]
pub struct Opening {
    pub path: PathBuf,
    pub preview: Option<Preview>,
    /// Counts opens, so the window can tell one preview's texture from the next.
    pub serial: u64,
}

/// A stroke sent to the worker whose snapshot is not shown yet.
#[derive(Clone, Debug)]
pub struct PendingStroke {
    pub ticket: Ticket,
    pub stroke: Stroke,
}

pub struct Editor {
    worker: WorkerHandle,
    /// The document as last published by the worker.
    pub doc: Document,
    pub tools: ToolSettings,
    /// `None` until the canvas area's size is known; then fitted once.
    pub camera: Option<Camera>,
    pub viewport: Viewport,
    /// The snapshot the timeline shows while it is scrubbed (not yet jumped to).
    pub scrub: Option<SnapshotId>,
    pub gesture: Option<Gesture>,
    /// The pen force the platform last reported (`None` with a mouse: full pressure).
    pub pen_force: Option<f32>,
    pub pending: Vec<PendingStroke>,
    pub wireframe: bool,
    /// The compare view, when on: the shown snapshot against another.
    pub compare: Option<Compare>,
    pub status: Option<StatusLine>,
    /// How long the last stroke took from release to its snapshot.
    pub last_commit: Option<Duration>,
    /// The recovery file, if autosave has one.
    pub recovery: Option<Recovery>,
    /// The file being opened, until its history is there (or it fails to load).
    pub opening: Option<Opening>,
    opens: u64,
    /// The second file the compare view can show (see [`OtherFile`]).
    pub other: OtherFile,
    wake: Arc<dyn Fn() + Send + Sync>,
}

impl Editor {
    /// An editor on `history`; `wake` asks the UI for a repaint from the worker's thread.
    pub fn new(
        history: History,
        path: Option<PathBuf>,
        recovery: Option<Recovery>,
        wake: Arc<dyn Fn() + Send + Sync>,
    ) -> Editor {
        let doc = Document {
            history: Arc::new(history.clone()),
            path: path.clone(),
            dirty: false,
            generation: 0,
            opened: 0,
        };
        Editor {
            worker: WorkerHandle::spawn(history, path, recovery.clone(), wake.clone()),
            doc,
            tools: ToolSettings::default(),
            camera: None,
            viewport: Viewport::of(1.0, 1.0),
            scrub: None,
            gesture: None,
            pen_force: None,
            pending: Vec::new(),
            wireframe: false,
            compare: None,
            status: None,
            last_commit: None,
            recovery,
            opening: None,
            opens: 0,
            other: OtherFile::default(),
            wake,
        }
    }

    /// A blank history for File > New: `width x height` canvas units on `background`.
    pub fn blank(width: f64, height: f64, background: Rgba) -> Result<History, String> {
        Canvas::blank(width, height, background)
            .map(History::new)
            .map_err(|e| e.to_string())
    }

    // ----- the worker -----

    /// Applies what the worker reported since the last frame. Returns true if anything came.
    pub fn poll(&mut self) -> bool {
        let events = self.worker.poll();
        let mut any = !events.is_empty();
        for event in events {
            self.on_event(event);
        }
        if let Some(result) = self.other.poll() {
            any = true;
            self.on_other_file(result);
        }
        if let Some(s) = &self.status
            && !s.error
            && s.at.elapsed().as_secs_f64() > INFO_SECONDS
        {
            self.status = None;
        }
        any
    }

    fn on_event(&mut self, event: Event) {
        match event {
            Event::Changed { doc, finished } => {
                let replaced = doc.opened != self.doc.opened;
                if replaced
                    && self
                        .opening
                        .as_ref()
                        .is_some_and(|o| doc.path.as_ref() == Some(&o.path))
                {
                    self.opening = None;
                }
                self.doc = doc;
                if let Some((ticket, took)) = finished {
                    self.pending.retain(|p| p.ticket != ticket);
                    self.last_commit = Some(took);
                }
                if self
                    .scrub
                    .is_some_and(|s| s as usize >= self.doc.history.len())
                {
                    self.scrub = None;
                }
                if replaced {
                    // Another painting: show it whole. The second file was grafted on the
                    // one before, so it goes too.
                    self.camera = None;
                    self.scrub = None;
                    self.compare = None;
                    self.other.loaded = None;
                }
            }
            Event::StrokeDropped { ticket, why } => {
                self.pending.retain(|p| p.ticket != ticket);
                if why == "cancelled" {
                    self.info("Stroke cancelled; the painting is unchanged".into());
                } else {
                    self.error(format!("stroke not painted: {why}"));
                }
            }
            Event::OpenFailed { path, error } => {
                if self.opening.as_ref().is_some_and(|o| o.path == path) {
                    self.opening = None;
                    // Back to the document that stays, as it was framed.
                    self.camera = None;
                }
                self.error(error);
            }
            Event::Saved(path) => self.info(format!("Saved {}", path.display())),
            Event::Exported(path) => self.info(format!("Exported {}", path.display())),
            Event::Error(e) => self.error(e),
        }
    }

    /// Starts loading a second file to compare with (the file dialog's answer); once loaded,
    /// the compare view shows its current snapshot against the shown one.
    pub fn compare_with_file(&mut self, path: PathBuf) {
        self.info(format!("Loading {} to compare", path.display()));
        self.other
            .load(path, self.doc.history.clone(), self.wake.clone());
    }

    fn on_other_file(&mut self, result: Result<Arc<LoadedFile>, String>) {
        let file = match result {
            Ok(f) => f,
            Err(e) => return self.error(format!("cannot compare: {e}")),
        };
        let name = file.path.file_name().unwrap_or_default().to_string_lossy();
        let related = file.grafted.related();
        self.info(if related {
            format!(
                "{name} shares {} of its {} with this painting",
                file.shared(),
                super::plural(file.history().len(), "snapshot")
            )
        } else {
            format!("{name} is another painting: compared as pictures")
        });
        if self.compare.is_none() {
            // The view changes shape (two halves for side by side): fit it again.
            self.camera = None;
        }
        self.compare = Some(Compare {
            source: Source::OtherFile,
            other: file.history().current_id(),
            mode: if related {
                CompareMode::Highlight
            } else {
                CompareMode::SideBySide
            },
            onion: 0.5,
        });
    }

    /// The history the compare view takes its second snapshot from.
    pub fn compare_history(&self, source: Source) -> Option<&History> {
        match source {
            Source::ThisHistory => Some(&self.doc.history),
            Source::OtherFile => self.other.loaded.as_ref().map(|f| f.history()),
        }
    }

    /// Waits (for tests and scripted use) until no stroke is pending and the worker is idle, or
    /// `timeout` passes; returns whether it got there.
    pub fn settle(&mut self, timeout: Duration) -> bool {
        let start = Instant::now();
        loop {
            self.poll();
            if self.pending.is_empty() && self.worker.busy().is_none() {
                // Commands after the last commit (undo, save) report within a tick.
                std::thread::sleep(Duration::from_millis(30));
                self.poll();
                if self.pending.is_empty() && self.worker.busy().is_none() {
                    return true;
                }
            }
            if start.elapsed() > timeout {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The long job the worker is on, if any.
    pub fn busy(&self) -> Option<Busy> {
        self.worker.busy()
    }

    /// Abandons the stroke being committed now (the document stays as it was).
    pub fn cancel_commit(&mut self) {
        if let Some(ticket) = self.busy().and_then(|b| b.ticket) {
            self.worker.cancel(ticket);
        }
    }

    pub fn info(&mut self, text: String) {
        self.status = Some(StatusLine {
            text,
            error: false,
            at: Instant::now(),
        });
    }

    pub fn error(&mut self, text: String) {
        self.status = Some(StatusLine {
            text: text.replace('\n', " "),
            error: true,
            at: Instant::now(),
        });
    }

    // ----- what is shown -----

    pub fn history(&self) -> &History {
        &self.doc.history
    }

    /// The snapshot on screen: the scrubbed one, else the current one.
    pub fn shown_id(&self) -> SnapshotId {
        self.scrub.unwrap_or(self.doc.history.current_id())
    }

    pub fn shown_canvas(&self) -> &Canvas {
        self.doc
            .history
            .canvas(self.shown_id())
            .unwrap_or(self.doc.history.current())
    }

    /// Sets the canvas area's size; the first time, the camera fits the canvas into it.
    pub fn set_viewport(&mut self, viewport: Viewport) {
        self.viewport = viewport;
        if self.camera.is_none() {
            self.fit();
        }
    }

    /// The size of what the canvas area shows: the file being opened (its preview), else the
    /// shown snapshot.
    fn content_size(&self) -> DVec2 {
        match self.opening.as_ref().and_then(|o| o.preview.as_ref()) {
            Some(p) => p.canvas_size,
            None => self.shown_canvas().size(),
        }
    }

    pub fn camera(&self) -> Camera {
        self.camera
            .unwrap_or_else(|| Camera::fit(self.content_size(), self.viewport))
    }

    /// The view the canvas area shows now.
    pub fn view(&self) -> View {
        self.camera().view(self.viewport)
    }

    /// The canvas point under a screen position.
    pub fn to_canvas(&self, screen: DVec2) -> DVec2 {
        self.view().to_canvas(screen)
    }

    // ----- camera -----

    /// Ctrl+0 / Home: the whole canvas in view.
    pub fn fit(&mut self) {
        self.camera = Some(Camera::fit(self.content_size(), self.viewport));
    }

    pub fn pan(&mut self, delta: DVec2) {
        let mut c = self.camera();
        c.pan(delta);
        self.camera = Some(c);
    }

    /// Zooms by `factor` about the screen point `cursor`; past the engine's range the camera
    /// stays and the status bar says why.
    pub fn zoom_about(&mut self, cursor: DVec2, factor: f64) -> Result<(), CameraError> {
        let mut c = self.camera();
        let result = c.zoom_about(cursor, factor, self.viewport);
        match &result {
            Ok(()) => self.camera = Some(c),
            Err(e) => self.error(e.to_string()),
        }
        result
    }

    // ----- painting -----

    /// Starts a drag at `screen` with pen `pressure`. The eyedropper picks at once instead.
    pub fn begin_stroke(&mut self, screen: DVec2, pressure: f64) {
        if self.refuse_while_opening() {
            return;
        }
        let background = self.shown_canvas().background();
        match self.tools.brush(background) {
            Some(brush) => {
                let mut g = Gesture::new(brush, self.view());
                g.push(screen, pressure);
                self.gesture = Some(g);
            }
            None => self.pick_color(screen),
        }
    }

    pub fn extend_stroke(&mut self, screen: DVec2, pressure: f64) {
        match &mut self.gesture {
            Some(g) => g.push(screen, pressure),
            None if self.tools.tool == Tool::Eyedropper => self.pick_color(screen),
            None => {}
        }
    }

    /// Ends the drag: the stroke goes to the worker, its preview stays until it is committed.
    /// Painting while the timeline shows a past snapshot paints on that snapshot (a branch).
    pub fn end_stroke(&mut self) -> Option<Ticket> {
        let stroke = self.gesture.take()?.stroke()?;
        if let Some(id) = self.scrub.take() {
            self.worker.send(Command::Jump(id));
        }
        if self.tools.tool != Tool::Eraser {
            let mut c = stroke.brush.color;
            c.0[3] = self.tools.color.alpha();
            self.tools.remember(c);
        }
        let ticket = self.worker.paint(stroke.clone());
        self.pending.push(PendingStroke { ticket, stroke });
        Some(ticket)
    }

    /// Drops the drag in progress without painting (Escape, or the pointer lost).
    pub fn abort_stroke(&mut self) {
        self.gesture = None;
    }

    /// The eyedropper: the mesh colour under `screen` becomes the brush colour.
    pub fn pick_color(&mut self, screen: DVec2) {
        let p = self.to_canvas(screen);
        match self.shown_canvas().color_at(p) {
            Some(c) if c.alpha() > 0.0 => {
                self.tools.color = Rgba([c.0[0], c.0[1], c.0[2], 1.0]);
            }
            _ => self.info("Nothing painted there to pick".into()),
        }
    }

    /// While a file opens, the document on screen is about to be replaced: painting and moving
    /// through its history wait (with a message) until the new one is there.
    fn refuse_while_opening(&mut self) -> bool {
        let Some(o) = &self.opening else {
            return false;
        };
        let name = o
            .path
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        self.info(format!(
            "Still opening {name}: painting starts once its history is ready"
        ));
        true
    }

    // ----- history -----

    /// Leaves the scrubbed snapshot (if any) as the current one first, so undo and redo move
    /// from what is on screen.
    fn settle_scrub(&mut self) {
        if let Some(id) = self.scrub.take() {
            self.worker.send(Command::Jump(id));
        }
    }

    pub fn undo(&mut self) {
        if self.refuse_while_opening() {
            return;
        }
        self.settle_scrub();
        self.worker.send(Command::Undo);
    }

    pub fn redo(&mut self) {
        if self.refuse_while_opening() {
            return;
        }
        self.settle_scrub();
        self.worker.send(Command::Redo);
    }

    /// Shows snapshot `id` at once (scrubbing); [`Editor::jump`] makes it current.
    pub fn scrub_to(&mut self, id: SnapshotId) {
        if self.opening.is_none() && (id as usize) < self.doc.history.len() {
            self.scrub = Some(id);
        }
    }

    /// Makes snapshot `id` current.
    pub fn jump(&mut self, id: SnapshotId) {
        if self.opening.is_none() && (id as usize) < self.doc.history.len() {
            self.scrub = Some(id);
            self.settle_scrub();
        }
    }

    // ----- files -----

    pub fn is_dirty(&self) -> bool {
        self.doc.dirty
    }

    pub fn new_document(&mut self, history: History) {
        self.pending.clear();
        self.worker.send(Command::Replace(Box::new(history)));
    }

    /// Opens `path` on the worker. Its preview picture, if the file has one, is read here and
    /// shown at once: only the file's first chunks are read (see [`io::preview`]), so this is
    /// quick whatever the file's size. A file that does not load reports on the worker.
    pub fn open(&mut self, path: PathBuf) {
        self.gesture = None;
        let preview = io::preview::read(&path).ok().flatten();
        self.opens += 1;
        self.opening = Some(Opening {
            path: path.clone(),
            preview,
            serial: self.opens,
        });
        // Framed as the opened painting will be.
        self.camera = None;
        self.scrub = None;
        self.compare = None;
        self.worker.send(Command::Open(path));
    }

    pub fn save_to(&mut self, path: PathBuf) {
        self.settle_scrub();
        self.worker.send(Command::Save(path));
    }

    pub fn export(&mut self, path: PathBuf) {
        let at = self.shown_id();
        self.worker.send(Command::Export { at, path });
    }

    /// Restores the recovery file as unsaved work.
    pub fn restore(&mut self) {
        self.worker.send(Command::Restore);
    }

    pub fn discard_recovery(&mut self) {
        self.worker.send(Command::DiscardRecovery);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn editor() -> Editor {
        let h = Editor::blank(200.0, 100.0, Rgba::WHITE).unwrap();
        let mut e = Editor::new(h, None, None, Arc::new(|| {}));
        e.set_viewport(Viewport::of(400.0, 200.0));
        e
    }

    fn line(e: &mut Editor, y: f64) {
        let s = |x: f64| e.view().to_screen(DVec2::new(x, y));
        let (a, b) = (s(50.0), s(150.0));
        e.begin_stroke(a, 1.0);
        e.extend_stroke((a + b) * 0.5, 1.0);
        e.extend_stroke(b, 1.0);
        e.end_stroke().expect("a stroke");
    }

    #[test]
    fn the_preview_stays_until_the_snapshot_is_published() {
        let mut e = editor();
        e.tools.color = Rgba::new(0.0, 0.5, 0.0, 1.0);
        line(&mut e, 30.0);
        line(&mut e, 60.0);
        // Both strokes are pending at once, in order, and the document is not yet changed.
        assert_eq!(e.pending.len(), 2);
        assert!(e.pending[0].ticket < e.pending[1].ticket);
        assert!(e.settle(Duration::from_secs(60)));
        assert!(e.pending.is_empty());
        assert_eq!(e.history().len(), 3);
        assert_eq!(
            e.shown_canvas().color_at(DVec2::new(100.0, 60.0)),
            Some(Rgba::new(0.0, 0.5, 0.0, 1.0))
        );
        assert_eq!(e.tools.recent[0], Rgba::new(0.0, 0.5, 0.0, 1.0));
        assert!(e.last_commit.is_some());
    }

    #[test]
    fn painting_on_a_scrubbed_snapshot_branches_from_it() {
        let mut e = editor();
        line(&mut e, 30.0);
        line(&mut e, 60.0);
        assert!(e.settle(Duration::from_secs(60)));
        e.scrub_to(1);
        assert_eq!(e.shown_id(), 1);
        assert_eq!(e.history().current_id(), 2, "scrubbing does not jump yet");
        line(&mut e, 80.0);
        assert!(e.settle(Duration::from_secs(60)));
        let h = e.history();
        assert_eq!(h.len(), 4);
        assert_eq!(h.node(3).unwrap().parent, Some(1));
        assert_eq!(e.shown_id(), 3);
        // Undo from there goes back to 1; the other branch is intact.
        e.undo();
        assert!(e.settle(Duration::from_secs(60)));
        assert_eq!(e.history().current_id(), 1);
        assert_eq!(e.history().branches(), vec![2, 3]);
    }

    #[test]
    fn the_eyedropper_picks_the_mesh_colour_and_ignores_the_outside() {
        let mut e = editor();
        e.tools.color = Rgba::new(0.2, 0.3, 0.4, 1.0);
        line(&mut e, 50.0);
        assert!(e.settle(Duration::from_secs(60)));
        e.tools.color = Rgba::BLACK;
        e.tools.tool = Tool::Eyedropper;
        let on = e.view().to_screen(DVec2::new(100.0, 50.0));
        e.begin_stroke(on, 1.0);
        assert!(e.gesture.is_none());
        assert_eq!(e.tools.color, Rgba::new(0.2, 0.3, 0.4, 1.0));
        let outside = e.view().to_screen(DVec2::new(-50.0, 50.0));
        e.pick_color(outside);
        assert_eq!(e.tools.color, Rgba::new(0.2, 0.3, 0.4, 1.0));
        assert!(e.status.as_ref().is_some_and(|s| !s.error));
    }

    #[test]
    fn a_refused_stroke_shows_an_error_and_leaves_the_document() {
        let mut e = editor();
        e.tools.size = f64::NAN;
        assert_eq!(e.tools.brush(Rgba::WHITE).unwrap().radius, 12.0);
        // The tools never make a bad brush, so break the gesture itself.
        let on = e.view().to_screen(DVec2::new(100.0, 50.0));
        e.begin_stroke(on, 1.0);
        if let Some(g) = &mut e.gesture {
            g.brush.radius = 0.0;
        }
        e.end_stroke();
        assert!(e.settle(Duration::from_secs(60)));
        assert_eq!(e.history().len(), 1);
        let s = e.status.as_ref().expect("an error line");
        assert!(s.error && s.text.contains("radius"), "{}", s.text);
    }

    #[test]
    fn opening_shows_the_files_preview_and_paints_once_the_history_is_there() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.tri");
        let mut h = Editor::blank(200.0, 100.0, Rgba::WHITE).unwrap();
        h.paint(Stroke::hard(10.0, Rgba::BLACK).through([(20.0, 50.0), (180.0, 50.0)]))
            .unwrap();
        let image = super::super::worker::preview_image(h.current());
        assert_eq!((image.width, image.height), (200, 100));
        assert_eq!(image.get(100, 50), [0, 0, 0, 255]);
        assert_eq!(image.get(100, 20), [255; 4]);
        io::save_with_preview(&h, &path, Some(&image)).unwrap();

        let mut e = editor();
        e.open(path.clone());
        // At once, before the worker has loaded anything.
        let o = e.opening.as_ref().expect("the open is under way");
        assert_eq!(o.preview.as_ref().unwrap().image, image);
        assert_eq!(e.history().len(), 1);
        let on = e.view().to_screen(DVec2::new(100.0, 20.0));
        e.begin_stroke(on, 1.0);
        assert!(e.gesture.is_none(), "painting waits for the history");
        e.undo();
        assert!(e.settle(Duration::from_secs(60)));
        assert!(e.opening.is_none());
        assert_eq!(e.history().len(), 2);
        assert_eq!(e.history().current_id(), 1, "the undo was refused");
        assert_eq!(e.doc.path.as_deref(), Some(path.as_path()));
        e.begin_stroke(on, 1.0);
        assert!(e.gesture.is_some());
    }

    #[test]
    fn a_file_that_does_not_open_leaves_the_document_as_it_was() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("broken.tri");
        std::fs::write(&path, b"TRIPAINT\x03\0\0\0garbage").unwrap();
        let mut e = editor();
        line(&mut e, 30.0);
        assert!(e.settle(Duration::from_secs(60)));
        e.open(path);
        assert!(e.opening.as_ref().is_some_and(|o| o.preview.is_none()));
        assert!(e.settle(Duration::from_secs(60)));
        assert!(e.opening.is_none());
        assert_eq!(e.history().len(), 2);
        let s = e.status.as_ref().expect("an error line");
        assert!(s.error && s.text.contains("broken.tri"), "{}", s.text);
        line(&mut e, 60.0);
        assert!(e.settle(Duration::from_secs(60)));
        assert_eq!(e.history().len(), 3);
    }
}
