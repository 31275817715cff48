//! Design jobs: a bounded in-memory queue in front of a fixed pool of OS
//! worker threads. The store is the truth (a job is stored before it is
//! queued, and a restart re-queues what the store says was unfinished); the
//! queue only orders the work of this process.
//!
//! With a shared store (PostgreSQL, several replicas) the store is also the
//! queue between replicas: a worker with nothing in this process's queue
//! asks the store for the oldest claimable job every [`STORE_POLL`] (a job
//! another replica accepted, or one whose replica died and whose lease ran
//! out). While a job runs, its lease is renewed every third of the lease;
//! if the renewal finds the job no longer held here (cancelled through
//! another replica, or taken over), the design stops.
//!
//! The same workers run engine-out fits ([`super::fits`]) and Monte Carlo
//! chunks ([`super::montecarlo`]), but only when no design is waiting for
//! them: each turn of a worker takes this process's queue first, then
//! (shared store) the store's designs, then a fit, and only then asks the
//! store for a chunk; a running fit runs waiting designs between two of
//! its iterations; a running chunk gives way
//! between two cases when a design arrives. Posting a set wakes idle
//! workers ([`JobQueue::notify_work`]).
//!
//! The queue, what every worker holds and the lease keeper are in
//! [`super::worker`], which the Monte Carlo work uses too: this module
//! depends on [`super::montecarlo`], never the reverse.
//!
//! A worker never runs on the async runtime: it blocks on the runtime's
//! handle for the few store calls it makes, and the design itself reports
//! every Powell iteration to a callback that records progress and stops
//! the design (cancel, timeout, shutdown) by returning `Break`.

use std::collections::HashMap;
use std::ops::ControlFlow;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde_json::json;
use tokio::runtime::Handle;
use tracing::Span;
use uuid::Uuid;

use super::cache::{CachedVersion, VersionCache};
use super::checks::Check;
use super::fits;
use super::montecarlo::{self, McRuntime};
use super::worker::{keep_lease_with, settle_later, JobQueue, LeaseKeeper, QueuedJob, Worker};
use crate::engine::design::{design, DesignError, DesignOptions, DesignResult};
use crate::engine::flight::fly::fly_table;
use crate::engine::flight::verdict::{load_verdict, LoadVerdict};
use crate::engine::models::case::Case;
use crate::engine::models::model::Model;
use crate::service::base::metrics::Metrics;
use crate::service::base::time::now_rfc3339;
use crate::service::domain::missions::Missions;
use crate::service::store::{
    Finish, JobProgress, JobRecord, JobState, NewAssessment, NewVersion, Store, VersionSelector,
};

/// Least time between two progress writes to the store.
const PROGRESS_STORE_INTERVAL: Duration = Duration::from_millis(500);

/// How often an idle worker asks a shared store for a job.
pub const STORE_POLL: Duration = Duration::from_millis(250);

#[derive(Debug, Default)]
struct LiveJob {
    cancel: Arc<AtomicBool>,
    progress: Option<JobProgress>,
}

/// Jobs on a worker now: their cancel flags and latest progress.
#[derive(Debug, Default)]
pub struct LiveJobs {
    jobs: Mutex<HashMap<Uuid, LiveJob>>,
}

