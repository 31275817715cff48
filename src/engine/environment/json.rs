//! The JSON levels body of the day-of-launch console (MODEL.md §11): a
//! measured profile typed in or posted by PRESTO, with explicit units in
//! every field name.
//!
//! ```json
//! { "height_kind": "geopotential",
//!   "levels": [ { "altitude_m": 3.0, "pressure_hpa": 1016.2, "temperature_c": 24.1,
//!                 "wind_speed_kt": 8, "wind_direction_deg": 270 },
//!               { "altitude_m": 500.0, "pressure_pa": 95600, "temperature_k": 294.0,
//!                 "wind_north_m_s": -1.5, "wind_east_m_s": 6.0 } ],
//!   "provenance": { "balloon": "XMR-0412" } }
//! ```
//! `height_kind` defaults to `geopotential` (radiosonde heights); `provenance`
//! is optional and free-form (MODEL.md §12). Unknown fields are refused.
//! Each level needs its altitude and at most one of each alternative:
//! - pressure: `pressure_pa` or `pressure_hpa`;
//! - temperature: `temperature_k` or `temperature_c`;
//! - wind: a speed (`wind_speed_m_s` or `wind_speed_kt`) with
//!   `wind_direction_deg` (meteorological: FROM, clockwise from north), or
//!   the components `wind_north_m_s` and `wind_east_m_s` (toward);
//!
//! with at least one of the three, and may give `density_kg_m3`. A level
//! may lack the others, as real significant levels do (MODEL.md §11); a
//! body whose levels all give winds only is a wind profiler's report
//! ([`super::profiler`]). The
//! checks live in [`MeasuredProfileJson::to_profile`], after which the
//! profile rules of [`super::measured`] apply; every error names
//! `levels[i].field` with the field as the body spelt it.

use serde::{Deserialize, Serialize};

use super::measured::{
    direction_rule, printed_decimals, speed_rule, wind_components_m_s, GivenUnits, HeightKind,
    HeightUnit, LevelOrigin, MeasuredError, MeasuredLevel, MeasuredProfile, PressureUnit,
    SpeedUnit, TemperatureUnit, KELVIN_AT_ZERO_CELSIUS_K, PA_PER_HPA,
};
use crate::constants::{M_PER_FT, M_S_PER_KT};
use crate::error::CaseError;
use crate::models::case::parse_json;

/// One level of the JSON body. Every field is optional here so that
/// [`MeasuredProfileJson::to_profile`] can name what is missing or mixed.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredLevelJson {
    /// Height of the profile's `height_kind`, m (or `altitude_ft`; one is
    /// required).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub altitude_m: Option<f64>,
    /// Height of the profile's `height_kind`, ft (or `altitude_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub altitude_ft: Option<f64>,
    /// Pressure, Pa (or `pressure_hpa`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pressure_pa: Option<f64>,
    /// Pressure, hPa (or `pressure_pa`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pressure_hpa: Option<f64>,
    /// Temperature, K (or `temperature_c`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature_k: Option<f64>,
    /// Temperature, deg C (or `temperature_k`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature_c: Option<f64>,
    /// Density, kg/m^3 (optional; absent: rho = p / (R T)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density_kg_m3: Option<f64>,
    /// Wind speed, m/s (or `wind_speed_kt`), with `wind_direction_deg`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind_speed_m_s: Option<f64>,
    /// Wind speed, knots (or `wind_speed_m_s`), with `wind_direction_deg`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind_speed_kt: Option<f64>,
    /// Direction the wind blows FROM, clockwise from north, deg in [0, 360].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind_direction_deg: Option<f64>,
    /// Wind toward north, m/s (with `wind_east_m_s`, instead of speed and
    /// direction).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind_north_m_s: Option<f64>,
    /// Wind toward east, m/s (with `wind_north_m_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind_east_m_s: Option<f64>,
}

/// The JSON body: height kind, levels and optional provenance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredProfileJson {
    /// What the heights are measured from (default geopotential).
    #[serde(default)]
    pub height_kind: HeightKind,
    /// The levels, lowest first.
    pub levels: Vec<MeasuredLevelJson>,
    /// Free-form record of where the data came from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<serde_json::Value>,
}

/// The field names a level actually used, to name them in later errors.
struct UsedFields {
    height: &'static str,
    pressure: Option<&'static str>,
    temperature: Option<&'static str>,
    wind_speed: Option<&'static str>,
}

