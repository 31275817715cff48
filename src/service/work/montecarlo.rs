//! Monte Carlo sets (docs/MODEL.md §13.2) on the design workers.
//!
//! A set is stored with its spec and split into chunks of cases
//! ([`crate::service::config::Settings::montecarlo_chunk_cases`], default
//! [`DEFAULT_CHUNK_CASES`]). Workers claim chunks from the store like
//! design jobs, with the same lease and holder rules (a replica whose lease
//! ran out cannot write; another replica takes an expired chunk over), run
//! the chunk's cases and store each outcome once (cases are deterministic:
//! case i of a set is a pure function of the spec and i, so whichever
//! worker or replica runs it stores the same outcome).
//!
//! Designs come first. A worker takes Monte Carlo work only when neither
//! this process's design queue nor (with a shared store) the store has a
//! design for it, and a chunk runner looks at the design queue before each
//! case: when a design is waiting it stores the cases done so far and
//! gives the rest of the chunk back (queued, to resume where it stopped),
//! so a day-of-launch design waits at most for the case in progress
//! (tens of milliseconds with Newton, about a second with Powell), never
//! for a set.
//!
//! The chunk that finishes a set's last chunk takes the set's
//! finalization (in the same transaction, so exactly one does, whatever
//! the replicas race): it reads every stored outcome in index order,
//! computes the [`Summary`] and stores it with the state `succeeded`. A
//! finalizer that dies loses its claim like a chunk, and another worker
//! finalizes.
//!
//! Each process keeps the prepared [`MonteCarlo`] (the nominal design and
//! the correlation factors, about 0.4 s of work) of the last
//! [`PREPARED_SETS`] sets it worked on; the post prepares it once (that
//! also checks the set fully) and leaves it here.

use std::collections::{HashMap, VecDeque};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use uuid::Uuid;

use super::worker::{keep_lease_with, Worker};
use crate::engine::design::SolverKind;
use crate::engine::models::case::DesignPoint;
use crate::engine::montecarlo::{CaseOutcome, Dispersions, MonteCarlo, SetSpec, Summary};
use crate::service::base::time::{now_rfc3339, parse_rfc3339};
use crate::service::store::{ChunkStep, Finish, McCase, McChunk, McSetRecord, McWork, Recorded};

/// Cases per chunk unless configured. Small enough that a set of a few
/// hundred cases spreads over every worker of every replica and that a
/// crash loses little (16 Powell cases are 5-10 s of work, 16 Newton cases
/// about 1 s), large enough that the claim, lease and write round trips
/// (a few milliseconds) stay well under 1 % of a chunk's work, and that a
/// 100 000-case set is 6 250 chunk rows. It does not bound how long a
/// design waits: a chunk gives way to a design between two cases.
pub const DEFAULT_CHUNK_CASES: u32 = 16;

/// Prepared sets kept per process.
pub const PREPARED_SETS: usize = 8;

/// Rendered set plots kept per process.
const PLOTS_KEPT: usize = 48;

/// Outcomes of a running chunk are written at least this often (progress
/// for readers; less to redo after a crash).
const RECORD_INTERVAL: Duration = Duration::from_secs(2);

/// Outcomes read per query when a set's outcomes are read in full.
pub const CASES_PAGE: u32 = 1000;

/// The body of `POST /v1/montecarlo`: the engine's `SetSpec` fields, the
/// mission, and an optional idempotency key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonteCarloRequest {
    /// Mission id (default: the embedded reference).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mission: Option<String>,
    /// The client's idempotency key: posting the same key again returns
    /// the set it made.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub key: Option<String>,
    /// Number of cases.
    pub cases: u32,
    /// Set seed.
    pub seed: u64,
    /// Month 1..12.
    pub month: u8,
    /// Solver of every design (default Powell, as `SetSpec`).
    #[serde(default)]
    pub solver: SolverKind,
    /// Dispersions (default: all on at their defaults).
    #[serde(default)]
    pub dispersions: Dispersions,
}

impl MonteCarloRequest {
    /// The engine's spec.
    pub fn spec(&self) -> SetSpec {
        SetSpec {
            cases: self.cases,
            seed: self.seed,
            month: self.month,
            solver: self.solver,
            dispersions: self.dispersions.clone(),
        }
    }
}

