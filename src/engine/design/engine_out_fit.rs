//! The fit of the engine-out pitch I-Load coefficients (c1, c2)
//! (MODEL.md §9): the coefficient set that minimises the summed §6 cost at
//! SRB separation over a set of engine-out times, each case flown as the
//! engine-out flight (the table up to t_eo, the modified table after; see
//! [`crate::flight::fly`]).
//!
//! The objective is a sum of squares, two residuals per case,
//! r = (sqrt(w_h) (hdot - hdot_d)/hdot_d, sqrt(w_psi) wrap180(psi - psi_d)/psi_d),
//! so it is handed to the generic least-squares solver
//! ([`crate::solvers::lsq`], Levenberg–Marquardt) in variables
//! scaled by the heritage initial steps (1e-5 deg/ft, 1e-10 deg/ft^2),
//! each case a residual block flown on the worker threads. The heritage
//! Powell on the same summed cost stays available
//! ([`FitSolver::Powell`]).
//!
//! Each case's flight up to t_eo does not depend on (c1, c2): it is flown
//! once, and every evaluation continues it from its checkpoint at t_eo
//! (bit for bit the flight [`crate::flight::fly::fly_table`] makes, which
//! the tests check).

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::{SeparationErrors, Targets};
use crate::error::CaseError;
use crate::flight::adjust::apply_engine_out;
use crate::flight::chi_table::ChiTable;
use crate::flight::fly::{engine_out_checkpoint, fly_from_checkpoint, FlyError};
use crate::flight::sim::{Checkpoint, SeparationState};
use crate::models::case::EngineOutCase;
use crate::models::model::Model;
use crate::solvers::lsq::{
    self, Differences, LeastSquaresProblem, LsqReport, LsqSettings, LsqStatus,
};
use crate::solvers::optim::{self, CostFunction, PowellSettings, PowellStatus, INFEASIBLE};

/// The heritage initial steps of the fit (MODEL.md §9), also the scale of
/// the least-squares variables: (1e-5 deg/ft, 1e-10 deg/ft^2).
pub const FIT_STEPS: [f64; 2] = [1e-5, 1e-10];

/// Which solver fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitSolver {
    /// Levenberg–Marquardt on the stacked residuals (the default).
    #[default]
    LevenbergMarquardt,
    /// The heritage Powell on the summed cost.
    Powell,
}

impl FitSolver {
    /// `levenberg_marquardt` or `powell`.
    pub fn as_str(self) -> &'static str {
        match self {
            FitSolver::LevenbergMarquardt => "levenberg_marquardt",
            FitSolver::Powell => "powell",
        }
    }
}

impl std::str::FromStr for FitSolver {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "lm" | "levenberg_marquardt" | "levenberg-marquardt" => {
                Ok(FitSolver::LevenbergMarquardt)
            }
            "powell" => Ok(FitSolver::Powell),
            other => Err(format!(
                "must be \"lm\" (Levenberg-Marquardt) or \"powell\" (got {other:?})"
            )),
        }
    }
}

/// Options of a fit.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FitOptions {
    /// The solver.
    pub solver: FitSolver,
    /// Engine-out times since liftoff \[s\] (default: every 10 s from 10 s
    /// after liftoff to 10 s before separation).
    pub times_s: Option<Vec<f64>>,
    /// The start (default: the mission's coefficients).
    pub start: Option<EngineOutCase>,
    /// Worker threads flying the cases (0: the available cores).
    pub threads: usize,
}

/// Why a fit was refused or failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// A bad argument (field named).
    #[error("{0}")]
    Case(#[from] CaseError),
    /// The flight to an engine out failed (the nominal flight itself).
    #[error("engine out at {t_eo_s} s: {error}")]
    Flight {
        /// The case's t_eo \[s\].
        t_eo_s: f64,
        /// The failure.
        error: FlyError,
    },
    /// No case can be flown at the start coefficients.
    #[error("no feasible start: a case cannot be flown at the start coefficients")]
    InfeasibleStart,
    /// The observer stopped the fit.
    #[error("fit cancelled at iteration {iteration}")]
    Cancelled {
        /// The iteration at which it stopped.
        iteration: u32,
    },
}

