//! Preparing the day's environment (docs/MODEL.md §11): a measured profile
//! blended with the mission's mean profile into the prepared atmosphere and
//! wind tables of the case file (docs/MODEL.md §12).
//!
//! [`prepare_environment`] follows §11 formula by formula:
//! - heights: h = z + N_g, z = R_p H / (R_p - H) for geopotential H;
//! - design wind for h <= h_top: w = (1 - b) w_meas(h) + b w_mean(h);
//! - above h_top over the band H: s = min(1, (h - h_top)/H) (s = 1 when
//!   H = 0), w = (1 - s) w(h_top) + s w_mean(h),
//!   T = T_mean(h) + (1 - s)(T_meas(h_top) - T_mean(h_top)),
//!   p = p_mean(h) (p_meas(h_top)/p_mean(h_top))^(1 - s), rho = p / (R T);
//! - below h_0, when the mean starts lower: one point at the mean's lowest
//!   altitude h_m with the design wind at h_0,
//!   T = T_mean(h_m) + (T_meas(h_0) - T_mean(h_0)),
//!   p = p_mean(h_m) p_meas(h_0)/p_mean(h_0), rho = p / (R T);
//! - measured density used as given, else rho = p / (R T), R = 287.05287;
//! - above h_top a uniform grid to 100 km (or the mean's top, if lower) with
//!   spacing (100 km - h_top)/ceil((100 km - h_top)/250 m).
//!
//! Choices where MODEL.md is silent, all deliberate:
//! - **Which levels count.** h_0 and h_top are the lowest and highest
//!   *complete* levels (height, pressure, temperature and both wind
//!   components). Levels outside [h_0, h_top] are dropped: below h_0 they are
//!   typically mandatory levels extrapolated below the station (Boise's
//!   1000 and 925 hPa, under its 874 m surface), above h_top the remnants of
//!   a sounding that has lost its wind or temperature. Within [h_0, h_top]
//!   the wind table uses every level with wind and the atmosphere table every
//!   level with pressure, so a level missing one quantity still gives the
//!   other. The two tables have separate altitude axes.
//! - **Missing temperature.** A level with pressure but no temperature (most
//!   of the significant wind levels of a radiosonde report) gets T by linear
//!   interpolation in ln p between the nearest levels below and above that
//!   have both. Its measured pressure is thereby kept: dropping the level
//!   instead would leave the engine to interpolate p linearly in h across
//!   gaps of up to 2 km, a 1 % pressure and density error mid-gap, where T
//!   itself is close to linear in ln p (that is how radiosonde significant
//!   levels are chosen). A level with temperature but no pressure is
//!   dropped from the atmosphere table.
//! - **The mean is queried only where a formula uses it**, and must cover
//!   every such query (an error names the altitude and what it was for): at
//!   the measured levels only when b > 0; at h_top whenever h_top is below
//!   100 km (the joint of the band; a mean that does not reach the balloon
//!   top cannot continue it); at h_0 and h_m for the point below h_0; on the
//!   grid. So a monthly mean starting a few metres above the lowest balloon
//!   level is still usable with the default b = 0.
//! - **USSA-76 as the mean** spans its own domain, -5 km to 1000 km above
//!   mean sea level (`ussa76::MIN_ALTITUDE_M`), evaluated at z = h - N_g:
//!   "the mean profile's lowest altitude" is then h = -5 km + N_g, so the
//!   point below h_0 sits there. The pad must be covered
//!   and its ellipsoidal height may lie at or slightly below the lowest
//!   balloon level (the balloon is released at another site, and sea-level
//!   sites have h < 0 at the Cape). The long segment errs little where it
//!   matters: linear interpolation of an exponential pressure profile errs
//!   by (h - h_m)(h_0 - h)/(2 H_s^2), 5e-4 relative 10 m below a sea-level
//!   h_0 (H_s ~ 8 km), and flights only climb above the pad.
//! - **A mean top below 100 km**: the grid keeps the spacing the formula
//!   fixes, stops at the last node at or below the mean's top, and ends with
//!   the top itself (the grid runs "to" it).

use serde_json::json;
use thiserror::Error;

use super::measured::{ellipsoidal_height_m, MeasuredError, MeasuredProfile, MIN_COMPLETE_LEVELS};
use crate::constants::R_AIR_J_KG_K;
use crate::data::rra::{MeanProfileError, MAX_GEOID_UNDULATION_M};
use crate::data::ussa76::{ussa76_at_ellipsoidal, MAX_ALTITUDE_M, MIN_ALTITUDE_M};
use crate::error::CaseError;
use crate::models::atmosphere::{Atmosphere, Wind};
use crate::models::case::{
    AtmosphereCase, EnvironmentCase, MissionCase, MonthlyMeanCase, WindCase,
};
use crate::table::{Table, TableError};

/// Top of the grid laid above h_top, m (docs/MODEL.md §11: 100 km).
pub const GRID_TOP_M: f64 = 100_000.0;

/// Largest spacing of the grid above h_top, m (docs/MODEL.md §11: 250 m).
pub const GRID_STEP_M: f64 = 250.0;

/// Default band thickness H above h_top, m (docs/MODEL.md §11 and §12).
pub const DEFAULT_BLEND_BAND_M: f64 = 3_000.0;

/// The mean profile the measured one is blended with (docs/MODEL.md §11).
#[derive(Debug, Clone, PartialEq)]
pub enum MeanSource {
    /// The mission's monthly mean (the case file's `monthly_mean`),
    /// interpolated linearly in ellipsoidal height.
    Profile(MonthlyMeanCase),
    /// USSA-76 with calm wind, where the mission gives no monthly mean.
    Ussa76Calm,
}

/// The mean profile at one altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanPoint {
    /// Wind toward north, m/s.
    pub wind_north_m_s: f64,
    /// Wind toward east, m/s.
    pub wind_east_m_s: f64,
    /// Pressure, Pa.
    pub pressure_pa: f64,
    /// Temperature, K.
    pub temperature_k: f64,
}

impl MeanSource {
    /// The mission's mean: its `monthly_mean` if given, else USSA-76 with
    /// calm wind (docs/MODEL.md §12's default).
    pub fn from_mission(mission: &MissionCase) -> MeanSource {
        match &mission.monthly_mean {
            Some(mm) => MeanSource::Profile(mm.clone()),
            None => MeanSource::Ussa76Calm,
        }
    }

    /// The name used in provenance.
    pub fn name(&self) -> &'static str {
        match self {
            MeanSource::Profile(_) => "monthly_mean",
            MeanSource::Ussa76Calm => "ussa76_calm",
        }
    }

    /// The mean at `altitude_m` (ellipsoidal) for a site with geoid
    /// undulation `geoid_undulation_m`: linear interpolation in the profile
    /// (whose axis is already h), or USSA-76 at z = h - N_g with zero wind.
    /// (Validates the profile on every call; [`prepare_environment`]
    /// validates once.)
    ///
    /// # Errors
    /// An invalid profile, or [`PrepareError::MeanCoverage`] outside it.
    pub fn at(&self, altitude_m: f64, geoid_undulation_m: f64) -> Result<MeanPoint, PrepareError> {
        MeanEval::new(self, geoid_undulation_m)?.at(altitude_m, "the query")
    }

    /// Lowest and highest ellipsoidal altitude the mean covers, m.
    ///
    /// # Errors
    /// An invalid profile.
    pub fn altitude_range_m(&self, geoid_undulation_m: f64) -> Result<(f64, f64), PrepareError> {
        Ok(MeanEval::new(self, geoid_undulation_m)?.range_m())
    }
}

