//! The measured profile of one balloon release (docs/MODEL.md §11), its
//! validation rules, and §11's conversions: heights (geopotential ->
//! geometric -> ellipsoidal), units (hPa, deg C, knots) and wind direction
//! to components.
//!
//! A [`MeasuredProfile`] is what every parser in this module's siblings
//! produces and what [`super::prepare_environment`] consumes. Its heights
//! are as measured (their kind is named by [`HeightKind`]); pressure,
//! temperature, density and wind are SI, winds as north/east components of
//! the direction the air moves toward. A level may lack any quantity but its
//! height; [`MeasuredProfile::validate`] checks the rules below, which are
//! exposed as constants:
//! - every given value finite; heights within [`MIN_LEVEL_HEIGHT_M`,
//!   `MAX_LEVEL_HEIGHT_M`] and strictly increasing (the first offending
//!   level is named);
//! - pressure, temperature and (if given) density > 0; pressure never
//!   increases with height (hydrostatics; equal pressures are allowed,
//!   because at a few hPa neighbouring levels round to the same 0.1 hPa);
//! - both wind components or neither, speed at most [`MAX_WIND_SPEED_M_S`];
//! - at least [`MIN_COMPLETE_LEVELS`] complete levels (height, pressure,
//!   temperature and both wind components); or, for a profile that gives
//!   winds only ([`MeasuredProfile::is_wind_only`]: no level has a
//!   pressure, temperature or density, as a Doppler radar wind profiler
//!   reports), at least [`MIN_WIND_ONLY_LEVELS`] levels with wind. Such a
//!   profile takes its atmosphere from a balloon's prepared environment
//!   ([`super::profiler`]).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::constants::{M_PER_FT, M_S_PER_KT};
use crate::data::ussa76::GEOPOTENTIAL_EARTH_RADIUS_M;

/// Largest accepted wind speed, m/s (MODEL.md is silent; 150 m/s is above
/// any jet-stream core ever measured, about 110 m/s, so a larger value is a
/// unit or transcription error).
pub const MAX_WIND_SPEED_M_S: f64 = 150.0;

/// Smallest accepted meteorological wind direction, deg (clockwise from
/// north, the direction the wind blows FROM).
pub const MIN_WIND_DIRECTION_DEG: f64 = 0.0;

/// Largest accepted meteorological wind direction, deg (360 is north, as
/// some reports print it).
pub const MAX_WIND_DIRECTION_DEG: f64 = 360.0;

/// Fewest complete levels (height, pressure, temperature and both wind
/// components) a profile must hold: two, so that the lowest and the highest
/// complete levels h_0 < h_top of docs/MODEL.md §11 exist.
pub const MIN_COMPLETE_LEVELS: usize = 2;

/// Fewest levels with wind a wind-only profile (a wind profiler's, with no
/// pressure, temperature or density anywhere) must hold: two, so that the
/// profiler's lowest and highest heights h_p0 < h_ptop exist.
pub const MIN_WIND_ONLY_LEVELS: usize = 2;

/// Lowest accepted level height, m (of any [`HeightKind`]): well below the
/// lowest land surface (about -430 m) plus any geoid undulation.
pub const MIN_LEVEL_HEIGHT_M: f64 = -1_000.0;

/// Highest accepted level height, m: balloons burst below 50 km and
/// rocketsondes stay below 100 km; the bound also keeps the geopotential
/// conversion far from its pole at H = R_p.
pub const MAX_LEVEL_HEIGHT_M: f64 = 100_000.0;

/// Pascals per hectopascal (exact).
pub const PA_PER_HPA: f64 = 100.0;

/// Kelvin at 0 deg C (exact): T(K) = T(deg C) + 273.15.
pub const KELVIN_AT_ZERO_CELSIUS_K: f64 = 273.15;

/// Relative slack on [`MAX_WIND_SPEED_M_S`] when checking components, so
/// that a speed of exactly the limit survives V cos(d), V sin(d) round-off.
const SPEED_SLACK_REL: f64 = 1e-12;

/// What a profile's heights are measured from (docs/MODEL.md §11).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeightKind {
    /// Geopotential metres above mean sea level (radiosondes; the default).
    #[default]
    Geopotential,
    /// Geometric metres above mean sea level (the geoid).
    Geometric,
    /// Metres above the WGS-84 ellipsoid (already docs/MODEL.md §3's h).
    Ellipsoidal,
}

impl HeightKind {
    /// The snake_case name used in JSON and provenance.
    pub fn name(self) -> &'static str {
        match self {
            HeightKind::Geopotential => "geopotential",
            HeightKind::Geometric => "geometric",
            HeightKind::Ellipsoidal => "ellipsoidal",
        }
    }

    /// The conversion to ellipsoidal height h, in words (for provenance).
    pub fn conversion(self) -> &'static str {
        match self {
            HeightKind::Geopotential => {
                "geopotential H -> geometric z = R_p H / (R_p - H), R_p = 6356766 m; h = z + N_g (docs/MODEL.md §11)"
            }
            HeightKind::Geometric => "geometric z: h = z + N_g (docs/MODEL.md §11)",
            HeightKind::Ellipsoidal => "ellipsoidal: h as given (docs/MODEL.md §11)",
        }
    }
}

/// One measured level. Only the height is required; a missing quantity is
/// `None`. Winds are toward north and east.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredLevel {
    /// Height of the kind named by the profile's [`HeightKind`], m.
    pub height_m: f64,
    /// Pressure, Pa.
    pub pressure_pa: Option<f64>,
    /// Temperature, K.
    pub temperature_k: Option<f64>,
    /// Density, kg/m^3 (rarely measured; absent: rho = p / (R T)).
    pub density_kg_m3: Option<f64>,
    /// Wind toward north, m/s.
    pub wind_north_m_s: Option<f64>,
    /// Wind toward east, m/s.
    pub wind_east_m_s: Option<f64>,
}

