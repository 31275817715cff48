//! Geometry (MODEL.md §2–3): typed reference frames, WGS-84 geodesy, J2
//! gravity and the small linear algebra beneath them. Depends only on the
//! foundation (`constants`).

pub mod frames;
pub mod geodesy;
pub mod gravity;
pub mod linalg;
