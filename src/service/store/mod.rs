//! Persistence of jobs and Chi Table versions behind one async trait with
//! two backends: SQLite (one process on one file, the embedded default) and
//! PostgreSQL (several replicas sharing one database as store and job
//! queue). Both are one store, [`sql::SqlStore`], written once over sqlx's
//! generic database types; a backend is a [`sql::Dialect`] (the few words
//! of SQL it says its own way, how it connects) and its own migrations, run
//! at start. One contract test suite (`tests/store_contract.rs`) runs
//! against both.
//!
//! A store is opened for one replica: its claims carry the replica id and a
//! lease of [`StoreOptions::lease`], which the worker renews while it
//! designs. A finish, failure or requeue is accepted only from the replica
//! holding the job, so a replica whose lease ran out (and whose job another
//! replica took over) cannot write a second version.

pub mod audit;
pub mod breaker;
pub mod chain;
pub mod guard;
pub mod postgres;
pub mod sql;
pub mod sqlite;

use std::sync::Arc;
use std::time::Duration;

use async_trait::async_trait;
use serde::{Deserialize, Serialize};
use uuid::Uuid;

pub use postgres::PgStore;
pub use sqlite::SqliteStore;

/// Who claims jobs through a store, and for how long a claim holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoreOptions {
    /// This replica's id (stored with every claim).
    pub replica: String,
    /// How long a claim holds without renewal.
    pub lease: Duration,
    /// SQLite: hold the file in exclusive locking mode on one connection
    /// (the service always does: no shared-memory map, so no SIGBUS on a
    /// file fault; see `sqlite.rs`). `false` opens it shared, WAL index in
    /// the `-shm` map and eight connections, so that a test can put several
    /// claimants or a raw connection on one file.
    pub sqlite_exclusive: bool,
}

impl Default for StoreOptions {
    fn default() -> Self {
        StoreOptions {
            replica: "local".to_string(),
            lease: Duration::from_secs(30),
            sqlite_exclusive: true,
        }
    }
}

/// Which backend a database URL names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// `sqlite:…` or a file path.
    Sqlite,
    /// `postgres://…` or `postgresql://…`.
    Postgres,
}

impl Backend {
    /// The backend of a URL; `None` for a scheme neither backend takes.
    pub fn of_url(url: &str) -> Option<Backend> {
        if url.starts_with("postgres://") || url.starts_with("postgresql://") {
            Some(Backend::Postgres)
        } else if url.starts_with("sqlite:") {
            Some(Backend::Sqlite)
        } else if url.contains("://") || url.trim().is_empty() {
            None
        } else {
            // A bare path is an SQLite file.
            Some(Backend::Sqlite)
        }
    }

    /// The name in `/readyz` and logs.
    pub fn as_str(self) -> &'static str {
        match self {
            Backend::Sqlite => "sqlite",
            Backend::Postgres => "postgresql",
        }
    }
}

/// The SQLite URL of a bare file path (other URLs unchanged).
pub fn normalize_url(url: &str) -> String {
    if Backend::of_url(url) == Some(Backend::Sqlite) && !url.starts_with("sqlite:") {
        format!("sqlite://{url}")
    } else {
        url.to_string()
    }
}

/// Open the store a database URL names, running its migrations; its
/// calls pass through a [`guard::Guarded`].
pub async fn connect(url: &str, options: StoreOptions) -> StoreResult<Arc<dyn Store>> {
    Ok(connect_guarded(url, options).await?)
}

/// [`connect`], keeping the guard's own methods (readiness).
pub async fn connect_guarded(url: &str, options: StoreOptions) -> StoreResult<Arc<guard::Guarded>> {
    let inner: Arc<dyn Store> = match Backend::of_url(url) {
        Some(Backend::Postgres) => Arc::new(PgStore::connect(url, options).await?),
        Some(Backend::Sqlite) => {
            Arc::new(SqliteStore::connect_with(&normalize_url(url), options).await?)
        }
        None => {
            anyhow::bail!("database_url {url:?}: must be postgres://…, sqlite://… or a file path")
        }
    };
    Ok(Arc::new(guard::Guarded::new(inner).with_breaker(url)))
}

/// A job's life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    /// Stored, waiting for a worker.
    Queued,
    /// A worker is designing.
    Running,
    /// A version was written.
    Succeeded,
    /// The design failed (reason in `error`).
    Failed,
    /// Cancelled by a client.
    Cancelled,
}

impl JobState {
    /// Every state, in life order.
    pub const ALL: [JobState; 5] = [
        JobState::Queued,
        JobState::Running,
        JobState::Succeeded,
        JobState::Failed,
        JobState::Cancelled,
    ];

    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Succeeded => "succeeded",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }

    /// From the stored name.
    pub fn parse(s: &str) -> Option<JobState> {
        JobState::ALL.into_iter().find(|x| x.as_str() == s)
    }

    /// No further change.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            JobState::Succeeded | JobState::Failed | JobState::Cancelled
        )
    }
}