/// The three plots of a finished set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SetPlot {
    /// The iteration-count histogram (from the summary).
    Iterations,
    /// Separation errors of every case (from the outcomes).
    SeparationErrors,
    /// Peak alpha_t of the second-wind flights (from the outcomes).
    AlphaPeaks,
}

impl SetPlot {
    /// Every plot, in the order of the set view.
    pub const ALL: [SetPlot; 3] = [
        SetPlot::Iterations,
        SetPlot::SeparationErrors,
        SetPlot::AlphaPeaks,
    ];

    /// The name in URLs and in the set view.
    pub fn name(self) -> &'static str {
        match self {
            SetPlot::Iterations => "iterations",
            SetPlot::SeparationErrors => "separation_errors",
            SetPlot::AlphaPeaks => "alpha_peaks",
        }
    }
}

type PreparedCell = Arc<OnceLock<Result<Arc<MonteCarlo>, String>>>;

#[derive(Default)]
struct Prepared {
    cells: HashMap<Uuid, PreparedCell>,
    // Least recently used first.
    order: VecDeque<Uuid>,
}

#[derive(Default)]
struct Plots {
    svgs: HashMap<(Uuid, SetPlot), Arc<String>>,
    order: VecDeque<(Uuid, SetPlot)>,
}

/// This process's Monte Carlo state: prepared sets, the cancel flags of
/// the chunks running here, rendered plots.
#[derive(Default)]
pub struct McRuntime {
    prepared: Mutex<Prepared>,
    running: Mutex<HashMap<Uuid, Vec<Arc<AtomicBool>>>>,
    plots: Mutex<Plots>,
}

impl std::fmt::Debug for McRuntime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McRuntime").finish_non_exhaustive()
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl McRuntime {
    /// Empty.
    pub fn new() -> McRuntime {
        McRuntime::default()
    }

    fn cell(&self, id: Uuid) -> PreparedCell {
        let mut p = lock(&self.prepared);
        let cell = p.cells.entry(id).or_default().clone();
        p.order.retain(|x| *x != id);
        p.order.push_back(id);
        while p.order.len() > PREPARED_SETS {
            if let Some(old) = p.order.pop_front() {
                p.cells.remove(&old);
            }
        }
        cell
    }

    /// Keep a set prepared by its post.
    pub fn insert_prepared(&self, id: Uuid, mc: Arc<MonteCarlo>) {
        let _ = self.cell(id).set(Ok(mc));
    }

    /// The prepared set, preparing it with `prepare` if this process has
    /// not (one worker prepares, others wanting the same set wait for it).
    fn prepared(
        &self,
        id: Uuid,
        prepare: impl FnOnce() -> Result<MonteCarlo, String>,
    ) -> Result<Arc<MonteCarlo>, String> {
        self.cell(id)
            .get_or_init(|| prepare().map(Arc::new))
            .clone()
    }

    /// The set's preparation, if this process has made it.
    fn get_prepared(&self, id: Uuid) -> Option<Result<Arc<MonteCarlo>, String>> {
        let cell = lock(&self.prepared).cells.get(&id).cloned()?;
        cell.get().cloned()
    }

    /// Whether this process holds the set prepared (tests, logs).
    pub fn is_prepared(&self, id: Uuid) -> bool {
        lock(&self.prepared)
            .cells
            .get(&id)
            .is_some_and(|c| matches!(c.get(), Some(Ok(_))))
    }

    fn register(&self, id: Uuid) -> Arc<AtomicBool> {
        let flag = Arc::new(AtomicBool::new(false));
        lock(&self.running)
            .entry(id)
            .or_default()
            .push(flag.clone());
        flag
    }

    fn unregister(&self, id: Uuid, flag: &Arc<AtomicBool>) {
        let mut r = lock(&self.running);
        if let Some(v) = r.get_mut(&id) {
            v.retain(|f| !Arc::ptr_eq(f, flag));
            if v.is_empty() {
                r.remove(&id);
            }
        }
    }

    /// The sets with chunks running in this process and how many of each,
    /// by set id.
    pub fn running_chunks(&self) -> Vec<(Uuid, usize)> {
        let mut v: Vec<(Uuid, usize)> = lock(&self.running)
            .iter()
            .map(|(id, flags)| (*id, flags.len()))
            .collect();
        v.sort();
        v
    }

    /// Stop this process's chunks of a set after their current case;
    /// how many were running.
    pub fn cancel(&self, id: Uuid) -> usize {
        let r = lock(&self.running);
        let flags = r.get(&id).map(Vec::as_slice).unwrap_or_default();
        for f in flags {
            f.store(true, Ordering::SeqCst);
        }
        flags.len()
    }

    /// A rendered plot of a finished set, if kept.
    pub fn plot(&self, id: Uuid, which: SetPlot) -> Option<Arc<String>> {
        lock(&self.plots).svgs.get(&(id, which)).cloned()
    }

    /// Keep a rendered plot of a finished set (they never change).
    pub fn put_plot(&self, id: Uuid, which: SetPlot, svg: Arc<String>) {
        let mut p = lock(&self.plots);
        if p.svgs.insert((id, which), svg).is_none() {
            p.order.push_back((id, which));
        }
        while p.order.len() > PLOTS_KEPT {
            if let Some(old) = p.order.pop_front() {
                p.svgs.remove(&old);
            }
        }
    }
}