impl MeasuredLevel {
    /// Both wind components are given.
    pub fn has_wind(&self) -> bool {
        self.wind_north_m_s.is_some() && self.wind_east_m_s.is_some()
    }

    /// Pressure and temperature are both given.
    pub fn has_thermodynamics(&self) -> bool {
        self.pressure_pa.is_some() && self.temperature_k.is_some()
    }

    /// Height, pressure, temperature and both wind components are given:
    /// the levels that may bound the profile (h_0 and h_top, docs/MODEL.md §11).
    pub fn is_complete(&self) -> bool {
        self.has_wind() && self.has_thermodynamics()
    }
}

/// A measured profile: one balloon release (docs/MODEL.md §11).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredProfile {
    /// What the heights are measured from.
    pub height_kind: HeightKind,
    /// The levels, lowest first.
    pub levels: Vec<MeasuredLevel>,
    /// Free-form record of where the data came from (format, station,
    /// time, source lines, ...); `null` when absent.
    #[serde(default)]
    pub provenance: serde_json::Value,
    /// How each level was given (index, source line, units), for messages
    /// in the user's terms; empty means levels\[i\] in SI units. Not part
    /// of the wire form.
    #[serde(skip)]
    pub origin: Vec<LevelOrigin>,
}

/// Unit a height was given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HeightUnit {
    /// Metres.
    #[default]
    M,
    /// International feet (0.3048 m).
    Ft,
    /// Kilometres.
    Km,
}

/// Unit a pressure was given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PressureUnit {
    /// Pascals.
    #[default]
    Pa,
    /// Hectopascals (= millibars).
    HPa,
}

/// Unit a temperature was given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TemperatureUnit {
    /// Kelvin.
    #[default]
    K,
    /// Degrees Celsius.
    C,
    /// Degrees Fahrenheit.
    F,
}

/// Unit a wind speed was given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SpeedUnit {
    /// Metres per second.
    #[default]
    MS,
    /// Knots (1852/3600 m/s).
    Kt,
}

/// The units one level's quantities were given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GivenUnits {
    /// Height.
    pub height: HeightUnit,
    /// Pressure.
    pub pressure: PressureUnit,
    /// Temperature.
    pub temperature: TemperatureUnit,
    /// Wind speed.
    pub speed: SpeedUnit,
}

/// Short decimal form of a value for messages: at most 6 significant
/// digits, trailing zeros dropped, exponent form outside [1e-4, 1e6).
pub fn short_number(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-4..1e6).contains(&a) {
        let s = format!("{v:.5e}");
        let (mant, exp) = s.split_once('e').unwrap_or((&s, "0"));
        let mant = if mant.contains('.') {
            mant.trim_end_matches('0').trim_end_matches('.')
        } else {
            mant
        };
        return format!("{mant}e{exp}");
    }
    let digits = (5 - a.log10().floor() as i32).clamp(0, 12) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

impl GivenUnits {
    /// A height (m, of the profile's kind) in the unit given.
    pub fn height(&self, height_m: f64) -> String {
        match self.height {
            HeightUnit::M => format!("{} m", short_number(height_m)),
            HeightUnit::Ft => format!("{} ft", short_number(height_m / M_PER_FT)),
            HeightUnit::Km => format!("{} km", short_number(height_m / 1000.0)),
        }
    }

    /// A height difference (m) in the unit given.
    pub fn length(&self, length_m: f64) -> String {
        self.height(length_m)
    }

    /// A pressure (Pa) in the unit given.
    pub fn pressure(&self, pressure_pa: f64) -> String {
        match self.pressure {
            PressureUnit::Pa => format!("{} Pa", short_number(pressure_pa)),
            PressureUnit::HPa => format!("{} hPa", short_number(pressure_pa / PA_PER_HPA)),
        }
    }

    /// A temperature (K) in the unit given.
    pub fn temperature(&self, temperature_k: f64) -> String {
        match self.temperature {
            TemperatureUnit::K => format!("{} K", short_number(temperature_k)),
            TemperatureUnit::C => format!(
                "{} °C",
                short_number(temperature_k - KELVIN_AT_ZERO_CELSIUS_K)
            ),
            TemperatureUnit::F => format!(
                "{} °F",
                short_number((temperature_k - KELVIN_AT_ZERO_CELSIUS_K) * 1.8 + 32.0)
            ),
        }
    }

    /// A temperature difference (K) in the unit given.
    pub fn temperature_difference(&self, delta_k: f64) -> String {
        match self.temperature {
            TemperatureUnit::K => format!("{} K", short_number(delta_k)),
            TemperatureUnit::C => format!("{} °C", short_number(delta_k)),
            TemperatureUnit::F => format!("{} °F", short_number(delta_k * 1.8)),
        }
    }

    /// A wind speed (m/s) in the unit given.
    pub fn speed(&self, speed_m_s: f64) -> String {
        match self.speed {
            SpeedUnit::MS => format!("{} m/s", short_number(speed_m_s)),
            SpeedUnit::Kt => format!("{} kt", short_number(speed_m_s / M_S_PER_KT)),
        }
    }
}

/// Where one level came from: its index as given (`levels[i]`, or the i-th
/// data row), its source line for text, the units of its quantities, and
/// the precision its pressure and height were printed with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LevelOrigin {
    /// 0-based index as given.
    pub index: usize,
    /// 1-based source line, for text layouts.
    pub line: Option<usize>,
    /// The units given.
    pub units: GivenUnits,
    /// Decimals the pressure was given with, in its unit
    /// ([`printed_decimals`]); `None` when unknown.
    pub pressure_decimals: Option<u8>,
    /// Decimals the height was given with, in its unit; `None` when unknown.
    pub height_decimals: Option<u8>,
}

