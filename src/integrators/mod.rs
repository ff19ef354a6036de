//! integrators: filled in by its work.
