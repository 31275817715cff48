//! chango — day-of-launch Chi Table design for the SLS boost stage.
//!
//! The [`engine`] is the numerical core (MODEL.md): a lean 3-DOF ascent
//! simulation from SRB ignition to SRB separation inside a 2-D Powell
//! minimisation over launch azimuth and initial pitchover rate, targeting
//! heading and altitude rate at separation. Its product is the Chi Table:
//! roll, pitch, yaw and throttle commands against delta altitude.
//!
//! "MODEL.md §N", wherever the code cites it, is section N of
//! `docs/MODEL.md` in this repository: the model contract, with chango's
//! own choices where the contract is silent collected at the end of each
//! section. `ARCHITECTURE.md` (the repository root) is the code map.
//!
//! # Frames (MODEL.md §2)
//! - **ECEF**: WGS-84 Earth-fixed. **ECI**: inertial, coincident with ECEF
//!   at liftoff; ECEF → ECI at time t is R3(-omega_E (t - t_lo)).
//! - **NED**: geodetic north-east-down at a point. **L**, the launch frame:
//!   the launch site's NED at liftoff, frozen in inertial space. Chi Table
//!   attitudes are 3-2-1 Euler angles (yaw, pitch, roll) from L to the body,
//!   C_BL = R1(phi) R2(theta) R3(psi); pitch 90 deg points the nose up.
//! - **Body**: x forward along the core, y toward the right-hand booster.
//!
//! Vectors and rotations carry their frame in their type
//! ([`engine::geometry::frames::Vector`], [`engine::geometry::frames::Rotation`]), so mixing
//! frames does not compile. Units are SI inside the engine; angles in files
//! and APIs are degrees; the Chi Table's independent variable is in feet.
//! Every quantity's unit is in its name.
//!
//! # Errors
//! A *case error* ([`engine::error::CaseError`]) is a property of the input
//! alone and names the field and the rule; a *run failure*
//! ([`engine::error::RunFailure`]) depends on the trial point and names the
//! time and the cause. Inside a design a run failure scores J = 1e30.
#![warn(missing_docs)]

mod cli;
pub use chango_engine as engine;
pub mod plot;
pub mod service;

pub use cli::main as cli_main;
