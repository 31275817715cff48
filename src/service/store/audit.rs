//! `chango verify`: every stored record re-checked against the SHA-256 it
//! stores, read past the service (no migration run, SQLite opened
//! read-only), stopping at the first mismatch. In this order:
//!
//! 1. versions, by launch and number: the SHA-256 of the stored CSV equals
//!    the stored `sha256`;
//! 2. engine-out fits, assessments and statistical checks, by launch and
//!    age: the `chi_table_sha256` each stores equals the SHA-256 of the
//!    CSV of the version it names (an assessment's body, where it names a
//!    table hash, says the same);
//! 3. the selection log, by launch and seq: numbers 1..n, each entry's
//!    table hash that of its version, its `prev_sha256` the entry before's
//!    `entry_sha256` (64 zeros for the first), and its `entry_sha256` the
//!    SHA-256 of its canonical bytes (`chain`).

use std::collections::HashMap;
use std::fmt;
use std::str::FromStr;
use std::time::Duration;

use anyhow::Context;
use sha2::{Digest, Sha256};
use sqlx::postgres::PgPoolOptions;
use sqlx::sqlite::{SqliteConnectOptions, SqlitePoolOptions};
use sqlx::{Database, Encode, Executor, IntoArguments, Type};

use super::chain;
use super::sql::{selection_of, Cells, Conn, Dialect, SqlStore, SELECTION_COLUMNS};
use super::{normalize_url, Backend, PgStore, SqliteStore, Store, StoreOptions, StoreResult};

/// The first record found not to match what it stores.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mismatch {
    /// `version`, `engine_out_fit`, `assessment`, `statistical_check` or
    /// `selection`.
    pub kind: &'static str,
    /// Launch id.
    pub launch: String,
    /// The record: a version number, an id, or a selection's seq.
    pub id: String,
    /// What was compared.
    pub what: String,
    /// What the record stores.
    pub expected: String,
    /// What was found (recomputed, or read where the record points).
    pub found: String,
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let id = match self.kind {
            "version" => format!("version {}", self.id),
            "selection" => format!("seq {}", self.id),
            _ => format!("id {}", self.id),
        };
        write!(
            f,
            "{} of launch {:?}, {id}: {}: expected {}, found {}",
            self.kind, self.launch, self.what, self.expected, self.found
        )
    }
}

impl std::error::Error for Mismatch {}

/// What a clean audit checked.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct AuditCounts {
    /// Launches with a version or a selection.
    pub launches: usize,
    /// Versions re-hashed.
    pub versions: usize,
    /// Engine-out fits checked.
    pub fits: usize,
    /// Assessments checked.
    pub assessments: usize,
    /// Statistical checks checked.
    pub protections: usize,
    /// Selection log entries whose chain link was checked.
    pub selections: usize,
}

impl fmt::Display for AuditCounts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} launches, {} versions, {} engine-out fits, {} assessments, {} statistical checks, \
             {} selections (chain intact)",
            self.launches,
            self.versions,
            self.fits,
            self.assessments,
            self.protections,
            self.selections
        )
    }
}

/// Lower-case hex SHA-256 (as versions store it).
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Open the database `url` names without migrating it (SQLite read-only),
/// check its schema is this binary's, and audit it: the counts, or the
/// first mismatch.
pub async fn audit_url(url: &str) -> StoreResult<Result<AuditCounts, Mismatch>> {
    match Backend::of_url(url) {
        Some(Backend::Sqlite) => {
            let url = normalize_url(url);
            let connect = SqliteConnectOptions::from_str(&url)
                .with_context(|| format!("database_url {url:?}"))?
                .read_only(true)
                .create_if_missing(false)
                .busy_timeout(Duration::from_secs(2));
            let pool = SqlitePoolOptions::new()
                .max_connections(1)
                .connect_with(connect)
                .await
                .with_context(|| format!("opening {url:?} read-only"))?;
            let store: SqliteStore = SqlStore::new(pool, StoreOptions::default());
            let r = checked(&store).await.map_err(|e| locked_hint(e, &url));
            store.close().await;
            r
        }
        Some(Backend::Postgres) => {
            let pool = PgPoolOptions::new()
                .max_connections(2)
                .acquire_timeout(Duration::from_secs(10))
                .connect(url)
                .await
                .context("connecting to the PostgreSQL database")?;
            let store: PgStore = SqlStore::new(pool, StoreOptions::default());
            let r = checked(&store).await;
            store.close().await;
            r
        }
        None => anyhow::bail!("{url:?}: must be postgres://…, sqlite://… or a file path"),
    }
}

