//! Radiosonde text layouts (MODEL.md §11's balloon release), read into a
//! [`MeasuredProfile`] with geopotential heights.
//!
//! Two layouts, both shipped under `data/soundings/` (provenance in
//! `data/README.md`):
//! - **University of Wyoming TEXT:LIST** ([`parse_wyoming_text`]): a title
//!   line, a dashed rule, a header of column names (`PRES HGHT TEMP DWPT
//!   RELH MIXR DRCT SKNT THTA THTE THTV`), a units line, a dashed rule, then
//!   fixed-width rows whose fields may be blank, then a "Station information
//!   and sounding indices" block. Columns are located by their header names;
//!   each column's span runs from the end of the previous name to the end
//!   of its own (the values are right-aligned under the names), and a blank
//!   span is a missing value. The table ends at the station block, whose
//!   identifier, number, time, latitude, longitude and elevation go into the
//!   provenance; the indices are ignored.
//! - **Whitespace columns** ([`parse_whitespace_columns_text`], the Iowa
//!   Environmental Mesonet RAOB export): `#` comment lines (kept in the
//!   provenance), a header line naming the columns (possibly itself behind a
//!   `#`), whitespace-separated values, `NaN` for a missing value.
//!
//! Units are fixed by the layouts: PRES hPa, HGHT geopotential m above mean
//! sea level, TEMP deg C, DRCT deg (FROM, clockwise from north), SKNT knots.
//! Where a file states its units (Wyoming's units line; a `NAME[unit]`
//! comment in the whitespace layout) they are checked, and a file stating
//! others is refused rather than misread. Other columns (DWPT, RELH, ...)
//! are ignored.
//!
//! Choices where MODEL.md is silent:
//! - Two reports at the same pressure are merged by MODEL.md §11's rule
//!   (and chango's extension of it, [`super::measured::merge_same_pressure`]):
//!   Wyoming lists repeat a level where a wind level reported at a round
//!   height in feet (15 240 m = 50 000 ft) coincides with a temperature or
//!   mandatory level (15 237 m at 115.0 hPa). Any other height that fails
//!   to increase is refused.
//! - A row with a direction but no speed, or a speed but no direction, is
//!   missing data, not implausible data: a level without a wind, its line
//!   recorded as `lines_with_half_a_wind` and warned about
//!   (`half_missing_wind`).
//! - A row without a height is left out (it cannot be placed on the
//!   altitude axis) and its line recorded as `lines_without_height`.

use serde_json::{json, Map, Value};

use super::measured::{
    direction_rule, printed_decimals, push_reader_warning, speed_rule, wind_components_m_s,
    GivenUnits, HeightKind, HeightUnit, LevelOrigin, MeasuredError, MeasuredLevel, MeasuredProfile,
    PressureUnit, SpeedUnit, TemperatureUnit, KELVIN_AT_ZERO_CELSIUS_K, PA_PER_HPA,
};
use crate::constants::M_S_PER_KT;

/// The text layouts [`parse_sounding_text`] recognises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SoundingLayout {
    /// University of Wyoming TEXT:LIST (fixed-width columns, blank = missing).
    WyomingTextList,
    /// Whitespace-separated columns with `#` comments, `NaN` = missing.
    WhitespaceColumns,
}

impl SoundingLayout {
    /// The name used in provenance.
    pub fn name(self) -> &'static str {
        match self {
            SoundingLayout::WyomingTextList => "wyoming_text_list",
            SoundingLayout::WhitespaceColumns => "whitespace_columns",
        }
    }
}

/// The columns read, in this order everywhere below.
const COLUMNS: [&str; 5] = ["PRES", "HGHT", "TEMP", "DRCT", "SKNT"];
const PRES: usize = 0;
const HGHT: usize = 1;
const TEMP: usize = 2;
const DRCT: usize = 3;
const SKNT: usize = 4;

/// Accepted spellings of each column's unit.
const UNITS: [&[&str]; 5] = [
    &["hPa", "mb"],
    &["m"],
    &["C"],
    &["deg"],
    &["knot", "knots", "kt"],
];

const STATION_BLOCK: &str = "Station information";

/// One data row as text: the line and the five fields (`None` = missing).
struct RawRow {
    line: usize,
    fields: [Option<String>; 5],
}

