//! film: filled in by its work.