/// One engine-out case of a fit, before and after.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitCase {
    /// t_eo since liftoff \[s\].
    pub t_eo_s: f64,
    /// dh_eo: the flight's delta altitude at t_eo \[ft\].
    pub dh_eo_ft: f64,
    /// The §6 cost at separation with the fitted coefficients.
    pub cost: f64,
    /// Separation errors with the fitted coefficients.
    pub errors: SeparationErrors,
    /// The §6 cost with the start coefficients.
    pub cost_start: f64,
    /// Separation errors with the start coefficients.
    pub errors_start: SeparationErrors,
}

/// The result of a fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EngineOutFit {
    /// Fitted c1 \[deg/ft\].
    pub c1_deg_per_ft: f64,
    /// Fitted c2 \[deg/ft^2\].
    pub c2_deg_per_ft2: f64,
    /// The solver.
    pub solver: FitSolver,
    /// Summed §6 cost over the cases at the fit.
    pub summed_cost: f64,
    /// Summed cost at the start coefficients.
    pub summed_cost_start: f64,
    /// The start coefficients.
    pub start: EngineOutCase,
    /// Whether a convergence test was met.
    pub converged: bool,
    /// Why the solver stopped (`cost_reduction`, `small_step`,
    /// `max_iterations`, … for Levenberg–Marquardt; `converged`,
    /// `max_iterations`, `brent_max_iterations` for Powell).
    pub stop_reason: String,
    /// Solver iterations.
    pub iterations: u32,
    /// Evaluations of the summed cost (each flies every case).
    pub evaluations: u64,
    /// Flights flown, the setup flights to each t_eo included (the fit's
    /// flights continue from t_eo, so most are partial flights).
    pub flights: u64,
    /// Wall time of the fit \[s\].
    pub wall_s: f64,
    /// What every case flew after its engine out (always the modified
    /// table: the fit is of the engine-out flight).
    pub table_flown: String,
    /// The cases, in time order.
    pub cases: Vec<FitCase>,
}

impl EngineOutFit {
    /// The fitted coefficients.
    pub fn coefficients(&self) -> EngineOutCase {
        EngineOutCase {
            c1_deg_per_ft: self.c1_deg_per_ft,
            c2_deg_per_ft2: self.c2_deg_per_ft2,
        }
    }
}

/// Progress of a fit, after each solver iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitProgress {
    /// The iteration just made.
    pub iteration: u32,
    /// Summed cost at the current coefficients.
    pub summed_cost: f64,
    /// The current coefficients.
    pub coefficients: EngineOutCase,
    /// Flights flown so far.
    pub flights: u64,
    /// Levenberg–Marquardt: whether the trial step was accepted.
    pub accepted: Option<bool>,
    /// Levenberg–Marquardt: the damping for the next step.
    pub damping: Option<f64>,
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

/// Most engine-out cases of one fit.
pub const MAX_FIT_CASES: usize = 100;

/// The engine-out times and start coefficients of a fit, defaults filled
/// in, or the first rule they break: at least one and at most
/// [`MAX_FIT_CASES`] times, each finite, after liftoff and before
/// separation (0 < t_eo < t_sep - t_lo), in strictly increasing order
/// (field `engine_out_times_s[i]`); finite start coefficients (field
/// `start.c1_deg_per_ft` / `start.c2_deg_per_ft2`). Nothing is flown.
pub fn checked_options(
    model: &Model,
    options: &FitOptions,
) -> Result<(Vec<f64>, EngineOutCase), CaseError> {
    let times = match &options.times_s {
        Some(t) => t.clone(),
        None => default_engine_out_times_s(model),
    };
    if times.is_empty() {
        return Err(CaseError::invalid(
            "engine_out_times_s",
            "no engine-out case to fit (give at least one time)",
        ));
    }
    if times.len() > MAX_FIT_CASES {
        return Err(CaseError::invalid(
            "engine_out_times_s",
            format!(
                "at most {MAX_FIT_CASES} engine-out cases (got {})",
                times.len()
            ),
        ));
    }
    let flight_s = model.separation_time_s - model.liftoff.time_s;
    for (i, &t) in times.iter().enumerate() {
        let field = format!("engine_out_times_s[{i}]");
        if !t.is_finite() {
            return Err(CaseError::invalid(
                field,
                format!("must be finite (got {t})"),
            ));
        }
        if !(t > 0.0 && t < flight_s) {
            return Err(CaseError::invalid(
                field,
                format!(
                    "must lie after liftoff and before SRB separation, 0 < t < {flight_s} s (got {t})"
                ),
            ));
        }
        if i > 0 && t <= times[i - 1] {
            return Err(CaseError::invalid(
                field,
                format!(
                    "times must be strictly increasing (got {t} after {})",
                    times[i - 1]
                ),
            ));
        }
    }
    let start = options.start.unwrap_or(model.case.mission.engine_out);
    if !start.c1_deg_per_ft.is_finite() {
        return Err(CaseError::invalid(
            "start.c1_deg_per_ft",
            format!("must be finite (got {})", start.c1_deg_per_ft),
        ));
    }
    if !start.c2_deg_per_ft2.is_finite() {
        return Err(CaseError::invalid(
            "start.c2_deg_per_ft2",
            format!("must be finite (got {})", start.c2_deg_per_ft2),
        ));
    }
    Ok((times, start))
}