/// A mean validated once.
pub(super) enum MeanEval {
    /// Columns: wind north, wind east, pressure, temperature.
    Table(Table<4>),
    /// USSA-76 at z = h - N_g (docs/MODEL.md §11), N_g in metres.
    Ussa76 { geoid_undulation_m: f64 },
}

impl MeanEval {
    /// `geoid_undulation_m` is the mission's N_g: USSA-76's altitude is
    /// above mean sea level, so it is evaluated at z = h - N_g.
    pub(super) fn new(
        source: &MeanSource,
        geoid_undulation_m: f64,
    ) -> Result<MeanEval, PrepareError> {
        match source {
            MeanSource::Ussa76Calm => Ok(MeanEval::Ussa76 { geoid_undulation_m }),
            MeanSource::Profile(mm) => {
                mm.validate()?;
                let table = Table::new(
                    &mm.altitude_m,
                    [
                        &mm.wind_north_m_s,
                        &mm.wind_east_m_s,
                        &mm.pressure_pa,
                        &mm.temperature_k,
                    ],
                    "altitude_m",
                    [
                        "wind_north_m_s",
                        "wind_east_m_s",
                        "pressure_pa",
                        "temperature_k",
                    ],
                )?;
                Ok(MeanEval::Table(table))
            }
        }
    }

    fn range_m(&self) -> (f64, f64) {
        match self {
            MeanEval::Table(t) => (t.x_min(), t.x_max()),
            MeanEval::Ussa76 { geoid_undulation_m } => (
                MIN_ALTITUDE_M + geoid_undulation_m,
                MAX_ALTITUDE_M + geoid_undulation_m,
            ),
        }
    }

    pub(super) fn at(
        &self,
        altitude_m: f64,
        purpose: &'static str,
    ) -> Result<MeanPoint, PrepareError> {
        let (min_m, max_m) = self.range_m();
        let outside = PrepareError::MeanCoverage {
            altitude_m,
            min_m,
            max_m,
            purpose,
        };
        match self {
            MeanEval::Table(t) => {
                let [n, e, p, temp] = t.eval_covering(altitude_m).ok_or(outside)?;
                Ok(MeanPoint {
                    wind_north_m_s: n,
                    wind_east_m_s: e,
                    pressure_pa: p,
                    temperature_k: temp,
                })
            }
            MeanEval::Ussa76 { geoid_undulation_m } => {
                let air =
                    ussa76_at_ellipsoidal(altitude_m, *geoid_undulation_m).map_err(|_| outside)?;
                Ok(MeanPoint {
                    wind_north_m_s: 0.0,
                    wind_east_m_s: 0.0,
                    pressure_pa: air.pressure_pa,
                    temperature_k: air.temperature_k,
                })
            }
        }
    }
}

/// The mission's preparation settings (docs/MODEL.md §11, §12).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrepareParams {
    /// Geoid undulation N_g at the site, m (h = z + N_g).
    pub geoid_undulation_m: f64,
    /// Blend fraction b toward the mean wind below h_top, in [0, 1].
    pub blend_fraction: f64,
    /// Band thickness H above h_top, m (>= 0).
    pub blend_band_m: f64,
}

impl Default for PrepareParams {
    /// docs/MODEL.md §12's defaults: N_g = 0, b = 0, H = 3000 m.
    fn default() -> Self {
        PrepareParams {
            geoid_undulation_m: 0.0,
            blend_fraction: 0.0,
            blend_band_m: DEFAULT_BLEND_BAND_M,
        }
    }
}

impl PrepareParams {
    /// The mission's `geoid_undulation_m`, `wind_blend_fraction` and
    /// `wind_blend_band_m`.
    pub fn from_mission(mission: &MissionCase) -> PrepareParams {
        PrepareParams {
            geoid_undulation_m: mission.geoid_undulation_m,
            blend_fraction: mission.wind_blend_fraction,
            blend_band_m: mission.wind_blend_band_m,
        }
    }

    /// Check: b finite in [0, 1], H finite and >= 0, N_g finite with
    /// |N_g| <= [`MAX_GEOID_UNDULATION_M`].
    ///
    /// # Errors
    /// [`PrepareError::Param`] naming the mission field.
    pub fn validate(&self) -> Result<(), PrepareError> {
        let b = self.blend_fraction;
        if !(b.is_finite() && (0.0..=1.0).contains(&b)) {
            return Err(PrepareError::Param {
                field: "mission.wind_blend_fraction",
                rule: format!("must lie in [0, 1] (got {b})"),
            });
        }
        let band = self.blend_band_m;
        if !(band.is_finite() && band >= 0.0) {
            return Err(PrepareError::Param {
                field: "mission.wind_blend_band_m",
                rule: format!("must be finite and >= 0 (got {band})"),
            });
        }
        let n_g = self.geoid_undulation_m;
        if !(n_g.is_finite() && n_g.abs() <= MAX_GEOID_UNDULATION_M) {
            return Err(PrepareError::Param {
                field: "mission.geoid_undulation_m",
                rule: format!(
                    "must be finite with magnitude at most {MAX_GEOID_UNDULATION_M} m (got {n_g})"
                ),
            });
        }
        Ok(())
    }
}

/// Why an environment could not be prepared.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PrepareError {
    /// The measured profile breaks a rule.
    #[error("measured profile: {0}")]
    Measured(#[from] MeasuredError),
    /// A preparation setting (or the PMBT) is invalid.
    #[error("{field}: {rule}")]
    Param {
        /// The mission field (or `pmbt_f`).
        field: &'static str,
        /// The rule it broke.
        rule: String,
    },
    /// The monthly mean profile is not a valid table.
    #[error("mission.{0}")]
    MeanProfile(#[from] MeanProfileError),
    /// The monthly mean profile is not a valid table (table rules).
    #[error("mission.monthly_mean: {0}")]
    MeanTable(#[from] TableError),
    /// A formula needs the mean where it does not reach.
    #[error(
        "the mean profile does not cover altitude {altitude_m} m (it spans [{min_m}, {max_m}] m), needed for {purpose}"
    )]
    MeanCoverage {
        /// The ellipsoidal altitude queried, m.
        altitude_m: f64,
        /// The mean's lowest altitude, m.
        min_m: f64,
        /// The mean's highest altitude, m.
        max_m: f64,
        /// Which formula needed it.
        purpose: &'static str,
    },
    /// The prepared tables break the case rules (docs/MODEL.md §4), e.g. a
    /// non-positive temperature from a large offset above h_top.
    #[error("prepared environment: {0}")]
    Output(#[from] CaseError),
    /// The measured profile gives winds only (a wind profiler's): it has no
    /// atmosphere of its own to prepare.
    #[error(
        "the profile gives winds only (no level has a pressure or temperature, as a wind profiler \
         reports): its atmosphere must come from a balloon's prepared environment \
         (docs/MODEL.md §11, chango's choices: the wind profiler)"
    )]
    WindOnly,
    /// The balloon environment a wind profiler's winds are put on is not
    /// usable (its tables break docs/MODEL.md §4's rules).
    #[error("the balloon's prepared environment: {0}")]
    BalloonEnvironment(String),
    /// The profiler's winds joined to the balloon's break a rule (the
    /// shear limit across a junction).
    #[error("{0}")]
    Merged(String),
}

