//! The one store: jobs, leases, versions and Monte Carlo sets written once,
//! as SQL that SQLite and PostgreSQL both run, over sqlx's generic database
//! types. What differs between the backends is a [`Dialect`]: a few words of
//! SQL (the lease clock and its columns, how a claim locks the row it takes,
//! how a transaction begins, the version counter, the bulk insert of case
//! outcomes), and how a backend connects and migrates (`sqlite.rs`,
//! `postgres.rs`).
//!
//! Statements are templates. `$1, $2, …` are parameters (both drivers take
//! them; a number used twice is one parameter). Words in braces are the
//! dialect's, filled in by [`SqlStore::sql`]:
//! - `{lease}`, `{finalize_lease}`: the columns saying until when a claim of
//!   a job or chunk, and of a set's finalization, holds;
//! - `{now}`: now on the lease clock; `{lease_until}`: now plus this store's
//!   lease;
//! - `{seq}`: the insertion order of a row;
//! - `{for_update}`: after a `SELECT` in a transaction: the row read stays
//!   as read until commit;
//! - `{skip_locked}`: closing a claim's subselect, whose table is named
//!   `claim`: rows other claims are taking at this moment are skipped;
//! - `{job_columns}`, `{set_columns}`, `{fit_columns}`: the columns
//!   [`job_of`], [`mc_set_of`] and [`fit_of`] read.
//!
//! A statement with `RETURNING` outside a transaction is read with
//! `fetch_all`, never `fetch_optional`: SQLite commits it when the
//! statement runs to its end, and a commit that fails there (a WAL that
//! cannot be written) is reported only to a caller that steps it to the
//! end; `fetch_optional` stops at the first row and would report a write
//! that was rolled back as done.
//!
//! How one finish at a time is made safe:
//! - SQLite runs one writer at a time, and every transaction here begins
//!   `IMMEDIATE` (takes the write lock first), so what it reads stays true
//!   to its commit.
//! - PostgreSQL runs them side by side: a transaction locks the rows it
//!   decides on (`{for_update}`, the `UPDATE`s' own row locks, the counter
//!   row of [`Dialect::NEXT_VERSION`]), and claims skip locked rows.

use std::borrow::Cow;
use std::marker::PhantomData;

use anyhow::Context;
use async_trait::async_trait;
use sqlx::migrate::{Migration, MigrationType, Migrator};
use sqlx::{
    ColumnIndex, Database, Decode, Encode, Executor, IntoArguments, Pool, Row, Transaction, Type,
};
use uuid::Uuid;

use super::chain;
use super::{
    AssessmentKind, AssessmentRecord, Backend, ChunkStep, Created, Finish, FitRecord, JobProgress,
    JobRecord, JobState, McCase, McChunk, McCreated, McSetRecord, McWork, NewAssessment, NewFit,
    NewJob, NewMcSet, NewProtection, NewSelection, NewSession, NewVersion, ProtectionRecord,
    Recorded, SelectionRecord, SessionRecord, Store, StoreOptions, StoreResult, StoreStats,
    VersionRecord, VersionSelector, VersionSummary, COUNTED_TABLES,
};

/// A backend's connection.
pub type Conn<D> = <<D as Dialect>::DB as Database>::Connection;

/// What a backend's SQL says its own way. Everything else is [`SqlStore`]'s.
#[async_trait]
pub trait Dialect: std::fmt::Debug + Send + Sync + 'static {
    /// sqlx's database type.
    type DB: Database<Row: Cells, QueryResult: RowsAffected>;
    /// Which backend this is.
    const BACKEND: Backend;
    /// Other processes may use the database (see [`Store::shared`]).
    const SHARED: bool;
    /// The statement beginning a transaction.
    const BEGIN: &'static str;
    /// `{lease}`: the claim column of jobs and chunks.
    const LEASE: &'static str;
    /// `{finalize_lease}`: the claim column of a set's finalization.
    const FINALIZE_LEASE: &'static str;
    /// `{now}`: now, on the lease clock.
    const NOW: &'static str;
    /// `{seq}`: the insertion order column.
    const SEQ: &'static str;
    /// `{for_update}`.
    const FOR_UPDATE: &'static str;
    /// `{skip_locked}`.
    const SKIP_LOCKED: &'static str;
    /// Take the next version number of launch `$1` in the finishing
    /// transaction: one row, column `version`. Number 1 for a launch
    /// without versions.
    const NEXT_VERSION: &'static str;
    /// The database's size in bytes: one row, column `n`.
    const SIZE_BYTES: &'static str;
    /// A statement that serialises job creation for launch `$1` until the
    /// transaction ends, where other processes may create jobs at the same
    /// time; `None` where one writer at a time is the backend's own rule.
    const LOCK_LAUNCH_QUEUE: Option<&'static str>;
    /// The embedded migrations `(version, description, SQL)`, in order.
    const MIGRATIONS: &'static [(i64, &'static str, &'static str)];
    /// The statement writing a consistent copy of the database to the new
    /// file `$1` while it is in use; `None` where the backend's backup is
    /// a tool of its own (PostgreSQL: `pg_dump`).
    const ONLINE_BACKUP: Option<&'static str>;

    /// `{lease_until}`: now plus `ms` milliseconds, on the lease clock.
    fn lease_until(ms: i64) -> String;

    /// Store the outcomes of set `set`, leaving a case stored before as it
    /// is; how many were new.
    async fn insert_cases(conn: &mut Conn<Self>, set: &str, cases: &[McCase]) -> sqlx::Result<u64>;
}

/// Rows a statement changed (each driver's query result has it).
pub trait RowsAffected {
    /// How many.
    fn rows_affected(&self) -> u64;
}

/// A stored row's columns, read by name on either backend.
pub trait Cells {
    /// A text column.
    fn text(&self, column: &str) -> StoreResult<String>;
    /// A text column that may be NULL.
    fn text_opt(&self, column: &str) -> StoreResult<Option<String>>;
    /// An integer column.
    fn int(&self, column: &str) -> StoreResult<i64>;
    /// An integer column that may be NULL.
    fn int_opt(&self, column: &str) -> StoreResult<Option<i64>>;
}

impl<R: Row> Cells for R
where
    for<'r> String: Decode<'r, R::Database> + Type<R::Database>,
    for<'r> i64: Decode<'r, R::Database> + Type<R::Database>,
    for<'a> &'a str: ColumnIndex<R>,
{
    fn text(&self, column: &str) -> StoreResult<String> {
        Ok(self.try_get(column)?)
    }

    fn text_opt(&self, column: &str) -> StoreResult<Option<String>> {
        Ok(self.try_get(column)?)
    }

    fn int(&self, column: &str) -> StoreResult<i64> {
        Ok(self.try_get(column)?)
    }

    fn int_opt(&self, column: &str) -> StoreResult<Option<i64>> {
        Ok(self.try_get(column)?)
    }
}

/// `{job_columns}`: what [`job_of`] reads.
const JOB_COLUMNS: &str =
    "id, launch, balloon_id, state, request, case_json, provenance, progress, error, \
     version, attempt, created_at, started_at, finished_at, claimed_by";

/// `{set_columns}`: what [`mc_set_of`] reads.
const MC_SET_COLUMNS: &str =
    "id, client_key, mission, spec, nominal, state, cases_total, chunk_cases, chunks_total, \
     chunks_done, cases_done, finalized_by, summary, error, created_at, started_at, finished_at";

/// `{fit_columns}`: what [`fit_of`] reads.
const FIT_COLUMNS: &str =
    "id, launch, version, chi_table_sha256, request, state, result, error, attempt, claimed_by, \
     created_at, started_at, finished_at";

/// What [`assessment_of`] reads.
const ASSESSMENT_COLUMNS: &str =
    "id, launch, version, chi_table_sha256, balloon_id, job_id, kind, verdict, body, created_at";

/// What [`selection_of`] reads.
pub(super) const SELECTION_COLUMNS: &str =
    "launch, seq, version, chi_table_sha256, note, selected_by, role, created_at, over_no_go, \
     prev_sha256, entry_sha256";

/// What [`protection_of`] reads.
const PROTECTION_COLUMNS: &str =
    "id, launch, version, chi_table_sha256, balloon_id, job_id, seed, spec, verdict, result, \
     created_at";

/// How many times a selection is tried when another took its number.
const SELECTION_TRIES: usize = 8;

/// A version's columns: the listing's, then the rest.
const VERSION_SUMMARY_COLUMNS: &str = "version, job_id, balloon_id, summary, sha256, created_at";

fn uuid_of(row: &impl Cells, column: &str, what: &str) -> StoreResult<Uuid> {
    let id = row.text(column)?;
    Uuid::parse_str(&id).with_context(|| format!("stored {what} id {id:?}"))
}

fn state_of(s: &str, what: &str) -> StoreResult<JobState> {
    JobState::parse(s).with_context(|| format!("stored {what} state {s:?}"))
}

