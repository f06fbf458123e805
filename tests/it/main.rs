//! The integration tests, as one binary so that the suite links once: each module is what used
//! to be a `tests/NAME.rs` of its own. Run one with `cargo test --test it NAME::`.

mod cli_diff;
mod cli_errors;
mod cli_kit;
mod cli_usability;
mod common;
mod determinism;
mod diff;
mod editor;
mod export;
mod fidelity;
mod fidelity_common;
mod file_format;
mod gpu;
mod history;
mod json_schema;
mod painting;
mod random_painting;
mod script_examples;
mod soak;
mod threads;
