//! materials: filled in by the scene work.