/// Most decimals [`printed_decimals`] reports (a value printed with more is
/// a computed one, not a report's rounding).
pub const MAX_PRINTED_DECIMALS: u8 = 6;

/// The decimals of a value as given: those of its shortest decimal form
/// (the digits a file prints, trailing zeros carrying none: `1002.0` and
/// `1002` have 0, `819.9` has 1), at most [`MAX_PRINTED_DECIMALS`].
pub fn printed_decimals(value: f64) -> u8 {
    if !value.is_finite() {
        return 0;
    }
    let s = format!("{value}");
    let decimals = s.split_once('.').map_or(0, |(_, frac)| frac.len());
    u8::try_from(decimals)
        .unwrap_or(MAX_PRINTED_DECIMALS)
        .min(MAX_PRINTED_DECIMALS)
}

/// The origin of level `i`: `origin[i]`, or levels\[i\] in SI units.
pub(crate) fn origin_of(origin: &[LevelOrigin], i: usize) -> LevelOrigin {
    origin.get(i).copied().unwrap_or(LevelOrigin {
        index: i,
        ..LevelOrigin::default()
    })
}

impl MeasuredProfile {
    /// Number of complete levels ([`MeasuredLevel::is_complete`]).
    pub fn complete_level_count(&self) -> usize {
        self.levels.iter().filter(|l| l.is_complete()).count()
    }

    /// Number of levels with both wind components.
    pub fn wind_level_count(&self) -> usize {
        self.levels.iter().filter(|l| l.has_wind()).count()
    }

    /// The profile gives winds only: some level has a wind and none has a
    /// pressure, temperature or density (a Doppler radar wind profiler's
    /// report). It needs another source's atmosphere
    /// ([`super::profiler::prepare_profiler_environment`]).
    pub fn is_wind_only(&self) -> bool {
        levels_are_wind_only(&self.levels)
    }

    /// The first level (its index in `levels`; `origin` maps it to the
    /// index as given) with a pressure, temperature or density, and that
    /// field's name; `None` when no level has one.
    pub fn first_thermodynamic_level(&self) -> Option<(usize, &'static str)> {
        self.levels.iter().enumerate().find_map(|(i, l)| {
            let field = if l.pressure_pa.is_some() {
                "pressure_pa"
            } else if l.temperature_k.is_some() {
                "temperature_k"
            } else if l.density_kg_m3.is_some() {
                "density_kg_m3"
            } else {
                return None;
            };
            Some((i, field))
        })
    }
}

/// Some level has a wind and none a pressure, temperature or density.
fn levels_are_wind_only(levels: &[MeasuredLevel]) -> bool {
    levels.iter().any(MeasuredLevel::has_wind)
        && levels.iter().all(|l| {
            l.pressure_pa.is_none() && l.temperature_k.is_none() && l.density_kg_m3.is_none()
        })
}

/// Why a measured profile (or the text or JSON it came from) was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MeasuredError {
    /// The JSON could not be read into the levels shape.
    #[error("{}{message}", if path.is_empty() { String::new() } else { format!("{path}: ") })]
    Json {
        /// Path of the offending field (empty at the top level).
        path: String,
        /// The parser's description (missing or unknown field, wrong type).
        message: String,
    },
    /// A level broke a rule.
    #[error("{}: {rule}", level_location(*level, *line, field))]
    Level {
        /// 0-based index of the level (in the profile, or the data row).
        level: usize,
        /// 1-based line of the source text, for text layouts.
        line: Option<usize>,
        /// The field (JSON or [`MeasuredLevel`] name) or text column.
        field: String,
        /// The rule it broke, in words.
        rule: String,
    },
    /// A text layout's header, units or structure is not as expected.
    #[error("line {line}: {rule}")]
    Layout {
        /// 1-based line of the source text.
        line: usize,
        /// What is wrong.
        rule: String,
    },
    /// The text is none of the known sounding layouts.
    #[error("sounding text: {rule}")]
    UnknownLayout {
        /// What was looked for.
        rule: String,
    },
    /// A wind-only profile with too few levels with wind.
    #[error(
        "levels: {found} level(s) with wind in a profile that gives winds only (no pressure or \
         temperature at any level, as a wind profiler reports); at least {required} required"
    )]
    TooFewWindLevels {
        /// Levels with wind found.
        found: usize,
        /// [`MIN_WIND_ONLY_LEVELS`].
        required: usize,
    },
    /// Too few complete levels.
    #[error(
        "levels: {found} complete level(s) (height, pressure, temperature and both wind components); \
         at least {required} required"
    )]
    TooFewCompleteLevels {
        /// Complete levels found.
        found: usize,
        /// [`MIN_COMPLETE_LEVELS`].
        required: usize,
    },
}

fn level_location(level: usize, line: Option<usize>, field: &str) -> String {
    match line {
        Some(line) => format!("line {line} (levels[{level}]) {field}"),
        None => format!("levels[{level}].{field}"),
    }
}

impl MeasuredError {
    /// A level error.
    pub(crate) fn level(
        level: usize,
        line: Option<usize>,
        field: impl Into<String>,
        rule: impl Into<String>,
    ) -> Self {
        MeasuredError::Level {
            level,
            line,
            field: field.into(),
            rule: rule.into(),
        }
    }
}

/// Geometric height above mean sea level of a geopotential height,
/// z = R_p H / (R_p - H), R_p = 6 356 766 m (docs/MODEL.md §11). Meaningful for
/// H well below R_p; the profile rules keep |H| <= 100 km.
pub fn geopotential_to_geometric_m(geopotential_m: f64) -> f64 {
    GEOPOTENTIAL_EARTH_RADIUS_M * geopotential_m / (GEOPOTENTIAL_EARTH_RADIUS_M - geopotential_m)
}

