//! The formats real soundings come in, told apart by their content
//! ([`detect_format`]) and read into a [`MeasuredProfile`]
//! ([`parse_profile_text`]):
//! - the JSON levels body ([`super::json`]; an object with `levels`);
//! - the Iowa Environmental Mesonet RAOB JSON (an object with `profiles`,
//!   each `{station, valid, profile: [{pres, hght, tmpc, dwpc, drct,
//!   sknt}]}`, `NaN` literals allowed): hPa, geopotential m, °C, deg from,
//!   kt. A document with several stations needs `pick` (the station id);
//!   a pressure of 9999 hPa or more is IEM's missing-value sentinel; levels
//!   without a height are left out; the levels are put in height order (the
//!   service returns a station's rows in database order: Jackson's
//!   16 459 m wind report comes first).
//! - a University of Wyoming TEXT:LIST page as the browser saves it (HTML):
//!   the text of its `<PRE>` blocks and headings, tags removed and every
//!   line kept in place (so line numbers are the page's), is the TEXT:LIST
//!   layout of [`super::sounding`];
//! - NOAA IGRA version 2 station data: `#` header lines (station, year,
//!   month, day, hour, ...) each followed by its data lines in fixed
//!   columns (pressure Pa, geopotential height m, temperature tenths of °C,
//!   direction deg, speed tenths of m/s; -9999 and -8888 missing), put in
//!   height order (IGRA2 lists its wind-only height levels, type 3x, after
//!   the pressure levels); levels without a height are left out. A file
//!   with several soundings needs `pick`, matched against the header's
//!   date and hour `YYYY MM DD HH` (e.g. `2010 06 01 12`) or its whole text;
//! - CSV with a header row naming each column and its unit as
//!   `name_unit` (the University of Wyoming's TEXT:CSV: `pressure_hPa`,
//!   `geopotential height_m`, `temperature_C`, `wind direction_degree`,
//!   `wind speed_m/s`). Unit words are honoured (pressure hPa, mb, Pa;
//!   height m, km, ft; temperature C, K, F; speed m/s, kt, knot, knots;
//!   direction degree, deg) or refused by name; a needed column without a
//!   unit is refused; an empty or `NaN` field is missing. The height column
//!   must say `geopotential height` or `geometric height`;
//! - the SPC / SHARPpy sounding text ([`parse_spc_raw`], the format
//!   SHARPpy reads and its users trade, as in its SARS database and
//!   examples): a `%TITLE%` line, a title line (station, `YYMMDD/HHMM`),
//!   a header naming `LEVEL HGHT TEMP DWPT WDIR WSPD`, `%RAW%`, one
//!   comma-separated row per level in the header's order, `%END%` (what
//!   follows is ignored). Units are SHARPpy's: hPa, geopotential m, °C,
//!   deg from, kt; -9999 is missing;
//! - the two text layouts of [`super::sounding`] (Wyoming TEXT:LIST and
//!   whitespace columns).
//!
//! Every format ends in [`MeasuredProfile::from_parsed`]: the same-pressure
//! merge, the profile rules and the plausibility checks.

use serde_json::{json, Map, Value};

use super::json::parse_measured_json;
use super::measured::{
    direction_rule, printed_decimals, push_reader_warning, speed_rule, wind_components_m_s,
    GivenUnits, HeightKind, HeightUnit, LevelOrigin, MeasuredError, MeasuredLevel, MeasuredProfile,
    PressureUnit, SpeedUnit, TemperatureUnit, KELVIN_AT_ZERO_CELSIUS_K, PA_PER_HPA,
};
use super::sounding::{parse_sounding_text, parse_wyoming_text};
use crate::constants::{M_PER_FT, M_S_PER_KT};

/// Smallest IEM pressure that is the missing-value sentinel, hPa.
pub const IEM_MISSING_PRESSURE_HPA: f64 = 9999.0;

