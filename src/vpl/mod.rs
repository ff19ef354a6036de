//! vpl: filled in by its work.