/// The stored spec and nominal solution of a set.
pub fn spec_of(rec: &McSetRecord) -> anyhow::Result<(SetSpec, DesignPoint)> {
    let spec: SetSpec = serde_json::from_str(&rec.spec)
        .map_err(|e| anyhow::anyhow!("stored spec of set {}: {e}", rec.id))?;
    let nominal: DesignPoint = serde_json::from_str(&rec.nominal)
        .map_err(|e| anyhow::anyhow!("stored nominal solution of set {}: {e}", rec.id))?;
    Ok((spec, nominal))
}

/// Claim and run the next Monte Carlo work, if the store has any; whether
/// there was some.
pub(super) fn run_next(ctx: &Worker, mc_runtime: &McRuntime) -> bool {
    if ctx.queue.is_closed() {
        return false;
    }
    match ctx
        .runtime
        .block_on(ctx.store.claim_mc_work(&now_rfc3339()))
    {
        Ok(Some(McWork::Chunk(c))) => {
            let span = tracing::info_span!(
                "mc_chunk", set_id = %c.set_id, chunk = c.chunk, attempt = c.attempt
            );
            if span.in_scope(|| run_chunk(ctx, mc_runtime, c)) {
                // This chunk was the set's last: this replica finalizes it.
                let span = tracing::info_span!("mc_set", set_id = %c.set_id);
                span.in_scope(|| finalize(ctx, c.set_id));
            }
            true
        }
        Ok(Some(McWork::Finalize(id))) => {
            let span = tracing::info_span!("mc_set", set_id = %id);
            span.in_scope(|| finalize(ctx, id));
            true
        }
        Ok(None) => false,
        Err(e) => {
            tracing::warn!(error = ?e, "could not ask the store for Monte Carlo work");
            false
        }
    }
}

/// Why a chunk stopped before its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stop {
    /// A design is waiting: give the rest back.
    Yield,
    /// The service is shutting down: give the rest back.
    Shutdown,
    /// The store did not answer: give it back for a retry.
    Retry,
    /// Cancelled, or the lease was lost: write nothing more.
    Cancelled,
    /// The set failed.
    Failed,
}

/// Why Monte Carlo work could not go on.
#[derive(Debug)]
enum Failure {
    /// The store did not answer: leave the work for a retry (a released
    /// chunk, or a finalization whose lease runs out).
    Transient(String),
    /// It can never succeed (a mission this replica lacks, a spec the
    /// engine refuses, outcomes that do not parse): fail the set.
    Permanent(String),
}

/// Prepare (or find prepared) the set of a claimed chunk.
fn prepared_set(
    ctx: &Worker,
    mc_runtime: &McRuntime,
    id: Uuid,
) -> Result<Arc<MonteCarlo>, Failure> {
    if let Some(hit) = mc_runtime.get_prepared(id) {
        return hit.map_err(Failure::Permanent);
    }
    let rec = ctx
        .runtime
        .block_on(ctx.store.get_mc_set(id))
        .map_err(|e| Failure::Transient(format!("reading the set: {e:#}")))?
        .ok_or_else(|| Failure::Permanent("the set is not in the store".to_string()))?;
    // Only what follows is cached: it depends on the set and this
    // replica's missions alone.
    mc_runtime
        .prepared(id, || {
            let started = Instant::now();
            let (spec, _) = spec_of(&rec).map_err(|e| e.to_string())?;
            let mission = ctx.missions.get(&rec.mission).ok_or_else(|| {
                format!(
                    "mission {:?} is not configured on replica {}",
                    rec.mission,
                    ctx.store.replica()
                )
            })?;
            let mc = MonteCarlo::prepare(&mission.data, spec).map_err(|e| e.to_string())?;
            tracing::info!(prepare_s = started.elapsed().as_secs_f64(), "set prepared");
            Ok(mc)
        })
        .map_err(Failure::Permanent)
}