/// s = min(1, (h - h_top)/H) for h > h_top, 1 when H = 0 (docs/MODEL.md §11);
/// 0 at and below h_top.
fn band_fraction(altitude_m: f64, h_top_m: f64, band_m: f64) -> f64 {
    if altitude_m <= h_top_m {
        0.0
    } else if band_m > 0.0 {
        ((altitude_m - h_top_m) / band_m).min(1.0)
    } else {
        1.0
    }
}

/// The grid above h_top (docs/MODEL.md §11): h_top + k d, d = (100 km - h_top)/n,
/// n = ceil((100 km - h_top)/250 m), k = 1..n, the last node exactly 100 km;
/// when `top_m` is lower, the nodes at or below it and then `top_m` itself.
/// Empty when h_top is at or above either top. Inputs are validated
/// altitudes (|h| within about 100 km), so n stays near 400.
fn grid_above_top_m(h_top_m: f64, top_m: f64) -> (Vec<f64>, f64) {
    let span_m = GRID_TOP_M - h_top_m;
    if !(span_m > 0.0 && top_m > h_top_m) {
        return (Vec::new(), 0.0);
    }
    // span_m <= about 101 km, so n <= 405: the cast cannot truncate.
    let n = (span_m / GRID_STEP_M).ceil().max(1.0) as usize;
    let spacing_m = span_m / n as f64;
    let mut grid = Vec::with_capacity(n + 1);
    for k in 1..=n {
        let h = if k == n {
            GRID_TOP_M
        } else {
            h_top_m + k as f64 * spacing_m
        };
        if h > top_m {
            break;
        }
        grid.push(h);
    }
    if top_m < GRID_TOP_M && grid.last().copied().unwrap_or(h_top_m) < top_m {
        grid.push(top_m);
    }
    (grid, spacing_m)
}

/// The measured values at the joint h_top and their mean counterparts.
struct Joint {
    h_top_m: f64,
    band_m: f64,
    wind_m_s: (f64, f64),
    temperature_k: f64,
    pressure_pa: f64,
    mean: MeanPoint,
}

/// Wind (north, east) and air (p, T) above h_top at `altitude_m`, given the
/// mean there (docs/MODEL.md §11).
fn above_top(j: &Joint, altitude_m: f64, mean: &MeanPoint) -> ((f64, f64), f64, f64) {
    let s = band_fraction(altitude_m, j.h_top_m, j.band_m);
    let wind = (
        (1.0 - s) * j.wind_m_s.0 + s * mean.wind_north_m_s,
        (1.0 - s) * j.wind_m_s.1 + s * mean.wind_east_m_s,
    );
    let temperature_k = mean.temperature_k + (1.0 - s) * (j.temperature_k - j.mean.temperature_k);
    let pressure_pa = mean.pressure_pa * (j.pressure_pa / j.mean.pressure_pa).powf(1.0 - s);
    (wind, pressure_pa, temperature_k)
}

/// Rows of the prepared tables, built bottom-up.
#[derive(Default)]
struct Rows {
    wind_altitude_m: Vec<f64>,
    north_m_s: Vec<f64>,
    east_m_s: Vec<f64>,
    air_altitude_m: Vec<f64>,
    pressure_pa: Vec<f64>,
    density_kg_m3: Vec<f64>,
    temperature_k: Vec<f64>,
}

impl Rows {
    fn wind(&mut self, h: f64, (n, e): (f64, f64)) {
        self.wind_altitude_m.push(h);
        self.north_m_s.push(n);
        self.east_m_s.push(e);
    }

    fn air(&mut self, h: f64, p: f64, rho: f64, t: f64) {
        self.air_altitude_m.push(h);
        self.pressure_pa.push(p);
        self.density_kg_m3.push(rho);
        self.temperature_k.push(t);
    }
}