/// Ellipsoidal height h of a measured height (docs/MODEL.md §11): geopotential H
/// becomes z = R_p H / (R_p - H) then h = z + N_g; geometric z gives
/// h = z + N_g; ellipsoidal heights are returned as given.
pub fn ellipsoidal_height_m(kind: HeightKind, height_m: f64, geoid_undulation_m: f64) -> f64 {
    match kind {
        HeightKind::Geopotential => geopotential_to_geometric_m(height_m) + geoid_undulation_m,
        HeightKind::Geometric => height_m + geoid_undulation_m,
        HeightKind::Ellipsoidal => height_m,
    }
}

/// Wind components (toward north, toward east), m/s, of a speed and a
/// meteorological direction (FROM, clockwise from north):
/// w_n = -V cos(dir), w_e = -V sin(dir) (docs/MODEL.md §11).
pub fn wind_components_m_s(speed_m_s: f64, direction_from_deg: f64) -> (f64, f64) {
    let (sin_d, cos_d) = direction_from_deg.to_radians().sin_cos();
    (-speed_m_s * cos_d, -speed_m_s * sin_d)
}

/// The speed rule, in words, or `None` if `speed_m_s` passes.
pub(crate) fn speed_rule(speed_m_s: f64) -> Option<String> {
    if !speed_m_s.is_finite() {
        Some(format!("must be finite (got {speed_m_s})"))
    } else if speed_m_s < 0.0 {
        Some(format!("wind speed must be >= 0 (got {speed_m_s} m/s)"))
    } else if speed_m_s > MAX_WIND_SPEED_M_S {
        Some(format!(
            "wind speed must be at most {MAX_WIND_SPEED_M_S} m/s (got {speed_m_s} m/s)"
        ))
    } else {
        None
    }
}

/// The direction rule, in words, or `None` if `direction_deg` passes.
pub(crate) fn direction_rule(direction_deg: f64) -> Option<String> {
    if !direction_deg.is_finite() {
        Some(format!("must be finite (got {direction_deg})"))
    } else if !(MIN_WIND_DIRECTION_DEG..=MAX_WIND_DIRECTION_DEG).contains(&direction_deg) {
        Some(format!(
            "wind direction must lie in [{MIN_WIND_DIRECTION_DEG}, {MAX_WIND_DIRECTION_DEG}] deg (got {direction_deg})"
        ))
    } else {
        None
    }
}

/// Check the profile rules; `origin[i]` (when given) names level i as the
/// user gave it (index, source line, units) in the messages.
pub(crate) fn validate_levels(
    levels: &[MeasuredLevel],
    origin: &[LevelOrigin],
) -> Result<(), MeasuredError> {
    let err = |i: usize, field: &str, rule: String| {
        let o = origin_of(origin, i);
        MeasuredError::level(o.index, o.line, field, rule)
    };
    let mut previous_pressure: Option<(usize, f64)> = None;
    for (i, level) in levels.iter().enumerate() {
        let u = origin_of(origin, i).units;
        let h = level.height_m;
        if !h.is_finite() {
            return Err(err(i, "height_m", format!("must be finite (got {h})")));
        }
        if !(MIN_LEVEL_HEIGHT_M..=MAX_LEVEL_HEIGHT_M).contains(&h) {
            return Err(err(
                i,
                "height_m",
                format!(
                    "must lie in [{}, {}] (got {})",
                    u.height(MIN_LEVEL_HEIGHT_M),
                    u.height(MAX_LEVEL_HEIGHT_M),
                    u.height(h)
                ),
            ));
        }
        if i > 0 {
            let prev = levels[i - 1].height_m;
            if h <= prev {
                return Err(err(
                    i,
                    "height_m",
                    format!(
                        "heights must be strictly increasing: {} does not exceed levels[{}]'s {}",
                        u.height(h),
                        origin_of(origin, i - 1).index,
                        origin_of(origin, i - 1).units.height(prev)
                    ),
                ));
            }
        }
        let positive: [(&str, Option<f64>, String); 3] = [
            (
                "pressure_pa",
                level.pressure_pa,
                level.pressure_pa.map(|v| u.pressure(v)).unwrap_or_default(),
            ),
            (
                "temperature_k",
                level.temperature_k,
                level
                    .temperature_k
                    .map(|v| u.temperature(v))
                    .unwrap_or_default(),
            ),
            (
                "density_kg_m3",
                level.density_kg_m3,
                level
                    .density_kg_m3
                    .map(|v| format!("{} kg/m^3", short_number(v)))
                    .unwrap_or_default(),
            ),
        ];
        for (field, value, shown) in positive {
            if let Some(v) = value {
                if !v.is_finite() {
                    return Err(err(i, field, format!("must be finite (got {v})")));
                }
                if v <= 0.0 {
                    let rule = if field == "temperature_k" {
                        format!("must be above absolute zero (got {shown})")
                    } else {
                        format!("must be > 0 (got {shown})")
                    };
                    return Err(err(i, field, rule));
                }
            }
        }
        match (level.wind_north_m_s, level.wind_east_m_s) {
            (Some(n), Some(e)) => {
                for (field, v) in [("wind_north_m_s", n), ("wind_east_m_s", e)] {
                    if !v.is_finite() {
                        return Err(err(i, field, format!("must be finite (got {v})")));
                    }
                }
                let speed = n.hypot(e);
                if speed > MAX_WIND_SPEED_M_S * (1.0 + SPEED_SLACK_REL) {
                    return Err(err(
                        i,
                        "wind_north_m_s",
                        format!(
                            "wind speed must be at most {} (got {})",
                            u.speed(MAX_WIND_SPEED_M_S),
                            u.speed(speed)
                        ),
                    ));
                }
            }
            (Some(_), None) => {
                return Err(err(
                    i,
                    "wind_east_m_s",
                    "missing while wind_north_m_s is given (give both components or neither)"
                        .into(),
                ))
            }
            (None, Some(_)) => {
                return Err(err(
                    i,
                    "wind_north_m_s",
                    "missing while wind_east_m_s is given (give both components or neither)".into(),
                ))
            }
            (None, None) => {}
        }
        if let Some(p) = level.pressure_pa {
            if let Some((j, p_prev)) = previous_pressure {
                if p > p_prev {
                    return Err(err(
                        i,
                        "pressure_pa",
                        format!(
                            "pressure must not increase with height: {} exceeds levels[{}]'s {}",
                            u.pressure(p),
                            origin_of(origin, j).index,
                            origin_of(origin, j).units.pressure(p_prev)
                        ),
                    ));
                }
            }
            previous_pressure = Some((i, p));
        }
    }
    let found = levels.iter().filter(|l| l.is_complete()).count();
    if levels_are_wind_only(levels) {
        let winds = levels.iter().filter(|l| l.has_wind()).count();
        if winds < MIN_WIND_ONLY_LEVELS {
            return Err(MeasuredError::TooFewWindLevels {
                found: winds,
                required: MIN_WIND_ONLY_LEVELS,
            });
        }
    } else if found < MIN_COMPLETE_LEVELS {
        return Err(MeasuredError::TooFewCompleteLevels {
            found,
            required: MIN_COMPLETE_LEVELS,
        });
    }
    Ok(())
}

