//! Launch-slip and engine-out adjustments of a Chi Table (MODEL.md §8–9),
//! and the fit of the engine-out pitch I-Load coefficients.
//!
//! Adjustments take a table and return a new one; the original is never
//! changed.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::chi_table::ChiTable;
use super::fly::{fly_to_separation, FlyError};
use super::sim::Event;
use crate::engine::design::Targets;
use crate::engine::error::CaseError;
use crate::engine::models::case::{EngineOutCase, SlipBiasCase};
use crate::engine::models::model::Model;
use crate::engine::solvers::optim::{self, CostFunction, PowellSettings, PowellStatus, INFEASIBLE};
use crate::engine::table::Table1D;

/// Why an adjustment was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AdjustError {
    /// A bad argument (field named).
    #[error("{0}")]
    Case(#[from] CaseError),
    /// The flight needed for dh_eo failed.
    #[error("{0}")]
    Fly(#[from] FlyError),
}

/// The row index from which the launch-slip bias applies: the
/// pitchover_start row; or, if the 1-ft rule dropped it (or the table came
/// from a CSV without event names), the first row that is no longer a
/// vertical-rise row, i.e. whose commanded (yaw, pitch, roll) differs from
/// the liftoff row's (psi_0, 90, phi_0) — vertical-rise rows carry those
/// angles verbatim.
fn first_pitchover_row(table: &ChiTable) -> usize {
    if let Some(i) = table
        .rows
        .iter()
        .position(|r| r.event == Event::PitchoverStart.name())
    {
        return i;
    }
    let first = &table.rows[0];
    // Exact comparison on purpose: vertical-rise rows hold the liftoff
    // angles bit for bit.
    #[allow(clippy::float_cmp)]
    table
        .rows
        .iter()
        .position(|r| {
            r.yaw_deg != first.yaw_deg
                || r.roll_deg != first.roll_deg
                || r.pitch_deg != first.pitch_deg
        })
        .unwrap_or(table.rows.len())
}

/// Launch slip (MODEL.md §8): every row from pitchover_start on gets
/// yaw + bias(s), linear in the slip table; vertical-rise rows keep the
/// liftoff attitude. A slip outside the table's range is an error.
pub fn apply_slip(
    table: &ChiTable,
    bias: Option<&SlipBiasCase>,
    slip_min: f64,
) -> Result<ChiTable, CaseError> {
    let field = "launch_slip_min";
    let bias = bias.ok_or_else(|| {
        CaseError::invalid(field, "the mission has no launch-slip yaw bias table")
    })?;
    let t = Table1D::new1(&bias.slip_min, &bias.bias_deg, "slip_min", "bias_deg")
        .map_err(|e| CaseError::table("mission.launch_slip_yaw_bias", e))?;
    let b = t.eval_covering(slip_min).ok_or_else(|| {
        CaseError::invalid(
            field,
            format!(
                "slip {slip_min} min is outside the yaw-bias table's range [{}, {}] min",
                t.x_min(),
                t.x_max()
            ),
        )
    })?[0];
    let mut out = table.clone();
    let from = first_pitchover_row(table);
    for r in out.rows.iter_mut().skip(from) {
        r.yaw_deg += b;
    }
    Ok(out)
}

/// Engine-out I-Loads (MODEL.md §9) at delta altitude `dh_eo_ft`: for rows
/// with dh > dh_eo, tau' = min(tau_max, tau n/(n - 1)) and
/// theta' = theta + c1 x + c2 x^2 with x = dh - dh_eo \[ft\]. No row is inserted.
pub fn apply_engine_out(
    table: &ChiTable,
    dh_eo_ft: f64,
    engine_count: u32,
    max_throttle_pct: f64,
    coefficients: &EngineOutCase,
) -> Result<ChiTable, CaseError> {
    if engine_count < 2 {
        return Err(CaseError::invalid(
            "engine_out_s",
            "an engine out needs at least two core engines",
        ));
    }
    if !dh_eo_ft.is_finite() {
        return Err(CaseError::invalid("engine_out_dh_ft", "must be finite"));
    }
    let n = engine_count as f64;
    let mut out = table.clone();
    for r in out
        .rows
        .iter_mut()
        .filter(|r| r.delta_altitude_ft > dh_eo_ft)
    {
        let x = r.delta_altitude_ft - dh_eo_ft;
        r.throttle_pct = max_throttle_pct.min(r.throttle_pct * n / (n - 1.0));
        r.pitch_deg += coefficients.c1_deg_per_ft * x + coefficients.c2_deg_per_ft2 * x * x;
    }
    Ok(out)
}

/// dh at t_eo (since liftoff) on the flight of `table` with all engines
/// (MODEL.md §9: "the nominal table up to t_eo") \[ft\].
pub fn engine_out_delta_altitude_ft(
    model: &Model,
    table: &ChiTable,
    t_eo_s: f64,
) -> Result<f64, AdjustError> {
    // Fly with the engine out at t_eo: up to t_eo the flight is the nominal
    // one, and the engine_out event records dh there (the step is split at it).
    let (_, events) = fly_to_separation(model, table, Some(t_eo_s))?;
    events
        .iter()
        .find(|e| e.event == Event::EngineOut)
        .map(|e| e.delta_altitude_m / crate::engine::constants::M_PER_FT)
        .ok_or_else(|| {
            CaseError::invalid("engine_out_s", "the engine-out event was not reached").into()
        })
}

/// The engine-out table for an engine out at `t_eo_s` since liftoff.
pub fn engine_out_table(
    model: &Model,
    table: &ChiTable,
    t_eo_s: f64,
    coefficients: &EngineOutCase,
) -> Result<(ChiTable, f64), AdjustError> {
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

/// [`fit_engine_out_with`] without progress reports.
pub fn fit_engine_out(
    model: &Model,
    table: &ChiTable,
    times_s: Option<&[f64]>,
) -> Result<EngineOutFit, AdjustError> {
    fit_engine_out_with(model, table, times_s, |_| {
        std::ops::ControlFlow::Continue(())
    })
}

/// Default engine-out times: every 10 s from 10 s after liftoff to 10 s
/// before separation.
pub fn default_engine_out_times_s(model: &Model) -> Vec<f64> {
    let flight = model.separation_time_s - model.liftoff.time_s;
    (1..)
        .map(|i| 10.0 * i as f64)
        .take_while(|t| *t <= flight - 10.0)
        .collect()
}

/// One engine-out case's outcome in a fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EngineOutCaseCost {
    /// t_eo since liftoff \[s\].
    pub engine_out_s: f64,
    /// dh_eo \[ft\].
    pub delta_altitude_ft: f64,
    /// Section-6 cost at separation with (0, 0).
    pub cost_unadjusted: f64,
    /// Section-6 cost at separation with the fitted coefficients.
    pub cost_fitted: f64,
}

/// The result of the engine-out coefficient fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EngineOutFit {
    /// The fitted coefficients.
    pub coefficients: EngineOutCase,
    /// Summed cost at the start coefficients.
    pub start_cost: f64,
    /// Summed cost with (0, 0).
    pub zero_cost: f64,
    /// Summed cost at the fit.
    pub cost: f64,
    /// Powell iterations.
    pub iterations: u32,
    /// Cost evaluations (each flies every case).
    pub cost_evaluations: u64,
    /// Converged.
    pub converged: bool,
    /// Per-case costs.
    pub cases: Vec<EngineOutCaseCost>,
}

