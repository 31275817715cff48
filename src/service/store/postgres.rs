//! The PostgreSQL backend: one database shared by every replica as the
//! store and the job queue. Migrations are embedded and run at start (the
//! migrator takes an advisory lock, so replicas starting together migrate
//! once).
//!
//! - Claiming: one `UPDATE … WHERE id = (SELECT … FOR UPDATE SKIP LOCKED)`
//!   takes the oldest job that is queued or whose lease ran out, skipping
//!   rows another replica is claiming at that moment; the claim records the
//!   replica id and a lease on the database's clock.
//! - Version numbers: the finishing transaction first moves the job from
//!   running (held by this replica) to succeeded, then bumps the launch's
//!   row in `launch_versions` (`INSERT … ON CONFLICT DO UPDATE … RETURNING`),
//!   which holds that row's lock to commit: concurrent finishes for a
//!   launch wait in turn, and a rollback returns the number. `(launch,
//!   version)` and `UNIQUE job_id` back this up.
//! - Versions are never changed: triggers refuse UPDATE, DELETE, TRUNCATE.

use std::borrow::Cow;
use std::time::Duration;

use anyhow::Context;
use async_trait::async_trait;
use sqlx::migrate::{Migration, MigrationType, Migrator};
use sqlx::postgres::{PgPoolOptions, PgRow};
use sqlx::{PgPool, Row};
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
        include_str!("../../../migrations/postgres/0001_jobs_and_versions.sql"),
    ),
    (
        2,
        "monte carlo",
        include_str!("../../../migrations/postgres/0002_montecarlo.sql"),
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

/// Connections per replica: HTTP reads, worker claims and finishes,
/// progress and lease writes.
const POOL_SIZE: u32 = 10;

/// Jobs and versions in PostgreSQL.
#[derive(Debug, Clone)]
pub struct PgStore {
    pool: PgPool,
    options: StoreOptions,
}

const JOB_COLUMNS: &str =
    "id, launch, balloon_id, state, request, case_json, provenance, progress, error, \
     version, attempt, created_at, started_at, finished_at, claimed_by";

fn job_of(row: &PgRow) -> StoreResult<JobRecord> {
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
        replica: row.try_get("claimed_by")?,
        error: row.try_get("error")?,
        version: row.try_get("version")?,
        attempt: row.try_get("attempt")?,
        created_at: row.try_get("created_at")?,
        started_at: row.try_get("started_at")?,
        finished_at: row.try_get("finished_at")?,
    })
}

