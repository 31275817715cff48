//! The design problem (MODEL.md §6) and the design result (§7, §12).
//!
//! The cost over (launch azimuth, pitch rate) knows nothing of Powell; the
//! minimiser in [`crate::solvers::optim`] knows nothing of rockets. An
//! observer passed in by the caller sees every Powell iteration (progress,
//! cancellation) and, optionally, every evaluated point.

pub mod engine_out_fit;

use std::ops::ControlFlow;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::constants::wrap180_deg;
use super::error::{CaseError, SimError};
use crate::flight::chi_table::{ChiTable, ChiTableRecorder};
use crate::flight::sim::{
    simulate, EventTime, Guidance, NoRecorder, Recorder, RunOptions, RunOutput, SeparationState,
    VerticalRise,
};
use crate::models::case::{Case, DesignPoint};
use crate::models::model::Model;
use crate::solvers::newton::{self, NewtonSettings, NewtonStatus};
use crate::solvers::optim::{
    self, CostFunction, IterationReport, Observer, PowellSettings, PowellStatus, INFEASIBLE,
};

/// Cost weights and targets of MODEL.md §6.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Targets {
    /// hdot_d \[m/s\].
    pub altitude_rate_m_s: f64,
    /// psi_d \[deg\].
    pub heading_deg: f64,
    /// w_h.
    pub weight_altitude_rate: f64,
    /// w_psi.
    pub weight_heading: f64,
}

impl Targets {
    /// From a validated model.
    pub fn of(model: &Model) -> Targets {
        let m = &model.case.mission;
        Targets {
            altitude_rate_m_s: m.targets.altitude_rate_m_s,
            heading_deg: m.targets.heading_deg,
            weight_altitude_rate: m.weights.altitude_rate,
            weight_heading: m.weights.heading,
        }
    }

    /// J = w_h ((hdot - hdot_d)/hdot_d)^2 + w_psi (wrap180(psi - psi_d)/psi_d)^2.
    pub fn cost(&self, sep: &SeparationState) -> f64 {
        let eh = (sep.altitude_rate_m_s - self.altitude_rate_m_s) / self.altitude_rate_m_s;
        let ep = wrap180_deg(sep.heading_deg - self.heading_deg) / self.heading_deg;
        self.weight_altitude_rate * eh * eh + self.weight_heading * ep * ep
    }

    /// (altitude-rate error \[m/s\], wrapped heading error \[deg\]).
    pub fn errors(&self, sep: &SeparationState) -> SeparationErrors {
        SeparationErrors {
            altitude_rate_m_s: sep.altitude_rate_m_s - self.altitude_rate_m_s,
            heading_deg: wrap180_deg(sep.heading_deg - self.heading_deg),
        }
    }
}

/// Separation errors against the targets.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SeparationErrors {
    /// hdot - hdot_d \[m/s\].
    pub altitude_rate_m_s: f64,
    /// wrap180(psi - psi_d) \[deg\].
    pub heading_deg: f64,
}

/// The section-6 cost as a function of x = (psi_L \[deg\], thetadot \[deg/s\]).
pub struct DesignCost<'a> {
    model: &'a Model,
    /// The model's vertical rise, flown once for every point.
    rise: Option<VerticalRise>,
    targets: Targets,
    bounds: [[f64; 2]; 2],
    /// Every evaluated point and its cost, in order, when enabled.
    pub trace: Option<Vec<([f64; 2], f64)>>,
    /// The last few points flown and their costs, keyed by the bits of x.
    recent: Recent,
    /// The lowest-cost point the solver has had, with its run and the Chi
    /// Table candidates recorded on it (so that the final run at the
    /// solution, which is that point, need not be flown again).
    best: Option<Best>,
}

/// A point's flight with its Chi Table.
struct Best {
    key: [u64; 2],
    cost: f64,
    out: RunOutput,
    table: ChiTable,
}

/// The costs of the last [`RECENT`] points flown. Powell's method asks
/// again for points it has just had (the re-evaluations at the start of
/// the bracketing and of Brent's search, MODEL.md §6); they still count as
/// evaluations, but the same x gives the same flight to the bit, so its
/// cost is taken from here instead of flying it again.
#[derive(Debug, Default)]
struct Recent {
    entries: [Option<([u64; 2], f64)>; RECENT],
    next: usize,
}

/// Points [`Recent`] keeps.
const RECENT: usize = 8;