/// At most one of two alternatives, or an error naming them.
fn at_most_one(
    i: usize,
    a: (&'static str, Option<f64>),
    b: (&'static str, Option<f64>),
) -> Result<Option<(&'static str, f64)>, MeasuredError> {
    match (a.1, b.1) {
        (None, None) => Ok(None),
        _ => one_of(i, a, b).map(Some),
    }
}

/// Exactly one of two alternatives, or an error naming them.
fn one_of(
    i: usize,
    a: (&'static str, Option<f64>),
    b: (&'static str, Option<f64>),
) -> Result<(&'static str, f64), MeasuredError> {
    match (a.1, b.1) {
        (Some(v), None) => Ok((a.0, v)),
        (None, Some(v)) => Ok((b.0, v)),
        (Some(_), Some(_)) => Err(MeasuredError::level(
            i,
            None,
            b.0,
            format!("give exactly one of {} and {} (both given)", a.0, b.0),
        )),
        (None, None) => Err(MeasuredError::level(
            i,
            None,
            a.0,
            format!("missing: give {} or {}", a.0, b.0),
        )),
    }
}

impl MeasuredProfileJson {
    /// Read the body from JSON text, naming the path of a bad or unknown
    /// field.
    ///
    /// # Errors
    /// [`MeasuredError::Json`] with the path (e.g. `levels[2].pressure_mb`).
    pub fn from_json(text: &str) -> Result<Self, MeasuredError> {
        parse_json(text).map_err(|e| match e {
            CaseError::Parse { path, message } => MeasuredError::Json { path, message },
            CaseError::Invalid { field, rule } => MeasuredError::Json {
                path: field,
                message: rule,
            },
        })
    }

    /// Check the alternatives of every level, convert to SI (hPa x 100,
    /// deg C + 273.15, kt x 1852/3600, direction to components by MODEL.md
    /// §11) and apply the profile rules.
    ///
    /// # Errors
    /// The first rule broken, naming `levels[i].field` as the body spelt it.
    pub fn to_profile(&self) -> Result<MeasuredProfile, MeasuredError> {
        let mut levels = Vec::with_capacity(self.levels.len());
        let mut used = Vec::with_capacity(self.levels.len());
        let mut origin = Vec::with_capacity(self.levels.len());
        for (i, l) in self.levels.iter().enumerate() {
            let (level, fields) = convert_level(i, l)?;
            levels.push(level);
            origin.push(LevelOrigin {
                index: i,
                line: None,
                units: GivenUnits {
                    height: if fields.height == "altitude_ft" {
                        HeightUnit::Ft
                    } else {
                        HeightUnit::M
                    },
                    pressure: if fields.pressure == Some("pressure_hpa") {
                        PressureUnit::HPa
                    } else {
                        PressureUnit::Pa
                    },
                    temperature: if fields.temperature == Some("temperature_c") {
                        TemperatureUnit::C
                    } else {
                        TemperatureUnit::K
                    },
                    speed: if fields.wind_speed == Some("wind_speed_kt") {
                        SpeedUnit::Kt
                    } else {
                        SpeedUnit::MS
                    },
                },
                pressure_decimals: l.pressure_hpa.or(l.pressure_pa).map(printed_decimals),
                height_decimals: l.altitude_m.or(l.altitude_ft).map(printed_decimals),
            });
            used.push(fields);
        }
        let mut provenance = serde_json::Map::new();
        provenance.insert("format".into(), "json_levels".into());
        if let Some(p) = &self.provenance {
            provenance.insert("supplied".into(), p.clone());
        }
        MeasuredProfile::from_parsed(
            self.height_kind,
            levels,
            origin,
            serde_json::Value::Object(provenance),
        )
        .map_err(|e| rename_fields(e, &used))
    }
}

fn convert_level(
    i: usize,
    l: &MeasuredLevelJson,
) -> Result<(MeasuredLevel, UsedFields), MeasuredError> {
    let (height, h) = one_of(
        i,
        ("altitude_m", l.altitude_m),
        ("altitude_ft", l.altitude_ft),
    )?;
    let height_m = if height == "altitude_ft" {
        h * M_PER_FT
    } else {
        h
    };
    let pressure = at_most_one(
        i,
        ("pressure_pa", l.pressure_pa),
        ("pressure_hpa", l.pressure_hpa),
    )?;
    let pressure_pa = pressure.map(|(f, p)| {
        if f == "pressure_hpa" {
            p * PA_PER_HPA
        } else {
            p
        }
    });
    let temperature = at_most_one(
        i,
        ("temperature_k", l.temperature_k),
        ("temperature_c", l.temperature_c),
    )?;
    let temperature_k = temperature.map(|(f, t)| {
        if f == "temperature_c" {
            t + KELVIN_AT_ZERO_CELSIUS_K
        } else {
            t
        }
    });

    let polar = [
        ("wind_speed_m_s", l.wind_speed_m_s),
        ("wind_speed_kt", l.wind_speed_kt),
        ("wind_direction_deg", l.wind_direction_deg),
    ];
    let cartesian = [
        ("wind_north_m_s", l.wind_north_m_s),
        ("wind_east_m_s", l.wind_east_m_s),
    ];
    let polar_given = polar.iter().find(|(_, v)| v.is_some()).map(|(n, _)| *n);
    let cartesian_given = cartesian.iter().find(|(_, v)| v.is_some()).map(|(n, _)| *n);
    let (wind_north_m_s, wind_east_m_s, wind_speed) = match (polar_given, cartesian_given) {
        (Some(p), Some(c)) => {
            return Err(MeasuredError::level(
                i,
                None,
                c,
                format!(
                    "give either a wind speed with wind_direction_deg or wind_north_m_s with wind_east_m_s, \
                     not both ({p} is also given)"
                ),
            ))
        }
        (None, None) => (None, None, None),
        (Some(_), None) => {
            let (speed_field, v) = one_of(i, ("wind_speed_m_s", l.wind_speed_m_s), ("wind_speed_kt", l.wind_speed_kt))?;
            let speed_m_s = if speed_field == "wind_speed_kt" { v * M_S_PER_KT } else { v };
            let dir = l.wind_direction_deg.ok_or_else(|| {
                MeasuredError::level(i, None, "wind_direction_deg", format!("missing: required with {speed_field}"))
            })?;
            if let Some(rule) = speed_rule(speed_m_s) {
                return Err(MeasuredError::level(i, None, speed_field, format!("{rule} ({v} as given)")));
            }
            if let Some(rule) = direction_rule(dir) {
                return Err(MeasuredError::level(i, None, "wind_direction_deg", rule));
            }
            let (n, e) = wind_components_m_s(speed_m_s, dir);
            (Some(n), Some(e), Some(speed_field))
        }
        (None, Some(_)) => {
            let n = l.wind_north_m_s.ok_or_else(|| {
                MeasuredError::level(i, None, "wind_north_m_s", "missing: required with wind_east_m_s")
            })?;
            let e = l.wind_east_m_s.ok_or_else(|| {
                MeasuredError::level(i, None, "wind_east_m_s", "missing: required with wind_north_m_s")
            })?;
            (Some(n), Some(e), None)
        }
    };
    if pressure_pa.is_none() && temperature_k.is_none() && wind_north_m_s.is_none() {
        return Err(MeasuredError::level(
            i,
            None,
            "pressure_pa",
            "the level has only a height: give at least one of pressure, temperature and wind",
        ));
    }
    Ok((
        MeasuredLevel {
            height_m,
            pressure_pa,
            temperature_k,
            density_kg_m3: l.density_kg_m3,
            wind_north_m_s,
            wind_east_m_s,
        },
        UsedFields {
            height,
            pressure: pressure.map(|p| p.0),
            temperature: temperature.map(|t| t.0),
            wind_speed,
        },
    ))
}

/// Name the body's fields in a profile-rule error (`height_m` was
/// `altitude_m`, `pressure_pa` may have been `pressure_hpa`, ...).
fn rename_fields(e: MeasuredError, used: &[UsedFields]) -> MeasuredError {
    match e {
        MeasuredError::Level {
            level,
            line,
            field,
            rule,
        } => {
            let u = used.get(level);
            let field = match (field.as_str(), u) {
                ("height_m", Some(u)) => u.height.to_string(),
                ("height_m", None) => "altitude_m".to_string(),
                (
                    "pressure_pa",
                    Some(UsedFields {
                        pressure: Some(p), ..
                    }),
                ) => p.to_string(),
                (
                    "temperature_k",
                    Some(UsedFields {
                        temperature: Some(t),
                        ..
                    }),
                ) => t.to_string(),
                (
                    "wind_north_m_s" | "wind_east_m_s",
                    Some(UsedFields {
                        wind_speed: Some(s),
                        ..
                    }),
                ) => s.to_string(),
                _ => field,
            };
            MeasuredError::Level {
                level,
                line,
                field,
                rule,
            }
        }
        other => other,
    }
}

/// Parse the JSON levels body into a validated [`MeasuredProfile`].
///
/// # Errors
/// A JSON shape error with its path, or the first level rule broken.
pub fn parse_measured_json(text: &str) -> Result<MeasuredProfile, MeasuredError> {
    MeasuredProfileJson::from_json(text)?.to_profile()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use rstest::rstest;

    const GOOD: &str = r#"{
        "height_kind": "geometric",
        "levels": [
            { "altitude_m": 10.0, "pressure_hpa": 1013.0, "temperature_c": 20.0,
              "wind_speed_kt": 10.0, "wind_direction_deg": 270.0 },
            { "altitude_m": 500.0, "pressure_pa": 95600.0, "temperature_k": 290.0,
              "density_kg_m3": 1.15, "wind_north_m_s": -1.5, "wind_east_m_s": 6.0 }
        ],
        "provenance": { "balloon": "XMR-0412" }
    }"#;

    #[test]
    fn a_good_body_converts_units() {
        let p = parse_measured_json(GOOD).unwrap();
        assert_eq!(p.height_kind, HeightKind::Geometric);
        assert_eq!(p.levels.len(), 2);
        let l0 = p.levels[0];
        // 1013 hPa = 101300 Pa; 20 C = 293.15 K; 10 kt FROM west = 10 * 1852/3600
        // = 5.14444... m/s toward east. Exact arithmetic up to one rounding
        // each, so 1e-9 in the unit of each value.
        assert_abs_diff_eq!(l0.pressure_pa.unwrap(), 101_300.0, epsilon = 1e-9);
        assert_abs_diff_eq!(l0.temperature_k.unwrap(), 293.15, epsilon = 1e-9);
        assert_abs_diff_eq!(l0.wind_east_m_s.unwrap(), 18_520.0 / 3600.0, epsilon = 1e-9);
        assert_abs_diff_eq!(l0.wind_north_m_s.unwrap(), 0.0, epsilon = 1e-9);
        assert_eq!(l0.density_kg_m3, None);
        let l1 = p.levels[1];
        assert_eq!(l1.density_kg_m3, Some(1.15));
        assert_eq!(
            (l1.wind_north_m_s, l1.wind_east_m_s),
            (Some(-1.5), Some(6.0))
        );
        assert_eq!(p.provenance["format"], "json_levels");
        assert_eq!(p.provenance["supplied"]["balloon"], "XMR-0412");
    }

    #[test]
    fn height_kind_defaults_to_geopotential() {
        let text = r#"{ "levels": [
            { "altitude_m": 0, "pressure_pa": 1e5, "temperature_k": 288, "wind_north_m_s": 0, "wind_east_m_s": 0 },
            { "altitude_m": 9, "pressure_pa": 9.99e4, "temperature_k": 288, "wind_north_m_s": 0, "wind_east_m_s": 0 } ] }"#;
        assert_eq!(
            parse_measured_json(text).unwrap().height_kind,
            HeightKind::Geopotential
        );
    }

    type Obj = serde_json::Map<String, serde_json::Value>;

    fn base_level() -> serde_json::Value {
        serde_json::json!({ "altitude_m": 100.0, "pressure_pa": 99000.0, "temperature_k": 288.0,
                            "wind_speed_m_s": 5.0, "wind_direction_deg": 90.0 })
    }

    /// A two-level body whose second level is `base_level` edited by `edit`.
    fn body(edit: fn(&mut Obj)) -> String {
        let mut second = base_level();
        if let serde_json::Value::Object(m) = &mut second {
            edit(m);
        }
        serde_json::json!({ "levels": [
            { "altitude_m": 0.0, "pressure_pa": 100000.0, "temperature_k": 288.0,
              "wind_north_m_s": 0.0, "wind_east_m_s": 0.0 },
            second ] })
        .to_string()
    }

    #[rstest]
    #[case::speed_and_components(|m: &mut Obj| { m.insert("wind_north_m_s".into(), 1.0.into()); }, "wind_north_m_s", "not both")]
    #[case::both_speeds(|m: &mut Obj| { m.insert("wind_speed_kt".into(), 1.0.into()); }, "wind_speed_kt", "exactly one")]
    #[case::both_pressures(|m: &mut Obj| { m.insert("pressure_hpa".into(), 990.0.into()); }, "pressure_hpa", "exactly one")]
    #[case::no_altitude(|m: &mut Obj| { m.remove("altitude_m"); }, "altitude_m", "missing")]
    #[case::no_direction(|m: &mut Obj| { m.remove("wind_direction_deg"); }, "wind_direction_deg", "missing")]
    #[case::no_speed(|m: &mut Obj| { m.remove("wind_speed_m_s"); }, "wind_speed_m_s", "missing")]
    #[case::half_components(|m: &mut Obj| {
        m.remove("wind_speed_m_s"); m.remove("wind_direction_deg"); m.insert("wind_east_m_s".into(), 1.0.into());
    }, "wind_north_m_s", "missing")]
    #[case::speed_200(|m: &mut Obj| { m.insert("wind_speed_m_s".into(), 200.0.into()); }, "wind_speed_m_s", "at most 150")]
    #[case::speed_in_kt_too_high(|m: &mut Obj| {
        m.remove("wind_speed_m_s"); m.insert("wind_speed_kt".into(), 300.0.into());
    }, "wind_speed_kt", "at most 150")]
    #[case::negative_speed(|m: &mut Obj| { m.insert("wind_speed_m_s".into(), (-1.0).into()); }, "wind_speed_m_s", ">= 0")]
    #[case::direction_361(|m: &mut Obj| { m.insert("wind_direction_deg".into(), 361.0.into()); }, "wind_direction_deg", "[0, 360]")]
    #[case::negative_pressure_hpa(|m: &mut Obj| {
        m.remove("pressure_pa"); m.insert("pressure_hpa".into(), (-5.0).into());
    }, "pressure_hpa", "> 0")]
    #[case::below_absolute_zero(|m: &mut Obj| {
        m.remove("temperature_k"); m.insert("temperature_c".into(), (-300.0).into());
    }, "temperature_c", "above absolute zero (got -300 °C)")]
    #[case::unsorted(|m: &mut Obj| { m.insert("altitude_m".into(), (-1.0).into()); }, "altitude_m", "strictly increasing")]
    fn level_errors_name_the_field(
        #[case] edit: fn(&mut Obj),
        #[case] field: &str,
        #[case] rule: &str,
    ) {
        let e = parse_measured_json(&body(edit)).unwrap_err();
        let text = e.to_string();
        assert!(text.starts_with(&format!("levels[1].{field}: ")), "{text}");
        assert!(text.contains(rule), "{text}");
    }

    #[test]
    fn unknown_fields_are_refused_with_their_path() {
        let e = parse_measured_json(&body(|m: &mut Obj| {
            m.insert("pressure_mb".into(), 990.0.into());
        }))
        .unwrap_err();
        match &e {
            MeasuredError::Json { path, message } => {
                assert_eq!(path, "levels[1].pressure_mb");
                assert!(message.contains("pressure_mb"), "{message}");
            }
            other => panic!("unexpected {other}"),
        }
        assert!(parse_measured_json(r#"{"levels": [], "height": "geometric"}"#).is_err());
        assert!(parse_measured_json(r#"{"height_kind": "geodetic", "levels": []}"#).is_err());
    }

    #[test]
    fn fewer_than_two_levels_is_refused() {
        let text = r#"{ "levels": [
            { "altitude_m": 0, "pressure_pa": 1e5, "temperature_k": 288, "wind_north_m_s": 0, "wind_east_m_s": 0 } ] }"#;
        assert_eq!(
            parse_measured_json(text).unwrap_err(),
            MeasuredError::TooFewCompleteLevels {
                found: 1,
                required: 2
            }
        );
    }

    #[test]
    fn the_body_round_trips() {
        let body = MeasuredProfileJson::from_json(GOOD).unwrap();
        let again = MeasuredProfileJson::from_json(&serde_json::to_string(&body).unwrap()).unwrap();
        assert_eq!(body, again);
    }
}
