//! What the command-line tests share: the `tripaint` binary run through `assert_cmd` (whose
//! failures print the command line, the exit status, stdout and stderr), and the two shapes of
//! outcome every test checks: success, and a usage error of status 2 with one line on stderr.
//! Arguments of mixed types (text, paths) are given as `&[&dyn AsRef<OsStr>]`: `&[&"check",
//! &path]`. Scratch folders are [`Scratch`] (`tempfile`).

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use assert_cmd::assert::Assert;

pub use crate::common::Scratch;

/// The `tripaint` binary with `args`, run to completion.
pub fn tripaint<I, S>(args: I) -> Assert
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    assert_cmd::cargo::cargo_bin_cmd!("tripaint")
        .args(args)
        .assert()
}

/// A command's stdout and stderr, as text.
pub fn text(run: &Assert) -> (String, String) {
    let out = run.get_output();
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Runs the binary and asserts it succeeds without a panic; returns stdout.
pub fn ok(args: &[&dyn AsRef<OsStr>]) -> String {
    let run = tripaint(args).success();
    let (stdout, stderr) = text(&run);
    assert!(!stderr.contains("panicked"), "{run}");
    stdout
}

/// Runs the binary on bad input: status 2, no panic, and stderr's first line contains every
/// one of `expect`. Returns stderr.
pub fn usage_error(args: &[&dyn AsRef<OsStr>], expect: &[&str]) -> String {
    let run = tripaint(args).code(2);
    let (_, stderr) = text(&run);
    assert!(!stderr.contains("panicked"), "{run}");
    let first = stderr.lines().next().unwrap_or_default();
    for e in expect {
        assert!(first.contains(e), "expected `{e}` in the first line\n{run}");
    }
    stderr
}

/// [`usage_error`], and stderr is exactly that one line; returns it.
pub fn one_line_error(args: &[&dyn AsRef<OsStr>], expect: &[&str]) -> String {
    let stderr = usage_error(args, expect);
    assert_eq!(
        stderr.trim_end_matches('\n').lines().count(),
        1,
        "expected exactly one line on stderr:\n{stderr}"
    );
    stderr
}

/// A file of the repository's `examples/scripts/`.
pub fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples/scripts")
        .join(name)
}
