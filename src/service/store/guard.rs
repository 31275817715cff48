//! The store under faults: every call of a backend passes through
//! [`Guarded`], which
//!
//! - turns a driver error that is a fault of the store (I/O, read-only or
//!   locked files, a pool timeout, a closed connection, a database that is
//!   gone or came back without its tables: [`super::classify`]) into a
//!   [`StoreUnavailable`], which the API answers 503 + Retry-After naming
//!   the backend; any other error stays a bug (500);
//! - after a fault, repairs the backend in the background, at most once a
//!   second while faults go on ([`Store::repair`]: idle connections closed
//!   and opened afresh, migrations run again), so the service recovers
//!   without a restart once the fault clears;
//! - answers readiness ([`Guarded::readiness`]): a write probe and the
//!   schema version, at most once per [`PROBE_EVERY`] (a probe is a write,
//!   and a load balancer may ask many times a second).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use async_trait::async_trait;
use uuid::Uuid;

use super::{
    fault_of, AssessmentRecord, Backend, ChunkStep, Created, Finish, FitRecord, JobProgress,
    JobRecord, JobState, McCase, McCreated, McSetRecord, McWork, NewAssessment, NewFit, NewJob,
    NewMcSet, NewProtection, NewSelection, NewSession, NewVersion, ProtectionRecord, Recorded,
    SelectionRecord, SessionRecord, Store, StoreResult, StoreStats, StoreUnavailable,
    VersionRecord, VersionSelector, VersionSummary,
};
use crate::service::base::time::now_rfc3339;

/// Least time between two readiness probes of the store (one write each).
pub const PROBE_EVERY: Duration = Duration::from_secs(2);

/// Least time between two repairs while faults go on.
const REPAIR_EVERY: Duration = Duration::from_secs(1);

/// Longest a probe may take before readiness calls the store unavailable.
const PROBE_TIMEOUT: Duration = Duration::from_secs(3);

/// What the last readiness probe found.
#[derive(Debug, Clone, PartialEq)]
pub struct StoreReadiness {
    /// The probe row was written; else why not.
    pub write: Result<(), String>,
    /// The schema version applied (`None`: no schema).
    pub schema: Option<i64>,
    /// The version this binary needs.
    pub schema_expected: i64,
    /// How long the probe took [ms].
    pub probe_ms: f64,
    /// How old this answer is [s] (probes are rate-limited).
    pub age_s: f64,
}

impl StoreReadiness {
    /// Writes go through and the schema is this binary's.
    pub fn ok(&self) -> bool {
        self.write.is_ok() && self.schema == Some(self.schema_expected)
    }

    /// What is wrong, for `/readyz` (empty when nothing is).
    pub fn problems(&self, backend: Backend) -> Vec<String> {
        let b = backend.as_str();
        let mut out = Vec::new();
        if let Err(e) = &self.write {
            out.push(format!("store ({b}) cannot write: {e}"));
        }
        match self.schema {
            Some(v) if v == self.schema_expected => {}
            Some(v) => out.push(format!(
                "store ({b}) schema at migration {v}, this binary needs {}",
                self.schema_expected
            )),
            None if self.write.is_ok() => out.push(format!(
                "store ({b}) has no schema (migrations are being run again)"
            )),
            None => {}
        }
        out
    }
}

#[derive(Debug, Default)]
struct Health {
    /// Since when calls fail with faults (cleared by a successful write).
    faulty_since: Option<Instant>,
    last_repair: Option<Instant>,
    probe: Option<(Instant, StoreReadiness)>,
}

/// A backend with fault classification, background repair and readiness.
pub struct Guarded {
    inner: Arc<dyn Store>,
    backend: Backend,
    health: Arc<Mutex<Health>>,
    repairing: Arc<AtomicBool>,
    probing: tokio::sync::Mutex<()>,
    /// Answers calls at once while the server is known to be gone.
    breaker: super::breaker::Breaker,
}

impl std::fmt::Debug for Guarded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Guarded")
            .field("backend", &self.backend)
            .finish()
    }
}

