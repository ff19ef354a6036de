//! The obvhs CWBVH backend. Filled in by the accel work.