fn summary_of(row: &PgRow) -> StoreResult<VersionSummary> {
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

fn count(row: &PgRow, col: &str) -> StoreResult<u32> {
    let v: i64 = row.try_get(col)?;
    u32::try_from(v).with_context(|| format!("stored {col} {v}"))
}

fn mc_set_of(row: &PgRow) -> StoreResult<McSetRecord> {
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

fn mc_chunk_of(row: &PgRow) -> StoreResult<McChunk> {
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

/// Credentials never go to logs: the URL without its password.
fn redacted(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s => {
            let userinfo = &url[s + 3..at];
            let user = userinfo.split(':').next().unwrap_or("");
            format!("{}{}@{}", &url[..s + 3], user, &url[at + 1..])
        }
        _ => url.to_string(),
    }
}

impl PgStore {
    /// Connect a pool to `url` and run the migrations.
    pub async fn connect(url: &str, options: StoreOptions) -> StoreResult<PgStore> {
        let shown = redacted(url);
        let pool = PgPoolOptions::new()
            .max_connections(POOL_SIZE)
            .acquire_timeout(Duration::from_secs(10))
            .connect(url)
            .await
            .with_context(|| format!("connecting to the database {shown:?}"))?;
        migrator()
            .run(&pool)
            .await
            .with_context(|| format!("running the migrations on {shown:?}"))?;
        Ok(PgStore { pool, options })
    }

    fn lease_s(&self) -> f64 {
        self.options.lease.as_secs_f64()
    }

    async fn mc_state_of(&self, id: &str) -> StoreResult<Option<JobState>> {
        let state: Option<String> = sqlx::query_scalar("SELECT state FROM mc_sets WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        Ok(state.and_then(|s| JobState::parse(&s)))
    }

    async fn state_of(&self, id: &str) -> StoreResult<Option<JobState>> {
        let state: Option<String> = sqlx::query_scalar("SELECT state FROM jobs WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        Ok(state.and_then(|s| JobState::parse(&s)))
    }
}

#[async_trait]
impl Store for PgStore {
    async fn ping(&self) -> StoreResult<()> {
        sqlx::query("SELECT 1").execute(&self.pool).await?;
        Ok(())
    }

    fn backend(&self) -> Backend {
        Backend::Postgres
    }

    fn replica(&self) -> &str {
        &self.options.replica
    }

    async fn close(&self) {
        self.pool.close().await;
    }

    fn shared(&self) -> bool {
        true
    }

    async fn create_job(&self, job: NewJob) -> StoreResult<Created> {
        let inserted = sqlx::query(
            "INSERT INTO jobs (id, launch, balloon_id, state, request, case_json, provenance, attempt, created_at, updated_at) \
             VALUES ($1, $2, $3, 'queued', $4, $5, $6, 0, $7, $7) \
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
        let row = sqlx::query(&format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = $1"))
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(job_of).transpose()
    }

    async fn find_job(&self, launch: &str, balloon_id: &str) -> StoreResult<Option<JobRecord>> {
        let row = sqlx::query(&format!(
            "SELECT {JOB_COLUMNS} FROM jobs WHERE launch = $1 AND balloon_id = $2"
        ))
        .bind(launch)
        .bind(balloon_id)
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(job_of).transpose()
    }

    async fn claim_job(&self, id: Uuid, now: &str) -> StoreResult<Option<JobRecord>> {
        // The row lock serialises two claims of one job; the loser re-reads
        // the row, finds it running, and updates nothing.
        let row = sqlx::query(&format!(
            "UPDATE jobs SET state = 'running', attempt = attempt + 1, started_at = $2, updated_at = $2, \
                             claimed_by = $3, lease_expires_at = clock_timestamp() + make_interval(secs => $4) \
             WHERE id = $1 AND state = 'queued' RETURNING {JOB_COLUMNS}"
        ))
        .bind(id.to_string())
        .bind(now)
        .bind(&self.options.replica)
        .bind(self.lease_s())
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(job_of).transpose()
    }

    async fn claim_next(&self, now: &str) -> StoreResult<Option<JobRecord>> {
        let row = sqlx::query(&format!(
            "UPDATE jobs SET state = 'running', attempt = attempt + 1, started_at = $1, updated_at = $1, \
                             claimed_by = $2, lease_expires_at = clock_timestamp() + make_interval(secs => $3) \
             WHERE id = (SELECT id FROM jobs \
                         WHERE state = 'queued' \
                            OR (state = 'running' AND lease_expires_at < clock_timestamp()) \
                         ORDER BY created_at, seq LIMIT 1 \
                         FOR UPDATE SKIP LOCKED) \
             RETURNING {JOB_COLUMNS}"
        ))
        .bind(now)
        .bind(&self.options.replica)
        .bind(self.lease_s())
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(job_of).transpose()
    }

    async fn renew_lease(&self, id: Uuid) -> StoreResult<bool> {
        let n = sqlx::query(
            "UPDATE jobs SET lease_expires_at = clock_timestamp() + make_interval(secs => $3) \
             WHERE id = $1 AND state = 'running' AND claimed_by = $2",
        )
        .bind(id.to_string())
        .bind(&self.options.replica)
        .bind(self.lease_s())
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n == 1)
    }

    async fn latest_version(&self, launch: &str) -> StoreResult<Option<i64>> {
        let v: Option<i64> =
            sqlx::query_scalar("SELECT MAX(version) FROM versions WHERE launch = $1")
                .bind(launch)
                .fetch_one(&self.pool)
                .await?;
        Ok(v)
    }

    async fn set_progress(&self, id: Uuid, progress: JobProgress, now: &str) -> StoreResult<()> {
        sqlx::query(
            "UPDATE jobs SET progress = $2, updated_at = $3 \
             WHERE id = $1 AND state = 'running' AND claimed_by = $4",
        )
        .bind(id.to_string())
        .bind(serde_json::to_string(&progress)?)
        .bind(now)
        .bind(&self.options.replica)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    async fn succeed_job(&self, id: Uuid, v: NewVersion) -> StoreResult<Finish> {
        let id_s = id.to_string();
        let mut tx = self.pool.begin().await?;
        let launch: Option<String> = sqlx::query_scalar(
            "UPDATE jobs SET state = 'succeeded', progress = $2, error = NULL, finished_at = $3, updated_at = $3, \
                             lease_expires_at = NULL \
             WHERE id = $1 AND state = 'running' AND claimed_by = $4 RETURNING launch",
        )
        .bind(&id_s)
        .bind(serde_json::to_string(&v.progress)?)
        .bind(&v.created_at)
        .bind(&self.options.replica)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(launch) = launch else {
            tx.rollback().await?;
            let state = self
                .state_of(&id_s)
                .await?
                .context("finishing an unknown job")?;
            return Ok(Finish::NotRunning(state));
        };
        // Locks the launch's counter row until commit.
        let version: i64 = sqlx::query_scalar(
            "INSERT INTO launch_versions (launch, last_version) VALUES ($1, 1) \
             ON CONFLICT (launch) DO UPDATE SET last_version = launch_versions.last_version + 1 \
             RETURNING last_version",
        )
        .bind(&launch)
        .fetch_one(&mut *tx)
        .await?;
        sqlx::query(
            "INSERT INTO versions (launch, version, job_id, balloon_id, request, environment, result, summary, \
                                   provenance, csv, sha256, created_at) \
             SELECT j.launch, $2, j.id, j.balloon_id, j.request, $3, $4, $5, j.provenance, $6, $7, $8 \
             FROM jobs j WHERE j.id = $1",
        )
        .bind(&id_s)
        .bind(version)
        .bind(&v.environment)
        .bind(&v.result)
        .bind(&v.summary)
        .bind(&v.csv)
        .bind(&v.sha256)
        .bind(&v.created_at)
        .execute(&mut *tx)
        .await?;
        sqlx::query("UPDATE jobs SET version = $2 WHERE id = $1")
            .bind(&id_s)
            .bind(version)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(Finish::Done(Some(version)))
    }

    async fn fail_job(&self, id: Uuid, error: &str, now: &str) -> StoreResult<Finish> {
        let n = sqlx::query(
            "UPDATE jobs SET state = 'failed', error = $2, finished_at = $3, updated_at = $3, lease_expires_at = NULL \
             WHERE id = $1 AND (state = 'queued' OR (state = 'running' AND claimed_by = $4))",
        )
        .bind(id.to_string())
        .bind(error)
        .bind(now)
        .bind(&self.options.replica)
        .execute(&self.pool)
        .await?
        .rows_affected();
        if n == 1 {
            return Ok(Finish::Done(None));
        }
        let state = self
            .state_of(&id.to_string())
            .await?
            .context("failing an unknown job")?;
        Ok(Finish::NotRunning(state))
    }

    async fn cancel_job(&self, id: Uuid, now: &str) -> StoreResult<Option<JobState>> {
        let mut tx = self.pool.begin().await?;
        let state: Option<String> =
            sqlx::query_scalar("SELECT state FROM jobs WHERE id = $1 FOR UPDATE")
                .bind(id.to_string())
                .fetch_optional(&mut *tx)
                .await?;
        let Some(state) = state.and_then(|s| JobState::parse(&s)) else {
            tx.rollback().await?;
            return Ok(None);
        };
        if !state.is_terminal() {
            sqlx::query(
                "UPDATE jobs SET state = 'cancelled', error = 'cancelled by a client', finished_at = $2, \
                                 updated_at = $2, lease_expires_at = NULL \
                 WHERE id = $1",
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
            "UPDATE jobs SET state = 'queued', updated_at = $2, claimed_by = NULL, lease_expires_at = NULL \
             WHERE id = $1 AND state = 'running' AND claimed_by = $3",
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
            "UPDATE jobs SET state = 'queued', updated_at = $1, claimed_by = NULL, lease_expires_at = NULL \
             WHERE state = 'running' \
               AND (claimed_by = $2 OR lease_expires_at IS NULL OR lease_expires_at < clock_timestamp())",
        )
        .bind(now)
        .bind(&self.options.replica)
        .execute(&mut *tx)
        .await?;
        let rows = sqlx::query(&format!(
            "SELECT {JOB_COLUMNS} FROM jobs WHERE state = 'queued' ORDER BY created_at, seq"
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
            "SELECT {JOB_COLUMNS} FROM jobs WHERE launch = $1 ORDER BY created_at DESC, seq DESC"
        ))
        .bind(launch)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(job_of).collect()
    }

    async fn launch_exists(&self, launch: &str) -> StoreResult<bool> {
        let b: bool = sqlx::query_scalar("SELECT EXISTS (SELECT 1 FROM jobs WHERE launch = $1)")
            .bind(launch)
            .fetch_one(&self.pool)
            .await?;
        Ok(b)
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
             WHERE launch = $1 ORDER BY version DESC",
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
        let row = match which {
            VersionSelector::Latest => {
                sqlx::query(&format!(
                    "SELECT {COLS} FROM versions WHERE launch = $1 ORDER BY version DESC LIMIT 1"
                ))
                .bind(launch)
                .fetch_optional(&self.pool)
                .await?
            }
            VersionSelector::Number(n) => {
                sqlx::query(&format!(
                    "SELECT {COLS} FROM versions WHERE launch = $1 AND version = $2"
                ))
                .bind(launch)
                .bind(n)
                .fetch_optional(&self.pool)
                .await?
            }
        };
        let Some(row) = row else {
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
             VALUES ($1, $2, $3, $4, $5, 'queued', $6, $7, $8, $9, $9) \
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
            "INSERT INTO mc_chunks (set_id, chunk, first_case, next_case, end_case, state) \
             SELECT $1, g, g * $2, g * $2, LEAST((g + 1) * $2, $3), 'queued' \
             FROM generate_series(0::bigint, $4::bigint - 1) AS g",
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
            "SELECT {MC_SET_COLUMNS} FROM mc_sets WHERE id = $1"
        ))
        .bind(id.to_string())
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(mc_set_of).transpose()
    }

    async fn find_mc_set(&self, key: &str) -> StoreResult<Option<McSetRecord>> {
        let row = sqlx::query(&format!(
            "SELECT {MC_SET_COLUMNS} FROM mc_sets WHERE client_key = $1"
        ))
        .bind(key)
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(mc_set_of).transpose()
    }

    async fn claim_mc_work(&self, now: &str) -> StoreResult<Option<McWork>> {
        // A finalization first: it is short and it is what a client waits for.
        let fin: Option<String> = sqlx::query_scalar(
            "UPDATE mc_sets SET finalized_by = $1, \
                                finalize_lease_expires_at = clock_timestamp() + make_interval(secs => $2), \
                                updated_at = $3 \
             WHERE id = (SELECT id FROM mc_sets \
                         WHERE state = 'running' AND chunks_done = chunks_total \
                           AND (finalized_by IS NULL OR finalize_lease_expires_at IS NULL \
                                OR finalize_lease_expires_at < clock_timestamp()) \
                         ORDER BY seq LIMIT 1 \
                         FOR UPDATE SKIP LOCKED) \
             RETURNING id",
        )
        .bind(&self.options.replica)
        .bind(self.lease_s())
        .bind(now)
        .fetch_optional(&self.pool)
        .await?;
        if let Some(id) = fin {
            return Ok(Some(McWork::Finalize(
                Uuid::parse_str(&id).with_context(|| format!("stored set id {id:?}"))?,
            )));
        }
        let mut tx = self.pool.begin().await?;
        // Locks the chunk row only; the set row is touched only while the
        // set is queued, when no finish (which locks the set row first) can
        // hold it, so the two lock orders never meet.
        let row = sqlx::query(
            "WITH c AS (SELECT c.set_id, c.chunk FROM mc_chunks c JOIN mc_sets s ON s.id = c.set_id \
                        WHERE s.state IN ('queued', 'running') \
                          AND (c.state = 'queued' \
                               OR (c.state = 'running' AND c.lease_expires_at < clock_timestamp())) \
                        ORDER BY s.seq, c.chunk LIMIT 1 \
                        FOR UPDATE OF c SKIP LOCKED) \
             UPDATE mc_chunks m SET state = 'running', attempt = m.attempt + 1, claimed_by = $1, \
                                   lease_expires_at = clock_timestamp() + make_interval(secs => $2) \
             FROM c WHERE m.set_id = c.set_id AND m.chunk = c.chunk \
             RETURNING m.set_id, m.chunk, m.first_case, m.next_case, m.end_case, m.attempt",
        )
        .bind(&self.options.replica)
        .bind(self.lease_s())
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
        let n = sqlx::query(
            "UPDATE mc_chunks SET lease_expires_at = clock_timestamp() + make_interval(secs => $4) \
             WHERE set_id = $1 AND chunk = $2 AND state = 'running' AND claimed_by = $3 \
               AND EXISTS (SELECT 1 FROM mc_sets s WHERE s.id = $1 AND s.state = 'running')",
        )
        .bind(set.to_string())
        .bind(i64::from(chunk))
        .bind(&self.options.replica)
        .bind(self.lease_s())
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
        // The set row first: finishes of one set's chunks, and its cancel,
        // take turns, so exactly one of them sees the last chunk done.
        let state: Option<String> =
            sqlx::query_scalar("SELECT state FROM mc_sets WHERE id = $1 FOR UPDATE")
                .bind(&set_s)
                .fetch_optional(&mut *tx)
                .await?;
        let state = state.context("recording cases of an unknown set")?;
        if state != "running" {
            tx.rollback().await?;
            return Ok(Recorded::NotHeld);
        }
        let held = match step {
            ChunkStep::Continue => sqlx::query(
                "UPDATE mc_chunks SET next_case = $3, \
                                      lease_expires_at = clock_timestamp() + make_interval(secs => $5) \
                 WHERE set_id = $1 AND chunk = $2 AND state = 'running' AND claimed_by = $4",
            )
            .bind(&set_s)
            .bind(i64::from(chunk))
            .bind(i64::from(next_case))
            .bind(&self.options.replica)
            .bind(self.lease_s()),
            ChunkStep::Release => sqlx::query(
                "UPDATE mc_chunks SET next_case = $3, state = 'queued', claimed_by = NULL, lease_expires_at = NULL \
                 WHERE set_id = $1 AND chunk = $2 AND state = 'running' AND claimed_by = $4",
            )
            .bind(&set_s)
            .bind(i64::from(chunk))
            .bind(i64::from(next_case))
            .bind(&self.options.replica),
            ChunkStep::Done => sqlx::query(
                "UPDATE mc_chunks SET next_case = $3, state = 'done', lease_expires_at = NULL, finished_at = $5 \
                 WHERE set_id = $1 AND chunk = $2 AND state = 'running' AND claimed_by = $4",
            )
            .bind(&set_s)
            .bind(i64::from(chunk))
            .bind(i64::from(next_case))
            .bind(&self.options.replica)
            .bind(now),
        }
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if held == 0 {
            tx.rollback().await?;
            return Ok(Recorded::NotHeld);
        }
        let indices: Vec<i64> = cases.iter().map(|c| i64::from(c.index)).collect();
        let outcomes: Vec<&str> = cases.iter().map(|c| c.outcome.as_str()).collect();
        let inserted = sqlx::query(
            "INSERT INTO mc_cases (set_id, case_index, outcome) \
             SELECT $1, i, o FROM UNNEST($2::bigint[], $3::text[]) AS t (i, o) \
             ON CONFLICT (set_id, case_index) DO NOTHING",
        )
        .bind(&set_s)
        .bind(&indices)
        .bind(&outcomes)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        let done = i64::from(step == ChunkStep::Done);
        let row = sqlx::query(
            "UPDATE mc_sets SET cases_done = cases_done + $2, chunks_done = chunks_done + $3, updated_at = $4, \
                                finalized_by = CASE WHEN $3 = 1 AND chunks_done + 1 = chunks_total \
                                                    THEN $5 ELSE finalized_by END, \
                                finalize_lease_expires_at = CASE WHEN $3 = 1 AND chunks_done + 1 = chunks_total \
                                    THEN clock_timestamp() + make_interval(secs => $6) \
                                    ELSE finalize_lease_expires_at END \
             WHERE id = $1 RETURNING chunks_done, chunks_total",
        )
        .bind(&set_s)
        .bind(inserted as i64)
        .bind(done)
        .bind(now)
        .bind(&self.options.replica)
        .bind(self.lease_s())
        .fetch_one(&mut *tx)
        .await?;
        let (chunks_done, chunks_total): (i64, i64) =
            (row.try_get("chunks_done")?, row.try_get("chunks_total")?);
        tx.commit().await?;
        Ok(Recorded::Written {
            inserted: inserted as u32,
            last: done == 1 && chunks_done == chunks_total,
        })
    }

    async fn renew_mc_finalize(&self, set: Uuid) -> StoreResult<bool> {
        let n = sqlx::query(
            "UPDATE mc_sets SET finalize_lease_expires_at = clock_timestamp() + make_interval(secs => $3) \
             WHERE id = $1 AND state = 'running' AND finalized_by = $2",
        )
        .bind(set.to_string())
        .bind(&self.options.replica)
        .bind(self.lease_s())
        .execute(&self.pool)
        .await?
        .rows_affected();
        Ok(n == 1)
    }

    async fn complete_mc_set(&self, set: Uuid, summary: &str, now: &str) -> StoreResult<Finish> {
        let n = sqlx::query(
            "UPDATE mc_sets SET state = 'succeeded', summary = $2, finished_at = $3, updated_at = $3, \
                                finalize_lease_expires_at = NULL \
             WHERE id = $1 AND state = 'running' AND finalized_by = $4 AND chunks_done = chunks_total",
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
            "UPDATE mc_sets SET state = 'failed', error = $2, finished_at = $3, updated_at = $3, \
                                finalize_lease_expires_at = NULL \
             WHERE id = $1 AND state IN ('queued', 'running')",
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
        let mut tx = self.pool.begin().await?;
        let state: Option<String> =
            sqlx::query_scalar("SELECT state FROM mc_sets WHERE id = $1 FOR UPDATE")
                .bind(set.to_string())
                .fetch_optional(&mut *tx)
                .await?;
        let Some(state) = state.and_then(|s| JobState::parse(&s)) else {
            tx.rollback().await?;
            return Ok(None);
        };
        if !state.is_terminal() {
            sqlx::query(
                "UPDATE mc_sets SET state = 'cancelled', error = 'cancelled by a client', finished_at = $2, \
                                    updated_at = $2, finalize_lease_expires_at = NULL \
                 WHERE id = $1",
            )
            .bind(set.to_string())
            .bind(now)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(Some(state))
    }

    async fn list_mc_cases(&self, set: Uuid, from: u32, limit: u32) -> StoreResult<Vec<McCase>> {
        let rows: Vec<(i64, String)> = sqlx::query_as(
            "SELECT case_index, outcome FROM mc_cases WHERE set_id = $1 AND case_index >= $2 \
             ORDER BY case_index LIMIT $3",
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
            "UPDATE mc_chunks SET state = 'queued', claimed_by = NULL, lease_expires_at = NULL \
             WHERE state = 'running' AND claimed_by = $1 \
               AND set_id IN (SELECT id FROM mc_sets WHERE state IN ('queued', 'running'))",
        )
        .bind(&self.options.replica)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        let sets = sqlx::query(
            "UPDATE mc_sets SET finalized_by = NULL, finalize_lease_expires_at = NULL, updated_at = $2 \
             WHERE state = 'running' AND finalized_by = $1",
        )
        .bind(&self.options.replica)
        .bind(now)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        tx.commit().await?;
        Ok(chunks + sets)
    }
}

#[cfg(test)]
mod tests {
    use super::redacted;

    #[test]
    fn passwords_are_not_shown() {
        assert_eq!(
            redacted("postgres://chango:s3cret@db:5432/chango"),
            "postgres://chango@db:5432/chango"
        );
        assert_eq!(redacted("postgres://db/chango"), "postgres://db/chango");
    }
}
