//! The vehicle and environment models (MODEL.md §4, §12): the case file's
//! wire types and the validated [`model::Model`] built from them, with its
//! atmosphere, propulsion and aerodynamics. Depends on the foundation and
//! [`crate::geometry`].

pub mod aero;
pub mod atmosphere;
pub mod case;
pub mod model;
pub mod propulsion;
