//! Monte Carlo sets (docs/MODEL.md §13.2): thousands of designs on dispersed winds,
//! atmospheres and propulsion, each designed table then flown against a
//! second wind drawn as the change a few hours later.
//!
//! A set is a [`SetSpec`] (cases, seed, month, solver, dispersions). Case i
//! draws from generators seeded by (set seed, i, stream) alone
//! ([`crate::montecarlo::rng::Rng::for_case`]), one stream per dispersion, so:
//! - the same set gives the same cases whatever runs them, in whatever
//!   order, on however many threads or replicas;
//! - any case can be re-run (or written out as a case file) by its index;
//! - switching one dispersion off leaves the others' draws unchanged, and
//!   a switched-off dispersion leaves its part of the case exactly nominal.
//!
//! [`MonteCarlo::prepare`] does the once-per-set work (the nominal Powell
//! design that warm-starts Newton, and the vertical-correlation factors);
//! [`MonteCarlo::run_case`] is a pure function of the index;
//! [`run_cases`] spreads indices over threads; [`Summary::of`] reduces the
//! outcomes. The statistical models and their defaults are documented in
//! [`dispersion`].
//!
//! [`protection`] is the statistical load check of the launch day: a table
//! flown on wind changes drawn from a balloon's measured wind with the
//! second-wind model and generators of the sets (stream 8 of its own).

pub mod dispersion;
pub mod protection;
pub mod rng;
pub mod summary;

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use super::design::{
    design, DesignError, DesignOptions, NewtonStart, NotConverged, SeparationErrors, Solver,
    SolverKind, Targets,
};
use super::error::CaseError;
use super::reference::{check_month, MissionData};
use crate::flight::fly::{fly_table, peaks_of, Peak};
use crate::flight::sim::Event;
use crate::flight::verdict::{load_verdict, LoadLimits, LoadVerdict};
use crate::models::case::{Case, DesignPoint};
use crate::models::model::Model;

pub use dispersion::{Dispersions, Draw};
pub use summary::{Percentiles, Summary};

/// A solution within this fraction of the box width of a bound is on it.
const BOUND_TOL: f64 = 1e-9;

/// The point lies on (within [`BOUND_TOL`] of) a bound of the model's box.
fn on_bound(model: &Model, p: DesignPoint) -> bool {
    let b = &model.case.mission.bounds;
    let on = |v: f64, [lo, hi]: [f64; 2]| {
        v <= lo + BOUND_TOL * (hi - lo) || v >= hi - BOUND_TOL * (hi - lo)
    };
    on(p.launch_azimuth_deg, b.launch_azimuth_deg) || on(p.pitch_rate_deg_s, b.pitch_rate_deg_s)
}

/// Most cases in one set.
pub const MAX_CASES: u32 = 100_000;

/// What a Monte Carlo set is: everything its cases depend on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetSpec {
    /// Number of cases, 1..=[`MAX_CASES`].
    pub cases: u32,
    /// Set seed.
    pub seed: u64,
    /// Month 1..12 (statistics, mean profile and nominal PMBT).
    pub month: u8,
    /// Solver of every design in the set.
    #[serde(default)]
    pub solver: SolverKind,
    /// The dispersions (all on, at their defaults, when absent).
    #[serde(default)]
    pub dispersions: Dispersions,
}

impl SetSpec {
    /// A set at the defaults.
    pub fn new(cases: u32, seed: u64, month: u8, solver: SolverKind) -> SetSpec {
        SetSpec {
            cases,
            seed,
            month,
            solver,
            dispersions: Dispersions::default(),
        }
    }

    /// Check every field, naming the first that breaks a rule.
    pub fn validate(&self) -> Result<(), CaseError> {
        if self.cases == 0 || self.cases > MAX_CASES {
            return Err(CaseError::invalid(
                "cases",
                format!("must be 1..={MAX_CASES} (got {})", self.cases),
            ));
        }
        check_month(self.month)?;
        self.dispersions.validate("dispersions")
    }
}