/// The latest Powell iteration of a running design.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JobProgress {
    /// Powell iteration just completed.
    pub iteration: u32,
    /// Cost J at its end.
    pub cost: f64,
    /// Cost evaluations so far.
    pub cost_evaluations: u64,
}

/// A stored job.
#[derive(Debug, Clone, PartialEq)]
pub struct JobRecord {
    /// Job id.
    pub id: Uuid,
    /// Launch id.
    pub launch: String,
    /// Balloon id (unique per launch).
    pub balloon_id: String,
    /// State.
    pub state: JobState,
    /// The post as received (JSON).
    pub request: String,
    /// The engine case (JSON).
    pub case_json: String,
    /// Provenance (JSON).
    pub provenance: String,
    /// Latest progress.
    pub progress: Option<JobProgress>,
    /// Replica that claimed it last.
    pub replica: Option<String>,
    /// Failure reason.
    pub error: Option<String>,
    /// Version written, when succeeded.
    pub version: Option<i64>,
    /// Times a worker started it.
    pub attempt: i64,
    /// Accepted at (RFC 3339).
    pub created_at: String,
    /// Last started at.
    pub started_at: Option<String>,
    /// Finished at.
    pub finished_at: Option<String>,
}

/// A job to store.
#[derive(Debug, Clone)]
pub struct NewJob {
    /// Job id.
    pub id: Uuid,
    /// Launch id.
    pub launch: String,
    /// Balloon id.
    pub balloon_id: String,
    /// The post (JSON).
    pub request: String,
    /// The case (JSON).
    pub case_json: String,
    /// Provenance (JSON).
    pub provenance: String,
    /// Now (RFC 3339).
    pub created_at: String,
}

/// Outcome of [`Store::create_job`].
#[derive(Debug, Clone)]
pub enum Created {
    /// A new job.
    New(JobRecord),
    /// The (launch, balloon id) already had this job.
    Existing(JobRecord),
}

/// A version to write with a job's success.
#[derive(Debug, Clone)]
pub struct NewVersion {
    /// The prepared environment (JSON).
    pub environment: String,
    /// The design result (JSON).
    pub result: String,
    /// The listing summary (JSON).
    pub summary: String,
    /// The flight table CSV.
    pub csv: String,
    /// SHA-256 of `csv`.
    pub sha256: String,
    /// Final progress.
    pub progress: JobProgress,
    /// Now (RFC 3339).
    pub created_at: String,
}

/// One line of a launch's version listing.
#[derive(Debug, Clone, PartialEq)]
pub struct VersionSummary {
    /// Version number.
    pub version: i64,
    /// Job that wrote it.
    pub job_id: Uuid,
    /// Balloon id.
    pub balloon_id: String,
    /// Summary (JSON).
    pub summary: String,
    /// SHA-256 of the CSV.
    pub sha256: String,
    /// Written at.
    pub created_at: String,
}

/// A version in full.
#[derive(Debug, Clone, PartialEq)]
pub struct VersionRecord {
    /// Launch id.
    pub launch: String,
    /// The listing fields.
    pub head: VersionSummary,
    /// The post (JSON).
    pub request: String,
    /// The prepared environment (JSON).
    pub environment: String,
    /// The design result (JSON).
    pub result: String,
    /// Provenance (JSON).
    pub provenance: String,
    /// The flight table CSV.
    pub csv: String,
}

/// Which version.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VersionSelector {
    /// The highest number.
    Latest,
    /// A number.
    Number(i64),
}

/// How a finish call went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Finish {
    /// The job moved to its final state (the version, for a success).
    Done(Option<i64>),
    /// The job was no longer running on this replica (cancelled meanwhile,
    /// or its lease ran out and another replica holds it): nothing written.
    NotRunning(JobState),
}

/// A Monte Carlo set to store (queued, with its chunks).
#[derive(Debug, Clone)]
pub struct NewMcSet {
    /// Set id.
    pub id: Uuid,
    /// The client's idempotency key, if it gave one.
    pub key: Option<String>,
    /// Mission id.
    pub mission: String,
    /// The engine's `SetSpec` with every default filled in (JSON).
    pub spec: String,
    /// The nominal Powell solution (JSON).
    pub nominal: String,
    /// Number of cases.
    pub cases: u32,
    /// Cases per chunk.
    pub chunk_cases: u32,
    /// Now (RFC 3339).
    pub created_at: String,
}

/// A stored Monte Carlo set.
#[derive(Debug, Clone, PartialEq)]
pub struct McSetRecord {
    /// Set id.
    pub id: Uuid,
    /// The client's idempotency key.
    pub key: Option<String>,
    /// Mission id.
    pub mission: String,
    /// The spec (JSON).
    pub spec: String,
    /// The nominal Powell solution (JSON).
    pub nominal: String,
    /// State: queued (no chunk claimed yet), running, succeeded, failed, cancelled.
    pub state: JobState,
    /// Number of cases.
    pub cases_total: u32,
    /// Cases per chunk.
    pub chunk_cases: u32,
    /// Number of chunks.
    pub chunks_total: u32,
    /// Chunks whose every outcome is stored.
    pub chunks_done: u32,
    /// Outcomes stored.
    pub cases_done: u32,
    /// The replica computing (or that computed) the summary.
    pub finalized_by: Option<String>,
    /// The summary (JSON), once succeeded.
    pub summary: Option<String>,
    /// Why it failed or was cancelled.
    pub error: Option<String>,
    /// Accepted at.
    pub created_at: String,
    /// First chunk claimed at.
    pub started_at: Option<String>,
    /// Finished at.
    pub finished_at: Option<String>,
}