/// What [`merge_same_pressure`] did to one pair of reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MergedPair {
    /// Index as given of the report whose height was kept.
    pub kept: usize,
    /// Index as given of the report folded into it.
    pub folded: usize,
}

/// MODEL.md §11's same-pressure merge. Two consecutive reports at the same
/// pressure of which exactly one has a temperature are one level: each
/// quantity from the report that has it (from the one with the temperature
/// when both have it), the height from the report with the temperature.
/// chango's extension (MODEL.md §11, chango's choices): two consecutive
/// reports at the same pressure that both have a temperature and whose
/// second height does not exceed the first (Wyoming lists interpolate a
/// temperature onto wind levels reported at round heights in feet) are one
/// level too, the lower report's height and quantities kept and the
/// other's filling what it lacks. Other pairs are left alone; the profile
/// rules then require strictly increasing heights.
// Same pressure means the same printed number, which converts to the same
// f64 bit for bit: exact comparison is the rule, not an approximation.
#[allow(clippy::float_cmp)]
pub fn merge_same_pressure(
    levels: Vec<MeasuredLevel>,
    origin: Vec<LevelOrigin>,
) -> (Vec<MeasuredLevel>, Vec<LevelOrigin>, Vec<MergedPair>) {
    let origin: Vec<LevelOrigin> = (0..levels.len()).map(|i| origin_of(&origin, i)).collect();
    let mut out: Vec<MeasuredLevel> = Vec::with_capacity(levels.len());
    let mut out_origin: Vec<LevelOrigin> = Vec::with_capacity(levels.len());
    let mut merged = Vec::new();
    let mut last_merged = false;
    for (level, o) in levels.into_iter().zip(origin) {
        let fold = match (out.last(), last_merged) {
            (Some(prev), false) => match (prev.pressure_pa, level.pressure_pa) {
                (Some(a), Some(b)) if a == b => {
                    match (prev.temperature_k.is_some(), level.temperature_k.is_some()) {
                        (true, false) => Some(true),
                        (false, true) => Some(false),
                        (true, true) if level.height_m <= prev.height_m => Some(false),
                        _ => None,
                    }
                }
                _ => None,
            },
            _ => None,
        };
        match fold {
            // Some(true): keep the previous report's height, fill from this one.
            Some(keep_previous) => {
                let (Some(prev), Some(prev_o)) = (out.pop(), out_origin.pop()) else {
                    continue;
                };
                let (primary, secondary, po, so) = if keep_previous {
                    (prev, level, prev_o, o)
                } else {
                    (level, prev, o, prev_o)
                };
                let wind = if primary.has_wind() {
                    (primary.wind_north_m_s, primary.wind_east_m_s)
                } else {
                    (secondary.wind_north_m_s, secondary.wind_east_m_s)
                };
                out.push(MeasuredLevel {
                    height_m: primary.height_m,
                    pressure_pa: primary.pressure_pa,
                    temperature_k: primary.temperature_k.or(secondary.temperature_k),
                    density_kg_m3: primary.density_kg_m3.or(secondary.density_kg_m3),
                    wind_north_m_s: wind.0,
                    wind_east_m_s: wind.1,
                });
                out_origin.push(po);
                merged.push(MergedPair {
                    kept: po.index,
                    folded: so.index,
                });
                last_merged = true;
            }
            None => {
                out.push(level);
                out_origin.push(o);
                last_merged = false;
            }
        }
    }
    (out, out_origin, merged)
}

/// Largest height difference between two rows that are the same report
/// printed twice, m: heights are printed to whole metres, so one level
/// copied with another rounding differs by at most 1 m.
pub const DUPLICATE_HEIGHT_M: f64 = 1.0;

/// Add a reader's warning (`code`, `message`) to a provenance object under
/// `reader_warnings`; [`super::warnings::profile_warnings`] reports them.
pub fn push_reader_warning(provenance: &mut serde_json::Value, code: &str, message: String) {
    if let serde_json::Value::Object(m) = provenance {
        let list = m
            .entry("reader_warnings")
            .or_insert_with(|| serde_json::Value::Array(Vec::new()));
        if let serde_json::Value::Array(a) = list {
            a.push(serde_json::json!({"code": code, "message": message}));
        }
    }
}

