//! What the design jobs ([`super::jobs`]) and the Monte Carlo chunks
//! ([`super::montecarlo`]) share on the worker threads: the bounded queue
//! the workers wait on, what every worker holds ([`Worker`]), the
//! renewal of a running claim's lease, and the retry of an outcome the
//! store refused ([`settle_later`]). Both depend on this module; it
//! depends on neither.

use std::collections::{HashSet, VecDeque};
use std::future::Future;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use tokio::runtime::Handle;
use tracing::Span;
use uuid::Uuid;

use crate::service::base::metrics::Metrics;
use crate::service::domain::missions::Missions;
use crate::service::store::{JobRecord, Store, StoreResult};

/// A job handed to the workers, with the tracing span it runs in.
#[derive(Debug)]
pub struct QueuedJob {
    /// Job id.
    pub id: Uuid,
    /// Span with job id, launch and balloon id.
    pub span: Span,
}

impl QueuedJob {
    /// A job of a stored record, in a fresh `job` span under the current one.
    pub fn of(rec: &JobRecord) -> QueuedJob {
        QueuedJob {
            id: rec.id,
            span: tracing::info_span!("job", job_id = %rec.id, launch = %rec.launch, balloon_id = %rec.balloon_id),
        }
    }
}

#[derive(Debug, Default)]
struct QueueInner {
    pending: VecDeque<QueuedJob>,
    reserved: usize,
    closed: bool,
    /// Raised by [`JobQueue::notify_work`]: wakes idle workers to look in
    /// the store for Monte Carlo work.
    epoch: u64,
}

/// The bounded queue.
#[derive(Debug)]
pub struct JobQueue {
    inner: Mutex<QueueInner>,
    ready: Condvar,
    bound: usize,
}

/// Why the queue takes no new job.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoPlace {
    /// `queue_bound` jobs are waiting.
    Full,
    /// The service is shutting down.
    ShuttingDown,
}

/// A place in the queue, taken before a job is stored so that a full queue
/// refuses the post before anything is written.
#[derive(Debug)]
pub struct Reservation {
    queue: Arc<JobQueue>,
    used: bool,
}

impl Reservation {
    /// Put the stored job in the reserved place.
    pub fn push(mut self, job: QueuedJob) {
        self.used = true;
        let mut q = self.queue.lock();
        q.reserved -= 1;
        q.pending.push_back(job);
        drop(q);
        self.queue.ready.notify_one();
    }
}

impl Drop for Reservation {
    fn drop(&mut self) {
        if !self.used {
            self.queue.lock().reserved -= 1;
        }
    }
}

