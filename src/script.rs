//! Stroke scripts. Work in progress.