impl LiveJobs {
    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<Uuid, LiveJob>> {
        self.jobs.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn insert(&self, id: Uuid) -> Arc<AtomicBool> {
        let flag = Arc::new(AtomicBool::new(false));
        self.insert_flag(id, flag.clone());
        flag
    }

    fn insert_flag(&self, id: Uuid, flag: Arc<AtomicBool>) {
        self.lock().insert(
            id,
            LiveJob {
                cancel: flag,
                progress: None,
            },
        );
    }

    fn flag(&self, id: Uuid) -> Option<Arc<AtomicBool>> {
        self.lock().get(&id).map(|j| j.cancel.clone())
    }

    fn remove(&self, id: Uuid) {
        self.lock().remove(&id);
    }

    fn set_progress(&self, id: Uuid, p: JobProgress) {
        if let Some(j) = self.lock().get_mut(&id) {
            j.progress = Some(p);
        }
    }

    /// Latest progress of a job on a worker.
    pub fn progress(&self, id: Uuid) -> Option<JobProgress> {
        self.lock().get(&id).and_then(|j| j.progress)
    }

    /// Ask a running design to stop at its next iteration.
    pub fn cancel(&self, id: Uuid) -> bool {
        match self.lock().get(&id) {
            Some(j) => {
                j.cancel.store(true, Ordering::SeqCst);
                true
            }
            None => false,
        }
    }
}

/// What a design worker needs: what every worker holds, and the design
/// jobs' own parts.
pub(super) struct WorkerContext {
    worker: Worker,
    versions: Arc<VersionCache>,
    live: Arc<LiveJobs>,
    job_timeout: Duration,
    mc: Arc<McRuntime>,
}

/// What [`WorkerPool::start`] starts the workers with.
pub struct PoolOptions {
    /// Worker threads.
    pub workers: usize,
    /// A design running longer than this fails.
    pub job_timeout: Duration,
    /// The store's lease (renewed every third of it).
    pub lease: Duration,
    /// The statistical load check's settings.
    pub protection: super::protection::ProtectionSettings,
    /// The scheduling priority the worker threads run at.
    pub priority: WorkerPriority,
}

/// The scheduling priority of the worker threads (`CHANGO_WORKER_PRIORITY`).
///
/// `normal` (the default) leaves them at the process's own policy and nice
/// value, sharing the cores fairly with the async runtime's threads, so a
/// design keeps its turnaround while many clients read: under SCHED_IDLE a
/// runtime kept busy by 200 reading connections (and the load generator on
/// the same two cores) left the worker no core at all, and POST to version
/// went from 0.5 s to 11 s. `idle` is the old choice, SCHED_IDLE (nice 19
/// where that is refused): the best read tail while designs run, at the
/// price of designs waiting for as long as reads keep every core busy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WorkerPriority {
    /// The process's own scheduling policy and nice value.
    #[default]
    Normal,
    /// Linux's SCHED_IDLE, else nice 19.
    Idle,
}

/// The worker threads.
pub struct WorkerPool {
    queue: Arc<JobQueue>,
    live: Arc<LiveJobs>,
    busy: Arc<AtomicUsize>,
    hard_stop: Arc<AtomicBool>,
    handles: Mutex<Vec<JoinHandle<()>>>,
    workers: usize,
    protection: Arc<super::protection::ProtectionRuntime>,
    fit_cancels: Arc<super::worker::CancelFlags>,
}

impl std::fmt::Debug for WorkerPool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WorkerPool")
            .field("workers", &self.workers)
            .finish()
    }
}

impl WorkerPool {
    /// Start `workers` threads taking jobs from `queue`. Must be called on
    /// the runtime (the workers keep its handle for store calls).
    #[allow(clippy::too_many_arguments)]
    pub fn start(
        options: PoolOptions,
        queue: Arc<JobQueue>,
        store: Arc<dyn Store>,
        metrics: Arc<Metrics>,
        versions: Arc<VersionCache>,
        missions: Arc<Missions>,
        mc: Arc<McRuntime>,
    ) -> std::io::Result<WorkerPool> {
        let PoolOptions {
            workers,
            job_timeout,
            lease,
            protection,
            priority,
        } = options;
        let protection = Arc::new(super::protection::ProtectionRuntime::new(protection));
        let live = Arc::new(LiveJobs::default());
        let busy = Arc::new(AtomicUsize::new(0));
        let hard_stop = Arc::new(AtomicBool::new(false));
        let fit_cancels = Arc::new(super::worker::CancelFlags::default());
        let ctx = Arc::new(WorkerContext {
            worker: Worker {
                store,
                metrics,
                queue: queue.clone(),
                busy: busy.clone(),
                hard_stop: hard_stop.clone(),
                runtime: Handle::current(),
                lease,
                missions,
                protection: protection.clone(),
                fit_cancels: fit_cancels.clone(),
            },
            versions,
            live: live.clone(),
            job_timeout,
            mc,
        });
        let mut handles = Vec::with_capacity(workers);
        for i in 0..workers {
            let ctx = ctx.clone();
            handles.push(
                std::thread::Builder::new()
                    .name(format!("chango-worker-{i}"))
                    .spawn(move || {
                        if priority == WorkerPriority::Idle {
                            lower_priority();
                        }
                        worker_loop(&ctx)
                    })?,
            );
        }
        Ok(WorkerPool {
            queue,
            live,
            busy,
            hard_stop,
            handles: Mutex::new(handles),
            workers,
            protection,
            fit_cancels,
        })
    }

    /// Stop an engine-out fit running in this process before its next
    /// flight (its store row says cancelled already); whether it ran here.
    pub fn cancel_fit(&self, id: Uuid) -> bool {
        self.fit_cancels.cancel(id)
    }

