//! Range Reference Atmosphere (RRA) tables for Cape Canaveral, and the
//! mission's monthly mean profile built from them.
//!
//! This module owns three things:
//! - the parser for RRA Table I (wind statistics) and Table II
//!   (thermodynamic statistics) text, giving typed tables with every
//!   statistic (the Monte Carlo dispersion needs SD U, SD V, R(U,V), SD T,
//!   SD rho, not just the means);
//! - the three Cape Canaveral (WMO 74794) files shipped under `data/rra/`,
//!   embedded with `include_str!` (provenance in `data/README.md`);
//! - [`cape_canaveral_monthly_mean`], the `monthly_mean` object of the case
//!   file (MODEL.md section 12) for one month, built as MODEL.md section 11's
//!   last bullets ask: winds from the 2006 Table I (0-70 km) held at their
//!   top value above it; thermodynamics from the 2019 Table II (0-30 km)
//!   continued by USSA-76 with the joint's temperature offset and pressure
//!   ratio fading linearly to zero over [`RRA_JOINT_BAND_M`].
//!
//! Altitudes: RRA Z is geometric height above mean sea level. The mission's
//! tables are in ellipsoidal height h (MODEL.md section 3), so the profile
//! uses h = Z + N_g with the mission's `geoid_undulation_m` N_g (MODEL.md
//! section 11), and USSA-76 is evaluated at Z = h - N_g (sections 3 and 11
//! as revised: the standard's geometric altitude is above mean sea level).
//! Parsed rows keep Z (`altitude_msl_m`), unshifted.
//!
//! Quirks of the files, handled here and nowhere else:
//! - Altitudes print as `.003` or `0.004` (km, three decimals); they are
//!   read as whole metres.
//! - Every section has a first row at Z = 0 that is not an observation: in
//!   the 2006 file it is all zeros with NOBS 0; in the 2019 files it carries
//!   NOBS 100 but the same round fill values in every month (calm wind;
//!   1020 mb, 290 K, 1221 g/m^3) below the station's real surface level at
//!   3-4 m. Rows at Z = 0 and rows with any NOBS = 0 are dropped as missing;
//!   the line numbers of dropped rows are kept on the table.
//! - A station line (`747940   28.47N   80.55W`) heads the file and may
//!   recur as a page header; it is skipped wherever it appears.
//! - Sections run January..December (numbered 1-12) then an optional
//!   Annual section (13); the parser checks the numbers and names agree.
//! - No field in these files is `*****` or blank; if one were, the parser
//!   refuses the file with the line and field named rather than guess.

use std::sync::OnceLock;

use thiserror::Error;

use super::ussa76::{ussa76, Ussa76Error};

/// Thickness of the band above the RRA thermodynamic top over which the
/// joint's temperature offset and pressure ratio fade to zero, m (MODEL.md
/// section 11's H, default 3000 m).
pub const RRA_JOINT_BAND_M: f64 = 3_000.0;

/// Ellipsoidal height the monthly mean profile reaches at least, m.
pub const MEAN_PROFILE_TOP_M: f64 = 100_000.0;

/// Spacing of the grid laid above the RRA thermodynamic top, m: the 250 m
/// of MODEL.md section 11's prepared tables, fine enough that linear
/// interpolation of the exponential pressure profile between nodes errs by
/// under 3e-4 relative (scale heights of 5.5 km and more).
pub const MEAN_PROFILE_GRID_STEP_M: f64 = 250.0;

/// Largest |geoid undulation| accepted, m (the Earth's geoid stays within
/// about +-110 m of WGS-84).
pub const MAX_GEOID_UNDULATION_M: f64 = 200.0;

/// Name (repository path) of the 2006 Table I wind file.
pub const CAPE_WINDS_2006_FILE: &str = "data/rra/RRA2006_T1cap06_CapeCanaveral_74794_winds.txt";
/// Name (repository path) of the 2019 Table I wind file.
pub const CAPE_WINDS_2019_FILE: &str = "data/rra/RRA2019_T1cap19_CapeCanaveral_74794_winds.txt";
/// Name (repository path) of the 2019 Table II thermodynamic file.
pub const CAPE_THERMO_2019_FILE: &str = "data/rra/RRA2019_T2cap19_CapeCanaveral_74794_thermo.txt";

const CAPE_WINDS_2006_TEXT: &str =
    include_str!("../../../data/rra/RRA2006_T1cap06_CapeCanaveral_74794_winds.txt");
const CAPE_WINDS_2019_TEXT: &str =
    include_str!("../../../data/rra/RRA2019_T1cap19_CapeCanaveral_74794_winds.txt");
const CAPE_THERMO_2019_TEXT: &str =
    include_str!("../../../data/rra/RRA2019_T2cap19_CapeCanaveral_74794_thermo.txt");

const MONTH_NAMES: [&str; 12] = [
    "January",
    "February",
    "March",
    "April",
    "May",
    "June",
    "July",
    "August",
    "September",
    "October",
    "November",
    "December",
];

/// Pascals per millibar.
const PA_PER_MB: f64 = 100.0;
/// kg/m^3 per g/m^3.
const KG_M3_PER_G_M3: f64 = 1e-3;

/// What an RRA section covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RraPeriod {
    /// One calendar month, 1 (January) to 12 (December).
    Month(u8),
    /// The annual section (table number 13).
    Annual,
}

/// One row of RRA Table I (wind statistics at one height).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RraWindRow {
    /// Geometric height above mean sea level (RRA Z), m.
    pub altitude_msl_m: f64,
    /// Mean zonal wind U, toward the east, m/s.
    pub mean_u_m_s: f64,
    /// Standard deviation of U, m/s.
    pub sd_u_m_s: f64,
    /// Correlation coefficient of U and V.
    pub r_uv: f64,
    /// Mean meridional wind V, toward the north, m/s.
    pub mean_v_m_s: f64,
    /// Standard deviation of V, m/s.
    pub sd_v_m_s: f64,
    /// Mean scalar wind speed, m/s.
    pub mean_speed_m_s: f64,
    /// Standard deviation of the wind speed, m/s.
    pub sd_speed_m_s: f64,
    /// Skewness of the wind speed (dimensionless).
    pub skew_speed: f64,
    /// Number of observations.
    pub observation_count: u32,
}

/// One row of RRA Table II (thermodynamic statistics at one height), in SI
/// units (the file's mb and g/m^3 converted).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RraThermoRow {
    /// Geometric height above mean sea level (RRA Z), m.
    pub altitude_msl_m: f64,
    /// Mean pressure, Pa.
    pub mean_pressure_pa: f64,
    /// Standard deviation of pressure, Pa.
    pub sd_pressure_pa: f64,
    /// Skewness of pressure (dimensionless).
    pub skew_pressure: f64,
    /// Mean temperature, K.
    pub mean_temperature_k: f64,
    /// Standard deviation of temperature, K.
    pub sd_temperature_k: f64,
    /// Skewness of temperature (dimensionless).
    pub skew_temperature: f64,
    /// Mean density, kg/m^3.
    pub mean_density_kg_m3: f64,
    /// Standard deviation of density, kg/m^3.
    pub sd_density_kg_m3: f64,
    /// Skewness of density (dimensionless).
    pub skew_density: f64,
    /// Number of pressure observations.
    pub pressure_observation_count: u32,
    /// Number of temperature observations.
    pub temperature_observation_count: u32,
    /// Number of density observations.
    pub density_observation_count: u32,
}

/// One section of an RRA table: the rows for one period, heights strictly
/// increasing, at least two rows, every value finite and in range (built
/// only by the parser, so these hold by construction).
#[derive(Debug, Clone, PartialEq)]
pub struct RraTable<R> {
    period: RraPeriod,
    header_line: usize,
    rows: Vec<R>,
    dropped_lines: Vec<usize>,
}

impl<R> RraTable<R> {
    /// The month (or annual) this section covers.
    pub fn period(&self) -> RraPeriod {
        self.period
    }

    /// 1-based line of the section's `T A B L E` header in its file.
    pub fn header_line(&self) -> usize {
        self.header_line
    }

    /// The observed rows, heights strictly increasing.
    pub fn rows(&self) -> &[R] {
        &self.rows
    }

    /// 1-based lines of rows dropped as missing (Z = 0 fill rows and rows
    /// with a zero observation count).
    pub fn dropped_lines(&self) -> &[usize] {
        &self.dropped_lines
    }
}

/// A section of Table I (winds).
pub type RraWindTable = RraTable<RraWindRow>;
/// A section of Table II (thermodynamics).
pub type RraThermoTable = RraTable<RraThermoRow>;

/// A whole RRA file: twelve monthly sections and, if present, the annual one.
#[derive(Debug, Clone, PartialEq)]
pub struct RraFile<R> {
    file: String,
    monthly: Vec<RraTable<R>>,
    annual: Option<RraTable<R>>,
}

impl<R> RraFile<R> {
    /// The file name given to the parser.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// The twelve monthly sections, January first.
    pub fn months(&self) -> &[RraTable<R>] {
        &self.monthly
    }

