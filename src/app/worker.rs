//! The document worker: one thread owns the [`History`] and applies every change to it in the
//! order the UI asked for, so the UI thread never paints, loads or saves.
//!
//! The UI sends [`Command`]s over a channel and reads [`Event`]s back each frame. After every
//! change the worker publishes a clone of the history ([`Document`]); a clone is cheap, since
//! snapshots share their structure, and the UI draws from it without any lock.
//!
//! A stroke's commit runs on a thread of its own, which the worker waits on while it watches for
//! a cancel: a cancelled commit is abandoned (its result dropped when it arrives), so cancelling
//! never harms the document, and strokes queued behind it go on in order. Strokes are never
//! dropped otherwise: the channel keeps them in the order they were painted.
//!
//! The worker also autosaves: once the document has had unsaved changes for
//! [`AUTOSAVE_AFTER`], it writes the whole history to the recovery file (see [`Recovery`]),
//! which is removed again when the document is saved, closed or discarded.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use crate::export::{self, Format};
use crate::history::{History, HistoryError, SnapshotId};
use crate::io;
use crate::stroke::Stroke;

/// How long a document has unsaved changes before the worker writes the recovery file.
pub const AUTOSAVE_AFTER: Duration = Duration::from_secs(3);
/// How often the worker looks at a running commit for a cancel, and at the autosave clock.
const TICK: Duration = Duration::from_millis(20);

/// Names one stroke sent to the worker, so the UI can match its preview to the result.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Ticket(pub u64);

/// What the UI asks the worker to do; applied strictly in the order sent.
#[derive(Debug)]
pub enum Command {
    /// Paint a stroke on the current snapshot.
    Paint {
        ticket: Ticket,
        stroke: Stroke,
    },
    Undo,
    Redo,
    Jump(SnapshotId),
    /// Replace the document by a new one (File > New), not saved anywhere yet.
    Replace(Box<History>),
    /// Load a file and make it the document.
    Open(PathBuf),
    /// Load the recovery file as an unsaved document that belongs to `path`.
    Restore,
    /// Save the document to `path` (which becomes its file).
    Save(PathBuf),
    /// Export snapshot `at` to `path` (format by extension: png, pdf, svg, json).
    Export {
        at: SnapshotId,
        path: PathBuf,
    },
    /// Forget the recovery file (the user discarded what it held).
    DiscardRecovery,
}

/// The document as the UI sees it after a change.
#[derive(Clone, Debug)]
pub struct Document {
    pub history: Arc<History>,
    /// The file it was opened from or last saved to.
    pub path: Option<PathBuf>,
    /// Whether it has changes no file holds.
    pub dirty: bool,
    /// Counts changes, so the UI can tell two publications apart.
    pub generation: u64,
    /// Counts the documents this worker has held (new, open, restore), so the UI can tell
    /// another painting from a change of this one.
    pub opened: u64,
}

/// What the worker reports back.
#[derive(Debug)]
pub enum Event {
    /// The document changed; `finished` names the stroke whose commit made the change.
    Changed {
        doc: Document,
        finished: Option<(Ticket, Duration)>,
    },
    /// A stroke was not painted: the engine refused it, or the user cancelled it.
    StrokeDropped {
        ticket: Ticket,
        why: String,
    },
    /// A file asked for with [`Command::Open`] did not load (the document is unchanged).
    OpenFailed {
        path: PathBuf,
        error: String,
    },
    Saved(PathBuf),
    Exported(PathBuf),
    /// A one-line error for the status bar.
    Error(String),
}

/// A long job in progress, for the UI's progress bar.
#[derive(Clone, Debug, PartialEq)]
pub struct Busy {
    pub what: String,
    pub started: Instant,
    /// `(done, total)` where the job can tell.
    pub progress: Option<(usize, usize)>,
    /// The stroke being committed, which [`WorkerHandle::cancel`] can abandon.
    pub ticket: Option<Ticket>,
}

/// The recovery file and the note beside it naming the document's own file.
#[derive(Clone, Debug)]
pub struct Recovery {
    pub file: PathBuf,
}

impl Recovery {
    pub fn new(file: PathBuf) -> Recovery {
        Recovery { file }
    }

