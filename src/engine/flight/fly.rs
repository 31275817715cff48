//! Flying a Chi Table (MODEL.md §10): the same 3-DOF with attitude and
//! throttle interpolated from the table in delta altitude, under any
//! environment, optionally with an engine out. This is how a table designed
//! on one balloon's winds is checked against a later balloon's.
//!
//! The engine-out flight (MODEL.md §9) is one flight everywhere (`fly`, the
//! engine-out fit, assessments): the table as given up to t_eo; at t_eo the
//! lost engine's thrust and flow stop (the step is split there) and from
//! then on the §9-modified table is flown, modified at dh_eo = the flight's
//! delta altitude at t_eo. Before t_eo nothing of the modification is seen,
//! not even through the interpolation between the last row below dh_eo and
//! the first above it. [`EngineOutTable::Unmodified`] keeps the table
//! unmodified after the engine out (a what-if).

use serde::{Deserialize, Serialize};

use super::adjust::apply_engine_out;
use super::chi_table::{ChiTable, TableFileError, TableInterp};
use super::sim::{
    simulate, Checkpoint, EngineOutGuidance, Event, EventTime, Guidance, NoRecorder, Recorder,
    RunOptions, Sample, SeparationState, TableGuidance,
};
use crate::constants::M_PER_FT;
use crate::error::{CaseError, SimError};
use crate::models::case::EngineOutCase;
use crate::models::model::Model;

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

/// Which table is flown after an engine out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EngineOutTable {
    /// The §9-modified table from t_eo on: what the flight software flies.
    Modified,
    /// The table unmodified after the engine out: a what-if (the engine
    /// lost, no throttle or pitch I-Loads applied).
    Unmodified,
}

impl EngineOutTable {
    /// `modified` or `unmodified`.
    pub fn as_str(self) -> &'static str {
        match self {
            EngineOutTable::Modified => "modified",
            EngineOutTable::Unmodified => "unmodified",
        }
    }
}

/// An engine out on a table flight (MODEL.md §9).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EngineOut {
    /// t_eo, time since liftoff \[s\].
    pub since_liftoff_s: f64,
    /// The pitch I-Load coefficients (c1, c2) of the modification.
    pub coefficients: EngineOutCase,
    /// Which table is flown from t_eo on.
    pub table: EngineOutTable,
}

impl EngineOut {
    /// The flight software's engine out at `since_liftoff_s`: the modified
    /// table with `coefficients`.
    pub fn modified(since_liftoff_s: f64, coefficients: EngineOutCase) -> EngineOut {
        EngineOut {
            since_liftoff_s,
            coefficients,
            table: EngineOutTable::Modified,
        }
    }
}

/// What an engine-out flight flew (part of its report).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EngineOutFlown {
    /// t_eo, time since liftoff \[s\].
    pub since_liftoff_s: f64,
    /// dh_eo: the flight's delta altitude at t_eo \[ft\].
    pub delta_altitude_ft: f64,
    /// Which table was flown from t_eo on.
    pub table: EngineOutTable,
    /// The coefficients of the modification (`None` for the unmodified table).
    pub coefficients: Option<EngineOutCase>,
}

/// The result of flying a table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlightReport {
    /// The engine out, when the flight had one: where, and which table was
    /// flown after it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine_out: Option<EngineOutFlown>,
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

/// The §9 modification made when the engine fails: the table modified at
/// the flight's dh there, for the simulation to fly from t_eo on.
struct ModifiedAtEngineOut<'a> {
    table: &'a ChiTable,
    engine_count: u32,
    max_throttle_pct: f64,
    coefficients: EngineOutCase,
}

impl EngineOutGuidance for ModifiedAtEngineOut<'_> {
    fn after_engine_out(&self, dh_eo_m: f64) -> Result<Box<dyn TableGuidance>, CaseError> {
        let modified = apply_engine_out(
            self.table,
            dh_eo_m / M_PER_FT,
            self.engine_count,
            self.max_throttle_pct,
            &self.coefficients,
        )?;
        let guidance = modified
            .guidance()
            .map_err(|e| CaseError::invalid("engine_out", e.to_string()))?;
        Ok(Box::new(guidance))
    }
}

/// Check an engine out's own fields (the flight checks the time's range).
fn check_engine_out(eo: &EngineOut) -> Result<(), CaseError> {
    if !eo.since_liftoff_s.is_finite() {
        return Err(CaseError::invalid("engine_out_s", "must be finite"));
    }
    if eo.table == EngineOutTable::Modified {
        let c = &eo.coefficients;
        if !(c.c1_deg_per_ft.is_finite() && c.c2_deg_per_ft2.is_finite()) {
            return Err(CaseError::invalid(
                "engine_out.c1_deg_per_ft",
                "the engine-out coefficients must be finite",
            ));
        }
    }
    Ok(())
}

