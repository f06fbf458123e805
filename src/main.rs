//! The `tripaint` command line. Thin: parsing and error reporting live here, the work in the
//! library. Every failure prints one line on stderr and exits non-zero: 2 for bad input (a broken
//! file or script, a bad argument), 1 for `check` finding a violated invariant.

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    cli::main()
}