impl Guarded {
    /// Guard a connected backend.
    pub fn new(inner: Arc<dyn Store>) -> Guarded {
        Guarded {
            backend: inner.backend(),
            inner,
            health: Arc::default(),
            repairing: Arc::new(AtomicBool::new(false)),
            probing: tokio::sync::Mutex::new(()),
            breaker: super::breaker::Breaker::none(),
        }
    }

    /// With a [`super::breaker::Breaker`] for the store at `url`.
    pub fn with_breaker(mut self, url: &str) -> Guarded {
        self.breaker = super::breaker::Breaker::for_url(url);
        self
    }

    /// Why, and since how long, the store is known to be gone (the breaker).
    pub fn down(&self) -> Option<(String, Duration)> {
        self.breaker.down()
    }

    fn health(&self) -> std::sync::MutexGuard<'_, Health> {
        self.health.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Since when the store has been failing, if it is.
    pub fn faulty_for(&self) -> Option<Duration> {
        self.health().faulty_since.map(|t| t.elapsed())
    }

    /// Pass a result on; a fault becomes a [`StoreUnavailable`] and starts
    /// a repair. `probe`: the call is the write probe, whose success means
    /// the store takes writes again (an `UPDATE` that matched no row
    /// succeeds on a read-only file too, so other calls do not say so).
    fn watch<T>(&self, what: &'static str, r: StoreResult<T>, probe: bool) -> StoreResult<T> {
        match r {
            Ok(v) => {
                if probe {
                    recovered(&self.health, self.backend);
                }
                Ok(v)
            }
            Err(e) => match fault_of(self.backend, &e) {
                Some(fault) => {
                    let first = {
                        let mut h = self.health();
                        let first = h.faulty_since.is_none();
                        h.faulty_since.get_or_insert_with(Instant::now);
                        first
                    };
                    if first {
                        tracing::error!(backend = self.backend.as_str(), call = what, error = ?e, "store fault");
                    } else {
                        tracing::warn!(backend = self.backend.as_str(), call = what, reason = %fault.reason, "store fault");
                    }
                    self.repair_soon(fault.schema);
                    Err(anyhow::Error::new(fault))
                }
                None => Err(e),
            },
        }
    }

    /// Start a repair in the background unless one ran within
    /// [`REPAIR_EVERY`] (`now`: regardless) or one is running.
    fn repair_soon(&self, now: bool) {
        {
            let mut h = self.health();
            if !now && h.last_repair.is_some_and(|t| t.elapsed() < REPAIR_EVERY) {
                return;
            }
            h.last_repair = Some(Instant::now());
        }
        if self.repairing.swap(true, Ordering::SeqCst) {
            return;
        }
        let Ok(rt) = tokio::runtime::Handle::try_current() else {
            self.repairing.store(false, Ordering::SeqCst);
            return;
        };
        let inner = self.inner.clone();
        let repairing = self.repairing.clone();
        let health = self.health.clone();
        let kind = self.backend;
        let backend = self.backend.as_str();
        rt.spawn(async move {
            match tokio::time::timeout(Duration::from_secs(30), inner.repair()).await {
                Ok(Ok(())) => {
                    tracing::info!(backend, "store repair: connections renewed, migrations current");
                    if inner.probe_write(&now_rfc3339()).await.is_ok() {
                        recovered(&health, kind);
                    }
                }
                Ok(Err(e)) => tracing::warn!(backend, error = %e, "store repair failed; tried again at the next fault"),
                Err(_) => tracing::warn!(backend, "store repair did not finish within 30 s"),
            }
            repairing.store(false, Ordering::SeqCst);
        });
    }

