//! The numerical core: 3-DOF boost-stage simulation, Powell design loop,
//! Chi Table and adjustments. Depends on no web, async or database crate.

pub mod adjust;
pub mod aero;
pub mod atmosphere;
pub mod case;
pub mod chi_table;
pub mod constants;
pub mod design;
pub mod environment;
pub mod error;
pub mod fly;
pub mod frames;
pub mod geodesy;
pub mod gravity;
pub mod model;
pub mod montecarlo;
pub mod newton;
pub mod optim;
pub mod propulsion;
pub mod reference;
pub mod rng;
pub mod rra;
pub mod sim;
pub mod table;
pub mod ussa76;