    /// The default place: `$XDG_STATE_HOME/tripaint/recovery.tri` (or under `~/.local/state`).
    pub fn default_location() -> Option<Recovery> {
        let base = std::env::var_os("XDG_STATE_HOME")
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("HOME").map(|h| Path::new(&h).join(".local/state")))?;
        Some(Recovery::new(base.join("tripaint").join("recovery.tri")))
    }

    fn note(&self) -> PathBuf {
        self.file.with_extension("path")
    }

    /// Whether a recovery file is waiting, and the file its document belonged to.
    pub fn pending(&self) -> Option<Option<PathBuf>> {
        self.file.is_file().then(|| {
            std::fs::read_to_string(self.note())
                .ok()
                .map(|s| PathBuf::from(s.trim_end_matches('\n')))
                .filter(|p| !p.as_os_str().is_empty())
        })
    }

    fn write(&self, history: &History, path: Option<&Path>) -> Result<(), String> {
        if let Some(dir) = self.file.parent() {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        io::save(history, &self.file).map_err(|e| e.to_string())?;
        let note = path.map(|p| p.display().to_string()).unwrap_or_default();
        io::write_atomically(&self.note(), note.as_bytes()).map_err(|e| e.to_string())
    }

    fn remove(&self) {
        let _ = std::fs::remove_file(&self.file);
        let _ = std::fs::remove_file(self.note());
    }
}

/// The UI's end of the worker.
pub struct WorkerHandle {
    /// `None` only while dropping.
    commands: Option<Sender<Command>>,
    thread: Option<JoinHandle<()>>,
    closing: Arc<AtomicBool>,
    events: Receiver<Event>,
    busy: Arc<Mutex<Option<Busy>>>,
    cancelled: Arc<Mutex<HashSet<Ticket>>>,
    next_ticket: u64,
}

impl WorkerHandle {
    /// Starts the worker on `history` (from `path` if it was loaded). `wake` is called after
    /// every event, so the UI can repaint.
    pub fn spawn(
        history: History,
        path: Option<PathBuf>,
        recovery: Option<Recovery>,
        wake: Arc<dyn Fn() + Send + Sync>,
    ) -> WorkerHandle {
        let (commands, rx) = mpsc::channel();
        let (tx, events) = mpsc::channel();
        let busy = Arc::new(Mutex::new(None));
        let cancelled = Arc::new(Mutex::new(HashSet::new()));
        let closing = Arc::new(AtomicBool::new(false));
        let mut worker = Worker {
            closing: closing.clone(),
            history,
            path,
            generation: 0,
            opened: 0,
            saved_generation: Some(0),
            unsaved_since: None,
            recovery,
            events: tx,
            busy: busy.clone(),
            cancelled: cancelled.clone(),
            wake,
        };
        let thread = thread::Builder::new()
            .name("tripaint-document".into())
            .spawn(move || worker.run(rx))
            .expect("the OS starts a thread");
        WorkerHandle {
            commands: Some(commands),
            thread: Some(thread),
            closing,
            events,
            busy,
            cancelled,
            next_ticket: 0,
        }
    }

    /// Sends a command; the worker applies it after everything sent before.
    pub fn send(&self, command: Command) {
        // The worker lives as long as this handle, so the send cannot fail.
        if let Some(c) = &self.commands {
            let _ = c.send(command);
        }
    }

    /// Queues `stroke` and returns its ticket.
    pub fn paint(&mut self, stroke: Stroke) -> Ticket {
        let ticket = Ticket(self.next_ticket);
        self.next_ticket += 1;
        self.send(Command::Paint { ticket, stroke });
        ticket
    }

    /// Abandons the commit of `ticket` (running or queued); the document stays as it was.
    pub fn cancel(&self, ticket: Ticket) {
        lock(&self.cancelled).insert(ticket);
    }

    /// The events since the last call.
    pub fn poll(&self) -> Vec<Event> {
        self.events.try_iter().collect()
    }

    /// Waits up to `timeout` for the next event (for tests and shutdown).
    pub fn wait(&self, timeout: Duration) -> Option<Event> {
        self.events.recv_timeout(timeout).ok()
    }

    /// The long job running now, if any.
    pub fn busy(&self) -> Option<Busy> {
        lock(&self.busy).clone()
    }
}