/// The design of one case, as the set records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseDesign {
    /// Solver used.
    pub solver: SolverKind,
    /// Converged.
    pub converged: bool,
    /// Why not, when not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<NotConverged>,
    /// Iterations (Powell iterations, or Newton steps).
    pub iterations: u32,
    /// Cost evaluations (simulations).
    pub cost_evaluations: u64,
    /// Final §6 cost.
    pub cost: f64,
    /// Solution.
    pub solution: DesignPoint,
    /// The solution lies on a bound (Powell's tests can pass there with the
    /// targets missed: the heritage criterion is on the cost's progress).
    pub on_bound: bool,
    /// Separation errors of the design run against the targets.
    pub separation_errors: SeparationErrors,
    /// Separation time since liftoff \[s\].
    pub separation_time_s: f64,
    /// SHA-256 of the Chi Table CSV.
    pub chi_table_sha256: String,
}

/// The designed table flown against the second (later) wind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseFlight {
    /// Peak total angle of attack \[deg\] over the whole flight. It is
    /// usually set in the first seconds, at low speed, where any wind makes
    /// a large angle and q is small.
    pub alpha_total_peak: Peak,
    /// Peak total angle of attack \[deg\] from the gravity-turn start on:
    /// the phase the table was designed to fly at zero angle of attack, so
    /// this is the figure of the wind change's effect.
    pub gravity_turn_alpha_total_peak: Peak,
    /// Peak q alpha_t \[Pa deg\].
    pub q_alpha_total_peak: Peak,
    /// The flight's load verdict against the mission's limits (the
    /// board's rule, `flight::verdict`): each indicator's peak over its
    /// range. `None` in an outcome stored before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub load_verdict: Option<LoadVerdict>,
    /// Separation errors of that flight against the targets.
    pub separation_errors: SeparationErrors,
}

/// Everything recorded for one case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseOutcome {
    /// Case index in the set.
    pub index: u32,
    /// What was drawn.
    pub draw: Draw,
    /// The design, when it produced a table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub design: Option<CaseDesign>,
    /// The flight against the second wind, when the design produced a table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flight: Option<CaseFlight>,
    /// Why the case has no design or no flight, when it has not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl CaseOutcome {
    /// Converged design (and so a flight attempted).
    pub fn converged(&self) -> bool {
        self.design.as_ref().is_some_and(|d| d.converged)
    }

    /// Why the case did not converge, if it did not.
    pub fn failure(&self) -> Option<String> {
        match (&self.design, &self.error) {
            (Some(d), _) if !d.converged => Some(
                d.reason
                    .map_or("not converged", NotConverged::as_str)
                    .to_owned(),
            ),
            (_, Some(e)) => Some(e.clone()),
            _ => None,
        }
    }
}

/// A prepared set: the spec, the nominal case and design, and the
/// dispersion model's precomputed factors.
#[derive(Debug, Clone)]
pub struct MonteCarlo {
    spec: SetSpec,
    nominal_case: Case,
    nominal: DesignPoint,
    nominal_start: Option<NewtonStart>,
    model: dispersion::DispersionModel,
    limits: LoadLimits,
}

/// Why a set could not be prepared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PrepareSetError {
    /// A field of the spec or of the mission broke a rule.
    #[error("{0}")]
    Case(#[from] CaseError),
    /// The nominal design failed (no warm start, no reference point).
    #[error("nominal design: {0}")]
    Nominal(DesignError),
}

impl MonteCarlo {
    /// Prepare a set on a mission: check the spec, build the month's
    /// nominal case, design it with Powell (the reference point every
    /// Newton design warm-starts from, with its forward-difference
    /// Jacobian) and factor the correlation models.
    pub fn prepare(mission: &MissionData, spec: SetSpec) -> Result<MonteCarlo, PrepareSetError> {
        spec.validate()?;
        let nominal_case = mission.case_for_month(spec.month, None)?;
        let model = Model::from_case(&nominal_case)?;
        let run = design(&model, DesignOptions::default(), |_| {
            ControlFlow::Continue(())
        })
        .map_err(PrepareSetError::Nominal)?;
        let nominal = run.result.solution;
        let nominal_start = NewtonStart::at(&model, nominal);
        let dmodel = dispersion::DispersionModel::new(&nominal_case, &spec)?;
        Ok(MonteCarlo {
            spec,
            nominal_case,
            nominal,
            nominal_start,
            model: dmodel,
            limits: mission.load_limits,
        })
    }

    /// The spec.
    pub fn spec(&self) -> &SetSpec {
        &self.spec
    }

    /// The nominal (undispersed) case of the month.
    pub fn nominal_case(&self) -> &Case {
        &self.nominal_case
    }