    /// The annual section, if the file has one.
    pub fn annual(&self) -> Option<&RraTable<R>> {
        self.annual.as_ref()
    }

    /// The section for `month` (1 = January .. 12 = December).
    ///
    /// # Errors
    /// [`RraError::Month`] unless 1 <= month <= 12.
    pub fn month(&self, month: u8) -> Result<&RraTable<R>, RraError> {
        month
            .checked_sub(1)
            .and_then(|i| self.monthly.get(usize::from(i)))
            .ok_or(RraError::Month { month })
    }
}

/// Table I file (winds).
pub type RraWindFile = RraFile<RraWindRow>;
/// Table II file (thermodynamics).
pub type RraThermoFile = RraFile<RraThermoRow>;

/// Why an RRA file or a monthly mean could not be produced.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RraError {
    /// A line does not fit the table layout.
    #[error("{file}:{line}: {rule}")]
    Layout {
        /// File name given to the parser.
        file: String,
        /// 1-based line number.
        line: usize,
        /// The rule broken.
        rule: String,
    },
    /// A data field is unreadable or out of range.
    #[error("{file}:{line}: {field}: {rule}")]
    Field {
        /// File name given to the parser.
        file: String,
        /// 1-based line number.
        line: usize,
        /// Column name as the file heads it.
        field: &'static str,
        /// The rule broken.
        rule: String,
    },
    /// The file as a whole is incomplete.
    #[error("{file}: {rule}")]
    File {
        /// File name given to the parser.
        file: String,
        /// The rule broken.
        rule: String,
    },
    /// A month outside 1..=12 was asked for.
    #[error("month: must be 1..=12, got {month}")]
    Month {
        /// The month asked for.
        month: u8,
    },
    /// The geoid undulation is unusable.
    #[error("geoid_undulation_m: must be finite with magnitude at most {max_m} m, got {value_m}")]
    GeoidUndulation {
        /// The value passed, m.
        value_m: f64,
        /// Largest accepted magnitude, m.
        max_m: f64,
    },
    /// The joint band is unusable.
    #[error("band_m: must be finite and >= 0, got {value_m}")]
    Band {
        /// The value passed, m.
        value_m: f64,
    },
    /// The wind and thermodynamic tables cannot be combined.
    #[error("monthly mean: {rule}")]
    Combine {
        /// The rule broken.
        rule: String,
    },
    /// USSA-76 refused an altitude while continuing the profile.
    #[error("monthly mean: {0}")]
    Ussa76(#[from] Ussa76Error),
}

/// The mission's mean monthly profile: the case file's `monthly_mean`
/// object (MODEL.md section 12). Altitudes are ellipsoidal heights, strictly
/// increasing; winds are the direction the air moves toward.
pub use crate::models::case::MonthlyMeanCase as MeanProfile;

/// Why a [`MeanProfile`] is not a usable table (MODEL.md section 4 rules).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum MeanProfileError {
    /// The profile has no points.
    #[error("monthly_mean.altitude_m: must hold at least one value")]
    Empty,
    /// A column's length differs from `altitude_m`'s.
    #[error("monthly_mean.{field}: has {len} values, altitude_m has {expected}")]
    LengthMismatch {
        /// Column name.
        field: &'static str,
        /// Its length.
        len: usize,
        /// Length of `altitude_m`.
        expected: usize,
    },
    /// A value breaks a rule.
    #[error("monthly_mean.{field}[{index}]: {rule}")]
    Value {
        /// Column name.
        field: &'static str,
        /// 0-based index.
        index: usize,
        /// The rule broken.
        rule: &'static str,
    },
}

impl MeanProfile {
    /// Check MODEL.md section 4's table rules: equal lengths, at least one
    /// point, every value finite, altitudes strictly increasing, pressure and
    /// temperature positive.
    ///
    /// # Errors
    /// The first rule broken, naming the column and index.
    pub fn validate(&self) -> Result<(), MeanProfileError> {
        let expected = self.altitude_m.len();
        if expected == 0 {
            return Err(MeanProfileError::Empty);
        }
        let columns: [(&'static str, &[f64]); 5] = [
            ("altitude_m", &self.altitude_m),
            ("wind_north_m_s", &self.wind_north_m_s),
            ("wind_east_m_s", &self.wind_east_m_s),
            ("pressure_pa", &self.pressure_pa),
            ("temperature_k", &self.temperature_k),
        ];
        for (field, values) in columns {
            if values.len() != expected {
                return Err(MeanProfileError::LengthMismatch {
                    field,
                    len: values.len(),
                    expected,
                });
            }
            if let Some(index) = values.iter().position(|v| !v.is_finite()) {
                return Err(MeanProfileError::Value {
                    field,
                    index,
                    rule: "must be finite",
                });
            }
        }
        if let Some(i) = self.altitude_m.windows(2).position(|w| w[1] <= w[0]) {
            return Err(MeanProfileError::Value {
                field: "altitude_m",
                index: i + 1,
                rule: "must be strictly increasing",
            });
        }
        for (field, values) in [
            ("pressure_pa", &self.pressure_pa),
            ("temperature_k", &self.temperature_k),
        ] {
            if let Some(index) = values.iter().position(|v| *v <= 0.0) {
                return Err(MeanProfileError::Value {
                    field,
                    index,
                    rule: "must be positive",
                });
            }
        }
        Ok(())
    }
}

// ---------------------------------------------------------------- parsing

/// What distinguishes Table I from Table II text.
struct Layout {
    /// Roman numeral after `T A B L E`.
    roman: &'static str,
    /// Text the column-heading line must contain.
    heading_marker: &'static str,
    /// Number of whitespace-separated fields in a data row.
    field_count: usize,
}

const WIND_LAYOUT: Layout = Layout {
    roman: "I",
    heading_marker: "MEAN U",
    field_count: 10,
};

const THERMO_LAYOUT: Layout = Layout {
    roman: "II",
    heading_marker: "MEAN P",
    field_count: 13,
};

/// A data line being read: where it is, and its fields.
struct RowText<'a> {
    file: &'a str,
    line: usize,
    fields: Vec<&'a str>,
}

impl RowText<'_> {
    fn field_error(&self, field: &'static str, rule: impl Into<String>) -> RraError {
        RraError::Field {
            file: self.file.to_owned(),
            line: self.line,
            field,
            rule: rule.into(),
        }
    }

    fn text(&self, index: usize) -> &str {
        self.fields.get(index).copied().unwrap_or("")
    }

    /// A finite number in column `index`.
    fn number(&self, index: usize, field: &'static str) -> Result<f64, RraError> {
        let text = self.text(index);
        match text.parse::<f64>() {
            Ok(value) if value.is_finite() => Ok(value),
            _ => Err(self.field_error(field, format!("`{text}` is not a finite number"))),
        }
    }

    /// A number that must not be negative (standard deviations, speeds).
    fn non_negative(&self, index: usize, field: &'static str) -> Result<f64, RraError> {
        let value = self.number(index, field)?;
        if value < 0.0 {
            return Err(self.field_error(field, format!("must be >= 0, got {value}")));
        }
        Ok(value)
    }

    /// An observation count.
    fn count(&self, index: usize, field: &'static str) -> Result<u32, RraError> {
        let text = self.text(index);
        text.parse::<u32>()
            .map_err(|_| self.field_error(field, format!("`{text}` is not a whole count")))
    }

    /// Column 0, Z in km with three decimals, as whole metres.
    fn altitude_m(&self) -> Result<f64, RraError> {
        let km = self.number(0, "Z")?;
        let metres = (km * 1000.0).round();
        if (km * 1000.0 - metres).abs() > 1e-6 {
            return Err(self.field_error("Z", format!("{km} km is not a whole number of metres")));
        }
        Ok(metres)
    }
}

/// A parsed data row, or `None` for a row that is not an observation.
type RowResult<R> = Result<Option<R>, RraError>;

fn parse_wind_row(row: &RowText<'_>) -> RowResult<RraWindRow> {
    let altitude_msl_m = row.altitude_m()?;
    let observation_count = row.count(9, "NOBS")?;
    if altitude_msl_m == 0.0 || observation_count == 0 {
        return Ok(None);
    }
    let r_uv = row.number(3, "R(U,V)")?;
    if !(-1.0..=1.0).contains(&r_uv) {
        return Err(row.field_error("R(U,V)", format!("must lie in [-1, 1], got {r_uv}")));
    }
    Ok(Some(RraWindRow {
        altitude_msl_m,
        mean_u_m_s: row.number(1, "MEAN U")?,
        sd_u_m_s: row.non_negative(2, "SD U")?,
        r_uv,
        mean_v_m_s: row.number(4, "MEAN V")?,
        sd_v_m_s: row.non_negative(5, "SD V")?,
        mean_speed_m_s: row.non_negative(6, "MEAN WS")?,
        sd_speed_m_s: row.non_negative(7, "SD WS")?,
        skew_speed: row.number(8, "SKEW WS")?,
        observation_count,
    }))
}