/// Whether a fit can start, checked before it is queued: the options
/// ([`checked_options`]), the table, each case's nominal flight to its
/// engine out, and each case's engine-out flight at the start coefficients
/// to SRB separation: the flights [`fit_engine_out`] makes before its first
/// iteration (one flight per case in all, on this thread), so that a fit
/// that cannot start is refused instead of queued and failed. The options'
/// times and start, defaults filled in, when it can.
///
/// # Errors
/// [`CaseError`] naming the field: `engine_out_times_s[i]` when the flight
/// to that engine out fails, `start` when the engine-out flight of case i
/// cannot be flown with the start coefficients (the fit would end with
/// [`FitError::InfeasibleStart`]), and every rule of [`checked_options`].
pub fn check_fit_start(
    model: &Model,
    table: &ChiTable,
    options: &FitOptions,
) -> Result<(Vec<f64>, EngineOutCase), CaseError> {
    let (times, start) = checked_options(model, options)?;
    table
        .validate()
        .map_err(|e| CaseError::invalid("chi_table", e.to_string()))?;
    for (i, &t) in times.iter().enumerate() {
        let checkpoint = engine_out_checkpoint(model, table, t).map_err(|e| {
            CaseError::invalid(
                format!("engine_out_times_s[{i}]"),
                format!("the nominal flight to an engine out at {t} s cannot be flown: {e}"),
            )
        })?;
        let dh_eo_ft = checkpoint.delta_altitude_m() / crate::constants::M_PER_FT;
        let cannot = |why: String| {
            CaseError::invalid(
                "start",
                format!(
                    "the fit cannot start: with c1 = {} deg/ft and c2 = {} deg/ft^2 the engine-out \
                     flight of engine_out_times_s[{i}] = {t} s (dh_eo {dh_eo_ft:.0} ft) {why}",
                    start.c1_deg_per_ft, start.c2_deg_per_ft2
                ),
            )
        };
        let modified = apply_engine_out(
            table,
            dh_eo_ft,
            model.core.count,
            model.core.max_throttle_pct,
            &start,
        )
        .map_err(|e| cannot(format!("has no valid modified table ({e})")))?;
        let guidance = modified
            .guidance()
            .map_err(|e| cannot(format!("has no valid modified table ({e})")))?;
        fly_from_checkpoint(model, &guidance, &checkpoint)
            .map_err(|e| cannot(format!("cannot be flown to SRB separation ({e})")))?;
    }
    Ok((times, start))
}

/// A case of the problem: its checkpoint at t_eo on the nominal flight.
struct Case {
    t_eo_s: f64,
    dh_eo_ft: f64,
    checkpoint: Checkpoint,
}

/// The fit as a least-squares problem: one block of two residuals per case.
struct FitProblem<'a> {
    model: &'a Model,
    table: &'a ChiTable,
    cases: Vec<Case>,
    targets: Targets,
    flights: AtomicU64,
    /// Raised: every flight not yet begun is refused at once (see
    /// [`fit_engine_out_until`]).
    stop: &'a (dyn Fn() -> bool + Sync),
}

