//! The two hierarchies of the paper (Section 4.1): a generic point octree, cones of normals,
//! the light tree T_L over the VPLs (SH clusters) and, for `bidir`, the shading tree T_E; and
//! the light cut through them (`cut`), which every clustered integrator uses.

pub mod cone;
pub mod cut;
pub mod light_tree;
pub mod octree;
pub mod shading_tree;