/// Run a claimed chunk; whether it was the set's last (this replica then
/// holds the set's finalization).
fn run_chunk(ctx: &Worker, mc_runtime: &McRuntime, c: McChunk) -> bool {
    ctx.busy.fetch_add(1, Ordering::SeqCst);
    let cancel = mc_runtime.register(c.set_id);
    let (set, chunk) = (c.set_id, c.chunk);
    // Renewed on both backends: on SQLite too a running chunk is claimable
    // once its lease runs out.
    let lease = keep_lease_with(ctx, cancel.clone(), move |store| async move {
        store.renew_mc_chunk(set, chunk).await
    });
    tracing::debug!(
        from = c.next_case,
        to = c.end_case,
        replica = ctx.store.replica(),
        "chunk started"
    );
    let started = Instant::now();
    let (stop, pending, next) = match prepared_set(ctx, mc_runtime, set) {
        Ok(mc) => run_cases(ctx, &mc, c, &cancel),
        Err(Failure::Transient(reason)) => {
            tracing::warn!(%reason, "set not prepared; giving the chunk back");
            (Some(Stop::Retry), Vec::new(), c.next_case)
        }
        Err(Failure::Permanent(reason)) => {
            tracing::warn!(%reason, "set cannot be prepared; failing it");
            fail_set(ctx, set, &format!("cannot prepare the set: {reason}"));
            (Some(Stop::Failed), Vec::new(), c.next_case)
        }
    };
    let lease_lost = lease.stop();
    let step = match stop {
        None => Some(ChunkStep::Done),
        Some(Stop::Yield | Stop::Shutdown | Stop::Retry) => Some(ChunkStep::Release),
        Some(Stop::Cancelled | Stop::Failed) => None,
    };
    let mut finishes_set = false;
    if let Some(step) = step {
        let now = now_rfc3339();
        match ctx.runtime.block_on(
            ctx.store
                .record_mc_cases(set, chunk, &pending, next, step, &now),
        ) {
            Ok(Recorded::Written { inserted, last }) => {
                ctx.metrics.mc_cases_done(u64::from(inserted));
                let outcome = if step == ChunkStep::Done {
                    "done"
                } else {
                    "released"
                };
                ctx.metrics.mc_chunk_finished(outcome);
                tracing::info!(
                    cases = next - c.next_case,
                    inserted,
                    elapsed_s = started.elapsed().as_secs_f64(),
                    yielded = stop.is_some(),
                    "chunk {outcome}"
                );
                finishes_set = last;
            }
            Ok(Recorded::NotHeld) => {
                ctx.metrics.mc_chunk_finished("lost");
                tracing::warn!(
                    "chunk no longer held here (lease ran out, or the set ended); nothing stored"
                );
            }
            Err(e) => {
                // Its lease runs out and another worker (or the next start) runs it.
                tracing::error!(error = ?e, "could not store the chunk's outcomes");
            }
        }
    } else if stop == Some(Stop::Cancelled) {
        ctx.metrics
            .mc_chunk_finished(if lease_lost { "lost" } else { "cancelled" });
        tracing::info!(
            lease_lost,
            "chunk stopped: set cancelled or chunk taken over"
        );
    } else {
        ctx.metrics.mc_chunk_finished("failed");
    }
    mc_runtime.unregister(set, &cancel);
    ctx.busy.fetch_sub(1, Ordering::SeqCst);
    finishes_set
}

