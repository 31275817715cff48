//! Geometry (MODEL.md §2–3): typed reference frames, WGS-84 geodesy, J2
//! gravity, over nalgebra's vectors and rotations. Depends only on the
//! foundation (`constants`).

pub mod frames;
pub mod geodesy;
pub mod gravity;