fn parse_thermo_row(row: &RowText<'_>) -> RowResult<RraThermoRow> {
    let altitude_msl_m = row.altitude_m()?;
    let pressure_observation_count = row.count(10, "NOBSP")?;
    let temperature_observation_count = row.count(11, "NOBST")?;
    let density_observation_count = row.count(12, "NOBSD")?;
    if altitude_msl_m == 0.0
        || pressure_observation_count == 0
        || temperature_observation_count == 0
        || density_observation_count == 0
    {
        return Ok(None);
    }
    let positive = |index: usize, field: &'static str| -> Result<f64, RraError> {
        let value = row.number(index, field)?;
        if value <= 0.0 {
            return Err(row.field_error(field, format!("must be > 0, got {value}")));
        }
        Ok(value)
    };
    Ok(Some(RraThermoRow {
        altitude_msl_m,
        mean_pressure_pa: positive(1, "MEAN P")? * PA_PER_MB,
        sd_pressure_pa: row.non_negative(2, "SD P")? * PA_PER_MB,
        skew_pressure: row.number(3, "SKEWP")?,
        mean_temperature_k: positive(4, "MEAN T")?,
        sd_temperature_k: row.non_negative(5, "SD T")?,
        skew_temperature: row.number(6, "SKEWT")?,
        mean_density_kg_m3: positive(7, "MEAN D")? * KG_M3_PER_G_M3,
        sd_density_kg_m3: row.non_negative(8, "SD D")? * KG_M3_PER_G_M3,
        skew_density: row.number(9, "SKEWD")?,
        pressure_observation_count,
        temperature_observation_count,
        density_observation_count,
    }))
}

/// A station identification line: `747940   28.47N   80.55W`.
fn is_station_line(fields: &[&str]) -> bool {
    let [id, lat, lon] = fields else {
        return false;
    };
    let coordinate = |text: &str, hemispheres: [char; 2]| {
        text.strip_suffix(hemispheres)
            .is_some_and(|n| n.parse::<f64>().is_ok_and(f64::is_finite))
    };
    id.chars().all(|c| c.is_ascii_digit())
        && coordinate(lat, ['N', 'S'])
        && coordinate(lon, ['E', 'W'])
}

/// The roman numeral and section number of a `T A B L E  I -  1.` line, if
/// the line is one.
fn table_header(line: &str) -> Option<(&str, &str)> {
    let rest = line.trim_start().strip_prefix("T A B L E")?;
    let (roman, rest) = rest.split_once('-')?;
    let (number, _) = rest.split_once('.')?;
    Some((roman.trim(), number.trim()))
}

/// Parse a whole RRA file with the given layout and row reader.
fn parse_file<R>(
    file: &str,
    text: &str,
    layout: &Layout,
    parse_row: fn(&RowText<'_>) -> RowResult<R>,
) -> Result<RraFile<R>, RraError> {
    let mut sections = parse_sections(file, text, 0, 1, layout, parse_row)?;
    if sections.len() < 12 {
        return Err(RraError::File {
            file: file.to_owned(),
            rule: format!(
                "has {} sections, expected 12 months (January..December)",
                sections.len()
            ),
        });
    }
    let annual = if sections.len() == 13 {
        sections.pop()
    } else {
        None
    };
    Ok(RraFile {
        file: file.to_owned(),
        monthly: sections,
        annual,
    })
}

/// The text of section `number` (1 = January .. 13 = Annual): from its
/// `T A B L E` header line up to the next header or the end, with the
/// number of lines before it. Only header lines are looked at, so this
/// costs a small part of a parse.
fn section_text(text: &str, number: usize) -> Option<(usize, &str)> {
    let mut start = None;
    let mut offset = 0usize;
    for (index, raw) in text.split_inclusive('\n').enumerate() {
        if let Some((_, n)) = table_header(raw) {
            let n = n.parse::<usize>().ok();
            match start {
                None if n == Some(number) => start = Some((index, offset)),
                Some((line, from)) => return Some((line, &text[from..offset])),
                None => {}
            }
        }
        offset += raw.len();
    }
    start.map(|(line, from)| (line, &text[from..]))
}

/// Parse one month's section of an RRA file, with the same rules (and the
/// same line numbers in errors) as [`parse_file`]. Checking the whole
/// file's layout is the whole-file parse's job (tested on the embedded
/// files); this is what a single month's mean profile needs at start-up.
fn parse_month<R>(
    file: &str,
    text: &str,
    layout: &Layout,
    parse_row: fn(&RowText<'_>) -> RowResult<R>,
    month: u8,
) -> Result<RraTable<R>, RraError> {
    if !(1..=12).contains(&month) {
        return Err(RraError::Month { month });
    }
    let number = usize::from(month);
    let (before, section) = section_text(text, number).ok_or_else(|| RraError::File {
        file: file.to_owned(),
        rule: format!("has no section {number} ({})", MONTH_NAMES[number - 1]),
    })?;
    let mut sections = parse_sections(file, section, before, number, layout, parse_row)?;
    match (sections.pop(), sections.is_empty()) {
        (Some(table), true) => Ok(table),
        _ => Err(RraError::File {
            file: file.to_owned(),
            rule: format!("section {number} did not parse as one section"),
        }),
    }
}

/// Parse consecutive sections numbered from `first_number`, the text's
/// first line being line `lines_before + 1` of the file.
fn parse_sections<R>(
    file: &str,
    text: &str,
    lines_before: usize,
    first_number: usize,
    layout: &Layout,
    parse_row: fn(&RowText<'_>) -> RowResult<R>,
) -> Result<Vec<RraTable<R>>, RraError> {
    let layout_error = |line: usize, rule: String| RraError::Layout {
        file: file.to_owned(),
        line,
        rule,
    };
    let mut sections: Vec<RraTable<R>> = Vec::new();
    let mut current: Option<RraTable<R>> = None;
    // Header lines still expected after a `T A B L E` line.
    let mut preamble_left = 0usize;
    let mut last_altitude_m = f64::NEG_INFINITY;

    for (index, raw) in text.lines().enumerate() {
        let line = lines_before + index + 1;
        let fields: Vec<&str> = raw.split_whitespace().collect();
        if fields.is_empty() || is_station_line(&fields) {
            continue;
        }
        if let Some((roman, number)) = table_header(raw) {
            if roman != layout.roman {
                return Err(layout_error(
                    line,
                    format!("table is `{roman}`, expected Table {}", layout.roman),
                ));
            }
            let expected = first_number + sections.len() + usize::from(current.is_some());
            if number.parse::<usize>().ok() != Some(expected) {
                return Err(layout_error(
                    line,
                    format!("section number `{number}`, expected {expected} (January..December, then Annual)"),
                ));
            }
            let period = match u8::try_from(expected) {
                Ok(m @ 1..=12) => RraPeriod::Month(m),
                Ok(13) => RraPeriod::Annual,
                _ => {
                    return Err(layout_error(
                        line,
                        "more than 13 sections (12 months and Annual)".to_owned(),
                    ))
                }
            };
            if let Some(done) = current.take() {
                sections.push(finish_section(file, done)?);
            }
            current = Some(RraTable {
                period,
                header_line: line,
                rows: Vec::new(),
                dropped_lines: Vec::new(),
            });
            preamble_left = 4;
            last_altitude_m = f64::NEG_INFINITY;
            continue;
        }
        let Some(section) = current.as_mut() else {
            return Err(layout_error(
                line,
                "text before the first `T A B L E` header".to_owned(),
            ));
        };
        if preamble_left > 0 {
            let trimmed = raw.trim();
            let ok = match preamble_left {
                4 => {
                    let name = match section.period {
                        RraPeriod::Month(m) => MONTH_NAMES
                            .get(usize::from(m).saturating_sub(1))
                            .copied()
                            .unwrap_or(""),
                        RraPeriod::Annual => "Annual",
                    };
                    if trimmed != name {
                        return Err(layout_error(
                            line,
                            format!("period name `{trimmed}`, expected `{name}`"),
                        ));
                    }
                    true
                }
                3 => trimmed.starts_with("Station"),
                2 => fields.first() == Some(&"Z") && trimmed.contains(layout.heading_marker),
                _ => fields.first() == Some(&"KM"),
            };
            if !ok {
                let expected = match preamble_left {
                    3 => "a `Station =` line",
                    2 => "the column headings",
                    _ => "the units line (`KM ...`)",
                };
                return Err(layout_error(line, format!("expected {expected}")));
            }
            preamble_left -= 1;
            continue;
        }
        if fields.len() != layout.field_count {
            return Err(layout_error(
                line,
                format!(
                    "data row has {} fields, expected {}",
                    fields.len(),
                    layout.field_count
                ),
            ));
        }
        let row_text = RowText { file, line, fields };
        let altitude_m = row_text.altitude_m()?;
        if altitude_m <= last_altitude_m {
            return Err(row_text.field_error(
                "Z",
                format!("heights must increase: {altitude_m} m follows {last_altitude_m} m"),
            ));
        }
        last_altitude_m = altitude_m;
        match parse_row(&row_text)? {
            Some(row) => section.rows.push(row),
            None => section.dropped_lines.push(line),
        }
    }
    if let Some(done) = current.take() {
        if preamble_left > 0 {
            return Err(RraError::File {
                file: file.to_owned(),
                rule: format!(
                    "section starting at line {} ends inside its header",
                    done.header_line
                ),
            });
        }
        sections.push(finish_section(file, done)?);
    }
    Ok(sections)
}

/// Close a section: it must hold at least two observed rows.
fn finish_section<R>(file: &str, table: RraTable<R>) -> Result<RraTable<R>, RraError> {
    if table.rows.len() < 2 {
        return Err(RraError::File {
            file: file.to_owned(),
            rule: format!(
                "section starting at line {} has {} observed rows, expected at least 2",
                table.header_line,
                table.rows.len()
            ),
        });
    }
    Ok(table)
}

/// Parse RRA Table I (wind statistics) text. `file` names the source in
/// errors.
///
/// # Errors
/// [`RraError`] naming the file, line and rule for the first problem.
pub fn parse_wind_file(file: &str, text: &str) -> Result<RraWindFile, RraError> {
    parse_file(file, text, &WIND_LAYOUT, parse_wind_row)
}

/// Parse RRA Table II (thermodynamic statistics) text, converting mb to Pa
/// and g/m^3 to kg/m^3. `file` names the source in errors.
///
/// # Errors
/// [`RraError`] naming the file, line and rule for the first problem.
pub fn parse_thermo_file(file: &str, text: &str) -> Result<RraThermoFile, RraError> {
    parse_file(file, text, &THERMO_LAYOUT, parse_thermo_row)
}

/// Parse an embedded file once; later calls share the result.
fn cached<R: Clone>(
    cell: &'static OnceLock<Result<RraFile<R>, RraError>>,
    parse: impl FnOnce() -> Result<RraFile<R>, RraError>,
) -> Result<&'static RraFile<R>, RraError> {
    match cell.get_or_init(parse) {
        Ok(file) => Ok(file),
        Err(err) => Err(err.clone()),
    }
}

/// Cape Canaveral 2006 RRA Table I: monthly and annual wind statistics,
/// 0-70 km (embedded [`CAPE_WINDS_2006_FILE`]).
///
/// # Errors
/// Only if the embedded text fails to parse (a build defect; tested).
pub fn cape_canaveral_winds_2006() -> Result<&'static RraWindFile, RraError> {
    static CELL: OnceLock<Result<RraWindFile, RraError>> = OnceLock::new();
    cached(&CELL, || {
        parse_wind_file(CAPE_WINDS_2006_FILE, CAPE_WINDS_2006_TEXT)
    })
}

/// Cape Canaveral 2019 RRA Table I: monthly and annual wind statistics,
/// 0-30 km (embedded [`CAPE_WINDS_2019_FILE`]).
///
/// # Errors
/// Only if the embedded text fails to parse (a build defect; tested).
pub fn cape_canaveral_winds_2019() -> Result<&'static RraWindFile, RraError> {
    static CELL: OnceLock<Result<RraWindFile, RraError>> = OnceLock::new();
    cached(&CELL, || {
        parse_wind_file(CAPE_WINDS_2019_FILE, CAPE_WINDS_2019_TEXT)
    })
}