/// Outcome of [`Store::create_mc_set`].
#[derive(Debug, Clone)]
pub enum McCreated {
    /// A new set.
    New(McSetRecord),
    /// The key already had this set.
    Existing(McSetRecord),
}

/// A chunk claimed by this replica: cases `next_case..end_case` are still
/// to run (`first_case..next_case` are stored already).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct McChunk {
    /// Set id.
    pub set_id: Uuid,
    /// Chunk number.
    pub chunk: u32,
    /// First case of the chunk.
    pub first_case: u32,
    /// First case not stored yet.
    pub next_case: u32,
    /// One past the last case.
    pub end_case: u32,
    /// Times a worker claimed it.
    pub attempt: i64,
}

/// Monte Carlo work claimed by this replica.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum McWork {
    /// Run a chunk's remaining cases.
    Chunk(McChunk),
    /// Every chunk of this set is done: compute and store its summary.
    Finalize(Uuid),
}

/// One stored case outcome.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct McCase {
    /// Case index.
    pub index: u32,
    /// The engine's `CaseOutcome` (JSON).
    pub outcome: String,
}

/// What becomes of a chunk with a [`Store::record_mc_cases`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChunkStep {
    /// Keep running it (interim outcomes; the lease is renewed).
    Continue,
    /// Give it back, queued, to resume at `next_case` (a design is waiting,
    /// or the service is shutting down).
    Release,
    /// Every case of it is stored.
    Done,
}

/// How a [`Store::record_mc_cases`] went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recorded {
    /// Written: `inserted` outcomes were new; `last` when this finished the
    /// set's last chunk, and this replica now holds the set's finalization.
    Written {
        /// Outcomes that were not stored before.
        inserted: u32,
        /// The set's last chunk was finished by this call.
        last: bool,
    },
    /// The chunk is no longer running here (its lease ran out and another
    /// replica holds it, or the set is no longer running): nothing written.
    NotHeld,
}

/// An engine-out coefficient fit to store, queued (docs/MODEL.md §9).
#[derive(Debug, Clone)]
pub struct NewFit {
    /// Fit id.
    pub id: Uuid,
    /// Launch id.
    pub launch: String,
    /// The version it fits on.
    pub version: i64,
    /// That version's Chi Table SHA-256.
    pub chi_table_sha256: String,
    /// The request with every default filled in (JSON).
    pub request: String,
    /// Now (RFC 3339).
    pub created_at: String,
}

/// A stored engine-out fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitRecord {
    /// Fit id.
    pub id: Uuid,
    /// Launch id.
    pub launch: String,
    /// The version it fits on.
    pub version: i64,
    /// That version's Chi Table SHA-256.
    pub chi_table_sha256: String,
    /// The request (JSON).
    pub request: String,
    /// State.
    pub state: JobState,
    /// The engine's fit (JSON), once succeeded.
    pub result: Option<String>,
    /// Why it failed or was cancelled.
    pub error: Option<String>,
    /// Times a worker started it.
    pub attempt: i64,
    /// Replica that claimed it last.
    pub replica: Option<String>,
    /// Accepted at.
    pub created_at: String,
    /// Last started at.
    pub started_at: Option<String>,
    /// Finished at.
    pub finished_at: Option<String>,
}

/// Who made an assessment: the service's automatic check of a new
/// balloon, or a client's post.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AssessmentKind {
    /// The launch's selected table flown on a new balloon's environment
    /// when its design was posted (one per balloon job).
    Automatic,
    /// A newly selected table flown on an earlier balloon of the launch
    /// (when it was selected), so every balloon has a verdict on it.
    Selection,
    /// `POST …/chi-tables/{version}/assessments`.
    Posted,
}

impl AssessmentKind {
    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            AssessmentKind::Automatic => "automatic",
            AssessmentKind::Selection => "selection",
            AssessmentKind::Posted => "posted",
        }
    }

    /// From the stored name.
    pub fn parse(s: &str) -> Option<AssessmentKind> {
        [
            AssessmentKind::Automatic,
            AssessmentKind::Selection,
            AssessmentKind::Posted,
        ]
        .into_iter()
        .find(|k| k.as_str() == s)
    }
}

