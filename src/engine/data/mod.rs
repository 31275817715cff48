//! The data sets (MODEL.md §11): the Range Reference Atmosphere for Cape
//! Canaveral and the US Standard Atmosphere 1976. Depends on the foundation
//! and [`crate::models`] (the monthly-mean type of the case file).

pub mod rra;
pub mod ussa76;