    /// Look at `launch` for statistical checks to make (after a selection,
    /// at start), and wake an idle worker.
    pub fn protect_launch(&self, launch: &str) {
        self.protection.push(launch);
        self.queue.notify_work();
    }

    /// The queue.
    pub fn queue(&self) -> &Arc<JobQueue> {
        &self.queue
    }

    /// Live progress and cancel flags.
    pub fn live(&self) -> &Arc<LiveJobs> {
        &self.live
    }

    /// Configured workers.
    pub fn workers(&self) -> usize {
        self.workers
    }

    /// Workers designing now.
    pub fn busy(&self) -> usize {
        self.busy.load(Ordering::SeqCst)
    }

    /// Worker threads still alive.
    pub fn alive(&self) -> usize {
        self.handles
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .filter(|h| !h.is_finished())
            .count()
    }

    /// Stop taking jobs, let running designs finish for up to `grace`, then
    /// interrupt the rest (they go back to queued) and join the threads.
    pub async fn shutdown(&self, grace: Duration) {
        self.queue.close();
        let deadline = Instant::now() + grace;
        while self.busy() > 0 && Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let busy = self.busy();
        if busy > 0 {
            tracing::warn!(
                busy,
                "shutdown grace period over: interrupting running designs, they stay queued"
            );
            self.hard_stop.store(true, Ordering::SeqCst);
        }
        let handles: Vec<_> =
            std::mem::take(&mut *self.handles.lock().unwrap_or_else(|e| e.into_inner()));
        let _ = tokio::task::spawn_blocking(move || {
            for h in handles {
                let _ = h.join();
            }
        })
        .await;
    }
}

/// `CHANGO_WORKER_PRIORITY=idle` (see [`WorkerPriority`]; the default
/// leaves workers at the normal priority so reads cannot starve designs).
/// A design or Monte Carlo chunk holds a core for up to seconds; the
/// async runtime's threads answer reads in microseconds. Workers then run under
/// Linux's SCHED_IDLE policy (the threads they start inherit it): they get
/// a core only when no normal thread wants one, and a runtime thread that
/// wakes takes the core from them at once, so `GET …/latest` stays fast
/// while designs run (the service's promise). At nice 19 under the normal
/// policy a woken runtime thread could still wait out a worker's time
/// slice, which put milliseconds on the read tail. Lowering one's own
/// policy needs no privilege; where SCHED_IDLE is refused the worker runs
/// at nice 19, and failing that at the normal priority, with a warning.
fn lower_priority() {
    use thread_priority::{set_current_thread_priority, ThreadPriority};
    #[cfg(target_os = "linux")]
    {
        use thread_priority::{
            set_thread_priority_and_policy, thread_native_id, NormalThreadSchedulePolicy,
            ThreadSchedulePolicy,
        };
        let idle = ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Idle);
        match set_thread_priority_and_policy(thread_native_id(), ThreadPriority::Min, idle) {
            Ok(()) => return,
            Err(error) => tracing::warn!(?error, "SCHED_IDLE refused; the worker runs at nice 19"),
        }
    }
    if let Err(error) = set_current_thread_priority(ThreadPriority::Min) {
        tracing::warn!(?error, "could not lower the design worker's priority");
    }
}

/// Longest an idle worker of an SQLite store waits before looking in the
/// store for Monte Carlo work again (it is woken at once when a set is
/// posted; this only bounds a missed wake-up or a store error).
const IDLE_POLL: Duration = Duration::from_secs(5);

/// Designs first, then Monte Carlo work: this process's design queue, then
/// (shared store) the store's designs, and only then a Monte Carlo chunk
/// or finalization; idle, wait for a design or a wake-up.
fn worker_loop(ctx: &WorkerContext) {
    let idle = if ctx.worker.store.shared() {
        STORE_POLL
    } else {
        IDLE_POLL
    };
    loop {
        let epoch = ctx.worker.queue.epoch();
        match ctx.worker.queue.pop(Some(Duration::ZERO), None) {
            None => return,
            Some(Some(job)) => {
                run_queued(ctx, job);
                continue;
            }
            Some(None) => {}
        }
        if ctx.worker.store.shared() && claim_from_store(ctx) {
            continue;
        }
        if super::protection::run_next(&ctx.worker, &|| {
            if ctx.worker.queue.depth() > 0 {
                run_waiting_designs(ctx)
            }
        }) {
            continue;
        }
        if fits::run_next(&ctx.worker, ctx.job_timeout, &|| run_waiting_designs(ctx)) {
            continue;
        }
        if montecarlo::run_next(&ctx.worker, &ctx.mc) {
            continue;
        }
        match ctx.worker.queue.pop(Some(idle), Some(epoch)) {
            None => return,
            Some(Some(job)) => run_queued(ctx, job),
            Some(None) => {}
        }
    }
}

