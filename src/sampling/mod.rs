//! sampling: filled in by its work.
