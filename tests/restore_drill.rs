//! The restore drill (issue 25), on SQLite and on PostgreSQL: a real
//! `chango serve` on a loopback port 0, designs posted and selected,
//! `chango backup` run while a design runs, the backup restored into a
//! fresh file or database, `chango verify` passing on it and every
//! version's CSV SHA-256 in the copy equal to the SHA-256 of the CSV the
//! original serves over HTTP; then one byte of a stored table changed by
//! hand in the copy (its trigger dropped first: the copy, not the
//! service, is tampered with), and `chango verify` must exit 1 naming that
//! version with the stored hash and the hash of the changed CSV. Every
//! server is killed by its pid when its guard drops.
//!
//! The PostgreSQL half needs a server (`common::pg`) and `pg_dump` and
//! `pg_restore`; without them it prints "NOT RUN" and why, unless
//! `CHANGO_REQUIRE_POSTGRES=1` (or `CI=true`), which makes that a failure.

mod common;

use std::process::{Command, Output};
use std::time::{Duration, Instant};

use common::child::Server;
use common::pg::{self, PgDb};
use serde_json::{json, Value};
use sqlx::{Connection, Row};

const LAUNCH: &str = "DRILL";

fn chango(args: &[&str], env: &[(&str, String)]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_chango"));
    cmd.args(args)
        .env_clear()
        .env("PATH", std::env::var("PATH").unwrap_or_default());
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().expect("chango runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

async fn post(client: &reqwest::Client, url: &str, body: &Value) -> (u16, Value) {
    let r = client.post(url).json(body).send().await.unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

async fn get_json(client: &reqwest::Client, url: &str) -> Value {
    client.get(url).send().await.unwrap().json().await.unwrap()
}

/// Poll a job until `done(state)` (at most `limit`); its last view.
async fn wait_state(
    client: &reqwest::Client,
    base: &str,
    id: &str,
    limit: Duration,
    done: impl Fn(&str) -> bool,
) -> Value {
    let deadline = Instant::now() + limit;
    loop {
        let v = get_json(client, &format!("{base}/v1/jobs/{id}")).await;
        if done(v["state"].as_str().unwrap_or("")) {
            return v;
        }
        assert!(Instant::now() < deadline, "job {id}: {v}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Post a design and return its job id.
async fn post_design(client: &reqwest::Client, base: &str, body: &Value) -> String {
    let (status, job) = post(
        client,
        &format!("{base}/v1/launches/{LAUNCH}/designs"),
        body,
    )
    .await;
    assert_eq!(status, 202, "{job}");
    job["id"].as_str().unwrap().to_string()
}

/// On the running service: two designs and two selections (a chain of
/// two entries), then a slow third design, left running; its job id.
async fn designs_and_a_running_one(client: &reqwest::Client, base: &str) -> String {
    for b in ["B-1", "B-2"] {
        let id = post_design(client, base, &common::design_body(b)).await;
        let done = wait_state(client, base, &id, Duration::from_secs(300), |s| {
            s != "queued" && s != "running"
        })
        .await;
        assert_eq!(done["state"], "succeeded", "{done}");
    }
    for v in [1, 2] {
        let (status, sel) = post(
            client,
            &format!("{base}/v1/launches/{LAUNCH}/selection"),
            &json!({ "version": v, "note": "restore drill", "confirm": "no-go" }),
        )
        .await;
        assert_eq!(status, 201, "{sel}");
    }
    let id = post_design(client, base, &common::slow_body("B-3")).await;
    wait_state(client, base, &id, Duration::from_secs(120), |s| {
        s != "queued"
    })
    .await;
    id
}

/// version number -> SHA-256 of the CSV the original service serves.
async fn served_csv_hashes(client: &reqwest::Client, base: &str, versions: &[i64]) -> Vec<String> {
    let mut out = Vec::new();
    for v in versions {
        let r = client
            .get(format!(
                "{base}/v1/launches/{LAUNCH}/chi-tables/{v}?format=csv"
            ))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
        out.push(common::sha256_hex(&r.bytes().await.unwrap()));
    }
    out
}

/// `chango verify` passes, with the counts it must have seen.
fn verify_passes(url: &str, versions: usize) {
    let out = chango(&["verify", "--database-url", url], &[]);
    let stdout = text(&out.stdout);
    assert!(
        out.status.success(),
        "verify failed on the restored copy: {stdout}{}",
        text(&out.stderr)
    );
    eprintln!("DRILL {}", stdout.trim());
    assert!(stdout.starts_with("verify: ok: 1 launches, "), "{stdout}");
    assert!(
        stdout.contains(&format!(" {versions} versions")),
        "{stdout}"
    );
    assert!(stdout.contains(" 2 selections (chain intact)"), "{stdout}");
}

/// `chango verify` exits 1 naming version `v` with `stored` expected and
/// `found` found.
fn verify_names(url: &str, v: i64, stored: &str, found: &str) {
    let out = chango(&["verify", "--database-url", url], &[]);
    let stderr = text(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(1),
        "verify must fail: {stderr}{}",
        text(&out.stdout)
    );
    let want = format!(
        "verify: MISMATCH: version of launch \"{LAUNCH}\", version {v}: the SHA-256 of the stored \
         CSV: expected {stored}, found {found}"
    );
    assert_eq!(stderr.trim(), want);
}

/// The CSV with one byte changed: the last digit of its second line.
fn one_byte_changed(csv: &str) -> String {
    let mut bytes = csv.as_bytes().to_vec();
    let second = csv.find('\n').unwrap() + 1;
    let end = second + csv[second..].find('\n').unwrap();
    let at = (second..end)
        .rev()
        .find(|&i| bytes[i].is_ascii_digit())
        .unwrap();
    bytes[at] = if bytes[at] == b'1' { b'2' } else { b'1' };
    String::from_utf8(bytes).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sqlite_backup_while_designing_restores_and_verifies() {
    let dir = tempfile::tempdir().unwrap();
    let missions = dir.path().join("missions");
    common::write_slow_mission(&missions);
    let db = dir.path().join("chango.db");
    let server = Server::spawn(&[
        ("CHANGO_DATABASE_URL", db.display().to_string()),
        ("CHANGO_MISSION_DIR", missions.display().to_string()),
        ("CHANGO_WORKERS", "1".into()),
    ]);
    let base = server.base.clone();
    let client = reqwest::Client::new();
    let running = designs_and_a_running_one(&client, &base).await;

    // The backup, while the third design runs: the service holds the file
    // (exclusive locking), so `chango backup` finds it locked and asks the
    // service at the settings' listen address.
    let backup = dir.path().join("backups").join("drill.db");
    std::fs::create_dir_all(backup.parent().unwrap()).unwrap();
    let before = get_json(&client, &format!("{base}/v1/jobs/{running}")).await;
    assert_eq!(before["state"], "running", "{before}");
    let out = chango(
        &["backup", backup.to_str().unwrap()],
        &[
            ("CHANGO_DATABASE_URL", db.display().to_string()),
            (
                "CHANGO_LISTEN",
                base.trim_start_matches("http://").to_string(),
            ),
        ],
    );
    assert!(
        out.status.success(),
        "backup: {}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    assert!(
        text(&out.stderr).contains("is held by a running chango serve; asking it at"),
        "{}",
        text(&out.stderr)
    );
    let said = text(&out.stdout);
    eprintln!("DRILL {}", said.trim());
    assert!(said.contains("through the service at"), "{said}");
    let sha_said = said
        .split("sha256 ")
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap();
    assert_eq!(
        common::sha256_hex(&std::fs::read(&backup).unwrap()),
        sha_said
    );
    let leftovers: Vec<_> = std::fs::read_dir(backup.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        leftovers.len(),
        1,
        "only the backup, no partial file: {leftovers:?}"
    );

    // The design went on and finished on the original.
    let done = wait_state(&client, &base, &running, Duration::from_secs(600), |s| {
        s != "queued" && s != "running"
    })
    .await;
    assert_eq!(done["state"], "succeeded", "{done}");

    // Restore: the backup file copied to a fresh path.
    let restored = dir.path().join("restored.db");
    std::fs::copy(&backup, &restored).unwrap();
    let url = format!("sqlite://{}", restored.display());
    verify_passes(restored.to_str().unwrap(), 2);

    let mut c = sqlx::SqliteConnection::connect(&url).await.unwrap();
    let rows =
        sqlx::query("SELECT version, csv, sha256 FROM versions WHERE launch = $1 ORDER BY version")
            .bind(LAUNCH)
            .fetch_all(&mut c)
            .await
            .unwrap();
    let numbers: Vec<i64> = rows.iter().map(|r| r.get("version")).collect();
    assert_eq!(
        numbers,
        vec![1, 2],
        "the backup holds the versions stored when it was taken"
    );
    let served = served_csv_hashes(&client, &base, &numbers).await;
    for (row, served) in rows.iter().zip(&served) {
        let csv: String = row.get("csv");
        assert_eq!(
            &common::sha256_hex(csv.as_bytes()),
            served,
            "version {}",
            row.get::<i64, _>("version")
        );
    }

    // One byte of version 2's table changed by hand in the copy.
    let csv: String = rows[1].get("csv");
    let stored: String = rows[1].get("sha256");
    let changed = one_byte_changed(&csv);
    assert_eq!(changed.len(), csv.len());
    sqlx::query("DROP TRIGGER versions_are_immutable")
        .execute(&mut c)
        .await
        .unwrap();
    sqlx::query("UPDATE versions SET csv = $1 WHERE launch = $2 AND version = 2")
        .bind(&changed)
        .bind(LAUNCH)
        .execute(&mut c)
        .await
        .unwrap();
    c.close().await.unwrap();
    verify_names(&url, 2, &stored, &common::sha256_hex(changed.as_bytes()));

    // A second restore, its selection log's first entry changed by hand:
    // verify names that entry (the chain no longer holds).
    let second = dir.path().join("restored-2.db");
    std::fs::copy(&backup, &second).unwrap();
    let url2 = format!("sqlite://{}", second.display());
    let mut c = sqlx::SqliteConnection::connect(&url2).await.unwrap();
    sqlx::query("DROP TRIGGER selections_are_immutable")
        .execute(&mut c)
        .await
        .unwrap();
    sqlx::query("UPDATE selections SET note = 'restore drilled' WHERE launch = $1 AND seq = 1")
        .bind(LAUNCH)
        .execute(&mut c)
        .await
        .unwrap();
    c.close().await.unwrap();
    let out = chango(&["verify", "--database-url", &url2], &[]);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.starts_with(&format!(
            "verify: MISMATCH: selection of launch \"{LAUNCH}\", seq 1: entry_sha256 against the \
             SHA-256 of its canonical bytes: expected "
        )),
        "{stderr}"
    );

    let status = server.terminate();
    assert!(status.success(), "{status:?}");
}

/// Whether a tool is on PATH.
fn have(tool: &str) -> bool {
    Command::new(tool)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_backup_while_designing_restores_and_verifies() {
    const WHAT: &str = "restore_drill::postgres_backup_while_designing_restores_and_verifies";
    if !(have("pg_dump") && have("pg_restore")) {
        assert!(
            !pg::required(),
            "pg_dump and pg_restore are required here (CHANGO_REQUIRE_POSTGRES=1 or CI=true)"
        );
        eprintln!("NOT RUN: {WHAT}: pg_dump or pg_restore is not installed (postgresql-client)");
        return;
    }
    let Some(original) = PgDb::create(WHAT).await else {
        eprintln!("NOT RUN: {WHAT}: no PostgreSQL server (see above)");
        return;
    };
    let copy = PgDb::create(WHAT)
        .await
        .expect("a second database on the same server");
    let dir = tempfile::tempdir().unwrap();
    let missions = dir.path().join("missions");
    common::write_slow_mission(&missions);
    let server = Server::spawn(&[
        ("CHANGO_DATABASE_URL", original.url.clone()),
        ("CHANGO_MISSION_DIR", missions.display().to_string()),
        ("CHANGO_WORKERS", "1".into()),
    ]);
    let base = server.base.clone();
    let client = reqwest::Client::new();
    let running = designs_and_a_running_one(&client, &base).await;

    let dump = dir.path().join("drill.dump");
    let before = get_json(&client, &format!("{base}/v1/jobs/{running}")).await;
    assert_eq!(before["state"], "running", "{before}");
    let out = chango(
        &[
            "backup",
            dump.to_str().unwrap(),
            "--database-url",
            &original.url,
        ],
        &[],
    );
    assert!(
        out.status.success(),
        "backup: {}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    eprintln!("DRILL {}", text(&out.stdout).trim());
    assert!(
        text(&out.stdout).contains("(pg_dump --format=custom)"),
        "{}",
        text(&out.stdout)
    );

    // Restore into the fresh, empty database.
    let restore = Command::new("pg_restore")
        .args(["--no-owner", "--exit-on-error", "--dbname", &copy.url])
        .arg(&dump)
        .output()
        .unwrap();
    assert!(
        restore.status.success(),
        "pg_restore: {}",
        text(&restore.stderr)
    );
    verify_passes(&copy.url, 2);

    let mut c = sqlx::PgConnection::connect(&copy.url).await.unwrap();
    let rows =
        sqlx::query("SELECT version, csv, sha256 FROM versions WHERE launch = $1 ORDER BY version")
            .bind(LAUNCH)
            .fetch_all(&mut c)
            .await
            .unwrap();
    let numbers: Vec<i64> = rows.iter().map(|r| r.get("version")).collect();
    assert_eq!(numbers, vec![1, 2]);
    let served = served_csv_hashes(&client, &base, &numbers).await;
    for (row, served) in rows.iter().zip(&served) {
        let csv: String = row.get("csv");
        assert_eq!(&common::sha256_hex(csv.as_bytes()), served);
    }
    let csv: String = rows[0].get("csv");
    let stored: String = rows[0].get("sha256");
    let changed = one_byte_changed(&csv);
    sqlx::query("ALTER TABLE versions DISABLE TRIGGER USER")
        .execute(&mut c)
        .await
        .unwrap();
    sqlx::query("UPDATE versions SET csv = $1 WHERE launch = $2 AND version = 1")
        .bind(&changed)
        .bind(LAUNCH)
        .execute(&mut c)
        .await
        .unwrap();
    c.close().await.unwrap();
    verify_names(
        &copy.url,
        1,
        &stored,
        &common::sha256_hex(changed.as_bytes()),
    );

    let _ = wait_state(&client, &base, &running, Duration::from_secs(600), |s| {
        s != "queued" && s != "running"
    })
    .await;
    let status = server.terminate();
    assert!(status.success(), "{status:?}");
}

/// `POST /v1/backup` with auth on: a reader is refused (403), nothing
/// written; a designer gets the whole database, an SQLite file whose
/// SHA-256 is the one in `X-Chango-Backup-Sha256` and which holds the
/// service's version; no copy is left in the temporary folder.
#[tokio::test]
async fn the_backup_route_is_for_designers_and_sends_the_whole_database() {
    let app = common::designed_app_with_tokens().await;
    let r = app
        .client
        .post(app.url("/v1/backup"))
        .bearer_auth(common::READER)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
    let before: Vec<_> = std::fs::read_dir(std::env::temp_dir())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with("chango-backup-")
        })
        .map(|e| e.file_name())
        .collect();
    let r = app
        .client
        .post(app.url("/v1/backup"))
        .bearer_auth(common::DESIGNER)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "application/vnd.sqlite3");
    let claimed = r.headers()["x-chango-backup-sha256"]
        .to_str()
        .unwrap()
        .to_string();
    let body = r.bytes().await.unwrap();
    assert_eq!(common::sha256_hex(&body), claimed);
    assert_eq!(&body[..16], b"SQLite format 3\0");
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("copy.db");
    std::fs::write(&copy, &body).unwrap();
    let mut c = sqlx::SqliteConnection::connect(&format!("sqlite://{}", copy.display()))
        .await
        .unwrap();
    let sha: String = sqlx::query_scalar("SELECT sha256 FROM versions WHERE version = 1")
        .fetch_one(&mut c)
        .await
        .unwrap();
    c.close().await.unwrap();
    let (_, v) = app.get_json("/v1/launches/L/chi-tables/1").await;
    assert_eq!(v["chi_table_sha256"].as_str(), Some(sha.as_str()), "{v}");
    let after: Vec<_> = std::fs::read_dir(std::env::temp_dir())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with("chango-backup-")
        })
        .map(|e| e.file_name())
        .collect();
    assert_eq!(after.len(), before.len(), "the service's copy is deleted");
    app.stop().await;
}
