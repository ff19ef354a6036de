//! Shapes, all ending as triangle meshes: trianglemesh, plymesh, sphere, cylinder, disk,
//! loopsubdiv. Filled in by the shapes work.