/// The formats [`parse_profile_text`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProfileFormat {
    /// chango's JSON levels body.
    JsonLevels,
    /// Iowa Environmental Mesonet RAOB JSON.
    IemRaobJson,
    /// A Wyoming TEXT:LIST HTML page.
    WyomingHtml,
    /// NOAA IGRA v2 station data.
    Igra2,
    /// CSV with `name_unit` headers.
    Csv,
    /// The SPC / SHARPpy `%TITLE%` ... `%RAW%` ... `%END%` text.
    SpcRaw,
    /// Wyoming TEXT:LIST text or whitespace columns.
    SoundingText,
}

impl ProfileFormat {
    /// The name used in provenance.
    pub fn name(self) -> &'static str {
        match self {
            ProfileFormat::JsonLevels => "json_levels",
            ProfileFormat::IemRaobJson => "iem_raob_json",
            ProfileFormat::WyomingHtml => "wyoming_text_list_html",
            ProfileFormat::Igra2 => "igra2",
            ProfileFormat::Csv => "csv",
            ProfileFormat::SpcRaw => "spc_raw",
            ProfileFormat::SoundingText => "sounding_text",
        }
    }
}

fn is_igra_header(line: &str) -> bool {
    let b = line.as_bytes();
    b.len() >= 26
        && b[0] == b'#'
        && b[1..12].iter().all(|c| c.is_ascii_alphanumeric())
        && b[12] == b' '
        && b[13..17].iter().all(|c| c.is_ascii_digit())
}

/// Which format `text` is in, from its content.
pub fn detect_format(text: &str) -> ProfileFormat {
    let t = text.trim_start();
    let first = t.lines().next().unwrap_or_default();
    if t.starts_with('{') {
        if t.contains("\"profiles\"") {
            ProfileFormat::IemRaobJson
        } else {
            ProfileFormat::JsonLevels
        }
    } else if t.starts_with('<') || t.to_ascii_uppercase().contains("<PRE>") {
        ProfileFormat::WyomingHtml
    } else if is_igra_header(first) {
        ProfileFormat::Igra2
    } else if first.trim() == "%TITLE%" || t.lines().any(|l| l.trim() == "%RAW%") {
        ProfileFormat::SpcRaw
    } else if !first.starts_with('#') && first.matches(',').count() >= 2 {
        ProfileFormat::Csv
    } else {
        ProfileFormat::SoundingText
    }
}

/// Read `text` in whichever format it is in; `pick` chooses one sounding
/// of a multi-sounding document (IEM: the station; IGRA2: the header).
///
/// # Errors
/// The format's errors, naming the line, level or field; a multi-sounding
/// document without (or with an unmatched) `pick`.
pub fn parse_profile_text(
    text: &str,
    pick: Option<&str>,
) -> Result<MeasuredProfile, MeasuredError> {
    let format = detect_format(text);
    let mut p = match format {
        ProfileFormat::JsonLevels => parse_measured_json(text),
        ProfileFormat::IemRaobJson => parse_iem_json(text, pick),
        ProfileFormat::WyomingHtml => parse_wyoming_html(text),
        ProfileFormat::Igra2 => parse_igra2(text, pick),
        ProfileFormat::Csv => parse_csv(text),
        ProfileFormat::SpcRaw => parse_spc_raw(text),
        ProfileFormat::SoundingText => parse_sounding_text(text),
    }?;
    if let Value::Object(m) = &mut p.provenance {
        m.insert("detected_format".into(), format.name().into());
        m.insert("sha256".into(), text_sha256(text).into());
    }
    Ok(p)
}