    /// Readiness of the store: a write probe and the schema version, at
    /// most once per [`PROBE_EVERY`] (a fresher call gets the last answer).
    /// A missing or old schema starts a repair (the migrations).
    pub async fn readiness(&self) -> StoreReadiness {
        let _one = self.probing.lock().await;
        if let Some((at, r)) = &self.health().probe {
            if at.elapsed() < PROBE_EVERY {
                let mut r = r.clone();
                r.age_s = at.elapsed().as_secs_f64();
                return r;
            }
        }
        let started = Instant::now();
        let write =
            match tokio::time::timeout(PROBE_TIMEOUT, self.probe_write(&now_rfc3339())).await {
                Ok(Ok(())) => Ok(()),
                Ok(Err(e)) => Err(match e.downcast_ref::<StoreUnavailable>() {
                    Some(u) => u.reason.clone(),
                    None => format!("{e:#}"),
                }),
                Err(_) => Err(format!(
                    "the probe write did not finish within {} s",
                    PROBE_TIMEOUT.as_secs()
                )),
            };
        let probe_ms = started.elapsed().as_secs_f64() * 1e3;
        let schema = match tokio::time::timeout(PROBE_TIMEOUT, self.schema_version()).await {
            Ok(Ok(v)) => v,
            _ => None,
        };
        let r = StoreReadiness {
            write,
            schema,
            schema_expected: self.inner.schema_expected(),
            probe_ms,
            age_s: 0.0,
        };
        if r.write.is_ok() && r.schema != Some(r.schema_expected) {
            self.repair_soon(true);
        }
        self.health().probe = Some((Instant::now(), r.clone()));
        r
    }
}

/// The store took a write: the end of a fault, if there was one.
fn recovered(health: &Mutex<Health>, backend: Backend) {
    let since = health
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .faulty_since
        .take();
    if let Some(t) = since {
        tracing::info!(
            backend = backend.as_str(),
            faulty_s = t.elapsed().as_secs_f64(),
            "store recovered: writes go through again"
        );
    }
}

#[async_trait]
impl Store for Guarded {
    async fn ping(&self) -> StoreResult<()> {
        self.watch("ping", self.breaker.run(self.inner.ping()).await, false)
    }

    async fn close(&self) {
        self.inner.close().await
    }

    fn backend(&self) -> Backend {
        self.backend
    }

    fn replica(&self) -> &str {
        self.inner.replica()
    }

    fn shared(&self) -> bool {
        self.inner.shared()
    }

    async fn create_job_capped(
        &self,
        job: NewJob,
        max_queued: i64,
    ) -> StoreResult<Option<Created>> {
        let r = self
            .breaker
            .run(self.inner.create_job_capped(job, max_queued))
            .await;
        self.watch("create_job", r, false)
    }

    async fn probe_write(&self, now: &str) -> StoreResult<()> {
        self.watch(
            "probe_write",
            self.breaker.run(self.inner.probe_write(now)).await,
            true,
        )
    }

    async fn schema_version(&self) -> StoreResult<Option<i64>> {
        self.watch(
            "schema_version",
            self.breaker.run(self.inner.schema_version()).await,
            false,
        )
    }

    fn schema_expected(&self) -> i64 {
        self.inner.schema_expected()
    }

    async fn repair(&self) -> StoreResult<()> {
        self.inner.repair().await
    }

    async fn stats(&self) -> StoreResult<StoreStats> {
        self.watch("stats", self.breaker.run(self.inner.stats()).await, false)
    }

    async fn prune_requests(&self, finished_before: &str, now: &str) -> StoreResult<u64> {
        let r = self
            .breaker
            .run(self.inner.prune_requests(finished_before, now))
            .await;
        self.watch("prune_requests", r, false)
    }

    async fn get_job(&self, id: Uuid) -> StoreResult<Option<JobRecord>> {
        self.watch(
            "get_job",
            self.breaker.run(self.inner.get_job(id)).await,
            false,
        )
    }

    async fn find_job(&self, launch: &str, balloon_id: &str) -> StoreResult<Option<JobRecord>> {
        let r = self
            .breaker
            .run(self.inner.find_job(launch, balloon_id))
            .await;
        self.watch("find_job", r, false)
    }

    async fn claim_job(&self, id: Uuid, now: &str) -> StoreResult<Option<JobRecord>> {
        self.watch(
            "claim_job",
            self.breaker.run(self.inner.claim_job(id, now)).await,
            false,
        )
    }

    async fn claim_next(&self, now: &str) -> StoreResult<Option<JobRecord>> {
        self.watch(
            "claim_next",
            self.breaker.run(self.inner.claim_next(now)).await,
            false,
        )
    }

    async fn renew_lease(&self, id: Uuid) -> StoreResult<bool> {
        self.watch(
            "renew_lease",
            self.breaker.run(self.inner.renew_lease(id)).await,
            false,
        )
    }