impl FitProblem<'_> {
    /// The case's engine-out flight with coefficients `c`: from its
    /// checkpoint at t_eo on the table modified at dh_eo.
    fn fly(&self, case: &Case, c: &EngineOutCase) -> Option<SeparationState> {
        if (self.stop)() {
            return None;
        }
        self.flights.fetch_add(1, Ordering::Relaxed);
        let modified = apply_engine_out(
            self.table,
            case.dh_eo_ft,
            self.model.core.count,
            self.model.core.max_throttle_pct,
            c,
        )
        .ok()?;
        let guidance = modified.guidance().ok()?;
        fly_from_checkpoint(self.model, &guidance, &case.checkpoint)
            .ok()
            .map(|(sep, _)| sep)
    }

    /// The two weighted residuals whose squares sum to the §6 cost.
    fn residuals(&self, sep: &SeparationState) -> [f64; 2] {
        let t = &self.targets;
        let e = t.errors(sep);
        [
            t.weight_altitude_rate.sqrt() * e.altitude_rate_m_s / t.altitude_rate_m_s,
            t.weight_heading.sqrt() * e.heading_deg / t.heading_deg,
        ]
    }

    fn coefficients(x: &[f64]) -> EngineOutCase {
        EngineOutCase {
            c1_deg_per_ft: x[0],
            c2_deg_per_ft2: x[1],
        }
    }

    /// Every case flown at `c`, on `threads` threads: (cost, errors) each.
    fn outcomes(&self, c: &EngineOutCase, threads: usize) -> Option<Vec<(f64, SeparationErrors)>> {
        let per_case = PerCase { problem: self };
        let r = lsq::evaluate_residuals(&per_case, &[c.c1_deg_per_ft, c.c2_deg_per_ft2], threads)?;
        Some(
            r.chunks(4)
                .map(|v| {
                    (
                        v[0],
                        SeparationErrors {
                            altitude_rate_m_s: v[1],
                            heading_deg: v[2],
                        },
                    )
                })
                .collect(),
        )
    }
}

impl LeastSquaresProblem for FitProblem<'_> {
    fn blocks(&self) -> usize {
        self.cases.len()
    }
    fn residual_count(&self, _block: usize) -> usize {
        2
    }
    fn block_residuals(&self, block: usize, x: &[f64], out: &mut [f64]) -> bool {
        match self.fly(&self.cases[block], &Self::coefficients(x)) {
            Some(sep) => {
                out.copy_from_slice(&self.residuals(&sep));
                true
            }
            None => false,
        }
    }
}

/// The per-case report as a "problem" of four values per case (cost,
/// hdot error, heading error, unused), so that it is flown on the same
/// worker threads as the solver's evaluations.
struct PerCase<'a, 'b> {
    problem: &'b FitProblem<'a>,
}

impl LeastSquaresProblem for PerCase<'_, '_> {
    fn blocks(&self) -> usize {
        self.problem.cases.len()
    }
    fn residual_count(&self, _block: usize) -> usize {
        4
    }
    fn block_residuals(&self, block: usize, x: &[f64], out: &mut [f64]) -> bool {
        let p = self.problem;
        match p.fly(&p.cases[block], &FitProblem::coefficients(x)) {
            Some(sep) => {
                let e = p.targets.errors(&sep);
                out.copy_from_slice(&[
                    p.targets.cost(&sep),
                    e.altitude_rate_m_s,
                    e.heading_deg,
                    0.0,
                ]);
                true
            }
            None => false,
        }
    }
}

/// Powell's cost: the summed §6 cost (|r|^2), cases on the threads.
struct SummedCost<'a, 'b> {
    problem: &'b FitProblem<'a>,
    threads: usize,
}

impl CostFunction for SummedCost<'_, '_> {
    fn cost(&mut self, x: &[f64]) -> f64 {
        match lsq::evaluate_residuals(self.problem, x, self.threads) {
            Some(r) => r.iter().map(|v| v * v).sum::<f64>().min(INFEASIBLE),
            None => INFEASIBLE,
        }
    }
}

/// The Levenberg–Marquardt settings of the fit, from the mission's solver
/// settings: at most `max_iterations` trial steps; converged when an
/// accepted step's actual and predicted relative reductions of the summed
/// cost are both <= `ftol` (the §6 tolerance, 1e-10 by default), or the
/// scaled step falls below 1e-8 relative, or the summed cost reaches
/// `cost_tolerance`. Central differences with a step of 1e-3 of the
/// heritage steps (1e-8 deg/ft, 1e-13 deg/ft^2): large enough that the
/// flights' round-off (~1e-13 relative in the residuals) stays far below
/// the differences, small enough that the curvature error (O(h^2)) does too.
pub fn lsq_settings(model: &Model, threads: usize) -> LsqSettings {
    let s = &model.case.mission.solver;
    LsqSettings {
        max_iterations: s.max_iterations,
        ftol: s.ftol,
        xtol: 1e-8,
        gtol: 0.0,
        cost_tolerance: s.cost_tolerance,
        differences: Differences::Central,
        fd_step: 1e-3,
        initial_damping: 1e-3,
        threads,
    }
}