/// A file the service holds (it keeps SQLite files in exclusive locking
/// mode) cannot be read by another process: say what to do.
fn locked_hint(e: anyhow::Error, url: &str) -> anyhow::Error {
    if format!("{e:#}").contains("database is locked") {
        e.context(format!(
            "{url} is held by a running `chango serve` (SQLite files are opened in exclusive \
             locking mode): back it up through the service (`chango backup BACKUP.db`) and \
             verify the backup"
        ))
    } else {
        e
    }
}

async fn checked<D: Dialect>(store: &SqlStore<D>) -> StoreResult<Result<AuditCounts, Mismatch>>
where
    SqlStore<D>: Store,
    for<'c> &'c mut Conn<D>: Executor<'c, Database = D::DB>,
    for<'q> <D::DB as Database>::Arguments<'q>: IntoArguments<'q, D::DB>,
    for<'q> &'q str: Encode<'q, D::DB> + Type<D::DB>,
    for<'q> i64: Encode<'q, D::DB> + Type<D::DB>,
{
    let schema = store.schema_version().await?;
    let expected = store.schema_expected();
    if schema != Some(expected) {
        anyhow::bail!(
            "the database's schema is at migration {}, this binary's is {expected}: verify it with \
             the chango that wrote it, or start this one's `chango serve` on a copy first (it migrates)",
            schema.map_or("none".to_string(), |v| v.to_string())
        );
    }
    store.audit().await
}