impl Recent {
    fn get(&self, key: [u64; 2]) -> Option<f64> {
        self.entries
            .iter()
            .flatten()
            .find(|(k, _)| *k == key)
            .map(|&(_, j)| j)
    }

    fn put(&mut self, key: [u64; 2], j: f64) {
        self.entries[self.next] = Some((key, j));
        self.next = (self.next + 1) % RECENT;
    }
}

impl<'a> DesignCost<'a> {
    /// The cost over a validated model.
    pub fn new(model: &'a Model) -> Self {
        let b = &model.case.mission.bounds;
        DesignCost {
            model,
            rise: VerticalRise::fly(model),
            targets: Targets::of(model),
            bounds: [b.launch_azimuth_deg, b.pitch_rate_deg_s],
            trace: None,
            recent: Recent::default(),
            best: None,
        }
    }

    /// J at a point: 1e30 strictly outside the bounds (no simulation) or on a
    /// run failure.
    pub fn evaluate(&self, azimuth_deg: f64, pitch_rate_deg_s: f64) -> f64 {
        self.fly([azimuth_deg, pitch_rate_deg_s], &mut NoRecorder)
            .map_or(INFEASIBLE, |(_, j)| j)
    }

    /// [`DesignCost::evaluate`], recording the Chi Table candidates on the
    /// way and keeping them if this is the lowest cost yet (≈130 samples,
    /// a small cost beside the run).
    fn evaluate_recorded(&mut self, azimuth_deg: f64, pitch_rate_deg_s: f64) -> f64 {
        let x = [azimuth_deg, pitch_rate_deg_s];
        let mut recorder = ChiTableRecorder::default();
        let Some((out, j)) = self.fly(x, &mut recorder) else {
            return INFEASIBLE;
        };
        if self.best.as_ref().is_none_or(|b| j < b.cost) {
            self.best = Some(Best {
                key: [x[0].to_bits(), x[1].to_bits()],
                cost: j,
                out,
                table: recorder.finish(),
            });
        }
        j
    }

    /// The run at `x` and its J, or `None` where J is 1e30: strictly
    /// outside the bounds (no simulation), a run failure, or a non-finite J.
    fn fly<R: Recorder>(&self, x: [f64; 2], recorder: &mut R) -> Option<(RunOutput, f64)> {
        if !self.inside(&x) {
            return None;
        }
        let out = run_at(self.model, self.rise.as_ref(), &x, recorder).ok()?;
        let j = self.targets.cost(&out.separation);
        j.is_finite().then_some((out, j))
    }

    fn inside(&self, x: &[f64; 2]) -> bool {
        x.iter()
            .zip(&self.bounds)
            .all(|(v, b)| *v >= b[0] && *v <= b[1])
    }

    /// The recorded flight at `x`, if it is the best point kept.
    fn recorded_at(&mut self, x: &[f64]) -> Option<(RunOutput, ChiTable)> {
        let key = [x[0].to_bits(), x[1].to_bits()];
        self.best
            .take()
            .filter(|b| b.key == key)
            .map(|b| (b.out, b.table))
    }
}

impl CostFunction for DesignCost<'_> {
    fn cost(&mut self, x: &[f64]) -> f64 {
        let key = [x[0].to_bits(), x[1].to_bits()];
        let j = match self.recent.get(key) {
            Some(j) => j,
            None => {
                let j = self.evaluate_recorded(x[0], x[1]);
                self.recent.put(key, j);
                j
            }
        };
        if let Some(t) = self.trace.as_mut() {
            t.push(([x[0], x[1]], j));
        }
        j
    }
}

/// Progress of a running design, as the observer sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Powell iteration just completed.
    pub iteration: u32,
    /// Cost at the end of it.
    pub cost: f64,
    /// Cost evaluations so far.
    pub evaluations: u64,
    /// Current point.
    pub point: DesignPoint,
}

/// Why a design did not converge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NotConverged {
    /// The iteration limit was reached.
    MaxIterations,
    /// Brent's line search ran out of iterations (result at its best point).
    BrentMaxIterations,
    /// Newton: no decrease along a step from a fresh finite-difference
    /// Jacobian (result at the best point).
    LineSearchFailed,
    /// Newton: the finite-difference Jacobian is singular.
    SingularJacobian,
    /// Newton: the solution lies outside the bounds (the iterate is on a
    /// bound and the step points out).
    RootOutsideBounds,
}

