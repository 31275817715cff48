//! The flight (MODEL.md §5, §7–10): the 3-DOF simulation, the Chi Table
//! built from it, flying a table, and the launch-slip and engine-out
//! adjustments. Depends on the models, geometry and foundation.

pub mod adjust;
pub mod chi_table;
pub mod fly;
pub mod sim;
pub mod verdict;