/// An assessment to store: a stored table flown on a balloon's environment,
/// with its load verdict. Never changed once written.
#[derive(Debug, Clone)]
pub struct NewAssessment {
    /// Assessment id.
    pub id: Uuid,
    /// Launch id.
    pub launch: String,
    /// The version flown (it must exist).
    pub version: i64,
    /// Its Chi Table SHA-256.
    pub chi_table_sha256: String,
    /// The balloon whose environment it was flown on.
    pub balloon_id: String,
    /// Automatic check: the balloon's design job (one check per job).
    pub job_id: Option<Uuid>,
    /// Automatic or posted.
    pub kind: AssessmentKind,
    /// `GO`, `NO-GO`, or `none` (the mission has no limits configured any more).
    pub verdict: String,
    /// The assessment as the API shows it (JSON).
    pub body: String,
    /// Now (RFC 3339).
    pub created_at: String,
    /// What its plot draws of the flights (`plot::AssessmentFigure`,
    /// JSON), written with it in one transaction; `None`: no plot (the
    /// table could not be flown). Kept apart and read only by
    /// [`Store::get_assessment_figure`]: a record read back by
    /// `get_assessment` or `list_assessments` has `None` here.
    pub figure: Option<String>,
}

/// A stored assessment (the fields of [`NewAssessment`], without its
/// figure).
pub type AssessmentRecord = NewAssessment;

/// A statistical load check to store (docs/MODEL.md §10): a version's
/// table flown on N wind changes from a balloon's measured wind, with the
/// spec it was drawn from. One per (launch, version, balloon); never
/// changed once written.
#[derive(Debug, Clone, PartialEq)]
pub struct NewProtection {
    /// Check id.
    pub id: Uuid,
    /// Launch id.
    pub launch: String,
    /// The version flown (it must exist).
    pub version: i64,
    /// Its Chi Table SHA-256.
    pub chi_table_sha256: String,
    /// The balloon whose measured wind the changes are drawn from.
    pub balloon_id: String,
    /// That balloon's design job (its case is the balloon's).
    pub job_id: Uuid,
    /// The seed of the draws (also in `spec`).
    pub seed: u64,
    /// The engine's `ProtectionSpec` (JSON).
    pub spec: String,
    /// `GO` or `NO-GO`.
    pub verdict: String,
    /// The engine's `ProtectionResult` (JSON).
    pub result: String,
    /// Now (RFC 3339).
    pub created_at: String,
}

/// A stored statistical check (the fields of [`NewProtection`]).
pub type ProtectionRecord = NewProtection;

/// A selection to append to a launch's audit log.
#[derive(Debug, Clone)]
pub struct NewSelection {
    /// Launch id.
    pub launch: String,
    /// The version selected (it must exist).
    pub version: i64,
    /// Why (free text, may be empty).
    pub note: String,
    /// Who: the token's label.
    pub selected_by: String,
    /// The token's role.
    pub role: String,
    /// Now (RFC 3339).
    pub created_at: String,
    /// The selection was confirmed over a table not GO on the newest
    /// balloon: what it was confirmed over (JSON `{"balloon_id", "failed",
    /// "reason"}`); `None` when the table was GO.
    pub over_no_go: Option<String>,
}

/// One entry of a launch's selection log: the table that will fly from
/// `created_at` on, until the next entry.
#[derive(Debug, Clone, PartialEq)]
pub struct SelectionRecord {
    /// Launch id.
    pub launch: String,
    /// 1, 2, 3, … per launch, in the order selections were made.
    pub seq: i64,
    /// The version selected.
    pub version: i64,
    /// Its Chi Table SHA-256 (copied from the version when selected).
    pub chi_table_sha256: String,
    /// Why.
    pub note: String,
    /// Who.
    pub selected_by: String,
    /// Their role.
    pub role: String,
    /// When.
    pub created_at: String,
    /// Confirmed over a table not GO on the newest balloon: what over
    /// (JSON, see [`NewSelection::over_no_go`]).
    pub over_no_go: Option<String>,
    /// The previous entry's `entry_sha256` ([`chain::GENESIS`] for seq 1).
    pub prev_sha256: String,
    /// SHA-256 of this entry's canonical bytes ([`chain::canonical_bytes`]),
    /// which cover `prev_sha256`: the log is a hash chain.
    pub entry_sha256: String,
}

/// A browser session to store.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NewSession {
    /// SHA-256 (hex) of the cookie value: the value itself is never stored.
    pub id_sha256: String,
    /// SHA-256 (hex) of the token that opened it.
    pub token_sha256: String,
    /// Now (RFC 3339).
    pub created_at: String,
    /// When it ends (RFC 3339, the same width as `created_at`).
    pub expires_at: String,
}

/// A stored browser session.
pub type SessionRecord = NewSession;

/// Store errors: a [`StoreUnavailable`] in the chain is a fault of the
/// store (503 + Retry-After); anything else is a bug (500).
pub type StoreResult<T> = Result<T, anyhow::Error>;

