//! Ctrl-C (or SIGTERM) while a file is being written leaves nothing behind.
//!
//! Every file the command line writes goes to a hidden temporary file beside it
//! (`.NAME.tmp-PID-N`, see `tripaint::io::atomic`) that is renamed over the target once complete.
//! An interrupt kills the process before that file's destructor can remove it, so the handler
//! installed here removes this process's temporary files of every output registered with
//! [`clean_on_interrupt`] and exits with status 130, the shell's code for an interrupt. Only
//! this process's files are touched (the name carries the PID): a stale one of a process killed
//! outright is left alone, and never gets in the way, since each write uses a new name.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The outputs this run writes.
static OUTPUTS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Installs the handler. If it cannot be installed, interrupts behave as they always did.
pub fn install() {
    let _ = ctrlc::set_handler(|| {
        remove_temporaries();
        eprintln!("tripaint: interrupted; nothing was written");
        std::process::exit(130);
    });
}

/// Registers `path` as an output whose temporary file an interrupt removes.
pub fn clean_on_interrupt(path: &Path) {
    if let Ok(mut outputs) = OUTPUTS.lock() {
        outputs.push(path.to_path_buf());
    }
}

fn remove_temporaries() {
    let outputs = match OUTPUTS.lock() {
        Ok(o) => o.clone(),
        Err(e) => e.into_inner().clone(),
    };
    for path in outputs {
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let Some(name) = path.file_name() else {
            continue;
        };
        let prefix = format!(".{}.tmp-{}-", name.to_string_lossy(), std::process::id());
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        for entry in entries.flatten() {
            if entry.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
}
