//! Engine-out coefficient fits (docs/MODEL.md §9) on the design workers.
//!
//! `POST …/chi-tables/{version}/engine-out-fit` checks the request against
//! the version's case (every rule of [`check_fit_start`]: each case flown
//! once at the start coefficients, so a fit that cannot start is refused)
//! and stores the fit queued, with the version it fits on and that
//! version's table SHA-256. Workers claim fits from the store like Monte
//! Carlo chunks (the same lease and holder rules: a replica whose lease ran
//! out cannot write; another takes an expired fit over), after designs and
//! before Monte Carlo work, and store the engine's [`EngineOutFit`] once.
//!
//! Designs come first: a fit cannot give its work back between two
//! iterations without changing its result (the solver's state is more
//! than its point), so instead the worker running it runs every design
//! waiting for this process (and, with a shared store, the store's) inline
//! between two iterations, then goes on with the fit. A design waits at
//! most one iteration of the fit (on the reference mission about 0.3 s
//! with Levenberg–Marquardt, about 2 s with Powell), and the fit's numbers
//! do not depend on what ran meanwhile.
//!
//! A fit flies its cases on as many threads as the machine has cores (the
//! worker's and its helpers, all at the workers' priority, `CHANGO_WORKER_PRIORITY`).

use std::ops::ControlFlow;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use uuid::Uuid;

use super::worker::{keep_lease_with, settle_later, Worker};
use crate::engine::design::engine_out_fit::{
    check_fit_start, fit_engine_out_until, EngineOutFit, FitError, FitOptions, FitSolver,
};
use crate::engine::error::CaseError;
use crate::engine::flight::adjust::apply_slip;
use crate::engine::flight::chi_table::ChiTable;
use crate::engine::models::case::{Case, EngineOutCase};
use crate::engine::models::model::Model;
use crate::service::base::time::now_rfc3339;
use crate::service::store::{Finish, FitRecord, Store, VersionSelector};

/// The body of `POST …/engine-out-fit`. Every field is optional.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitRequest {
    /// `lm` / `levenberg_marquardt` (the default) or `powell`.
    #[serde(default)]
    pub solver: Option<String>,
    /// Engine-out times since liftoff \[s\] (default: every 10 s from 10 s
    /// after liftoff to 10 s before separation).
    #[serde(default)]
    pub engine_out_times_s: Option<Vec<f64>>,
    /// Start coefficients (default: the mission's).
    #[serde(default)]
    pub start: Option<EngineOutCase>,
    /// Fit on the table with this launch slip's yaw bias \[min\] (MODEL.md
    /// §8); default: the table as designed.
    #[serde(default)]
    pub launch_slip_min: Option<f64>,
}

/// What a fit runs, every default filled in (stored with the fit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitSpec {
    /// The solver.
    pub solver: FitSolver,
    /// Engine-out times since liftoff \[s\].
    pub engine_out_times_s: Vec<f64>,
    /// Start coefficients.
    pub start: EngineOutCase,
    /// The launch slip whose yaw bias the table carries \[min\], if any.
    pub launch_slip_min: Option<f64>,
}

impl FitSpec {
    /// The engine's options on `threads` threads.
    pub fn options(&self, threads: usize) -> FitOptions {
        FitOptions {
            solver: self.solver,
            times_s: Some(self.engine_out_times_s.clone()),
            start: Some(self.start),
            threads,
        }
    }
}