/// The SHA-256 of a sounding's text (its bytes as read), lowercase hex:
/// recorded in the provenance as `sha256`, so that a prepared environment
/// names the file it was prepared from.
pub fn text_sha256(text: &str) -> String {
    use sha2::{Digest, Sha256};
    Sha256::digest(text.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// One raw level in the units of its source, for [`finish`].
#[derive(Debug, Clone, Copy, Default)]
struct Raw {
    index: usize,
    line: Option<usize>,
    height: Option<f64>,
    pressure: Option<f64>,
    temperature: Option<f64>,
    direction_deg: Option<f64>,
    speed: Option<f64>,
}

/// Convert raw levels with `units` to SI, leave out those without a height
/// (recorded as `levels_without_height`), optionally sort by height, and
/// finish the profile.
fn finish(
    raws: Vec<Raw>,
    units: GivenUnits,
    kind: HeightKind,
    sort: bool,
    mut provenance: Map<String, Value>,
) -> Result<MeasuredProfile, MeasuredError> {
    let mut without_height = Vec::new();
    let mut half_wind: Vec<String> = Vec::new();
    let mut half_wind_index: Vec<usize> = Vec::new();
    let mut rows: Vec<(MeasuredLevel, LevelOrigin)> = Vec::with_capacity(raws.len());
    for r in raws {
        let err = |field: &str, rule: String| MeasuredError::level(r.index, r.line, field, rule);
        let Some(height) = r.height else {
            without_height.push(r.index);
            continue;
        };
        let height_m = match units.height {
            HeightUnit::M => height,
            HeightUnit::Ft => height * M_PER_FT,
            HeightUnit::Km => height * 1000.0,
        };
        let pressure_pa = r.pressure.map(|p| match units.pressure {
            PressureUnit::Pa => p,
            PressureUnit::HPa => p * PA_PER_HPA,
        });
        let temperature_k = r.temperature.map(|t| match units.temperature {
            TemperatureUnit::K => t,
            TemperatureUnit::C => t + KELVIN_AT_ZERO_CELSIUS_K,
            TemperatureUnit::F => (t - 32.0) / 1.8 + KELVIN_AT_ZERO_CELSIUS_K,
        });
        let (wind_north_m_s, wind_east_m_s) = match (r.direction_deg, r.speed) {
            (Some(dir), Some(speed)) => {
                let speed_m_s = match units.speed {
                    SpeedUnit::MS => speed,
                    SpeedUnit::Kt => speed * M_S_PER_KT,
                };
                if let Some(rule) = speed_rule(speed_m_s) {
                    return Err(err(
                        "wind_speed",
                        format!("{rule} ({} as given)", units.speed(speed_m_s)),
                    ));
                }
                if let Some(rule) = direction_rule(dir) {
                    return Err(err("wind_direction", rule));
                }
                let (n, e) = wind_components_m_s(speed_m_s, dir);
                (Some(n), Some(e))
            }
            (Some(_), None) | (None, Some(_)) => {
                half_wind.push(
                    r.line
                        .map_or_else(|| format!("level {}", r.index), |l| format!("line {l}")),
                );
                half_wind_index.push(r.index);
                (None, None)
            }
            (None, None) => (None, None),
        };
        rows.push((
            MeasuredLevel {
                height_m,
                pressure_pa,
                temperature_k,
                density_kg_m3: None,
                wind_north_m_s,
                wind_east_m_s,
            },
            LevelOrigin {
                index: r.index,
                line: r.line,
                units,
                pressure_decimals: r.pressure.map(printed_decimals),
                height_decimals: Some(printed_decimals(height)),
            },
        ));
    }
    if sort {
        let before: Vec<usize> = rows.iter().map(|r| r.1.index).collect();
        rows.sort_by(|a, b| a.0.height_m.total_cmp(&b.0.height_m));
        let moved = rows.iter().zip(&before).any(|(r, &i)| r.1.index != i);
        provenance.insert("sorted_by_height".into(), moved.into());
    }
    provenance.insert("levels_without_height".into(), json!(without_height));
    let mut provenance = Value::Object(provenance);
    if !half_wind.is_empty() {
        if let Value::Object(m) = &mut provenance {
            m.insert("levels_with_half_a_wind".into(), json!(half_wind_index));
        }
        push_reader_warning(
            &mut provenance,
            "half_missing_wind",
            format!(
                "{} give a wind direction without a speed or a speed without a direction: read as \
                 levels without a wind",
                half_wind.join(", ")
            ),
        );
    }
    let (levels, origin): (Vec<_>, Vec<_>) = rows.into_iter().unzip();
    MeasuredProfile::from_parsed(kind, levels, origin, provenance)
}

/// A JSON number, or `None` for null / NaN.
fn number(v: Option<&Value>) -> Option<f64> {
    v.and_then(Value::as_f64).filter(|x| x.is_finite())
}

/// Replace bare `NaN` values (not valid JSON, but what the IEM service
/// sends) by `null`, outside strings.
fn nan_to_null(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_string = false;
    let mut escaped = false;
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if in_string {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
        } else if c == '"' {
            in_string = true;
        } else if rest.starts_with("NaN") {
            out.push_str("null");
            rest = &rest[3..];
            continue;
        }
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    out
}

/// Parse an IEM RAOB JSON document (see the module docs).
///
/// # Errors
/// Not JSON of that shape, several stations and no (or no matching) `pick`,
/// or a level or profile rule.
pub fn parse_iem_json(text: &str, pick: Option<&str>) -> Result<MeasuredProfile, MeasuredError> {
    let doc: Value = serde_json::from_str(&nan_to_null(text)).map_err(|e| MeasuredError::Json {
        path: String::new(),
        message: format!("IEM RAOB JSON: {e}"),
    })?;
    let profiles = doc
        .get("profiles")
        .and_then(Value::as_array)
        .ok_or_else(|| MeasuredError::Json {
            path: "profiles".into(),
            message: "missing: an IEM RAOB document holds a `profiles` array".into(),
        })?;
    let station = |p: &Value| {
        p.get("station")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string()
    };
    let names: Vec<String> = profiles.iter().map(station).collect();
    let (k, chosen) = match pick {
        Some(s) => profiles
            .iter()
            .enumerate()
            .find(|(_, p)| station(p).eq_ignore_ascii_case(s))
            .ok_or_else(|| MeasuredError::Json {
                path: String::new(),
                message: format!(
                    "no station {s:?} in the IEM document (it holds {})",
                    names.join(", ")
                ),
            })?,
        None if profiles.len() == 1 => (0, &profiles[0]),
        None => {
            return Err(MeasuredError::Json {
                path: String::new(),
                message: format!(
                    "{} stations in the IEM document ({}): name one to pick",
                    profiles.len(),
                    names.join(", ")
                ),
            })
        }
    };
    let rows = chosen
        .get("profile")
        .and_then(Value::as_array)
        .ok_or_else(|| MeasuredError::Json {
            path: format!("profiles[{k}].profile"),
            message: "missing: the station's levels".into(),
        })?;
    let mut sentinel = Vec::new();
    let raws: Vec<Raw> = rows
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let pressure = number(r.get("pres"));
            let pressure = match pressure {
                Some(p) if p >= IEM_MISSING_PRESSURE_HPA => {
                    sentinel.push(i);
                    None
                }
                other => other,
            };
            Raw {
                index: i,
                line: None,
                height: number(r.get("hght")),
                pressure,
                temperature: number(r.get("tmpc")),
                direction_deg: number(r.get("drct")),
                speed: number(r.get("sknt")),
            }
        })
        .collect();
    let mut prov = Map::new();
    prov.insert("format".into(), ProfileFormat::IemRaobJson.name().into());
    prov.insert("station".into(), json!(station(chosen)));
    prov.insert(
        "valid".into(),
        chosen.get("valid").cloned().unwrap_or(Value::Null),
    );
    prov.insert("pressure_sentinel_levels".into(), json!(sentinel));
    let units = GivenUnits {
        height: HeightUnit::M,
        pressure: PressureUnit::HPa,
        temperature: TemperatureUnit::C,
        speed: SpeedUnit::Kt,
    };
    finish(raws, units, HeightKind::Geopotential, true, prov)
}

