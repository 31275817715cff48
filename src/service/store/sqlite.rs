//! The SQLite backend: one database file in WAL mode, used by one process,
//! migrations embedded in the binary and run at start. The statements are
//! [`SqlStore`]'s; what is SQLite's own:
//!
//! - Exclusive locking mode on one connection. In WAL mode SQLite keeps
//!   the WAL index in the `-shm` file, mapped into memory; when that file
//!   cannot grow (made immutable, a full or failing disk) the next touch of
//!   the map is a SIGBUS that kills the process with nothing logged
//!   (seen with `chattr +i` on the files during a design). With `locking_mode=EXCLUSIVE` the WAL index lives in the
//!   heap and there is no `-shm` map at all, so a file fault is an error
//!   (`SQLITE_IOERR`, `SQLITE_READONLY`), answered 503. The price: the
//!   connection holds the file's lock for good, so the pool has one
//!   connection and no other process may open the file while the service
//!   runs (it gets `database is locked`); one process per file was already
//!   the rule (PostgreSQL is for replicas). Statements are milliseconds and
//!   version bodies are served from memory, so one connection is enough.
//! - One writer at a time: every transaction begins `IMMEDIATE`, taking the
//!   write lock before its first read, so what it reads (the state it
//!   decides on, `max(version)`) stays true to its commit. A claim is one
//!   statement, so no two claims take the same row.
//! - Version numbers: the next is `max(version) + 1` of the launch, read
//!   under that lock; the `(launch, version)` key and `UNIQUE job_id` make
//!   a second number for the same launch or a second version for the same
//!   job impossible.
//! - Leases are Unix milliseconds on this machine's clock.
//! - Versions are never changed: triggers refuse UPDATE and DELETE.

use std::str::FromStr;
use std::time::Duration;

use anyhow::Context;
use async_trait::async_trait;
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteConnection, SqliteJournalMode, SqliteLockingMode,
    SqlitePoolOptions, SqliteQueryResult, SqliteSynchronous,
};
use sqlx::Sqlite;

use super::sql::{self, Dialect, RowsAffected, SqlStore};
use super::{Backend, McCase, StoreOptions, StoreResult};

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
    (
        4,
        "engine out fits",
        include_str!("../../../migrations/sqlite/0004_engine_out_fits.sql"),
    ),
    (
        5,
        "store faults",
        include_str!("../../../migrations/sqlite/0005_store_faults.sql"),
    ),
    (
        6,
        "board",
        include_str!("../../../migrations/sqlite/0006_board.sql"),
    ),
    (
        7,
        "selection guard",
        include_str!("../../../migrations/sqlite/0007_selection_guard.sql"),
    ),
    (
        8,
        "protection",
        include_str!("../../../migrations/sqlite/0008_protection.sql"),
    ),
    (
        9,
        "selection chain",
        include_str!("../../../migrations/sqlite/0009_selection_chain.sql"),
    ),
    (
        10,
        "sessions",
        include_str!("../../../migrations/sqlite/0010_sessions.sql"),
    ),
    (
        12,
        "assessment figures",
        include_str!("../../../migrations/sqlite/0012_assessment_figures.sql"),
    ),
];

/// SQLite's words for [`SqlStore`].
#[derive(Debug, Clone, Copy)]
pub struct SqliteDialect;

/// Jobs and versions in SQLite.
pub type SqliteStore = SqlStore<SqliteDialect>;

#[async_trait]
impl Dialect for SqliteDialect {
    type DB = Sqlite;
    const BACKEND: Backend = Backend::Sqlite;
    const SHARED: bool = false;
    const BEGIN: &'static str = "BEGIN IMMEDIATE";
    const LEASE: &'static str = "lease_expires_ms";
    const FINALIZE_LEASE: &'static str = "finalize_lease_ms";
    const NOW: &'static str = "CAST(unixepoch('subsec') * 1000 AS INTEGER)";
    const SEQ: &'static str = "rowid";
    // The transaction holds the write lock already.
    const FOR_UPDATE: &'static str = "";
    // A claim is one statement, and SQLite runs one writer at a time.
    const SKIP_LOCKED: &'static str = "";
    const NEXT_VERSION: &'static str =
        "SELECT COALESCE(MAX(version), 0) + 1 AS version FROM versions WHERE launch = $1";

