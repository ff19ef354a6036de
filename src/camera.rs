//! camera: filled in by its work.