/// The text of a Wyoming HTML page's `<PRE>` blocks and headings, line for
/// line (other lines empty), tags removed and `&lt; &gt; &amp;` decoded.
pub fn html_pre_text(html: &str) -> String {
    let mut out = String::with_capacity(html.len());
    let (mut in_pre, mut in_heading) = (false, false);
    for line in html.lines() {
        let mut rest = line;
        let mut kept = String::new();
        while !rest.is_empty() {
            if let Some(tag_start) = rest.find('<') {
                if in_pre || in_heading {
                    kept.push_str(&rest[..tag_start]);
                }
                let after = &rest[tag_start + 1..];
                let Some(tag_end) = after.find('>') else {
                    break;
                };
                let tag = after[..tag_end].trim().to_ascii_uppercase();
                let name = tag.split_whitespace().next().unwrap_or_default();
                match name {
                    "PRE" => in_pre = true,
                    "/PRE" => in_pre = false,
                    "H1" | "H2" | "H3" => in_heading = true,
                    "/H1" | "/H2" | "/H3" => in_heading = false,
                    _ => {}
                }
                rest = &after[tag_end + 1..];
            } else {
                if in_pre || in_heading {
                    kept.push_str(rest);
                }
                rest = "";
            }
        }
        out.push_str(
            &kept
                .replace("&lt;", "<")
                .replace("&gt;", ">")
                .replace("&amp;", "&"),
        );
        out.push('\n');
    }
    out
}

