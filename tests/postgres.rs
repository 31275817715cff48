//! Whether the PostgreSQL halves of the suite ran, in `cargo test`'s own
//! summary.
//!
//! The store contract (`store_contract`), two-replica (`replicas`) and
//! dropped-database (`faults`) tests run their PostgreSQL part on a fresh
//! database of the server at `CHANGO_TEST_POSTGRES_URL` (default
//! `postgres://postgres@127.0.0.1:5432/test`). Where no server answers and
//! none is required, they print `SKIPPED …` and run their SQLite part
//! alone, which libtest would count as passed. This test is what says so:
//! its line reads `ignored (NOT RUN: PostgreSQL …)` and the summary counts
//! `1 ignored`. Under `CI=true` or `CHANGO_REQUIRE_POSTGRES=1` an
//! unreachable server fails it (and those tests). With a server it creates
//! and drops a test database the way those tests do, and writes and reads
//! a row in it.
//!
//! Its own harness (libtest-mimic), as `tests/browser.rs`: only a custom
//! harness can decide at run time that a test did not run.

mod common;

use std::process::Command;

use common::pg::{admin_url, required, PgDb};
use libtest_mimic::{Arguments, Completion, Failed, Trial};
use sqlx::Connection;

const TEST: &str = "postgres_halves_ran";

fn main() {
    let args = Arguments::from_args();
    let trials = vec![
        Trial::ignorable_test(TEST, postgres_halves_ran),
        Trial::test(
            "an_unreachable_server_is_reported_as_not_run",
            an_unreachable_server_is_reported_as_not_run,
        ),
    ];
    libtest_mimic::run(&args, trials).exit();
}

fn postgres_halves_ran() -> Result<Completion, Failed> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    rt.block_on(async {
        let admin = admin_url();
        if let Err(e) = common::pg::reachable(&admin).await {
            if required() {
                return Err(format!(
                    "PostgreSQL is required (CI=true or CHANGO_REQUIRE_POSTGRES=1) but {admin} \
                     cannot be reached: {e}"
                )
                .into());
            }
            return Ok(Completion::ignored_with(format!(
                "NOT RUN: PostgreSQL at {admin} cannot be reached ({e}); the PostgreSQL parts \
                 of store_contract, replicas and faults were skipped. Start a server or set \
                 CHANGO_TEST_POSTGRES_URL (README)"
            )));
        }
        let db = PgDb::create(TEST)
            .await
            .ok_or("the server answered, then PgDb::create skipped")?;
        let mut c = sqlx::PgConnection::connect(&db.url)
            .await
            .map_err(|e| format!("{}: {e}", db.url))?;
        sqlx::query("CREATE TABLE t (v TEXT NOT NULL)")
            .execute(&mut c)
            .await
            .map_err(|e| e.to_string())?;
        sqlx::query("INSERT INTO t (v) VALUES ($1)")
            .bind("written")
            .execute(&mut c)
            .await
            .map_err(|e| e.to_string())?;
        let v: String = sqlx::query_scalar("SELECT v FROM t")
            .fetch_one(&mut c)
            .await
            .map_err(|e| e.to_string())?;
        let _ = c.close().await;
        if v != "written" {
            return Err(format!("read back {v:?}").into());
        }
        Ok(Completion::Completed)
    })
}

/// This binary run again against a port nothing listens on: outside CI
/// the run succeeds with the test counted as ignored and the reason in the
/// line; with `CI=true` it fails.
fn an_unreachable_server_is_reported_as_not_run() -> Result<(), Failed> {
    let me = std::env::current_exe().map_err(|e| e.to_string())?;
    // A loopback port that was free a moment ago: nothing answers there.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| e.to_string())?
        .port();
    let run = |ci: bool| {
        let mut c = Command::new(&me);
        c.args(["--exact", TEST, "--test-threads", "1"])
            .env(
                "CHANGO_TEST_POSTGRES_URL",
                format!("postgres://postgres@127.0.0.1:{port}/test"),
            )
            .env_remove("CI")
            .env_remove("CHANGO_REQUIRE_POSTGRES");
        if ci {
            c.env("CI", "true");
        }
        c.output().expect("run the postgres test binary")
    };
    let out = run(false);
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        return Err(format!("without a server outside CI the run must succeed: {stdout}").into());
    }
    for want in [
        "0 passed; 0 failed; 1 ignored",
        "ignored (NOT RUN: PostgreSQL at",
    ] {
        if !stdout.contains(want) {
            return Err(format!("the summary must say `{want}`: {stdout}").into());
        }
    }
    let out = run(true);
    let stdout = String::from_utf8_lossy(&out.stdout);
    if out.status.success() || !stdout.contains("0 passed; 1 failed") {
        return Err(format!("without a server under CI=true the run must fail: {stdout}").into());
    }
    Ok(())
}
