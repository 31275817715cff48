//! Flying a Chi Table (MODEL.md §10): the same 3-DOF with attitude and
//! throttle interpolated from the table in delta altitude, under any
//! environment, optionally with an engine out. This is how a table designed
//! on one balloon's winds is checked against a later balloon's.

use serde::{Deserialize, Serialize};

use super::chi_table::{ChiTable, TableFileError};
use super::sim::{simulate, EventTime, Guidance, Recorder, RunOptions, Sample, SeparationState};
use crate::engine::error::{CaseError, SimError};
use crate::engine::models::model::Model;

/// One history sample (every step boundary).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlightSample {
    /// Time since liftoff \[s\].
    pub time_since_liftoff_s: f64,
    /// Delta altitude \[m\].
    pub delta_altitude_m: f64,
    /// Angle of attack \[deg\].
    pub alpha_deg: f64,
    /// Sideslip \[deg\].
    pub beta_deg: f64,
    /// Total angle of attack \[deg\].
    pub alpha_total_deg: f64,
    /// Dynamic pressure \[Pa\].
    pub dynamic_pressure_pa: f64,
    /// q * alpha_t \[Pa deg\].
    pub q_alpha_total_pa_deg: f64,
    /// Mach.
    pub mach: f64,
}

/// A peak of a history: its value (with sign where asked) and time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Peak {
    /// The value at the peak (signed for alpha and beta).
    pub value: f64,
    /// Time since liftoff \[s\].
    pub time_since_liftoff_s: f64,
}

/// The peaks of MODEL.md §10, over the step-boundary samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Peaks {
    /// Largest |alpha| \[deg\], with its sign.
    pub alpha_deg: Peak,
    /// Largest |beta| \[deg\], with its sign.
    pub beta_deg: Peak,
    /// Largest alpha_t \[deg\].
    pub alpha_total_deg: Peak,
    /// Largest q \[Pa\].
    pub dynamic_pressure_pa: Peak,
    /// Largest q alpha_t \[Pa deg\].
    pub q_alpha_total_pa_deg: Peak,
}

/// The result of flying a table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlightReport {
    /// Peaks.
    pub peaks: Peaks,
    /// The separation state.
    pub separation: SeparationState,
    /// Event times.
    pub events: Vec<EventTime>,
    /// Histories at every step boundary.
    pub history: Vec<FlightSample>,
}

/// Keeps every step boundary's sample (events included once).
#[derive(Default)]
struct HistoryRecorder {
    samples: Vec<FlightSample>,
    last_time: Option<f64>,
}

impl Recorder for HistoryRecorder {
    fn every_step(&self) -> bool {
        true
    }
    fn record(&mut self, s: &Sample) {
        // An event and the grid sample at the same instant are one boundary;
        // keep the later (the law in force from that instant).
        let alpha_t = s.alpha_total_rad.to_degrees();
        let fs = FlightSample {
            time_since_liftoff_s: s.time_since_liftoff_s,
            delta_altitude_m: s.delta_altitude_m,
            alpha_deg: s.alpha_rad.to_degrees(),
            beta_deg: s.beta_rad.to_degrees(),
            alpha_total_deg: alpha_t,
            dynamic_pressure_pa: s.dynamic_pressure_pa,
            q_alpha_total_pa_deg: s.dynamic_pressure_pa * alpha_t,
            mach: s.mach,
        };
        if self.last_time == Some(s.time_since_liftoff_s) {
            if let Some(l) = self.samples.last_mut() {
                *l = fs;
            }
        } else {
            self.samples.push(fs);
        }
        self.last_time = Some(s.time_since_liftoff_s);
    }
}

/// Why a flight could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlyError {
    /// The table is not flyable.
    #[error("{0}")]
    Table(#[from] TableFileError),
    /// The case or the run failed.
    #[error("{0}")]
    Sim(#[from] SimError),
}

impl From<CaseError> for FlyError {
    fn from(e: CaseError) -> Self {
        FlyError::Sim(SimError::Case(e))
    }
}

fn peak_by(samples: &[FlightSample], f: impl Fn(&FlightSample) -> f64, signed: bool) -> Peak {
    let mut best = Peak {
        value: 0.0,
        time_since_liftoff_s: 0.0,
    };
    let mut best_mag = f64::NEG_INFINITY;
    for s in samples {
        let v = f(s);
        let mag = if signed { v.abs() } else { v };
        if mag > best_mag {
            best_mag = mag;
            best = Peak {
                value: v,
                time_since_liftoff_s: s.time_since_liftoff_s,
            };
        }
    }
    best
}

/// Peaks of a history (first occurrence wins on ties).
pub fn peaks_of(samples: &[FlightSample]) -> Peaks {
    Peaks {
        alpha_deg: peak_by(samples, |s| s.alpha_deg, true),
        beta_deg: peak_by(samples, |s| s.beta_deg, true),
        alpha_total_deg: peak_by(samples, |s| s.alpha_total_deg, false),
        dynamic_pressure_pa: peak_by(samples, |s| s.dynamic_pressure_pa, false),
        q_alpha_total_pa_deg: peak_by(samples, |s| s.q_alpha_total_pa_deg, false),
    }
}

/// Fly `table` under the model's environment (MODEL.md §10), with an
/// optional engine out at `engine_out_since_liftoff_s`.
pub fn fly_table(
    model: &Model,
    table: &ChiTable,
    engine_out_since_liftoff_s: Option<f64>,
) -> Result<FlightReport, FlyError> {
    let guidance = table.guidance()?;
    let mut rec = HistoryRecorder::default();
    let out = simulate(
        model,
        Guidance::Table(&guidance),
        &RunOptions {
            engine_out_since_liftoff_s,
        },
        &mut rec,
    )?;
    Ok(FlightReport {
        peaks: peaks_of(&rec.samples),
        separation: out.separation,
        events: out.events,
        history: rec.samples,
    })
}

/// Fly only to the separation state (no histories): the engine-out fit's
/// inner loop.
pub fn fly_to_separation(
    model: &Model,
    table: &ChiTable,
    engine_out_since_liftoff_s: Option<f64>,
) -> Result<(SeparationState, Vec<EventTime>), FlyError> {
    let guidance = table.guidance()?;
    let out = simulate(
        model,
        Guidance::Table(&guidance),
        &RunOptions {
            engine_out_since_liftoff_s,
        },
        &mut super::sim::NoRecorder,
    )?;
    Ok((out.separation, out.events))
}