    async fn latest_version(&self, launch: &str) -> StoreResult<Option<i64>> {
        let r = self.breaker.run(self.inner.latest_version(launch)).await;
        self.watch("latest_version", r, false)
    }

    async fn set_progress(&self, id: Uuid, progress: JobProgress, now: &str) -> StoreResult<()> {
        let r = self
            .breaker
            .run(self.inner.set_progress(id, progress, now))
            .await;
        self.watch("set_progress", r, false)
    }

    async fn succeed_job(&self, id: Uuid, version: NewVersion) -> StoreResult<Finish> {
        self.watch(
            "succeed_job",
            self.breaker.run(self.inner.succeed_job(id, version)).await,
            true,
        )
    }

    async fn fail_job(&self, id: Uuid, error: &str, now: &str) -> StoreResult<Finish> {
        self.watch(
            "fail_job",
            self.breaker.run(self.inner.fail_job(id, error, now)).await,
            false,
        )
    }

    async fn cancel_job(&self, id: Uuid, now: &str) -> StoreResult<Option<JobState>> {
        self.watch(
            "cancel_job",
            self.breaker.run(self.inner.cancel_job(id, now)).await,
            false,
        )
    }

    async fn requeue_job(&self, id: Uuid, now: &str) -> StoreResult<()> {
        self.watch(
            "requeue_job",
            self.breaker.run(self.inner.requeue_job(id, now)).await,
            false,
        )
    }

    async fn recover_jobs(&self, now: &str) -> StoreResult<Vec<JobRecord>> {
        self.watch(
            "recover_jobs",
            self.breaker.run(self.inner.recover_jobs(now)).await,
            false,
        )
    }

    async fn job_counts(&self) -> StoreResult<Vec<(JobState, i64)>> {
        self.watch(
            "job_counts",
            self.breaker.run(self.inner.job_counts()).await,
            false,
        )
    }

    async fn list_jobs(&self, launch: &str) -> StoreResult<Vec<JobRecord>> {
        self.watch(
            "list_jobs",
            self.breaker.run(self.inner.list_jobs(launch)).await,
            false,
        )
    }

    async fn launch_exists(&self, launch: &str) -> StoreResult<bool> {
        let r = self.breaker.run(self.inner.launch_exists(launch)).await;
        self.watch("launch_exists", r, false)
    }

    async fn list_launches(&self) -> StoreResult<Vec<String>> {
        self.watch(
            "list_launches",
            self.breaker.run(self.inner.list_launches()).await,
            false,
        )
    }

    async fn list_versions(&self, launch: &str) -> StoreResult<Vec<VersionSummary>> {
        let r = self.breaker.run(self.inner.list_versions(launch)).await;
        self.watch("list_versions", r, false)
    }

    async fn get_version(
        &self,
        launch: &str,
        which: VersionSelector,
    ) -> StoreResult<Option<VersionRecord>> {
        let r = self
            .breaker
            .run(self.inner.get_version(launch, which))
            .await;
        self.watch("get_version", r, false)
    }

    async fn create_mc_set(&self, set: NewMcSet) -> StoreResult<McCreated> {
        self.watch(
            "create_mc_set",
            self.breaker.run(self.inner.create_mc_set(set)).await,
            false,
        )
    }

    async fn create_mc_set_capped(
        &self,
        set: NewMcSet,
        max_queued: i64,
    ) -> StoreResult<Option<McCreated>> {
        self.watch(
            "create_mc_set_capped",
            self.breaker
                .run(self.inner.create_mc_set_capped(set, max_queued))
                .await,
            false,
        )
    }

    async fn get_mc_set(&self, id: Uuid) -> StoreResult<Option<McSetRecord>> {
        self.watch(
            "get_mc_set",
            self.breaker.run(self.inner.get_mc_set(id)).await,
            false,
        )
    }

    async fn find_mc_set(&self, key: &str) -> StoreResult<Option<McSetRecord>> {
        self.watch(
            "find_mc_set",
            self.breaker.run(self.inner.find_mc_set(key)).await,
            false,
        )
    }