/// Parse a Wyoming TEXT:LIST HTML page (see the module docs).
///
/// # Errors
/// As [`parse_wyoming_text`] on the page's `<PRE>` text.
pub fn parse_wyoming_html(html: &str) -> Result<MeasuredProfile, MeasuredError> {
    let mut p = parse_wyoming_text(&html_pre_text(html))?;
    if let Value::Object(m) = &mut p.provenance {
        m.insert("format".into(), ProfileFormat::WyomingHtml.name().into());
    }
    Ok(p)
}

/// The SPC / SHARPpy `%RAW%` columns read.
const SPC_COLUMNS: [&str; 5] = ["LEVEL", "HGHT", "TEMP", "WDIR", "WSPD"];

/// The SPC / SHARPpy missing value (printed -9999.00).
const SPC_MISSING: f64 = -9999.0;

/// Parse SPC / SHARPpy sounding text (see the module docs).
///
/// # Errors
/// No `%RAW%` line, a header without a needed column, a row with too few
/// values or an unreadable one (naming the line), or a profile rule.
pub fn parse_spc_raw(text: &str) -> Result<MeasuredProfile, MeasuredError> {
    let lines: Vec<&str> = text.lines().collect();
    let raw_at = lines
        .iter()
        .position(|l| l.trim() == "%RAW%")
        .ok_or_else(|| MeasuredError::UnknownLayout {
            rule: "SPC / SHARPpy text without a %RAW% line".into(),
        })?;
    // The header: the last line before %RAW% naming LEVEL and HGHT;
    // without one, SHARPpy's own order.
    let header = lines[..raw_at].iter().enumerate().rev().find(|(_, l)| {
        let t: Vec<&str> = l.split_whitespace().collect();
        t.contains(&"LEVEL") && t.contains(&"HGHT")
    });
    let names: Vec<String> = match header {
        Some((_, l)) => l.split_whitespace().map(str::to_string).collect(),
        None => ["LEVEL", "HGHT", "TEMP", "DWPT", "WDIR", "WSPD"]
            .iter()
            .map(|s| (*s).to_string())
            .collect(),
    };
    let mut at = [0usize; 5];
    for (k, col) in SPC_COLUMNS.iter().enumerate() {
        at[k] = names
            .iter()
            .position(|n| n == col)
            .ok_or_else(|| MeasuredError::Layout {
                line: header.map_or(raw_at + 1, |(i, _)| i + 1),
                rule: format!(
                    "the header names no {col} column (needs {})",
                    SPC_COLUMNS.join(", ")
                ),
            })?;
    }
    let title = lines[..raw_at].iter().map(|l| l.trim()).find(|l| {
        !l.is_empty() && !l.starts_with('%') && !l.starts_with('-') && !l.contains("LEVEL")
    });
    let mut raws = Vec::new();
    let mut end_line = None;
    for (j, line) in lines.iter().enumerate().skip(raw_at + 1) {
        let number = j + 1;
        let t = line.trim();
        if t == "%END%" {
            end_line = Some(number);
            break;
        }
        if t.is_empty() {
            continue;
        }
        let values: Vec<&str> = t.split(',').map(str::trim).collect();
        if values.len() < names.len() {
            return Err(MeasuredError::Layout {
                line: number,
                rule: format!(
                    "{} values, but the header names {} columns",
                    values.len(),
                    names.len()
                ),
            });
        }
        let mut v = [None; 5];
        for (k, &c) in at.iter().enumerate() {
            let x: f64 = values[c].parse().map_err(|_| {
                MeasuredError::level(
                    raws.len(),
                    Some(number),
                    SPC_COLUMNS[k],
                    format!("not a number: '{}'", values[c]),
                )
            })?;
            // -9999 (or a value printed from it) is missing.
            v[k] = (x.is_finite() && (x - SPC_MISSING).abs() > 0.5).then_some(x);
        }
        raws.push(Raw {
            index: raws.len(),
            line: Some(number),
            pressure: v[0],
            height: v[1],
            temperature: v[2],
            direction_deg: v[3],
            speed: v[4],
        });
    }
    let mut prov = Map::new();
    prov.insert("format".into(), ProfileFormat::SpcRaw.name().into());
    if let Some(t) = title {
        prov.insert("title".into(), json!(t));
        let mut words = t.split_whitespace();
        if let Some(station) = words.next() {
            prov.insert("station".into(), json!(station));
        }
        if let Some(time) = words.find(|w| w.len() == 11 && w.as_bytes()[6] == b'/') {
            prov.insert("observation_time".into(), json!(time));
        }
    }
    prov.insert("raw_line".into(), json!(raw_at + 1));
    prov.insert("end_line".into(), json!(end_line));
    let units = GivenUnits {
        height: HeightUnit::M,
        pressure: PressureUnit::HPa,
        temperature: TemperatureUnit::C,
        speed: SpeedUnit::Kt,
    };
    finish(raws, units, HeightKind::Geopotential, false, prov)
}

