//! Catching a panic of the triangulator without a word on stderr.
//!
//! Spade asserts its own invariants, and on nearly degenerate geometry an assertion can fire.
//! The library catches such panics ([`quietly`]) and turns them into errors or retries, so a
//! document is never lost. The default panic hook would still print the message and a backtrace
//! first, which breaks the command line's "one line per error" rule, so [`quietly`] marks the
//! current thread while it runs and a program's hook can ask [`is_quiet`] to stay silent then.
//! The `tripaint` binary installs such a hook; a library user who wants the same calls
//! [`install_quiet_hook`].
//!
//! A triangulator that loops instead of panicking (spade 2.15.1 tracing a segment through a
//! folded sliver rotates around one vertex forever; the regression test
//! `a_try_that_never_finishes_is_given_up_and_redone`) cannot be caught that way: [`within`]
//! runs a job (compositing's retries, and the first try of a deep-zoom stroke) on a worker
//! thread and gives up waiting after a time limit.

use std::cell::{Cell, RefCell};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::mpsc;
use std::time::Duration;

thread_local! {
    static DEPTH: Cell<u32> = const { Cell::new(0) };
}

/// Runs `f`, catching a panic as an error holding its message. The triangulation `f` works on
/// may be half edited after a panic; callers either discard it or only retry on structures that
/// stay valid (see the callers' docs).
pub fn quietly<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    DEPTH.with(|d| d.set(d.get() + 1));
    let out = catch_unwind(AssertUnwindSafe(f));
    DEPTH.with(|d| d.set(d.get() - 1));
    out.map_err(|panic| message(panic.as_ref()))
}

/// Runs `f` on this thread's worker thread and waits for it at most `limit`: `None` when it did
/// not finish in time (or panicked: wrap `f` in [`quietly`] to get the message instead). A
/// worker cannot be stopped from outside, so one that did not finish is left to itself (a
/// triangulator caught in an endless loop keeps one core busy until the process ends, the price
/// of the document staying usable) and the next call starts a fresh one. The worker lives as
/// long as the calling thread and is reused, so a call costs two thread wake-ups, not a thread
/// start. If no thread can be started, `f` runs here.
pub fn within<T: Send + 'static>(
    limit: Duration,
    f: impl FnOnce() -> T + Send + 'static,
) -> Option<T> {
    let (done, result) = mpsc::sync_channel(1);
    let job: Job = Box::new(move || {
        let _ = done.send(f());
    });
    let job = WORKER.with(|w| {
        let mut w = w.borrow_mut();
        if w.is_none() {
            *w = Worker::start();
        }
        match w.as_ref() {
            Some(worker) => worker.jobs.send(job).err().map(|e| e.0),
            None => Some(job),
        }
    });
    if let Some(job) = job {
        // No worker: run it here.
        WORKER.with(|w| *w.borrow_mut() = None);
        job();
        return result.recv().ok();
    }
    match result.recv_timeout(limit) {
        Ok(out) => Some(out),
        Err(_) => {
            // Hung (or gone): the next call gets a new worker.
            WORKER.with(|w| *w.borrow_mut() = None);
            None
        }
    }
}

type Job = Box<dyn FnOnce() + Send>;

/// A thread that runs the jobs sent to it, one at a time, until its sender is dropped.
struct Worker {
    jobs: mpsc::Sender<Job>,
}

impl Worker {
    fn start() -> Option<Worker> {
        let (jobs, inbox) = mpsc::channel::<Job>();
        std::thread::Builder::new()
            .name("tripaint-try".into())
            .stack_size(16 << 20)
            .spawn(move || {
                while let Ok(job) = inbox.recv() {
                    job();
                }
            })
            .ok()?;
        Some(Worker { jobs })
    }
}

thread_local! {
    static WORKER: RefCell<Option<Worker>> = const { RefCell::new(None) };
}

/// A panic payload's message (`panic!` makes a `&str` or a `String`).
fn message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_default()
}

/// Whether the current thread is inside [`quietly`], where a panic is caught and handled.
pub fn is_quiet() -> bool {
    DEPTH.with(|d| d.get() > 0)
}

/// Replaces the panic hook with one that is silent inside `quietly` and otherwise prints
/// `prefix: internal error: MESSAGE (at FILE:LINE)` on one line.
pub fn install_quiet_hook(prefix: &'static str) {
    std::panic::set_hook(Box::new(move |info| {
        if is_quiet() {
            return;
        }
        let what = message(info.payload());
        let at = info
            .location()
            .map(|l| format!(" (at {}:{})", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!("{prefix}: internal error: {}{at}", what.replace('\n', " "));
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quietly_catches_a_panic_as_its_message() {
        assert_eq!(quietly(|| 7), Ok(7));
        let r: Result<(), String> = quietly(|| panic!("split failed at {}", 3));
        assert_eq!(r, Err("split failed at 3".to_string()));
        let r: Result<(), String> = quietly(|| panic!("static message"));
        assert_eq!(r, Err("static message".to_string()));
    }

    #[test]
    fn within_returns_in_time_or_gives_up() {
        assert_eq!(within(Duration::from_secs(10), || 6 * 7), Some(42));
        let slow = within(Duration::from_millis(20), || {
            std::thread::sleep(Duration::from_secs(2));
            1
        });
        assert_eq!(slow, None);
        // A panic on the worker gives nothing back at once (no wait for the limit); caught
        // there, it gives its message. The next call still finds a worker.
        let start = std::time::Instant::now();
        assert_eq!(
            within(Duration::from_secs(10), || -> u8 { panic!("raw") }),
            None
        );
        assert!(start.elapsed() < Duration::from_secs(5));
        let quiet = within(Duration::from_secs(10), || quietly(|| panic!("inside")));
        assert_eq!(quiet, Some(Err("inside".to_string())));
        assert_eq!(within(Duration::from_secs(10), || 1 + 1), Some(2));
    }

    #[test]
    fn quiet_only_inside_and_nested() {
        assert!(!is_quiet());
        let inner = quietly(|| {
            let nested = quietly(is_quiet);
            (is_quiet(), nested)
        });
        assert_eq!(inner, Ok((true, Ok(true))));
        assert!(!is_quiet());
        // A caught panic still leaves the thread outside.
        let _ = quietly(|| panic!("x"));
        assert!(!is_quiet());
    }
}
