//! The numerical core: 3-DOF boost-stage simulation, Powell design loop,
//! Chi Table and adjustments. Depends on no web, async or database crate.
//!
//! The folders are layers; each depends only on the ones above it here:
//! - [`constants`], [`error`], [`table`]: the foundation;
//! - [`geometry`]: frames, geodesy, gravity;
//! - [`models`]: the case file and the validated vehicle and environment model;
//! - [`data`]: the data sets (RRA, USSA-76);
//! - [`environment`]: preparing measured soundings into a case's environment;
//! - [`flight`]: the simulation, flying a table, the Chi Table, adjustments;
//! - [`solvers`]: generic minimisers, knowing nothing of rockets;
//! - [`design`]: the design problem (targets, cost, Powell or Newton);
//! - [`reference`](mod@reference): the assembled reference mission;
//! - [`montecarlo`]: Monte Carlo sets and their random numbers.

#![warn(missing_docs)]

pub mod constants;
pub mod error;
pub mod table;

pub mod data;
pub mod design;
pub mod environment;
pub mod flight;
pub mod geometry;
pub mod models;
pub mod montecarlo;
pub mod reference;
pub mod solvers;