    async fn claim_mc_work(&self, now: &str) -> StoreResult<Option<McWork>> {
        self.watch(
            "claim_mc_work",
            self.breaker.run(self.inner.claim_mc_work(now)).await,
            false,
        )
    }

    async fn renew_mc_chunk(&self, set: Uuid, chunk: u32) -> StoreResult<bool> {
        let r = self
            .breaker
            .run(self.inner.renew_mc_chunk(set, chunk))
            .await;
        self.watch("renew_mc_chunk", r, false)
    }

    async fn record_mc_cases(
        &self,
        set: Uuid,
        chunk: u32,
        cases: &[McCase],
        next_case: u32,
        step: ChunkStep,
        now: &str,
    ) -> StoreResult<Recorded> {
        let r = self
            .breaker
            .run(
                self.inner
                    .record_mc_cases(set, chunk, cases, next_case, step, now),
            )
            .await;
        self.watch("record_mc_cases", r, false)
    }

    async fn renew_mc_finalize(&self, set: Uuid) -> StoreResult<bool> {
        let r = self.breaker.run(self.inner.renew_mc_finalize(set)).await;
        self.watch("renew_mc_finalize", r, false)
    }

    async fn complete_mc_set(&self, set: Uuid, summary: &str, now: &str) -> StoreResult<Finish> {
        let r = self
            .breaker
            .run(self.inner.complete_mc_set(set, summary, now))
            .await;
        self.watch("complete_mc_set", r, false)
    }

    async fn fail_mc_set(&self, set: Uuid, error: &str, now: &str) -> StoreResult<Finish> {
        let r = self
            .breaker
            .run(self.inner.fail_mc_set(set, error, now))
            .await;
        self.watch("fail_mc_set", r, false)
    }

    async fn cancel_mc_set(&self, set: Uuid, now: &str) -> StoreResult<Option<JobState>> {
        self.watch(
            "cancel_mc_set",
            self.breaker.run(self.inner.cancel_mc_set(set, now)).await,
            true,
        )
    }

    async fn list_mc_cases(&self, set: Uuid, from: u32, limit: u32) -> StoreResult<Vec<McCase>> {
        let r = self
            .breaker
            .run(self.inner.list_mc_cases(set, from, limit))
            .await;
        self.watch("list_mc_cases", r, false)
    }

    async fn mc_set_counts(&self) -> StoreResult<Vec<(JobState, i64)>> {
        self.watch(
            "mc_set_counts",
            self.breaker.run(self.inner.mc_set_counts()).await,
            false,
        )
    }

    async fn recover_mc(&self, now: &str) -> StoreResult<u64> {
        self.watch(
            "recover_mc",
            self.breaker.run(self.inner.recover_mc(now)).await,
            false,
        )
    }

    async fn create_fit(&self, fit: NewFit) -> StoreResult<FitRecord> {
        self.watch(
            "create_fit",
            self.breaker.run(self.inner.create_fit(fit)).await,
            false,
        )
    }

    async fn create_fit_capped(
        &self,
        fit: NewFit,
        max_queued: i64,
    ) -> StoreResult<Option<FitRecord>> {
        self.watch(
            "create_fit_capped",
            self.breaker
                .run(self.inner.create_fit_capped(fit, max_queued))
                .await,
            false,
        )
    }

    async fn cancel_fit(&self, id: Uuid, now: &str) -> StoreResult<Option<JobState>> {
        self.watch(
            "cancel_fit",
            self.breaker.run(self.inner.cancel_fit(id, now)).await,
            true,
        )
    }

    async fn get_fit(&self, id: Uuid) -> StoreResult<Option<FitRecord>> {
        self.watch(
            "get_fit",
            self.breaker.run(self.inner.get_fit(id)).await,
            false,
        )
    }

    async fn claim_fit(&self, now: &str) -> StoreResult<Option<FitRecord>> {
        self.watch(
            "claim_fit",
            self.breaker.run(self.inner.claim_fit(now)).await,
            false,
        )
    }

    async fn renew_fit(&self, id: Uuid) -> StoreResult<bool> {
        self.watch(
            "renew_fit",
            self.breaker.run(self.inner.renew_fit(id)).await,
            false,
        )
    }