/// The tokens of a header line naming PRES and HGHT, and whether the line
/// is behind a `#`.
fn header_tokens(line: &str) -> Option<(bool, Vec<&str>)> {
    let t = line.trim_start();
    let (commented, rest) = match t.strip_prefix('#') {
        Some(rest) => (true, rest),
        None => (false, t),
    };
    let tokens: Vec<&str> = rest.split_whitespace().collect();
    (tokens.contains(&"PRES") && tokens.contains(&"HGHT")).then_some((commented, tokens))
}

fn find_header(lines: &[&str]) -> Result<usize, MeasuredError> {
    lines
        .iter()
        .position(|l| header_tokens(l).is_some())
        .ok_or_else(|| MeasuredError::UnknownLayout {
            rule: "no header line naming the columns PRES and HGHT".into(),
        })
}

fn is_rule_line(line: &str) -> bool {
    let t = line.trim();
    !t.is_empty() && t.chars().all(|c| c == '-')
}

/// Which layout `text` is in: a header behind `#`, or one not followed two
/// lines on by a dashed rule, is the whitespace layout; a bare header with
/// a units line and a dashed rule under it is Wyoming's.
///
/// # Errors
/// [`MeasuredError::UnknownLayout`] if no line names PRES and HGHT.
pub fn detect_sounding_layout(text: &str) -> Result<SoundingLayout, MeasuredError> {
    let lines: Vec<&str> = text.lines().collect();
    let i = find_header(&lines)?;
    let commented = header_tokens(lines[i]).is_some_and(|(c, _)| c);
    if !commented && lines.get(i + 2).is_some_and(|l| is_rule_line(l)) {
        Ok(SoundingLayout::WyomingTextList)
    } else {
        Ok(SoundingLayout::WhitespaceColumns)
    }
}

/// Parse sounding text in either known layout ([`detect_sounding_layout`]).
///
/// # Errors
/// An unknown layout, or the first layout or level rule broken (with its
/// line).
pub fn parse_sounding_text(text: &str) -> Result<MeasuredProfile, MeasuredError> {
    match detect_sounding_layout(text)? {
        SoundingLayout::WyomingTextList => parse_wyoming_text(text),
        SoundingLayout::WhitespaceColumns => parse_whitespace_columns_text(text),
    }
}

/// Index in `names` of each of [`COLUMNS`], or the layout error naming the
/// missing one.
fn locate_columns(names: &[&str], header_line: usize) -> Result<[usize; 5], MeasuredError> {
    let mut at = [0; 5];
    for (k, col) in COLUMNS.iter().enumerate() {
        let mut hits = names
            .iter()
            .enumerate()
            .filter(|(_, n)| *n == col)
            .map(|(i, _)| i);
        at[k] = hits.next().ok_or_else(|| MeasuredError::Layout {
            line: header_line,
            rule: format!(
                "the header names no {col} column (needs {})",
                COLUMNS.join(", ")
            ),
        })?;
        if hits.next().is_some() {
            return Err(MeasuredError::Layout {
                line: header_line,
                rule: format!("the header names {col} twice"),
            });
        }
    }
    Ok(at)
}

fn check_unit(column: usize, unit: &str, line: usize) -> Result<(), MeasuredError> {
    if UNITS[column].contains(&unit) {
        Ok(())
    } else {
        Err(MeasuredError::Layout {
            line,
            rule: format!(
                "{} is stated in '{unit}'; this reader takes {} only",
                COLUMNS[column],
                UNITS[column].join(" or ")
            ),
        })
    }
}

/// Character spans (start, end) and names of the whitespace-separated
/// tokens of a line.
fn token_spans(chars: &[char]) -> Vec<(usize, usize, String)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, c) in chars.iter().enumerate() {
        match (c.is_whitespace(), start) {
            (false, None) => start = Some(i),
            (true, Some(s)) => {
                out.push((s, i, chars[s..i].iter().collect()));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, chars.len(), chars[s..].iter().collect()));
    }
    out
}

/// The trimmed text of `chars[a..b]` (clipped to the line), `None` if blank.
fn span_text(chars: &[char], (a, b): (usize, usize)) -> Option<String> {
    let (a, b) = (a.min(chars.len()), b.min(chars.len()));
    let s: String = chars[a..b].iter().collect();
    let s = s.trim();
    (!s.is_empty()).then(|| s.to_string())
}