struct FitCost<'a> {
    model: &'a Model,
    table: &'a ChiTable,
    cases: Vec<(f64, f64)>, // (t_eo, dh_eo_ft)
    targets: Targets,
}

impl FitCost<'_> {
    fn case_cost(&self, t_eo: f64, dh_eo: f64, c: &EngineOutCase) -> f64 {
        let adjusted = match apply_engine_out(
            self.table,
            dh_eo,
            self.model.core.count,
            self.model.core.max_throttle_pct,
            c,
        ) {
            Ok(t) => t,
            Err(_) => return INFEASIBLE,
        };
        match fly_to_separation(self.model, &adjusted, Some(t_eo)) {
            Ok((sep, _)) => {
                let j = self.targets.cost(&sep);
                if j.is_finite() {
                    j
                } else {
                    INFEASIBLE
                }
            }
            Err(_) => INFEASIBLE,
        }
    }

    /// Each case's cost, the cases split over two threads.
    fn case_costs(&self, c: &EngineOutCase) -> Vec<f64> {
        let half = self.cases.len().div_ceil(2);
        let (a, b) = self.cases.split_at(half);
        let run = |part: &[(f64, f64)]| {
            part.iter()
                .map(|&(t, dh)| self.case_cost(t, dh, c))
                .collect::<Vec<f64>>()
        };
        std::thread::scope(|scope| {
            let second = scope.spawn(|| run(b));
            let mut out = run(a);
            match second.join() {
                Ok(v) => out.extend(v),
                // A panic in a flight is a bug; score the cases infeasible rather than abort.
                Err(_) => out.extend(std::iter::repeat_n(INFEASIBLE, b.len())),
            }
            out
        })
    }
}