/// Check a request against the version's table and case: the spec it
/// runs, and the table it fits on (slip-adjusted when asked). Each case is
/// flown once, to SRB separation with the start coefficients
/// ([`check_fit_start`]).
pub fn check_request(
    req: &FitRequest,
    table: &ChiTable,
    case: &Case,
) -> Result<(FitSpec, ChiTable), CaseError> {
    let solver = match req.solver.as_deref() {
        None => FitSolver::default(),
        Some(s) => s
            .parse::<FitSolver>()
            .map_err(|e| CaseError::invalid("solver", e))?,
    };
    let model = Model::from_case(case)?;
    let table = match req.launch_slip_min {
        Some(s) => apply_slip(table, case.mission.launch_slip_yaw_bias.as_ref(), s)?,
        None => table.clone(),
    };
    let options = FitOptions {
        solver,
        times_s: req.engine_out_times_s.clone(),
        start: req.start,
        threads: 1,
    };
    // The flights the fit makes before its first iteration, here: a fit
    // that cannot start is refused, not queued to fail.
    let (times, start) = check_fit_start(&model, &table, &options)?;
    Ok((
        FitSpec {
            solver,
            engine_out_times_s: times,
            start,
            launch_slip_min: req.launch_slip_min,
        },
        table,
    ))
}

/// The stored spec of a fit.
pub fn spec_of(rec: &FitRecord) -> anyhow::Result<FitSpec> {
    serde_json::from_str(&rec.request)
        .map_err(|e| anyhow::anyhow!("stored request of fit {}: {e}", rec.id))
}

/// The stored result of a succeeded fit.
pub fn result_of(rec: &FitRecord) -> anyhow::Result<Option<EngineOutFit>> {
    rec.result
        .as_deref()
        .map(|r| {
            serde_json::from_str(r)
                .map_err(|e| anyhow::anyhow!("stored result of fit {}: {e}", rec.id))
        })
        .transpose()
}

/// How a fit ended on this worker.
enum Outcome {
    Done(Box<EngineOutFit>),
    /// It can never succeed: fail it with the reason.
    Failed(String),
    /// The store did not answer, or a shutdown: give it back, queued.
    Release(String),
    /// The lease was lost: write nothing.
    Lost,
    /// Cancelled by a client (the store says so already): write nothing.
    Cancelled,
}

/// Why a fit was stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stop {
    Shutdown,
    Cancel,
    Lost,
}

/// Claim and run the next fit, if the store has one; whether there was
/// one. `run_designs` runs the designs waiting for this worker (called
/// between two iterations of the fit); `timeout` bounds a fit's run.
pub(super) fn run_next(ctx: &Worker, timeout: Duration, run_designs: &dyn Fn()) -> bool {
    if ctx.queue.is_closed() {
        return false;
    }
    match ctx.runtime.block_on(ctx.store.claim_fit(&now_rfc3339())) {
        Ok(Some(rec)) => {
            let span = tracing::info_span!(
                "fit", fit_id = %rec.id, launch = %rec.launch, version = rec.version,
                attempt = rec.attempt
            );
            span.in_scope(|| run_fit(ctx, rec, timeout, run_designs));
            true
        }
        Ok(None) => false,
        Err(e) => {
            tracing::warn!(error = ?e, "could not ask the store for an engine-out fit");
            false
        }
    }
}