/// A counter column (cases, chunks).
fn count(row: &impl Cells, column: &str) -> StoreResult<u32> {
    let v = row.int(column)?;
    u32::try_from(v).with_context(|| format!("stored {column} {v}"))
}

fn job_of(row: &impl Cells) -> StoreResult<JobRecord> {
    Ok(JobRecord {
        id: uuid_of(row, "id", "job")?,
        launch: row.text("launch")?,
        balloon_id: row.text("balloon_id")?,
        state: state_of(&row.text("state")?, "job")?,
        request: row.text("request")?,
        case_json: row.text("case_json")?,
        provenance: row.text("provenance")?,
        progress: match row.text_opt("progress")? {
            Some(p) => Some(serde_json::from_str(&p).context("stored job progress")?),
            None => None,
        },
        replica: row.text_opt("claimed_by")?,
        error: row.text_opt("error")?,
        version: row.int_opt("version")?,
        attempt: row.int("attempt")?,
        created_at: row.text("created_at")?,
        started_at: row.text_opt("started_at")?,
        finished_at: row.text_opt("finished_at")?,
    })
}

fn summary_of(row: &impl Cells) -> StoreResult<VersionSummary> {
    Ok(VersionSummary {
        version: row.int("version")?,
        job_id: uuid_of(row, "job_id", "job")?,
        balloon_id: row.text("balloon_id")?,
        summary: row.text("summary")?,
        sha256: row.text("sha256")?,
        created_at: row.text("created_at")?,
    })
}

fn version_of(row: &impl Cells) -> StoreResult<VersionRecord> {
    Ok(VersionRecord {
        launch: row.text("launch")?,
        head: summary_of(row)?,
        request: row.text("request")?,
        environment: row.text("environment")?,
        result: row.text("result")?,
        provenance: row.text("provenance")?,
        csv: row.text("csv")?,
    })
}

fn mc_set_of(row: &impl Cells) -> StoreResult<McSetRecord> {
    Ok(McSetRecord {
        id: uuid_of(row, "id", "set")?,
        key: row.text_opt("client_key")?,
        mission: row.text("mission")?,
        spec: row.text("spec")?,
        nominal: row.text("nominal")?,
        state: state_of(&row.text("state")?, "set")?,
        cases_total: count(row, "cases_total")?,
        chunk_cases: count(row, "chunk_cases")?,
        chunks_total: count(row, "chunks_total")?,
        chunks_done: count(row, "chunks_done")?,
        cases_done: count(row, "cases_done")?,
        finalized_by: row.text_opt("finalized_by")?,
        summary: row.text_opt("summary")?,
        error: row.text_opt("error")?,
        created_at: row.text("created_at")?,
        started_at: row.text_opt("started_at")?,
        finished_at: row.text_opt("finished_at")?,
    })
}

fn fit_of(row: &impl Cells) -> StoreResult<FitRecord> {
    Ok(FitRecord {
        id: uuid_of(row, "id", "fit")?,
        launch: row.text("launch")?,
        version: row.int("version")?,
        chi_table_sha256: row.text("chi_table_sha256")?,
        request: row.text("request")?,
        state: state_of(&row.text("state")?, "fit")?,
        result: row.text_opt("result")?,
        error: row.text_opt("error")?,
        attempt: row.int("attempt")?,
        replica: row.text_opt("claimed_by")?,
        created_at: row.text("created_at")?,
        started_at: row.text_opt("started_at")?,
        finished_at: row.text_opt("finished_at")?,
    })
}

fn assessment_of(row: &impl Cells) -> StoreResult<AssessmentRecord> {
    let kind = row.text("kind")?;
    Ok(AssessmentRecord {
        id: uuid_of(row, "id", "assessment")?,
        launch: row.text("launch")?,
        version: row.int("version")?,
        chi_table_sha256: row.text("chi_table_sha256")?,
        balloon_id: row.text("balloon_id")?,
        job_id: match row.text_opt("job_id")? {
            Some(j) => Some(Uuid::parse_str(&j).with_context(|| format!("stored job id {j:?}"))?),
            None => None,
        },
        kind: AssessmentKind::parse(&kind)
            .with_context(|| format!("stored assessment kind {kind:?}"))?,
        verdict: row.text("verdict")?,
        body: row.text("body")?,
        created_at: row.text("created_at")?,
        figure: None,
    })
}

pub(super) fn selection_of(row: &impl Cells) -> StoreResult<SelectionRecord> {
    Ok(SelectionRecord {
        launch: row.text("launch")?,
        seq: row.int("seq")?,
        version: row.int("version")?,
        chi_table_sha256: row.text("chi_table_sha256")?,
        note: row.text("note")?,
        selected_by: row.text("selected_by")?,
        role: row.text("role")?,
        created_at: row.text("created_at")?,
        over_no_go: row.text_opt("over_no_go")?,
        // NULL only for an entry from before the chain that the start's
        // fill has not reached (`fill_selection_chain`).
        prev_sha256: row.text_opt("prev_sha256")?.unwrap_or_default(),
        entry_sha256: row.text_opt("entry_sha256")?.unwrap_or_default(),
    })
}

fn session_of(row: &impl Cells) -> StoreResult<SessionRecord> {
    Ok(SessionRecord {
        id_sha256: row.text("id_sha256")?,
        token_sha256: row.text("token_sha256")?,
        created_at: row.text("created_at")?,
        expires_at: row.text("expires_at")?,
    })
}

fn protection_of(row: &impl Cells) -> StoreResult<ProtectionRecord> {
    let seed = row.text("seed")?;
    Ok(ProtectionRecord {
        id: uuid_of(row, "id", "statistical check")?,
        launch: row.text("launch")?,
        version: row.int("version")?,
        chi_table_sha256: row.text("chi_table_sha256")?,
        balloon_id: row.text("balloon_id")?,
        job_id: uuid_of(row, "job_id", "job")?,
        seed: seed
            .parse()
            .with_context(|| format!("stored seed {seed:?}"))?,
        spec: row.text("spec")?,
        verdict: row.text("verdict")?,
        result: row.text("result")?,
        created_at: row.text("created_at")?,
    })
}

fn mc_chunk_of(row: &impl Cells) -> StoreResult<McChunk> {
    Ok(McChunk {
        set_id: uuid_of(row, "set_id", "set")?,
        chunk: count(row, "chunk")?,
        first_case: count(row, "first_case")?,
        next_case: count(row, "next_case")?,
        end_case: count(row, "end_case")?,
        attempt: row.int("attempt")?,
    })
}

/// Every state with its count from `(state, n)` rows (absent: 0).
fn counts_by_state(rows: &[impl Cells]) -> StoreResult<Vec<(JobState, i64)>> {
    let mut counts: Vec<(JobState, i64)> = JobState::ALL.into_iter().map(|s| (s, 0)).collect();
    for row in rows {
        let state = row.text("state")?;
        let n = row.int("n")?;
        if let Some(c) = counts.iter_mut().find(|(s, _)| s.as_str() == state) {
            c.1 = n;
        }
    }
    Ok(counts)
}

/// Jobs, versions and Monte Carlo sets in an SQL database.
#[derive(Debug)]
pub struct SqlStore<D: Dialect> {
    pub(super) pool: Pool<D::DB>,
    options: StoreOptions,
    /// `{lease_until}` for this store's lease.
    lease_until: String,
    dialect: PhantomData<D>,
}

impl<D: Dialect> SqlStore<D> {
    /// A store on a pool whose migrations have run.
    pub(super) fn new(pool: Pool<D::DB>, options: StoreOptions) -> SqlStore<D> {
        let lease_ms = i64::try_from(options.lease.as_millis()).unwrap_or(i64::MAX);
        SqlStore {
            pool,
            lease_until: D::lease_until(lease_ms),
            options,
            dialect: PhantomData,
        }
    }

    /// A statement template in this backend's words (see the module).
    fn sql(&self, template: &str) -> String {
        let sql = template
            .replace("{job_columns}", JOB_COLUMNS)
            .replace("{set_columns}", MC_SET_COLUMNS)
            .replace("{fit_columns}", FIT_COLUMNS)
            .replace("{lease_until}", &self.lease_until)
            .replace("{lease}", D::LEASE)
            .replace("{finalize_lease}", D::FINALIZE_LEASE)
            .replace("{now}", D::NOW)
            .replace("{seq}", D::SEQ)
            .replace("{for_update}", D::FOR_UPDATE)
            .replace("{skip_locked}", D::SKIP_LOCKED);
        debug_assert!(!sql.contains('{'), "a word the dialect lacks: {sql}");
        sql
    }

    /// Begin a transaction (on SQLite holding the write lock from here).
    async fn begin(&self) -> sqlx::Result<Transaction<'static, D::DB>> {
        self.pool.begin_with(D::BEGIN).await
    }
}

