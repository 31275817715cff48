//! A fresh PostgreSQL database for a test: `chango_test_<pid>_<n>`, created
//! through the server's `test` database (or `CHANGO_TEST_POSTGRES_URL`) and
//! dropped when the guard goes.
//!
//! When PostgreSQL is expected (`CI=true` or `CHANGO_REQUIRE_POSTGRES=1`)
//! and cannot be reached, the test fails; otherwise it prints why the
//! PostgreSQL half was skipped and goes on with SQLite alone.

use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use sqlx::{Connection, PgConnection};

/// The server and database to create test databases through.
pub const DEFAULT_URL: &str = "postgres://postgres@127.0.0.1:5432/test";

static NEXT: AtomicU32 = AtomicU32::new(0);

/// `CHANGO_TEST_POSTGRES_URL`, or [`DEFAULT_URL`].
pub fn admin_url() -> String {
    std::env::var("CHANGO_TEST_POSTGRES_URL")
        .ok()
        .filter(|v| !v.trim().is_empty())
        .unwrap_or_else(|| DEFAULT_URL.to_string())
}

/// Must the PostgreSQL tests run (CI)?
pub fn required() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
        || std::env::var("CHANGO_REQUIRE_POSTGRES").is_ok_and(|v| v == "1")
}

/// Whether the server at `admin` answers (within 5 s).
pub async fn reachable(admin: &str) -> Result<(), String> {
    let c = connect_admin(admin).await?;
    let _ = c.close().await;
    Ok(())
}

/// `url` with its database name replaced by `db`.
pub fn with_database(url: &str, db: &str) -> String {
    let scheme_end = url.find("://").map(|i| i + 3).unwrap_or(0);
    let (base, query) = match url.find('?') {
        Some(q) => (&url[..q], &url[q..]),
        None => (url, ""),
    };
    let host_end = base[scheme_end..]
        .find('/')
        .map(|i| scheme_end + i)
        .unwrap_or(base.len());
    format!("{}/{db}{query}", &base[..host_end])
}

/// A database of this test run, dropped (with its connections) on drop.
pub struct PgDb {
    /// Its URL.
    pub url: String,
    name: String,
    admin: String,
}

async fn connect_admin(admin: &str) -> Result<PgConnection, String> {
    match tokio::time::timeout(Duration::from_secs(5), PgConnection::connect(admin)).await {
        Ok(Ok(c)) => Ok(c),
        Ok(Err(e)) => Err(e.to_string()),
        Err(_) => Err("no answer within 5 s".to_string()),
    }
}

impl PgDb {
    /// A fresh database, or `None` (after a skip message) when PostgreSQL
    /// is unreachable and not required. `what` names the test in the message.
    pub async fn create(what: &str) -> Option<PgDb> {
        let admin = admin_url();
        let mut conn = match connect_admin(&admin).await {
            Ok(c) => c,
            Err(e) if required() => panic!(
                "PostgreSQL is required here (CI=true or CHANGO_REQUIRE_POSTGRES=1) but {admin} \
                 cannot be reached: {e}"
            ),
            Err(e) => {
                eprintln!(
                    "SKIPPED the PostgreSQL part of {what}: cannot reach {admin} ({e}). Start a \
                     server or set CHANGO_TEST_POSTGRES_URL (see the README); \
                     CHANGO_REQUIRE_POSTGRES=1 makes this a failure."
                );
                return None;
            }
        };
        drop_stale(&mut conn).await;
        let name = format!(
            "chango_test_{}_{}",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::SeqCst)
        );
        sqlx::query(&format!("CREATE DATABASE {name}"))
            .execute(&mut conn)
            .await
            .unwrap_or_else(|e| panic!("CREATE DATABASE {name} through {admin}: {e}"));
        let _ = conn.close().await;
        Some(PgDb {
            url: with_database(&admin, &name),
            name,
            admin,
        })
    }
}

/// Drop test databases whose test process is gone (a run killed before
/// its guards dropped them).
async fn drop_stale(conn: &mut PgConnection) {
    let names: Vec<String> = sqlx::query_scalar(
        "SELECT datname FROM pg_database WHERE datname LIKE 'chango\\_test\\_%'",
    )
    .fetch_all(&mut *conn)
    .await
    .unwrap_or_default();
    for name in names {
        let pid = name.split('_').nth(2).and_then(|p| p.parse::<u32>().ok());
        if let Some(pid) = pid {
            if pid != std::process::id() && !std::path::Path::new(&format!("/proc/{pid}")).exists()
            {
                let _ = sqlx::query(&format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
                    .execute(&mut *conn)
                    .await;
            }
        }
    }
}

impl Drop for PgDb {
    fn drop(&mut self) {
        let admin = self.admin.clone();
        let name = self.name.clone();
        // A runtime of its own: drop may run inside or outside a runtime.
        let _ = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("runtime");
            rt.block_on(async move {
                if let Ok(mut c) = connect_admin(&admin).await {
                    if let Err(e) =
                        sqlx::query(&format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
                            .execute(&mut c)
                            .await
                    {
                        eprintln!("could not drop the test database {name}: {e}");
                    }
                    let _ = c.close().await;
                }
            });
        })
        .join();
    }
}