/// Where a level is, for messages: `levels[i]` (line L) at its height in
/// the unit given.
pub(crate) fn level_name(levels: &[MeasuredLevel], origin: &[LevelOrigin], i: usize) -> String {
    let o = origin_of(origin, i);
    let line = o.line.map(|l| format!(" (line {l})")).unwrap_or_default();
    format!(
        "levels[{}]{line} at {}",
        o.index,
        o.units.height(levels[i].height_m)
    )
}

/// Consecutive rows that are one report printed twice: heights within
/// [`DUPLICATE_HEIGHT_M`] and every other value identical. The first is
/// kept. Returns the levels, their origins and the (kept, dropped) pairs,
/// as indices into the input.
// Identical values are the same printed numbers, converted to the same f64
// bit for bit: exact comparison is the rule.
#[allow(clippy::float_cmp)]
fn merge_duplicate_rows(
    levels: Vec<MeasuredLevel>,
    origin: Vec<LevelOrigin>,
) -> (Vec<MeasuredLevel>, Vec<LevelOrigin>, Vec<(usize, usize)>) {
    let mut out: Vec<MeasuredLevel> = Vec::with_capacity(levels.len());
    let mut out_origin: Vec<LevelOrigin> = Vec::with_capacity(levels.len());
    let mut kept_at: Vec<usize> = Vec::with_capacity(levels.len());
    let mut pairs = Vec::new();
    for (i, (l, o)) in levels.into_iter().zip(origin).enumerate() {
        if let Some(prev) = out.last() {
            let same = (l.height_m - prev.height_m).abs() <= DUPLICATE_HEIGHT_M
                && l.pressure_pa == prev.pressure_pa
                && l.temperature_k == prev.temperature_k
                && l.density_kg_m3 == prev.density_kg_m3
                && l.wind_north_m_s == prev.wind_north_m_s
                && l.wind_east_m_s == prev.wind_east_m_s;
            if same {
                pairs.push((kept_at[kept_at.len() - 1], i));
                continue;
            }
        }
        out.push(l);
        out_origin.push(o);
        kept_at.push(i);
    }
    (out, out_origin, pairs)
}

/// The surface: the lowest level with a temperature and a pressure (its
/// index), or `None` when no level has both.
pub fn surface_index(levels: &[MeasuredLevel]) -> Option<usize> {
    levels.iter().position(MeasuredLevel::has_thermodynamics)
}

/// The height the near-ground layer and every "above the lowest level"
/// figure are measured from: the surface's ([`surface_index`]), else the
/// first level's.
pub fn ground_height_m(levels: &[MeasuredLevel]) -> Option<f64> {
    surface_index(levels)
        .or_else(|| (!levels.is_empty()).then_some(0))
        .map(|i| levels[i].height_m)
}

impl MeasuredProfile {
    /// The first stages of [`MeasuredProfile::from_parsed`] (which
    /// [`super::plausible`] defines, beside the checks it ends with, so
    /// that this module does not import its own checks): the duplicate and
    /// same-pressure merges, the rows below the surface dropped, and the
    /// profile rules.
    ///
    /// # Errors
    /// The first profile rule broken, naming the level as given.
    pub(crate) fn cleaned(
        height_kind: HeightKind,
        levels: Vec<MeasuredLevel>,
        origin: Vec<LevelOrigin>,
        mut provenance: serde_json::Value,
    ) -> Result<MeasuredProfile, MeasuredError> {
        let origin: Vec<LevelOrigin> = (0..levels.len()).map(|i| origin_of(&origin, i)).collect();
        let before = levels.clone();
        let before_origin = origin.clone();
        let (levels, origin, duplicates) = merge_duplicate_rows(levels, origin);
        if !duplicates.is_empty() {
            let names: Vec<String> = duplicates
                .iter()
                .map(|&(k, d)| {
                    format!(
                        "{} repeats {}",
                        level_name(&before, &before_origin, d),
                        level_name(&before, &before_origin, k)
                    )
                })
                .collect();
            push_reader_warning(
                &mut provenance,
                "duplicate_rows_merged",
                format!(
                    "identical rows merged (one report printed twice, heights within {} m): {}",
                    DUPLICATE_HEIGHT_M,
                    names.join("; ")
                ),
            );
        }
        let (levels, origin, merged) = merge_same_pressure(levels, origin);
        let (levels, origin, below) = drop_below_surface(levels, origin);
        if let serde_json::Value::Object(m) = &mut provenance {
            m.insert(
                "same_pressure_merged".into(),
                serde_json::Value::Array(
                    merged
                        .iter()
                        .map(|p| serde_json::json!({"kept": p.kept, "folded": p.folded}))
                        .collect(),
                ),
            );
            if !duplicates.is_empty() {
                m.insert(
                    "duplicate_rows_merged".into(),
                    serde_json::Value::Array(
                        duplicates
                            .iter()
                            .map(|&(k, d)| {
                                serde_json::json!({
                                    "kept": before_origin[k].index,
                                    "dropped": before_origin[d].index,
                                })
                            })
                            .collect(),
                    ),
                );
            }
        }
        if !below.dropped.is_empty() {
            if let serde_json::Value::Object(m) = &mut provenance {
                m.insert(
                    "dropped_below_surface".into(),
                    serde_json::Value::Array(
                        below
                            .dropped
                            .iter()
                            .map(|(o, h)| {
                                serde_json::json!({"index": o.index, "line": o.line, "height_m": h})
                            })
                            .collect(),
                    ),
                );
            }
            let names: Vec<String> = below
                .dropped
                .iter()
                .map(|(o, h)| {
                    let line = o.line.map(|l| format!(" (line {l})")).unwrap_or_default();
                    format!("levels[{}]{line} at {}", o.index, o.units.height(*h))
                })
                .collect();
            push_reader_warning(
                &mut provenance,
                "dropped_below_surface",
                format!(
                    "dropped {}: below the surface ({}, the lowest level with a temperature and a \
                     pressure) with neither a temperature nor a wind (levels extrapolated below the station)",
                    names.join(", "),
                    below.surface
                ),
            );
        }
        let profile = MeasuredProfile {
            height_kind,
            levels,
            provenance,
            origin,
        };
        validate_levels(&profile.levels, &profile.origin)?;
        Ok(profile)
    }
}

