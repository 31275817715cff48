//! The Chi Table (MODEL.md §7): the open-loop attitude and throttle commands
//! versus delta altitude, built from the final run's samples, plus its
//! deterministic CSV and SHA-256, and the linear-in-dh interpolation that
//! flight software (and [`crate::flight::fly`]) uses.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use thiserror::Error;

use super::sim::{Event, Recorder, Sample, TableCommand, TableGuidance};
use crate::constants::{wrap180_deg, M_PER_FT};
use crate::geometry::frames::Euler321;

/// One row of the Chi Table: the flight columns and the diagnostics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChiRow {
    /// Delta altitude since liftoff \[ft\] (the independent variable).
    pub delta_altitude_ft: f64,
    /// Commanded roll \[deg\], unwrapped along the table.
    pub roll_deg: f64,
    /// Commanded pitch \[deg\] (not unwrapped).
    pub pitch_deg: f64,
    /// Commanded yaw \[deg\], unwrapped along the table.
    pub yaw_deg: f64,
    /// Commanded core throttle \[%\].
    pub throttle_pct: f64,
    /// Time since liftoff \[s\] (diagnostic).
    pub time_since_liftoff_s: f64,
    /// Event name, empty for a whole-second row (diagnostic).
    pub event: String,
    /// Mach at the row's state (diagnostic).
    pub mach: f64,
    /// Dynamic pressure \[Pa\] (diagnostic).
    pub dynamic_pressure_pa: f64,
    /// Angle of attack \[deg\] under the law in force from this instant (diagnostic).
    pub alpha_deg: f64,
    /// Sideslip \[deg\] (diagnostic).
    pub beta_deg: f64,
}

/// A Chi Table: rows strictly increasing in delta altitude.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ChiTable {
    /// The rows, in time (and dh) order.
    pub rows: Vec<ChiRow>,
}

/// The CSV header of the flight table.
pub const CSV_HEADER: &str = "delta_altitude_ft,roll_deg,pitch_deg,yaw_deg,throttle_pct";

/// Collects the candidate rows of MODEL.md §7 during the final run.
#[derive(Debug, Default)]
pub struct ChiTableRecorder {
    candidates: Vec<Sample>,
}

impl Recorder for ChiTableRecorder {
    fn record(&mut self, sample: &Sample) {
        if sample.event.is_some() || sample.whole_second {
            self.candidates.push(*sample);
        }
    }
}

impl ChiTableRecorder {
    /// Apply the 1-ft rule, the separation rule and unwrapping.
    pub fn finish(self) -> ChiTable {
        build_table(&self.candidates)
    }
}

fn row_of(s: &Sample) -> ChiRow {
    ChiRow {
        delta_altitude_ft: if s.event == Some(Event::Liftoff) {
            0.0
        } else {
            s.delta_altitude_m / M_PER_FT
        },
        roll_deg: s.attitude.roll_rad.to_degrees(),
        pitch_deg: s.attitude.pitch_rad.to_degrees(),
        yaw_deg: s.attitude.yaw_rad.to_degrees(),
        throttle_pct: s.throttle_pct,
        time_since_liftoff_s: s.time_since_liftoff_s,
        event: s.event.map(|e| e.name().to_string()).unwrap_or_default(),
        mach: s.mach,
        dynamic_pressure_pa: s.dynamic_pressure_pa,
        alpha_deg: s.alpha_rad.to_degrees(),
        beta_deg: s.beta_rad.to_degrees(),
    }
}