/// Which minimiser designs: the heritage Powell (MODEL.md §6, the default
/// for every day-of-launch design) or the Newton–Broyden root finder on
/// the two targets (docs/MODEL.md §13.1; [`crate::solvers::newton`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolverKind {
    /// Powell's method on the §6 cost.
    #[default]
    Powell,
    /// Safeguarded Newton–Broyden on the two separation errors.
    Newton,
}

impl NotConverged {
    /// The name used in results and summaries (the serde name).
    pub fn as_str(self) -> &'static str {
        match self {
            NotConverged::MaxIterations => "max_iterations",
            NotConverged::BrentMaxIterations => "brent_max_iterations",
            NotConverged::LineSearchFailed => "line_search_failed",
            NotConverged::SingularJacobian => "singular_jacobian",
            NotConverged::RootOutsideBounds => "root_outside_bounds",
        }
    }
}

impl SolverKind {
    /// The name used in requests, results and the CLI.
    pub fn as_str(self) -> &'static str {
        match self {
            SolverKind::Powell => "powell",
            SolverKind::Newton => "newton",
        }
    }
}

impl std::str::FromStr for SolverKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "powell" => Ok(SolverKind::Powell),
            "newton" => Ok(SolverKind::Newton),
            other => Err(format!("must be \"powell\" or \"newton\" (got {other:?})")),
        }
    }
}

/// A warm start for the Newton solver: a neighbouring design's solution
/// and the Jacobian of the scaled errors there (see [`NewtonStart::at`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonStart {
    /// Starting point.
    pub point: DesignPoint,
    /// d e / d x: rows (altitude-rate, heading) relative errors, columns
    /// (azimuth \[deg\], pitch rate \[deg/s\]).
    pub jacobian: [[f64; 2]; 2],
}

/// The solver a design uses, with its start.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Solver {
    /// Powell from the case's initial guess and steps.
    #[default]
    Powell,
    /// Newton from `start` (a warm start) or, when `None`, from the case's
    /// initial guess with a forward-difference Jacobian.
    Newton {
        /// Warm start.
        start: Option<NewtonStart>,
    },
}

impl Solver {
    /// Its kind.
    pub fn kind(&self) -> SolverKind {
        match self {
            Solver::Powell => SolverKind::Powell,
            Solver::Newton { .. } => SolverKind::Newton,
        }
    }
}

/// Why a design produced no result.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DesignError {
    /// The case is invalid.
    #[error("case error: {0}")]
    Case(#[from] CaseError),
    /// The initial guess scores 1e30: no feasible run.
    #[error("no feasible run: the initial guess fails ({0})")]
    NoFeasibleRun(String),
    /// The observer cancelled the design.
    #[error("design cancelled at iteration {iteration}")]
    Cancelled {
        /// Iteration at which it stopped.
        iteration: u32,
    },
    /// The final run at the solution failed (cannot normally happen: the
    /// solution scored below 1e30).
    #[error("final run at the solution failed: {0}")]
    FinalRun(SimError),
}

/// The design result (MODEL.md §12).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignResult {
    /// Final design point.
    pub solution: DesignPoint,
    /// The solver that produced it.
    #[serde(default)]
    pub solver: SolverKind,
    /// Powell iterations (the one that met the test included); for Newton,
    /// accepted steps.
    pub iterations: u32,
    /// Cost evaluations (every call, no caching).
    pub cost_evaluations: u64,
    /// Final J.
    pub cost: f64,
    /// Converged.
    pub converged: bool,
    /// Why not, when not converged.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<NotConverged>,
    /// The separation state at the solution.
    pub separation: SeparationState,
    /// Separation errors against the targets.
    pub separation_errors: SeparationErrors,
    /// Event times of the final run.
    pub events: Vec<EventTime>,
    /// SHA-256 of the Chi Table CSV.
    pub chi_table_sha256: String,
    /// The Chi Table.
    pub chi_table: ChiTable,
}

/// An observer adapter: forwards progress to a closure that may cancel.
struct ProgressObserver<F: FnMut(&Progress) -> ControlFlow<()>> {
    f: F,
}

impl<F: FnMut(&Progress) -> ControlFlow<()>> Observer for ProgressObserver<F> {
    fn on_iteration(&mut self, r: &IterationReport<'_>) -> ControlFlow<()> {
        (self.f)(&Progress {
            iteration: r.iteration,
            cost: r.cost,
            evaluations: r.evaluations,
            point: DesignPoint {
                launch_azimuth_deg: r.x[0],
                pitch_rate_deg_s: r.x[1],
            },
        })
    }
}

