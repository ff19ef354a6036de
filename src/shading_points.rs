//! shading_points: filled in by its work.