/// Parse University of Wyoming TEXT:LIST text (see the module docs).
///
/// # Errors
/// A missing column, a unit other than the layout's, an unreadable value,
/// or any profile rule, naming the line.
pub fn parse_wyoming_text(text: &str) -> Result<MeasuredProfile, MeasuredError> {
    let lines: Vec<&str> = text.lines().collect();
    let h = find_header(&lines)?;
    let header_line = h + 1;
    let header: Vec<char> = lines[h].chars().collect();
    if lines[h].trim_start().starts_with('#') {
        return Err(MeasuredError::Layout {
            line: header_line,
            rule: "a Wyoming TEXT:LIST header is not behind '#' (this is the whitespace-column layout)".into(),
        });
    }
    let tokens = token_spans(&header);
    let names: Vec<&str> = tokens.iter().map(|(_, _, n)| n.as_str()).collect();
    let at = locate_columns(&names, header_line)?;
    // Right-aligned fields: column k spans from the end of name k-1 to the
    // end of name k.
    let spans: Vec<(usize, usize)> = tokens
        .iter()
        .enumerate()
        .map(|(k, &(_, end, _))| (if k == 0 { 0 } else { tokens[k - 1].1 }, end))
        .collect();
    let last_end = tokens.last().map_or(0, |t| t.1);

    let units_line = lines.get(h + 1).ok_or_else(|| MeasuredError::Layout {
        line: header_line,
        rule: "the header is not followed by a units line".into(),
    })?;
    let units_chars: Vec<char> = units_line.chars().collect();
    let mut units = Map::new();
    for (k, &c) in at.iter().enumerate() {
        let unit = span_text(&units_chars, spans[c]).unwrap_or_default();
        check_unit(k, &unit, h + 2)?;
        units.insert(COLUMNS[k].into(), unit.into());
    }
    if !lines.get(h + 2).is_some_and(|l| is_rule_line(l)) {
        return Err(MeasuredError::Layout {
            line: h + 3,
            rule: "expected a dashed rule under the units line".into(),
        });
    }

    let mut rows = Vec::new();
    let mut block_start = None;
    for (j, line) in lines.iter().enumerate().skip(h + 3) {
        let number = j + 1;
        if line.trim_start().starts_with(STATION_BLOCK) {
            block_start = Some(j);
            break;
        }
        if line.trim().is_empty() {
            continue;
        }
        let chars: Vec<char> = line.chars().collect();
        if let Some(extra) = span_text(&chars, (last_end, chars.len())) {
            return Err(MeasuredError::Layout {
                line: number,
                rule: format!("text '{extra}' lies beyond the last header column"),
            });
        }
        let mut fields: [Option<String>; 5] = Default::default();
        for (k, &c) in at.iter().enumerate() {
            fields[k] = span_text(&chars, spans[c]);
        }
        rows.push(RawRow {
            line: number,
            fields,
        });
    }

    let mut provenance = Map::new();
    provenance.insert(
        "format".into(),
        SoundingLayout::WyomingTextList.name().into(),
    );
    if let Some(title) = lines[..h]
        .iter()
        .map(|l| l.trim())
        .find(|l| !l.is_empty() && !is_rule_line(l))
    {
        provenance.insert("title".into(), title.into());
    }
    provenance.insert("header_line".into(), header_line.into());
    provenance.insert("units".into(), Value::Object(units));
    if let Some(b) = block_start {
        provenance.insert(
            "station".into(),
            Value::Object(station_block(&lines[b + 1..])),
        );
        provenance.insert("ignored_from_line".into(), (b + 1).into());
    }
    rows_to_profile(rows, provenance)
}

/// The station fields of a Wyoming "Station information and sounding
/// indices" block.
fn station_block(lines: &[&str]) -> Map<String, Value> {
    const KEYS: [(&str, &str, bool); 6] = [
        ("Station identifier", "identifier", false),
        ("Station number", "number", false),
        ("Observation time", "observation_time", false),
        ("Station latitude", "latitude_deg", true),
        ("Station longitude", "longitude_deg", true),
        ("Station elevation", "elevation_m", true),
    ];
    let mut out = Map::new();
    for line in lines {
        let Some((key, value)) = line.split_once(':') else {
            continue;
        };
        let (key, value) = (key.trim(), value.trim());
        if let Some((_, name, numeric)) = KEYS.iter().find(|(k, _, _)| *k == key) {
            let v = match value.parse::<f64>() {
                Ok(x) if *numeric && x.is_finite() => json!(x),
                _ => json!(value),
            };
            out.insert((*name).into(), v);
        }
    }
    out
}