/// Options of a design.
#[derive(Debug, Clone, Copy, Default)]
pub struct DesignOptions {
    /// Record every evaluated point (for the design-space plot).
    pub trace_points: bool,
    /// The minimiser (Powell unless asked).
    pub solver: Solver,
}

/// A design and, when asked, the points Powell evaluated.
#[derive(Debug, Clone)]
pub struct DesignRun {
    /// The result.
    pub result: DesignResult,
    /// Evaluated points ([psi_L, thetadot], J), in order.
    pub trace: Option<Vec<([f64; 2], f64)>>,
}

/// Design a Chi Table for a case (MODEL.md §6–7).
pub fn design_case(case: &Case) -> Result<DesignResult, DesignError> {
    let model = Model::from_case(case)?;
    design(&model, DesignOptions::default(), |_| {
        ControlFlow::Continue(())
    })
    .map(|r| r.result)
}

/// Design on a validated model, reporting each Powell iteration to
/// `on_iteration` (return `Break` to cancel).
pub fn design<F>(
    model: &Model,
    options: DesignOptions,
    on_iteration: F,
) -> Result<DesignRun, DesignError>
where
    F: FnMut(&Progress) -> ControlFlow<()>,
{
    let mission = &model.case.mission;
    let mut cost = DesignCost::new(model);
    if options.trace_points {
        cost.trace = Some(Vec::new());
    }
    let settings = PowellSettings {
        ftol: mission.solver.ftol,
        cost_tolerance: mission.solver.cost_tolerance,
        max_iterations: mission.solver.max_iterations,
    };
    let x0 = [
        mission.initial_guess.launch_azimuth_deg,
        mission.initial_guess.pitch_rate_deg_s,
    ];
    let step = [
        mission.initial_step.launch_azimuth_deg,
        mission.initial_step.pitch_rate_deg_s,
    ];
    if let Solver::Newton { start } = options.solver {
        return design_newton(model, &mut cost, start, on_iteration);
    }
    let mut observer = ProgressObserver { f: on_iteration };
    let outcome = optim::powell(&mut cost, &x0, &step, &settings, &mut observer)
        .map_err(|e| CaseError::invalid("mission.solver", e.to_string()))?;
    let reason = match outcome.status {
        PowellStatus::Converged => None,
        PowellStatus::MaxIterations => Some(NotConverged::MaxIterations),
        PowellStatus::BrentMaxIterations => Some(NotConverged::BrentMaxIterations),
        PowellStatus::Cancelled => {
            return Err(DesignError::Cancelled {
                iteration: outcome.iterations,
            })
        }
        PowellStatus::NoFeasibleStart => {
            return Err(no_feasible_run(
                model,
                x0,
                "the initial guess lies outside the bounds",
            ));
        }
    };
    let solution = DesignPoint {
        launch_azimuth_deg: outcome.x[0],
        pitch_rate_deg_s: outcome.x[1],
    };
    let trace = cost.trace.take();
    let recorded = cost.recorded_at(&outcome.x);
    finish(
        model,
        cost.rise.as_ref(),
        SolverKind::Powell,
        solution,
        (outcome.iterations, outcome.evaluations, outcome.cost),
        reason,
        trace,
        recorded,
    )
}

/// The final run at the solution, with the Chi Table recorder (or that
/// run already made, `recorded`, when the solver's last evaluation was at
/// the solution with the recorder on).
#[allow(clippy::too_many_arguments)]
fn finish(
    model: &Model,
    rise: Option<&VerticalRise>,
    solver: SolverKind,
    solution: DesignPoint,
    (iterations, cost_evaluations, cost): (u32, u64, f64),
    reason: Option<NotConverged>,
    trace: Option<Vec<([f64; 2], f64)>>,
    recorded: Option<(RunOutput, ChiTable)>,
) -> Result<DesignRun, DesignError> {
    let (out, chi_table) = match recorded {
        Some(r) => r,
        None => {
            let mut recorder = ChiTableRecorder::default();
            let x = [solution.launch_azimuth_deg, solution.pitch_rate_deg_s];
            let out = run_at(model, rise, &x, &mut recorder).map_err(DesignError::FinalRun)?;
            (out, recorder.finish())
        }
    };
    let targets = Targets::of(model);
    Ok(DesignRun {
        result: DesignResult {
            solution,
            solver,
            iterations,
            cost_evaluations,
            cost,
            converged: reason.is_none(),
            reason,
            separation: out.separation,
            separation_errors: targets.errors(&out.separation),
            events: out.events,
            chi_table_sha256: chi_table.csv_sha256(),
            chi_table,
        },
        trace,
    })
}