/// Build the table from candidates in time order (an event before a
/// whole second at the same time):
/// - the liftoff row (dh = 0 exactly) is always written;
/// - any other candidate is written only if its dh is at least 1 ft above
///   the last written row (so of two within 1 ft the later is dropped);
/// - the srb_separation row always ends the table, replacing the last
///   written row if that lies within 1 ft below it;
/// - roll and yaw are unwrapped (first row in (-180, 180], then each row's
///   difference from the previous taken in (-180, 180]).
pub fn build_table(candidates: &[Sample]) -> ChiTable {
    let mut rows: Vec<ChiRow> = Vec::with_capacity(candidates.len());
    for s in candidates {
        let row = row_of(s);
        let is_sep = s.event == Some(Event::SrbSeparation);
        match rows.last() {
            None => rows.push(row),
            Some(last) => {
                if row.delta_altitude_ft - last.delta_altitude_ft >= 1.0 {
                    rows.push(row);
                } else if is_sep && rows.len() > 1 {
                    // Replace the row within 1 ft below separation.
                    if let Some(l) = rows.last_mut() {
                        *l = row;
                    }
                }
            }
        }
        if is_sep {
            break;
        }
    }
    unwrap_angles(&mut rows);
    ChiTable { rows }
}

/// Unwrap roll and yaw along the rows (MODEL.md §7).
pub fn unwrap_angles(rows: &mut [ChiRow]) {
    let mut prev: Option<(f64, f64)> = None;
    for r in rows.iter_mut() {
        let (roll, yaw) = match prev {
            None => (wrap180_deg(r.roll_deg), wrap180_deg(r.yaw_deg)),
            Some((pr, py)) => (
                pr + wrap180_deg(r.roll_deg - pr),
                py + wrap180_deg(r.yaw_deg - py),
            ),
        };
        r.roll_deg = roll;
        r.yaw_deg = yaw;
        prev = Some((roll, yaw));
    }
}

/// Shortest round-trip decimal of a float, with -0 written as 0, so the
/// CSV is deterministic and lossless.
fn num(v: f64) -> String {
    if v == 0.0 {
        "0".to_string()
    } else {
        format!("{v}")
    }
}

/// Why a flight table was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TableFileError {
    /// CSV structure problem.
    #[error("chi table CSV line {line}: {rule}")]
    Csv {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        rule: String,
    },
    /// A table-level rule.
    #[error("chi table: {0}")]
    Invalid(String),
}

impl ChiTable {
    /// The flight table as CSV: header and one LF-terminated line per row.
    pub fn to_csv(&self) -> String {
        let mut out = String::with_capacity(64 * (self.rows.len() + 1));
        out.push_str(CSV_HEADER);
        out.push('\n');
        for r in &self.rows {
            out.push_str(&format!(
                "{},{},{},{},{}\n",
                num(r.delta_altitude_ft),
                num(r.roll_deg),
                num(r.pitch_deg),
                num(r.yaw_deg),
                num(r.throttle_pct)
            ));
        }
        out
    }

    /// SHA-256 of [`ChiTable::to_csv`], lowercase hex.
    pub fn csv_sha256(&self) -> String {
        sha256_hex(self.to_csv().as_bytes())
    }

    /// Read a flight table CSV (the five flight columns; diagnostics empty).
    pub fn from_csv(text: &str) -> Result<ChiTable, TableFileError> {
        let mut lines = text.lines().enumerate();
        match lines.next() {
            Some((_, h)) if h.trim() == CSV_HEADER => {}
            _ => {
                return Err(TableFileError::Csv {
                    line: 1,
                    rule: format!("the header must be `{CSV_HEADER}`"),
                })
            }
        }
        let mut rows = Vec::new();
        for (i, line) in lines {
            if line.trim().is_empty() {
                continue;
            }
            let cols: Vec<&str> = line.split(',').map(str::trim).collect();
            if cols.len() != 5 {
                return Err(TableFileError::Csv {
                    line: i + 1,
                    rule: format!("expected 5 columns, found {}", cols.len()),
                });
            }
            let mut v = [0.0; 5];
            for (j, c) in cols.iter().enumerate() {
                v[j] = c.parse::<f64>().map_err(|_| TableFileError::Csv {
                    line: i + 1,
                    rule: format!("column {} (`{c}`) is not a number", j + 1),
                })?;
            }
            rows.push(ChiRow {
                delta_altitude_ft: v[0],
                roll_deg: v[1],
                pitch_deg: v[2],
                yaw_deg: v[3],
                throttle_pct: v[4],
                time_since_liftoff_s: f64::NAN,
                event: String::new(),
                mach: f64::NAN,
                dynamic_pressure_pa: f64::NAN,
                alpha_deg: f64::NAN,
                beta_deg: f64::NAN,
            });
        }
        let t = ChiTable { rows };
        t.validate()?;
        Ok(t)
    }

