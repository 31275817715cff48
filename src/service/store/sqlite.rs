//! The SQLite backend: one database file in WAL mode, migrations embedded
//! in the binary and run at start.
//!
//! Version numbers are allocated inside the write transaction that marks
//! the job succeeded: the transaction's first statement is a write, so it
//! holds SQLite's single write lock while it reads `max(version)`, and the
//! `(launch, version)` key and `UNIQUE job_id` make a second number for
//! the same launch or a second version for the same job impossible.

use std::borrow::Cow;
use std::str::FromStr;
use std::time::Duration;

use anyhow::Context;
use async_trait::async_trait;
use sqlx::migrate::{Migration, MigrationType, Migrator};
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteRow, SqliteSynchronous,
};
use sqlx::{Row, SqlitePool};
use uuid::Uuid;

use super::{
    Backend, ChunkStep, Created, Finish, JobProgress, JobRecord, JobState, McCase, McChunk,
    McCreated, McSetRecord, McWork, NewJob, NewMcSet, NewVersion, Recorded, Store, StoreOptions,
    StoreResult, VersionRecord, VersionSelector, VersionSummary,
};

/// The embedded migrations, in order.
const MIGRATIONS: &[(i64, &str, &str)] = &[
    (
        1,
        "jobs and versions",
        include_str!("../../../migrations/sqlite/0001_jobs_and_versions.sql"),
    ),
    (
        2,
        "claims",
        include_str!("../../../migrations/sqlite/0002_claims.sql"),
    ),
    (
        3,
        "monte carlo",
        include_str!("../../../migrations/sqlite/0003_montecarlo.sql"),
    ),
];