/// Fit (c1, c2) on `table` (the nominal, slip-adjusted table) over the
/// engine-out cases (MODEL.md §9). `on_iteration` sees every iteration
/// (return `Break` to cancel).
pub fn fit_engine_out(
    model: &Model,
    table: &ChiTable,
    options: &FitOptions,
    on_iteration: impl FnMut(&FitProgress) -> ControlFlow<()>,
) -> Result<EngineOutFit, FitError> {
    fit_engine_out_until(model, table, options, on_iteration, &|| false)
}

/// [`fit_engine_out`] that also stops between two flights: `stop` is asked
/// before every flight of the fit (the setup flights to each t_eo, and
/// every evaluation's), on whichever thread flies it, and once it answers
/// true the fit ends with [`FitError::Cancelled`] after the flights already
/// in the air (at most one per thread), not at the solver's next
/// iteration, which can be seconds of flights away (a Powell line search,
/// a Jacobian of many cases). A plain closure (an `AtomicBool` read), so
/// that the caller's cancellation and shutdown reach the fit without the
/// engine knowing of them.
pub fn fit_engine_out_until(
    model: &Model,
    table: &ChiTable,
    options: &FitOptions,
    mut on_iteration: impl FnMut(&FitProgress) -> ControlFlow<()>,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<EngineOutFit, FitError> {
    let stopped = |iteration: u32| stop().then_some(FitError::Cancelled { iteration });
    let t0 = Instant::now();
    let threads = if options.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        options.threads
    };
    let (times, start) = checked_options(model, options)?;
    table
        .validate()
        .map_err(|e| CaseError::invalid("chi_table", e.to_string()))?;

    // The nominal flight to each t_eo, once (on the threads).
    let setups = checkpoints(model, table, &times, threads, stop);
    if let Some(e) = stopped(0) {
        return Err(e);
    }
    let mut cases = Vec::with_capacity(times.len());
    for (&t_eo_s, cp) in times.iter().zip(setups) {
        let checkpoint = cp.map_err(|error| FitError::Flight { t_eo_s, error })?;
        cases.push(Case {
            t_eo_s,
            dh_eo_ft: checkpoint.delta_altitude_m() / crate::constants::M_PER_FT,
            checkpoint,
        });
    }
    let problem = FitProblem {
        model,
        table,
        cases,
        targets: Targets::of(model),
        flights: AtomicU64::new(times.len() as u64),
        stop,
    };
    let before = problem.outcomes(&start, threads);
    if let Some(e) = stopped(0) {
        return Err(e);
    }
    let before = before.ok_or(FitError::InfeasibleStart)?;
    let x0 = [start.c1_deg_per_ft, start.c2_deg_per_ft2];

    let (x, iterations, evaluations, converged, stop_reason) = match options.solver {
        FitSolver::LevenbergMarquardt => {
            let settings = lsq_settings(model, threads);
            let mut obs = |r: &LsqReport<'_>| {
                // Stopped: no report of an iteration made of refused flights.
                if stop() {
                    return ControlFlow::Break(());
                }
                on_iteration(&FitProgress {
                    iteration: r.iteration,
                    summed_cost: r.cost,
                    coefficients: FitProblem::coefficients(r.x),
                    flights: problem.flights.load(Ordering::Relaxed),
                    accepted: Some(r.accepted),
                    damping: Some(r.damping),
                })
            };
            let out = lsq::levenberg_marquardt(&problem, &x0, &FIT_STEPS, &settings, &mut obs)
                .map_err(|e| CaseError::invalid("engine_out", e.to_string()))?;
            // Stopped between flights: whatever the solver made of the
            // refused flights, the fit was cancelled.
            if let Some(e) = stopped(out.iterations) {
                return Err(e);
            }
            match out.status {
                LsqStatus::InfeasibleStart => return Err(FitError::InfeasibleStart),
                LsqStatus::Cancelled => {
                    return Err(FitError::Cancelled {
                        iteration: out.iterations,
                    })
                }
                _ => {}
            }
            (
                out.x,
                out.iterations,
                out.evaluations,
                out.status.converged(),
                out.status.as_str().to_string(),
            )
        }
        FitSolver::Powell => {
            let s = &model.case.mission.solver;
            let settings = PowellSettings {
                ftol: s.ftol,
                cost_tolerance: s.cost_tolerance,
                max_iterations: s.max_iterations,
            };
            let mut cost = SummedCost {
                problem: &problem,
                threads,
            };
            let mut obs = |r: &optim::IterationReport<'_>| {
                if stop() {
                    return ControlFlow::Break(());
                }
                on_iteration(&FitProgress {
                    iteration: r.iteration,
                    summed_cost: r.cost,
                    coefficients: FitProblem::coefficients(r.x),
                    flights: problem.flights.load(Ordering::Relaxed),
                    accepted: None,
                    damping: None,
                })
            };
            let out = optim::powell(&mut cost, &x0, &FIT_STEPS, &settings, &mut obs)
                .map_err(|e| CaseError::invalid("engine_out", e.to_string()))?;
            if let Some(e) = stopped(out.iterations) {
                return Err(e);
            }
            let reason = match out.status {
                PowellStatus::Converged => "converged",
                PowellStatus::MaxIterations => "max_iterations",
                PowellStatus::BrentMaxIterations => "brent_max_iterations",
                PowellStatus::NoFeasibleStart => return Err(FitError::InfeasibleStart),
                PowellStatus::Cancelled => {
                    return Err(FitError::Cancelled {
                        iteration: out.iterations,
                    })
                }
            };
            (
                out.x,
                out.iterations,
                out.evaluations,
                out.status == PowellStatus::Converged,
                reason.to_string(),
            )
        }
    };
    let fitted = FitProblem::coefficients(&x);
    // The solver ended at a point it evaluated, so this cannot fail
    // (unless stopped meanwhile).
    let after = problem.outcomes(&fitted, threads);
    if let Some(e) = stopped(iterations) {
        return Err(e);
    }
    let after = after.ok_or(FitError::InfeasibleStart)?;
    let cases: Vec<FitCase> = problem
        .cases
        .iter()
        .zip(before.iter().zip(&after))
        .map(|(c, (b, a))| FitCase {
            t_eo_s: c.t_eo_s,
            dh_eo_ft: c.dh_eo_ft,
            cost: a.0,
            errors: a.1,
            cost_start: b.0,
            errors_start: b.1,
        })
        .collect();
    Ok(EngineOutFit {
        c1_deg_per_ft: fitted.c1_deg_per_ft,
        c2_deg_per_ft2: fitted.c2_deg_per_ft2,
        solver: options.solver,
        summed_cost: cases.iter().map(|c| c.cost).sum(),
        summed_cost_start: cases.iter().map(|c| c.cost_start).sum(),
        start,
        converged,
        stop_reason,
        iterations,
        evaluations,
        flights: problem.flights.load(Ordering::Relaxed),
        wall_s: t0.elapsed().as_secs_f64(),
        table_flown: crate::flight::fly::EngineOutTable::Modified
            .as_str()
            .to_string(),
        cases,
    })
}

/// The nominal flight's checkpoint at each time, on the threads.
fn checkpoints(
    model: &Model,
    table: &ChiTable,
    times: &[f64],
    threads: usize,
    stop: &(dyn Fn() -> bool + Sync),
) -> Vec<Result<Checkpoint, FlyError>> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let work = || {
        let mut done = Vec::new();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            // Stopped: the caller sees the stop before these results.
            if i >= times.len() || stop() {
                break done;
            }
            done.push((i, engine_out_checkpoint(model, table, times[i])));
        }
    };
    let mut parts: Vec<(usize, Result<Checkpoint, FlyError>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (1..threads.min(times.len()))
            .map(|_| scope.spawn(work))
            .collect();
        let mut all = work();
        for h in handles {
            match h.join() {
                Ok(p) => all.extend(p),
                Err(e) => std::panic::resume_unwind(e),
            }
        }
        all
    });
    parts.sort_by_key(|(i, _)| *i);
    parts.into_iter().map(|(_, r)| r).collect()
}