    const SIZE_BYTES: &'static str =
        "SELECT page_count * page_size AS n FROM pragma_page_count(), pragma_page_size()";
    // One writer at a time: the single INSERT is serialised already.
    const LOCK_LAUNCH_QUEUE: Option<&'static str> = None;
    const MIGRATIONS: &'static [(i64, &'static str, &'static str)] = MIGRATIONS;
    const ONLINE_BACKUP: Option<&'static str> = Some("VACUUM INTO $1");

    fn lease_until(ms: i64) -> String {
        format!("(CAST(unixepoch('subsec') * 1000 AS INTEGER) + {ms})")
    }

    async fn insert_cases(
        conn: &mut SqliteConnection,
        set: &str,
        cases: &[McCase],
    ) -> sqlx::Result<u64> {
        let mut inserted = 0;
        for c in cases {
            inserted += sqlx::query(
                "INSERT INTO mc_cases (set_id, case_index, outcome) VALUES ($1, $2, $3) \
                 ON CONFLICT (set_id, case_index) DO NOTHING",
            )
            .bind(set)
            .bind(i64::from(c.index))
            .bind(c.outcome.as_str())
            .execute(&mut *conn)
            .await?
            .rows_affected();
        }
        Ok(inserted)
    }
}

impl RowsAffected for SqliteQueryResult {
    fn rows_affected(&self) -> u64 {
        SqliteQueryResult::rows_affected(self)
    }
}

impl SqlStore<SqliteDialect> {
    /// Open (creating if missing) the database at `url`, in WAL mode, and
    /// run the migrations; claims as replica `local`.
    pub async fn connect(url: &str) -> StoreResult<SqliteStore> {
        SqliteStore::connect_with(url, StoreOptions::default()).await
    }

    /// [`SqliteStore::connect`], claiming as `options` says.
    pub async fn connect_with(url: &str, options: StoreOptions) -> StoreResult<SqliteStore> {
        let memory = url.contains(":memory:") || url.contains("mode=memory");
        let exclusive = options.sqlite_exclusive;
        let connect = SqliteConnectOptions::from_str(url)
            .with_context(|| format!("database_url {url:?}"))?
            .create_if_missing(true)
            // Before the journal mode: the WAL index then never leaves the heap.
            .locking_mode(if exclusive {
                SqliteLockingMode::Exclusive
            } else {
                SqliteLockingMode::Normal
            })
            .journal_mode(if memory {
                SqliteJournalMode::Memory
            } else {
                SqliteJournalMode::Wal
            })
            // FULL: a version the service answered 'succeeded' for survives a power cut.
            .synchronous(SqliteSynchronous::Full)
            .foreign_keys(true)
            // Exclusive: only another process can hold the lock (which the
            // rule forbids): tell it soon. Shared: the pool's own writers
            // take turns.
            .busy_timeout(Duration::from_secs(if exclusive { 2 } else { 10 }));
        let pool = SqlitePoolOptions::new()
            // Exclusive locking: one connection holds the file (and an
            // in-memory database exists once per connection anyway).
            .max_connections(if exclusive || memory { 1 } else { 8 })
            .after_release(|conn, _| Box::pin(sql::reusable(conn)))
            .acquire_timeout(Duration::from_secs(10))
            .connect_with(connect)
            .await
            .with_context(|| format!("opening the database {url:?}"))?;
        sql::migrator(MIGRATIONS)
            .run(&pool)
            .await
            .with_context(|| format!("running the migrations on {url:?}"))?;
        let store = SqlStore::new(pool, options);
        store.fill_selection_chain().await?;
        Ok(store)
    }
}