/// The store cannot do what was asked now, for a reason outside the
/// request: its files cannot be written, its server is gone or its schema
/// is missing. Answered 503 + Retry-After naming the backend.
#[derive(Debug, Clone, thiserror::Error)]
#[error("the {} store is unavailable: {reason}", backend.as_str())]
pub struct StoreUnavailable {
    /// Which backend.
    pub backend: Backend,
    /// What the driver said, shortened (for the client and the log).
    pub reason: String,
    /// The schema is missing or behind (migrations should run again).
    pub schema: bool,
}

/// SQLite primary result codes that are faults of the file or the
/// machine, not of the statement: BUSY, LOCKED, NOMEM, READONLY,
/// INTERRUPT, IOERR, CORRUPT, FULL, CANTOPEN, PROTOCOL, NOTADB.
const SQLITE_FAULTS: &[i64] = &[5, 6, 7, 8, 9, 10, 11, 13, 14, 15, 26];

/// PostgreSQL SQLSTATE classes that are faults of the server or the link:
/// 08 connection, 53 resources, 57 operator intervention (shutdown, the
/// database dropped), 58 system (I/O), XX internal; and single states:
/// 3D000 the database does not exist, 25006 read-only transaction, 40001
/// and 40P01 (serialization, deadlock: retry).
const PG_FAULT_CLASSES: &[&str] = &["08", "53", "57", "58", "XX"];
const PG_FAULT_STATES: &[&str] = &["3D000", "25006", "40001", "40P01"];

/// Whether a driver error is a store fault, and why; `None` for a bug
/// (a statement the schema refuses, a row that does not decode).
pub fn classify(backend: Backend, e: &sqlx::Error) -> Option<StoreUnavailable> {
    let fault = |reason: String, schema: bool| {
        let mut reason = reason;
        if reason.len() > 200 {
            let mut cut = 200;
            while !reason.is_char_boundary(cut) {
                cut -= 1;
            }
            reason.truncate(cut);
        }
        Some(StoreUnavailable {
            backend,
            reason,
            schema,
        })
    };
    match e {
        sqlx::Error::Io(io) => fault(format!("I/O error: {io}"), false),
        sqlx::Error::PoolTimedOut => fault("no connection within the pool timeout".into(), false),
        sqlx::Error::PoolClosed => fault("the connection pool is closed".into(), false),
        sqlx::Error::WorkerCrashed => fault("the database worker stopped".into(), false),
        sqlx::Error::Tls(t) => fault(format!("TLS: {t}"), false),
        sqlx::Error::Protocol(p) => fault(format!("protocol: {p}"), false),
        // A connection a failed commit left counting a transaction.
        sqlx::Error::InvalidSavePointStatement | sqlx::Error::BeginFailed => fault(
            "a connection was left inside a failed transaction".into(),
            false,
        ),
        sqlx::Error::Database(db) => {
            let code = db.code().map(|c| c.to_string()).unwrap_or_default();
            let message = db.message();
            match backend {
                Backend::Sqlite => {
                    let primary = code.parse::<i64>().map(|c| c & 0xff).unwrap_or(-1);
                    if SQLITE_FAULTS.contains(&primary) {
                        fault(format!("{message} (code {code})"), false)
                    } else if message.contains("no such table") {
                        // The file was replaced by one without the schema.
                        fault(message.to_string(), true)
                    } else {
                        None
                    }
                }
                Backend::Postgres => {
                    if code == "42P01" {
                        // undefined_table: the database came back empty.
                        fault(format!("{message} ({code})"), true)
                    } else if PG_FAULT_STATES.contains(&code.as_str())
                        || PG_FAULT_CLASSES.iter().any(|c| code.starts_with(c))
                    {
                        fault(format!("{message} ({code})"), false)
                    } else {
                        None
                    }
                }
            }
        }
        sqlx::Error::Migrate(m) => match &**m {
            sqlx::migrate::MigrateError::Execute(inner) => classify(backend, inner),
            _ => None,
        },
        _ => None,
    }
}

/// The [`StoreUnavailable`] in an error's chain: one raised already, or a
/// driver error that is a fault.
pub fn fault_of(backend: Backend, e: &anyhow::Error) -> Option<StoreUnavailable> {
    for cause in e.chain() {
        if let Some(u) = cause.downcast_ref::<StoreUnavailable>() {
            return Some(u.clone());
        }
        if let Some(s) = cause.downcast_ref::<sqlx::Error>() {
            return classify(backend, s);
        }
    }
    None
}

/// Size and row counts of the store (`/metrics`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StoreStats {
    /// Bytes the database takes (SQLite: pages in use and free, plus the
    /// WAL file; PostgreSQL: `pg_database_size`).
    pub size_bytes: i64,
    /// Rows per table.
    pub rows: Vec<(&'static str, i64)>,
    /// The most designs queued for one launch (the queue cap,
    /// `max_queued_per_launch`, is per launch).
    pub deepest_launch_queue: i64,
}

/// The tables counted in [`StoreStats`].
pub const COUNTED_TABLES: &[&str] = &[
    "jobs",
    "versions",
    "mc_sets",
    "mc_chunks",
    "mc_cases",
    "engine_out_fits",
    "assessments",
    "selections",
    "protections",
    "sessions",
];

