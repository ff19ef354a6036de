//! The BVH build policy: which builder makes the tree ([`BuildQuality`]), what `Auto`
//! chooses per scene (`choose_builder`), and what counts as a large triangle (which the
//! choice and the paired builder both go by). The builders themselves are the private
//! modules `accel::binned`, `accel::collapse` and `accel::paired`; [`super::cwbvh`] runs the
//! one chosen here.

use obvhs::aabb::Aabb;
use rayon::prelude::*;

/// How the BVH is built: obvhs' PLOC presets (fastest to best) collapsed by our parallel
/// collapse (`accel::collapse`); `Paired`, the `Medium` preset over pairs of neighbouring
/// small triangles (`accel::paired`, as good and quicker); or the binned-SAH wide builder of
/// `accel::binned` (the quickest to build; its trees are as good as `Medium`'s on some scenes
/// and slower to traverse on others). `Auto` (the default) picks `Binned` or `Paired` per
/// scene: binned unless more than 1% of the triangles are large.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BuildQuality {
    Auto,
    Binned,
    Paired,
    Fast,
    Medium,
    Slow,
}

impl BuildQuality {
    /// Every builder with its name on the command line and in `info`.
    pub const NAMES: [(&'static str, BuildQuality); 6] = [
        ("auto", BuildQuality::Auto),
        ("binned", BuildQuality::Binned),
        ("paired", BuildQuality::Paired),
        ("fast", BuildQuality::Fast),
        ("medium", BuildQuality::Medium),
        ("slow", BuildQuality::Slow),
    ];

    pub fn name(self) -> &'static str {
        Self::NAMES.iter().find(|(_, q)| *q == self).map_or("", |(n, _)| n)
    }

    pub fn from_name(name: &str) -> Option<BuildQuality> {
        Self::NAMES.iter().find(|(n, _)| *n == name).map(|&(_, q)| q)
    }

    /// What is built for triangles with these `boxes`: `Auto` chosen by [`choose_builder`],
    /// and `Paired` below [`MIN_PAIRED`] triangles built (and reported) as plain `Medium`.
    pub(super) fn resolve(self, boxes: &[Aabb]) -> BuildQuality {
        match if self == BuildQuality::Auto { choose_builder(boxes) } else { self } {
            BuildQuality::Paired if boxes.len() < MIN_PAIRED => BuildQuality::Medium,
            q => q,
        }
    }
}

/// Scenes with fewer triangles than this are built by plain PLOC: `Paired` resolves to
/// `Medium` there ([`super::paired`] pairs whatever it is given).
const MIN_PAIRED: usize = 100_000;

/// A triangle is large when its box's diagonal exceeds this share of the scene box's.
const LARGE_TRIANGLE: f32 = 0.01;

/// The box diagonal above which a triangle of a scene with box `scene` is large.
pub(super) fn large_triangle_limit(scene: &Aabb) -> f32 {
    scene.diagonal().length() * LARGE_TRIANGLE
}
/// `Auto` builds binned when at most this share of the triangles is large.
const AUTO_BINNED_MAX_LARGE: f64 = 0.01;

/// What `Auto` builds for these triangles: `Binned` unless more than 1% of them are large
/// (box diagonal above 1% of the scene's), else `Paired` (PLOC, as good as `Medium`; plain
/// `Medium` below [`MIN_PAIRED`] triangles).
///
/// Why: the binned builder places each triangle by its centroid and splits top-down, which
/// goes wrong where large triangles straddle the splits; PLOC merges boxes bottom-up and
/// does not suffer from them. The 1% threshold sits between the shared scenes whose binned
/// trees trace as well as PLOC's and those whose trees do not (the table of traversal work
/// by share of large triangles: MEASUREMENTS.md).
fn choose_builder(boxes: &[Aabb]) -> BuildQuality {
    if boxes.is_empty() {
        return BuildQuality::Binned;
    }
    let scene = boxes.par_iter().copied().reduce(Aabb::empty, |a, b| a.union(&b));
    let limit = large_triangle_limit(&scene);
    let large = boxes.par_iter().filter(|b| b.diagonal().length() > limit).count();
    if large as f64 <= AUTO_BINNED_MAX_LARGE * boxes.len() as f64 {
        BuildQuality::Binned
    } else {
        BuildQuality::Paired
    }
}

#[cfg(test)]
mod tests {
    use super::super::wide::testing::{boxes, grid};
    use super::*;
    use glam::Vec3A;
    use obvhs::triangle::Triangle;

    /// A triangle spanning the whole 30 x 30 grid (diagonal about 42, far above 1% of it).
    fn spanning(i: usize) -> Triangle {
        let z = i as f32 * 1e-3;
        Triangle { v0: Vec3A::new(0.0, 0.0, z), v1: Vec3A::new(30.0, 0.0, z), v2: Vec3A::new(0.0, 30.0, z) }
    }

    /// `Auto`'s rule at its threshold: up to 1% of large triangles builds binned, one more
    /// builds PLOC; the grid's own triangles (diagonal 0.11 of about 42) are all small.
    #[test]
    fn auto_builder_follows_the_share_of_large_triangles() {
        let mut tris = grid(9_900);
        assert_eq!(choose_builder(&boxes(&tris)), BuildQuality::Binned);
        tris.extend((0..100).map(spanning));
        assert_eq!(choose_builder(&boxes(&tris)), BuildQuality::Binned, "100 of 10,000 is 1%");
        tris.push(spanning(100));
        assert_eq!(choose_builder(&boxes(&tris)), BuildQuality::Paired, "101 of 10,001 is above 1%");
        assert_eq!(choose_builder(&[]), BuildQuality::Binned);
        // One triangle is its own scene box: large, so PLOC (which handles it as well).
        assert_eq!(choose_builder(&boxes(&tris[..1])), BuildQuality::Paired);
    }
}