fn run_fit(ctx: &Worker, rec: FitRecord, timeout: Duration, run_designs: &dyn Fn()) {
    ctx.busy.fetch_add(1, Ordering::SeqCst);
    let id = rec.id;
    let lost = Arc::new(AtomicBool::new(false));
    // Registered before anything else runs: a cancel from now on reaches
    // the fit at its next flight (one that came before the claim found the
    // row cancelled, and the claim took only queued rows).
    let cancel = ctx.fit_cancels.register(id);
    let lease = keep_lease_with(ctx, lost.clone(), move |store| async move {
        store.renew_fit(id).await
    });
    tracing::info!(replica = ctx.store.replica(), "engine-out fit started");
    let started = Instant::now();
    let flags = Flags {
        lost: &lost,
        cancel: &cancel,
    };
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        execute(ctx, &rec, flags, started, timeout, run_designs)
    }))
    .unwrap_or_else(|_| Outcome::Failed("internal error: the fit panicked".to_string()));
    let lease_lost = lease.stop();
    ctx.fit_cancels.unregister(id);
    let step = match outcome {
        Outcome::Done(fit) => match serde_json::to_string(&*fit) {
            Ok(json) => Some(FitSettle::Complete { json, fit }),
            Err(e) => Some(FitSettle::Fail(format!("internal error: {e}"))),
        },
        Outcome::Failed(reason) => {
            tracing::warn!(%reason, "engine-out fit failed");
            Some(FitSettle::Fail(reason))
        }
        Outcome::Release(reason) => {
            tracing::info!(%reason, "engine-out fit given back, queued");
            Some(FitSettle::Release)
        }
        Outcome::Lost => {
            tracing::warn!(
                lease_lost,
                "fit stopped: cancelled elsewhere, or its lease ran out and another replica holds it"
            );
            None
        }
        Outcome::Cancelled => {
            tracing::info!("engine-out fit stopped: cancelled by a client; nothing more stored");
            None
        }
    };
    if let Some(step) = step {
        if let Err(e) = settle_fit(ctx, id, &step) {
            // As a design's: keep trying off this worker, then give the fit
            // back to the queue (any worker's claim takes it from there).
            tracing::error!(error = ?e, "could not store the fit's outcome; retrying in the background");
            let (store, rt) = (ctx.store.clone(), ctx.runtime.clone());
            let (back_store, back_rt) = (store.clone(), rt.clone());
            let queue = ctx.queue.clone();
            settle_later(
                "engine-out fit",
                move || settle_fit_with(&rt, &store, id, &step).is_ok(),
                move || {
                    back_rt
                        .block_on(back_store.release_fit(id, &now_rfc3339()))
                        .is_ok()
                },
                move || queue.notify_work(),
            );
        }
    }
    ctx.busy.fetch_sub(1, Ordering::SeqCst);
}

/// A fit's outcome, as the store is to take it.
enum FitSettle {
    /// running -> succeeded with this result.
    Complete {
        json: String,
        fit: Box<EngineOutFit>,
    },
    /// running -> failed.
    Fail(String),
    /// running -> queued.
    Release,
}

fn settle_fit(ctx: &Worker, id: Uuid, step: &FitSettle) -> anyhow::Result<()> {
    settle_fit_with(&ctx.runtime, &ctx.store, id, step)
}

/// Write a fit's outcome; an outcome the lease no longer covers is
/// dropped (another replica holds the fit).
fn settle_fit_with(
    rt: &tokio::runtime::Handle,
    store: &Arc<dyn Store>,
    id: Uuid,
    step: &FitSettle,
) -> anyhow::Result<()> {
    let now = now_rfc3339();
    match step {
        FitSettle::Complete { json, fit } => {
            match rt.block_on(store.complete_fit(id, json, &now))? {
                Finish::Done(_) => {
                    tracing::info!(
                        c1_deg_per_ft = fit.c1_deg_per_ft,
                        c2_deg_per_ft2 = fit.c2_deg_per_ft2,
                        summed_cost = fit.summed_cost,
                        converged = fit.converged,
                        iterations = fit.iterations,
                        flights = fit.flights,
                        fit_wall_s = fit.wall_s,
                        "engine-out fit stored"
                    );
                }
                Finish::NotRunning(state) => {
                    tracing::warn!(
                        state = state.as_str(),
                        "fit no longer held here (lease ran out); nothing stored"
                    );
                }
            }
        }
        FitSettle::Fail(reason) => {
            rt.block_on(store.fail_fit(id, reason, &now))?;
        }
        FitSettle::Release => rt.block_on(store.release_fit(id, &now))?,
    }
    Ok(())
}

/// The version's table and case, from the store.
fn load(ctx: &Worker, rec: &FitRecord) -> Result<(ChiTable, Case), Outcome> {
    let transient = |e: anyhow::Error| Outcome::Release(format!("reading the version: {e:#}"));
    let v = ctx
        .runtime
        .block_on(
            ctx.store
                .get_version(&rec.launch, VersionSelector::Number(rec.version)),
        )
        .map_err(transient)?
        .ok_or_else(|| Outcome::Failed(format!("version {} is not in the store", rec.version)))?;
    if v.head.sha256 != rec.chi_table_sha256 {
        return Err(Outcome::Failed(format!(
            "version {} has table {}, not the {} the fit was posted for",
            rec.version, v.head.sha256, rec.chi_table_sha256
        )));
    }
    let table = super::checks::table_of(&v)
        .map_err(|e| Outcome::Failed(format!("stored table unreadable: {e}")))?;
    let job = ctx
        .runtime
        .block_on(ctx.store.get_job(v.head.job_id))
        .map_err(transient)?
        .ok_or_else(|| {
            Outcome::Failed(format!("the version's job {} is missing", v.head.job_id))
        })?;
    let case: Case = serde_json::from_str(&job.case_json)
        .map_err(|e| Outcome::Failed(format!("stored case unreadable: {e}")))?;
    Ok((table, case))
}

