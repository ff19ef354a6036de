//! lights: filled in by its work.