/// `NAME[unit, ...]` units stated in a comment, for the read columns.
fn bracket_units(comment: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (k, col) in COLUMNS.iter().enumerate() {
        let key = format!("{col}[");
        if let Some(start) = comment.find(&key) {
            let rest = &comment[start + key.len()..];
            if let Some(end) = rest.find(']') {
                let unit = rest[..end].split(',').next().unwrap_or_default().trim();
                out.push((k, unit.to_string()));
            }
        }
    }
    out
}

/// Parse whitespace-column text (see the module docs).
///
/// # Errors
/// A missing column, a stated unit other than the layout's, a row with the
/// wrong number of values, an unreadable value, or any profile rule, naming
/// the line.
pub fn parse_whitespace_columns_text(text: &str) -> Result<MeasuredProfile, MeasuredError> {
    let lines: Vec<&str> = text.lines().collect();
    let h = find_header(&lines)?;
    let header_line = h + 1;
    let (_, names) = header_tokens(lines[h]).ok_or_else(|| MeasuredError::UnknownLayout {
        rule: "no header line naming the columns PRES and HGHT".into(),
    })?;
    let at = locate_columns(&names, header_line)?;

    let mut comments = Vec::new();
    let mut units = Map::new();
    let mut rows = Vec::new();
    for (j, line) in lines.iter().enumerate() {
        let number = j + 1;
        let t = line.trim();
        if j == h || t.is_empty() {
            continue;
        }
        if t.starts_with('#') {
            comments.push(Value::from(line.trim_end()));
            for (k, unit) in bracket_units(t) {
                check_unit(k, &unit, number)?;
                units.insert(COLUMNS[k].into(), unit.into());
            }
            continue;
        }
        if j < h {
            return Err(MeasuredError::Layout {
                line: number,
                rule: "data before the header line".into(),
            });
        }
        let values: Vec<&str> = t.split_whitespace().collect();
        if values.len() != names.len() {
            return Err(MeasuredError::Layout {
                line: number,
                rule: format!(
                    "{} values, but the header names {} columns",
                    values.len(),
                    names.len()
                ),
            });
        }
        let mut fields: [Option<String>; 5] = Default::default();
        for (k, &c) in at.iter().enumerate() {
            let v = values[c];
            fields[k] = (!v.eq_ignore_ascii_case("nan")).then(|| v.to_string());
        }
        rows.push(RawRow {
            line: number,
            fields,
        });
    }

    let mut provenance = Map::new();
    provenance.insert(
        "format".into(),
        SoundingLayout::WhitespaceColumns.name().into(),
    );
    provenance.insert("comments".into(), Value::Array(comments));
    provenance.insert("header_line".into(), header_line.into());
    provenance.insert("units_stated".into(), Value::Object(units));
    rows_to_profile(rows, provenance)
}