/// Run every design waiting for this worker now: this process's queue,
/// then (shared store) the store's. Called by a fit between two of its
/// iterations, so that designs come first.
fn run_waiting_designs(ctx: &WorkerContext) {
    loop {
        match ctx.worker.queue.pop(Some(Duration::ZERO), None) {
            Some(Some(job)) => run_queued(ctx, job),
            None => return,
            Some(None) => {
                if !(ctx.worker.store.shared() && claim_from_store(ctx)) {
                    return;
                }
            }
        }
    }
}

fn run_queued(ctx: &WorkerContext, job: QueuedJob) {
    let span = job.span.clone();
    span.in_scope(|| run_job(ctx, job.id, None));
}

/// An idle worker of a shared store: run the oldest claimable job, if any;
/// whether there was one.
fn claim_from_store(ctx: &WorkerContext) -> bool {
    if ctx.worker.queue.is_closed() {
        return false;
    }
    let cancel = Arc::new(AtomicBool::new(false));
    match ctx
        .worker
        .runtime
        .block_on(ctx.worker.store.claim_next(&now_rfc3339()))
    {
        Ok(Some(rec)) => {
            let job = QueuedJob::of(&rec);
            // A cancel that arrives here finds the flag from now on; one
            // that came before the registration stops the design at its
            // first lease renewal (the store says cancelled).
            ctx.live.insert_flag(rec.id, cancel);
            job.span.in_scope(|| run_job(ctx, rec.id, Some(rec)));
            true
        }
        Ok(None) => false,
        Err(e) => {
            tracing::warn!(error = ?e, "could not ask the store for a job");
            std::thread::sleep(STORE_POLL);
            false
        }
    }
}

/// How a design ended.
enum Outcome {
    Success(Box<(DesignResult, Case, Option<LoadVerdict>)>),
    Failed(String),
    Cancelled,
    Interrupted,
}

/// Why the progress callback stopped a design.
#[derive(Clone, Copy, PartialEq)]
enum Stop {
    Cancel,
    Timeout,
    Shutdown,
}