/// Prepare the day's environment (docs/MODEL.md §11): see the module docs for
/// the formulas and for the choices MODEL.md leaves open.
///
/// `pmbt_f` is the PMBT to store with it (the balloon post's, or the
/// case's). The result's provenance holds the measured profile's, plus h_0,
/// h_top, the height kind and conversion, b, H, N_g, the mean used, the
/// grid, and the counts of levels used and dropped.
///
/// # Errors
/// An invalid setting, PMBT, measured profile or mean profile; a mean that
/// does not cover an altitude a formula needs; or prepared tables that break
/// docs/MODEL.md §4's rules.
pub fn prepare_environment(
    measured: &MeasuredProfile,
    mean: &MeanSource,
    params: &PrepareParams,
    pmbt_f: f64,
) -> Result<EnvironmentCase, PrepareError> {
    params.validate()?;
    if !pmbt_f.is_finite() {
        return Err(PrepareError::Param {
            field: "pmbt_f",
            rule: format!("must be finite (got {pmbt_f})"),
        });
    }
    measured.validate()?;
    if measured.is_wind_only() {
        return Err(PrepareError::WindOnly);
    }
    let mean_eval = MeanEval::new(mean, params.geoid_undulation_m)?;
    let (mean_min_m, mean_max_m) = mean_eval.range_m();

    let levels = &measured.levels;
    let kind = measured.height_kind;
    let b = params.blend_fraction;
    let n_g = params.geoid_undulation_m;
    let heights_m: Vec<f64> = levels
        .iter()
        .map(|l| ellipsoidal_height_m(kind, l.height_m, n_g))
        .collect();
    let too_few = || {
        PrepareError::Measured(MeasuredError::TooFewCompleteLevels {
            found: 0,
            required: MIN_COMPLETE_LEVELS,
        })
    };
    let i_0 = levels
        .iter()
        .position(|l| l.is_complete())
        .ok_or_else(too_few)?;
    let i_top = levels
        .iter()
        .rposition(|l| l.is_complete())
        .ok_or_else(too_few)?;
    let (h_0_m, h_top_m) = (heights_m[i_0], heights_m[i_top]);

    // Design wind at the measured levels (h_0 ..= h_top).
    let mut measured_wind = Vec::new();
    for i in i_0..=i_top {
        let (Some(n), Some(e)) = (levels[i].wind_north_m_s, levels[i].wind_east_m_s) else {
            continue;
        };
        let w = if b > 0.0 {
            let m = mean_eval.at(heights_m[i], "the wind blend at a measured level (b > 0)")?;
            (
                (1.0 - b) * n + b * m.wind_north_m_s,
                (1.0 - b) * e + b * m.wind_east_m_s,
            )
        } else {
            (n, e)
        };
        measured_wind.push((heights_m[i], w));
    }
    let wind_0 = measured_wind.first().map(|r| r.1).ok_or_else(too_few)?;
    let wind_top = measured_wind.last().map(|r| r.1).ok_or_else(too_few)?;

    // Measured air (h_0 ..= h_top): levels with pressure; T by ln p
    // interpolation where missing.
    let thermo: Vec<usize> = (i_0..=i_top)
        .filter(|&i| levels[i].has_thermodynamics())
        .collect();
    let mut measured_air = Vec::new();
    let mut interpolated = 0usize;
    let mut measured_density = 0usize;
    let mut below = 0usize; // index into `thermo` of the last level with both, at or below i
    for i in i_0..=i_top {
        let l = &levels[i];
        let Some(p) = l.pressure_pa else { continue };
        while below + 1 < thermo.len() && thermo[below + 1] <= i {
            below += 1;
        }
        let t = match l.temperature_k {
            Some(t) => t,
            None => {
                // i_0 and i_top have both, so neighbours exist on each side.
                let (Some(&a), Some(&c)) = (thermo.get(below), thermo.get(below + 1)) else {
                    continue;
                };
                interpolated += 1;
                interpolate_temperature_k(
                    &levels[a],
                    heights_m[a],
                    &levels[c],
                    heights_m[c],
                    p,
                    heights_m[i],
                )
            }
        };
        let rho = match l.density_kg_m3 {
            Some(rho) => {
                measured_density += 1;
                rho
            }
            None => p / (R_AIR_J_KG_K * t),
        };
        measured_air.push((heights_m[i], p, rho, t));
    }
    let (p_0, t_0) = (levels[i_0].pressure_pa, levels[i_0].temperature_k);
    let (p_top, t_top) = (levels[i_top].pressure_pa, levels[i_top].temperature_k);
    let (Some(p_0), Some(t_0), Some(p_top), Some(t_top)) = (p_0, t_0, p_top, t_top) else {
        return Err(too_few());
    };

    let mut rows = Rows::default();

    // One point below h_0 when the mean starts lower.
    let below_point_m = (mean_min_m < h_0_m).then_some(mean_min_m);
    if let Some(h_m) = below_point_m {
        let purpose = "the point below h_0";
        let at_0 = mean_eval.at(h_0_m, purpose)?;
        let at_m = mean_eval.at(h_m, purpose)?;
        let t = at_m.temperature_k + (t_0 - at_0.temperature_k);
        let p = at_m.pressure_pa * p_0 / at_0.pressure_pa;
        rows.wind(h_m, wind_0);
        rows.air(h_m, p, p / (R_AIR_J_KG_K * t), t);
    }

    for &(h, w) in &measured_wind {
        rows.wind(h, w);
    }
    for &(h, p, rho, t) in &measured_air {
        rows.air(h, p, rho, t);
    }

    // Above h_top.
    let grid_top_m = mean_max_m.min(GRID_TOP_M);
    let (grid, spacing_m) = grid_above_top_m(h_top_m, grid_top_m);
    if h_top_m < GRID_TOP_M {
        let joint = Joint {
            h_top_m,
            band_m: params.blend_band_m,
            wind_m_s: wind_top,
            temperature_k: t_top,
            pressure_pa: p_top,
            mean: mean_eval.at(h_top_m, "the joint at h_top")?,
        };
        for &h in &grid {
            let m = mean_eval.at(h, "the grid above h_top")?;
            let (w, p, t) = above_top(&joint, h, &m);
            rows.wind(h, w);
            rows.air(h, p, p / (R_AIR_J_KG_K * t), t);
        }
    }

    // A large temperature offset at h_top can drive the blended T through
    // zero; name the temperature (rho = p / (R T) would fail first).
    if let Some(i) = rows
        .temperature_k
        .iter()
        .position(|&t| !(t.is_finite() && t > 0.0))
    {
        return Err(PrepareError::Output(CaseError::invalid(
            format!("environment.atmosphere.temperature_k[{i}]"),
            format!(
                "must be positive (got {} K at {} m, from the mean's temperature and the offset at h_0 or h_top)",
                rows.temperature_k[i], rows.air_altitude_m[i]
            ),
        )));
    }
    // docs/MODEL.md §4's table rules, checked exactly as the engine will.
    Atmosphere::new(
        "environment.atmosphere",
        &rows.air_altitude_m,
        &rows.pressure_pa,
        &rows.density_kg_m3,
        &rows.temperature_k,
    )?;
    Wind::new(
        "environment.wind",
        &rows.wind_altitude_m,
        &rows.north_m_s,
        &rows.east_m_s,
        0.0,
    )?;

    let in_range = i_top - i_0 + 1;
    let provenance = json!({
        "rule": "docs/MODEL.md §11",
        "measured": measured.provenance,
        "height_kind": kind.name(),
        "height_conversion": kind.conversion(),
        "geoid_undulation_m": n_g,
        "wind_blend_fraction": b,
        "wind_blend_band_m": params.blend_band_m,
        "mean": mean.name(),
        "mean_altitude_range_m": [mean_min_m, mean_max_m],
        "h_0_m": h_0_m,
        "h_top_m": h_top_m,
        "below_h_0_point_m": below_point_m,
        "grid_above_h_top": {
            "spacing_m": spacing_m,
            "points": grid.len(),
            "top_m": grid.last().copied(),
        },
        "levels": {
            "measured": levels.len(),
            "dropped_below_h_0": i_0,
            "dropped_above_h_top": levels.len() - 1 - i_top,
            "in_range": in_range,
            "wind_used": measured_wind.len(),
            "atmosphere_used": measured_air.len(),
            "atmosphere_dropped_no_pressure": in_range - measured_air.len(),
            "temperature_interpolated_in_ln_p": interpolated,
            "density_measured": measured_density,
        },
    });
    Ok(EnvironmentCase {
        pmbt_f,
        atmosphere: AtmosphereCase {
            altitude_m: rows.air_altitude_m,
            pressure_pa: rows.pressure_pa,
            density_kg_m3: rows.density_kg_m3,
            temperature_k: rows.temperature_k,
        },
        wind: WindCase {
            altitude_m: rows.wind_altitude_m,
            north_m_s: rows.north_m_s,
            east_m_s: rows.east_m_s,
        },
        provenance: Some(provenance),
    })
}