/// Cape Canaveral 2019 RRA Table II: monthly and annual pressure,
/// temperature and density statistics, 0-30 km (embedded
/// [`CAPE_THERMO_2019_FILE`]).
///
/// # Errors
/// Only if the embedded text fails to parse (a build defect; tested).
pub fn cape_canaveral_thermo_2019() -> Result<&'static RraThermoFile, RraError> {
    static CELL: OnceLock<Result<RraThermoFile, RraError>> = OnceLock::new();
    cached(&CELL, || {
        parse_thermo_file(CAPE_THERMO_2019_FILE, CAPE_THERMO_2019_TEXT)
    })
}

// ----------------------------------------------------------- mean profile

/// Linear interpolation in a strictly increasing `xs`, holding the end
/// values outside (callers stay inside; this only keeps it total).
fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let upper = xs.partition_point(|&a| a <= x);
    match (upper.checked_sub(1), xs.get(upper), ys.get(upper)) {
        (Some(lower), Some(&x1), Some(&y1)) => {
            let (Some(&x0), Some(&y0)) = (xs.get(lower), ys.get(lower)) else {
                return f64::NAN;
            };
            y0 + (y1 - y0) * (x - x0) / (x1 - x0)
        }
        (None, _, _) => ys.first().copied().unwrap_or(f64::NAN),
        _ => ys.last().copied().unwrap_or(f64::NAN),
    }
}

/// Temperature and pressure above the RRA thermodynamic top (MODEL.md
/// section 11): with s = min(1, (Z - Z_top)/band) (s = 1 when band = 0),
/// T = T_us(Z) + (1 - s) dT and p = p_us(Z) k^(1 - s), where
/// dT = T_rra(top) - T_us(Z_top) and k = p_rra(top) / p_us(Z_top). The
/// altitudes are above mean sea level (Z = h - N_g), where USSA-76 is
/// evaluated (MODEL.md section 11 as revised); s is the same in h.
fn faded_thermo(
    altitude_m: f64,
    top_altitude_m: f64,
    top: &RraThermoRow,
    band_m: f64,
) -> Result<(f64, f64), RraError> {
    let us_top = ussa76(top_altitude_m)?;
    let offset_k = top.mean_temperature_k - us_top.temperature_k;
    let ratio = top.mean_pressure_pa / us_top.pressure_pa;
    let s = if band_m > 0.0 {
        ((altitude_m - top_altitude_m) / band_m).min(1.0)
    } else {
        1.0
    };
    let us = ussa76(altitude_m)?;
    Ok((
        us.temperature_k + (1.0 - s) * offset_k,
        us.pressure_pa * ratio.powf(1.0 - s),
    ))
}

/// Build a mean profile from one wind and one thermodynamic RRA section of
/// the same period (MODEL.md section 11):
/// - heights h = Z + `geoid_undulation_m` (ellipsoidal);
/// - one altitude axis: every wind and thermodynamic height from the higher
///   of the two tables' lowest heights up, then a [`MEAN_PROFILE_GRID_STEP_M`]
///   grid from the thermodynamic top until h reaches [`MEAN_PROFILE_TOP_M`]
///   (the end of the band, h_top + `band_m`, is added as a node if it is not
///   on the grid); each quantity is interpolated linearly onto it;
/// - winds: north = mean V, east = mean U, held at the top row's values
///   above the wind table;
/// - temperature and pressure: the table's up to its top, then USSA-76 at h
///   with the joint's offset and ratio fading linearly to zero over
///   `band_m` (exactly USSA-76 from h_top + band_m up).
///
/// RRA density is not carried over (the environment preparation uses
/// rho = p / (R T)); it stays available in the parsed tables.
///
/// # Errors
/// [`RraError::GeoidUndulation`], [`RraError::Band`] for unusable inputs;
/// [`RraError::Combine`] if the tables' periods differ or their height
/// ranges do not overlap.
pub fn monthly_mean_profile(
    winds: &RraWindTable,
    thermo: &RraThermoTable,
    geoid_undulation_m: f64,
    band_m: f64,
) -> Result<MeanProfile, RraError> {
    if !geoid_undulation_m.is_finite() || geoid_undulation_m.abs() > MAX_GEOID_UNDULATION_M {
        return Err(RraError::GeoidUndulation {
            value_m: geoid_undulation_m,
            max_m: MAX_GEOID_UNDULATION_M,
        });
    }
    if !band_m.is_finite() || band_m < 0.0 {
        return Err(RraError::Band { value_m: band_m });
    }
    if winds.period != thermo.period {
        return Err(RraError::Combine {
            rule: format!(
                "wind table is for {:?}, thermodynamic table for {:?}",
                winds.period, thermo.period
            ),
        });
    }
    let (Some(wind_first), Some(wind_top), Some(thermo_first), Some(thermo_top)) = (
        winds.rows.first(),
        winds.rows.last(),
        thermo.rows.first(),
        thermo.rows.last(),
    ) else {
        return Err(RraError::Combine {
            rule: "a table has no rows".to_owned(),
        });
    };
    let bottom_z_m = wind_first.altitude_msl_m.max(thermo_first.altitude_msl_m);
    if bottom_z_m > wind_top.altitude_msl_m.min(thermo_top.altitude_msl_m) {
        return Err(RraError::Combine {
            rule: "the wind and thermodynamic height ranges do not overlap".to_owned(),
        });
    }

    // The axis in Z (above mean sea level); h = Z + N_g at the end.
    let thermo_top_z_m = thermo_top.altitude_msl_m;
    let mut axis_z_m: Vec<f64> = winds
        .rows
        .iter()
        .map(|r| r.altitude_msl_m)
        .chain(thermo.rows.iter().map(|r| r.altitude_msl_m))
        .filter(|&z| z >= bottom_z_m)
        .collect();
    let mut grid_z_m = thermo_top_z_m;
    let mut steps = 0.0;
    while grid_z_m + geoid_undulation_m < MEAN_PROFILE_TOP_M {
        steps += 1.0;
        grid_z_m = thermo_top_z_m + steps * MEAN_PROFILE_GRID_STEP_M;
        axis_z_m.push(grid_z_m);
    }
    axis_z_m.sort_by(f64::total_cmp);
    axis_z_m.dedup();
    let band_end_z_m = thermo_top_z_m + band_m;
    let top_z_m = axis_z_m.last().copied().unwrap_or(bottom_z_m);
    if band_end_z_m <= top_z_m && !axis_z_m.iter().any(|z| (z - band_end_z_m).abs() < 0.5) {
        axis_z_m.push(band_end_z_m);
        axis_z_m.sort_by(f64::total_cmp);
    }

    let wind_z: Vec<f64> = winds.rows.iter().map(|r| r.altitude_msl_m).collect();
    let wind_u: Vec<f64> = winds.rows.iter().map(|r| r.mean_u_m_s).collect();
    let wind_v: Vec<f64> = winds.rows.iter().map(|r| r.mean_v_m_s).collect();
    let thermo_z: Vec<f64> = thermo.rows.iter().map(|r| r.altitude_msl_m).collect();
    let thermo_t: Vec<f64> = thermo.rows.iter().map(|r| r.mean_temperature_k).collect();
    let thermo_p: Vec<f64> = thermo.rows.iter().map(|r| r.mean_pressure_pa).collect();

    let n = axis_z_m.len();
    let mut profile = MeanProfile {
        altitude_m: Vec::with_capacity(n),
        wind_north_m_s: Vec::with_capacity(n),
        wind_east_m_s: Vec::with_capacity(n),
        pressure_pa: Vec::with_capacity(n),
        temperature_k: Vec::with_capacity(n),
    };
    for &z_m in &axis_z_m {
        let h_m = z_m + geoid_undulation_m;
        let (north, east) = if z_m <= wind_top.altitude_msl_m {
            (
                interpolate(&wind_z, &wind_v, z_m),
                interpolate(&wind_z, &wind_u, z_m),
            )
        } else {
            (wind_top.mean_v_m_s, wind_top.mean_u_m_s)
        };
        let (temperature_k, pressure_pa) = if z_m <= thermo_top_z_m {
            (
                interpolate(&thermo_z, &thermo_t, z_m),
                interpolate(&thermo_z, &thermo_p, z_m),
            )
        } else {
            faded_thermo(z_m, thermo_top_z_m, thermo_top, band_m)?
        };
        profile.altitude_m.push(h_m);
        profile.wind_north_m_s.push(north);
        profile.wind_east_m_s.push(east);
        profile.pressure_pa.push(pressure_pa);
        profile.temperature_k.push(temperature_k);
    }
    Ok(profile)
}