/// Run one job: claim it (unless `claimed` already is its claim), design,
/// store the outcome.
fn run_job(ctx: &WorkerContext, id: Uuid, claimed: Option<JobRecord>) {
    let (cancel, claimed) = match claimed {
        Some(rec) => (
            ctx.live
                .flag(id)
                .unwrap_or_else(|| Arc::new(AtomicBool::new(false))),
            Ok(Some(rec)),
        ),
        None => {
            // Registered before the claim, so a cancel that lands after the
            // claim always finds the flag (see `api::jobs::cancel`).
            let cancel = ctx.live.insert(id);
            let claimed = ctx
                .worker
                .runtime
                .block_on(ctx.worker.store.claim_job(id, &now_rfc3339()));
            (cancel, claimed)
        }
    };
    let rec = match claimed {
        Ok(Some(r)) => r,
        Ok(None) => {
            tracing::debug!("job is no longer queued; skipped");
            ctx.live.remove(id);
            return;
        }
        Err(e) => {
            // It stays queued in the store; the next start runs it.
            tracing::error!(error = ?e, "could not claim the job");
            ctx.live.remove(id);
            return;
        }
    };
    ctx.worker.busy.fetch_add(1, Ordering::SeqCst);
    // The launch's selected table on this balloon, stored before the
    // design (see `checks`); kept here only if the store refused it.
    let check = catch_unwind(AssertUnwindSafe(|| {
        super::checks::run_automatic(&ctx.worker, &rec)
    }))
    .unwrap_or_else(|_| {
        tracing::error!("the automatic check panicked; the design goes on without it");
        Check::Done
    });
    // Its statistical check follows on an idle worker.
    ctx.worker.protection.push(&rec.launch);
    ctx.worker.queue.notify_work();
    let mut pending_check = match check {
        Check::Done => None,
        Check::Pending(c) => Some(c),
        Check::StoreFault(e) => {
            tracing::warn!(error = %e, "the store cannot be read for the automatic check; the job goes back to the queue");
            requeue_after_fault(ctx, &rec);
            ctx.live.remove(id);
            ctx.worker.busy.fetch_sub(1, Ordering::SeqCst);
            return;
        }
    };
    tracing::info!(
        attempt = rec.attempt,
        replica = ctx.worker.store.replica(),
        "design started"
    );
    let started = Instant::now();
    let lease = ctx
        .worker
        .store
        .shared()
        .then(|| keep_lease(ctx, id, cancel.clone()));
    let outcome = catch_unwind(AssertUnwindSafe(|| execute(ctx, &rec, &cancel, started)))
        .unwrap_or_else(|_| Outcome::Failed("internal error: the design panicked".to_string()));
    let lease_lost = match lease {
        Some(l) => l.stop(),
        None => false,
    };
    let elapsed = started.elapsed().as_secs_f64();
    let now = now_rfc3339();
    let store = &ctx.worker.store;
    let step = match outcome {
        Outcome::Success(done) => {
            let (result, case, verdict) = *done;
            match version_of(&rec, &result, &case, verdict.as_ref(), &now) {
                Ok(v) => Some(Settle::Succeed {
                    version: Box::new(v),
                    iterations: result.iterations,
                    elapsed,
                    accepted_at: rec.created_at.clone(),
                    check: pending_check.take(),
                }),
                Err(e) => Some(Settle::Fail(
                    format!("internal error: the design result could not be written out ({e})"),
                    pending_check.take(),
                )),
            }
        }
        Outcome::Failed(reason) => {
            tracing::warn!(%reason, "design failed");
            Some(Settle::Fail(reason, pending_check.take()))
        }
        Outcome::Cancelled if lease_lost => {
            // Cancelled through another replica, or taken over after this
            // replica's lease ran out: the store says which.
            match ctx.worker.runtime.block_on(store.get_job(id)) {
                Ok(Some(j)) if j.state == JobState::Cancelled => {
                    tracing::info!("design cancelled (through another replica)");
                    ctx.worker.metrics.job_finished("cancelled");
                }
                _ => tracing::warn!(
                    "design stopped: this replica's lease ran out and another replica holds the job"
                ),
            }
            None
        }
        Outcome::Cancelled => {
            tracing::info!("design cancelled");
            ctx.worker.metrics.job_finished("cancelled");
            None
        }
        Outcome::Interrupted => {
            tracing::info!("design interrupted by shutdown; left queued");
            Some(Settle::Requeue)
        }
    };
    if let Some(step) = step {
        if let Err((step, e)) = settle(ctx, id, &rec.launch, step, &now) {
            // The store cannot take the outcome now: keep trying off this
            // worker, and if it still cannot, put the job back in the queue.
            tracing::error!(error = %e, "could not store the job's outcome; retrying in the background");
            settle_job_later(ctx, &rec, step);
        }
    }
    if pending_check.is_some() {
        tracing::warn!("the automatic check could not be stored and the job was not finished here; a re-run checks again");
    }
    ctx.live.remove(id);
    ctx.worker.busy.fetch_sub(1, Ordering::SeqCst);
    // A new latest version (in force while none is selected) has its own
    // balloon's verdict now: its statistical check may follow.
    ctx.worker.protection.push(&rec.launch);
    ctx.worker.queue.notify_work();
}

/// A job's outcome to write.
enum Settle {
    /// running -> succeeded with this version.
    Succeed {
        version: Box<NewVersion>,
        iterations: u32,
        elapsed: f64,
        /// When the job was accepted (its `created_at`): the turnaround's start.
        accepted_at: String,
        /// The automatic check the store refused earlier, stored first.
        check: Option<Box<NewAssessment>>,
    },
    /// running -> failed (with the automatic check still to store).
    Fail(String, Option<Box<NewAssessment>>),
    /// running -> queued.
    Requeue,
}

impl Settle {
    /// The automatic check this outcome still has to store.
    fn check(&self) -> Option<&NewAssessment> {
        match self {
            Settle::Succeed { check, .. } | Settle::Fail(_, check) => check.as_deref(),
            Settle::Requeue => None,
        }
    }
}

/// Write an outcome; on error it is handed back.
fn settle(
    ctx: &WorkerContext,
    id: Uuid,
    launch: &str,
    step: Settle,
    now: &str,
) -> Result<(), (Settle, anyhow::Error)> {
    let rt = &ctx.worker.runtime;
    settle_with(
        rt,
        &ctx.worker.store,
        &ctx.worker.metrics,
        &ctx.versions,
        id,
        launch,
        step,
        now,
    )
}

