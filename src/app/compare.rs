//! Comparing two snapshots: the pictures the compare view shows, computed apart from widgets.
//!
//! * **Side by side**: both snapshots through the same camera (drawn by the GPU renderer).
//! * **Onion skin**: the two CPU-rendered pictures, the second drawn over the first at opacity
//!   `t`, which mixes them per pixel as `(1 - t) a + t b`.
//! * **Difference**: per pixel, unchanged pixels as a faded grey of `a`, changed ones in magenta
//!   whose strength is the largest channel difference, so a small change still shows.
//! * **Changed triangles**: [`crate::diff::changed_triangles`], the triangles of `b` (or the
//!   pieces of them) whose colours differ from `a`'s, which the view tints over a greyed-out
//!   picture; mesh that was only redone around a stroke is not marked.

use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver};
use std::sync::{Arc, Mutex};

use crate::diff::{Grafted, graft};
use crate::history::{History, SnapshotId};
use crate::io;
use crate::render::Image;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CompareMode {
    SideBySide,
    Onion,
    Difference,
    Highlight,
}

impl CompareMode {
    pub const ALL: [CompareMode; 4] = [
        CompareMode::SideBySide,
        CompareMode::Onion,
        CompareMode::Difference,
        CompareMode::Highlight,
    ];

    pub fn label(self) -> &'static str {
        match self {
            CompareMode::SideBySide => "Side by side",
            CompareMode::Onion => "Onion skin",
            CompareMode::Difference => "Difference",
            CompareMode::Highlight => "Changed triangles",
        }
    }
}

/// Where the compared snapshot comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// The document's own history.
    ThisHistory,
    /// The second file ([`OtherFile`]).
    OtherFile,
}

/// The compare view's settings: the shown snapshot against snapshot `other` of `source`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Compare {
    pub source: Source,
    pub other: SnapshotId,
    pub mode: CompareMode,
    /// Onion skin mix: 0 shows the shown snapshot, 1 the other.
    pub onion: f32,
}

/// A second `.tri` file loaded for comparing, rebuilt on the document's structure where the
/// two share their history ([`graft`]): then its snapshots share every untouched subtree with
/// the document's, the structural diff walks only what differs since the last shared snapshot
/// and the changed triangles are exactly what the strokes since then rewrote. Unrelated
/// paintings are compared as pictures (side by side, onion skin, difference).
#[derive(Debug)]
pub struct LoadedFile {
    pub path: PathBuf,
    pub grafted: Grafted,
    /// Counts the files loaded, so caches can tell one from the next.
    pub serial: u64,
}

impl LoadedFile {
    pub fn history(&self) -> &History {
        &self.grafted.history
    }

    /// How many of its snapshots the document has too.
    pub fn shared(&self) -> usize {
        self.grafted.shared.iter().flatten().count()
    }
}

/// Progress of the file being loaded: `(what, done, total)`.
type Progress = Arc<Mutex<(String, usize, usize)>>;

struct Loading {
    path: PathBuf,
    result: Receiver<Result<Grafted, String>>,
    progress: Progress,
}

/// The compare view's second file: loaded and grafted on a thread of its own, so the window
/// and the document's worker go on meanwhile.
#[derive(Default)]
pub struct OtherFile {
    pub loaded: Option<Arc<LoadedFile>>,
    loading: Option<Loading>,
    serial: u64,
}

impl std::fmt::Debug for OtherFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OtherFile")
            .field("loaded", &self.loaded.as_ref().map(|l| &l.path))
            .field("loading", &self.loading.as_ref().map(|l| &l.path))
            .finish()
    }
}

impl OtherFile {
    /// Starts loading `path` and grafting it on `ours`; `wake` repaints the window as it goes.
    pub fn load(&mut self, path: PathBuf, ours: Arc<History>, wake: Arc<dyn Fn() + Send + Sync>) {
        let (tx, result) = mpsc::channel();
        let progress: Progress = Arc::new(Mutex::new(("Loading".into(), 0, 0)));
        let shared = progress.clone();
        let file = path.clone();
        let report = move |what: &str, done: usize, total: usize| {
            if let Ok(mut p) = shared.lock() {
                *p = (what.to_string(), done, total);
            }
            wake();
        };
        let spawned = std::thread::Builder::new()
            .name("tripaint-compare-file".into())
            .spawn(move || {
                let loaded = io::load(&file, |d, t| report("Loading", d, t))
                    .map(|theirs| graft(&ours, &theirs, |d, t| report("Matching", d, t)))
                    .map_err(|e| e.to_string());
                let _ = tx.send(loaded);
                report("Done", 0, 0);
            });
        match spawned {
            Ok(_) => {
                self.loading = Some(Loading {
                    path,
                    result,
                    progress,
                })
            }
            Err(e) => {
                let (tx, result) = mpsc::channel();
                let _ = tx.send(Err(format!("cannot start a thread: {e}")));
                self.loading = Some(Loading {
                    path,
                    result,
                    progress,
                });
            }
        }
    }

    /// The load's outcome once it has finished (then the file is [`OtherFile::loaded`]).
    pub fn poll(&mut self) -> Option<Result<Arc<LoadedFile>, String>> {
        let loading = self.loading.as_ref()?;
        let result = match loading.result.try_recv() {
            Ok(r) => r,
            Err(mpsc::TryRecvError::Empty) => return None,
            Err(mpsc::TryRecvError::Disconnected) => Err("the load failed".into()),
        };
        let path = self.loading.take().map(|l| l.path).unwrap_or_default();
        Some(result.map(|grafted| {
            self.serial += 1;
            let loaded = Arc::new(LoadedFile {
                path,
                grafted,
                serial: self.serial,
            });
            self.loaded = Some(loaded.clone());
            loaded
        }))
    }

    /// What the load is doing, while it runs: `(what, done, total)`.
    pub fn progress(&self) -> Option<(String, usize, usize)> {
        let l = self.loading.as_ref()?;
        l.progress.lock().ok().map(|p| p.clone())
    }

    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }
}

/// Faded grey where `a` and `b` agree, magenta as strong as the largest channel difference
/// where they do not. Also returns how many pixels differ.
pub fn difference(a: &Image, b: &Image) -> (Image, usize) {
    let mut changed = 0;
    let pixels = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| {
            let d = (0..4).map(|i| p[i].abs_diff(q[i])).max().unwrap_or(0);
            if d == 0 {
                let grey = ((p[0] as u32 + p[1] as u32 + p[2] as u32) / 3) as u8;
                let faded = 128 + grey / 2;
                [faded, faded, faded, 255]
            } else {
                changed += 1;
                let s = 96 + (d as u32 * 159 / 255) as u8;
                [s, 0, s, 255]
            }
        })
        .collect();
    (
        Image {
            width: a.width,
            height: a.height,
            pixels,
        },
        changed,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn difference_marks_exactly_the_pixels_that_differ() {
        let mut a = Image::new(4, 1);
        a.pixels = vec![[255; 4], [0, 0, 0, 255], [10, 20, 30, 255], [255; 4]];
        let mut b = a.clone();
        b.pixels[1] = [0, 0, 1, 255];
        b.pixels[3] = [0, 0, 0, 255];
        let (d, n) = difference(&a, &b);
        assert_eq!(n, 2);
        assert_eq!(d.pixels[0], [255, 255, 255, 255]);
        assert_eq!(d.pixels[1], [96, 0, 96, 255]);
        assert_eq!(d.pixels[3], [255, 0, 255, 255]);
        assert_eq!(d.pixels[2][0], d.pixels[2][1]);
    }
}