/// Convert rows to levels (hPa x 100, deg C + 273.15, kt x 1852/3600,
/// direction to components); rows without a height are left out (recorded
/// in the provenance); then the same-pressure merge, the profile rules and
/// the plausibility checks ([`MeasuredProfile::from_parsed`]).
fn rows_to_profile(
    rows: Vec<RawRow>,
    mut provenance: Map<String, Value>,
) -> Result<MeasuredProfile, MeasuredError> {
    let mut levels: Vec<MeasuredLevel> = Vec::with_capacity(rows.len());
    let mut origin: Vec<LevelOrigin> = Vec::with_capacity(rows.len());
    let mut without_height = Vec::new();
    let mut half_wind = Vec::new();
    let units = GivenUnits {
        height: HeightUnit::M,
        pressure: PressureUnit::HPa,
        temperature: TemperatureUnit::C,
        speed: SpeedUnit::Kt,
    };
    for (index, row) in rows.iter().enumerate() {
        let err =
            |k: usize, rule: String| MeasuredError::level(index, Some(row.line), COLUMNS[k], rule);
        let mut value = [None; 5];
        for (k, field) in row.fields.iter().enumerate() {
            if let Some(s) = field {
                let v: f64 = s
                    .parse()
                    .map_err(|_| err(k, format!("not a number: '{s}'")))?;
                value[k] = Some(v);
            }
        }
        let Some(height_m) = value[HGHT] else {
            without_height.push(row.line);
            continue;
        };
        let (wind_north_m_s, wind_east_m_s) = match (value[DRCT], value[SKNT]) {
            (Some(dir), Some(speed_kt)) => {
                let speed_m_s = speed_kt * M_S_PER_KT;
                if let Some(rule) = speed_rule(speed_m_s) {
                    return Err(err(SKNT, format!("{rule} ({speed_kt} kt as given)")));
                }
                if let Some(rule) = direction_rule(dir) {
                    return Err(err(DRCT, rule));
                }
                let (n, e) = wind_components_m_s(speed_m_s, dir);
                (Some(n), Some(e))
            }
            (Some(_), None) | (None, Some(_)) => {
                half_wind.push(row.line);
                (None, None)
            }
            (None, None) => (None, None),
        };
        levels.push(MeasuredLevel {
            height_m,
            pressure_pa: value[PRES].map(|p| p * PA_PER_HPA),
            temperature_k: value[TEMP].map(|t| t + KELVIN_AT_ZERO_CELSIUS_K),
            density_kg_m3: None,
            wind_north_m_s,
            wind_east_m_s,
        });
        origin.push(LevelOrigin {
            index,
            line: Some(row.line),
            units,
            pressure_decimals: value[PRES].map(printed_decimals),
            height_decimals: Some(printed_decimals(height_m)),
        });
    }
    provenance.insert(
        "heights".into(),
        "geopotential metres above mean sea level (radiosonde)".into(),
    );
    provenance.insert("rows_read".into(), rows.len().into());
    if let (Some(first), Some(last)) = (rows.first(), rows.last()) {
        provenance.insert("data_lines".into(), json!([first.line, last.line]));
    }
    provenance.insert("lines_without_height".into(), json!(without_height));
    let mut provenance = Value::Object(provenance);
    if !half_wind.is_empty() {
        if let Value::Object(m) = &mut provenance {
            m.insert("lines_with_half_a_wind".into(), json!(half_wind));
        }
        let lines: Vec<String> = half_wind.iter().map(ToString::to_string).collect();
        push_reader_warning(
            &mut provenance,
            "half_missing_wind",
            format!(
                "line(s) {} give a wind direction without a speed or a speed without a direction: \
                 read as levels without a wind",
                lines.join(", ")
            ),
        );
    }
    MeasuredProfile::from_parsed(HeightKind::Geopotential, levels, origin, provenance)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use rstest::rstest;

    const BOISE: &str = include_str!("../../../data/soundings/wyoming_BOI_72681_2010120912Z.txt");
    const TAMPA: &str = include_str!("../../../data/soundings/iem_raob_KTBW_1999050400Z.txt");

    /// Expected SI values of a level from the raw text's units.
    fn check_level(
        l: &MeasuredLevel,
        pres_hpa: f64,
        hght_m: f64,
        temp_c: f64,
        drct_deg: f64,
        sknt_kt: f64,
    ) {
        // Each value is one conversion (x 100, + 273.15, x 1852/3600 and a
        // cos/sin) from the printed one, so 1e-9 in its unit holds with a
        // wide margin over round-off.
        assert_abs_diff_eq!(l.height_m, hght_m, epsilon = 1e-9);
        assert_abs_diff_eq!(l.pressure_pa.unwrap(), pres_hpa * 100.0, epsilon = 1e-9);
        assert_abs_diff_eq!(l.temperature_k.unwrap(), temp_c + 273.15, epsilon = 1e-9);
        let v = sknt_kt * 1852.0 / 3600.0;
        let d = drct_deg.to_radians();
        assert_abs_diff_eq!(l.wind_north_m_s.unwrap(), -v * d.cos(), epsilon = 1e-9);
        assert_abs_diff_eq!(l.wind_east_m_s.unwrap(), -v * d.sin(), epsilon = 1e-9);
    }

    #[test]
    fn layouts_are_detected() {
        assert_eq!(
            detect_sounding_layout(BOISE),
            Ok(SoundingLayout::WyomingTextList)
        );
        assert_eq!(
            detect_sounding_layout(TAMPA),
            Ok(SoundingLayout::WhitespaceColumns)
        );
        assert!(matches!(
            detect_sounding_layout("hello\nworld"),
            Err(MeasuredError::UnknownLayout { .. })
        ));
    }

    #[test]
    fn boise_wyoming_list() {
        let p = parse_sounding_text(BOISE).unwrap();
        assert_eq!(p.height_kind, HeightKind::Geopotential);
        // Data rows are lines 7..=140 (134 rows); lines 77 (115.0 hPa at
        // 15237 m, under line 76's 115.0 hPa at 15240 m = 50 000 ft) and 123
        // (20.0 hPa at 26210 m, under 26213 m = 86 000 ft) repeat a level:
        // each pair is one level at the lower report's height (rows 70 and
        // 116, 0-based), the round-feet wind report folded in; lines 7-8
        // (1000 and 925 hPa, heights only, below the 874 m surface) are
        // dropped (issue 26).
        assert_eq!(p.levels.len(), 130);
        assert_eq!(
            p.provenance["dropped_below_surface"]
                .as_array()
                .map(Vec::len),
            Some(2)
        );
        assert_eq!(
            p.provenance["same_pressure_merged"],
            json!([{"kept": 70, "folded": 69}, {"kept": 116, "folded": 115}])
        );
        assert!(p
            .levels
            .iter()
            .any(|l| (l.height_m - 15_237.0).abs() < 1e-9));
        assert!(!p
            .levels
            .iter()
            .any(|l| (l.height_m - 15_240.0).abs() < 1e-9));
        assert_eq!(p.provenance["rows_read"], 134);
        // Lines 7-8 (1000 and 925 hPa, below the 874 m station) carried only
        // PRES and HGHT and are dropped; line 140 has no wind; every other
        // row is complete.
        assert_eq!(p.complete_level_count(), 129);
        assert_eq!(
            p.provenance["dropped_below_surface"][0]["height_m"],
            json!(185.0)
        );
        assert_abs_diff_eq!(p.levels[0].height_m, 874.0, epsilon = 1e-9);
        let complete: Vec<&MeasuredLevel> = p.levels.iter().filter(|l| l.is_complete()).collect();
        // Line 9: "  919.0    874   -0.1   -0.2     99   4.12    240      3 ..."
        check_level(complete[0], 919.0, 874.0, -0.1, 240.0, 3.0);
        // Line 139: "    7.7  32309  -56.1 ...  310     20  871.6 ..."
        check_level(
            complete[complete.len() - 1],
            7.7,
            32309.0,
            -56.1,
            310.0,
            20.0,
        );
        // Line 140: "    7.5  32485  -56.9   (no DRCT, SKNT)" is the top level.
        let top = p.levels[p.levels.len() - 1];
        assert_abs_diff_eq!(top.height_m, 32_485.0, epsilon = 1e-9);
        assert_abs_diff_eq!(top.temperature_k.unwrap(), 273.15 - 56.9, epsilon = 1e-9);
        assert!(!top.has_wind());
        // The station block (lines 141-167) is provenance, not levels.
        assert_eq!(p.provenance["ignored_from_line"], 141);
        assert_eq!(p.provenance["station"]["identifier"], "BOI");
        assert_eq!(p.provenance["station"]["number"], "72681");
        assert_eq!(p.provenance["station"]["observation_time"], "101209/1200");
        assert_eq!(p.provenance["station"]["latitude_deg"], json!(43.56));
        assert_eq!(p.provenance["station"]["longitude_deg"], json!(-116.21));
        assert_eq!(p.provenance["station"]["elevation_m"], json!(874.0));
        assert_eq!(
            p.provenance["title"],
            "72681 BOI Boise Observations at 12Z 09 Dec 2010"
        );
    }

    #[test]
    fn tampa_whitespace_columns() {
        let p = parse_sounding_text(TAMPA).unwrap();
        // Data rows are lines 4..=179.
        assert_eq!(p.levels.len(), 176);
        assert_eq!(p.provenance["same_pressure_merged"], json!([]));
        // 97 rows have TEMP NaN (e.g. line 6: "981.3 286 NaN NaN 293 14");
        // line 179 has DRCT, SKNT NaN; 176 - 97 - 1 = 78 complete.
        assert_eq!(p.complete_level_count(), 78);
        // Line 4: "  1012.6      13    23.8    16.5     270       4"
        check_level(&p.levels[0], 1012.6, 13.0, 23.8, 270.0, 4.0);
        // Line 6: a level with wind but no temperature.
        let l2 = p.levels[2];
        assert_eq!(l2.temperature_k, None);
        assert!(l2.has_wind());
        assert_abs_diff_eq!(l2.height_m, 286.0, epsilon = 1e-9);
        // Line 176: "     9.0   31835   -36.4   -67.7      73       7" is the
        // last complete level; line 179 "8.0 32653 -35.2 -66.9 NaN NaN" the top.
        let complete: Vec<&MeasuredLevel> = p.levels.iter().filter(|l| l.is_complete()).collect();
        check_level(complete[complete.len() - 1], 9.0, 31835.0, -36.4, 73.0, 7.0);
        let top = p.levels[175];
        assert_abs_diff_eq!(top.height_m, 32_653.0, epsilon = 1e-9);
        assert!(!top.has_wind());
        let comments = p.provenance["comments"].as_array().unwrap();
        assert_eq!(comments.len(), 2);
        assert!(comments[0].as_str().unwrap().starts_with("# Station KTBW"));
        assert_eq!(p.provenance["units_stated"]["HGHT"], "m");
        assert_eq!(p.provenance["units_stated"]["SKNT"], "knot");
    }

    const MINI_WYOMING: &str = "\
-----------------------------------------------------------------------------
   PRES   HGHT   TEMP   DWPT   RELH   MIXR   DRCT   SKNT   THTA   THTE   THTV
    hPa     m      C      C      %    g/kg    deg   knot     K      K      K
-----------------------------------------------------------------------------
 1000.0     34   10.0    5.0     70   5.00    180     10  283.2  297.0  284.0
  900.0    900    5.0    1.0     70   4.00    270     20  288.0  300.0  289.0
";

    #[test]
    fn half_a_wind_is_no_wind_with_a_warning() {
        // A speed without a direction: missing data, not implausible data.
        let text = MINI_WYOMING.replacen("    270     20", "           20", 1);
        let p = parse_wyoming_text(&format!(
            "{text}  800.0   1800    0.0   -4.0     70   3.00    280     30  290.0  301.0  291.0\n"
        ))
        .unwrap();
        assert!(!p.levels[1].has_wind());
        assert_eq!(p.provenance["lines_with_half_a_wind"], json!([6]));
        let w = crate::environment::warnings::profile_warnings(&p);
        assert!(w
            .iter()
            .any(|w| w.code == "half_missing_wind" && w.message.contains("line(s) 6")));
    }

    #[test]
    fn a_minimal_wyoming_list_parses() {
        let p = parse_wyoming_text(MINI_WYOMING).unwrap();
        assert_eq!(p.levels.len(), 2);
        check_level(&p.levels[1], 900.0, 900.0, 5.0, 270.0, 20.0);
        assert!(p.provenance.get("station").is_none());
    }

    #[rstest]
    // Heights out of order: the second row's 900 m becomes 20 m.
    #[case::unsorted(("  900.0    900", "  900.0     20"), 6, "HGHT", "strictly increasing")]
    #[case::garbage(("900    5.0", "900    x.0"), 6, "TEMP", "not a number")]
    #[case::fast_wind(("    270     20", "    270    400"), 6, "SKNT", "at most 150")]
    #[case::bad_direction(("    270     20", "    370     20"), 6, "DRCT", "[0, 360]")]
    #[case::negative_pressure(("  900.0    900", " -900.0    900"), 6, "PRES", "> 0")]
    fn wyoming_errors_name_line_and_column(
        #[case] edit: (&str, &str),
        #[case] line: usize,
        #[case] column: &str,
        #[case] rule: &str,
    ) {
        let text = MINI_WYOMING.replacen(edit.0, edit.1, 1);
        assert_ne!(text, MINI_WYOMING);
        let e = parse_wyoming_text(&text).unwrap_err();
        let s = e.to_string();
        assert!(
            matches!(&e, MeasuredError::Level { line: Some(l), .. } if *l == line),
            "{s}"
        );
        assert!(s.contains(rule), "{s}");
        // Parse errors name the column; profile-rule errors the SI field.
        let si = match column {
            "HGHT" => "height_m",
            "PRES" => "pressure_pa",
            c => c,
        };
        assert!(s.contains(&format!(") {si}: ")), "{s}");
    }

    #[test]
    fn wyoming_units_are_checked() {
        let text = MINI_WYOMING.replacen("   knot", "    m/s", 1);
        let e = parse_wyoming_text(&text).unwrap_err();
        assert!(matches!(&e, MeasuredError::Layout { line: 3, .. }), "{e}");
        assert!(e.to_string().contains("SKNT"), "{e}");
    }

    #[test]
    fn a_missing_column_is_named() {
        let text = MINI_WYOMING.replacen("   SKNT", "   SPED", 1);
        let e = parse_wyoming_text(&text).unwrap_err();
        assert!(matches!(&e, MeasuredError::Layout { line: 2, .. }), "{e}");
        assert!(e.to_string().contains("no SKNT column"), "{e}");
    }

    const MINI_COLUMNS: &str = "\
# test
# columns: PRES[hPa] HGHT[m, geopotential] TEMP[C] DWPT[C] DRCT[deg] SKNT[knot]
   PRES    HGHT    TEMP    DWPT    DRCT    SKNT
  1000.0     100    10.0     5.0     180      10
   900.0     900     NaN     NaN     270      20
   800.0    1900     0.0    -5.0     270      20
";

    #[test]
    fn whitespace_columns_with_a_bare_header() {
        assert_eq!(
            detect_sounding_layout(MINI_COLUMNS),
            Ok(SoundingLayout::WhitespaceColumns)
        );
        let p = parse_sounding_text(MINI_COLUMNS).unwrap();
        assert_eq!(p.levels.len(), 3);
        assert_eq!(p.levels[1].temperature_k, None);
        assert_eq!(p.complete_level_count(), 2);
    }

    #[rstest]
    #[case::unsorted(("   800.0    1900", "   800.0     800"), "height_m", "strictly increasing")]
    #[case::infinite(("     0.0    -5.0", "     inf    -5.0"), "temperature_k", "finite")]
    #[case::fast_wind(("     270      20\n   800", "     270     400\n   800"), "SKNT", "at most 150")]
    fn whitespace_errors_name_line_and_column(
        #[case] edit: (&str, &str),
        #[case] field: &str,
        #[case] rule: &str,
    ) {
        let text = MINI_COLUMNS.replacen(edit.0, edit.1, 1);
        assert_ne!(text, MINI_COLUMNS);
        let e = parse_sounding_text(&text).unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("line "), "{s}");
        assert!(s.contains(&format!(") {field}: ")), "{s}");
        assert!(s.contains(rule), "{s}");
    }

    #[test]
    fn a_row_without_a_height_is_left_out_and_recorded() {
        let text = MINI_COLUMNS.replacen("     900     NaN", "     NaN     NaN", 1);
        let p = parse_sounding_text(&text).unwrap();
        assert_eq!(p.levels.len(), 2);
        assert_eq!(p.provenance["lines_without_height"], json!([5]));
        // The levels keep their rows' indices as given.
        assert_eq!(p.origin[1].index, 2);
        assert_eq!(p.origin[1].line, Some(6));
    }

    #[test]
    fn whitespace_rows_must_match_the_header() {
        let text = MINI_COLUMNS.replacen("     5.0     180", "     180", 1);
        let e = parse_sounding_text(&text).unwrap_err();
        assert!(matches!(&e, MeasuredError::Layout { line: 4, .. }), "{e}");
        let text = MINI_COLUMNS.replacen("HGHT[m, geopotential]", "HGHT[ft]", 1);
        let e = parse_sounding_text(&text).unwrap_err();
        assert!(matches!(&e, MeasuredError::Layout { line: 2, .. }), "{e}");
    }

    #[test]
    fn nothing_panics_on_odd_text() {
        for text in [
            "",
            "PRES HGHT",
            "PRES HGHT\n",
            "PRES HGHT\nhPa m\n----\n",
            "   PRES   HGHT\n    hPa     m\n------\n  é100.0  ü",
            "# PRES HGHT TEMP DRCT SKNT\n1 2 3 4 5 6\n",
            "x\n   PRES   HGHT   TEMP   DRCT   SKNT\n    hPa      m      C    deg   knot\n---\n 1000.0    100   10.0    180     10\n",
        ] {
            let _ = parse_sounding_text(text);
            let _ = parse_wyoming_text(text);
            let _ = parse_whitespace_columns_text(text);
        }
    }
}