/// Put a version this worker has just stored into the body cache, so that
/// readers of `latest` seldom miss on a new version (the read and the JSON
/// build happen here, on the worker thread, not on the runtime; readers
/// that come first share one fill). A failure only costs the first reader
/// a fill.
fn warm(rt: &Handle, store: &Arc<dyn Store>, versions: &VersionCache, launch: &str, n: i64) {
    let built = rt
        .block_on(store.get_version(launch, VersionSelector::Number(n)))
        .map_err(|e| e.to_string())
        .and_then(|v| v.ok_or_else(|| "not found".to_string()))
        .and_then(|v| CachedVersion::build(&v).map_err(|e| e.to_string()));
    match built {
        Ok(cv) => versions.put(launch, n, Arc::new(cv)),
        Err(error) => tracing::warn!(version = n, %error, "new version's bodies not cached"),
    }
}

#[allow(clippy::too_many_arguments)]
fn settle_with(
    rt: &Handle,
    store: &Arc<dyn Store>,
    metrics: &Metrics,
    versions: &VersionCache,
    id: Uuid,
    launch: &str,
    step: Settle,
    now: &str,
) -> Result<(), (Settle, anyhow::Error)> {
    // The check first (idempotent: one per job), so that a job is never
    // finished without it.
    if let Some(c) = step.check() {
        if let Err(e) = rt.block_on(store.store_assessment(c.clone())) {
            return Err((step, e));
        }
    }
    match step {
        Settle::Succeed {
            version,
            iterations,
            elapsed,
            accepted_at,
            check: _,
        } => match rt.block_on(store.succeed_job(id, (*version).clone())) {
            Ok(Finish::Done(v)) => {
                if let Some(v) = v {
                    // Named first: the job reads as succeeded from here
                    // on, and a reader that saw that must get this version
                    // from `latest` (warming first left a window of a store
                    // read and a JSON build in which `latest` still named
                    // the previous version).
                    versions.note_version(launch, v);
                    warm(rt, store, versions, launch, v);
                }
                metrics.design_duration_s.observe(elapsed);
                if let Ok(t) = crate::service::base::time::parse_rfc3339(&accepted_at) {
                    let s = (time::OffsetDateTime::now_utc() - t).as_seconds_f64();
                    metrics.design_turnaround_s.observe(s.max(0.0));
                }
                metrics.design_iterations.observe(f64::from(iterations));
                metrics.job_finished("succeeded");
                tracing::info!(
                    version = v,
                    iterations,
                    elapsed_s = elapsed,
                    "design stored"
                );
                Ok(())
            }
            Ok(Finish::NotRunning(state)) => {
                tracing::info!(
                    state = state.as_str(),
                    "job left running before it finished; nothing stored"
                );
                Ok(())
            }
            Err(e) => Err((
                Settle::Succeed {
                    version,
                    iterations,
                    elapsed,
                    accepted_at,
                    // Stored already: not again.
                    check: None,
                },
                e,
            )),
        },
        Settle::Fail(reason, _) => match rt.block_on(store.fail_job(id, &reason, now)) {
            Ok(_) => {
                metrics.job_finished("failed");
                Ok(())
            }
            Err(e) => Err((Settle::Fail(reason, None), e)),
        },
        Settle::Requeue => rt
            .block_on(store.requeue_job(id, now))
            .map_err(|e| (Settle::Requeue, e)),
    }
}

/// Retry an outcome the store refused (see [`settle_later`]); a job given
/// back also goes into this process's queue.
fn settle_job_later(ctx: &WorkerContext, rec: &JobRecord, step: Settle) {
    let rt = ctx.worker.runtime.clone();
    let store = ctx.worker.store.clone();
    let metrics = ctx.worker.metrics.clone();
    let versions = ctx.versions.clone();
    let queue = ctx.worker.queue.clone();
    let id = rec.id;
    let launch = rec.launch.clone();
    let queued = QueuedJob::of(rec);
    let (back_rt, back_store) = (rt.clone(), store.clone());
    let mut step = Some(step);
    settle_later(
        "job",
        move || {
            let Some(s) = step.take() else { return true };
            match settle_with(
                &rt,
                &store,
                &metrics,
                &versions,
                id,
                &launch,
                s,
                &now_rfc3339(),
            ) {
                Ok(()) => true,
                Err((s, _)) => {
                    step = Some(s);
                    false
                }
            }
        },
        move || {
            back_rt
                .block_on(back_store.requeue_job(id, &now_rfc3339()))
                .is_ok()
        },
        move || queue.push_recovered(queued),
    );
}