/// The month (1-12, UTC) a profile was released in, from what its reader
/// recorded: IEM's `valid` (ISO time), IGRA2's header (`YYYY MM DD HH`),
/// the `YYMMDD/HHMM` observation time of a Wyoming station block or an
/// SPC title, or a JSON body's supplied `release_time` (ISO). `None` when
/// the file does not say.
pub fn release_month(p: &MeasuredProfile) -> Option<u8> {
    let prov = &p.provenance;
    let month = |m: &str| m.parse::<u8>().ok().filter(|m| (1..=12).contains(m));
    let iso = |s: &str| s.get(5..7).and_then(month);
    if let Some(v) = prov.get("valid").and_then(Value::as_str) {
        return iso(v);
    }
    if prov.get("format").and_then(Value::as_str) == Some(ProfileFormat::Igra2.name()) {
        return prov
            .get("header")
            .and_then(Value::as_str)
            .and_then(|h| h.get(18..20))
            .and_then(month);
    }
    let yymmdd = prov
        .get("observation_time")
        .or_else(|| prov.get("station").and_then(|s| s.get("observation_time")))
        .and_then(Value::as_str);
    if let Some(t) = yymmdd {
        return t.get(2..4).and_then(month);
    }
    prov.get("supplied")
        .and_then(|s| s.get("release_time"))
        .and_then(Value::as_str)
        .and_then(iso)
}