impl<D: Dialect> SqlStore<D>
where
    for<'c> &'c mut Conn<D>: Executor<'c, Database = D::DB>,
    for<'q> <D::DB as Database>::Arguments<'q>: IntoArguments<'q, D::DB>,
    for<'q> &'q str: Encode<'q, D::DB> + Type<D::DB>,
    for<'q> i64: Encode<'q, D::DB> + Type<D::DB>,
{
    /// Every check of the module, in its order; the first mismatch ends it.
    pub async fn audit(&self) -> StoreResult<Result<AuditCounts, Mismatch>> {
        let mut counts = AuditCounts::default();
        let mut launches = std::collections::BTreeSet::new();
        // (launch, version) -> SHA-256 of its CSV, recomputed.
        let mut tables: HashMap<(String, i64), String> = HashMap::new();
        let keys = sqlx::query("SELECT launch, version FROM versions ORDER BY launch, version")
            .fetch_all(&self.pool)
            .await?;
        for key in keys {
            let (launch, version) = (key.text("launch")?, key.int("version")?);
            // One version's CSV at a time: a 33 000-level table is 1 MB.
            let row =
                sqlx::query("SELECT csv, sha256 FROM versions WHERE launch = $1 AND version = $2")
                    .bind(launch.as_str())
                    .bind(version)
                    .fetch_one(&self.pool)
                    .await?;
            let stored = row.text("sha256")?;
            let found = sha256_hex(row.text("csv")?.as_bytes());
            if found != stored {
                return Ok(Err(Mismatch {
                    kind: "version",
                    launch,
                    id: version.to_string(),
                    what: "the SHA-256 of the stored CSV".into(),
                    expected: stored,
                    found,
                }));
            }
            counts.versions += 1;
            launches.insert(launch.clone());
            tables.insert((launch, version), found);
        }
        let table_of = |launch: &str, version: i64| {
            tables
                .get(&(launch.to_string(), version))
                .cloned()
                .unwrap_or_else(|| format!("no version {version}"))
        };

        for (kind, table, order) in [
            (
                "engine_out_fit",
                "engine_out_fits",
                "launch, created_at, id",
            ),
            ("assessment", "assessments", "launch, created_at, id"),
            ("statistical_check", "protections", "launch, created_at, id"),
        ] {
            let body = if table == "assessments" { ", body" } else { "" };
            let sql = format!(
                "SELECT id, launch, version, chi_table_sha256{body} FROM {table} ORDER BY {order}"
            );
            let rows = sqlx::query(&sql).fetch_all(&self.pool).await?;
            for row in rows {
                let launch = row.text("launch")?;
                let id = row.text("id")?;
                let stored = row.text("chi_table_sha256")?;
                let found = table_of(&launch, row.int("version")?);
                if found != stored {
                    return Ok(Err(Mismatch {
                        kind,
                        launch,
                        id,
                        what: format!(
                            "the table SHA-256 it stores against the SHA-256 of version {}'s CSV",
                            row.int("version")?
                        ),
                        expected: stored,
                        found,
                    }));
                }
                if !body.is_empty() {
                    let text = row.text("body")?;
                    let in_body = serde_json::from_str::<serde_json::Value>(&text)
                        .ok()
                        .and_then(|v| v["chi_table_sha256"].as_str().map(str::to_string));
                    if let Some(in_body) = in_body {
                        if in_body != stored {
                            return Ok(Err(Mismatch {
                                kind,
                                launch,
                                id,
                                what: "the table SHA-256 its body names".into(),
                                expected: stored,
                                found: in_body,
                            }));
                        }
                    }
                }
                match kind {
                    "engine_out_fit" => counts.fits += 1,
                    "assessment" => counts.assessments += 1,
                    _ => counts.protections += 1,
                }
            }
        }

        let sql = format!("SELECT {SELECTION_COLUMNS} FROM selections ORDER BY launch, seq");
        let rows = sqlx::query(&sql).fetch_all(&self.pool).await?;
        let mut last: Option<(String, i64, String)> = None;
        for row in &rows {
            let e = selection_of(row)?;
            let (want_seq, want_prev) = match &last {
                Some((l, seq, h)) if *l == e.launch => (seq + 1, h.clone()),
                _ => (1, chain::GENESIS.to_string()),
            };
            let fail = |what: &str, expected: String, found: String| Mismatch {
                kind: "selection",
                launch: e.launch.clone(),
                id: e.seq.to_string(),
                what: what.to_string(),
                expected,
                found,
            };
            if e.seq != want_seq {
                return Ok(Err(fail(
                    "the log's numbering (an entry missing before it)",
                    format!("seq {want_seq}"),
                    format!("seq {}", e.seq),
                )));
            }
            let table = table_of(&e.launch, e.version);
            if table != e.chi_table_sha256 {
                return Ok(Err(fail(
                    &format!(
                        "the table SHA-256 it stores against the SHA-256 of version {}'s CSV",
                        e.version
                    ),
                    e.chi_table_sha256.clone(),
                    table,
                )));
            }
            if e.entry_sha256.is_empty() {
                return Ok(Err(fail(
                    "entry_sha256 against the SHA-256 of its canonical bytes",
                    "none (an entry from before the chain that no start has filled)".into(),
                    chain::entry_sha256(&chain::EntryFields {
                        prev_sha256: &want_prev,
                        ..chain::EntryFields::of(&e)
                    }),
                )));
            }
            if e.prev_sha256 != want_prev {
                return Ok(Err(fail(
                    "prev_sha256 against the entry before's entry_sha256",
                    e.prev_sha256.clone(),
                    want_prev,
                )));
            }
            let recomputed = chain::entry_sha256(&chain::EntryFields::of(&e));
            if recomputed != e.entry_sha256 {
                return Ok(Err(fail(
                    "entry_sha256 against the SHA-256 of its canonical bytes",
                    e.entry_sha256.clone(),
                    recomputed,
                )));
            }
            counts.selections += 1;
            launches.insert(e.launch.clone());
            last = Some((e.launch.clone(), e.seq, e.entry_sha256.clone()));
        }
        counts.launches = launches.len();
        Ok(Ok(counts))
    }
}