/// Put a job whose automatic check could not be made (the store faulted)
/// back to queued, retried every 2 s until the store takes it, and then
/// into this process's queue after a pause, on a thread of its own.
fn requeue_after_fault(ctx: &WorkerContext, rec: &JobRecord) {
    let rt = ctx.worker.runtime.clone();
    let store = ctx.worker.store.clone();
    let queue = ctx.worker.queue.clone();
    let rec = rec.clone();
    let span = Span::current();
    let spawned = std::thread::Builder::new()
        .name("chango-requeue".into())
        .spawn(move || {
            let _in = span.enter();
            loop {
                match rt.block_on(store.requeue_job(rec.id, &now_rfc3339())) {
                    Ok(()) => break,
                    Err(_) => std::thread::sleep(Duration::from_secs(2)),
                }
            }
            std::thread::sleep(Duration::from_secs(2));
            queue.push_recovered(QueuedJob::of(&rec));
        });
    if let Err(e) = spawned {
        tracing::error!(error = %e, "could not start the requeue thread; the next start runs the job again");
    }
}

/// Renew the lease every third of its length until stopped; when the store
/// says the job is no longer held here, raise `cancel` so the design stops
/// at its next iteration.
fn keep_lease(ctx: &WorkerContext, id: Uuid, cancel: Arc<AtomicBool>) -> LeaseKeeper {
    keep_lease_with(&ctx.worker, cancel, move |store| async move {
        store.renew_lease(id).await
    })
}

fn execute(ctx: &WorkerContext, rec: &JobRecord, cancel: &AtomicBool, started: Instant) -> Outcome {
    let case: Case = match serde_json::from_str(&rec.case_json) {
        Ok(c) => c,
        Err(e) => return Outcome::Failed(format!("stored case unreadable: {e}")),
    };
    let model = match Model::from_case(&case) {
        Ok(m) => m,
        Err(e) => return Outcome::Failed(format!("case error: {e}")),
    };
    let mut stop = None;
    let mut last_stored: Option<Instant> = None;
    let design_started = Instant::now();
    let run = design(&model, DesignOptions::default(), |p| {
        let progress = JobProgress {
            iteration: p.iteration,
            cost: p.cost,
            cost_evaluations: p.evaluations,
        };
        ctx.live.set_progress(rec.id, progress);
        // The store's copy is for other readers and for after a crash: write
        // it without waiting, at most twice a second.
        let due = match last_stored {
            None => true,
            Some(t) => t.elapsed() >= PROGRESS_STORE_INTERVAL,
        };
        if due {
            last_stored = Some(Instant::now());
            let store = ctx.worker.store.clone();
            let id = rec.id;
            ctx.worker.runtime.spawn(async move {
                if let Err(e) = store.set_progress(id, progress, &now_rfc3339()).await {
                    tracing::warn!(error = ?e, "could not store progress");
                }
            });
        }
        tracing::debug!(iteration = p.iteration, cost = p.cost, "powell iteration");
        stop = if ctx.worker.hard_stop.load(Ordering::SeqCst) {
            Some(Stop::Shutdown)
        } else if cancel.load(Ordering::SeqCst) {
            Some(Stop::Cancel)
        } else if started.elapsed() > ctx.job_timeout {
            Some(Stop::Timeout)
        } else {
            None
        };
        if stop.is_some() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    });
    tracing::debug!(
        design_s = design_started.elapsed().as_secs_f64(),
        "engine design returned"
    );
    match run {
        Ok(run) => {
            // A design that met its test at the iteration the timeout was
            // seen still counts: only a Break stops it.
            // The fly-back: the new table on its own environment, judged
            // against the mission's load limits; stored with the version.
            match fly_back_verdict(ctx, rec, &model, &run.result) {
                Ok(verdict) => Outcome::Success(Box::new((run.result, case, verdict))),
                Err(reason) => Outcome::Failed(reason),
            }
        }
        Err(DesignError::Cancelled { iteration }) => match stop {
            Some(Stop::Shutdown) => Outcome::Interrupted,
            Some(Stop::Timeout) => Outcome::Failed(format!(
                "timed out: still running after the job timeout of {} s (at Powell iteration {iteration})",
                ctx.job_timeout.as_secs_f64()
            )),
            _ => Outcome::Cancelled,
        },
        Err(e) => Outcome::Failed(e.to_string()),
    }
}