fn migrator() -> Migrator {
    let migrations: Vec<Migration> = MIGRATIONS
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

/// Jobs and versions in SQLite.
#[derive(Debug, Clone)]
pub struct SqliteStore {
    pool: SqlitePool,
    options: StoreOptions,
}

/// Now, in Unix milliseconds (the lease clock of one machine).
fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

const JOB_COLUMNS: &str =
    "id, launch, balloon_id, state, request, case_json, provenance, progress, error, \
                           version, attempt, created_at, started_at, finished_at, claimed_by";

fn job_of(row: &SqliteRow) -> StoreResult<JobRecord> {
    let id: String = row.try_get("id")?;
    let state: String = row.try_get("state")?;
    let progress: Option<String> = row.try_get("progress")?;
    Ok(JobRecord {
        id: Uuid::parse_str(&id).with_context(|| format!("stored job id {id:?}"))?,
        launch: row.try_get("launch")?,
        balloon_id: row.try_get("balloon_id")?,
        state: JobState::parse(&state).with_context(|| format!("stored job state {state:?}"))?,
        request: row.try_get("request")?,
        case_json: row.try_get("case_json")?,
        provenance: row.try_get("provenance")?,
        progress: match progress {
            Some(p) => Some(serde_json::from_str(&p).context("stored job progress")?),
            None => None,
        },
        error: row.try_get("error")?,
        replica: row.try_get("claimed_by")?,
        version: row.try_get("version")?,
        attempt: row.try_get("attempt")?,
        created_at: row.try_get("created_at")?,
        started_at: row.try_get("started_at")?,
        finished_at: row.try_get("finished_at")?,
    })
}

fn summary_of(row: &SqliteRow) -> StoreResult<VersionSummary> {
    let job_id: String = row.try_get("job_id")?;
    Ok(VersionSummary {
        version: row.try_get("version")?,
        job_id: Uuid::parse_str(&job_id).with_context(|| format!("stored job id {job_id:?}"))?,
        balloon_id: row.try_get("balloon_id")?,
        summary: row.try_get("summary")?,
        sha256: row.try_get("sha256")?,
        created_at: row.try_get("created_at")?,
    })
}

const MC_SET_COLUMNS: &str =
    "id, client_key, mission, spec, nominal, state, cases_total, chunk_cases, chunks_total, \
     chunks_done, cases_done, finalized_by, summary, error, created_at, started_at, finished_at";

fn count(row: &SqliteRow, col: &str) -> StoreResult<u32> {
    let v: i64 = row.try_get(col)?;
    u32::try_from(v).with_context(|| format!("stored {col} {v}"))
}

fn mc_set_of(row: &SqliteRow) -> StoreResult<McSetRecord> {
    let id: String = row.try_get("id")?;
    let state: String = row.try_get("state")?;
    Ok(McSetRecord {
        id: Uuid::parse_str(&id).with_context(|| format!("stored set id {id:?}"))?,
        key: row.try_get("client_key")?,
        mission: row.try_get("mission")?,
        spec: row.try_get("spec")?,
        nominal: row.try_get("nominal")?,
        state: JobState::parse(&state).with_context(|| format!("stored set state {state:?}"))?,
        cases_total: count(row, "cases_total")?,
        chunk_cases: count(row, "chunk_cases")?,
        chunks_total: count(row, "chunks_total")?,
        chunks_done: count(row, "chunks_done")?,
        cases_done: count(row, "cases_done")?,
        finalized_by: row.try_get("finalized_by")?,
        summary: row.try_get("summary")?,
        error: row.try_get("error")?,
        created_at: row.try_get("created_at")?,
        started_at: row.try_get("started_at")?,
        finished_at: row.try_get("finished_at")?,
    })
}

fn mc_chunk_of(row: &SqliteRow) -> StoreResult<McChunk> {
    let id: String = row.try_get("set_id")?;
    Ok(McChunk {
        set_id: Uuid::parse_str(&id).with_context(|| format!("stored set id {id:?}"))?,
        chunk: count(row, "chunk")?,
        first_case: count(row, "first_case")?,
        next_case: count(row, "next_case")?,
        end_case: count(row, "end_case")?,
        attempt: row.try_get("attempt")?,
    })
}

impl SqliteStore {
    /// Open (creating if missing) the database at `url`, in WAL mode, and
    /// run the migrations; claims as replica `local`.
    pub async fn connect(url: &str) -> StoreResult<SqliteStore> {
        SqliteStore::connect_with(url, StoreOptions::default()).await
    }

    /// [`SqliteStore::connect`], claiming as `options` says.
    pub async fn connect_with(url: &str, options: StoreOptions) -> StoreResult<SqliteStore> {
        let memory = url.contains(":memory:") || url.contains("mode=memory");
        let connect = SqliteConnectOptions::from_str(url)
            .with_context(|| format!("database_url {url:?}"))?
            .create_if_missing(true)
            .journal_mode(if memory {
                SqliteJournalMode::Memory
            } else {
                SqliteJournalMode::Wal
            })
            // FULL: a version the service answered 'succeeded' for survives a power cut.
            .synchronous(SqliteSynchronous::Full)
            .foreign_keys(true)
            .busy_timeout(Duration::from_secs(10));
        let pool = SqlitePoolOptions::new()
            // An in-memory database exists once per connection.
            .max_connections(if memory { 1 } else { 8 })
            .acquire_timeout(Duration::from_secs(10))
            .connect_with(connect)
            .await
            .with_context(|| format!("opening the database {url:?}"))?;
        migrator()
            .run(&pool)
            .await
            .with_context(|| format!("running the migrations on {url:?}"))?;
        Ok(SqliteStore { pool, options })
    }

    async fn mc_state_of(&self, id: &str) -> StoreResult<Option<JobState>> {
        let state: Option<String> = sqlx::query_scalar("SELECT state FROM mc_sets WHERE id = ?1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        Ok(state.and_then(|s| JobState::parse(&s)))
    }

    fn lease_until_ms(&self) -> i64 {
        now_ms().saturating_add(self.options.lease.as_millis() as i64)
    }
}

#[async_trait]
impl Store for SqliteStore {
    async fn ping(&self) -> StoreResult<()> {
        sqlx::query("SELECT 1").execute(&self.pool).await?;
        Ok(())
    }

    fn backend(&self) -> Backend {
        Backend::Sqlite
    }

    fn replica(&self) -> &str {
        &self.options.replica
    }

    async fn close(&self) {
        self.pool.close().await;
    }

    fn shared(&self) -> bool {
        false
    }

    async fn create_job(&self, job: NewJob) -> StoreResult<Created> {
        let inserted = sqlx::query(
            "INSERT INTO jobs (id, launch, balloon_id, state, request, case_json, provenance, attempt, created_at, updated_at) \
             VALUES (?1, ?2, ?3, 'queued', ?4, ?5, ?6, 0, ?7, ?7) \
             ON CONFLICT (launch, balloon_id) DO NOTHING",
        )
        .bind(job.id.to_string())
        .bind(&job.launch)
        .bind(&job.balloon_id)
        .bind(&job.request)
        .bind(&job.case_json)
        .bind(&job.provenance)
        .bind(&job.created_at)
        .execute(&self.pool)
        .await?
        .rows_affected();
        let rec = self
            .find_job(&job.launch, &job.balloon_id)
            .await?
            .context("job vanished after insert")?;
        Ok(if inserted == 1 {
            Created::New(rec)
        } else {
            Created::Existing(rec)
        })
    }

    async fn get_job(&self, id: Uuid) -> StoreResult<Option<JobRecord>> {
        let row = sqlx::query(&format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = ?1"))
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(job_of).transpose()
    }

    async fn find_job(&self, launch: &str, balloon_id: &str) -> StoreResult<Option<JobRecord>> {
        let row = sqlx::query(&format!(
            "SELECT {JOB_COLUMNS} FROM jobs WHERE launch = ?1 AND balloon_id = ?2"
        ))
        .bind(launch)
        .bind(balloon_id)
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(job_of).transpose()
    }

    async fn claim_job(&self, id: Uuid, now: &str) -> StoreResult<Option<JobRecord>> {
        let row = sqlx::query(&format!(
            "UPDATE jobs SET state = 'running', attempt = attempt + 1, started_at = ?2, updated_at = ?2, \
                             claimed_by = ?3, lease_expires_ms = ?4 \
             WHERE id = ?1 AND state = 'queued' RETURNING {JOB_COLUMNS}"
        ))
        .bind(id.to_string())
        .bind(now)
        .bind(&self.options.replica)
        .bind(self.lease_until_ms())
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(job_of).transpose()
    }

    async fn claim_next(&self, now: &str) -> StoreResult<Option<JobRecord>> {
        // One statement, and SQLite runs one writer at a time: no two
        // claims can take the same job.
        let row = sqlx::query(&format!(
            "UPDATE jobs SET state = 'running', attempt = attempt + 1, started_at = ?1, updated_at = ?1, \
                             claimed_by = ?2, lease_expires_ms = ?3 \
             WHERE id = (SELECT id FROM jobs \
                         WHERE state = 'queued' OR (state = 'running' AND lease_expires_ms < ?4) \
                         ORDER BY created_at, rowid LIMIT 1) \
             RETURNING {JOB_COLUMNS}"
        ))
        .bind(now)
        .bind(&self.options.replica)
        .bind(self.lease_until_ms())
        .bind(now_ms())
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(job_of).transpose()
    }

    async fn renew_lease(&self, id: Uuid) -> StoreResult<bool> {
        let n = sqlx::query(
            "UPDATE jobs SET lease_expires_ms = ?3 WHERE id = ?1 AND state = 'running' AND claimed_by = ?2",
        )
        .bind(id.to_string())
        .bind(&self.options.replica)
        .bind(self.lease_until_ms())
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n == 1)
    }

    async fn latest_version(&self, launch: &str) -> StoreResult<Option<i64>> {
        let v: Option<i64> =
            sqlx::query_scalar("SELECT MAX(version) FROM versions WHERE launch = ?1")
                .bind(launch)
                .fetch_one(&self.pool)
                .await?;
        Ok(v)
    }

    async fn set_progress(&self, id: Uuid, progress: JobProgress, now: &str) -> StoreResult<()> {
        sqlx::query(
            "UPDATE jobs SET progress = ?2, updated_at = ?3 WHERE id = ?1 AND state = 'running'",
        )
        .bind(id.to_string())
        .bind(serde_json::to_string(&progress)?)
        .bind(now)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    async fn succeed_job(&self, id: Uuid, v: NewVersion) -> StoreResult<Finish> {
        let id_s = id.to_string();
        let mut tx = self.pool.begin().await?;
        // The first statement writes, so the transaction holds the write lock
        // from here to commit: the max() below sees every committed version.
        let updated = sqlx::query(
            "UPDATE jobs SET state = 'succeeded', progress = ?2, error = NULL, finished_at = ?3, updated_at = ?3 \
             WHERE id = ?1 AND state = 'running' AND claimed_by = ?4",
        )
        .bind(&id_s)
        .bind(serde_json::to_string(&v.progress)?)
        .bind(&v.created_at)
        .bind(&self.options.replica)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if updated == 0 {
            let state: Option<String> = sqlx::query_scalar("SELECT state FROM jobs WHERE id = ?1")
                .bind(&id_s)
                .fetch_optional(&mut *tx)
                .await?;
            tx.rollback().await?;
            let state = state
                .and_then(|s| JobState::parse(&s))
                .context("finishing an unknown job")?;
            return Ok(Finish::NotRunning(state));
        }
        sqlx::query(
            "INSERT INTO versions (launch, version, job_id, balloon_id, request, environment, result, summary, \
                                   provenance, csv, sha256, created_at) \
             SELECT j.launch, \
                    (SELECT COALESCE(MAX(version), 0) + 1 FROM versions WHERE launch = j.launch), \
                    j.id, j.balloon_id, j.request, ?2, ?3, ?4, j.provenance, ?5, ?6, ?7 \
             FROM jobs j WHERE j.id = ?1 \
             ON CONFLICT (job_id) DO NOTHING",
        )
        .bind(&id_s)
        .bind(&v.environment)
        .bind(&v.result)
        .bind(&v.summary)
        .bind(&v.csv)
        .bind(&v.sha256)
        .bind(&v.created_at)
        .execute(&mut *tx)
        .await?;
        let version: i64 = sqlx::query_scalar("SELECT version FROM versions WHERE job_id = ?1")
            .bind(&id_s)
            .fetch_one(&mut *tx)
            .await?;
        sqlx::query("UPDATE jobs SET version = ?2 WHERE id = ?1")
            .bind(&id_s)
            .bind(version)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(Finish::Done(Some(version)))
    }

    async fn fail_job(&self, id: Uuid, error: &str, now: &str) -> StoreResult<Finish> {
        let row: Option<(String,)> = sqlx::query_as(
            "UPDATE jobs SET state = 'failed', error = ?2, finished_at = ?3, updated_at = ?3 \
             WHERE id = ?1 AND (state = 'queued' OR (state = 'running' AND claimed_by = ?4)) RETURNING state",
        )
        .bind(id.to_string())
        .bind(error)
        .bind(now)
        .bind(&self.options.replica)
        .fetch_optional(&self.pool)
        .await?;
        if row.is_some() {
            return Ok(Finish::Done(None));
        }
        let state: Option<String> = sqlx::query_scalar("SELECT state FROM jobs WHERE id = ?1")
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await?;
        let state = state
            .and_then(|s| JobState::parse(&s))
            .context("failing an unknown job")?;
        Ok(Finish::NotRunning(state))
    }

    async fn cancel_job(&self, id: Uuid, now: &str) -> StoreResult<Option<JobState>> {
        let mut tx = self.pool.begin().await?;
        // Write first (see succeed_job): the state read below is the one changed.
        sqlx::query("UPDATE jobs SET updated_at = updated_at WHERE id = ?1")
            .bind(id.to_string())
            .execute(&mut *tx)
            .await?;
        let state: Option<String> = sqlx::query_scalar("SELECT state FROM jobs WHERE id = ?1")
            .bind(id.to_string())
            .fetch_optional(&mut *tx)
            .await?;
        let Some(state) = state.and_then(|s| JobState::parse(&s)) else {
            tx.rollback().await?;
            return Ok(None);
        };
        if !state.is_terminal() {
            sqlx::query(
                "UPDATE jobs SET state = 'cancelled', error = 'cancelled by a client', finished_at = ?2, updated_at = ?2 \
                 WHERE id = ?1",
            )
            .bind(id.to_string())
            .bind(now)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(Some(state))
    }

    async fn requeue_job(&self, id: Uuid, now: &str) -> StoreResult<()> {
        sqlx::query(
            "UPDATE jobs SET state = 'queued', updated_at = ?2, claimed_by = NULL, lease_expires_ms = NULL \
             WHERE id = ?1 AND state = 'running' AND claimed_by = ?3",
        )
        .bind(id.to_string())
        .bind(now)
        .bind(&self.options.replica)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    async fn recover_jobs(&self, now: &str) -> StoreResult<Vec<JobRecord>> {
        let mut tx = self.pool.begin().await?;
        sqlx::query(
            "UPDATE jobs SET state = 'queued', updated_at = ?1, claimed_by = NULL, lease_expires_ms = NULL \
             WHERE state = 'running'",
        )
            .bind(now)
            .execute(&mut *tx)
            .await?;
        let rows = sqlx::query(&format!(
            "SELECT {JOB_COLUMNS} FROM jobs WHERE state = 'queued' ORDER BY created_at, rowid"
        ))
        .fetch_all(&mut *tx)
        .await?;
        tx.commit().await?;
        rows.iter().map(job_of).collect()
    }

    async fn job_counts(&self) -> StoreResult<Vec<(JobState, i64)>> {
        let rows: Vec<(String, i64)> =
            sqlx::query_as("SELECT state, COUNT(*) FROM jobs GROUP BY state")
                .fetch_all(&self.pool)
                .await?;
        Ok(JobState::ALL
            .into_iter()
            .map(|s| {
                let n = rows
                    .iter()
                    .find(|(n, _)| n == s.as_str())
                    .map(|r| r.1)
                    .unwrap_or(0);
                (s, n)
            })
            .collect())
    }

    async fn list_jobs(&self, launch: &str) -> StoreResult<Vec<JobRecord>> {
        let rows = sqlx::query(&format!(
            "SELECT {JOB_COLUMNS} FROM jobs WHERE launch = ?1 ORDER BY created_at DESC, rowid DESC"
        ))
        .bind(launch)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(job_of).collect()
    }

    async fn launch_exists(&self, launch: &str) -> StoreResult<bool> {
        let n: i64 = sqlx::query_scalar("SELECT EXISTS (SELECT 1 FROM jobs WHERE launch = ?1)")
            .bind(launch)
            .fetch_one(&self.pool)
            .await?;
        Ok(n != 0)
    }

    async fn list_launches(&self) -> StoreResult<Vec<String>> {
        Ok(
            sqlx::query_scalar("SELECT DISTINCT launch FROM jobs ORDER BY launch")
                .fetch_all(&self.pool)
                .await?,
        )
    }

    async fn list_versions(&self, launch: &str) -> StoreResult<Vec<VersionSummary>> {
        let rows = sqlx::query(
            "SELECT version, job_id, balloon_id, summary, sha256, created_at FROM versions \
             WHERE launch = ?1 ORDER BY version DESC",
        )
        .bind(launch)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(summary_of).collect()
    }

    async fn get_version(
        &self,
        launch: &str,
        which: VersionSelector,
    ) -> StoreResult<Option<VersionRecord>> {
        const COLS: &str = "launch, version, job_id, balloon_id, summary, sha256, created_at, request, environment, \
                            result, provenance, csv";
        let sql = match which {
            VersionSelector::Latest => {
                format!(
                    "SELECT {COLS} FROM versions WHERE launch = ?1 ORDER BY version DESC LIMIT 1"
                )
            }
            VersionSelector::Number(_) => {
                format!("SELECT {COLS} FROM versions WHERE launch = ?1 AND version = ?2")
            }
        };
        let mut q = sqlx::query(&sql).bind(launch);
        if let VersionSelector::Number(n) = which {
            q = q.bind(n);
        }
        let Some(row) = q.fetch_optional(&self.pool).await? else {
            return Ok(None);
        };
        Ok(Some(VersionRecord {
            launch: row.try_get("launch")?,
            head: summary_of(&row)?,
            request: row.try_get("request")?,
            environment: row.try_get("environment")?,
            result: row.try_get("result")?,
            provenance: row.try_get("provenance")?,
            csv: row.try_get("csv")?,
        }))
    }

    async fn create_mc_set(&self, set: NewMcSet) -> StoreResult<McCreated> {
        let chunks = set.cases.div_ceil(set.chunk_cases.max(1));
        let mut tx = self.pool.begin().await?;
        let inserted = sqlx::query(
            "INSERT INTO mc_sets (id, client_key, mission, spec, nominal, state, cases_total, chunk_cases, \
                                  chunks_total, created_at, updated_at) \
             VALUES (?1, ?2, ?3, ?4, ?5, 'queued', ?6, ?7, ?8, ?9, ?9) \
             ON CONFLICT (client_key) DO NOTHING",
        )
        .bind(set.id.to_string())
        .bind(&set.key)
        .bind(&set.mission)
        .bind(&set.spec)
        .bind(&set.nominal)
        .bind(i64::from(set.cases))
        .bind(i64::from(set.chunk_cases))
        .bind(i64::from(chunks))
        .bind(&set.created_at)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if inserted == 0 {
            tx.rollback().await?;
            let key = set
                .key
                .as_deref()
                .context("set insert refused without a key")?;
            let rec = self
                .find_mc_set(key)
                .await?
                .context("set vanished after a key conflict")?;
            return Ok(McCreated::Existing(rec));
        }
        sqlx::query(
            "WITH RECURSIVE g(n) AS (SELECT 0 UNION ALL SELECT n + 1 FROM g WHERE n + 1 < ?4) \
             INSERT INTO mc_chunks (set_id, chunk, first_case, next_case, end_case, state) \
             SELECT ?1, n, n * ?2, n * ?2, MIN((n + 1) * ?2, ?3), 'queued' FROM g",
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
        Ok(McCreated::New(rec))
    }

    async fn get_mc_set(&self, id: Uuid) -> StoreResult<Option<McSetRecord>> {
        let row = sqlx::query(&format!(
            "SELECT {MC_SET_COLUMNS} FROM mc_sets WHERE id = ?1"
        ))
        .bind(id.to_string())
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(mc_set_of).transpose()
    }

    async fn find_mc_set(&self, key: &str) -> StoreResult<Option<McSetRecord>> {
        let row = sqlx::query(&format!(
            "SELECT {MC_SET_COLUMNS} FROM mc_sets WHERE client_key = ?1"
        ))
        .bind(key)
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(mc_set_of).transpose()
    }

    async fn claim_mc_work(&self, now: &str) -> StoreResult<Option<McWork>> {
        // One writer at a time: a claim is never handed out twice.
        let fin: Option<String> = sqlx::query_scalar(
            "UPDATE mc_sets SET finalized_by = ?1, finalize_lease_ms = ?2, updated_at = ?3 \
             WHERE id = (SELECT id FROM mc_sets \
                         WHERE state = 'running' AND chunks_done = chunks_total \
                           AND (finalized_by IS NULL OR finalize_lease_ms IS NULL OR finalize_lease_ms < ?4) \
                         ORDER BY rowid LIMIT 1) \
             RETURNING id",
        )
        .bind(&self.options.replica)
        .bind(self.lease_until_ms())
        .bind(now)
        .bind(now_ms())
        .fetch_optional(&self.pool)
        .await?;
        if let Some(id) = fin {
            return Ok(Some(McWork::Finalize(
                Uuid::parse_str(&id).with_context(|| format!("stored set id {id:?}"))?,
            )));
        }
        let mut tx = self.pool.begin().await?;
        let row = sqlx::query(
            "UPDATE mc_chunks SET state = 'running', attempt = attempt + 1, claimed_by = ?1, lease_expires_ms = ?2 \
             WHERE rowid = (SELECT c.rowid FROM mc_chunks c JOIN mc_sets s ON s.id = c.set_id \
                            WHERE s.state IN ('queued', 'running') \
                              AND (c.state = 'queued' OR (c.state = 'running' AND c.lease_expires_ms < ?3)) \
                            ORDER BY s.rowid, c.chunk LIMIT 1) \
             RETURNING set_id, chunk, first_case, next_case, end_case, attempt",
        )
        .bind(&self.options.replica)
        .bind(self.lease_until_ms())
        .bind(now_ms())
        .fetch_optional(&mut *tx)
        .await?;
        let Some(row) = row else {
            tx.rollback().await?;
            return Ok(None);
        };
        let chunk = mc_chunk_of(&row)?;
        sqlx::query(
            "UPDATE mc_sets SET state = 'running', started_at = ?2, updated_at = ?2 \
             WHERE id = ?1 AND state = 'queued'",
        )
        .bind(chunk.set_id.to_string())
        .bind(now)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(Some(McWork::Chunk(chunk)))
    }

    async fn renew_mc_chunk(&self, set: Uuid, chunk: u32) -> StoreResult<bool> {
        let n = sqlx::query(
            "UPDATE mc_chunks SET lease_expires_ms = ?4 \
             WHERE set_id = ?1 AND chunk = ?2 AND state = 'running' AND claimed_by = ?3 \
               AND EXISTS (SELECT 1 FROM mc_sets s WHERE s.id = ?1 AND s.state = 'running')",
        )
        .bind(set.to_string())
        .bind(i64::from(chunk))
        .bind(&self.options.replica)
        .bind(self.lease_until_ms())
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
        let mut tx = self.pool.begin().await?;
        // The first statement writes, so the transaction holds the write
        // lock to commit: the counts below see every other finish.
        const HELD: &str =
            "WHERE set_id = ?1 AND chunk = ?2 AND state = 'running' AND claimed_by = ?4 \
                            AND (SELECT state FROM mc_sets WHERE id = ?1) = 'running'";
        let set_clause = match step {
            ChunkStep::Continue => "next_case = ?3, lease_expires_ms = ?5",
            ChunkStep::Release => {
                "next_case = ?3, state = 'queued', claimed_by = NULL, lease_expires_ms = NULL"
            }
            ChunkStep::Done => {
                "next_case = ?3, state = 'done', lease_expires_ms = NULL, finished_at = ?5"
            }
        };
        let sql = format!("UPDATE mc_chunks SET {set_clause} {HELD}");
        let q = sqlx::query(&sql)
            .bind(&set_s)
            .bind(i64::from(chunk))
            .bind(i64::from(next_case))
            .bind(&self.options.replica);
        let q = match step {
            ChunkStep::Continue => q.bind(self.lease_until_ms()),
            ChunkStep::Release => q,
            ChunkStep::Done => q.bind(now),
        };
        let held = q.execute(&mut *tx).await?.rows_affected();
        if held == 0 {
            tx.rollback().await?;
            return Ok(Recorded::NotHeld);
        }
        let mut inserted = 0u64;
        for c in cases {
            inserted += sqlx::query(
                "INSERT INTO mc_cases (set_id, case_index, outcome) VALUES (?1, ?2, ?3) \
                 ON CONFLICT (set_id, case_index) DO NOTHING",
            )
            .bind(&set_s)
            .bind(i64::from(c.index))
            .bind(&c.outcome)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        }
        let done = i64::from(step == ChunkStep::Done);
        let (chunks_done, chunks_total): (i64, i64) = sqlx::query_as(
            "UPDATE mc_sets SET cases_done = cases_done + ?2, chunks_done = chunks_done + ?3, updated_at = ?4, \
                                finalized_by = CASE WHEN ?3 = 1 AND chunks_done + 1 = chunks_total \
                                                    THEN ?5 ELSE finalized_by END, \
                                finalize_lease_ms = CASE WHEN ?3 = 1 AND chunks_done + 1 = chunks_total \
                                                         THEN ?6 ELSE finalize_lease_ms END \
             WHERE id = ?1 RETURNING chunks_done, chunks_total",
        )
        .bind(&set_s)
        .bind(inserted as i64)
        .bind(done)
        .bind(now)
        .bind(&self.options.replica)
        .bind(self.lease_until_ms())
        .fetch_one(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(Recorded::Written {
            inserted: inserted as u32,
            last: done == 1 && chunks_done == chunks_total,
        })
    }

    async fn renew_mc_finalize(&self, set: Uuid) -> StoreResult<bool> {
        let n = sqlx::query(
            "UPDATE mc_sets SET finalize_lease_ms = ?3 \
             WHERE id = ?1 AND state = 'running' AND finalized_by = ?2",
        )
        .bind(set.to_string())
        .bind(&self.options.replica)
        .bind(self.lease_until_ms())
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n == 1)
    }

    async fn complete_mc_set(&self, set: Uuid, summary: &str, now: &str) -> StoreResult<Finish> {
        let n = sqlx::query(
            "UPDATE mc_sets SET state = 'succeeded', summary = ?2, finished_at = ?3, updated_at = ?3, \
                                finalize_lease_ms = NULL \
             WHERE id = ?1 AND state = 'running' AND finalized_by = ?4 AND chunks_done = chunks_total",
        )
        .bind(set.to_string())
        .bind(summary)
        .bind(now)
        .bind(&self.options.replica)
        .execute(&self.pool)
        .await?
        .rows_affected();
        if n == 1 {
            return Ok(Finish::Done(None));
        }
        let state = self
            .mc_state_of(&set.to_string())
            .await?
            .context("completing an unknown set")?;
        Ok(Finish::NotRunning(state))
    }

    async fn fail_mc_set(&self, set: Uuid, error: &str, now: &str) -> StoreResult<Finish> {
        let n = sqlx::query(
            "UPDATE mc_sets SET state = 'failed', error = ?2, finished_at = ?3, updated_at = ?3, \
                                finalize_lease_ms = NULL \
             WHERE id = ?1 AND state IN ('queued', 'running')",
        )
        .bind(set.to_string())
        .bind(error)
        .bind(now)
        .execute(&self.pool)
        .await?
        .rows_affected();
        if n == 1 {
            return Ok(Finish::Done(None));
        }
        let state = self
            .mc_state_of(&set.to_string())
            .await?
            .context("failing an unknown set")?;
        Ok(Finish::NotRunning(state))
    }

    async fn cancel_mc_set(&self, set: Uuid, now: &str) -> StoreResult<Option<JobState>> {
        // One statement decides, and SQLite runs one writer at a time; the
        // read after it is the state it found (only a queued or running set
        // changes, and only to cancelled).
        let before: Option<String> = sqlx::query_scalar("SELECT state FROM mc_sets WHERE id = ?1")
            .bind(set.to_string())
            .fetch_optional(&self.pool)
            .await?;
        let Some(before) = before.and_then(|s| JobState::parse(&s)) else {
            return Ok(None);
        };
        if before.is_terminal() {
            return Ok(Some(before));
        }
        let n = sqlx::query(
            "UPDATE mc_sets SET state = 'cancelled', error = 'cancelled by a client', finished_at = ?2, \
                                updated_at = ?2, finalize_lease_ms = NULL \
             WHERE id = ?1 AND state IN ('queued', 'running')",
        )
        .bind(set.to_string())
        .bind(now)
        .execute(&self.pool)
        .await?
        .rows_affected();
        if n == 1 {
            Ok(Some(before))
        } else {
            // It finished between the read and the update.
            self.mc_state_of(&set.to_string()).await
        }
    }

    async fn list_mc_cases(&self, set: Uuid, from: u32, limit: u32) -> StoreResult<Vec<McCase>> {
        let rows: Vec<(i64, String)> = sqlx::query_as(
            "SELECT case_index, outcome FROM mc_cases WHERE set_id = ?1 AND case_index >= ?2 \
             ORDER BY case_index LIMIT ?3",
        )
        .bind(set.to_string())
        .bind(i64::from(from))
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter()
            .map(|(i, outcome)| {
                Ok(McCase {
                    index: u32::try_from(i).with_context(|| format!("stored case index {i}"))?,
                    outcome,
                })
            })
            .collect()
    }

    async fn mc_set_counts(&self) -> StoreResult<Vec<(JobState, i64)>> {
        let rows: Vec<(String, i64)> =
            sqlx::query_as("SELECT state, COUNT(*) FROM mc_sets GROUP BY state")
                .fetch_all(&self.pool)
                .await?;
        Ok(super::counts_by_state(&rows))
    }

    async fn recover_mc(&self, now: &str) -> StoreResult<u64> {
        let mut tx = self.pool.begin().await?;
        let chunks = sqlx::query(
            "UPDATE mc_chunks SET state = 'queued', claimed_by = NULL, lease_expires_ms = NULL \
             WHERE state = 'running' \
               AND set_id IN (SELECT id FROM mc_sets WHERE state IN ('queued', 'running'))",
        )
        .execute(&mut *tx)
        .await?
        .rows_affected();
        let sets = sqlx::query(
            "UPDATE mc_sets SET finalized_by = NULL, finalize_lease_ms = NULL, updated_at = ?1 \
             WHERE state = 'running' AND finalized_by IS NOT NULL",
        )
        .bind(now)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        tx.commit().await?;
        Ok(chunks + sets)
    }
}