impl Drop for WorkerHandle {
    /// Lets the worker finish what it is doing with files (a save, a recovery file removed)
    /// but abandons strokes not yet committed, then waits for it.
    fn drop(&mut self) {
        self.closing.store(true, Ordering::SeqCst);
        self.commands = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

struct Worker {
    history: History,
    path: Option<PathBuf>,
    generation: u64,
    opened: u64,
    /// The generation a file holds, if any does.
    saved_generation: Option<u64>,
    /// When the first change not yet in the recovery file was made.
    unsaved_since: Option<Instant>,
    recovery: Option<Recovery>,
    events: Sender<Event>,
    busy: Arc<Mutex<Option<Busy>>>,
    cancelled: Arc<Mutex<HashSet<Ticket>>>,
    wake: Arc<dyn Fn() + Send + Sync>,
    /// Set when the UI closes: strokes still queued are not committed.
    closing: Arc<AtomicBool>,
}

impl Worker {
    fn run(&mut self, commands: Receiver<Command>) {
        self.publish(None);
        loop {
            match commands.recv_timeout(TICK * 10) {
                Ok(command) => self.apply(command),
                Err(RecvTimeoutError::Timeout) => {}
                // The UI is gone. It asked about unsaved changes first; if it could not (it
                // crashed), the recovery file holds what the last autosave wrote.
                Err(RecvTimeoutError::Disconnected) => return,
            }
            if self
                .unsaved_since
                .is_some_and(|t| t.elapsed() >= AUTOSAVE_AFTER)
            {
                self.autosave();
            }
        }
    }

    fn apply(&mut self, command: Command) {
        match command {
            Command::Paint { ticket, stroke } => self.paint(ticket, stroke),
            Command::Undo => {
                if self.history.undo() {
                    self.changed(None);
                }
            }
            Command::Redo => {
                if self.history.redo() {
                    self.changed(None);
                }
            }
            Command::Jump(id) => self.jump(id),
            Command::Replace(history) => {
                self.history = *history;
                self.path = None;
                self.saved_generation = None;
                self.generation += 1;
                self.opened += 1;
                self.unsaved_since = None;
                self.forget_recovery();
                self.publish(None);
            }
            Command::Open(path) => self.open(path),
            Command::Restore => self.restore(),
            Command::Save(path) => self.save(path),
            Command::Export { at, path } => self.export(at, path),
            Command::DiscardRecovery => self.forget_recovery(),
        }
    }

    fn emit(&self, event: Event) {
        let _ = self.events.send(event);
        (self.wake)();
    }

    fn set_busy(&self, busy: Option<Busy>) {
        *lock(&self.busy) = busy;
        (self.wake)();
    }

    fn document(&self) -> Document {
        Document {
            history: Arc::new(self.history.clone()),
            path: self.path.clone(),
            dirty: self.saved_generation != Some(self.generation),
            generation: self.generation,
            opened: self.opened,
        }
    }

    fn publish(&self, finished: Option<(Ticket, Duration)>) {
        self.emit(Event::Changed {
            doc: self.document(),
            finished,
        });
    }

    /// Records a change of the document and publishes it.
    fn changed(&mut self, finished: Option<(Ticket, Duration)>) {
        self.generation += 1;
        self.unsaved_since.get_or_insert_with(Instant::now);
        self.publish(finished);
    }

    fn jump(&mut self, id: SnapshotId) {
        if self.history.current_id() == id {
            return;
        }
        match self.history.jump(id) {
            Ok(()) => self.changed(None),
            Err(e) => self.emit(Event::Error(e.to_string())),
        }
    }

    fn take_cancel(&self, ticket: Ticket) -> bool {
        lock(&self.cancelled).remove(&ticket)
    }

    /// Commits `stroke` on a thread of its own, abandoning it if the user cancels.
    fn paint(&mut self, ticket: Ticket, stroke: Stroke) {
        let dropped = |why: &str| Event::StrokeDropped {
            ticket,
            why: why.into(),
        };
        if self.take_cancel(ticket) || self.closing.load(Ordering::SeqCst) {
            self.emit(dropped("cancelled"));
            return;
        }
        let started = Instant::now();
        self.set_busy(Some(Busy {
            what: "Painting the stroke".into(),
            started,
            progress: None,
            ticket: Some(ticket),
        }));
        let mut next = self.history.clone();
        let (tx, rx) = mpsc::channel();
        let spawned = thread::Builder::new()
            .name("tripaint-commit".into())
            .spawn(move || {
                let result = next.paint(stroke).map(|_| next);
                let _ = tx.send(result);
            });
        let outcome = match spawned {
            Ok(_) => self.wait_for_commit(ticket, &rx),
            Err(e) => Some(Err(format!("cannot start a commit thread: {e}"))),
        };
        self.set_busy(None);
        match outcome {
            Some(Ok(history)) => {
                self.history = history;
                self.changed(Some((ticket, started.elapsed())));
            }
            Some(Err(why)) => self.emit(dropped(&why)),
            None => self.emit(dropped("cancelled")),
        }
    }

    /// The commit's result, or `None` once the user cancels it.
    fn wait_for_commit(
        &self,
        ticket: Ticket,
        rx: &Receiver<Result<History, HistoryError>>,
    ) -> Option<Result<History, String>> {
        loop {
            match rx.recv_timeout(TICK) {
                Ok(result) => return Some(result.map_err(|e| e.to_string())),
                Err(RecvTimeoutError::Timeout) => {
                    if self.take_cancel(ticket) || self.closing.load(Ordering::SeqCst) {
                        return None;
                    }
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Some(Err("the commit failed inside the engine".into()));
                }
            }
        }
    }

    fn load(&self, path: &Path, what: String) -> Result<History, String> {
        let started = Instant::now();
        self.set_busy(Some(Busy {
            what: what.clone(),
            started,
            progress: None,
            ticket: None,
        }));
        let mut last_report = Instant::now();
        let result = io::load(path, |done, total| {
            if last_report.elapsed() > Duration::from_millis(30) {
                last_report = Instant::now();
                self.set_busy(Some(Busy {
                    what: what.clone(),
                    started,
                    progress: Some((done, total)),
                    ticket: None,
                }));
            }
        });
        self.set_busy(None);
        result.map_err(|e| e.to_string())
    }

    fn open(&mut self, path: PathBuf) {
        match self.load(&path, format!("Opening {}", path.display())) {
            Ok(history) => {
                self.history = history;
                self.path = Some(path);
                self.generation += 1;
                self.opened += 1;
                self.saved_generation = Some(self.generation);
                self.unsaved_since = None;
                self.forget_recovery();
                self.publish(None);
            }
            Err(error) => self.emit(Event::OpenFailed { path, error }),
        }
    }

    fn restore(&mut self) {
        let Some(recovery) = self.recovery.clone() else {
            return;
        };
        let belongs_to = recovery.pending().flatten();
        match self.load(&recovery.file, "Restoring unsaved work".into()) {
            Ok(history) => {
                self.history = history;
                self.path = belongs_to;
                self.generation += 1;
                self.opened += 1;
                self.saved_generation = None;
                // Kept until the restored work is saved or discarded.
                self.unsaved_since = None;
                self.publish(None);
            }
            Err(e) => self.emit(Event::Error(format!("cannot restore: {e}"))),
        }
    }

    fn save(&mut self, path: PathBuf) {
        let started = Instant::now();
        self.set_busy(Some(Busy {
            what: format!("Saving {}", path.display()),
            started,
            progress: None,
            ticket: None,
        }));
        // The picture a later open shows before the history is built (see `io::preview`).
        let preview = preview_image(self.history.current());
        let result = io::save_with_preview(&self.history, &path, Some(&preview));
        self.set_busy(None);
        match result {
            Ok(()) => {
                self.path = Some(path.clone());
                self.saved_generation = Some(self.generation);
                self.unsaved_since = None;
                self.forget_recovery();
                self.publish(None);
                self.emit(Event::Saved(path));
            }
            Err(e) => self.emit(Event::Error(e.to_string())),
        }
    }

    fn export(&self, at: SnapshotId, path: PathBuf) {
        let canvas = match self.history.canvas(at) {
            Ok(c) => c.clone(),
            Err(e) => return self.emit(Event::Error(e.to_string())),
        };
        self.set_busy(Some(Busy {
            what: format!("Exporting {}", path.display()),
            started: Instant::now(),
            progress: None,
            ticket: None,
        }));
        let result = export_canvas(&canvas, &path);
        self.set_busy(None);
        match result {
            Ok(()) => self.emit(Event::Exported(path)),
            Err(e) => self.emit(Event::Error(e)),
        }
    }

    fn autosave(&mut self) {
        let Some(recovery) = &self.recovery else {
            self.unsaved_since = None;
            return;
        };
        match recovery.write(&self.history, self.path.as_deref()) {
            Ok(()) => self.unsaved_since = None,
            Err(e) => {
                // Tried again after the next interval, not on every tick.
                self.unsaved_since = Some(Instant::now());
                self.emit(Event::Error(format!("autosave failed: {e}")));
            }
        }
    }

    fn forget_recovery(&self) {
        if let Some(r) = &self.recovery {
            r.remove();
        }
    }
}

/// The preview picture a saved file carries: the whole canvas, at most
/// [`io::preview::MAX_SIDE`] pixels a side.
pub fn preview_image(canvas: &crate::canvas::Canvas) -> crate::render::Image {
    use crate::render::cpu::{RenderOptions, render};
    let size = canvas.size();
    let (width, height) = io::preview::pixel_size(size);
    let view = crate::stroke::View {
        center: size * 0.5,
        zoom: (f64::from(width) / size.x).min(f64::from(height) / size.y),
        width,
        height,
    };
    render(
        canvas.triangulation().triangles(),
        &view,
        &RenderOptions::default(),
    )
}

/// Writes `canvas` to `path` in the format its extension names: PNG renders the whole canvas at
/// one pixel per canvas unit (at most 8192 pixels a side), the others go through
/// [`export::export`].
fn export_canvas(canvas: &crate::canvas::Canvas, path: &Path) -> Result<(), String> {
    let is_png = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if is_png {
        return export_png(canvas, path);
    }
    let format = Format::from_path(path).ok_or_else(|| {
        format!(
            "cannot tell the export format of {}: use .png, .pdf, .svg or .json",
            path.display()
        )
    })?;
    export::export(canvas, path, format, |_, _| {}).map_err(|e| e.to_string())
}

fn export_png(canvas: &crate::canvas::Canvas, path: &Path) -> Result<(), String> {
    use crate::render::cpu::{RenderOptions, render};
    let size = canvas.size();
    let scale = (8192.0 / size.max_element()).min(1.0);
    let width = (size.x * scale).round().max(1.0) as u32;
    let height = (size.y * scale).round().max(1.0) as u32;
    let view = crate::stroke::View {
        center: size * 0.5,
        zoom: scale,
        width,
        height,
    };
    let image = render(
        canvas.triangulation().triangles(),
        &view,
        &RenderOptions::default(),
    );
    image.write_png(path).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canvas::Canvas;
    use crate::color::Rgba;
    use crate::stroke::{Brush, BrushKind, Sample, View};
    use glam::DVec2;

    fn blank() -> History {
        History::new(Canvas::blank(100.0, 100.0, Rgba::WHITE).unwrap())
    }

    fn stroke(x: f64, color: Rgba) -> Stroke {
        Stroke {
            brush: Brush {
                kind: BrushKind::Hard,
                radius: 5.0,
                color,
            },
            view: View {
                center: DVec2::new(50.0, 50.0),
                zoom: 1.0,
                width: 100,
                height: 100,
            },
            samples: vec![Sample::new(x, 20.0), Sample::new(x, 80.0)],
        }
    }

    /// Waits for the next document change.
    fn next_doc(w: &WorkerHandle) -> (Document, Option<(Ticket, Duration)>) {
        loop {
            match w.wait(Duration::from_secs(30)).expect("an event") {
                Event::Changed { doc, finished } => return (doc, finished),
                Event::Error(e) => panic!("{e}"),
                _ => {}
            }
        }
    }

    fn spawn(recovery: Option<Recovery>) -> WorkerHandle {
        WorkerHandle::spawn(blank(), None, recovery, Arc::new(|| {}))
    }

    #[test]
    fn strokes_commit_in_order_and_undo_waits_for_them() {
        let mut w = spawn(None);
        let (doc, _) = next_doc(&w);
        assert!(!doc.dirty);
        let red = Rgba::new(1.0, 0.0, 0.0, 1.0);
        let blue = Rgba::new(0.0, 0.0, 1.0, 1.0);
        let a = w.paint(stroke(30.0, red));
        let b = w.paint(stroke(32.0, blue));
        w.send(Command::Undo);
        let (doc, done) = next_doc(&w);
        assert_eq!(done.unwrap().0, a);
        assert_eq!(doc.history.current_id(), 1);
        let (doc, done) = next_doc(&w);
        assert_eq!(done.unwrap().0, b);
        assert_eq!(doc.history.current_id(), 2);
        // The second stroke was painted over the first.
        assert_eq!(doc.history.node(2).unwrap().parent, Some(1));
        assert_eq!(
            doc.history.current().color_at(DVec2::new(33.0, 50.0)),
            Some(blue)
        );
        let (doc, _) = next_doc(&w);
        assert_eq!(doc.history.current_id(), 1);
        assert!(doc.dirty);
        assert_eq!(
            doc.history.current().color_at(DVec2::new(31.0, 50.0)),
            Some(red)
        );
    }

    #[test]
    fn a_refused_stroke_is_reported_and_changes_nothing() {
        let mut w = spawn(None);
        next_doc(&w);
        let mut bad = stroke(30.0, Rgba::BLACK);
        bad.brush.radius = f64::NAN;
        let t = w.paint(bad);
        match w.wait(Duration::from_secs(30)).unwrap() {
            Event::StrokeDropped { ticket, why } => {
                assert_eq!(ticket, t);
                assert!(why.contains("radius"), "{why}");
            }
            e => panic!("unexpected {e:?}"),
        }
        w.send(Command::Jump(0));
        w.send(Command::Jump(7));
        match w.wait(Duration::from_secs(30)).unwrap() {
            Event::Error(e) => assert!(e.contains("no snapshot 7"), "{e}"),
            e => panic!("unexpected {e:?}"),
        }
    }

    #[test]
    fn a_cancelled_stroke_is_dropped_and_the_next_one_still_commits() {
        let mut w = spawn(None);
        next_doc(&w);
        // Cancelled before the worker reaches it: dropped at once.
        let t = Ticket(0);
        w.cancel(t);
        assert_eq!(w.paint(stroke(30.0, Rgba::BLACK)), t);
        let t2 = w.paint(stroke(60.0, Rgba::BLACK));
        match w.wait(Duration::from_secs(30)).unwrap() {
            Event::StrokeDropped { ticket, why } => {
                assert_eq!((ticket, why.as_str()), (t, "cancelled"))
            }
            e => panic!("unexpected {e:?}"),
        }
        let (doc, done) = next_doc(&w);
        assert_eq!(done.unwrap().0, t2);
        assert_eq!(doc.history.len(), 2);
        assert_eq!(
            doc.history.current().color_at(DVec2::new(30.0, 50.0)),
            Some(Rgba::WHITE)
        );
    }

    #[test]
    fn save_cleans_and_autosave_writes_a_recovery_file_that_restores() {
        let dir = std::env::temp_dir().join(format!("tripaint-worker-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let recovery = Recovery::new(dir.join("state/recovery.tri"));
        let mut w = spawn(Some(recovery.clone()));
        next_doc(&w);
        w.paint(stroke(30.0, Rgba::BLACK));
        let (doc, _) = next_doc(&w);
        assert!(doc.dirty);
        let start = Instant::now();
        while recovery.pending().is_none() {
            assert!(start.elapsed() < Duration::from_secs(30), "no autosave");
            thread::sleep(Duration::from_millis(50));
        }
        assert_eq!(recovery.pending(), Some(None));
        let saved = io::load(&recovery.file, |_, _| {}).unwrap();
        assert_eq!(saved.len(), 2);
        assert_eq!(saved.current(), doc.history.current());

        // A second worker (the next start) restores it as unsaved work.
        let w2 = spawn(Some(recovery.clone()));
        next_doc(&w2);
        w2.send(Command::Restore);
        let (restored, _) = next_doc(&w2);
        assert!(restored.dirty);
        assert_eq!(restored.history.len(), 2);
        assert_eq!(restored.history.current(), doc.history.current());

        let file = dir.join("painting.tri");
        w.send(Command::Save(file.clone()));
        let (saved_doc, _) = next_doc(&w);
        assert!(!saved_doc.dirty);
        assert_eq!(saved_doc.path.as_deref(), Some(file.as_path()));
        assert!(
            recovery.pending().is_none(),
            "a save removes the recovery file"
        );
        assert_eq!(io::load(&file, |_, _| {}).unwrap().len(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