/// The load verdict of the designed table flown on its own environment,
/// against the limits of the job's mission (`None` when the mission is no
/// longer configured: the version is stored without a verdict).
fn fly_back_verdict(
    ctx: &WorkerContext,
    rec: &JobRecord,
    model: &Model,
    r: &DesignResult,
) -> Result<Option<LoadVerdict>, String> {
    let provenance: serde_json::Value = serde_json::from_str(&rec.provenance).unwrap_or_default();
    let Some(mission) = provenance["mission"]
        .as_str()
        .and_then(|id| ctx.worker.missions.get(id))
    else {
        tracing::warn!(
            "the job's mission is not configured; version stored without a load verdict"
        );
        return Ok(None);
    };
    let report = fly_table(model, &r.chi_table, None).map_err(|e| {
        format!("the designed table could not be flown back on its environment: {e}")
    })?;
    Ok(Some(load_verdict(
        &report.history,
        &mission.data.load_limits,
    )))
}

fn version_of(
    rec: &JobRecord,
    r: &DesignResult,
    case: &Case,
    verdict: Option<&LoadVerdict>,
    now: &str,
) -> anyhow::Result<NewVersion> {
    let csv = r.chi_table.to_csv();
    let sha256 = crate::engine::flight::chi_table::sha256_hex(csv.as_bytes());
    let provenance: serde_json::Value = serde_json::from_str(&rec.provenance).unwrap_or_default();
    let summary = json!({
        "balloon_id": rec.balloon_id,
        "pmbt_f": case.environment.pmbt_f,
        "solution": r.solution,
        "converged": r.converged,
        "reason": r.reason,
        "iterations": r.iterations,
        "cost_evaluations": r.cost_evaluations,
        "cost": r.cost,
        "separation_errors": r.separation_errors,
        "load_verdict": verdict,
        "warnings": provenance
            .get("warnings")
            .cloned()
            .unwrap_or_else(|| json!([])),
    });
    let mut summary = summary;
    // A wind profiler's version: the balloon version whose atmosphere it
    // was designed on.
    if let (Some(v), Some(m)) = (
        provenance["atmosphere_from"]["version"].as_i64(),
        summary.as_object_mut(),
    ) {
        m.insert("atmosphere_from_version".into(), json!(v));
    }
    Ok(NewVersion {
        environment: serde_json::to_string(&case.environment)?,
        result: serde_json::to_string(r)?,
        summary: serde_json::to_string(&summary)?,
        csv,
        sha256,
        progress: JobProgress {
            iteration: r.iterations,
            cost: r.cost,
            cost_evaluations: r.cost_evaluations,
        },
        created_at: now.to_string(),
    })
}

#[cfg(test)]
mod tests {
    /// Field `n` (1-based, as proc(5) numbers them) of the calling thread's
    /// /proc/thread-self/stat, counted after the parenthesised command name.
    fn own_stat(n: usize) -> i64 {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").expect("procfs");
        let after = &stat[stat.rfind(')').expect("comm") + 2..];
        after
            .split_whitespace()
            .nth(n - 3)
            .expect("stat field")
            .parse()
            .expect("a number")
    }

    /// (scheduling policy, nice) of the calling thread: fields 41 and 19.
    fn own_policy_and_nice() -> (i64, i64) {
        (own_stat(41), own_stat(19))
    }

    /// A worker thread that lowers its priority runs under SCHED_IDLE (5 in
    /// linux/sched.h), and only that thread: the caller's policy and nice
    /// value stay where they were.
    #[cfg(target_os = "linux")]
    #[test]
    fn workers_run_under_the_idle_policy() {
        let before = own_policy_and_nice();
        assert_ne!(before.0, 5, "the test thread starts under a normal policy");
        let worker = std::thread::spawn(|| {
            super::lower_priority();
            let own = own_policy_and_nice();
            // What a worker starts (a Monte Carlo chunk's threads) inherits it.
            let child = std::thread::spawn(own_policy_and_nice)
                .join()
                .expect("child");
            (own, child)
        })
        .join()
        .expect("worker thread");
        assert_eq!(worker.0 .0, 5, "SCHED_IDLE");
        assert_eq!(worker.1 .0, 5, "inherited");
        assert_eq!(own_policy_and_nice(), before);
    }
}