/// Run a chunk's remaining cases, writing outcomes at least every
/// [`RECORD_INTERVAL`]; why it stopped early (if it did), the outcomes not
/// yet written and the first case not run.
fn run_cases(
    ctx: &Worker,
    mc: &MonteCarlo,
    c: McChunk,
    cancel: &AtomicBool,
) -> (Option<Stop>, Vec<McCase>, u32) {
    let mut pending = Vec::new();
    let mut next = c.next_case;
    let mut last_write = Instant::now();
    for i in c.next_case..c.end_case {
        // A shutdown waits for running designs, not for sets: the chunk is
        // given back at once, with what it stored, for the next start or
        // another replica.
        if ctx.queue.is_closed() || ctx.hard_stop.load(Ordering::SeqCst) {
            return (Some(Stop::Shutdown), pending, next);
        }
        if cancel.load(Ordering::SeqCst) {
            return (Some(Stop::Cancelled), pending, next);
        }
        if ctx.queue.depth() > 0 {
            tracing::debug!(
                case = i,
                "a design is waiting: giving the rest of the chunk back"
            );
            return (Some(Stop::Yield), pending, next);
        }
        let outcome = match catch_unwind(AssertUnwindSafe(|| mc.run_case(i))) {
            Ok(o) => o,
            Err(_) => {
                tracing::error!(case = i, "a case panicked; failing the set");
                fail_set(ctx, c.set_id, &format!("internal error: case {i} panicked"));
                return (Some(Stop::Failed), pending, next);
            }
        };
        let json = match serde_json::to_string(&outcome) {
            Ok(j) => j,
            Err(e) => {
                fail_set(ctx, c.set_id, &format!("internal error: case {i}: {e}"));
                return (Some(Stop::Failed), pending, next);
            }
        };
        pending.push(McCase {
            index: i,
            outcome: json,
        });
        next = i + 1;
        if next < c.end_case && last_write.elapsed() >= RECORD_INTERVAL {
            last_write = Instant::now();
            let now = now_rfc3339();
            match ctx.runtime.block_on(ctx.store.record_mc_cases(
                c.set_id,
                c.chunk,
                &pending,
                next,
                ChunkStep::Continue,
                &now,
            )) {
                Ok(Recorded::Written { inserted, .. }) => {
                    ctx.metrics.mc_cases_done(u64::from(inserted));
                    pending.clear();
                }
                Ok(Recorded::NotHeld) => return (Some(Stop::Cancelled), Vec::new(), next),
                // Kept, and written with the next record.
                Err(e) => tracing::warn!(error = ?e, "could not store interim outcomes"),
            }
        }
    }
    (None, pending, next)
}

fn fail_set(ctx: &Worker, id: Uuid, reason: &str) {
    match ctx
        .runtime
        .block_on(ctx.store.fail_mc_set(id, reason, &now_rfc3339()))
    {
        Ok(Finish::Done(_)) => tracing::warn!(%reason, "set failed"),
        Ok(Finish::NotRunning(state)) => {
            tracing::info!(state = state.as_str(), "set already ended")
        }
        Err(e) => tracing::error!(error = ?e, "could not mark the set failed"),
    }
}

/// Why a set's outcomes could not be read.
#[derive(Debug, thiserror::Error)]
pub enum OutcomesError {
    /// The store did not answer.
    #[error("reading the outcomes: {0:#}")]
    Store(anyhow::Error),
    /// A stored outcome does not parse.
    #[error("stored outcome of case {index}: {message}")]
    Corrupt {
        /// Case index.
        index: u32,
        /// The parse error.
        message: String,
    },
}

/// Read a set's outcomes, in index order.
pub async fn load_outcomes(
    store: &dyn crate::service::store::Store,
    id: Uuid,
) -> Result<Vec<CaseOutcome>, OutcomesError> {
    let mut out = Vec::new();
    let mut from = 0;
    loop {
        let page = store
            .list_mc_cases(id, from, CASES_PAGE)
            .await
            .map_err(OutcomesError::Store)?;
        let Some(last) = page.last().map(|c| c.index) else {
            break;
        };
        for c in &page {
            out.push(
                serde_json::from_str::<CaseOutcome>(&c.outcome).map_err(|e| {
                    OutcomesError::Corrupt {
                        index: c.index,
                        message: e.to_string(),
                    }
                })?,
            );
        }
        if page.len() < CASES_PAGE as usize {
            break;
        }
        from = last + 1;
    }
    Ok(out)
}

