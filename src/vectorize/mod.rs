//! Stroke vectorization (paper 4.1-4.3). Work in progress.