/// What [`drop_below_surface`] dropped.
struct BelowSurface {
    /// The surface, named for messages.
    surface: String,
    /// Origin and height of each dropped level.
    dropped: Vec<(LevelOrigin, f64)>,
}

/// Drop the levels below the surface ([`surface_index`]) that carry
/// neither a temperature nor a wind: a pressure and a height alone below
/// the lowest level with p and T are mandatory levels extrapolated below
/// the station (KREV's 1000, 925 and 850 hPa under its 1516 m surface).
/// Below-surface levels with a wind are kept.
fn drop_below_surface(
    levels: Vec<MeasuredLevel>,
    origin: Vec<LevelOrigin>,
) -> (Vec<MeasuredLevel>, Vec<LevelOrigin>, BelowSurface) {
    let Some(s) = surface_index(&levels) else {
        return (
            levels,
            origin,
            BelowSurface {
                surface: String::new(),
                dropped: Vec::new(),
            },
        );
    };
    let surface = level_name(&levels, &origin, s);
    let mut out = Vec::with_capacity(levels.len());
    let mut out_origin = Vec::with_capacity(levels.len());
    let mut dropped = Vec::new();
    for (i, (l, o)) in levels.into_iter().zip(origin).enumerate() {
        if i < s
            && l.temperature_k.is_none()
            && l.density_kg_m3.is_none()
            && l.wind_north_m_s.is_none()
            && l.wind_east_m_s.is_none()
        {
            dropped.push((o, l.height_m));
        } else {
            out.push(l);
            out_origin.push(o);
        }
    }
    (out, out_origin, BelowSurface { surface, dropped })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use rstest::rstest;

    fn complete(height_m: f64, pressure_pa: f64) -> MeasuredLevel {
        MeasuredLevel {
            height_m,
            pressure_pa: Some(pressure_pa),
            temperature_k: Some(280.0),
            density_kg_m3: None,
            wind_north_m_s: Some(1.0),
            wind_east_m_s: Some(2.0),
        }
    }

    fn profile(levels: Vec<MeasuredLevel>) -> MeasuredProfile {
        MeasuredProfile {
            height_kind: HeightKind::Geopotential,
            levels,
            provenance: serde_json::Value::Null,
            origin: vec![],
        }
    }

    #[test]
    fn geopotential_11_km_is_11019_068_m_geometric() {
        // Hand computation: 6356766 * 11000 / (6356766 - 11000)
        // = 11000 + 11000^2 / 6345766 = 11000 + 19.067832 = 11019.067832 m.
        // (11019.05 m, sometimes quoted, is this rounded loosely.) 1e-6 m is
        // far above the ~1e-12 m round-off of three operations.
        assert_abs_diff_eq!(
            geopotential_to_geometric_m(11_000.0),
            11_019.067_832,
            epsilon = 1e-6
        );
        assert_abs_diff_eq!(geopotential_to_geometric_m(0.0), 0.0, epsilon = 1e-12);
    }

    #[rstest]
    // The geoid offset applies to geopotential (after conversion) and
    // geometric heights, not to ellipsoidal ones.
    #[case(HeightKind::Geopotential, 11_000.0, -30.0, 11_019.067_832 - 30.0)]
    #[case(HeightKind::Geometric, 11_000.0, -30.0, 10_970.0)]
    #[case(HeightKind::Ellipsoidal, 11_000.0, -30.0, 11_000.0)]
    #[case(HeightKind::Geopotential, 0.0, 12.5, 12.5)]
    fn ellipsoidal_heights(
        #[case] kind: HeightKind,
        #[case] height_m: f64,
        #[case] n_g: f64,
        #[case] h: f64,
    ) {
        // Tolerance as above: the hand value is given to 1e-6 m.
        assert_abs_diff_eq!(ellipsoidal_height_m(kind, height_m, n_g), h, epsilon = 1e-6);
    }

    #[rstest]
    // FROM north: the air moves south.
    #[case(10.0, 0.0, -10.0, 0.0)]
    // FROM east: moves west.
    #[case(10.0, 90.0, 0.0, -10.0)]
    // FROM south: moves north.
    #[case(10.0, 180.0, 10.0, 0.0)]
    // FROM west: moves east.
    #[case(10.0, 270.0, 0.0, 10.0)]
    // 360 is north again.
    #[case(10.0, 360.0, -10.0, 0.0)]
    // FROM north-west: moves south-east, 10/sqrt(2) each way.
    #[case(10.0, 315.0, -std::f64::consts::FRAC_1_SQRT_2 * 10.0, std::f64::consts::FRAC_1_SQRT_2 * 10.0)]
    fn direction_to_components(#[case] v: f64, #[case] dir: f64, #[case] n: f64, #[case] e: f64) {
        // to_radians(270) is not exactly 3 pi / 2, so cos leaves ~1e-15 m/s;
        // 1e-12 m/s is far below any measurement and far above that.
        let (w_n, w_e) = wind_components_m_s(v, dir);
        assert_abs_diff_eq!(w_n, n, epsilon = 1e-12);
        assert_abs_diff_eq!(w_e, e, epsilon = 1e-12);
    }

    #[test]
    fn a_valid_profile_passes() {
        // (The rules only: these synthetic levels are not hydrostatic.)
        let p = profile(vec![complete(0.0, 1e5), complete(100.0, 0.99e5)]);
        assert_eq!(validate_levels(&p.levels, &[]), Ok(()));
        assert_eq!(p.complete_level_count(), 2);
    }

    #[test]
    fn unsorted_heights_name_the_first_offending_level() {
        let p = profile(vec![
            complete(0.0, 1e5),
            complete(100.0, 0.99e5),
            complete(100.0, 0.98e5),
            complete(50.0, 0.97e5),
        ]);
        let e = p.validate().unwrap_err();
        assert!(
            matches!(&e, MeasuredError::Level { level: 2, field, .. } if field == "height_m"),
            "{e}"
        );
        assert!(
            e.to_string()
                .starts_with("levels[2].height_m: heights must be strictly increasing"),
            "{e}"
        );
    }

    #[rstest]
    #[case::nan_height(|l: &mut MeasuredLevel| l.height_m = f64::NAN, "height_m", "finite")]
    #[case::too_high(|l: &mut MeasuredLevel| l.height_m = 2e5, "height_m", "must lie in")]
    #[case::nan_temperature(|l: &mut MeasuredLevel| l.temperature_k = Some(f64::NAN), "temperature_k", "finite")]
    #[case::negative_pressure(|l: &mut MeasuredLevel| l.pressure_pa = Some(-5.0), "pressure_pa", "> 0")]
    #[case::zero_density(|l: &mut MeasuredLevel| l.density_kg_m3 = Some(0.0), "density_kg_m3", "> 0")]
    #[case::half_wind(|l: &mut MeasuredLevel| l.wind_east_m_s = None, "wind_east_m_s", "missing")]
    #[case::fast_wind(|l: &mut MeasuredLevel| l.wind_north_m_s = Some(200.0), "wind_north_m_s", "at most 150")]
    #[case::pressure_rises(|l: &mut MeasuredLevel| l.pressure_pa = Some(2e5), "pressure_pa", "must not increase")]
    fn level_rules(#[case] spoil: fn(&mut MeasuredLevel), #[case] field: &str, #[case] rule: &str) {
        let mut levels = vec![
            complete(0.0, 1e5),
            complete(100.0, 0.99e5),
            complete(200.0, 0.98e5),
        ];
        spoil(&mut levels[1]);
        let e = profile(levels).validate().unwrap_err();
        match &e {
            MeasuredError::Level {
                level,
                field: f,
                rule: r,
                line,
            } => {
                assert_eq!((*level, f.as_str(), *line), (1, field, None), "{e}");
                assert!(r.contains(rule), "{e}");
            }
            other => panic!("unexpected {other}"),
        }
    }

    #[test]
    fn a_speed_of_exactly_the_limit_passes_in_any_direction() {
        for dir in [0.0, 33.0, 135.0, 271.0] {
            let (n, e) = wind_components_m_s(MAX_WIND_SPEED_M_S, dir);
            let mut levels = vec![complete(0.0, 1e5), complete(100.0, 0.99e5)];
            levels[1].wind_north_m_s = Some(n);
            levels[1].wind_east_m_s = Some(e);
            assert_eq!(validate_levels(&levels, &[]), Ok(()), "dir {dir}");
        }
    }

    #[test]
    fn fewer_than_two_complete_levels_is_refused() {
        let mut second = complete(100.0, 0.99e5);
        second.temperature_k = None;
        let e = profile(vec![complete(0.0, 1e5), second])
            .validate()
            .unwrap_err();
        assert_eq!(
            e,
            MeasuredError::TooFewCompleteLevels {
                found: 1,
                required: 2
            }
        );
        assert!(profile(vec![]).validate().is_err());
    }

    fn wind_only(height_m: f64) -> MeasuredLevel {
        MeasuredLevel {
            height_m,
            wind_north_m_s: Some(3.0),
            wind_east_m_s: Some(-4.0),
            ..MeasuredLevel::default()
        }
    }

    #[test]
    fn a_wind_only_profile_needs_two_levels_with_wind_and_no_thermodynamics() {
        // A profiler's report: winds only, at least two of them.
        let p = profile(vec![wind_only(2000.0), wind_only(2150.0)]);
        assert!(p.is_wind_only());
        assert_eq!(p.validate(), Ok(()));
        assert_eq!(p.wind_level_count(), 2);
        assert_eq!(p.first_thermodynamic_level(), None);
        let e = profile(vec![wind_only(2000.0)]).validate().unwrap_err();
        assert_eq!(
            e,
            MeasuredError::TooFewWindLevels {
                found: 1,
                required: MIN_WIND_ONLY_LEVELS
            }
        );
        // One temperature makes it a balloon's, which needs complete levels.
        let mut warm = wind_only(2150.0);
        warm.temperature_k = Some(280.0);
        let q = profile(vec![wind_only(2000.0), warm]);
        assert!(!q.is_wind_only());
        assert_eq!(q.first_thermodynamic_level(), Some((1, "temperature_k")));
        assert!(matches!(
            q.validate(),
            Err(MeasuredError::TooFewCompleteLevels { found: 0, .. })
        ));
        // Levels with nothing but a height are not winds.
        let bare = profile(vec![
            MeasuredLevel::default(),
            MeasuredLevel {
                height_m: 10.0,
                ..MeasuredLevel::default()
            },
        ]);
        assert!(!bare.is_wind_only());
    }

    #[test]
    fn height_kind_serde_is_snake_case() {
        assert_eq!(
            serde_json::to_string(&HeightKind::Ellipsoidal).unwrap(),
            "\"ellipsoidal\""
        );
        let k: HeightKind = serde_json::from_str("\"geometric\"").unwrap();
        assert_eq!(k, HeightKind::Geometric);
        assert!(serde_json::from_str::<HeightKind>("\"Geometric\"").is_err());
        assert_eq!(HeightKind::default(), HeightKind::Geopotential);
    }
}