    /// A flight table must have rows, finite flight columns and strictly
    /// increasing delta altitude.
    pub fn validate(&self) -> Result<(), TableFileError> {
        if self.rows.is_empty() {
            return Err(TableFileError::Invalid("the table has no rows".into()));
        }
        for (i, r) in self.rows.iter().enumerate() {
            for (name, v) in [
                ("delta_altitude_ft", r.delta_altitude_ft),
                ("roll_deg", r.roll_deg),
                ("pitch_deg", r.pitch_deg),
                ("yaw_deg", r.yaw_deg),
                ("throttle_pct", r.throttle_pct),
            ] {
                if !v.is_finite() {
                    return Err(TableFileError::Invalid(format!(
                        "rows[{i}].{name} is not finite"
                    )));
                }
            }
            if i > 0 && r.delta_altitude_ft <= self.rows[i - 1].delta_altitude_ft {
                return Err(TableFileError::Invalid(format!(
                    "rows[{i}].delta_altitude_ft must exceed the previous row's ({} <= {})",
                    r.delta_altitude_ft,
                    self.rows[i - 1].delta_altitude_ft
                )));
            }
        }
        Ok(())
    }

    /// Time since liftoff of an event row, if the table has it.
    pub fn event_time_s(&self, name: &str) -> Option<f64> {
        self.rows
            .iter()
            .find(|r| r.event == name)
            .map(|r| r.time_since_liftoff_s)
    }

    /// Linear-in-dh interpolation guidance over this table (validated).
    pub fn guidance(&self) -> Result<TableInterp, TableFileError> {
        self.validate()?;
        Ok(TableInterp {
            dh_m: self
                .rows
                .iter()
                .map(|r| r.delta_altitude_ft * M_PER_FT)
                .collect(),
            cols: self
                .rows
                .iter()
                .map(|r| {
                    [
                        r.roll_deg.to_radians(),
                        r.pitch_deg.to_radians(),
                        r.yaw_deg.to_radians(),
                        r.throttle_pct,
                    ]
                })
                .collect(),
        })
    }
}

/// SHA-256 of bytes, lowercase hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let d = Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// A Chi Table ready to fly: roll, pitch, yaw \[rad\] and throttle \[%\] over dh \[m\].
#[derive(Debug, Clone, PartialEq)]
pub struct TableInterp {
    dh_m: Vec<f64>,
    cols: Vec<[f64; 4]>,
}

impl TableInterp {
    fn at(&self, dh_m: f64) -> [f64; 4] {
        let n = self.dh_m.len();
        if n == 1 || dh_m <= self.dh_m[0] {
            return self.cols[0];
        }
        if dh_m >= self.dh_m[n - 1] {
            return self.cols[n - 1];
        }
        let i = self.dh_m.partition_point(|&x| x <= dh_m) - 1;
        let w = (dh_m - self.dh_m[i]) / (self.dh_m[i + 1] - self.dh_m[i]);
        let (a, b) = (&self.cols[i], &self.cols[i + 1]);
        [
            a[0] + w * (b[0] - a[0]),
            a[1] + w * (b[1] - a[1]),
            a[2] + w * (b[2] - a[2]),
            a[3] + w * (b[3] - a[3]),
        ]
    }
}

impl TableGuidance for TableInterp {
    fn command(&self, dh_m: f64) -> TableCommand {
        let [roll, pitch, yaw, throttle] = self.at(dh_m);
        TableCommand {
            attitude: Euler321 {
                yaw_rad: yaw,
                pitch_rad: pitch,
                roll_rad: roll,
            },
            throttle_pct: throttle,
        }
    }

    fn initial_throttle_pct(&self) -> f64 {
        self.cols[0][3]
    }
}