/// T at pressure `p` between levels `a` (below) and `c` (above) that both
/// have p and T, linear in ln p; linear in height if their pressures are
/// equal (so is `p`, pressure never increasing with height).
fn interpolate_temperature_k(
    a: &super::measured::MeasuredLevel,
    h_a_m: f64,
    c: &super::measured::MeasuredLevel,
    h_c_m: f64,
    p: f64,
    h_m: f64,
) -> f64 {
    let (p_a, t_a) = (
        a.pressure_pa.unwrap_or(p),
        a.temperature_k.unwrap_or_default(),
    );
    let (p_c, t_c) = (
        c.pressure_pa.unwrap_or(p),
        c.temperature_k.unwrap_or_default(),
    );
    let w = if p_a > p_c {
        (p_a / p).ln() / (p_a / p_c).ln()
    } else {
        (h_m - h_a_m) / (h_c_m - h_a_m)
    };
    t_a + w * (t_c - t_a)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::environment::measured::{HeightKind, MeasuredLevel};
    use crate::environment::sounding::parse_sounding_text;
    use approx::{assert_abs_diff_eq, assert_relative_eq};
    use rstest::rstest;

    /// A linear mean from -100 m to 120 km: wind_n = 1 + h/1000,
    /// wind_e = -2 + h/2000, p = 101000 - 0.8 h, T = 300 - 0.002 h. Linear,
    /// so interpolating it is exact up to round-off, and each expected value
    /// below is this formula, independent of the code's tables.
    fn mean_n(h: f64) -> f64 {
        1.0 + h / 1000.0
    }
    fn mean_e(h: f64) -> f64 {
        -2.0 + h / 2000.0
    }
    fn mean_p(h: f64) -> f64 {
        101_000.0 - 0.8 * h
    }
    fn mean_t(h: f64) -> f64 {
        300.0 - 0.002 * h
    }
    fn linear_mean() -> MeanSource {
        let hs = [-100.0, 120_000.0];
        MeanSource::Profile(MonthlyMeanCase {
            altitude_m: hs.to_vec(),
            wind_north_m_s: hs.iter().map(|&h| mean_n(h)).collect(),
            wind_east_m_s: hs.iter().map(|&h| mean_e(h)).collect(),
            pressure_pa: hs.iter().map(|&h| mean_p(h)).collect(),
            temperature_k: hs.iter().map(|&h| mean_t(h)).collect(),
        })
    }

    fn level(h: f64, p: f64, t: f64, n: f64, e: f64) -> MeasuredLevel {
        MeasuredLevel {
            height_m: h,
            pressure_pa: Some(p),
            temperature_k: Some(t),
            density_kg_m3: None,
            wind_north_m_s: Some(n),
            wind_east_m_s: Some(e),
        }
    }

    /// Ellipsoidal levels at 1000, 2000 (no T), 10000 and 30000 m.
    fn synthetic() -> MeasuredProfile {
        let mut no_t = level(2000.0, 80_000.0, 0.0, 4.0, -3.0);
        no_t.temperature_k = None;
        MeasuredProfile {
            height_kind: HeightKind::Ellipsoidal,
            levels: vec![
                level(1000.0, 90_000.0, 290.0, 5.0, 7.0),
                no_t,
                level(10_000.0, 26_000.0, 225.0, 20.0, 30.0),
                level(30_000.0, 1_200.0, 230.0, -6.0, 12.0),
            ],
            provenance: json!({"test": "synthetic"}),
            origin: vec![],
        }
    }

    /// Preparation with no geoid offset, blend fraction `b` and band `band_m`.
    pub(in crate::environment) fn params(b: f64, band_m: f64) -> PrepareParams {
        PrepareParams {
            geoid_undulation_m: 0.0,
            blend_fraction: b,
            blend_band_m: band_m,
        }
    }

    /// The prepared wind (north, east) on the row at height `h`.
    pub(in crate::environment) fn wind_at(env: &EnvironmentCase, h: f64) -> (f64, f64) {
        let i = env
            .wind
            .altitude_m
            .iter()
            .position(|&x| (x - h).abs() < 1e-9)
            .unwrap_or_else(|| panic!("no row at {h}"));
        (env.wind.north_m_s[i], env.wind.east_m_s[i])
    }

    fn air_at(env: &EnvironmentCase, h: f64) -> (f64, f64, f64) {
        let a = &env.atmosphere;
        let i = a
            .altitude_m
            .iter()
            .position(|&x| (x - h).abs() < 1e-9)
            .unwrap();
        (a.pressure_pa[i], a.density_kg_m3[i], a.temperature_k[i])
    }

    #[test]
    fn b0_reproduces_the_measured_winds() {
        let p = synthetic();
        let env = prepare_environment(&p, &linear_mean(), &params(0.0, 3000.0), 70.0).unwrap();
        for l in &p.levels {
            // b = 0: (1 - 0) w + 0 = w, bit for bit.
            let (n, e) = wind_at(&env, l.height_m);
            assert_abs_diff_eq!(n, l.wind_north_m_s.unwrap(), epsilon = 0.0);
            assert_abs_diff_eq!(e, l.wind_east_m_s.unwrap(), epsilon = 0.0);
        }
        assert_abs_diff_eq!(env.pmbt_f, 70.0, epsilon = 0.0);
    }

    #[rstest]
    #[case(1.0)]
    #[case(0.25)]
    fn the_blend_below_h_top(#[case] b: f64) {
        let p = synthetic();
        let env = prepare_environment(&p, &linear_mean(), &params(b, 3000.0), 70.0).unwrap();
        for l in &p.levels {
            let h = l.height_m;
            let (n, e) = wind_at(&env, h);
            // (1 - b) w + b w_mean with the linear mean; interpolation of the
            // mean costs a few ulps of values up to ~100 m/s, so 1e-12 m/s.
            assert_abs_diff_eq!(
                n,
                (1.0 - b) * l.wind_north_m_s.unwrap() + b * mean_n(h),
                epsilon = 1e-12
            );
            assert_abs_diff_eq!(
                e,
                (1.0 - b) * l.wind_east_m_s.unwrap() + b * mean_e(h),
                epsilon = 1e-12
            );
        }
    }

    #[test]
    fn above_the_band_the_wind_and_air_are_the_mean() {
        // h_top = 30 km: d = 70000 / 280 = 250 m exactly, so the grid has
        // nodes at h_top + H/2 = 31.5 km and h_top + H = 33 km.
        let p = synthetic();
        let b = 0.5;
        let env = prepare_environment(&p, &linear_mean(), &params(b, 3000.0), 70.0).unwrap();
        let top = p.levels[3];
        let w_top = (
            (1.0 - b) * top.wind_north_m_s.unwrap() + b * mean_n(30_000.0),
            (1.0 - b) * top.wind_east_m_s.unwrap() + b * mean_e(30_000.0),
        );
        // Halfway through the band: the mean of the two. 1e-12 m/s as above.
        let (n, e) = wind_at(&env, 31_500.0);
        assert_abs_diff_eq!(n, 0.5 * w_top.0 + 0.5 * mean_n(31_500.0), epsilon = 1e-12);
        assert_abs_diff_eq!(e, 0.5 * w_top.1 + 0.5 * mean_e(31_500.0), epsilon = 1e-12);
        // At and above h_top + H: s = 1, so the mean itself; 1e-12 relative
        // covers the mean table's interpolation round-off.
        for h in [33_000.0, 40_000.0, 99_750.0, 100_000.0] {
            let (n, e) = wind_at(&env, h);
            assert_relative_eq!(n, mean_n(h), max_relative = 1e-12);
            assert_relative_eq!(e, mean_e(h), max_relative = 1e-12);
            let (pr, rho, t) = air_at(&env, h);
            assert_relative_eq!(pr, mean_p(h), max_relative = 1e-12);
            assert_relative_eq!(t, mean_t(h), max_relative = 1e-12);
            assert_relative_eq!(
                rho,
                mean_p(h) / (287.052_87 * mean_t(h)),
                max_relative = 1e-12
            );
        }
        // Halfway: T offset halved, p ratio to the power 1/2.
        let (pr, _, t) = air_at(&env, 31_500.0);
        let (dt, ratio) = (230.0 - mean_t(30_000.0), 1_200.0 / mean_p(30_000.0));
        assert_relative_eq!(t, mean_t(31_500.0) + 0.5 * dt, max_relative = 1e-12);
        assert_relative_eq!(pr, mean_p(31_500.0) * ratio.sqrt(), max_relative = 1e-12);
    }

    #[test]
    fn the_atmosphere_is_continuous_at_h_top() {
        let mean = MeanPoint {
            wind_north_m_s: 3.0,
            wind_east_m_s: -4.0,
            pressure_pa: 1_500.0,
            temperature_k: 226.0,
        };
        let joint = Joint {
            h_top_m: 30_000.0,
            band_m: 3000.0,
            wind_m_s: (-6.0, 12.0),
            temperature_k: 230.0,
            pressure_pa: 1_200.0,
            mean,
        };
        // s = 0 at h_top: the measured joint (1e-12 relative: one rounding
        // in T_mean + (T - T_mean), none in p * 1^1... ratio^1).
        let (w, p, t) = above_top(&joint, 30_000.0, &mean);
        assert_relative_eq!(t, 230.0, max_relative = 1e-12);
        assert_relative_eq!(p, 1_200.0, max_relative = 1e-12);
        assert_relative_eq!(w.0, -6.0, max_relative = 1e-12);
        assert_relative_eq!(w.1, 12.0, max_relative = 1e-12);
        // Just above, still within 1e-6 (the profile is continuous).
        let (_, p, t) = above_top(&joint, 30_000.001, &mean);
        assert_relative_eq!(t, 230.0, max_relative = 1e-6);
        assert_relative_eq!(p, 1_200.0, max_relative = 1e-6);
        // At h_top + H: the mean.
        let (w, p, t) = above_top(&joint, 33_000.0, &mean);
        assert_relative_eq!(t, 226.0, max_relative = 1e-12);
        assert_relative_eq!(p, 1_500.0, max_relative = 1e-12);
        assert_relative_eq!(w.0, 3.0, max_relative = 1e-12);
        // H = 0: the mean at once above h_top.
        let sharp = Joint {
            band_m: 0.0,
            ..joint
        };
        let (_, p, t) = above_top(&sharp, 30_000.001, &mean);
        assert_relative_eq!(t, 226.0, max_relative = 1e-12);
        assert_relative_eq!(p, 1_500.0, max_relative = 1e-12);
    }

    #[rstest]
    // h_top = 30 km: 70000 / 250 = 280 nodes exactly 250 m apart.
    #[case(30_000.0, 280, 250.0)]
    // h_top = 31 835.3 m: ceil(68164.7 / 250) = ceil(272.6588) = 273 nodes,
    // 68164.7 / 273 = 249.687546... m apart.
    #[case(31_835.3, 273, 68_164.7 / 273.0)]
    // Less than one step short of 100 km: one node, at 100 km.
    #[case(99_900.0, 1, 100.0)]
    fn the_grid_above_h_top(#[case] h_top: f64, #[case] count: usize, #[case] spacing: f64) {
        let (grid, d) = grid_above_top_m(h_top, 1e6);
        assert_eq!(grid.len(), count);
        // The spacing is one division; the nodes one multiply-add each, so
        // 1e-9 m covers their round-off.
        assert_abs_diff_eq!(d, spacing, epsilon = 1e-9);
        assert_abs_diff_eq!(grid[grid.len() - 1], 100_000.0, epsilon = 0.0);
        let mut prev = h_top;
        for &h in &grid {
            assert_abs_diff_eq!(h - prev, spacing, epsilon = 1e-9);
            prev = h;
        }
    }

    #[test]
    fn the_grid_stops_at_a_lower_mean_top() {
        let (grid, d) = grid_above_top_m(30_000.0, 50_100.0);
        assert_abs_diff_eq!(d, 250.0, epsilon = 0.0);
        // Nodes 30250 ..= 50000 (80 of them), then the top itself.
        assert_eq!(grid.len(), 81);
        assert_abs_diff_eq!(grid[79], 50_000.0, epsilon = 1e-9);
        assert_abs_diff_eq!(grid[80], 50_100.0, epsilon = 0.0);
        assert!(grid_above_top_m(30_000.0, 30_000.0).0.is_empty());
        assert!(grid_above_top_m(100_000.0, 1e6).0.is_empty());
    }

    #[test]
    fn the_point_below_h_0() {
        let p = synthetic();
        let b = 0.5;
        let env = prepare_environment(&p, &linear_mean(), &params(b, 3000.0), 70.0).unwrap();
        // The mean starts at -100 m, below h_0 = 1000 m.
        assert_abs_diff_eq!(env.atmosphere.altitude_m[0], -100.0, epsilon = 0.0);
        assert_abs_diff_eq!(env.wind.altitude_m[0], -100.0, epsilon = 0.0);
        // T = T_mean(-100) + (290 - T_mean(1000)) = 300.2 + (290 - 298)
        //   = 292.2 K; p = p_mean(-100) * 90000 / p_mean(1000)
        //   = 101080 * 90000 / 100200 = 90790.41916... Pa.
        let (pr, rho, t) = air_at(&env, -100.0);
        assert_relative_eq!(t, 292.2, max_relative = 1e-12);
        assert_relative_eq!(pr, 101_080.0 * 90_000.0 / 100_200.0, max_relative = 1e-12);
        assert_relative_eq!(rho, pr / (287.052_87 * t), max_relative = 1e-12);
        // Wind: the design wind at h_0, (1 - b) w + b w_mean(1000).
        let (n, e) = wind_at(&env, -100.0);
        assert_abs_diff_eq!(n, 0.5 * 5.0 + 0.5 * mean_n(1000.0), epsilon = 1e-12);
        assert_abs_diff_eq!(e, 0.5 * 7.0 + 0.5 * mean_e(1000.0), epsilon = 1e-12);
    }

    #[test]
    fn a_missing_temperature_is_interpolated_in_ln_p() {
        let env =
            prepare_environment(&synthetic(), &linear_mean(), &params(0.0, 3000.0), 70.0).unwrap();
        // Level at 2000 m, 80000 Pa, between (90000 Pa, 290 K) and
        // (26000 Pa, 225 K): w = ln(90000/80000) / ln(90000/26000)
        // = 0.117783 / 1.241713 = 0.0948553..., T = 290 - 65 w = 283.834407 K.
        let w = (90_000.0_f64 / 80_000.0).ln() / (90_000.0_f64 / 26_000.0).ln();
        let (pr, rho, t) = air_at(&env, 2000.0);
        assert_abs_diff_eq!(t, 283.834_41, epsilon = 1e-5);
        assert_relative_eq!(t, 290.0 - 65.0 * w, max_relative = 1e-12);
        assert_abs_diff_eq!(pr, 80_000.0, epsilon = 0.0);
        assert_relative_eq!(rho, 80_000.0 / (287.052_87 * t), max_relative = 1e-12);
    }

    #[test]
    fn a_measured_density_is_used_as_given() {
        let mut p = synthetic();
        p.levels[2].density_kg_m3 = Some(0.4);
        let env = prepare_environment(&p, &linear_mean(), &params(0.0, 3000.0), 70.0).unwrap();
        assert_abs_diff_eq!(air_at(&env, 10_000.0).1, 0.4, epsilon = 0.0);
        assert_eq!(
            env.provenance.as_ref().unwrap()["levels"]["density_measured"],
            1
        );
    }

    #[test]
    fn levels_outside_h_0_h_top_are_dropped() {
        let mut p = synthetic();
        // Below: pressure and height only; above: no wind.
        p.levels.insert(
            0,
            MeasuredLevel {
                height_m: 500.0,
                pressure_pa: Some(95_000.0),
                ..MeasuredLevel::default()
            },
        );
        let mut top = level(31_200.0, 1_000.0, 231.0, 0.0, 0.0);
        top.wind_north_m_s = None;
        top.wind_east_m_s = None;
        p.levels.push(top);
        let env = prepare_environment(&p, &linear_mean(), &params(0.0, 3000.0), 70.0).unwrap();
        let prov = env.provenance.unwrap();
        assert_eq!(prov["h_0_m"], 1000.0);
        assert_eq!(prov["h_top_m"], 30_000.0);
        assert_eq!(prov["levels"]["dropped_below_h_0"], 1);
        assert_eq!(prov["levels"]["dropped_above_h_top"], 1);
        assert_eq!(prov["levels"]["wind_used"], 4);
        assert_eq!(prov["levels"]["atmosphere_used"], 4);
        assert_eq!(prov["levels"]["temperature_interpolated_in_ln_p"], 1);
        assert_eq!(prov["measured"]["test"], "synthetic");
        assert!(!env.atmosphere.altitude_m.contains(&500.0));
        // 31.2 km is off the 250 m grid above 30 km, so only the dropped
        // level could have put it there.
        assert!(!env.atmosphere.altitude_m.contains(&31_200.0));
    }

    #[test]
    fn geopotential_heights_are_converted_and_offset() {
        let mut p = synthetic();
        p.height_kind = HeightKind::Geopotential;
        let mut pr = params(0.0, 3000.0);
        pr.geoid_undulation_m = -28.0;
        let env = prepare_environment(&p, &linear_mean(), &pr, 70.0).unwrap();
        // 10000 m geopotential: 6356766 * 10000 / 6346766 = 10015.756056 m,
        // minus 28 m. 1e-6 m: three roundings of values near 1e4.
        let z = 6_356_766.0 * 10_000.0 / (6_356_766.0 - 10_000.0);
        assert!(env
            .wind
            .altitude_m
            .iter()
            .any(|&h| (h - (z - 28.0)).abs() < 1e-6));
        assert_abs_diff_eq!(z, 10_015.756_06, epsilon = 1e-5);
        let prov = env.provenance.unwrap();
        assert_eq!(prov["height_kind"], "geopotential");
        assert_eq!(prov["geoid_undulation_m"], -28.0);
    }

    #[test]
    fn boise_on_ussa76_calm() {
        let boise = include_str!("../../../data/soundings/wyoming_BOI_72681_2010120912Z.txt");
        let p = parse_sounding_text(boise).unwrap();
        let pr = PrepareParams {
            geoid_undulation_m: -17.0,
            ..PrepareParams::default()
        };
        let env = prepare_environment(&p, &MeanSource::Ussa76Calm, &pr, 55.0).unwrap();
        // The below-h_0 point at USSA-76's -5 km above mean sea level,
        // h = -5 km + N_g = -5017 m, then h_0 = 874 m geopotential (line 9)
        // = 874.12 m geometric, - 17 m.
        assert_abs_diff_eq!(env.atmosphere.altitude_m[0], -5_017.0, epsilon = 0.0);
        let h_0 = 6_356_766.0 * 874.0 / (6_356_766.0 - 874.0) - 17.0;
        assert_abs_diff_eq!(env.atmosphere.altitude_m[1], h_0, epsilon = 1e-6);
        assert_abs_diff_eq!(env.wind.altitude_m[1], h_0, epsilon = 1e-6);
        // Top: 100 km, calm (USSA-76 mean wind is zero above the band).
        let last = env.wind.altitude_m.len() - 1;
        assert_abs_diff_eq!(env.wind.altitude_m[last], 100_000.0, epsilon = 0.0);
        assert_abs_diff_eq!(env.wind.north_m_s[last], 0.0, epsilon = 0.0);
        let prov = env.provenance.as_ref().unwrap();
        assert_eq!(prov["mean"], "ussa76_calm");
        // 130 levels (lines 7-8, below the surface with heights only, are
        // dropped by the reader), 1 above h_top (line 140).
        assert_eq!(prov["levels"]["dropped_below_h_0"], 0);
        assert_eq!(prov["levels"]["dropped_above_h_top"], 1);
        assert_eq!(prov["levels"]["wind_used"], 129);
        assert_eq!(prov["measured"]["station"]["identifier"], "BOI");
        // The engine's own table checks accept it.
        Atmosphere::new(
            "a",
            &env.atmosphere.altitude_m,
            &env.atmosphere.pressure_pa,
            &env.atmosphere.density_kg_m3,
            &env.atmosphere.temperature_k,
        )
        .unwrap();
    }

    #[test]
    fn tampa_on_the_may_cape_mean() {
        let tampa = include_str!("../../../data/soundings/iem_raob_KTBW_1999050400Z.txt");
        let p = parse_sounding_text(tampa).unwrap();
        let n_g = -28.0;
        let mm = crate::data::rra::cape_canaveral_monthly_mean(5, n_g).unwrap();
        let pr = PrepareParams {
            geoid_undulation_m: n_g,
            ..PrepareParams::default()
        };
        let env = prepare_environment(&p, &MeanSource::Profile(mm), &pr, 80.0).unwrap();
        let prov = env.provenance.as_ref().unwrap();
        // 176 levels; h_0 is line 4, h_top line 176; line 179 is dropped.
        assert_eq!(prov["levels"]["dropped_below_h_0"], 0);
        assert_eq!(prov["levels"]["dropped_above_h_top"], 3);
        assert_eq!(prov["levels"]["in_range"], 173);
        // Every in-range level has pressure; 95 of them lack T (97 NaN TEMP
        // rows minus lines 177-178 above h_top).
        assert_eq!(prov["levels"]["atmosphere_used"], 173);
        assert_eq!(prov["levels"]["temperature_interpolated_in_ln_p"], 95);
        // Line 6 (981.3 hPa, no T) between line 5 (1000.0 hPa, 22.3 C) and
        // line 7 (975.2 hPa, 20.3 C): w = ln(1000/981.3)/ln(1000/975.2)
        // = 0.0188771 / 0.0251127 = 0.751694, T = 22.3 - 2 w = 20.796613 C.
        let h = 6_356_766.0 * 286.0 / (6_356_766.0 - 286.0) + n_g;
        let (pres, _, t) = air_at(&env, h);
        assert_abs_diff_eq!(pres, 98_130.0, epsilon = 1e-9);
        assert_abs_diff_eq!(t, 273.15 + 20.796_61, epsilon = 1e-5);
        // The grid reaches 100 km (the RRA mean goes at least that high).
        assert_abs_diff_eq!(
            *env.atmosphere.altitude_m.last().unwrap(),
            100_000.0,
            epsilon = 0.0
        );
    }

    #[rstest]
    #[case::blend_negative(params(-0.1, 3000.0), "mission.wind_blend_fraction")]
    #[case::blend_nan(params(f64::NAN, 3000.0), "mission.wind_blend_fraction")]
    #[case::band_negative(params(0.0, -1.0), "mission.wind_blend_band_m")]
    #[case::geoid_huge(PrepareParams { geoid_undulation_m: 500.0, ..params(0.0, 3000.0) }, "mission.geoid_undulation_m")]
    fn bad_params_are_named(#[case] pr: PrepareParams, #[case] field: &str) {
        let e = prepare_environment(&synthetic(), &linear_mean(), &pr, 70.0).unwrap_err();
        assert!(
            matches!(&e, PrepareError::Param { field: f, .. } if *f == field),
            "{e}"
        );
    }

    #[test]
    fn other_refusals() {
        let p = synthetic();
        let e =
            prepare_environment(&p, &linear_mean(), &params(0.0, 3000.0), f64::NAN).unwrap_err();
        assert!(e.to_string().starts_with("pmbt_f:"), "{e}");

        // An invalid measured profile.
        let mut bad = synthetic();
        bad.levels[1].height_m = 5.0;
        let e = prepare_environment(&bad, &linear_mean(), &params(0.0, 3000.0), 70.0).unwrap_err();
        assert!(e.to_string().contains("levels[1].height_m"), "{e}");

        // A mean starting above h_0 is fine with b = 0 but not with b > 0.
        let high = MeanSource::Profile(MonthlyMeanCase {
            altitude_m: vec![1500.0, 120_000.0],
            wind_north_m_s: vec![0.0, 0.0],
            wind_east_m_s: vec![0.0, 0.0],
            pressure_pa: vec![85_000.0, 1.0],
            temperature_k: vec![290.0, 200.0],
        });
        assert!(prepare_environment(&p, &high, &params(0.0, 3000.0), 70.0).is_ok());
        let e = prepare_environment(&p, &high, &params(0.5, 3000.0), 70.0).unwrap_err();
        assert!(
            matches!(&e, PrepareError::MeanCoverage { altitude_m, purpose, .. }
                if (*altitude_m - 1000.0).abs() < 1e-9 && purpose.contains("blend")),
            "{e}"
        );

        // A mean that stops below h_top cannot continue it.
        let low = MeanSource::Profile(MonthlyMeanCase {
            altitude_m: vec![0.0, 20_000.0],
            wind_north_m_s: vec![0.0, 0.0],
            wind_east_m_s: vec![0.0, 0.0],
            pressure_pa: vec![100_000.0, 5_000.0],
            temperature_k: vec![290.0, 220.0],
        });
        let e = prepare_environment(&p, &low, &params(0.0, 3000.0), 70.0).unwrap_err();
        assert!(
            matches!(&e, PrepareError::MeanCoverage { purpose, .. } if purpose.contains("h_top")),
            "{e}"
        );

        // An invalid mean.
        let broken = MeanSource::Profile(MonthlyMeanCase {
            altitude_m: vec![0.0, 0.0],
            wind_north_m_s: vec![0.0, 0.0],
            wind_east_m_s: vec![0.0, 0.0],
            pressure_pa: vec![1.0, 1.0],
            temperature_k: vec![1.0, 1.0],
        });
        let e = prepare_environment(&p, &broken, &params(0.0, 3000.0), 70.0).unwrap_err();
        assert!(e.to_string().contains("monthly_mean.altitude_m[1]"), "{e}");

        // A temperature offset that drives the blended T below zero above
        // h_top: the prepared table is refused, naming the column.
        let cold = MeanSource::Profile(MonthlyMeanCase {
            altitude_m: vec![0.0, 30_000.0, 31_000.0, 120_000.0],
            wind_north_m_s: vec![0.0; 4],
            wind_east_m_s: vec![0.0; 4],
            pressure_pa: vec![100_000.0, 1_000.0, 900.0, 1.0],
            temperature_k: vec![300.0, 400.0, 20.0, 20.0],
        });
        let e = prepare_environment(&p, &cold, &params(0.0, 3000.0), 70.0).unwrap_err();
        assert!(
            matches!(&e, PrepareError::Output(c) if c.field().starts_with("environment.atmosphere.temperature_k")),
            "{e}"
        );
    }

    #[test]
    fn the_mean_source_evaluates() {
        let m = linear_mean().at(5000.0, -28.0).unwrap();
        // Linear mean: exact up to interpolation round-off (its axis is h
        // already, so N_g does not move it).
        assert_relative_eq!(m.pressure_pa, mean_p(5000.0), max_relative = 1e-12);
        assert_relative_eq!(m.wind_north_m_s, mean_n(5000.0), max_relative = 1e-12);
        assert!(matches!(
            linear_mean().at(-200.0, 0.0),
            Err(PrepareError::MeanCoverage { .. })
        ));
        let u = MeanSource::Ussa76Calm.at(11_000.0, 0.0).unwrap();
        // USSA-76 at 11 km geometric (10 981 m'): 22 700 Pa, 216.77 K
        // (the standard's table: 22 700 Pa, 216.774 K); 1e-3 relative.
        assert_relative_eq!(u.pressure_pa, 22_700.0, max_relative = 1e-3);
        assert_relative_eq!(u.temperature_k, 216.774, max_relative = 1e-3);
        assert_abs_diff_eq!(u.wind_north_m_s, 0.0, epsilon = 0.0);
        // At the Cape (N_g = -28 m) h = 10 972 m is z = 11 000 m above mean
        // sea level: the same point of the standard, to round-off.
        let cape = MeanSource::Ussa76Calm.at(10_972.0, -28.0).unwrap();
        assert_relative_eq!(cape.pressure_pa, u.pressure_pa, max_relative = 1e-12);
        assert_relative_eq!(cape.temperature_k, u.temperature_k, max_relative = 1e-12);
        assert_eq!(
            MeanSource::Ussa76Calm.altitude_range_m(0.0),
            Ok((-5_000.0, 1_000_000.0))
        );
        assert_eq!(
            MeanSource::Ussa76Calm.altitude_range_m(-28.0),
            Ok((-5_028.0, 999_972.0))
        );
        assert!(matches!(
            MeanSource::Ussa76Calm.at(2e6, 0.0),
            Err(PrepareError::MeanCoverage { .. })
        ));
    }
}