/// The Cape Canaveral monthly mean profile for `month` (1 = January ..
/// 12 = December): 2006 Table I winds and 2019 Table II thermodynamics,
/// joined to USSA-76 over [`RRA_JOINT_BAND_M`], as [`monthly_mean_profile`]
/// describes. `geoid_undulation_m` is the mission's N_g (m, geoid above the
/// WGS-84 ellipsoid; about -30 m at the Cape).
///
/// # Errors
/// [`RraError::Month`] unless 1 <= month <= 12;
/// [`RraError::GeoidUndulation`] for a non-finite or implausible N_g.
pub fn cape_canaveral_monthly_mean(
    month: u8,
    geoid_undulation_m: f64,
) -> Result<MeanProfile, RraError> {
    let winds = cape_canaveral_winds_2006_month(month)?;
    let thermo = cape_canaveral_thermo_2019_month(month)?;
    monthly_mean_profile(winds, thermo, geoid_undulation_m, RRA_JOINT_BAND_M)
}

/// Parse one month of an embedded file once; later calls share it.
fn cached_month<R: Clone>(
    cells: &'static [OnceLock<Result<RraTable<R>, RraError>>; 12],
    month: u8,
    parse: impl FnOnce() -> Result<RraTable<R>, RraError>,
) -> Result<&'static RraTable<R>, RraError> {
    let cell = month
        .checked_sub(1)
        .and_then(|i| cells.get(usize::from(i)))
        .ok_or(RraError::Month { month })?;
    match cell.get_or_init(parse) {
        Ok(table) => Ok(table),
        Err(err) => Err(err.clone()),
    }
}

/// One month of [`cape_canaveral_winds_2006`], parsed alone (a command
/// that needs one month's mean does not parse the other twelve sections:
/// most of a `chango simulate`'s start-up time was that parse). Equal to
/// the whole file's section (tested).
///
/// # Errors
/// [`RraError::Month`] unless 1 <= month <= 12; otherwise only if the
/// embedded text fails to parse (a build defect; tested).
pub fn cape_canaveral_winds_2006_month(month: u8) -> Result<&'static RraWindTable, RraError> {
    static CELLS: [OnceLock<Result<RraWindTable, RraError>>; 12] = [const { OnceLock::new() }; 12];
    cached_month(&CELLS, month, || {
        parse_month(
            CAPE_WINDS_2006_FILE,
            CAPE_WINDS_2006_TEXT,
            &WIND_LAYOUT,
            parse_wind_row,
            month,
        )
    })
}