impl CostFunction for FitCost<'_> {
    fn cost(&mut self, x: &[f64]) -> f64 {
        let c = EngineOutCase {
            c1_deg_per_ft: x[0],
            c2_deg_per_ft2: x[1],
        };
        let s: f64 = self.case_costs(&c).iter().sum();
        s.min(INFEASIBLE)
    }
}

/// Progress of the engine-out fit after each Powell iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitProgress {
    /// Iteration just completed.
    pub iteration: u32,
    /// Summed cost.
    pub cost: f64,
    /// Cost evaluations so far.
    pub evaluations: u64,
    /// Current coefficients.
    pub coefficients: EngineOutCase,
}

/// Fit (c1, c2) minimising the summed section-6 cost over engine-out cases
/// (MODEL.md §9): the design's Powell with the case's solver settings, no
/// bounds, from the case's coefficients with initial steps 1e-5 deg/ft and
/// 1e-10 deg/ft^2. `on_iteration` sees every iteration (return `Break` to
/// stop early; the result is then flagged not converged).
///
/// The cases are flown on two threads (they are independent).
pub fn fit_engine_out_with(
    model: &Model,
    table: &ChiTable,
    times_s: Option<&[f64]>,
    mut on_iteration: impl FnMut(&FitProgress) -> std::ops::ControlFlow<()>,
) -> Result<EngineOutFit, AdjustError> {
    let times: Vec<f64> = match times_s {
        Some(t) => t.to_vec(),
        None => default_engine_out_times_s(model),
    };
    if times.is_empty() {
        return Err(CaseError::invalid("engine_out_times_s", "no engine-out case to fit").into());
    }
    let mut cases = Vec::with_capacity(times.len());
    for &t in &times {
        cases.push((t, engine_out_delta_altitude_ft(model, table, t)?));
    }
    let start = model.case.mission.engine_out;
    let mut cost = FitCost {
        model,
        table,
        cases,
        targets: Targets::of(model),
    };
    let x0 = [start.c1_deg_per_ft, start.c2_deg_per_ft2];
    let start_cost = cost.cost(&x0);
    let zero = EngineOutCase::default();
    let zero_costs = cost.case_costs(&zero);
    let mut obs = |r: &optim::IterationReport<'_>| {
        on_iteration(&FitProgress {
            iteration: r.iteration,
            cost: r.cost,
            evaluations: r.evaluations,
            coefficients: EngineOutCase {
                c1_deg_per_ft: r.x[0],
                c2_deg_per_ft2: r.x[1],
            },
        })
    };
    let s = &model.case.mission.solver;
    let settings = PowellSettings {
        ftol: s.ftol,
        cost_tolerance: s.cost_tolerance,
        max_iterations: s.max_iterations,
    };
    let outcome = optim::powell(&mut cost, &x0, &[1e-5, 1e-10], &settings, &mut obs)
        .map_err(|e| CaseError::invalid("engine_out", e.to_string()))?;
    let fitted = EngineOutCase {
        c1_deg_per_ft: outcome.x[0],
        c2_deg_per_ft2: outcome.x[1],
    };
    let fitted_costs = cost.case_costs(&fitted);
    Ok(EngineOutFit {
        coefficients: fitted,
        start_cost,
        zero_cost: zero_costs.iter().sum::<f64>().min(INFEASIBLE),
        cost: outcome.cost,
        iterations: outcome.iterations,
        cost_evaluations: outcome.evaluations,
        converged: outcome.status == PowellStatus::Converged,
        cases: cost
            .cases
            .iter()
            .zip(zero_costs.iter().zip(&fitted_costs))
            .map(|(&(t, dh), (&z, &f))| EngineOutCaseCost {
                engine_out_s: t,
                delta_altitude_ft: dh,
                cost_unadjusted: z,
                cost_fitted: f,
            })
            .collect(),
    })
}