/// A fixed-column IGRA2 field (1-based inclusive columns), `None` when
/// missing (-9999, -8888) or blank.
fn igra_field(line: &str, a: usize, b: usize) -> Result<Option<f64>, String> {
    let s = line.get(a - 1..b.min(line.len())).unwrap_or("").trim();
    if s.is_empty() {
        return Ok(None);
    }
    let v: i64 = s
        .parse()
        .map_err(|_| format!("columns {a}-{b}: not an integer: '{s}'"))?;
    Ok(if v == -9999 || v == -8888 {
        None
    } else {
        Some(v as f64)
    })
}

/// Parse NOAA IGRA v2 station data (see the module docs).
///
/// # Errors
/// No sounding, several and no (or no matching) `pick`, an unreadable
/// field, or a level or profile rule.
pub fn parse_igra2(text: &str, pick: Option<&str>) -> Result<MeasuredProfile, MeasuredError> {
    let lines: Vec<&str> = text.lines().collect();
    let headers: Vec<usize> = (0..lines.len())
        .filter(|&i| lines[i].starts_with('#'))
        .collect();
    let date = |i: usize| lines[i].get(13..26).unwrap_or("").to_string();
    let chosen = match pick {
        Some(s) => headers
            .iter()
            .copied()
            .find(|&i| date(i) == s.trim() || lines[i].trim() == s.trim())
            .ok_or_else(|| MeasuredError::UnknownLayout {
                rule: format!(
                    "no IGRA2 header matches {s:?} (headers: {})",
                    headers
                        .iter()
                        .map(|&i| date(i))
                        .collect::<Vec<_>>()
                        .join("; ")
                ),
            })?,
        None if headers.len() == 1 => headers[0],
        None => {
            return Err(MeasuredError::UnknownLayout {
                rule: format!(
                    "{} IGRA2 soundings in the file ({}): pick one by its header date and hour",
                    headers.len(),
                    headers
                        .iter()
                        .map(|&i| date(i))
                        .collect::<Vec<_>>()
                        .join("; ")
                ),
            })
        }
    };
    let end = headers
        .iter()
        .copied()
        .find(|&i| i > chosen)
        .unwrap_or(lines.len());
    let mut raws = Vec::new();
    for (index, j) in (chosen + 1..end).enumerate() {
        let line = lines[j];
        if line.trim().is_empty() {
            continue;
        }
        let f = |a, b| {
            igra_field(line, a, b).map_err(|rule| MeasuredError::Layout { line: j + 1, rule })
        };
        raws.push(Raw {
            index,
            line: Some(j + 1),
            pressure: f(10, 15)?,
            height: f(17, 21)?,
            temperature: f(23, 27)?.map(|t| t / 10.0),
            direction_deg: f(41, 45)?,
            speed: f(47, 51)?.map(|s| s / 10.0),
        });
    }
    let mut prov = Map::new();
    prov.insert("format".into(), ProfileFormat::Igra2.name().into());
    prov.insert("header".into(), json!(lines[chosen]));
    prov.insert("header_line".into(), json!(chosen + 1));
    let units = GivenUnits {
        height: HeightUnit::M,
        pressure: PressureUnit::Pa,
        temperature: TemperatureUnit::C,
        speed: SpeedUnit::MS,
    };
    finish(raws, units, HeightKind::Geopotential, true, prov)
}