/// One month of [`cape_canaveral_thermo_2019`], parsed alone (see
/// [`cape_canaveral_winds_2006_month`]).
///
/// # Errors
/// As [`cape_canaveral_winds_2006_month`].
pub fn cape_canaveral_thermo_2019_month(month: u8) -> Result<&'static RraThermoTable, RraError> {
    static CELLS: [OnceLock<Result<RraThermoTable, RraError>>; 12] =
        [const { OnceLock::new() }; 12];
    cached_month(&CELLS, month, || {
        parse_month(
            CAPE_THERMO_2019_FILE,
            CAPE_THERMO_2019_TEXT,
            &THERMO_LAYOUT,
            parse_thermo_row,
            month,
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rstest::rstest;

    fn winds_2006() -> &'static RraWindFile {
        cape_canaveral_winds_2006().expect("embedded 2006 Table I parses")
    }

    fn winds_2019() -> &'static RraWindFile {
        cape_canaveral_winds_2019().expect("embedded 2019 Table I parses")
    }

    fn thermo_2019() -> &'static RraThermoFile {
        cape_canaveral_thermo_2019().expect("embedded 2019 Table II parses")
    }

    fn same(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits()
    }

    // ------------------------------------------------------------ parsing

    /// Every section of a file: 12 months then Annual, the expected number
    /// of observed rows, the Z = 0 fill row (five lines below the header)
    /// dropped and nothing else, and the first and last heights.
    fn check_sections<R>(
        file: &RraFile<R>,
        rows: usize,
        first_m: f64,
        last_m: f64,
        altitude: fn(&R) -> f64,
    ) {
        assert_eq!(file.months().len(), 12);
        let annual = file.annual().expect("annual section present");
        assert_eq!(annual.period(), RraPeriod::Annual);
        for (i, table) in file.months().iter().chain([annual]).enumerate() {
            if i < 12 {
                assert_eq!(table.period(), RraPeriod::Month(i as u8 + 1));
            }
            assert_eq!(table.rows().len(), rows, "section {}", i + 1);
            assert_eq!(table.dropped_lines(), &[table.header_line() + 5]);
            let heights: Vec<f64> = table.rows().iter().map(altitude).collect();
            assert!(same(heights[0], first_m) && same(heights[rows - 1], last_m));
            assert!(heights.windows(2).all(|w| w[1] > w[0]));
        }
    }

    /// A month parsed alone (the start-up path) is the whole file's
    /// section, field for field and line for line, in all three files;
    /// months outside 1..=12 are refused.
    #[test]
    fn a_month_parsed_alone_equals_the_whole_files_section() {
        for m in 1..=12u8 {
            assert_eq!(
                cape_canaveral_winds_2006_month(m).unwrap(),
                winds_2006().month(m).unwrap(),
                "2006 winds, month {m}"
            );
            assert_eq!(
                cape_canaveral_thermo_2019_month(m).unwrap(),
                thermo_2019().month(m).unwrap(),
                "2019 thermo, month {m}"
            );
            let alone = parse_month(
                CAPE_WINDS_2019_FILE,
                CAPE_WINDS_2019_TEXT,
                &WIND_LAYOUT,
                parse_wind_row,
                m,
            )
            .unwrap();
            assert_eq!(
                &alone,
                winds_2019().month(m).unwrap(),
                "2019 winds, month {m}"
            );
        }
        for m in [0u8, 13] {
            assert_eq!(
                cape_canaveral_winds_2006_month(m).unwrap_err(),
                RraError::Month { month: m }
            );
        }
        // A section's errors carry the file's line numbers: a bad row in
        // March gives the same error (file, line, field, rule) either way.
        let (before, _) = section_text(CAPE_WINDS_2006_TEXT, 3).unwrap();
        assert_eq!(winds_2006().month(3).unwrap().header_line(), before + 1);
        let bad_line = before + 8; // a data row: the header takes five lines
        let broken: String = CAPE_WINDS_2006_TEXT
            .lines()
            .enumerate()
            .map(|(i, l)| {
                if i + 1 == bad_line {
                    format!("x{}\n", l.trim_start())
                } else {
                    format!("{l}\n")
                }
            })
            .collect();
        let whole = parse_wind_file("f", &broken).unwrap_err();
        let alone = parse_month("f", &broken, &WIND_LAYOUT, parse_wind_row, 3).unwrap_err();
        assert_eq!(alone, whole);
        assert!(
            matches!(&whole, RraError::Field { line, .. } if *line == bad_line),
            "{whole}"
        );
    }

    #[test]
    fn winds_2006_has_12_months_and_annual_from_3_m_to_70_km() {
        // 162 rows a section in the file (.000, .003, 0.25 km steps to
        // 30 km, 1 km steps to 70 km), less the .000 fill row.
        check_sections(winds_2006(), 161, 3.0, 70_000.0, |r| r.altitude_msl_m);
        let sections: Vec<usize> = winds_2006()
            .months()
            .iter()
            .map(RraTable::header_line)
            .collect();
        assert_eq!(sections[0], 2);
        assert_eq!(sections[11], 1839);
    }

    #[test]
    fn winds_2019_has_12_months_and_annual_from_4_m_to_30_km() {
        check_sections(winds_2019(), 61, 4.0, 30_000.0, |r| r.altitude_msl_m);
    }

    #[test]
    fn thermo_2019_has_12_months_and_annual_from_4_m_to_30_km() {
        check_sections(thermo_2019(), 61, 4.0, 30_000.0, |r| r.altitude_msl_m);
    }

    #[test]
    fn winds_2006_values_match_the_text() {
        let january = winds_2006().month(1).expect("January");
        // 2006 file line 8: `.003 .14 2.90 -.2582 -.16 3.35 3.27 3.00 1.98 485`
        let row = january.rows()[0];
        assert_eq!(
            row,
            RraWindRow {
                altitude_msl_m: 3.0,
                mean_u_m_s: 0.14,
                sd_u_m_s: 2.90,
                r_uv: -0.2582,
                mean_v_m_s: -0.16,
                sd_v_m_s: 3.35,
                mean_speed_m_s: 3.27,
                sd_speed_m_s: 3.00,
                skew_speed: 1.98,
                observation_count: 485,
            }
        );
        // 2006 file line 168: `70.000 59.17 36.38 .2196 -10.80 24.23 68.53 28.62 -.03 76`
        let top = january.rows()[160];
        assert!(same(top.mean_u_m_s, 59.17) && same(top.mean_v_m_s, -10.80));
        assert!(same(top.r_uv, 0.2196) && same(top.skew_speed, -0.03));
        assert_eq!(top.observation_count, 76);
        // 2006 file line 1003 (June, 70 km): U -48.60, V 5.83, NOBS 57.
        let june_top = winds_2006().month(6).expect("June").rows()[160];
        assert!(same(june_top.mean_u_m_s, -48.60) && same(june_top.mean_v_m_s, 5.83));
        assert_eq!(june_top.observation_count, 57);
        // 2006 file line 2172 (Annual, 70 km): U 12.26, V -3.20, NOBS 653.
        let annual_top = winds_2006().annual().expect("annual").rows()[160];
        assert!(same(annual_top.mean_u_m_s, 12.26) && same(annual_top.mean_v_m_s, -3.20));
        assert_eq!(annual_top.observation_count, 653);
    }

    #[test]
    fn winds_2019_values_match_the_text() {
        // 2019 Table I line 8: `0.004 0.01 2.54 -0.3085 -0.21 2.80 3.15 2.11 0.96 1496`
        let row = winds_2019().month(1).expect("January").rows()[0];
        assert!(same(row.altitude_msl_m, 4.0) && same(row.mean_u_m_s, 0.01));
        assert!(same(row.r_uv, -0.3085) && same(row.sd_v_m_s, 2.80));
        assert_eq!(row.observation_count, 1496);
        // Line 872 (Annual, 30 km): U -3.03, V 0.24, NOBS 10402.
        let top = winds_2019().annual().expect("annual").rows()[60];
        assert!(same(top.mean_u_m_s, -3.03) && same(top.mean_v_m_s, 0.24));
        assert_eq!(top.observation_count, 10402);
    }

    #[test]
    fn thermo_2019_values_match_the_text_in_si_units() {
        // 2019 Table II line 8:
        // `0.004 1019.2910 5.8170 -0.63 289.04 5.97 -0.39 1222.0630 31.7670 0.22 1496 1496 1496`
        let row = thermo_2019().month(1).expect("January").rows()[0];
        assert!(same(row.altitude_msl_m, 4.0));
        assert_relative_eq!(row.mean_pressure_pa, 101_929.10, max_relative = 1e-15);
        assert_relative_eq!(row.sd_pressure_pa, 581.70, max_relative = 1e-15);
        assert!(same(row.skew_pressure, -0.63));
        assert!(same(row.mean_temperature_k, 289.04) && same(row.sd_temperature_k, 5.97));
        assert!(same(row.skew_temperature, -0.39));
        assert_relative_eq!(row.mean_density_kg_m3, 1.222_063, max_relative = 1e-15);
        assert_relative_eq!(row.sd_density_kg_m3, 0.031_767, max_relative = 1e-15);
        assert!(same(row.skew_density, 0.22));
        assert_eq!(
            (
                row.pressure_observation_count,
                row.temperature_observation_count,
                row.density_observation_count
            ),
            (1496, 1496, 1496)
        );
        // Line 68 (January, 30 km): 11.5150 mb, 224.92 K, 17.8380 g/m^3.
        let top = thermo_2019().month(1).expect("January").rows()[60];
        assert_relative_eq!(top.mean_pressure_pa, 1_151.50, max_relative = 1e-15);
        assert!(same(top.mean_temperature_k, 224.92));
        assert_relative_eq!(top.mean_density_kg_m3, 0.017_838, max_relative = 1e-15);
        // Line 479 (August, 1 km): 907.6110 mb, 294.54 K, 1064.7550 g/m^3.
        let august = thermo_2019().month(8).expect("August").rows()[2];
        assert!(same(august.altitude_msl_m, 1_000.0));
        assert_relative_eq!(august.mean_pressure_pa, 90_761.10, max_relative = 1e-15);
        assert!(same(august.mean_temperature_k, 294.54));
        assert_relative_eq!(august.mean_density_kg_m3, 1.064_755, max_relative = 1e-15);
    }

    /// A second, deliberately naive reading of the raw text (every line with
    /// the row's field count and a non-zero first field, in order) gives the
    /// same heights and means as the parser.
    #[rstest]
    #[case::winds_2006(CAPE_WINDS_2006_TEXT)]
    #[case::winds_2019(CAPE_WINDS_2019_TEXT)]
    fn wind_rows_agree_with_a_naive_reading(#[case] text: &str) {
        let parsed = parse_wind_file("t", text).expect("parses");
        let naive: Vec<(f64, f64, f64)> = text
            .lines()
            .map(|l| l.split_whitespace().collect::<Vec<_>>())
            .filter(|f| f.len() == 10 && f[0].parse::<f64>().is_ok_and(|z| z > 0.0))
            .map(|f| {
                let n = |i: usize| f[i].parse::<f64>().expect("number");
                (n(0) * 1000.0, n(1), n(4))
            })
            .collect();
        let ours: Vec<(f64, f64, f64)> = parsed
            .months()
            .iter()
            .chain(parsed.annual())
            .flat_map(|t| t.rows())
            .map(|r| (r.altitude_msl_m, r.mean_u_m_s, r.mean_v_m_s))
            .collect();
        assert_eq!(ours.len(), naive.len());
        for (a, b) in ours.iter().zip(&naive) {
            assert!((a.0 - b.0).abs() < 1e-9 && same(a.1, b.1) && same(a.2, b.2));
        }
    }

    #[test]
    fn thermo_rows_agree_with_a_naive_reading() {
        let naive: Vec<(f64, f64, f64)> = CAPE_THERMO_2019_TEXT
            .lines()
            .map(|l| l.split_whitespace().collect::<Vec<_>>())
            .filter(|f| f.len() == 13 && f[0].parse::<f64>().is_ok_and(|z| z > 0.0))
            .map(|f| {
                let n = |i: usize| f[i].parse::<f64>().expect("number");
                (n(0) * 1000.0, n(1) * 100.0, n(4))
            })
            .collect();
        let file = thermo_2019();
        let ours: Vec<(f64, f64, f64)> = file
            .months()
            .iter()
            .chain(file.annual())
            .flat_map(|t| t.rows())
            .map(|r| (r.altitude_msl_m, r.mean_pressure_pa, r.mean_temperature_k))
            .collect();
        assert_eq!(ours.len(), naive.len());
        for (a, b) in ours.iter().zip(&naive) {
            assert!((a.0 - b.0).abs() < 1e-9 && same(a.1, b.1) && same(a.2, b.2));
        }
    }

    /// A small well-formed Table I text: `sections` sections of a fill row
    /// and three observed rows, with a page-header station line mid-file.
    fn synthetic_winds(sections: usize) -> String {
        let mut text = String::from("    747940   28.47N   80.55W\n");
        for s in 1..=sections {
            let name = MONTH_NAMES.get(s - 1).copied().unwrap_or("Annual");
            text.push_str(&format!(
                "   T A B L E  I - {s:2}.  W I N D  S T A T I S T I C A L\n\
                 {name:>30}\n\
                 Station =   747940     Cape Canaveral, Florida\n\
                 \x20  Z    MEAN U   SD  U  R(U,V)  MEAN V   SD  V MEAN WS  SD  WS SKEW WS    NOBS\n\
                 \x20  KM     M/S     M/S             M/S     M/S     M/S     M/S\n\
                 \x20 .000     .00     .00   .0000     .00     .00     .00     .00     .00       0\n\
                 \x20 .003     .14    2.90  -.2582    -.16    3.35    3.27    3.00    1.98     485\n\
                 \x201.000    2.60    6.50  -.1086    1.15    5.91    7.92    4.73     .79     505\n"
            ));
            if s == 2 {
                text.push_str("\n    747940   28.47N   80.55W\n\n");
            }
            text.push_str(
                " 2.000    6.39    7.08   .0089    1.72    6.01    9.75    5.91     .71     501\n",
            );
        }
        text
    }

    /// The synthetic text with line `line` (1-based) replaced.
    fn with_line(text: &str, line: usize, replacement: &str) -> String {
        text.lines()
            .enumerate()
            .map(|(i, l)| if i + 1 == line { replacement } else { l })
            .collect::<Vec<_>>()
            .join("\n")
    }

    #[test]
    fn synthetic_text_parses_with_and_without_annual() {
        let with_annual = parse_wind_file("t.txt", &synthetic_winds(13)).expect("parses");
        assert_eq!(with_annual.months().len(), 12);
        assert!(with_annual.annual().is_some());
        assert_eq!(with_annual.months()[1].rows().len(), 3);
        let months_only = parse_wind_file("t.txt", &synthetic_winds(12)).expect("parses");
        assert!(months_only.annual().is_none());
        assert_eq!(months_only.month(12).expect("December").rows().len(), 3);
    }

    /// Line 8 is January's first observed row (`.003 ...`); line 7 its
    /// fill row; line 3 the period name; line 2 the first header.
    #[rstest]
    #[case::stars(
        8,
        "  .003     .14   *****  -.2582    -.16    3.35    3.27    3.00    1.98     485",
        "t.txt:8: SD U: `*****` is not a finite number"
    )]
    #[case::missing_field(
        8,
        "  .003     .14    2.90  -.2582    -.16    3.35    3.27    3.00     485",
        "t.txt:8: data row has 9 fields, expected 10"
    )]
    #[case::negative_sd(
        8,
        "  .003     .14   -2.90  -.2582    -.16    3.35    3.27    3.00    1.98     485",
        "t.txt:8: SD U: must be >= 0, got -2.9"
    )]
    #[case::correlation(
        8,
        "  .003     .14    2.90  -1.2582    -.16    3.35    3.27    3.00    1.98     485",
        "t.txt:8: R(U,V): must lie in [-1, 1], got -1.2582"
    )]
    #[case::nan(
        8,
        "  .003     NaN    2.90  -.2582    -.16    3.35    3.27    3.00    1.98     485",
        "t.txt:8: MEAN U: `NaN` is not a finite number"
    )]
    #[case::count(
        8,
        "  .003     .14    2.90  -.2582    -.16    3.35    3.27    3.00    1.98     4.5",
        "t.txt:8: NOBS: `4.5` is not a whole count"
    )]
    #[case::not_increasing(
        8,
        " 1.000     .14    2.90  -.2582    -.16    3.35    3.27    3.00    1.98     485",
        "t.txt:9: Z: heights must increase: 1000 m follows 1000 m"
    )]
    #[case::part_metre(
        8,
        "  .0035    .14    2.90  -.2582    -.16    3.35    3.27    3.00    1.98     485",
        "t.txt:8: Z: 0.0035 km is not a whole number of metres"
    )]
    #[case::month_name(
        3,
        "                              Febuary",
        "t.txt:3: period name `Febuary`, expected `January`"
    )]
    #[case::section_number(
        2,
        "   T A B L E  I -  2.  W I N D",
        "t.txt:2: section number `2`, expected 1 (January..December, then Annual)"
    )]
    #[case::wrong_table(
        2,
        "   T A B L E  II -  1.  T H E R M O",
        "t.txt:2: table is `II`, expected Table I"
    )]
    #[case::headings(5, "   Z      MEAN P   SD P", "t.txt:5: expected the column headings")]
    #[case::preamble(1, "garbage", "t.txt:1: text before the first `T A B L E` header")]
    fn malformed_text_is_refused_naming_line_and_rule(
        #[case] line: usize,
        #[case] replacement: &str,
        #[case] message: &str,
    ) {
        let text = with_line(&synthetic_winds(13), line, replacement);
        let err = parse_wind_file("t.txt", &text).expect_err("malformed");
        assert_eq!(err.to_string(), message);
    }

    #[test]
    fn too_few_sections_or_rows_are_refused() {
        let err = parse_wind_file("t.txt", &synthetic_winds(11)).expect_err("11 sections");
        assert_eq!(
            err.to_string(),
            "t.txt: has 11 sections, expected 12 months (January..December)"
        );
        // January left with one observed row.
        let text = with_line(&with_line(&synthetic_winds(12), 9, ""), 10, "");
        let err = parse_wind_file("t.txt", &text).expect_err("one row");
        assert_eq!(
            err.to_string(),
            "t.txt: section starting at line 2 has 1 observed rows, expected at least 2"
        );
    }

    #[test]
    fn wind_text_is_not_thermo_text() {
        let err = parse_thermo_file(CAPE_WINDS_2006_FILE, CAPE_WINDS_2006_TEXT)
            .expect_err("Table I is not Table II");
        assert!(matches!(err, RraError::Layout { line: 2, .. }), "{err}");
    }

    #[rstest]
    #[case(0)]
    #[case(13)]
    #[case(255)]
    fn month_outside_1_to_12_is_refused(#[case] month: u8) {
        assert_eq!(winds_2006().month(month), Err(RraError::Month { month }));
        assert_eq!(
            cape_canaveral_monthly_mean(month, 0.0),
            Err(RraError::Month { month })
        );
    }

    // -------------------------------------------------------- mean profile

    const CAPE_GEOID_M: f64 = -30.0;

    fn index_of(profile: &MeanProfile, altitude_m: f64) -> usize {
        profile
            .altitude_m
            .iter()
            .position(|&h| (h - altitude_m).abs() < 1e-9)
            .unwrap_or_else(|| panic!("no node at {altitude_m} m"))
    }

    #[rstest]
    fn every_month_is_a_valid_table_reaching_100_km(
        #[values(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12)] month: u8,
        #[values(0.0, -30.0, 25.5)] geoid_m: f64,
    ) {
        let profile = cape_canaveral_monthly_mean(month, geoid_m).expect("builds");
        profile.validate().expect("valid table");
        assert_relative_eq!(profile.altitude_m[0], 4.0 + geoid_m, max_relative = 1e-15);
        let top = *profile.altitude_m.last().expect("non-empty");
        assert!((MEAN_PROFILE_TOP_M..MEAN_PROFILE_TOP_M + MEAN_PROFILE_GRID_STEP_M).contains(&top));
        let above: Vec<f64> = profile
            .altitude_m
            .iter()
            .copied()
            .filter(|&h| h > 30_000.0 + geoid_m)
            .collect();
        assert!(above
            .windows(2)
            .all(|w| (w[1] - w[0] - MEAN_PROFILE_GRID_STEP_M).abs() < 1e-9));
    }

    #[rstest]
    fn joint_at_30_km_is_continuous_and_fades_to_ussa76(#[values(1, 4, 7, 10)] month: u8) {
        let profile = cape_canaveral_monthly_mean(month, CAPE_GEOID_M).expect("builds");
        let top = *thermo_2019()
            .month(month)
            .expect("month")
            .rows()
            .last()
            .expect("rows");
        // The profile's axis is h = Z + N_g; USSA-76 is evaluated at Z
        // (MODEL.md section 11: z = h - N_g).
        let top_z_m = top.altitude_msl_m;
        let top_h_m = top_z_m + CAPE_GEOID_M;
        let i = index_of(&profile, top_h_m);
        assert_relative_eq!(
            profile.temperature_k[i],
            top.mean_temperature_k,
            max_relative = 1e-12
        );
        assert_relative_eq!(
            profile.pressure_pa[i],
            top.mean_pressure_pa,
            max_relative = 1e-12
        );

        // The continuation tends to the RRA values from above.
        let (t, p) =
            faded_thermo(top_z_m + 1e-6, top_z_m, &top, RRA_JOINT_BAND_M).expect("in domain");
        assert_relative_eq!(t, top.mean_temperature_k, max_relative = 1e-9);
        assert_relative_eq!(p, top.mean_pressure_pa, max_relative = 1e-9);

        // Half-way through the band, half the offset and the square root of
        // the ratio remain.
        let us_top = ussa76(top_z_m).expect("in domain");
        let mid = index_of(&profile, top_h_m + 1_500.0);
        let us_mid = ussa76(top_z_m + 1_500.0).expect("in domain");
        assert_relative_eq!(
            profile.temperature_k[mid],
            us_mid.temperature_k + 0.5 * (top.mean_temperature_k - us_top.temperature_k),
            max_relative = 1e-12
        );
        assert_relative_eq!(
            profile.pressure_pa[mid],
            us_mid.pressure_pa * (top.mean_pressure_pa / us_top.pressure_pa).sqrt(),
            max_relative = 1e-12
        );

        // From h_top + H up the profile is USSA-76 itself.
        let band_end = index_of(&profile, top_h_m + RRA_JOINT_BAND_M);
        for j in band_end..profile.altitude_m.len() {
            let us = ussa76(profile.altitude_m[j] - CAPE_GEOID_M).expect("in domain");
            assert_relative_eq!(
                profile.temperature_k[j],
                us.temperature_k,
                max_relative = 1e-12
            );
            assert_relative_eq!(profile.pressure_pa[j], us.pressure_pa, max_relative = 1e-12);
        }
    }

    #[rstest]
    fn winds_follow_the_2006_table_and_hold_above_70_km(#[values(1, 6, 12)] month: u8) {
        let profile = cape_canaveral_monthly_mean(month, CAPE_GEOID_M).expect("builds");
        let table = winds_2006().month(month).expect("month");
        // Every 2006 height above the axis' 4 m start is a node carrying
        // the table's V as north and U as east.
        for row in table.rows().iter().filter(|r| r.altitude_msl_m >= 4.0) {
            let i = index_of(&profile, row.altitude_msl_m + CAPE_GEOID_M);
            assert!(same(profile.wind_north_m_s[i], row.mean_v_m_s));
            assert!(same(profile.wind_east_m_s[i], row.mean_u_m_s));
        }
        let top = *table.rows().last().expect("rows");
        let above: Vec<usize> = (0..profile.altitude_m.len())
            .filter(|&i| profile.altitude_m[i] > 70_000.0 + CAPE_GEOID_M)
            .collect();
        assert!(above.len() > 100);
        for i in above {
            assert!(same(profile.wind_north_m_s[i], top.mean_v_m_s));
            assert!(same(profile.wind_east_m_s[i], top.mean_u_m_s));
        }
    }

    #[test]
    fn january_spot_values() {
        let profile = cape_canaveral_monthly_mean(1, 0.0).expect("builds");
        // Bottom node, 4 m: thermo row as read; wind interpolated between
        // 3 m (U .14, V -.16) and 250 m (U .57, V .24), 2006 lines 8-9.
        assert_relative_eq!(profile.pressure_pa[0], 101_929.10, max_relative = 1e-15);
        assert_relative_eq!(
            profile.wind_east_m_s[0],
            0.14 + 0.43 / 247.0,
            max_relative = 1e-12
        );
        assert_relative_eq!(
            profile.wind_north_m_s[0],
            -0.16 + 0.40 / 247.0,
            max_relative = 1e-12
        );
        // 10 km, 2006 line 47: U 32.35, V 3.98; 2019 Table II: a node.
        let i = index_of(&profile, 10_000.0);
        assert!(same(profile.wind_east_m_s[i], 32.35) && same(profile.wind_north_m_s[i], 3.98));
        // 250 m is a wind level between the 4 m and 500 m thermo levels.
        let j = index_of(&profile, 250.0);
        let expected_t = 289.04 + (288.26 - 289.04) * (246.0 / 496.0);
        assert_relative_eq!(profile.temperature_k[j], expected_t, max_relative = 1e-12);
    }

    #[test]
    fn geoid_undulation_shifts_heights_only_below_the_joint() {
        let msl = cape_canaveral_monthly_mean(3, 0.0).expect("builds");
        let cape = cape_canaveral_monthly_mean(3, CAPE_GEOID_M).expect("builds");
        let below = msl.altitude_m.iter().filter(|&&h| h <= 30_000.0).count();
        for i in 0..below {
            assert_relative_eq!(
                cape.altitude_m[i],
                msl.altitude_m[i] + CAPE_GEOID_M,
                max_relative = 1e-15
            );
            assert!(same(cape.temperature_k[i], msl.temperature_k[i]));
            assert!(same(cape.pressure_pa[i], msl.pressure_pa[i]));
            assert!(same(cape.wind_east_m_s[i], msl.wind_east_m_s[i]));
        }
    }

    #[rstest]
    #[case(f64::NAN)]
    #[case(f64::INFINITY)]
    #[case(250.0)]
    fn unusable_geoid_undulation_is_refused(#[case] geoid_m: f64) {
        let err = cape_canaveral_monthly_mean(1, geoid_m).expect_err("refused");
        assert!(matches!(err, RraError::GeoidUndulation { .. }));
        assert!(err.to_string().starts_with("geoid_undulation_m:"));
    }

    #[test]
    fn general_builder_checks_its_inputs() {
        let winds = winds_2006().month(1).expect("January");
        let thermo = thermo_2019().month(2).expect("February");
        assert!(matches!(
            monthly_mean_profile(winds, thermo, 0.0, RRA_JOINT_BAND_M),
            Err(RraError::Combine { .. })
        ));
        let thermo = thermo_2019().month(1).expect("January");
        for band_m in [-1.0, f64::NAN] {
            assert!(matches!(
                monthly_mean_profile(winds, thermo, 0.0, band_m),
                Err(RraError::Band { .. })
            ));
        }
        // No band: USSA-76 straight above the top.
        let profile = monthly_mean_profile(winds, thermo, 0.0, 0.0).expect("builds");
        let i = index_of(&profile, 30_250.0);
        let us = ussa76(30_250.0).expect("in domain");
        assert_relative_eq!(profile.pressure_pa[i], us.pressure_pa, max_relative = 1e-12);
        // A band off the grid gets its end as a node.
        let profile = monthly_mean_profile(winds, thermo, 0.0, 1_100.0).expect("builds");
        profile.validate().expect("valid");
        let k = index_of(&profile, 31_100.0);
        let us = ussa76(31_100.0).expect("in domain");
        assert_relative_eq!(
            profile.temperature_k[k],
            us.temperature_k,
            max_relative = 1e-12
        );
    }

    #[test]
    fn mean_profile_json_uses_the_case_file_names() {
        let profile = MeanProfile {
            altitude_m: vec![0.0, 1.0],
            wind_north_m_s: vec![1.0, 2.0],
            wind_east_m_s: vec![3.0, 4.0],
            pressure_pa: vec![101_325.0, 101_313.0],
            temperature_k: vec![288.15, 288.14],
        };
        let json = serde_json::to_value(&profile).expect("serialises");
        let mut keys: Vec<&str> = json
            .as_object()
            .expect("object")
            .keys()
            .map(String::as_str)
            .collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            [
                "altitude_m",
                "pressure_pa",
                "temperature_k",
                "wind_east_m_s",
                "wind_north_m_s"
            ]
        );
        let back: MeanProfile = serde_json::from_value(json.clone()).expect("round trip");
        assert_eq!(back, profile);
        let mut extra = json;
        extra["density_kg_m3"] = serde_json::json!([1.2, 1.2]);
        assert!(serde_json::from_value::<MeanProfile>(extra).is_err());
    }

    #[test]
    fn validate_names_the_broken_rule() {
        let good = cape_canaveral_monthly_mean(1, 0.0).expect("builds");
        let mut short = good.clone();
        short.pressure_pa.pop();
        assert!(matches!(
            short.validate(),
            Err(MeanProfileError::LengthMismatch {
                field: "pressure_pa",
                ..
            })
        ));
        let mut unsorted = good.clone();
        unsorted.altitude_m.swap(3, 4);
        assert_eq!(
            unsorted.validate().expect_err("unsorted").to_string(),
            "monthly_mean.altitude_m[4]: must be strictly increasing"
        );
        let mut nan = good.clone();
        nan.wind_east_m_s[7] = f64::NAN;
        assert_eq!(
            nan.validate().expect_err("nan").to_string(),
            "monthly_mean.wind_east_m_s[7]: must be finite"
        );
        let mut cold = good;
        cold.temperature_k[2] = 0.0;
        assert_eq!(
            cold.validate().expect_err("0 K").to_string(),
            "monthly_mean.temperature_k[2]: must be positive"
        );
        let empty = MeanProfile {
            altitude_m: vec![],
            wind_north_m_s: vec![],
            wind_east_m_s: vec![],
            pressure_pa: vec![],
            temperature_k: vec![],
        };
        assert_eq!(empty.validate(), Err(MeanProfileError::Empty));
    }
}
