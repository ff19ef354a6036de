//! stats: filled in by its work.