/// Compute and store the summary of a set whose every chunk is done (this
/// replica holds its finalization).
fn finalize(ctx: &Worker, id: Uuid) {
    ctx.busy.fetch_add(1, Ordering::SeqCst);
    let lost = Arc::new(AtomicBool::new(false));
    let lease = keep_lease_with(ctx, lost.clone(), move |store| async move {
        store.renew_mc_finalize(id).await
    });
    let started = Instant::now();
    let result = summarize(ctx, id);
    lease.stop();
    match result {
        Ok(summary) => {
            match ctx
                .runtime
                .block_on(ctx.store.complete_mc_set(id, &summary, &now_rfc3339()))
            {
                Ok(Finish::Done(_)) => {
                    tracing::info!(summary_s = started.elapsed().as_secs_f64(), "set succeeded");
                }
                Ok(Finish::NotRunning(state)) => tracing::info!(
                    state = state.as_str(),
                    "set not finalized here (ended, or finalized by another replica)"
                ),
                Err(e) => tracing::error!(error = ?e, "could not store the summary"),
            }
        }
        Err(Failure::Transient(reason)) => {
            // The claim's lease runs out and a worker (maybe this one) retries.
            tracing::warn!(%reason, "set not summarized; left for a retry");
        }
        Err(Failure::Permanent(reason)) => {
            tracing::error!(%reason, "cannot summarize the set");
            fail_set(ctx, id, &format!("cannot summarize the set: {reason}"));
        }
    }
    ctx.busy.fetch_sub(1, Ordering::SeqCst);
}

/// The summary JSON of a set from its stored outcomes.
fn summarize(ctx: &Worker, id: Uuid) -> Result<String, Failure> {
    let rec = ctx
        .runtime
        .block_on(ctx.store.get_mc_set(id))
        .map_err(|e| Failure::Transient(format!("reading the set: {e:#}")))?
        .ok_or_else(|| Failure::Permanent("the set is not in the store".to_string()))?;
    let (spec, nominal) = spec_of(&rec).map_err(|e| Failure::Permanent(e.to_string()))?;
    let outcomes = ctx
        .runtime
        .block_on(load_outcomes(ctx.store.as_ref(), id))
        .map_err(|e| match e {
            OutcomesError::Store(_) => Failure::Transient(e.to_string()),
            OutcomesError::Corrupt { .. } => Failure::Permanent(e.to_string()),
        })?;
    let complete = outcomes.len() == spec.cases as usize
        && outcomes
            .iter()
            .enumerate()
            .all(|(i, o)| o.index as usize == i);
    if !complete {
        return Err(Failure::Permanent(format!(
            "{} outcomes stored for {} cases",
            outcomes.len(),
            spec.cases
        )));
    }
    let mut summary = catch_unwind(AssertUnwindSafe(|| Summary::of(&spec, nominal, &outcomes)))
        .map_err(|_| Failure::Permanent("internal error: the summary panicked".to_string()))?;
    // The set's wall time: first claim to now.
    summary.wall_time_s = rec
        .started_at
        .as_deref()
        .and_then(|s| parse_rfc3339(s).ok())
        .map(|t| (time::OffsetDateTime::now_utc() - t).as_seconds_f64());
    serde_json::to_string(&summary).map_err(|e| Failure::Permanent(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_request_defaults_follow_the_spec() {
        let r: MonteCarloRequest =
            serde_json::from_str(r#"{"cases": 8, "seed": 1, "month": 3}"#).unwrap();
        assert_eq!(r.spec(), SetSpec::new(8, 1, 3, SolverKind::Powell));
        assert!(r.mission.is_none() && r.key.is_none());
        assert!(serde_json::from_str::<MonteCarloRequest>(
            r#"{"cases": 8, "seed": 1, "month": 3, "solver": "bfgs"}"#
        )
        .is_err());
    }

    #[test]
    fn the_prepared_cache_is_bounded() {
        let rt = McRuntime::new();
        for _ in 0..PREPARED_SETS + 3 {
            rt.cell(Uuid::new_v4());
        }
        assert_eq!(lock(&rt.prepared).cells.len(), PREPARED_SETS);
        let id = Uuid::new_v4();
        let flag = rt.register(id);
        assert_eq!(rt.cancel(id), 1);
        assert!(flag.load(Ordering::SeqCst));
        rt.unregister(id, &flag);
        assert_eq!(rt.cancel(id), 0);
    }
}
