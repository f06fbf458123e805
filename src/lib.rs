//! tripaint: vector painting with triangles.
//!
//! Data flow, one direction only; a module never imports one that comes later in this list:
//!
//! ```text
//! color, stroke -> vectorize -> canvas (composite, check, delta) -> history -> diff, render,
//!   io, script -> export
//! ```
//!
//! The model (everything but `render`) has no GPU or UI types, so it builds, tests and
//! benchmarks without a window.
pub mod canvas;
pub mod color;
pub mod diff;
pub mod export;
pub mod history;
pub mod io;
pub mod render;
pub mod script;
pub mod stroke;
#[cfg(feature = "testing")]
pub mod testing;
pub mod vectorize;