/// Parse CSV with `name_unit` headers (see the module docs).
///
/// # Errors
/// A needed column missing, without a unit or with a refused unit; a row of
/// the wrong width or an unreadable value; a level or profile rule.
pub fn parse_csv(text: &str) -> Result<MeasuredProfile, MeasuredError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((h, header)) = lines.next() else {
        return Err(MeasuredError::UnknownLayout {
            rule: "empty CSV".into(),
        });
    };
    let layout = |rule: String| MeasuredError::Layout { line: h + 1, rule };
    let cols: Vec<(String, Option<String>)> = header
        .split(',')
        .map(|c| {
            let c = c.trim().trim_matches('"');
            match c.rsplit_once('_') {
                Some((name, unit)) => (
                    name.trim().to_ascii_lowercase(),
                    Some(unit.trim().to_string()),
                ),
                None => (c.to_ascii_lowercase(), None),
            }
        })
        .collect();
    let find = |names: &[&str]| cols.iter().position(|(n, _)| names.contains(&n.as_str()));
    let need = |names: &[&str], what: &str| {
        find(names).ok_or_else(|| {
            layout(format!(
                "no {what} column (looked for {})",
                names.join(" / ")
            ))
        })
    };
    let p_col = need(&["pressure"], "pressure")?;
    let (h_col, kind) = match (find(&["geopotential height"]), find(&["geometric height"])) {
        (Some(c), _) => (c, HeightKind::Geopotential),
        (None, Some(c)) => (c, HeightKind::Geometric),
        (None, None) => return Err(layout(
            "no height column: name it `geopotential height_<unit>` or `geometric height_<unit>`"
                .into(),
        )),
    };
    let t_col = need(&["temperature"], "temperature")?;
    let d_col = need(&["wind direction"], "wind direction")?;
    let s_col = need(&["wind speed"], "wind speed")?;
    let unit = |c: usize| -> Result<&str, MeasuredError> {
        cols[c].1.as_deref().ok_or_else(|| {
            layout(format!(
                "column `{}` states no unit (write `{}_<unit>`)",
                cols[c].0, cols[c].0
            ))
        })
    };
    let refuse = |c: usize, u: &str, ok: &str| {
        layout(format!(
            "column `{}`: unit '{u}' is not one this reader takes ({ok})",
            cols[c].0
        ))
    };
    let units = GivenUnits {
        pressure: match unit(p_col)? {
            "hPa" | "mb" | "mbar" => PressureUnit::HPa,
            "Pa" => PressureUnit::Pa,
            u => return Err(refuse(p_col, u, "hPa, mb, Pa")),
        },
        height: match unit(h_col)? {
            "m" => HeightUnit::M,
            "km" => HeightUnit::Km,
            "ft" => HeightUnit::Ft,
            u => return Err(refuse(h_col, u, "m, km, ft")),
        },
        temperature: match unit(t_col)? {
            "C" | "degC" => TemperatureUnit::C,
            "K" => TemperatureUnit::K,
            "F" | "degF" => TemperatureUnit::F,
            u => return Err(refuse(t_col, u, "C, K, F")),
        },
        speed: match unit(s_col)? {
            "m/s" => SpeedUnit::MS,
            "kt" | "knot" | "knots" => SpeedUnit::Kt,
            u => return Err(refuse(s_col, u, "m/s, kt, knot, knots")),
        },
    };
    match unit(d_col)? {
        "degree" | "deg" | "degrees" => {}
        u => return Err(refuse(d_col, u, "degree, deg")),
    }
    let mut raws = Vec::new();
    for (index, (j, line)) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != cols.len() {
            return Err(MeasuredError::Layout {
                line: j + 1,
                rule: format!(
                    "{} fields, but the header names {} columns",
                    fields.len(),
                    cols.len()
                ),
            });
        }
        let v = |c: usize| -> Result<Option<f64>, MeasuredError> {
            let s = fields[c];
            if s.is_empty() || s.eq_ignore_ascii_case("nan") {
                return Ok(None);
            }
            s.parse::<f64>().map(Some).map_err(|_| {
                MeasuredError::level(
                    index,
                    Some(j + 1),
                    cols[c].0.clone(),
                    format!("not a number: '{s}'"),
                )
            })
        };
        raws.push(Raw {
            index,
            line: Some(j + 1),
            pressure: v(p_col)?,
            height: v(h_col)?,
            temperature: v(t_col)?,
            direction_deg: v(d_col)?,
            speed: v(s_col)?,
        });
    }
    let mut prov = Map::new();
    prov.insert("format".into(), ProfileFormat::Csv.name().into());
    prov.insert("header".into(), json!(header));
    finish(raws, units, kind, false, prov)
}