/// Jobs and versions. Every method is one atomic step.
#[async_trait]
pub trait Store: Send + Sync + 'static {
    /// The backend answers.
    async fn ping(&self) -> StoreResult<()>;

    /// Close the connections (on shutdown).
    async fn close(&self);

    /// Which backend this is.
    fn backend(&self) -> Backend;

    /// The replica this store claims for.
    fn replica(&self) -> &str;

    /// Other processes may write to the same database (PostgreSQL): workers
    /// then also claim from the store, and in-memory state of this process
    /// (such as the latest version number) is not exact.
    fn shared(&self) -> bool;

    /// Store a queued job, or return the job that (launch, balloon id) already has.
    async fn create_job(&self, job: NewJob) -> StoreResult<Created> {
        self.create_job_capped(job, i64::MAX)
            .await?
            .ok_or_else(|| anyhow::anyhow!("an uncapped insert was refused"))
    }

    /// [`Store::create_job`] in one statement, refused (`None`, nothing
    /// stored) when the launch has `max_queued` jobs queued already.
    async fn create_job_capped(&self, job: NewJob, max_queued: i64)
        -> StoreResult<Option<Created>>;

    /// Upsert this replica's row of the readiness probe table: the store
    /// takes a write.
    async fn probe_write(&self, now: &str) -> StoreResult<()>;

    /// The highest migration applied (`None`: none, an empty database).
    async fn schema_version(&self) -> StoreResult<Option<i64>>;

    /// The migration version this binary expects.
    fn schema_expected(&self) -> i64;

    /// After a fault: close the idle connections (a stuck one is replaced
    /// by a fresh one) and run the migrations not applied (a database that
    /// came back empty gets its schema again).
    async fn repair(&self) -> StoreResult<()>;

    /// Size and row counts.
    async fn stats(&self) -> StoreResult<StoreStats>;

    /// Drop the request and case of failed and cancelled jobs finished
    /// before `finished_before` (versions keep theirs); how many.
    async fn prune_requests(&self, finished_before: &str, now: &str) -> StoreResult<u64>;

    /// A job by id.
    async fn get_job(&self, id: Uuid) -> StoreResult<Option<JobRecord>>;

    /// A job by (launch, balloon id).
    async fn find_job(&self, launch: &str, balloon_id: &str) -> StoreResult<Option<JobRecord>>;

    /// queued -> running on this replica with a fresh lease, attempt + 1.
    /// `None` when the job is not queued.
    async fn claim_job(&self, id: Uuid, now: &str) -> StoreResult<Option<JobRecord>>;

    /// Claim the oldest job that is queued, or running under a lease that
    /// has run out (its replica died), skipping jobs other claims hold at
    /// this moment. `None` when there is none.
    async fn claim_next(&self, now: &str) -> StoreResult<Option<JobRecord>>;

    /// Extend this replica's lease on a running job; `false` when the job
    /// is no longer running here (cancelled, or taken over).
    async fn renew_lease(&self, id: Uuid) -> StoreResult<bool>;

    /// The highest version number of a launch.
    async fn latest_version(&self, launch: &str) -> StoreResult<Option<i64>>;

    /// Record the latest iteration of a running job.
    async fn set_progress(&self, id: Uuid, progress: JobProgress, now: &str) -> StoreResult<()>;

    /// running -> succeeded, writing the launch's next version in the same
    /// transaction. A job that already wrote its version keeps it.
    async fn succeed_job(&self, id: Uuid, version: NewVersion) -> StoreResult<Finish>;

    /// running -> failed.
    async fn fail_job(&self, id: Uuid, error: &str, now: &str) -> StoreResult<Finish>;

    /// queued or running -> cancelled. Returns the state before, or `None`
    /// if the job does not exist.
    async fn cancel_job(&self, id: Uuid, now: &str) -> StoreResult<Option<JobState>>;

    /// running here -> queued (a shutdown interrupted it; the next start, or
    /// another replica, runs it).
    async fn requeue_job(&self, id: Uuid, now: &str) -> StoreResult<()>;

    /// Jobs left unfinished, oldest first, all set back to queued: every
    /// running job on SQLite (one process per file, so a running job at
    /// start was left by a previous process); on PostgreSQL only running
    /// jobs whose lease ran out or that this replica id held (a live
    /// replica's jobs are left alone).
    async fn recover_jobs(&self, now: &str) -> StoreResult<Vec<JobRecord>>;

    /// Job counts per state.
    async fn job_counts(&self) -> StoreResult<Vec<(JobState, i64)>>;

    /// A launch's jobs, newest first.
    async fn list_jobs(&self, launch: &str) -> StoreResult<Vec<JobRecord>>;

    /// The launch has any job or version.
    async fn launch_exists(&self, launch: &str) -> StoreResult<bool>;

    /// Every launch with a job, in name order (the operations page).
    async fn list_launches(&self) -> StoreResult<Vec<String>>;

    /// A launch's versions, newest first.
    async fn list_versions(&self, launch: &str) -> StoreResult<Vec<VersionSummary>>;

    /// One version.
    async fn get_version(
        &self,
        launch: &str,
        which: VersionSelector,
    ) -> StoreResult<Option<VersionRecord>>;

    // Monte Carlo sets. A set's chunks are claimed, leased, renewed and
    // fenced like jobs: only the replica holding a chunk writes its
    // outcomes, and a chunk whose lease ran out goes to whoever claims next.

    /// Store a queued set and its chunks (`ceil(cases / chunk_cases)`) in
    /// one transaction, or return the set its key already has.
    async fn create_mc_set(&self, set: NewMcSet) -> StoreResult<McCreated>;

    /// [`Store::create_mc_set`], or `None` (nothing stored) when
    /// `max_queued` sets are queued already (a set posted again with its
    /// key is returned whatever the count).
    async fn create_mc_set_capped(
        &self,
        set: NewMcSet,
        max_queued: i64,
    ) -> StoreResult<Option<McCreated>>;

    /// A set by id.
    async fn get_mc_set(&self, id: Uuid) -> StoreResult<Option<McSetRecord>>;

    /// A set by its client key.
    async fn find_mc_set(&self, key: &str) -> StoreResult<Option<McSetRecord>>;

    /// Claim the next Monte Carlo work, oldest set first: a finalization
    /// due (every chunk done, no live finalizer), else a chunk of a queued
    /// or running set that is queued or whose lease ran out (the set goes
    /// to running). Rows other claims hold at this moment are skipped.
    async fn claim_mc_work(&self, now: &str) -> StoreResult<Option<McWork>>;

    /// Extend this replica's lease on a chunk; `false` when the chunk is no
    /// longer running here or its set is no longer running (cancelled).
    async fn renew_mc_chunk(&self, set: Uuid, chunk: u32) -> StoreResult<bool>;

    /// In one transaction, fenced on this replica holding the chunk of a
    /// running set: store `cases` (a case stored before is left as it is),
    /// move the chunk's `next_case` and apply `step`. The call that marks
    /// the set's last chunk done also takes the set's finalization.
    async fn record_mc_cases(
        &self,
        set: Uuid,
        chunk: u32,
        cases: &[McCase],
        next_case: u32,
        step: ChunkStep,
        now: &str,
    ) -> StoreResult<Recorded>;

    /// Extend this replica's claim on a set's finalization.
    async fn renew_mc_finalize(&self, set: Uuid) -> StoreResult<bool>;

    /// running -> succeeded with the summary, only from the replica holding
    /// the finalization of a set whose every chunk is done (so exactly once).
    async fn complete_mc_set(&self, set: Uuid, summary: &str, now: &str) -> StoreResult<Finish>;

    /// queued or running -> failed.
    async fn fail_mc_set(&self, set: Uuid, error: &str, now: &str) -> StoreResult<Finish>;

    /// queued or running -> cancelled: no further chunk is claimed, renewed
    /// or recorded. The state before, or `None` for an unknown set.
    async fn cancel_mc_set(&self, set: Uuid, now: &str) -> StoreResult<Option<JobState>>;

    /// Up to `limit` stored outcomes of a set from case `from`, in index order.
    async fn list_mc_cases(&self, set: Uuid, from: u32, limit: u32) -> StoreResult<Vec<McCase>>;

    /// Set counts per state.
    async fn mc_set_counts(&self) -> StoreResult<Vec<(JobState, i64)>>;

    /// At start: chunks and finalizations left running, set back to queued
    /// (every one on SQLite; on PostgreSQL those this replica id held, the
    /// others being claimable once their leases run out). How many.
    async fn recover_mc(&self, now: &str) -> StoreResult<u64>;

    // Engine-out fits (docs/MODEL.md §9): claimed, leased, renewed and fenced like
    // jobs; a finished fit is never changed.

    /// Store a queued fit (its version must exist).
    async fn create_fit(&self, fit: NewFit) -> StoreResult<FitRecord>;

    /// [`Store::create_fit`], or `None` (nothing stored) when the fit's
    /// launch has `max_queued` fits queued already.
    async fn create_fit_capped(
        &self,
        fit: NewFit,
        max_queued: i64,
    ) -> StoreResult<Option<FitRecord>>;

    /// queued or running -> cancelled (a running fit's worker writes
    /// nothing more: its lease renewal and its outcome are fenced on
    /// running). The state before, or `None` for an unknown fit.
    async fn cancel_fit(&self, id: Uuid, now: &str) -> StoreResult<Option<JobState>>;

    /// A fit by id.
    async fn get_fit(&self, id: Uuid) -> StoreResult<Option<FitRecord>>;

    /// Claim the oldest fit that is queued, or running under a lease that
    /// has run out, skipping fits other claims hold at this moment:
    /// running on this replica with a fresh lease, attempt + 1.
    async fn claim_fit(&self, now: &str) -> StoreResult<Option<FitRecord>>;

    /// Extend this replica's lease on a running fit; `false` when it is no
    /// longer running here.
    async fn renew_fit(&self, id: Uuid) -> StoreResult<bool>;

    /// running here -> succeeded with the fit's result (JSON).
    async fn complete_fit(&self, id: Uuid, result: &str, now: &str) -> StoreResult<Finish>;

    /// queued, or running here -> failed.
    async fn fail_fit(&self, id: Uuid, error: &str, now: &str) -> StoreResult<Finish>;

    /// running here -> queued (a shutdown interrupted it).
    async fn release_fit(&self, id: Uuid, now: &str) -> StoreResult<()>;

    /// At start: fits left running set back to queued (every one on
    /// SQLite; on PostgreSQL those this replica id held). How many.
    async fn recover_fits(&self, now: &str) -> StoreResult<u64>;

    // Assessments and selections (the launch-day board): both written
    // once, never changed or deleted.

    /// Store an assessment, or return the one stored before with the same
    /// id or (for an automatic check) the same job: one check per balloon.
    async fn store_assessment(&self, a: NewAssessment) -> StoreResult<AssessmentRecord>;

    /// One assessment of a launch.
    async fn get_assessment(&self, launch: &str, id: Uuid)
        -> StoreResult<Option<AssessmentRecord>>;

    /// A launch's assessments, oldest first.
    async fn list_assessments(&self, launch: &str) -> StoreResult<Vec<AssessmentRecord>>;

    /// The figure stored with one assessment of a launch (its plot's
    /// flights); `None`: no such assessment, or none stored with it.
    async fn get_assessment_figure(&self, launch: &str, id: Uuid) -> StoreResult<Option<String>>;

    /// Append a selection to the launch's log, copying the version's
    /// SHA-256; `None` (nothing stored) when the version does not exist.
    async fn select_version(&self, s: NewSelection) -> StoreResult<Option<SelectionRecord>>;

    /// A launch's selection log, newest first (the first is in force).
    async fn list_selections(&self, launch: &str) -> StoreResult<Vec<SelectionRecord>>;

    /// Store a statistical check, or return the one stored before for the
    /// same (launch, version, balloon): one per table and balloon.
    async fn store_protection(&self, p: NewProtection) -> StoreResult<ProtectionRecord>;

    /// A launch's statistical checks, oldest first.
    async fn list_protections(&self, launch: &str) -> StoreResult<Vec<ProtectionRecord>>;

    /// Store a browser session, in one transaction with the upkeep: the
    /// sessions expired at `s.created_at` are deleted, and while its token
    /// already has `max_per_token` or more live sessions, that token's own
    /// oldest goes (never another token's). How many were deleted.
    async fn create_session(&self, s: NewSession, max_per_token: usize) -> StoreResult<u64>;

    /// The session of a cookie's SHA-256, if stored and not expired at `now`.
    async fn get_session(&self, id_sha256: &str, now: &str) -> StoreResult<Option<SessionRecord>>;

    /// End a session (logout, or its token left the tokens file); whether
    /// it was stored.
    async fn delete_session(&self, id_sha256: &str) -> StoreResult<bool>;

    /// The live sessions at `now` of a token's SHA-256, oldest first.
    async fn list_sessions(&self, token_sha256: &str, now: &str)
        -> StoreResult<Vec<SessionRecord>>;

    /// Write a consistent copy of the whole database to the new file
    /// `path` while the service runs (SQLite: `VACUUM INTO`, one read
    /// transaction). PostgreSQL refuses: its backup is `pg_dump`
    /// ([`PG_DUMP_HINT`]).
    async fn backup_into(&self, path: &str) -> StoreResult<()>;
}