    /// The nominal Powell solution.
    pub fn nominal_solution(&self) -> DesignPoint {
        self.nominal
    }

    /// Case `index`'s two cases: the one designed on and the one its table
    /// is flown on (the same but for the later wind), with what was drawn.
    pub fn cases_of(&self, index: u32) -> (Case, Case, Draw) {
        self.model.sample(&self.nominal_case, &self.spec, index)
    }

    /// Run case `index`: draw, design, fly. Never panics on a bad draw; a
    /// case error or failed design is recorded in the outcome.
    pub fn run_case(&self, index: u32) -> CaseOutcome {
        let (design_case, flight_case, draw) = self.cases_of(index);
        let mut outcome = CaseOutcome {
            index,
            draw,
            design: None,
            flight: None,
            error: None,
        };
        let model = match Model::from_case(&design_case) {
            Ok(m) => m,
            Err(e) => {
                outcome.error = Some(format!("dispersed case refused: {e}"));
                return outcome;
            }
        };
        let solver = match self.spec.solver {
            SolverKind::Powell => Solver::Powell,
            SolverKind::Newton => Solver::Newton {
                start: self.nominal_start,
            },
        };
        let options = DesignOptions {
            solver,
            ..DesignOptions::default()
        };
        let run = match design(&model, options, |_| ControlFlow::Continue(())) {
            Ok(r) => r.result,
            Err(e) => {
                outcome.error = Some(format!("design failed: {e}"));
                return outcome;
            }
        };
        outcome.design = Some(CaseDesign {
            solver: run.solver,
            converged: run.converged,
            reason: run.reason,
            iterations: run.iterations,
            cost_evaluations: run.cost_evaluations,
            cost: run.cost,
            solution: run.solution,
            on_bound: on_bound(&model, run.solution),
            separation_errors: run.separation_errors,
            separation_time_s: run.separation.time_since_liftoff_s,
            chi_table_sha256: run.chi_table_sha256.clone(),
        });
        let flight_model = match Model::from_case(&flight_case) {
            Ok(m) => m,
            Err(e) => {
                outcome.error = Some(format!("second-wind case refused: {e}"));
                return outcome;
            }
        };
        match fly_table(&flight_model, &run.chi_table, None) {
            Ok(report) => {
                let targets = Targets::of(&flight_model);
                // The table flight has no phases: the gravity turn starts
                // where the design run's did (the same vehicle, so the same
                // liftoff time).
                let gt_start = run
                    .events
                    .iter()
                    .find(|e| e.event == Event::GravityTurnStart)
                    .map_or(f64::INFINITY, |e| e.time_since_liftoff_s);
                let from = report
                    .history
                    .partition_point(|s| s.time_since_liftoff_s < gt_start);
                outcome.flight = Some(CaseFlight {
                    alpha_total_peak: report.peaks.alpha_total_deg,
                    gravity_turn_alpha_total_peak: peaks_of(&report.history[from..])
                        .alpha_total_deg,
                    q_alpha_total_peak: report.peaks.q_alpha_total_pa_deg,
                    load_verdict: Some(load_verdict(&report.history, &self.limits)),
                    separation_errors: targets.errors(&report.separation),
                });
            }
            Err(e) => outcome.error = Some(format!("flight on the second wind failed: {e}")),
        }
        outcome
    }
}

/// Run `indices` of a set on `threads` OS threads (at least one), calling
/// `on_done` as each case finishes (from the thread that ran it) and
/// returning the outcomes in index order. `cancel` stops the threads after
/// their current case; the outcomes so far are returned.
pub fn run_cases<F>(
    mc: &MonteCarlo,
    indices: std::ops::Range<u32>,
    threads: usize,
    cancel: &AtomicBool,
    on_done: F,
) -> Vec<CaseOutcome>
where
    F: Fn(&CaseOutcome) + Sync,
{
    let next = AtomicU32::new(indices.start);
    let results = Mutex::new(Vec::with_capacity(indices.len()));
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| loop {
                if cancel.load(Ordering::Relaxed) {
                    break;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= indices.end {
                    break;
                }
                let outcome = mc.run_case(i);
                on_done(&outcome);
                results
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                    .push(outcome);
            });
        }
    });
    let mut v = results
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    v.sort_by_key(|o| o.index);
    v
}
