//! Crash safety: a `chango serve` child is killed with SIGKILL while one
//! design runs and two wait; a new process on the same database finishes
//! every job, with versions 1..3, none lost and none twice. Loopback only;
//! every child is killed by its pid when the test ends, pass or fail.

mod common;

use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::time::{Duration, Instant};

use common::child::Server;
use common::*;
use serde_json::Value;

fn spawn_server(dir: &Path) -> Server {
    Server::spawn(&[
        (
            "CHANGO_DATABASE_URL",
            format!("sqlite://{}", dir.join("chango.db").display()),
        ),
        ("CHANGO_WORKERS", "1".to_string()),
        (
            "CHANGO_MISSION_DIR",
            dir.join("missions").display().to_string(),
        ),
        ("CHANGO_SHUTDOWN_GRACE_S", "30".to_string()),
    ])
}

async fn get(client: &reqwest::Client, url: &str) -> Value {
    client.get(url).send().await.unwrap().json().await.unwrap()
}

async fn wait_state(
    client: &reqwest::Client,
    url: &str,
    done: impl Fn(&str) -> bool,
    limit: Duration,
) -> Value {
    let start = Instant::now();
    loop {
        let job = get(client, url).await;
        if done(job["state"].as_str().unwrap_or("")) {
            return job;
        }
        assert!(start.elapsed() < limit, "{url} still {job} after {limit:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_loses_and_duplicates_nothing() {
    let dir = tempfile::tempdir().unwrap();
    write_slow_mission(&dir.path().join("missions"));
    let client = reqwest::Client::new();
    let limit = Duration::from_secs(240);

    let first = spawn_server(dir.path());
    let post = |base: &str, body: Value| {
        let c = client.clone();
        let url = format!("{base}/v1/launches/crash/designs");
        async move {
            let r = c.post(url).json(&body).send().await.unwrap();
            assert_eq!(r.status(), 202);
            r.json::<Value>().await.unwrap()["id"]
                .as_str()
                .unwrap()
                .to_string()
        }
    };
    let running = post(&first.base, slow_body("K1")).await;
    let waiting = [
        post(&first.base, design_body("K2")).await,
        post(&first.base, design_body("K3")).await,
    ];
    let url = |base: &str, id: &str| format!("{base}/v1/jobs/{id}");
    let r = wait_state(
        &client,
        &url(&first.base, &running),
        |s| s != "queued",
        limit,
    )
    .await;
    assert_eq!(r["state"], "running", "{r}");
    for id in &waiting {
        assert_eq!(get(&client, &url(&first.base, id)).await["state"], "queued");
    }

    let mut first = first;
    first.child.kill().unwrap(); // SIGKILL
    let status = first.child.wait().unwrap();
    assert_eq!(status.signal(), Some(9), "{status:?}");
    drop(first);

    let second = spawn_server(dir.path());
    let mut versions = Vec::new();
    for id in std::iter::once(&running).chain(waiting.iter()) {
        let job = wait_state(
            &client,
            &url(&second.base, id),
            |s| s != "queued" && s != "running",
            limit,
        )
        .await;
        assert_eq!(job["state"], "succeeded", "{job}");
        let expected_attempt = if *id == running { 2 } else { 1 };
        assert_eq!(job["attempt"], expected_attempt, "{job}");
        versions.push(job["version"].as_i64().unwrap());
    }
    let mut sorted = versions.clone();
    sorted.sort();
    assert_eq!(sorted, vec![1, 2, 3], "versions by job: {versions:?}");
    let listing = get(
        &client,
        &format!("{}/v1/launches/crash/chi-tables", second.base),
    )
    .await;
    let listed: Vec<i64> = listing["versions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["version"].as_i64().unwrap())
        .collect();
    assert_eq!(listed, vec![3, 2, 1], "{listing}");
    for v in listing["versions"].as_array().unwrap() {
        let csv = client
            .get(format!(
                "{}{}?format=csv",
                second.base,
                v["url"].as_str().unwrap()
            ))
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        assert_eq!(
            sha256_hex(csv.as_bytes()),
            v["chi_table_sha256"].as_str().unwrap()
        );
    }

    // SIGTERM: a graceful stop, exit status 0.
    let status = second.terminate();
    assert!(status.success(), "{status:?}");
}

/// The shutdown grace of the fit test, s.
const FIT_GRACE_S: u64 = 2;

/// What the exit may take past the grace, s: the flights in the air when
/// the grace runs out (one per thread; a flight of the reference mission
/// takes tens of ms idle), the store's write of the fit given back, and
/// the process's exit, on a shared 2-core machine. Before the fit read the
/// stop between flights, it ran on to its next iteration: 2.9 s past a 5 s
/// grace in the run.
const FIT_EXIT_MARGIN_S: f64 = 1.5;

/// SIGTERM with an engine-out fit running on the only worker: the process
/// exits within the grace plus [`FIT_EXIT_MARGIN_S`], and the fit is given
/// back whole (queued again, no result, no error), never half-written.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_stops_a_running_fit_within_the_grace() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("chango.db");
    let server = Server::spawn(&[
        ("CHANGO_DATABASE_URL", format!("sqlite://{}", db.display())),
        ("CHANGO_WORKERS", "1".to_string()),
        ("CHANGO_SHUTDOWN_GRACE_S", FIT_GRACE_S.to_string()),
    ]);
    let client = reqwest::Client::new();
    let limit = Duration::from_secs(240);
    let r = client
        .post(format!("{}/v1/launches/term/designs", server.base))
        .json(&design_body("T1"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let job: Value = r.json().await.unwrap();
    let job_url = format!("{}/v1/jobs/{}", server.base, job["id"].as_str().unwrap());
    let done = wait_state(
        &client,
        &job_url,
        |s| s == "succeeded" || s == "failed",
        limit,
    )
    .await;
    assert_eq!(done["state"], "succeeded", "{done}");
    // Powell on the default cases: minutes of flights.
    let r = client
        .post(format!(
            "{}/v1/launches/term/chi-tables/1/engine-out-fit",
            server.base
        ))
        .json(&serde_json::json!({ "solver": "powell" }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let fit: Value = r.json().await.unwrap();
    let fit_id = fit["id"].as_str().unwrap().to_string();
    let fit_url = format!("{}/v1/engine-out-fits/{fit_id}", server.base);
    wait_state(&client, &fit_url, |s| s != "queued", limit).await;
    // Into its iterations (past the setup flights).
    tokio::time::sleep(Duration::from_secs(2)).await;
    let f = get(&client, &fit_url).await;
    assert_eq!(f["state"], "running", "{f}");

    let start = Instant::now();
    let status = tokio::task::spawn_blocking(move || server.terminate())
        .await
        .unwrap();
    let exit_s = start.elapsed().as_secs_f64();
    eprintln!("exit {exit_s:.2} s after SIGTERM, grace {FIT_GRACE_S} s");
    assert!(status.success(), "{status:?}");
    assert!(
        exit_s < FIT_GRACE_S as f64 + FIT_EXIT_MARGIN_S,
        "exit took {exit_s:.2} s, past the {FIT_GRACE_S} s grace + {FIT_EXIT_MARGIN_S} s"
    );

    use sqlx::Connection;
    let mut c = sqlx::SqliteConnection::connect(&format!("sqlite://{}", db.display()))
        .await
        .unwrap();
    let (state, result, error, attempt): (String, Option<String>, Option<String>, i64) =
        sqlx::query_as("SELECT state, result, error, attempt FROM engine_out_fits WHERE id = $1")
            .bind(&fit_id)
            .fetch_one(&mut c)
            .await
            .unwrap();
    assert_eq!(
        (state.as_str(), result, error, attempt),
        ("queued", None, None, 1),
        "the interrupted fit is given back whole for the next start"
    );
}
