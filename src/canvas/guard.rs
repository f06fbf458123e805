//! Catching a panic of the triangulator without a word on stderr.
//!
//! Spade asserts its own invariants, and on nearly degenerate geometry an assertion can fire.
//! The library catches such panics ([`quietly`]) and turns them into errors or retries, so a
//! document is never lost. The default panic hook would still print the message and a backtrace
//! first, which breaks the command line's "one line per error" rule, so [`quietly`] marks the
//! current thread while it runs and a program's hook can ask [`is_quiet`] to stay silent then.
//! The `tripaint` binary installs such a hook; a library user who wants the same calls
//! [`install_quiet_hook`].

use std::cell::Cell;
use std::panic::{AssertUnwindSafe, catch_unwind};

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

/// Replaces the panic hook with one that is silent inside [`quietly`] and otherwise prints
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