    async fn complete_fit(&self, id: Uuid, result: &str, now: &str) -> StoreResult<Finish> {
        let r = self
            .breaker
            .run(self.inner.complete_fit(id, result, now))
            .await;
        self.watch("complete_fit", r, false)
    }

    async fn fail_fit(&self, id: Uuid, error: &str, now: &str) -> StoreResult<Finish> {
        let r = self.breaker.run(self.inner.fail_fit(id, error, now)).await;
        self.watch("fail_fit", r, false)
    }

    async fn release_fit(&self, id: Uuid, now: &str) -> StoreResult<()> {
        self.watch(
            "release_fit",
            self.breaker.run(self.inner.release_fit(id, now)).await,
            false,
        )
    }

    async fn recover_fits(&self, now: &str) -> StoreResult<u64> {
        self.watch(
            "recover_fits",
            self.breaker.run(self.inner.recover_fits(now)).await,
            false,
        )
    }
    async fn store_assessment(&self, a: NewAssessment) -> StoreResult<AssessmentRecord> {
        self.watch(
            "store_assessment",
            self.breaker.run(self.inner.store_assessment(a)).await,
            false,
        )
    }

    async fn get_assessment(
        &self,
        launch: &str,
        id: Uuid,
    ) -> StoreResult<Option<AssessmentRecord>> {
        self.watch(
            "get_assessment",
            self.breaker
                .run(self.inner.get_assessment(launch, id))
                .await,
            false,
        )
    }

    async fn list_assessments(&self, launch: &str) -> StoreResult<Vec<AssessmentRecord>> {
        self.watch(
            "list_assessments",
            self.breaker.run(self.inner.list_assessments(launch)).await,
            false,
        )
    }

    async fn get_assessment_figure(&self, launch: &str, id: Uuid) -> StoreResult<Option<String>> {
        self.watch(
            "get_assessment_figure",
            self.breaker
                .run(self.inner.get_assessment_figure(launch, id))
                .await,
            false,
        )
    }

    async fn select_version(&self, s: NewSelection) -> StoreResult<Option<SelectionRecord>> {
        self.watch(
            "select_version",
            self.breaker.run(self.inner.select_version(s)).await,
            false,
        )
    }

    async fn list_selections(&self, launch: &str) -> StoreResult<Vec<SelectionRecord>> {
        self.watch(
            "list_selections",
            self.breaker.run(self.inner.list_selections(launch)).await,
            false,
        )
    }

    async fn backup_into(&self, path: &str) -> StoreResult<()> {
        // Not watched: a backup that fails on its target (a full disk
        // there) says nothing of the store's health.
        self.inner.backup_into(path).await
    }

    async fn store_protection(&self, p: NewProtection) -> StoreResult<ProtectionRecord> {
        self.watch(
            "store_protection",
            self.breaker.run(self.inner.store_protection(p)).await,
            false,
        )
    }

    async fn list_protections(&self, launch: &str) -> StoreResult<Vec<ProtectionRecord>> {
        self.watch(
            "list_protections",
            self.breaker.run(self.inner.list_protections(launch)).await,
            false,
        )
    }

    async fn create_session(&self, s: NewSession, max_per_token: usize) -> StoreResult<u64> {
        self.watch(
            "create_session",
            self.breaker
                .run(self.inner.create_session(s, max_per_token))
                .await,
            false,
        )
    }

    async fn get_session(&self, id_sha256: &str, now: &str) -> StoreResult<Option<SessionRecord>> {
        self.watch(
            "get_session",
            self.breaker
                .run(self.inner.get_session(id_sha256, now))
                .await,
            false,
        )
    }

    async fn delete_session(&self, id_sha256: &str) -> StoreResult<bool> {
        self.watch(
            "delete_session",
            self.breaker.run(self.inner.delete_session(id_sha256)).await,
            false,
        )
    }

    async fn list_sessions(
        &self,
        token_sha256: &str,
        now: &str,
    ) -> StoreResult<Vec<SessionRecord>> {
        self.watch(
            "list_sessions",
            self.breaker
                .run(self.inner.list_sessions(token_sha256, now))
                .await,
            false,
        )
    }
}