/// What stops a running fit besides the shutdown.
#[derive(Clone, Copy)]
struct Flags<'a> {
    /// The lease is no longer held here (cancelled through another
    /// replica, or taken over).
    lost: &'a AtomicBool,
    /// A client cancelled the fit through this process.
    cancel: &'a AtomicBool,
}

fn execute(
    ctx: &Worker,
    rec: &FitRecord,
    flags: Flags<'_>,
    started: Instant,
    timeout: Duration,
    run_designs: &dyn Fn(),
) -> Outcome {
    let spec = match spec_of(rec) {
        Ok(s) => s,
        Err(e) => return Outcome::Failed(e.to_string()),
    };
    let (table, case) = match load(ctx, rec) {
        Ok(x) => x,
        Err(o) => return o,
    };
    let model = match Model::from_case(&case) {
        Ok(m) => m,
        Err(e) => return Outcome::Failed(format!("case error: {e}")),
    };
    let table = match spec.launch_slip_min {
        Some(s) => match apply_slip(&table, case.mission.launch_slip_yaw_bias.as_ref(), s) {
            Ok(t) => t,
            Err(e) => return Outcome::Failed(format!("case error: {e}")),
        },
        None => table,
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    // Asked before every flight of the fit (on each of its threads), so a
    // shutdown or a cancel stops it within one flight, not at the end of
    // an iteration that may be seconds of flights away.
    let why_stopped = || {
        if ctx.hard_stop.load(Ordering::SeqCst) {
            Some(Stop::Shutdown)
        } else if flags.cancel.load(Ordering::SeqCst) {
            Some(Stop::Cancel)
        } else if flags.lost.load(Ordering::SeqCst) {
            Some(Stop::Lost)
        } else {
            None
        }
    };
    let mut timed_out = false;
    let fit = fit_engine_out_until(
        &model,
        &table,
        &spec.options(threads),
        |p| {
            tracing::debug!(
                iteration = p.iteration,
                summed_cost = p.summed_cost,
                flights = p.flights,
                "fit iteration"
            );
            if started.elapsed() > timeout {
                timed_out = true;
                return ControlFlow::Break(());
            }
            // Designs first: whatever waits runs now, on this thread; the fit
            // goes on where it was.
            ctx.busy.fetch_sub(1, Ordering::SeqCst);
            run_designs();
            ctx.busy.fetch_add(1, Ordering::SeqCst);
            ControlFlow::Continue(())
        },
        &|| why_stopped().is_some(),
    );
    match fit {
        Ok(fit) => Outcome::Done(Box::new(fit)),
        Err(FitError::Cancelled { iteration }) => match why_stopped() {
            Some(Stop::Shutdown) => Outcome::Release("shutdown".to_string()),
            Some(Stop::Cancel) => Outcome::Cancelled,
            Some(Stop::Lost) => Outcome::Lost,
            None if timed_out => Outcome::Failed(format!(
                "timed out: still running after the job timeout of {} s (at iteration {iteration})",
                timeout.as_secs_f64()
            )),
            // Nothing else breaks the fit; were it to, write nothing.
            None => Outcome::Lost,
        },
        Err(e) => Outcome::Failed(e.to_string()),
    }
}

/// The id of a fit in a URL or a query (`None`: not an id, so no fit).
pub fn parse_id(s: &str) -> Option<Uuid> {
    Uuid::parse_str(s).ok()
}
