//! The PostgreSQL backend: one database shared by every replica as the
//! store and the job queue. Migrations are embedded and run at start (the
//! migrator takes an advisory lock, so replicas starting together migrate
//! once). The statements are [`SqlStore`]'s; what is PostgreSQL's own:
//!
//! - Claiming: `UPDATE … WHERE id = (SELECT … FOR UPDATE OF claim SKIP
//!   LOCKED)` takes the oldest job (or chunk, or finalization) that is
//!   queued or whose lease ran out, skipping rows another replica is
//!   claiming at that moment; the lease is a `timestamptz` on the
//!   database's clock, so replicas' clocks never matter.
//! - Version numbers: the finishing transaction first moves the job from
//!   running (held by this replica) to succeeded, then bumps the launch's
//!   row in `launch_versions` (`INSERT … ON CONFLICT DO UPDATE … RETURNING`),
//!   which holds that row's lock to commit: concurrent finishes for a
//!   launch wait in turn, and a rollback returns the number. `(launch,
//!   version)` and `UNIQUE job_id` back this up.
//! - Case outcomes are stored with one `INSERT … SELECT … FROM UNNEST`.
//! - Versions are never changed: triggers refuse UPDATE, DELETE, TRUNCATE.

use std::time::Duration;

use anyhow::Context;
use async_trait::async_trait;
use sqlx::postgres::{PgConnectOptions, PgConnection, PgPoolOptions, PgQueryResult};
use sqlx::Postgres;

use super::sql::{self, Dialect, RowsAffected, SqlStore};
use super::{Backend, McCase, StoreOptions, StoreResult};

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
    (
        3,
        "engine out fits",
        include_str!("../../../migrations/postgres/0003_engine_out_fits.sql"),
    ),
    (
        4,
        "store faults",
        include_str!("../../../migrations/postgres/0004_store_faults.sql"),
    ),
    (
        5,
        "board",
        include_str!("../../../migrations/postgres/0005_board.sql"),
    ),
    (
        6,
        "selection guard",
        include_str!("../../../migrations/postgres/0006_selection_guard.sql"),
    ),
    (
        7,
        "protection",
        include_str!("../../../migrations/postgres/0007_protection.sql"),
    ),
    (
        8,
        "selection chain",
        include_str!("../../../migrations/postgres/0008_selection_chain.sql"),
    ),
    (
        9,
        "sessions",
        include_str!("../../../migrations/postgres/0009_sessions.sql"),
    ),
    (
        11,
        "assessment figures",
        include_str!("../../../migrations/postgres/0011_assessment_figures.sql"),
    ),
];

/// Connections per replica: HTTP reads, worker claims and finishes,
/// progress and lease writes.
const POOL_SIZE: u32 = 10;

/// Longest wait for a pooled connection (all busy, or a new one being
/// opened; sqlx bounds the connection attempts by this deadline too). An
/// outage is not waited for this long: the guard's breaker
/// (`store::breaker`) answers it within 0.75 s.
pub const ACQUIRE_TIMEOUT: Duration = Duration::from_secs(5);

/// The server cancels a statement running longer than this
/// (`statement_timeout`, set on every connection): the longest statement
/// of a request or a worker is a version's insert, milliseconds.
pub const STATEMENT_TIMEOUT: &str = "15s";

/// PostgreSQL's words for [`SqlStore`].
#[derive(Debug, Clone, Copy)]
pub struct PgDialect;

/// Jobs and versions in PostgreSQL.
pub type PgStore = SqlStore<PgDialect>;

#[async_trait]
impl Dialect for PgDialect {
    type DB = Postgres;
    const BACKEND: Backend = Backend::Postgres;
    const SHARED: bool = true;
    const BEGIN: &'static str = "BEGIN";
    const LEASE: &'static str = "lease_expires_at";
    const FINALIZE_LEASE: &'static str = "finalize_lease_expires_at";
    const NOW: &'static str = "clock_timestamp()";
    const SEQ: &'static str = "seq";
    const FOR_UPDATE: &'static str = " FOR UPDATE";
    const SKIP_LOCKED: &'static str = " FOR UPDATE OF claim SKIP LOCKED";
    // Locks the launch's counter row until commit.
    const NEXT_VERSION: &'static str =
        "INSERT INTO launch_versions (launch, last_version) VALUES ($1, 1) \
         ON CONFLICT (launch) DO UPDATE SET last_version = launch_versions.last_version + 1 \
         RETURNING last_version AS version";

    const SIZE_BYTES: &'static str = "SELECT pg_database_size(current_database()) AS n";
    // An advisory lock keyed by the launch (its 64-bit text hash, in a
    // key space of its own), held to the end of the transaction.
    const LOCK_LAUNCH_QUEUE: Option<&'static str> =
        Some("SELECT pg_advisory_xact_lock(hashtextextended('chango.launch-queue:' || $1, 0))");
    const MIGRATIONS: &'static [(i64, &'static str, &'static str)] = MIGRATIONS;
    const ONLINE_BACKUP: Option<&'static str> = None;

    fn lease_until(ms: i64) -> String {
        format!("(clock_timestamp() + interval '{ms} milliseconds')")
    }

    async fn insert_cases(
        conn: &mut PgConnection,
        set: &str,
        cases: &[McCase],
    ) -> sqlx::Result<u64> {
        let indices: Vec<i64> = cases.iter().map(|c| i64::from(c.index)).collect();
        let outcomes: Vec<&str> = cases.iter().map(|c| c.outcome.as_str()).collect();
        let done = sqlx::query(
            "INSERT INTO mc_cases (set_id, case_index, outcome) \
             SELECT $1, i, o FROM UNNEST($2::bigint[], $3::text[]) AS t (i, o) \
             ON CONFLICT (set_id, case_index) DO NOTHING",
        )
        .bind(set)
        .bind(&indices)
        .bind(&outcomes)
        .execute(conn)
        .await?;
        Ok(done.rows_affected())
    }
}

impl RowsAffected for PgQueryResult {
    fn rows_affected(&self) -> u64 {
        PgQueryResult::rows_affected(self)
    }
}

/// Credentials never go to logs: the URL without its password.
pub fn redacted(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s => {
            let userinfo = &url[s + 3..at];
            let user = userinfo.split(':').next().unwrap_or("");
            format!("{}{}@{}", &url[..s + 3], user, &url[at + 1..])
        }
        _ => url.to_string(),
    }
}

impl SqlStore<PgDialect> {
    /// Connect a pool to `url` and run the migrations.
    pub async fn connect(url: &str, options: StoreOptions) -> StoreResult<PgStore> {
        let shown = redacted(url);
        let connect = url
            .parse::<PgConnectOptions>()
            .with_context(|| format!("database_url {shown:?}"))?
            .options([("statement_timeout", STATEMENT_TIMEOUT)]);
        let pool = PgPoolOptions::new()
            .max_connections(POOL_SIZE)
            .after_release(|conn, _| Box::pin(sql::reusable(conn)))
            .acquire_timeout(ACQUIRE_TIMEOUT)
            .connect_with(connect)
            .await
            .with_context(|| format!("connecting to the database {shown:?}"))?;
        sql::migrator(MIGRATIONS)
            .run(&pool)
            .await
            .with_context(|| format!("running the migrations on {shown:?}"))?;
        let store = SqlStore::new(pool, options);
        store.fill_selection_chain().await?;
        Ok(store)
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
