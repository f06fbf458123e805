//! tripaint: vector painting with triangles.
//!
//! Data flow, one direction only (a module never imports one further down this list's right):
//! `stroke` -> `vectorize` -> `canvas` (composite) -> `history` -> `render` / `io`.
pub mod color;
pub mod render;
pub mod script;
pub mod stroke;
pub mod vectorize;