impl JobQueue {
    /// A queue holding at most `bound` waiting jobs from posts.
    pub fn new(bound: usize) -> Arc<JobQueue> {
        Arc::new(JobQueue {
            inner: Mutex::new(QueueInner::default()),
            ready: Condvar::new(),
            bound,
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, QueueInner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A place, or why there is none.
    pub fn reserve(self: &Arc<Self>) -> Result<Reservation, NoPlace> {
        let mut q = self.lock();
        if q.closed {
            return Err(NoPlace::ShuttingDown);
        }
        if q.pending.len() + q.reserved >= self.bound {
            return Err(NoPlace::Full);
        }
        q.reserved += 1;
        Ok(Reservation {
            queue: self.clone(),
            used: false,
        })
    }

    /// Queue a job found unfinished at start (the bound does not apply:
    /// those jobs were accepted already).
    pub fn push_recovered(&self, job: QueuedJob) {
        self.lock().pending.push_back(job);
        self.ready.notify_one();
    }

    /// Wake every idle worker: there is Monte Carlo work in the store.
    pub fn notify_work(&self) {
        self.lock().epoch += 1;
        self.ready.notify_all();
    }

    pub(super) fn epoch(&self) -> u64 {
        self.lock().epoch
    }

    /// Take the next job, waiting (at most `limit`, when given, and only
    /// while the epoch is still `seen`); `None` once closed, `Some(None)`
    /// when the wait ran out or other work was announced.
    pub(super) fn pop(
        &self,
        limit: Option<Duration>,
        seen: Option<u64>,
    ) -> Option<Option<QueuedJob>> {
        let deadline = limit.map(|l| Instant::now() + l);
        let mut q = self.lock();
        loop {
            if q.closed {
                return None;
            }
            if let Some(j) = q.pending.pop_front() {
                return Some(Some(j));
            }
            if seen.is_some_and(|e| e != q.epoch) {
                return Some(None);
            }
            q = match deadline {
                None => self.ready.wait(q).unwrap_or_else(|e| e.into_inner()),
                Some(d) => {
                    let left = d.saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        return Some(None);
                    }
                    self.ready
                        .wait_timeout(q, left)
                        .unwrap_or_else(|e| e.into_inner())
                        .0
                }
            };
        }
    }

    pub(super) fn is_closed(&self) -> bool {
        self.lock().closed
    }

    /// Drop a waiting job (it was cancelled).
    pub fn remove(&self, id: Uuid) -> bool {
        let mut q = self.lock();
        let before = q.pending.len();
        q.pending.retain(|j| j.id != id);
        before != q.pending.len()
    }

    /// Jobs waiting.
    pub fn depth(&self) -> usize {
        self.lock().pending.len()
    }

    /// Stop handing out jobs (shutdown); what is waiting stays queued in the store.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }
}

/// The statistical check's settings (`config`'s `protection_*`).
#[derive(Debug, Clone, PartialEq)]
pub struct ProtectionSettings {
    /// Draws N per check; 0 switches the check off.
    pub draws: u32,
    /// The percentile of each indicator's peak that must be within its limit.
    pub percentile: f64,
    /// Hours from a balloon's release to the launch when its post gives no
    /// `planned_launch_time`.
    pub default_hours: f64,
}

/// The statistical checks' settings and the launches to look at
/// ([`super::protection`]): a queue the workers look in when idle.
#[derive(Debug)]
pub struct ProtectionRuntime {
    /// The settings.
    pub settings: ProtectionSettings,
    /// Launches to look at, and those a worker is checking now (one worker
    /// per launch, so that no check is made twice at once).
    launches: Mutex<(VecDeque<String>, HashSet<String>)>,
}

impl ProtectionRuntime {
    /// Nothing to look at yet.
    pub fn new(settings: ProtectionSettings) -> ProtectionRuntime {
        ProtectionRuntime {
            settings,
            launches: Mutex::new((VecDeque::new(), HashSet::new())),
        }
    }

    /// Look at `launch` (once, however often pushed before it is looked at).
    pub fn push(&self, launch: &str) {
        if self.settings.draws == 0 {
            return;
        }
        let mut q = self.launches.lock().unwrap_or_else(|e| e.into_inner());
        if !q.0.iter().any(|l| l == launch) {
            q.0.push_back(launch.to_string());
        }
    }

    /// The next launch no worker is checking, marked as being checked.
    pub(super) fn pop(&self) -> Option<String> {
        let mut q = self.launches.lock().unwrap_or_else(|e| e.into_inner());
        let (queue, busy) = &mut *q;
        let i = queue.iter().position(|l| !busy.contains(l))?;
        let l = queue.remove(i)?;
        busy.insert(l.clone());
        Some(l)
    }

    pub(super) fn release(&self, launch: &str) {
        self.launches
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .1
            .remove(launch);
    }
}

/// What every worker holds, whichever work it runs.
pub(super) struct Worker {
    pub(super) store: Arc<dyn Store>,
    pub(super) metrics: Arc<Metrics>,
    pub(super) queue: Arc<JobQueue>,
    pub(super) busy: Arc<AtomicUsize>,
    pub(super) hard_stop: Arc<AtomicBool>,
    pub(super) runtime: Handle,
    pub(super) lease: Duration,
    pub(super) missions: Arc<Missions>,
    pub(super) protection: Arc<ProtectionRuntime>,
    /// The cancel flags of the engine-out fits running here.
    pub(super) fit_cancels: Arc<CancelFlags>,
}

/// Cancel flags of the work running in this process, by id: a worker
/// registers one when it starts a piece of work and removes it when it
/// ends; a client's cancel raises it, and the work reads it between two
/// flights.
#[derive(Debug, Default)]
pub struct CancelFlags {
    flags: Mutex<std::collections::HashMap<Uuid, Arc<AtomicBool>>>,
}

impl CancelFlags {
    fn lock(&self) -> std::sync::MutexGuard<'_, std::collections::HashMap<Uuid, Arc<AtomicBool>>> {
        self.flags.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A fresh flag for `id`, registered.
    pub(super) fn register(&self, id: Uuid) -> Arc<AtomicBool> {
        let flag = Arc::new(AtomicBool::new(false));
        self.lock().insert(id, flag.clone());
        flag
    }

    /// Forget `id`'s flag.
    pub(super) fn unregister(&self, id: Uuid) {
        self.lock().remove(&id);
    }

    /// Raise `id`'s flag; whether it runs here.
    pub fn cancel(&self, id: Uuid) -> bool {
        match self.lock().get(&id) {
            Some(f) => {
                f.store(true, Ordering::SeqCst);
                true
            }
            None => false,
        }
    }
}

/// The renewal of a running job's (or chunk's) lease, on the runtime.
pub(super) struct LeaseKeeper {
    done: Option<tokio::sync::oneshot::Sender<()>>,
    lost: Arc<AtomicBool>,
}

impl LeaseKeeper {
    /// Stop renewing; whether the lease was lost meanwhile.
    pub(super) fn stop(mut self) -> bool {
        if let Some(tx) = self.done.take() {
            let _ = tx.send(());
        }
        self.lost.load(Ordering::SeqCst)
    }
}

/// Call `renew` every third of the lease until stopped; when it answers
/// `false` (the claim is no longer held here), raise `cancel` and stop.
pub(super) fn keep_lease_with<F, Fut>(
    ctx: &Worker,
    cancel: Arc<AtomicBool>,
    renew: F,
) -> LeaseKeeper
where
    F: Fn(Arc<dyn Store>) -> Fut + Send + 'static,
    Fut: Future<Output = StoreResult<bool>> + Send + 'static,
{
    let (tx, mut rx) = tokio::sync::oneshot::channel::<()>();
    let lost = Arc::new(AtomicBool::new(false));
    let store = ctx.store.clone();
    let every = ctx.lease / 3;
    let lost_flag = lost.clone();
    let span = Span::current();
    ctx.runtime.spawn(async move {
        loop {
            tokio::select! {
                _ = &mut rx => return,
                _ = tokio::time::sleep(every) => {}
            }
            match renew(store.clone()).await {
                Ok(true) => {}
                Ok(false) => {
                    span.in_scope(|| {
                        tracing::warn!("lease lost: the claim is no longer held here")
                    });
                    lost_flag.store(true, Ordering::SeqCst);
                    cancel.store(true, Ordering::SeqCst);
                    return;
                }
                // A missed renewal is retried; the lease outlasts two of them.
                Err(e) => span.in_scope(|| tracing::warn!(error = ?e, "could not renew the lease")),
            }
        }
    });
    LeaseKeeper {
        done: Some(tx),
        lost,
    }
}

/// How long a worker's outcome is retried, once a second, before the work
/// is put back in the queue instead (it then runs again: designs and fits
/// are deterministic, so the stored result is the same).
pub(super) const SETTLE_RETRY: Duration = Duration::from_secs(30);

/// How often giving the work back is retried once [`SETTLE_RETRY`] has
/// passed, until the store takes it.
const GIVE_BACK_EVERY: Duration = Duration::from_secs(2);

/// Store an outcome the store refused, on a thread of its own (the worker
/// goes on): `write` every second for [`SETTLE_RETRY`] until it answers
/// `true`; then `give_back` (the work goes back to queued) every
/// [`GIVE_BACK_EVERY`] until it answers `true`, then `given_back`. So a
/// claim is never left running and its work is never lost. Work another
/// replica took over meanwhile is fenced by the store (nothing written).
/// Runs in the caller's span, so its lines carry the job's ids.
pub(super) fn settle_later(
    what: &'static str,
    mut write: impl FnMut() -> bool + Send + 'static,
    mut give_back: impl FnMut() -> bool + Send + 'static,
    given_back: impl FnOnce() + Send + 'static,
) {
    let span = Span::current();
    let spawned = std::thread::Builder::new()
        .name("chango-settle".into())
        .spawn(move || {
            let _in = span.enter();
            let started = Instant::now();
            while started.elapsed() < SETTLE_RETRY {
                std::thread::sleep(Duration::from_secs(1));
                if write() {
                    tracing::info!(
                        after_s = started.elapsed().as_secs_f64(),
                        "the {what}'s outcome was stored after a store fault"
                    );
                    return;
                }
            }
            while !give_back() {
                std::thread::sleep(GIVE_BACK_EVERY);
            }
            tracing::warn!(
                after_s = started.elapsed().as_secs_f64(),
                "the {what}'s outcome could not be stored; it is queued again"
            );
            given_back();
        });
    if let Err(e) = spawned {
        tracing::error!(error = %e, "could not start the settling thread; the next start runs the {what} again");
    }
}