/// Steps jobs, sets and fits share (`table`: `jobs`, `mc_sets` or
/// `engine_out_fits`).
impl<D: Dialect> SqlStore<D>
where
    for<'c> &'c mut Conn<D>: Executor<'c, Database = D::DB>,
    for<'q> <D::DB as Database>::Arguments<'q>: IntoArguments<'q, D::DB>,
    for<'q> &'q str: Encode<'q, D::DB> + Type<D::DB>,
{
    /// The state of job or set `id`.
    async fn state(&self, table: &str, id: &str) -> StoreResult<Option<JobState>> {
        let sql = format!("SELECT state FROM {table} WHERE id = $1");
        let row = sqlx::query(&sql)
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        match row {
            Some(row) => Ok(Some(state_of(&row.text("state")?, table)?)),
            None => Ok(None),
        }
    }

    /// How a finish of `id` that changed `changed` rows went: done, or
    /// refused in the state the row is in (`unknown`: the error for no row).
    async fn finished(
        &self,
        changed: u64,
        table: &str,
        id: &str,
        unknown: &'static str,
    ) -> StoreResult<Finish> {
        if changed == 1 {
            return Ok(Finish::Done(None));
        }
        let state = self.state(table, id).await?.context(unknown)?;
        Ok(Finish::NotRunning(state))
    }

    /// Extend this replica's lease (`{lease}`) on running row `id` of
    /// `table` (`jobs` or `engine_out_fits`); `false` when it is no longer
    /// running here.
    async fn renew(&self, table: &str, id: &str) -> StoreResult<bool> {
        let sql = self.sql(&format!(
            "UPDATE {table} SET {{lease}} = {{lease_until}} \
             WHERE id = $1 AND state = 'running' AND claimed_by = $2"
        ));
        let n = sqlx::query(&sql)
            .bind(id)
            .bind(self.options.replica.as_str())
            .execute(&self.pool)
            .await?
            .rows_affected();
        Ok(n == 1)
    }

    /// Running here -> queued, the claim cleared (`jobs` or
    /// `engine_out_fits`).
    async fn requeue(&self, table: &str, id: &str, now: &str) -> StoreResult<()> {
        let sql = self.sql(&format!(
            "UPDATE {table} SET state = 'queued', updated_at = $2, claimed_by = NULL, {{lease}} = NULL \
             WHERE id = $1 AND state = 'running' AND claimed_by = $3"
        ));
        sqlx::query(&sql)
            .bind(id)
            .bind(now)
            .bind(self.options.replica.as_str())
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Queued, or running here -> failed with `error` (`jobs` or
    /// `engine_out_fits`; `unknown`: the error for no row).
    async fn fail(
        &self,
        table: &str,
        id: &str,
        error: &str,
        now: &str,
        unknown: &'static str,
    ) -> StoreResult<Finish> {
        let sql = self.sql(&format!(
            "UPDATE {table} SET state = 'failed', error = $2, finished_at = $3, updated_at = $3, \
                                {{lease}} = NULL \
             WHERE id = $1 AND (state = 'queued' OR (state = 'running' AND claimed_by = $4))"
        ));
        let n = sqlx::query(&sql)
            .bind(id)
            .bind(error)
            .bind(now)
            .bind(self.options.replica.as_str())
            .execute(&self.pool)
            .await?
            .rows_affected();
        self.finished(n, table, id, unknown).await
    }

    /// Queued or running -> cancelled, clearing the claim column `lease`
    /// (a template word); the state before, `None` for no such row.
    async fn cancel(
        &self,
        table: &str,
        lease: &str,
        id: &str,
        now: &str,
    ) -> StoreResult<Option<JobState>> {
        let mut tx = self.begin().await?;
        let sql = self.sql(&format!(
            "SELECT state FROM {table} WHERE id = $1{{for_update}}"
        ));
        let row = sqlx::query(&sql).bind(id).fetch_optional(&mut *tx).await?;
        let Some(row) = row else {
            tx.rollback().await?;
            return Ok(None);
        };
        let state = state_of(&row.text("state")?, table)?;
        if !state.is_terminal() {
            let sql = self.sql(&format!(
                "UPDATE {table} SET state = 'cancelled', error = 'cancelled by a client', \
                                    finished_at = $2, updated_at = $2, {lease} = NULL \
                 WHERE id = $1"
            ));
            sqlx::query(&sql)
                .bind(id)
                .bind(now)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok(Some(state))
    }
}

#[async_trait]
impl<D: Dialect> Store for SqlStore<D>
where
    // What the statements ask of sqlx: both drivers give it.
    for<'c> &'c mut Conn<D>: Executor<'c, Database = D::DB>,
    for<'q> <D::DB as Database>::Arguments<'q>: IntoArguments<'q, D::DB>,
    for<'q> &'q str: Encode<'q, D::DB> + Type<D::DB>,
    for<'q> String: Encode<'q, D::DB> + Type<D::DB>,
    for<'q> Option<String>: Encode<'q, D::DB> + Type<D::DB>,
    for<'q> i64: Encode<'q, D::DB> + Type<D::DB>,
    Conn<D>: sqlx::migrate::Migrate,
{
    async fn ping(&self) -> StoreResult<()> {
        sqlx::query("SELECT 1").execute(&self.pool).await?;
        Ok(())
    }

    async fn close(&self) {
        self.pool.close().await;
    }

    fn backend(&self) -> Backend {
        D::BACKEND
    }

    fn replica(&self) -> &str {
        &self.options.replica
    }

    fn shared(&self) -> bool {
        D::SHARED
    }

    async fn create_job_capped(
        &self,
        job: NewJob,
        max_queued: i64,
    ) -> StoreResult<Option<Created>> {
        // One statement: the job is stored whole, with its cap checked, or
        // not at all (an error after it would leave a job the client was
        // told nothing of). Where replicas share the database, a
        // transaction-scoped lock on the launch comes first, so two posts
        // at the same instant cannot both count the same queue and
        // overshoot the cap; it is released at commit or rollback.
        let insert = self.sql(
            "INSERT INTO jobs (id, launch, balloon_id, state, request, case_json, provenance, attempt, \
                               created_at, updated_at) \
             SELECT $1, $2, $3, 'queued', $4, $5, $6, 0, $7, $7 \
             WHERE (SELECT COUNT(*) FROM jobs q WHERE q.launch = $2 AND q.state = 'queued') < $8 \
             ON CONFLICT (launch, balloon_id) DO NOTHING \
             RETURNING {job_columns}",
        );
        let query = sqlx::query(&insert)
            .bind(job.id.to_string())
            .bind(job.launch.as_str())
            .bind(job.balloon_id.as_str())
            .bind(job.request.as_str())
            .bind(job.case_json.as_str())
            .bind(job.provenance.as_str())
            .bind(job.created_at.as_str())
            .bind(max_queued);
        let rows = match D::LOCK_LAUNCH_QUEUE {
            None => query.fetch_all(&self.pool).await?,
            Some(lock) => {
                let mut tx = self.begin().await?;
                sqlx::query(lock)
                    .bind(job.launch.as_str())
                    .execute(&mut *tx)
                    .await?;
                let rows = query.fetch_all(&mut *tx).await?;
                tx.commit().await?;
                rows
            }
        };
        if let Some(row) = rows.into_iter().next() {
            return Ok(Some(Created::New(job_of(&row)?)));
        }
        Ok(self
            .find_job(&job.launch, &job.balloon_id)
            .await?
            .map(Created::Existing))
    }

    async fn probe_write(&self, now: &str) -> StoreResult<()> {
        sqlx::query(
            "INSERT INTO store_probe (replica, written_at) VALUES ($1, $2) \
             ON CONFLICT (replica) DO UPDATE SET written_at = excluded.written_at",
        )
        .bind(self.replica())
        .bind(now)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    async fn schema_version(&self) -> StoreResult<Option<i64>> {
        let row = sqlx::query(
            "SELECT MAX(version) AS version FROM _sqlx_migrations WHERE success = true",
        )
        .fetch_one(&self.pool)
        .await;
        match row {
            Ok(row) => row.int_opt("version"),
            Err(e) => match super::classify(D::BACKEND, &e) {
                // No migrations table: an empty database.
                Some(f) if f.schema => Ok(None),
                _ => Err(e.into()),
            },
        }
    }

    fn schema_expected(&self) -> i64 {
        D::MIGRATIONS.iter().map(|m| m.0).max().unwrap_or(0)
    }

    async fn repair(&self) -> StoreResult<()> {
        // Idle connections only: one in use is released (and checked by
        // the pool) when its statement ends.
        let mut closed = 0;
        while let Some(conn) = self.pool.try_acquire() {
            let _ = conn.close().await;
            closed += 1;
        }
        migrator(D::MIGRATIONS).run(&self.pool).await?;
        tracing::debug!(
            closed,
            backend = D::BACKEND.as_str(),
            "store repaired: idle connections replaced, migrations current"
        );
        Ok(())
    }

    async fn stats(&self) -> StoreResult<StoreStats> {
        let size_bytes = sqlx::query(D::SIZE_BYTES)
            .fetch_one(&self.pool)
            .await?
            .int("n")?;
        let mut rows = Vec::with_capacity(COUNTED_TABLES.len());
        for table in COUNTED_TABLES {
            let n = sqlx::query(&format!("SELECT COUNT(*) AS n FROM {table}"))
                .fetch_one(&self.pool)
                .await?
                .int("n")?;
            rows.push((*table, n));
        }
        let deepest_launch_queue = sqlx::query(
            "SELECT COALESCE(MAX(n), 0) AS n FROM \
             (SELECT COUNT(*) AS n FROM jobs WHERE state = 'queued' GROUP BY launch) AS q",
        )
        .fetch_one(&self.pool)
        .await?
        .int("n")?;
        Ok(StoreStats {
            size_bytes,
            rows,
            deepest_launch_queue,
        })
    }

    async fn prune_requests(&self, finished_before: &str, now: &str) -> StoreResult<u64> {
        let n = sqlx::query(
            "UPDATE jobs SET request = '{}', case_json = '{}', request_pruned_at = $2 \
             WHERE state IN ('failed', 'cancelled') AND finished_at < $1 \
               AND request_pruned_at IS NULL",
        )
        .bind(finished_before)
        .bind(now)
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n)
    }

    async fn get_job(&self, id: Uuid) -> StoreResult<Option<JobRecord>> {
        let row = sqlx::query(&self.sql("SELECT {job_columns} FROM jobs WHERE id = $1"))
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(job_of).transpose()
    }

    async fn find_job(&self, launch: &str, balloon_id: &str) -> StoreResult<Option<JobRecord>> {
        let row = sqlx::query(
            &self.sql("SELECT {job_columns} FROM jobs WHERE launch = $1 AND balloon_id = $2"),
        )
        .bind(launch)
        .bind(balloon_id)
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(job_of).transpose()
    }

    async fn claim_job(&self, id: Uuid, now: &str) -> StoreResult<Option<JobRecord>> {
        // Two claims of one job take turns on its row; the second finds it
        // running and updates nothing.
        let row = sqlx::query(&self.sql(
            "UPDATE jobs SET state = 'running', attempt = attempt + 1, started_at = $2, updated_at = $2, \
                             claimed_by = $3, {lease} = {lease_until} \
             WHERE id = $1 AND state = 'queued' RETURNING {job_columns}",
        ))
        .bind(id.to_string())
        .bind(now)
        .bind(self.replica())
        .fetch_all(&self.pool)
        .await?
        .into_iter()
        .next();
        row.as_ref().map(job_of).transpose()
    }

    async fn claim_next(&self, now: &str) -> StoreResult<Option<JobRecord>> {
        let row = sqlx::query(&self.sql(
            "UPDATE jobs SET state = 'running', attempt = attempt + 1, started_at = $1, updated_at = $1, \
                             claimed_by = $2, {lease} = {lease_until} \
             WHERE id = (SELECT claim.id FROM jobs claim \
                         WHERE claim.state = 'queued' \
                            OR (claim.state = 'running' AND claim.{lease} < {now}) \
                         ORDER BY claim.created_at, claim.{seq} LIMIT 1{skip_locked}) \
             RETURNING {job_columns}",
        ))
        .bind(now)
        .bind(self.replica())
        .fetch_all(&self.pool)
        .await?
        .into_iter()
        .next();
        row.as_ref().map(job_of).transpose()
    }

    async fn renew_lease(&self, id: Uuid) -> StoreResult<bool> {
        self.renew("jobs", &id.to_string()).await
    }

    async fn latest_version(&self, launch: &str) -> StoreResult<Option<i64>> {
        let row = sqlx::query("SELECT MAX(version) AS version FROM versions WHERE launch = $1")
            .bind(launch)
            .fetch_one(&self.pool)
            .await?;
        row.int_opt("version")
    }

    async fn set_progress(&self, id: Uuid, progress: JobProgress, now: &str) -> StoreResult<()> {
        sqlx::query(
            "UPDATE jobs SET progress = $2, updated_at = $3 \
             WHERE id = $1 AND state = 'running' AND claimed_by = $4",
        )
        .bind(id.to_string())
        .bind(serde_json::to_string(&progress)?)
        .bind(now)
        .bind(self.replica())
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    async fn succeed_job(&self, id: Uuid, v: NewVersion) -> StoreResult<Finish> {
        let id_s = id.to_string();
        let mut tx = self.begin().await?;
        let row = sqlx::query(&self.sql(
            "UPDATE jobs SET state = 'succeeded', progress = $2, error = NULL, finished_at = $3, \
                             updated_at = $3, {lease} = NULL \
             WHERE id = $1 AND state = 'running' AND claimed_by = $4 RETURNING launch",
        ))
        .bind(id_s.as_str())
        .bind(serde_json::to_string(&v.progress)?)
        .bind(v.created_at.as_str())
        .bind(self.replica())
        .fetch_optional(&mut *tx)
        .await?;
        let Some(row) = row else {
            tx.rollback().await?;
            return self
                .finished(0, "jobs", &id_s, "finishing an unknown job")
                .await;
        };
        let launch = row.text("launch")?;
        // A job that wrote its version keeps it (the key `UNIQUE job_id`
        // refuses a second one).
        let kept = sqlx::query("SELECT version FROM versions WHERE job_id = $1")
            .bind(id_s.as_str())
            .fetch_optional(&mut *tx)
            .await?;
        let version = match kept {
            Some(row) => row.int("version")?,
            None => {
                let version = sqlx::query(D::NEXT_VERSION)
                    .bind(launch.as_str())
                    .fetch_one(&mut *tx)
                    .await?
                    .int("version")?;
                sqlx::query(
                    "INSERT INTO versions (launch, version, job_id, balloon_id, request, environment, result, \
                                           summary, provenance, csv, sha256, created_at) \
                     SELECT j.launch, $2, j.id, j.balloon_id, j.request, $3, $4, $5, j.provenance, $6, $7, $8 \
                     FROM jobs j WHERE j.id = $1",
                )
                .bind(id_s.as_str())
                .bind(version)
                .bind(v.environment.as_str())
                .bind(v.result.as_str())
                .bind(v.summary.as_str())
                .bind(v.csv.as_str())
                .bind(v.sha256.as_str())
                .bind(v.created_at.as_str())
                .execute(&mut *tx)
                .await?;
                version
            }
        };
        sqlx::query("UPDATE jobs SET version = $2 WHERE id = $1")
            .bind(id_s.as_str())
            .bind(version)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(Finish::Done(Some(version)))
    }

    async fn fail_job(&self, id: Uuid, error: &str, now: &str) -> StoreResult<Finish> {
        self.fail(
            "jobs",
            &id.to_string(),
            error,
            now,
            "failing an unknown job",
        )
        .await
    }

    async fn cancel_job(&self, id: Uuid, now: &str) -> StoreResult<Option<JobState>> {
        self.cancel("jobs", "{lease}", &id.to_string(), now).await
    }

    async fn requeue_job(&self, id: Uuid, now: &str) -> StoreResult<()> {
        self.requeue("jobs", &id.to_string(), now).await
    }

    async fn recover_jobs(&self, now: &str) -> StoreResult<Vec<JobRecord>> {
        let mut tx = self.begin().await?;
        let requeue =
            "UPDATE jobs SET state = 'queued', updated_at = $1, claimed_by = NULL, {lease} = NULL \
                       WHERE state = 'running'";
        if D::SHARED {
            // Another replica's job whose lease holds is alive: left alone.
            sqlx::query(&self.sql(&format!(
                "{requeue} AND (claimed_by = $2 OR {{lease}} IS NULL OR {{lease}} < {{now}})"
            )))
            .bind(now)
            .bind(self.replica())
            .execute(&mut *tx)
            .await?;
        } else {
            // Only this process uses the file: a running job was left by
            // the one before.
            sqlx::query(&self.sql(requeue))
                .bind(now)
                .execute(&mut *tx)
                .await?;
        }
        let rows = sqlx::query(&self.sql(
            "SELECT {job_columns} FROM jobs WHERE state = 'queued' ORDER BY created_at, {seq}",
        ))
        .fetch_all(&mut *tx)
        .await?;
        tx.commit().await?;
        rows.iter().map(job_of).collect()
    }

    async fn job_counts(&self) -> StoreResult<Vec<(JobState, i64)>> {
        let rows = sqlx::query("SELECT state, COUNT(*) AS n FROM jobs GROUP BY state")
            .fetch_all(&self.pool)
            .await?;
        counts_by_state(&rows)
    }

    async fn list_jobs(&self, launch: &str) -> StoreResult<Vec<JobRecord>> {
        let rows = sqlx::query(&self.sql(
            "SELECT {job_columns} FROM jobs WHERE launch = $1 ORDER BY created_at DESC, {seq} DESC",
        ))
        .bind(launch)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(job_of).collect()
    }

    async fn launch_exists(&self, launch: &str) -> StoreResult<bool> {
        let row = sqlx::query("SELECT 1 AS one FROM jobs WHERE launch = $1 LIMIT 1")
            .bind(launch)
            .fetch_optional(&self.pool)
            .await?;
        Ok(row.is_some())
    }

    async fn list_launches(&self) -> StoreResult<Vec<String>> {
        let rows = sqlx::query("SELECT DISTINCT launch FROM jobs ORDER BY launch")
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(|r| r.text("launch")).collect()
    }

    async fn list_versions(&self, launch: &str) -> StoreResult<Vec<VersionSummary>> {
        let sql = format!(
            "SELECT {VERSION_SUMMARY_COLUMNS} FROM versions WHERE launch = $1 ORDER BY version DESC"
        );
        let rows = sqlx::query(&sql).bind(launch).fetch_all(&self.pool).await?;
        rows.iter().map(summary_of).collect()
    }

    async fn get_version(
        &self,
        launch: &str,
        which: VersionSelector,
    ) -> StoreResult<Option<VersionRecord>> {
        let columns = format!(
            "launch, {VERSION_SUMMARY_COLUMNS}, request, environment, result, provenance, csv"
        );
        let row = match which {
            VersionSelector::Latest => {
                let sql = format!(
                    "SELECT {columns} FROM versions WHERE launch = $1 ORDER BY version DESC LIMIT 1"
                );
                sqlx::query(&sql)
                    .bind(launch)
                    .fetch_optional(&self.pool)
                    .await?
            }
            VersionSelector::Number(n) => {
                let sql =
                    format!("SELECT {columns} FROM versions WHERE launch = $1 AND version = $2");
                sqlx::query(&sql)
                    .bind(launch)
                    .bind(n)
                    .fetch_optional(&self.pool)
                    .await?
            }
        };
        row.as_ref().map(version_of).transpose()
    }

    async fn create_mc_set(&self, set: NewMcSet) -> StoreResult<McCreated> {
        self.create_mc_set_capped(set, i64::MAX)
            .await?
            .context("an uncapped set insert was refused")
    }

    async fn create_mc_set_capped(
        &self,
        set: NewMcSet,
        max_queued: i64,
    ) -> StoreResult<Option<McCreated>> {
        let chunks = set.cases.div_ceil(set.chunk_cases.max(1));
        let mut tx = self.begin().await?;
        if let Some(lock) = D::LOCK_LAUNCH_QUEUE {
            // Replicas sharing the database: one count at a time.
            sqlx::query(lock)
                .bind("montecarlo")
                .execute(&mut *tx)
                .await?;
        }
        let inserted = sqlx::query(
            "INSERT INTO mc_sets (id, client_key, mission, spec, nominal, state, cases_total, chunk_cases, \
                                  chunks_total, created_at, updated_at) \
             SELECT $1, $2, $3, $4, $5, 'queued', $6, $7, $8, $9, $9 \
             WHERE (SELECT COUNT(*) FROM mc_sets q WHERE q.state = 'queued') < $10 \
             ON CONFLICT (client_key) DO NOTHING",
        )
        .bind(set.id.to_string())
        .bind(set.key.clone())
        .bind(set.mission.as_str())
        .bind(set.spec.as_str())
        .bind(set.nominal.as_str())
        .bind(i64::from(set.cases))
        .bind(i64::from(set.chunk_cases))
        .bind(i64::from(chunks))
        .bind(set.created_at.as_str())
        .bind(max_queued)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if inserted == 0 {
            tx.rollback().await?;
            // The key's set, or (no key, or a key not seen) the cap.
            let Some(key) = set.key.as_deref() else {
                return Ok(None);
            };
            return Ok(self.find_mc_set(key).await?.map(McCreated::Existing));
        }
        // Chunk g holds cases g·n .. min((g + 1)·n, cases).
        sqlx::query(
            "WITH RECURSIVE g (n) AS (SELECT CAST(0 AS BIGINT) UNION ALL SELECT n + 1 FROM g WHERE n + 1 < $4) \
             INSERT INTO mc_chunks (set_id, chunk, first_case, next_case, end_case, state) \
             SELECT $1, n, n * $2, n * $2, CASE WHEN (n + 1) * $2 < $3 THEN (n + 1) * $2 ELSE $3 END, 'queued' \
             FROM g",
        )
        .bind(set.id.to_string())
        .bind(i64::from(set.chunk_cases))
        .bind(i64::from(set.cases))
        .bind(i64::from(chunks))
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        let rec = self
            .get_mc_set(set.id)
            .await?
            .context("set vanished after insert")?;
        Ok(Some(McCreated::New(rec)))
    }

    async fn get_mc_set(&self, id: Uuid) -> StoreResult<Option<McSetRecord>> {
        let row = sqlx::query(&self.sql("SELECT {set_columns} FROM mc_sets WHERE id = $1"))
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(mc_set_of).transpose()
    }

    async fn find_mc_set(&self, key: &str) -> StoreResult<Option<McSetRecord>> {
        let row = sqlx::query(&self.sql("SELECT {set_columns} FROM mc_sets WHERE client_key = $1"))
            .bind(key)
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(mc_set_of).transpose()
    }

    async fn claim_mc_work(&self, now: &str) -> StoreResult<Option<McWork>> {
        // A finalization first: it is short and it is what a client waits for.
        let fin = sqlx::query(&self.sql(
            "UPDATE mc_sets SET finalized_by = $1, {finalize_lease} = {lease_until}, updated_at = $2 \
             WHERE id = (SELECT claim.id FROM mc_sets claim \
                         WHERE claim.state = 'running' AND claim.chunks_done = claim.chunks_total \
                           AND (claim.finalized_by IS NULL OR claim.{finalize_lease} IS NULL \
                                OR claim.{finalize_lease} < {now}) \
                         ORDER BY claim.{seq} LIMIT 1{skip_locked}) \
             RETURNING id",
        ))
        .bind(self.replica())
        .bind(now)
        .fetch_all(&self.pool)
        .await?
        .into_iter()
        .next();
        if let Some(row) = fin {
            return Ok(Some(McWork::Finalize(uuid_of(&row, "id", "set")?)));
        }
        let mut tx = self.begin().await?;
        // On PostgreSQL this locks the chunk row only; the set row is
        // touched only while the set is queued, when no finish (which locks
        // the set row first) can hold it, so the two lock orders never meet.
        let row = sqlx::query(&self.sql(
            "UPDATE mc_chunks SET state = 'running', attempt = attempt + 1, claimed_by = $1, \
                                  {lease} = {lease_until} \
             WHERE (set_id, chunk) = \
                   (SELECT claim.set_id, claim.chunk FROM mc_chunks claim JOIN mc_sets s ON s.id = claim.set_id \
                    WHERE s.state IN ('queued', 'running') \
                      AND (claim.state = 'queued' \
                           OR (claim.state = 'running' AND claim.{lease} < {now})) \
                    ORDER BY s.{seq}, claim.chunk LIMIT 1{skip_locked}) \
             RETURNING set_id, chunk, first_case, next_case, end_case, attempt",
        ))
        .bind(self.replica())
        .fetch_optional(&mut *tx)
        .await?;
        let Some(row) = row else {
            tx.rollback().await?;
            return Ok(None);
        };
        let chunk = mc_chunk_of(&row)?;
        sqlx::query(
            "UPDATE mc_sets SET state = 'running', started_at = $2, updated_at = $2 \
             WHERE id = $1 AND state = 'queued'",
        )
        .bind(chunk.set_id.to_string())
        .bind(now)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(Some(McWork::Chunk(chunk)))
    }

    async fn renew_mc_chunk(&self, set: Uuid, chunk: u32) -> StoreResult<bool> {
        let n = sqlx::query(&self.sql(
            "UPDATE mc_chunks SET {lease} = {lease_until} \
             WHERE set_id = $1 AND chunk = $2 AND state = 'running' AND claimed_by = $3 \
               AND EXISTS (SELECT 1 FROM mc_sets s WHERE s.id = $1 AND s.state = 'running')",
        ))
        .bind(set.to_string())
        .bind(i64::from(chunk))
        .bind(self.replica())
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n == 1)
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
        let set_s = set.to_string();
        let mut tx = self.begin().await?;
        // The set row first: finishes of one set's chunks, and its cancel,
        // take turns, so exactly one of them sees the last chunk done.
        let state = sqlx::query(&self.sql("SELECT state FROM mc_sets WHERE id = $1{for_update}"))
            .bind(set_s.as_str())
            .fetch_optional(&mut *tx)
            .await?
            .context("recording cases of an unknown set")?
            .text("state")?;
        if state != JobState::Running.as_str() {
            tx.rollback().await?;
            return Ok(Recorded::NotHeld);
        }
        let set_clause = match step {
            ChunkStep::Continue => "next_case = $3, {lease} = {lease_until}",
            ChunkStep::Release => {
                "next_case = $3, state = 'queued', claimed_by = NULL, {lease} = NULL"
            }
            ChunkStep::Done => "next_case = $3, state = 'done', {lease} = NULL, finished_at = $5",
        };
        let sql = self.sql(&format!(
            "UPDATE mc_chunks SET {set_clause} \
             WHERE set_id = $1 AND chunk = $2 AND state = 'running' AND claimed_by = $4"
        ));
        let mut held = sqlx::query(&sql)
            .bind(set_s.as_str())
            .bind(i64::from(chunk))
            .bind(i64::from(next_case))
            .bind(self.replica());
        if step == ChunkStep::Done {
            held = held.bind(now);
        }
        if held.execute(&mut *tx).await?.rows_affected() == 0 {
            tx.rollback().await?;
            return Ok(Recorded::NotHeld);
        }
        let inserted = D::insert_cases(&mut *tx, &set_s, cases).await?;
        let done = i64::from(step == ChunkStep::Done);
        let row = sqlx::query(&self.sql(
            "UPDATE mc_sets SET cases_done = cases_done + $2, chunks_done = chunks_done + $3, updated_at = $4, \
                                finalized_by = CASE WHEN $3 = 1 AND chunks_done + 1 = chunks_total \
                                                    THEN $5 ELSE finalized_by END, \
                                {finalize_lease} = CASE WHEN $3 = 1 AND chunks_done + 1 = chunks_total \
                                                        THEN {lease_until} ELSE {finalize_lease} END \
             WHERE id = $1 RETURNING chunks_done, chunks_total",
        ))
        .bind(set_s.as_str())
        .bind(inserted as i64)
        .bind(done)
        .bind(now)
        .bind(self.replica())
        .fetch_one(&mut *tx)
        .await?;
        let (chunks_done, chunks_total) = (row.int("chunks_done")?, row.int("chunks_total")?);
        tx.commit().await?;
        Ok(Recorded::Written {
            inserted: inserted as u32,
            last: done == 1 && chunks_done == chunks_total,
        })
    }

    async fn renew_mc_finalize(&self, set: Uuid) -> StoreResult<bool> {
        let n = sqlx::query(&self.sql(
            "UPDATE mc_sets SET {finalize_lease} = {lease_until} \
             WHERE id = $1 AND state = 'running' AND finalized_by = $2",
        ))
        .bind(set.to_string())
        .bind(self.replica())
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n == 1)
    }

    async fn complete_mc_set(&self, set: Uuid, summary: &str, now: &str) -> StoreResult<Finish> {
        let set_s = set.to_string();
        let n = sqlx::query(&self.sql(
            "UPDATE mc_sets SET state = 'succeeded', summary = $2, finished_at = $3, updated_at = $3, \
                                {finalize_lease} = NULL \
             WHERE id = $1 AND state = 'running' AND finalized_by = $4 AND chunks_done = chunks_total",
        ))
        .bind(set_s.as_str())
        .bind(summary)
        .bind(now)
        .bind(self.replica())
        .execute(&self.pool)
        .await?
        .rows_affected();
        self.finished(n, "mc_sets", &set_s, "completing an unknown set")
            .await
    }

    async fn fail_mc_set(&self, set: Uuid, error: &str, now: &str) -> StoreResult<Finish> {
        let set_s = set.to_string();
        let n = sqlx::query(&self.sql(
            "UPDATE mc_sets SET state = 'failed', error = $2, finished_at = $3, updated_at = $3, \
                                {finalize_lease} = NULL \
             WHERE id = $1 AND state IN ('queued', 'running')",
        ))
        .bind(set_s.as_str())
        .bind(error)
        .bind(now)
        .execute(&self.pool)
        .await?
        .rows_affected();
        self.finished(n, "mc_sets", &set_s, "failing an unknown set")
            .await
    }

    async fn cancel_mc_set(&self, set: Uuid, now: &str) -> StoreResult<Option<JobState>> {
        self.cancel("mc_sets", "{finalize_lease}", &set.to_string(), now)
            .await
    }

    async fn list_mc_cases(&self, set: Uuid, from: u32, limit: u32) -> StoreResult<Vec<McCase>> {
        let rows = sqlx::query(
            "SELECT case_index, outcome FROM mc_cases WHERE set_id = $1 AND case_index >= $2 \
             ORDER BY case_index LIMIT $3",
        )
        .bind(set.to_string())
        .bind(i64::from(from))
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|row| {
                Ok(McCase {
                    index: count(row, "case_index")?,
                    outcome: row.text("outcome")?,
                })
            })
            .collect()
    }

    async fn mc_set_counts(&self) -> StoreResult<Vec<(JobState, i64)>> {
        let rows = sqlx::query("SELECT state, COUNT(*) AS n FROM mc_sets GROUP BY state")
            .fetch_all(&self.pool)
            .await?;
        counts_by_state(&rows)
    }

    async fn recover_mc(&self, now: &str) -> StoreResult<u64> {
        let mut tx = self.begin().await?;
        let unfinished = "set_id IN (SELECT id FROM mc_sets WHERE state IN ('queued', 'running'))";
        let requeue = "UPDATE mc_chunks SET state = 'queued', claimed_by = NULL, {lease} = NULL \
                       WHERE state = 'running'";
        let release =
            "UPDATE mc_sets SET finalized_by = NULL, {finalize_lease} = NULL, updated_at = $1 \
                       WHERE state = 'running'";
        let (chunks, sets) = if D::SHARED {
            // Only this replica's: another's are claimable once their leases run out.
            let chunks =
                sqlx::query(&self.sql(&format!("{requeue} AND claimed_by = $1 AND {unfinished}")))
                    .bind(self.replica())
                    .execute(&mut *tx)
                    .await?;
            let sets = sqlx::query(&self.sql(&format!("{release} AND finalized_by = $2")))
                .bind(now)
                .bind(self.replica())
                .execute(&mut *tx)
                .await?;
            (chunks, sets)
        } else {
            // Only this process uses the file: every claim was the last one's.
            let chunks = sqlx::query(&self.sql(&format!("{requeue} AND {unfinished}")))
                .execute(&mut *tx)
                .await?;
            let sets = sqlx::query(&self.sql(&format!("{release} AND finalized_by IS NOT NULL")))
                .bind(now)
                .execute(&mut *tx)
                .await?;
            (chunks, sets)
        };
        tx.commit().await?;
        Ok(chunks.rows_affected() + sets.rows_affected())
    }

    async fn create_fit(&self, fit: NewFit) -> StoreResult<FitRecord> {
        self.create_fit_capped(fit, i64::MAX)
            .await?
            .context("an uncapped fit insert was refused")
    }

    async fn create_fit_capped(
        &self,
        fit: NewFit,
        max_queued: i64,
    ) -> StoreResult<Option<FitRecord>> {
        // One statement, as a design's: stored whole with its cap checked,
        // or not at all; with replicas, the launch's lock first.
        let query = sqlx::query(
            "INSERT INTO engine_out_fits (id, launch, version, chi_table_sha256, request, state, attempt, \
                                          created_at, updated_at) \
             SELECT $1, $2, $3, $4, $5, 'queued', 0, $6, $6 \
             WHERE (SELECT COUNT(*) FROM engine_out_fits q WHERE q.launch = $2 AND q.state = 'queued') < $7",
        )
        .bind(fit.id.to_string())
        .bind(fit.launch.as_str())
        .bind(fit.version)
        .bind(fit.chi_table_sha256.as_str())
        .bind(fit.request.as_str())
        .bind(fit.created_at.as_str())
        .bind(max_queued);
        let inserted = match D::LOCK_LAUNCH_QUEUE {
            None => query.execute(&self.pool).await?.rows_affected(),
            Some(lock) => {
                let mut tx = self.begin().await?;
                sqlx::query(lock)
                    .bind(format!("fits:{}", fit.launch))
                    .execute(&mut *tx)
                    .await?;
                let n = query.execute(&mut *tx).await?.rows_affected();
                tx.commit().await?;
                n
            }
        };
        if inserted == 0 {
            return Ok(None);
        }
        Ok(Some(
            self.get_fit(fit.id)
                .await?
                .context("fit vanished after insert")?,
        ))
    }

    async fn cancel_fit(&self, id: Uuid, now: &str) -> StoreResult<Option<JobState>> {
        self.cancel("engine_out_fits", "{lease}", &id.to_string(), now)
            .await
    }

    async fn get_fit(&self, id: Uuid) -> StoreResult<Option<FitRecord>> {
        let row = sqlx::query(&self.sql("SELECT {fit_columns} FROM engine_out_fits WHERE id = $1"))
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(fit_of).transpose()
    }

    async fn claim_fit(&self, now: &str) -> StoreResult<Option<FitRecord>> {
        let row = sqlx::query(&self.sql(
            "UPDATE engine_out_fits SET state = 'running', attempt = attempt + 1, started_at = $1, \
                                        updated_at = $1, claimed_by = $2, {lease} = {lease_until} \
             WHERE id = (SELECT claim.id FROM engine_out_fits claim \
                         WHERE claim.state = 'queued' \
                            OR (claim.state = 'running' AND claim.{lease} < {now}) \
                         ORDER BY claim.{seq} LIMIT 1{skip_locked}) \
             RETURNING {fit_columns}",
        ))
        .bind(now)
        .bind(self.replica())
        .fetch_all(&self.pool)
        .await?
        .into_iter()
        .next();
        row.as_ref().map(fit_of).transpose()
    }

    async fn renew_fit(&self, id: Uuid) -> StoreResult<bool> {
        self.renew("engine_out_fits", &id.to_string()).await
    }

    async fn complete_fit(&self, id: Uuid, result: &str, now: &str) -> StoreResult<Finish> {
        let id_s = id.to_string();
        let n = sqlx::query(&self.sql(
            "UPDATE engine_out_fits SET state = 'succeeded', result = $2, error = NULL, finished_at = $3, \
                                        updated_at = $3, {lease} = NULL \
             WHERE id = $1 AND state = 'running' AND claimed_by = $4",
        ))
        .bind(id_s.as_str())
        .bind(result)
        .bind(now)
        .bind(self.replica())
        .execute(&self.pool)
        .await?
        .rows_affected();
        self.finished(n, "engine_out_fits", &id_s, "completing an unknown fit")
            .await
    }

    async fn fail_fit(&self, id: Uuid, error: &str, now: &str) -> StoreResult<Finish> {
        self.fail(
            "engine_out_fits",
            &id.to_string(),
            error,
            now,
            "failing an unknown fit",
        )
        .await
    }

    async fn release_fit(&self, id: Uuid, now: &str) -> StoreResult<()> {
        self.requeue("engine_out_fits", &id.to_string(), now).await
    }

    async fn recover_fits(&self, now: &str) -> StoreResult<u64> {
        let requeue =
            "UPDATE engine_out_fits SET state = 'queued', updated_at = $1, claimed_by = NULL, \
                                                  {lease} = NULL \
                       WHERE state = 'running'";
        let done = if D::SHARED {
            // Another replica's fit is claimable once its lease runs out.
            sqlx::query(&self.sql(&format!("{requeue} AND claimed_by = $2")))
                .bind(now)
                .bind(self.replica())
                .execute(&self.pool)
                .await?
        } else {
            // Only this process uses the file: a running fit was left by
            // the one before.
            sqlx::query(&self.sql(requeue))
                .bind(now)
                .execute(&self.pool)
                .await?
        };
        Ok(done.rows_affected())
    }
    async fn store_assessment(&self, a: NewAssessment) -> StoreResult<AssessmentRecord> {
        // One transaction: the row and its figure are written whole or not
        // at all; a second check of the same job (a re-run design, a
        // retried store) keeps the first, and its figure.
        let mut tx = self.begin().await?;
        let inserted = sqlx::query(
            "INSERT INTO assessments (id, launch, version, chi_table_sha256, balloon_id, job_id, kind, \
                                      verdict, body, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10) ON CONFLICT DO NOTHING",
        )
        .bind(a.id.to_string())
        .bind(a.launch.as_str())
        .bind(a.version)
        .bind(a.chi_table_sha256.as_str())
        .bind(a.balloon_id.as_str())
        .bind(a.job_id.map(|j| j.to_string()))
        .bind(a.kind.as_str())
        .bind(a.verdict.as_str())
        .bind(a.body.as_str())
        .bind(a.created_at.as_str())
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if let (1, Some(figure)) = (inserted, a.figure.as_deref()) {
            sqlx::query("INSERT INTO assessment_figures (assessment_id, figure) VALUES ($1, $2)")
                .bind(a.id.to_string())
                .bind(figure)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        let sql =
            format!("SELECT {ASSESSMENT_COLUMNS} FROM assessments WHERE id = $1 OR job_id = $2");
        let row = sqlx::query(&sql)
            .bind(a.id.to_string())
            .bind(a.job_id.map(|j| j.to_string()).unwrap_or_default())
            .fetch_optional(&self.pool)
            .await?
            .context("assessment vanished after insert")?;
        assessment_of(&row)
    }

    async fn get_assessment_figure(&self, launch: &str, id: Uuid) -> StoreResult<Option<String>> {
        let row = sqlx::query(
            "SELECT f.figure FROM assessment_figures f JOIN assessments a ON a.id = f.assessment_id \
             WHERE a.launch = $1 AND a.id = $2",
        )
        .bind(launch)
        .bind(id.to_string())
        .fetch_optional(&self.pool)
        .await?;
        row.map(|r| r.text("figure")).transpose()
    }

    async fn get_assessment(
        &self,
        launch: &str,
        id: Uuid,
    ) -> StoreResult<Option<AssessmentRecord>> {
        let sql =
            format!("SELECT {ASSESSMENT_COLUMNS} FROM assessments WHERE launch = $1 AND id = $2");
        let row = sqlx::query(&sql)
            .bind(launch)
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(assessment_of).transpose()
    }

    async fn list_assessments(&self, launch: &str) -> StoreResult<Vec<AssessmentRecord>> {
        let sql = self.sql(&format!(
            "SELECT {ASSESSMENT_COLUMNS} FROM assessments WHERE launch = $1 \
             ORDER BY created_at, {{seq}}"
        ));
        let rows = sqlx::query(&sql).bind(launch).fetch_all(&self.pool).await?;
        rows.iter().map(assessment_of).collect()
    }

    async fn select_version(&self, s: NewSelection) -> StoreResult<Option<SelectionRecord>> {
        // The entry and its place in the chain in one INSERT: the next
        // number and the previous entry's hash are read first, the entry's
        // own hash computed over them (`chain`), and the row written with
        // both, whole or not at all. Two selections at once may read the
        // same tip: the key refuses the second, which reads the new tip
        // and tries again, so every entry names its true predecessor.
        let Some(table_sha) =
            sqlx::query("SELECT sha256 FROM versions WHERE launch = $1 AND version = $2")
                .bind(s.launch.as_str())
                .bind(s.version)
                .fetch_optional(&self.pool)
                .await?
        else {
            return Ok(None);
        };
        let table_sha = table_sha.text("sha256")?;
        let sql = format!(
            "INSERT INTO selections (launch, seq, version, chi_table_sha256, note, selected_by, role, \
                                     created_at, over_no_go, prev_sha256, entry_sha256) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11) \
             ON CONFLICT (launch, seq) DO NOTHING \
             RETURNING {SELECTION_COLUMNS}"
        );
        for _ in 0..SELECTION_TRIES {
            let (seq, prev) = self.chain_tip(&s.launch).await?;
            let entry = chain::entry_sha256(&chain::EntryFields {
                launch: &s.launch,
                seq,
                version: s.version,
                chi_table_sha256: &table_sha,
                note: &s.note,
                selected_by: &s.selected_by,
                role: &s.role,
                created_at: &s.created_at,
                over_no_go: s.over_no_go.as_deref(),
                prev_sha256: &prev,
            });
            let row = sqlx::query(&sql)
                .bind(s.launch.as_str())
                .bind(seq)
                .bind(s.version)
                .bind(table_sha.as_str())
                .bind(s.note.as_str())
                .bind(s.selected_by.as_str())
                .bind(s.role.as_str())
                .bind(s.created_at.as_str())
                .bind(s.over_no_go.clone())
                .bind(prev.as_str())
                .bind(entry.as_str())
                .fetch_all(&self.pool)
                .await?
                .into_iter()
                .next();
            if let Some(row) = row {
                return Ok(Some(selection_of(&row)?));
            }
        }
        anyhow::bail!(
            "launch {:?}: {SELECTION_TRIES} concurrent selections took the next number first",
            s.launch
        )
    }

    async fn list_selections(&self, launch: &str) -> StoreResult<Vec<SelectionRecord>> {
        let sql = format!(
            "SELECT {SELECTION_COLUMNS} FROM selections WHERE launch = $1 ORDER BY seq DESC"
        );
        let rows = sqlx::query(&sql).bind(launch).fetch_all(&self.pool).await?;
        rows.iter().map(selection_of).collect()
    }

    async fn store_protection(&self, p: NewProtection) -> StoreResult<ProtectionRecord> {
        // One statement: written whole or not at all; a second check of
        // the same (table, balloon) keeps the first.
        sqlx::query(
            "INSERT INTO protections (id, launch, version, chi_table_sha256, balloon_id, job_id, \
                                      seed, spec, verdict, result, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11) ON CONFLICT DO NOTHING",
        )
        .bind(p.id.to_string())
        .bind(p.launch.as_str())
        .bind(p.version)
        .bind(p.chi_table_sha256.as_str())
        .bind(p.balloon_id.as_str())
        .bind(p.job_id.to_string())
        .bind(p.seed.to_string())
        .bind(p.spec.as_str())
        .bind(p.verdict.as_str())
        .bind(p.result.as_str())
        .bind(p.created_at.as_str())
        .execute(&self.pool)
        .await?;
        let sql = format!(
            "SELECT {PROTECTION_COLUMNS} FROM protections \
             WHERE launch = $1 AND version = $2 AND balloon_id = $3"
        );
        let row = sqlx::query(&sql)
            .bind(p.launch.as_str())
            .bind(p.version)
            .bind(p.balloon_id.as_str())
            .fetch_optional(&self.pool)
            .await?
            .context("statistical check vanished after insert")?;
        protection_of(&row)
    }

    async fn list_protections(&self, launch: &str) -> StoreResult<Vec<ProtectionRecord>> {
        let sql = self.sql(&format!(
            "SELECT {PROTECTION_COLUMNS} FROM protections WHERE launch = $1 \
             ORDER BY created_at, {{seq}}"
        ));
        let rows = sqlx::query(&sql).bind(launch).fetch_all(&self.pool).await?;
        rows.iter().map(protection_of).collect()
    }

    async fn create_session(&self, s: NewSession, max_per_token: usize) -> StoreResult<u64> {
        let mut tx = self.begin().await?;
        let mut gone = sqlx::query("DELETE FROM sessions WHERE expires_at <= $1")
            .bind(s.created_at.as_str())
            .execute(&mut *tx)
            .await?
            .rows_affected();
        let own = sqlx::query(
            "SELECT id_sha256 FROM sessions WHERE token_sha256 = $1 \
             ORDER BY created_at, id_sha256",
        )
        .bind(s.token_sha256.as_str())
        .fetch_all(&mut *tx)
        .await?;
        let over = (own.len() + 1).saturating_sub(max_per_token.max(1));
        for row in own.iter().take(over) {
            gone += sqlx::query("DELETE FROM sessions WHERE id_sha256 = $1")
                .bind(row.text("id_sha256")?)
                .execute(&mut *tx)
                .await?
                .rows_affected();
        }
        sqlx::query(
            "INSERT INTO sessions (id_sha256, token_sha256, created_at, expires_at) \
             VALUES ($1, $2, $3, $4)",
        )
        .bind(s.id_sha256.as_str())
        .bind(s.token_sha256.as_str())
        .bind(s.created_at.as_str())
        .bind(s.expires_at.as_str())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(gone)
    }

    async fn get_session(&self, id_sha256: &str, now: &str) -> StoreResult<Option<SessionRecord>> {
        let row = sqlx::query(
            "SELECT id_sha256, token_sha256, created_at, expires_at FROM sessions \
             WHERE id_sha256 = $1 AND expires_at > $2",
        )
        .bind(id_sha256)
        .bind(now)
        .fetch_optional(&self.pool)
        .await?;
        row.map(|r| session_of(&r)).transpose()
    }

    async fn delete_session(&self, id_sha256: &str) -> StoreResult<bool> {
        let n = sqlx::query("DELETE FROM sessions WHERE id_sha256 = $1")
            .bind(id_sha256)
            .execute(&self.pool)
            .await?
            .rows_affected();
        Ok(n > 0)
    }

    async fn list_sessions(
        &self,
        token_sha256: &str,
        now: &str,
    ) -> StoreResult<Vec<SessionRecord>> {
        let rows = sqlx::query(
            "SELECT id_sha256, token_sha256, created_at, expires_at FROM sessions \
             WHERE token_sha256 = $1 AND expires_at > $2 ORDER BY created_at, id_sha256",
        )
        .bind(token_sha256)
        .bind(now)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(session_of).collect()
    }

    async fn backup_into(&self, path: &str) -> StoreResult<()> {
        let Some(statement) = D::ONLINE_BACKUP else {
            anyhow::bail!(super::PG_DUMP_HINT);
        };
        sqlx::query(statement)
            .bind(path)
            .execute(&self.pool)
            .await
            .with_context(|| format!("writing a backup to {path}"))?;
        Ok(())
    }
}

/// The selection log's chain: its tip, and the one-time fill of entries
/// from before the chain (migration `selection chain`).
impl<D: Dialect> SqlStore<D>
where
    for<'c> &'c mut Conn<D>: Executor<'c, Database = D::DB>,
    for<'q> <D::DB as Database>::Arguments<'q>: IntoArguments<'q, D::DB>,
    for<'q> &'q str: Encode<'q, D::DB> + Type<D::DB>,
    for<'q> i64: Encode<'q, D::DB> + Type<D::DB>,
{
    /// The next entry's number in `launch`'s log and its `prev_sha256`
    /// (the newest entry's hash; [`chain::GENESIS`] for an empty log). A
    /// newest entry without a hash (written before the chain) has the
    /// launch's chain filled first.
    async fn chain_tip(&self, launch: &str) -> StoreResult<(i64, String)> {
        for _ in 0..2 {
            let row = sqlx::query(
                "SELECT seq, entry_sha256 FROM selections WHERE launch = $1 \
                 ORDER BY seq DESC LIMIT 1",
            )
            .bind(launch)
            .fetch_optional(&self.pool)
            .await?;
            let Some(row) = row else {
                return Ok((1, chain::GENESIS.to_string()));
            };
            if let Some(h) = row.text_opt("entry_sha256")? {
                return Ok((row.int("seq")? + 1, h));
            }
            self.fill_chain_of(launch).await?;
        }
        anyhow::bail!("launch {launch:?}: the selection log's chain could not be filled")
    }

    /// Give every entry written before the chain its `prev_sha256` and
    /// `entry_sha256`, each launch in seq order; how many entries were
    /// filled. Run at every start (a no-op once done); the migration's
    /// trigger lets only this fill through, once per entry.
    pub async fn fill_selection_chain(&self) -> StoreResult<u64> {
        let rows = sqlx::query(
            "SELECT DISTINCT launch FROM selections WHERE entry_sha256 IS NULL ORDER BY launch",
        )
        .fetch_all(&self.pool)
        .await?;
        let mut filled = 0;
        for row in rows {
            let launch = row.text("launch")?;
            filled += self.fill_chain_of(&launch).await?;
        }
        if filled > 0 {
            tracing::info!(
                entries = filled,
                "selection log: chain filled over the entries written before it"
            );
        }
        Ok(filled)
    }

    /// [`Self::fill_selection_chain`] for one launch.
    async fn fill_chain_of(&self, launch: &str) -> StoreResult<u64> {
        let sql =
            format!("SELECT {SELECTION_COLUMNS} FROM selections WHERE launch = $1 ORDER BY seq");
        let rows = sqlx::query(&sql).bind(launch).fetch_all(&self.pool).await?;
        let mut prev = chain::GENESIS.to_string();
        let mut filled = 0;
        for row in &rows {
            let mut e = selection_of(row)?;
            if !e.entry_sha256.is_empty() {
                prev = e.entry_sha256;
                continue;
            }
            e.prev_sha256 = prev.clone();
            let h = chain::entry_sha256(&chain::EntryFields::of(&e));
            let n = sqlx::query(
                "UPDATE selections SET prev_sha256 = $3, entry_sha256 = $4 \
                 WHERE launch = $1 AND seq = $2 AND entry_sha256 IS NULL",
            )
            .bind(launch)
            .bind(e.seq)
            .bind(prev.as_str())
            .bind(h.as_str())
            .execute(&self.pool)
            .await?
            .rows_affected();
            if n == 1 {
                filled += 1;
                prev = h;
            } else {
                // Another replica filled it meanwhile: go on from what it wrote.
                prev = sqlx::query(
                    "SELECT entry_sha256 FROM selections WHERE launch = $1 AND seq = $2",
                )
                .bind(launch)
                .bind(e.seq)
                .fetch_one(&self.pool)
                .await?
                .text("entry_sha256")?;
            }
        }
        Ok(filled)
    }
}

/// Whether a connection coming back to its pool may be used again: not
/// when it is still inside a transaction once its queued statements have
/// run. That is the state a failed `COMMIT` leaves (SQLite rolls the
/// transaction back itself, sqlx's `ROLLBACK` then fails and its count of
/// open transactions stays at one, so every later `BEGIN IMMEDIATE` is
/// refused); such a connection is closed and the pool opens a fresh one.
pub(super) async fn reusable<C: sqlx::Connection>(conn: &mut C) -> sqlx::Result<bool> {
    // Runs whatever rollback a dropped transaction queued.
    conn.ping().await?;
    let ok = !conn.is_in_transaction();
    if !ok {
        tracing::warn!("a connection left inside a transaction is closed, not reused");
    }
    Ok(ok)
}

/// A migrator running a backend's embedded migrations `(version,
/// description, SQL)`, in order.
pub(super) fn migrator(migrations: &'static [(i64, &'static str, &'static str)]) -> Migrator {
    let migrations: Vec<Migration> = migrations
        .iter()
        .map(|(v, d, sql)| {
            Migration::new(
                *v,
                Cow::Borrowed(*d),
                MigrationType::Simple,
                Cow::Borrowed(*sql),
                false,
            )
        })
        .collect();
    Migrator {
        migrations: Cow::Owned(migrations),
        ..Migrator::DEFAULT
    }
}