/// One table flight, with or without an engine out, into `recorder` (the
/// simulation's samples: commands, state and loads at the boundaries it
/// reports), with what the engine out flew.
pub fn fly_table_recorded<R: Recorder>(
    model: &Model,
    table: &ChiTable,
    engine_out: Option<&EngineOut>,
    recorder: &mut R,
) -> Result<(super::sim::RunOutput, Option<EngineOutFlown>), FlyError> {
    let guidance = table.guidance()?;
    if let Some(eo) = engine_out {
        check_engine_out(eo)?;
    }
    let modified = engine_out
        .filter(|eo| eo.table == EngineOutTable::Modified)
        .map(|eo| ModifiedAtEngineOut {
            table,
            engine_count: model.core.count,
            max_throttle_pct: model.core.max_throttle_pct,
            coefficients: eo.coefficients,
        });
    let out = simulate(
        model,
        Guidance::Table(&guidance),
        &RunOptions {
            engine_out_since_liftoff_s: engine_out.map(|eo| eo.since_liftoff_s),
            engine_out_guidance: modified.as_ref().map(|m| m as &dyn EngineOutGuidance),
            ..RunOptions::default()
        },
        recorder,
    )?;
    let flown = match engine_out {
        Some(eo) => {
            let dh_eo_m = out
                .events
                .iter()
                .find(|e| e.event == Event::EngineOut)
                .map(|e| e.delta_altitude_m)
                .ok_or_else(|| {
                    CaseError::invalid("engine_out_s", "the engine-out event was not reached")
                })?;
            Some(EngineOutFlown {
                since_liftoff_s: eo.since_liftoff_s,
                delta_altitude_ft: dh_eo_m / M_PER_FT,
                table: eo.table,
                coefficients: (eo.table == EngineOutTable::Modified).then_some(eo.coefficients),
            })
        }
        None => None,
    };
    Ok((out, flown))
}

/// Fly `table` under the model's environment (MODEL.md §10), with an
/// optional engine out: with [`EngineOutTable::Modified`] the engine-out
/// flight of MODEL.md §9 (the table up to t_eo, the modified table after).
pub fn fly_table(
    model: &Model,
    table: &ChiTable,
    engine_out: Option<&EngineOut>,
) -> Result<FlightReport, FlyError> {
    let mut rec = HistoryRecorder::default();
    let (out, flown) = fly_table_recorded(model, table, engine_out, &mut rec)?;
    Ok(FlightReport {
        engine_out: flown,
        peaks: peaks_of(&rec.samples),
        separation: out.separation,
        events: out.events,
        history: rec.samples,
    })
}

/// Fly only to the separation state (no histories).
pub fn fly_to_separation(
    model: &Model,
    table: &ChiTable,
    engine_out: Option<&EngineOut>,
) -> Result<(SeparationState, Vec<EventTime>), FlyError> {
    let (out, _) = fly_table_recorded(model, table, engine_out, &mut NoRecorder)?;
    Ok((out.separation, out.events))
}

/// The state at t_eo of `table`'s flight with one engine lost there: the
/// table flown up to t_eo is `table` itself (MODEL.md §9: "the nominal
/// table up to t_eo"). [`fly_from_checkpoint`] continues it.
pub fn engine_out_checkpoint(
    model: &Model,
    table: &ChiTable,
    t_eo_s: f64,
) -> Result<Checkpoint, FlyError> {
    let what_if = EngineOut {
        since_liftoff_s: t_eo_s,
        coefficients: EngineOutCase::default(),
        table: EngineOutTable::Unmodified,
    };
    check_engine_out(&what_if)?;
    let guidance = table.guidance()?;
    let out = simulate(
        model,
        Guidance::Table(&guidance),
        &RunOptions {
            engine_out_since_liftoff_s: Some(t_eo_s),
            ..RunOptions::default()
        },
        &mut NoRecorder,
    )?;
    out.engine_out_checkpoint.ok_or_else(|| {
        CaseError::invalid("engine_out_s", "the engine-out event was not reached").into()
    })
}

/// Continue a flight from `checkpoint` on `guidance` to SRB separation:
/// the state at separation and the events (the checkpoint's included).
pub fn fly_from_checkpoint(
    model: &Model,
    guidance: &TableInterp,
    checkpoint: &Checkpoint,
) -> Result<(SeparationState, Vec<EventTime>), FlyError> {
    let out = simulate(
        model,
        Guidance::Table(guidance),
        &RunOptions {
            resume: Some(checkpoint),
            ..RunOptions::default()
        },
        &mut NoRecorder,
    )?;
    Ok((out.separation, out.events))
}

/// dh_eo: the delta altitude at t_eo (since liftoff) on the flight of
/// `table` \[ft\] (MODEL.md §9).
pub fn engine_out_delta_altitude_ft(
    model: &Model,
    table: &ChiTable,
    t_eo_s: f64,
) -> Result<f64, FlyError> {
    Ok(engine_out_checkpoint(model, table, t_eo_s)?.delta_altitude_m() / M_PER_FT)
}

/// The table the flight software holds after an engine out at `t_eo_s`
/// since liftoff (MODEL.md §9), and dh_eo \[ft\]. Flying this table from
/// liftoff is *not* the engine-out flight (its first modified row bends
/// the commands before t_eo); [`fly_table`] with an [`EngineOut`] is.
pub fn engine_out_table(
    model: &Model,
    table: &ChiTable,
    t_eo_s: f64,
    coefficients: &EngineOutCase,
) -> Result<(ChiTable, f64), FlyError> {
    let dh_eo_ft = engine_out_delta_altitude_ft(model, table, t_eo_s)?;
    let t = apply_engine_out(
        table,
        dh_eo_ft,
        model.core.count,
        model.core.max_throttle_pct,
        coefficients,
    )?;
    Ok((t, dh_eo_ft))
}