/// The scaled separation errors the Newton solver drives to zero:
/// ((hdot - hdot_d)/hdot_d, wrap180(psi - psi_d)/psi_d). They are the §6
/// cost's terms without the weights: Newton solves for both targets, so a
/// zero weight (which makes Powell ignore a target) cannot make its
/// Jacobian singular.
pub fn scaled_errors(targets: &Targets, sep: &SeparationState) -> [f64; 2] {
    let e = targets.errors(sep);
    [
        e.altitude_rate_m_s / targets.altitude_rate_m_s,
        e.heading_deg / targets.heading_deg,
    ]
}

/// The Newton solver's settings from the case: tolerance the §6
/// `cost_tolerance` applied to |e|^2, at most `max_iterations` steps,
/// forward-difference steps 1e-4 of `initial_step`, and no step larger than
/// 10 `initial_step` (the safeguard against a wild first step from a poor
/// Jacobian).
pub fn newton_settings(model: &Model) -> NewtonSettings {
    let m = &model.case.mission;
    let step = [
        m.initial_step.launch_azimuth_deg.abs(),
        m.initial_step.pitch_rate_deg_s.abs(),
    ];
    NewtonSettings {
        tolerance: m.solver.cost_tolerance,
        max_iterations: m.solver.max_iterations,
        fd_step: [1e-4 * step[0], 1e-4 * step[1]],
        max_step: [10.0 * step[0], 10.0 * step[1]],
        bounds: [m.bounds.launch_azimuth_deg, m.bounds.pitch_rate_deg_s],
        max_backtracks: 12,
    }
}

impl NewtonStart {
    /// A warm start at `point` of `model`, with the Jacobian by forward
    /// differences (three runs). `None` if a run fails.
    pub fn at(model: &Model, point: DesignPoint) -> Option<NewtonStart> {
        let targets = Targets::of(model);
        let settings = newton_settings(model);
        let rise = VerticalRise::fly(model);
        let run = |x: &[f64; 2]| -> Option<[f64; 2]> {
            run_separation(model, rise.as_ref(), x).map(|sep| scaled_errors(&targets, &sep))
        };
        let x = [point.launch_azimuth_deg, point.pitch_rate_deg_s];
        let e0 = run(&x)?;
        let jacobian =
            newton::forward_differences(&mut |x: &[f64; 2]| run(x), &x, &e0, &settings.fd_step)?;
        Some(NewtonStart { point, jacobian })
    }
}

fn run_separation(
    model: &Model,
    rise: Option<&VerticalRise>,
    x: &[f64; 2],
) -> Option<SeparationState> {
    run_at(model, rise, x, &mut NoRecorder)
        .ok()
        .map(|out| out.separation)
}

/// Why the start scored 1e30: the run's failure, or `outside` when it ran
/// (so it was refused for lying outside the bounds).
fn no_feasible_run(model: &Model, x0: [f64; 2], outside: &str) -> DesignError {
    DesignError::NoFeasibleRun(match run_at(model, None, &x0, &mut NoRecorder) {
        Err(e) => e.to_string(),
        Ok(_) => outside.to_string(),
    })
}

/// One run of the phase guidance at x = (psi_L, thetadot): every solver's
/// evaluation and the final recording run go through here.
fn run_at<R: Recorder>(
    model: &Model,
    rise: Option<&VerticalRise>,
    x: &[f64; 2],
    recorder: &mut R,
) -> Result<RunOutput, SimError> {
    simulate(
        model,
        Guidance::Phases {
            launch_azimuth_deg: x[0],
            pitch_rate_deg_s: x[1],
        },
        &RunOptions {
            vertical_rise: rise,
            ..RunOptions::default()
        },
        recorder,
    )
}

/// The coarse predictor's integration step \[s\].
pub const COARSE_STEP_S: f64 = 0.1;

/// The coarse predictor's tolerance on |e|^2 (|e| <= 1e-6, well below the
/// coarse and fine models' difference).
const COARSE_TOLERANCE: f64 = 1e-12;

