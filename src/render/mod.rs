//! Renderers. Work in progress.
