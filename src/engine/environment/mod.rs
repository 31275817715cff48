//! Preparing the day's environment: what PRESTO hands CHANGO (MODEL.md §11).
//!
//! This module owns the path from a balloon release to the `environment`
//! object of the case file (MODEL.md §12):
//! - [`measured`]: the measured profile type ([`MeasuredProfile`]), its
//!   validation rules and limits, and the unit, height and wind-direction
//!   conversions of §11;
//! - [`json`]: the JSON levels body the day-of-launch console posts
//!   ([`MeasuredProfileJson`]);
//! - [`sounding`]: the two radiosonde text layouts shipped under
//!   `data/soundings/` (University of Wyoming TEXT:LIST and whitespace
//!   columns) and [`parse_sounding_text`], which tells them apart;
//! - [`formats`]: every format real soundings come in (IEM RAOB JSON,
//!   Wyoming HTML, IGRA2, CSV with unit headers, and the above), told from
//!   the content by [`parse_profile_text`];
//! - [`plausible`]: the physical plausibility checks every measured
//!   profile passes (hydrostatic consistency, envelopes, lapse rate,
//!   density, wind shear), each limit a documented constant;
//! - [`prepare`]: [`prepare_environment`], the blend of the measured profile
//!   with the mission's mean profile into the prepared atmosphere and wind
//!   tables;
//! - [`profiler`]: [`prepare_profiler_environment`], a wind profiler's
//!   winds-only report put on a balloon's prepared environment (its
//!   atmosphere, and its winds outside the profiler's range).
//!
//! Every height leaving this module is an ellipsoidal height h (MODEL.md
//! §3); every wind is the direction the air moves toward.

pub mod formats;
pub mod json;
pub mod measured;
pub mod plausible;
pub mod prepare;
pub mod profiler;
pub mod sounding;
pub mod warnings;

pub use formats::{detect_format, parse_profile_text, parse_spc_raw, release_month, ProfileFormat};
pub use json::{parse_measured_json, MeasuredLevelJson, MeasuredProfileJson};
pub use measured::{
    ellipsoidal_height_m, geopotential_to_geometric_m, wind_components_m_s, HeightKind,
    MeasuredError, MeasuredLevel, MeasuredProfile,
};
pub use prepare::{prepare_environment, MeanPoint, MeanSource, PrepareError, PrepareParams};
pub use profiler::prepare_profiler_environment;
pub use sounding::{
    detect_sounding_layout, parse_sounding_text, parse_whitespace_columns_text, parse_wyoming_text,
    SoundingLayout,
};