/// What a PostgreSQL store says to a backup request: the line to run.
pub const PG_DUMP_HINT: &str =
    "a PostgreSQL store is backed up with pg_dump: pg_dump --format=custom --no-owner --file BACKUP.dump DATABASE_URL";

#[cfg(test)]
mod fault_tests {
    use super::*;

    /// Faults of the link or the files are a 503; a missing row or a
    /// decode error is a bug; the fault is found under added context.
    #[test]
    fn driver_errors_are_classified() {
        let io = sqlx::Error::Io(std::io::Error::other("EPERM"));
        let f = classify(Backend::Sqlite, &io).expect("I/O is a fault");
        assert_eq!(f.backend, Backend::Sqlite);
        assert!(!f.schema);
        assert!(classify(Backend::Postgres, &sqlx::Error::PoolTimedOut).is_some());
        assert!(classify(Backend::Postgres, &sqlx::Error::PoolClosed).is_some());
        assert!(classify(Backend::Sqlite, &sqlx::Error::RowNotFound).is_none());
        let wrapped = anyhow::Error::new(sqlx::Error::PoolTimedOut).context("claiming a job");
        let u = fault_of(Backend::Postgres, &wrapped).expect("found under the context");
        assert!(
            u.to_string()
                .starts_with("the postgresql store is unavailable"),
            "{u}"
        );
        let bug = anyhow::anyhow!("stored job state \"odd\"");
        assert!(fault_of(Backend::Sqlite, &bug).is_none());
    }
}