/// The case at [`COARSE_STEP_S`], when its own step is finer.
fn coarse_model(model: &Model) -> Option<Model> {
    if model.case.mission.integration_step_s >= COARSE_STEP_S * (1.0 - 1e-9) {
        return None;
    }
    let mut case = model.case.clone();
    case.mission.integration_step_s = COARSE_STEP_S;
    Model::from_case(&case).ok()
}

fn design_newton<F>(
    model: &Model,
    cost: &mut DesignCost<'_>,
    start: Option<NewtonStart>,
    mut on_iteration: F,
) -> Result<DesignRun, DesignError>
where
    F: FnMut(&Progress) -> ControlFlow<()>,
{
    let mission = &model.case.mission;
    let targets = Targets::of(model);
    let settings = newton_settings(model);
    let x0 = match start {
        Some(s) => [s.point.launch_azimuth_deg, s.point.pitch_rate_deg_s],
        None => [
            mission.initial_guess.launch_azimuth_deg,
            mission.initial_guess.pitch_rate_deg_s,
        ],
    };
    // The coarse predictor: the same solve on the case at a 0.1 s step (5x
    // cheaper at the default 0.02 s), to |e|^2 <= 1e-12; its solution and
    // Jacobian start the solve on the case itself, which then needs one or
    // two steps (the two steps' separation states differ by ~2e-5 in e).
    // If the coarse solve fails, the fine one starts where it would have.
    let mut jacobian0 = start.map(|s| s.jacobian);
    let mut x0 = x0;
    let (mut coarse_evaluations, mut coarse_iterations) = (0u64, 0u32);
    if let Some(coarse) = coarse_model(model) {
        let ct = Targets::of(&coarse);
        let coarse_rise = VerticalRise::fly(&coarse);
        let cs = NewtonSettings {
            tolerance: COARSE_TOLERANCE.max(settings.tolerance),
            ..newton_settings(&coarse)
        };
        let o = newton::solve(
            |x| run_separation(&coarse, coarse_rise.as_ref(), x).map(|s| scaled_errors(&ct, &s)),
            x0,
            jacobian0,
            &cs,
        );
        coarse_evaluations = o.evaluations;
        coarse_iterations = o.iterations;
        if o.status == NewtonStatus::Converged {
            x0 = o.x;
            jacobian0 = Some(o.jacobian);
        }
    }
    let mut cancelled = false;
    let mut evaluations = coarse_evaluations;
    // Every evaluation records the Chi Table candidates (≈130 samples, a
    // small cost beside the run) so the last one, which is the solution
    // when the solve converges, need not be flown again.
    let mut last: Option<([f64; 2], RunOutput, ChiTableRecorder)> = None;
    let outcome = newton::solve(
        |x| {
            if cancelled {
                return None;
            }
            evaluations += 1;
            let mut recorder = ChiTableRecorder::default();
            let sep = match run_at(model, cost.rise.as_ref(), x, &mut recorder) {
                Ok(out) => {
                    let sep = out.separation;
                    last = Some((*x, out, recorder));
                    Some(sep)
                }
                Err(_) => None,
            };
            if let Some(t) = cost.trace.as_mut() {
                t.push((*x, sep.map_or(INFEASIBLE, |s| targets.cost(&s))));
            }
            let e = sep.map(|s| scaled_errors(&targets, &s));
            // Newton reports no iterations of its own to observers; each
            // evaluation is offered as progress so a caller can cancel.
            if let Some(s) = sep {
                let flow = on_iteration(&Progress {
                    iteration: 0,
                    cost: targets.cost(&s),
                    evaluations,
                    point: DesignPoint {
                        launch_azimuth_deg: x[0],
                        pitch_rate_deg_s: x[1],
                    },
                });
                if flow.is_break() {
                    cancelled = true;
                }
            }
            e
        },
        x0,
        jacobian0,
        &settings,
    );
    if cancelled {
        return Err(DesignError::Cancelled {
            iteration: outcome.iterations,
        });
    }
    let reason = match outcome.status {
        NewtonStatus::Converged => None,
        NewtonStatus::MaxIterations => Some(NotConverged::MaxIterations),
        NewtonStatus::LineSearchFailed => Some(NotConverged::LineSearchFailed),
        NewtonStatus::SingularJacobian => Some(NotConverged::SingularJacobian),
        NewtonStatus::RootOutsideBounds => Some(NotConverged::RootOutsideBounds),
        NewtonStatus::InfeasibleStart => {
            return Err(no_feasible_run(
                model,
                x0,
                "the starting point lies outside the bounds",
            ));
        }
    };
    let solution = DesignPoint {
        launch_azimuth_deg: outcome.x[0],
        pitch_rate_deg_s: outcome.x[1],
    };
    // The §6 cost at the solution (weighted), for comparison with Powell.
    let j = targets.weight_altitude_rate * outcome.e[0] * outcome.e[0]
        + targets.weight_heading * outcome.e[1] * outcome.e[1];
    let trace = cost.trace.take();
    let recorded = last
        .filter(|(x, _, _)| {
            x[0].to_bits() == outcome.x[0].to_bits() && x[1].to_bits() == outcome.x[1].to_bits()
        })
        .map(|(_, out, rec)| (out, rec.finish()));
    finish(
        model,
        cost.rise.as_ref(),
        SolverKind::Newton,
        solution,
        (
            coarse_iterations + outcome.iterations,
            coarse_evaluations + outcome.evaluations,
            j,
        ),
        reason,
        trace,
        recorded,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::sim::Sample;
    use crate::reference::MissionData;

    /// What a Powell design keeps instead of flying again (the costs of
    /// points it is asked for again, the shared vertical rise, the
    /// recording of its best point) is what flying afresh from liftoff
    /// gives, to the bit: every traced cost, each repeat, the final
    /// table and separation state. The evaluation count is still every
    /// call of the cost (MODEL.md §6), repeats included, and there are
    /// repeats, so the kept costs were used.
    #[test]
    fn what_a_powell_design_keeps_is_what_a_fresh_flight_gives() {
        let case = MissionData::reference().case_for_month(7, None).unwrap();
        let model = Model::from_case(&case).unwrap();
        let targets = Targets::of(&model);
        let options = DesignOptions {
            trace_points: true,
            ..DesignOptions::default()
        };
        let run = design(&model, options, |_| ControlFlow::Continue(())).unwrap();
        let trace = run.trace.expect("traced");
        assert_eq!(trace.len() as u64, run.result.cost_evaluations);
        let fresh = |x: [f64; 2], recorder: &mut dyn FnMut(&Sample)| {
            struct Forward<'f>(&'f mut dyn FnMut(&Sample));
            impl Recorder for Forward<'_> {
                fn record(&mut self, s: &Sample) {
                    (self.0)(s)
                }
            }
            simulate(
                &model,
                Guidance::Phases {
                    launch_azimuth_deg: x[0],
                    pitch_rate_deg_s: x[1],
                },
                &RunOptions::default(),
                &mut Forward(recorder),
            )
        };
        let mut first: Vec<([u64; 2], u64)> = Vec::new();
        let mut repeats = 0;
        for &(x, j) in &trace {
            let key = [x[0].to_bits(), x[1].to_bits()];
            if let Some(&(_, j0)) = first.iter().find(|(k, _)| *k == key) {
                repeats += 1;
                assert_eq!(j.to_bits(), j0, "a repeat at {x:?}");
                continue;
            }
            let j_fresh = match fresh(x, &mut |_| {}) {
                Ok(out) => targets.cost(&out.separation),
                Err(_) => INFEASIBLE,
            };
            assert_eq!(j.to_bits(), j_fresh.to_bits(), "J at {x:?}");
            first.push((key, j.to_bits()));
        }
        assert!(repeats > 0, "Powell asks for points again");
        let r = &run.result;
        let mut table = ChiTableRecorder::default();
        let out = fresh(
            [r.solution.launch_azimuth_deg, r.solution.pitch_rate_deg_s],
            &mut |s| table.record(s),
        )
        .unwrap();
        assert_eq!(
            format!("{:?}", table.finish()),
            format!("{:?}", r.chi_table)
        );
        assert_eq!(
            format!("{:?}", out.separation),
            format!("{:?}", r.separation)
        );
        assert_eq!(format!("{:?}", out.events), format!("{:?}", r.events));
    }

    /// The names summaries print are the serde names results carry.
    #[test]
    fn not_converged_names_are_the_serde_names() {
        for r in [
            NotConverged::MaxIterations,
            NotConverged::BrentMaxIterations,
            NotConverged::LineSearchFailed,
            NotConverged::SingularJacobian,
            NotConverged::RootOutsideBounds,
        ] {
            assert_eq!(serde_json::to_value(r).unwrap(), r.as_str());
        }
    }
}
