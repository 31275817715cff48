//! Two `chango serve` replicas on one fresh PostgreSQL database (see
//! `common::pg`; skipped with a message without a server, a failure in CI).
//! 40 designs posted round-robin: every job done exactly once, versions
//! 1..40 with no gap or duplicate, both replicas did work, `latest` exact on
//! both. Then the replica running a slow design is killed with SIGKILL; the
//! other takes the job over once its lease (2 s here) runs out and finishes
//! the dead replica's queued jobs too. A Monte Carlo set posted to one
//! replica is shared by both (every case stored once, each the engine's
//! case), and a second set survives a SIGKILL of one replica. Loopback
//! only; both children are killed by pid when the test ends.

mod common;

use std::collections::{BTreeMap, HashSet};
use std::os::unix::process::ExitStatusExt;
use std::time::{Duration, Instant};

use chango::engine::design::SolverKind;
use chango::engine::montecarlo::{run_cases, CaseOutcome, MonteCarlo, SetSpec, Summary};
use chango::engine::reference::MissionData;
use common::child::Server;
use common::pg::PgDb;
use common::*;
use serde_json::{json, Value};
use sqlx::Connection;

const LEASE_S: f64 = 2.0;

fn replica(db: &str, dir: &std::path::Path, id: &str) -> Server {
    replica_with(db, dir, id, &[])
}

fn replica_with(db: &str, dir: &std::path::Path, id: &str, extra: &[(&str, String)]) -> Server {
    let mut env = vec![
        ("CHANGO_DATABASE_URL", db.to_string()),
        ("CHANGO_WORKERS", "1".to_string()),
        (
            "CHANGO_MISSION_DIR",
            dir.join("missions").display().to_string(),
        ),
        ("CHANGO_REPLICA_ID", id.to_string()),
        ("CHANGO_LEASE_S", LEASE_S.to_string()),
        ("CHANGO_SHUTDOWN_GRACE_S", "5".to_string()),
    ];
    env.extend(extra.iter().cloned());
    Server::spawn(&env)
}

async fn get(client: &reqwest::Client, url: &str) -> (u16, Value) {
    let r = client.get(url).send().await.unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

async fn post(client: &reqwest::Client, base: &str, launch: &str, body: &Value) -> (u16, Value) {
    let r = client
        .post(format!("{base}/v1/launches/{launch}/designs"))
        .json(body)
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

/// Poll a job (through `base`) until `done(state)`.
async fn wait_job(
    client: &reqwest::Client,
    base: &str,
    id: &str,
    done: impl Fn(&str) -> bool,
    until: Instant,
) -> Value {
    loop {
        let (status, job) = get(client, &format!("{base}/v1/jobs/{id}")).await;
        assert_eq!(status, 200, "{job}");
        if done(job["state"].as_str().unwrap_or("")) {
            return job;
        }
        assert!(
            Instant::now() < until,
            "job {id} still {job} at the deadline"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

fn finished(s: &str) -> bool {
    s != "queued" && s != "running"
}

/// `chango_jobs_finished_total{replica="…",outcome="succeeded"}` of one replica.
async fn succeeded_on(client: &reqwest::Client, server: &Server, id: &str) -> u64 {
    let text = client
        .get(format!("{}/metrics", server.base))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        text.contains(&format!(
            "chango_replica_info{{replica=\"{id}\",backend=\"postgresql\"}} 1"
        )),
        "{text}"
    );
    let key = format!("chango_jobs_finished_total{{replica=\"{id}\",outcome=\"succeeded\"}} ");
    text.lines()
        .find_map(|l| l.strip_prefix(&key))
        .map(|n| n.trim().parse().unwrap())
        .unwrap_or(0)
}

fn rfc3339_s(s: &str) -> f64 {
    let t = time::OffsetDateTime::parse(s, &time::format_description::well_known::Rfc3339)
        .unwrap_or_else(|e| panic!("{s:?}: {e}"));
    t.unix_timestamp_nanos() as f64 / 1e9
}

fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_replicas_share_one_queue_and_survive_a_sigkill() {
    let Some(db) =
        PgDb::create("replicas::two_replicas_share_one_queue_and_survive_a_sigkill").await
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    write_slow_mission(&dir.path().join("missions"));
    let client = reqwest::Client::new();
    let until = Instant::now() + Duration::from_secs(150);

    let servers = [
        replica(&db.url, dir.path(), "replica-a"),
        replica(&db.url, dir.path(), "replica-b"),
    ];
    let names = ["replica-a", "replica-b"];
    for (s, name) in servers.iter().zip(names) {
        let (status, ready) = get(&client, &format!("{}/readyz", s.base)).await;
        assert_eq!(status, 200, "{ready}");
        assert_eq!(ready["replica"], name, "{ready}");
        assert_eq!(ready["database"]["backend"], "postgresql", "{ready}");
        assert_eq!(ready["database"]["ok"], true, "{ready}");
    }

    // 40 designs, round-robin.
    let n = 40;
    let mut ids = Vec::new();
    for i in 0..n {
        let (status, job) = post(
            &client,
            &servers[i % 2].base,
            "shared",
            &design_body(&format!("R{i}")),
        )
        .await;
        assert_eq!(status, 202, "{job}");
        ids.push(job["id"].as_str().unwrap().to_string());
    }
    // The (launch, balloon id) key holds across replicas.
    let (status, again) = post(&client, &servers[1].base, "shared", &design_body("R0")).await;
    assert_eq!((status, again["id"].as_str()), (200, Some(ids[0].as_str())));

    let mut versions = Vec::new();
    let mut by_replica: BTreeMap<String, usize> = BTreeMap::new();
    for (i, id) in ids.iter().enumerate() {
        // Read through the other replica than the one posted to.
        let job = wait_job(&client, &servers[(i + 1) % 2].base, id, finished, until).await;
        assert_eq!(job["state"], "succeeded", "{job}");
        assert_eq!(job["attempt"], 1, "done exactly once: {job}");
        versions.push(job["version"].as_i64().unwrap());
        *by_replica
            .entry(job["replica"].as_str().unwrap().to_string())
            .or_default() += 1;
    }
    let mut sorted = versions.clone();
    sorted.sort();
    assert_eq!(
        sorted,
        (1..=n as i64).collect::<Vec<_>>(),
        "no gap or duplicate"
    );
    assert_eq!(
        by_replica.len(),
        2,
        "both replicas did work: {by_replica:?}"
    );
    let a_done = succeeded_on(&client, &servers[0], names[0]).await;
    let b_done = succeeded_on(&client, &servers[1], names[1]).await;
    assert!(a_done > 0 && b_done > 0, "{a_done} {b_done}");
    assert_eq!(a_done + b_done, n as u64, "{by_replica:?}");
    assert_eq!(a_done as usize, by_replica["replica-a"]);
    // `latest` is the same on both (neither trusts its own memory).
    for s in &servers {
        let (status, latest) = get(
            &client,
            &format!("{}/v1/launches/shared/chi-tables/latest", s.base),
        )
        .await;
        assert_eq!(status, 200);
        assert_eq!(latest["version"], n as i64, "{}", s.base);
        let (_, listing) = get(
            &client,
            &format!("{}/v1/launches/shared/chi-tables", s.base),
        )
        .await;
        let listed: Vec<i64> = listing["versions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v["version"].as_i64().unwrap())
            .collect();
        assert_eq!(listed, (1..=n as i64).rev().collect::<Vec<_>>());
    }

    // A slow design; whichever replica runs it is killed mid-job.
    let (status, k1) = post(&client, &servers[0].base, "crash", &slow_body("K1")).await;
    assert_eq!(status, 202, "{k1}");
    let k1 = k1["id"].as_str().unwrap().to_string();
    let running = wait_job(&client, &servers[0].base, &k1, |s| s != "queued", until).await;
    assert_eq!(running["state"], "running", "{running}");
    let victim = names
        .iter()
        .position(|n| running["replica"] == *n)
        .unwrap_or_else(|| panic!("{running}"));
    let survivor = 1 - victim;
    // Two more for the victim: queued behind K1 there (or taken by the survivor).
    let mut rest = Vec::new();
    for b in ["K2", "K3"] {
        let (status, j) = post(&client, &servers[victim].base, "crash", &design_body(b)).await;
        assert_eq!(status, 202, "{j}");
        rest.push(j["id"].as_str().unwrap().to_string());
    }
    let [a, b] = servers;
    let (mut dead, alive) = if victim == 0 { (a, b) } else { (b, a) };
    dead.child.kill().unwrap(); // SIGKILL
    let killed_at = unix_now_s();
    let status = dead.child.wait().unwrap();
    assert_eq!(status.signal(), Some(9), "{status:?}");
    drop(dead);

    let taken = wait_job(&client, &alive.base, &k1, finished, until).await;
    assert_eq!(taken["state"], "succeeded", "{taken}");
    assert_eq!(taken["attempt"], 2, "{taken}");
    assert_eq!(taken["replica"], names[survivor], "{taken}");
    // Not before the dead replica's lease ran out: it was renewed every
    // third of the lease, so it held at least two thirds of it after the
    // kill (half, allowing for late renewals on a loaded machine).
    let restarted_after_s = rfc3339_s(taken["started_at"].as_str().unwrap()) - killed_at;
    assert!(
        restarted_after_s >= LEASE_S / 2.0,
        "taken over {restarted_after_s:.2} s after the kill: {taken}"
    );
    let mut crash_versions = vec![taken["version"].as_i64().unwrap()];
    for id in &rest {
        let job = wait_job(&client, &alive.base, id, finished, until).await;
        assert_eq!(job["state"], "succeeded", "{job}");
        assert_eq!(job["replica"], names[survivor], "{job}");
        crash_versions.push(job["version"].as_i64().unwrap());
    }
    let distinct: HashSet<i64> = crash_versions.iter().copied().collect();
    assert_eq!(distinct, HashSet::from([1, 2, 3]), "{crash_versions:?}");

    let status = alive.terminate();
    assert!(status.success(), "{status:?}");
    drop(db);
}

/// A counter of one replica's exposition (0 when absent).
async fn metric_on(client: &reqwest::Client, server: &Server, key: &str) -> u64 {
    let text = client
        .get(format!("{}/metrics", server.base))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    text.lines()
        .find_map(|l| l.strip_prefix(key))
        .map(|n| n.trim().parse().unwrap())
        .unwrap_or(0)
}

async fn post_set(client: &reqwest::Client, base: &str, body: &Value) -> String {
    let r = client
        .post(format!("{base}/v1/montecarlo"))
        .json(body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let v: Value = r.json().await.unwrap();
    v["id"].as_str().unwrap().to_string()
}

async fn wait_set(client: &reqwest::Client, base: &str, id: &str, until: Instant) -> Value {
    let mut last_done = 0;
    loop {
        let (status, set) = get(client, &format!("{base}/v1/montecarlo/{id}")).await;
        assert_eq!(status, 200, "{set}");
        let done = set["progress"]["cases_done"].as_u64().unwrap();
        assert!(done >= last_done, "progress went back: {set}");
        last_done = done;
        if finished(set["state"].as_str().unwrap_or("")) {
            return set;
        }
        assert!(
            Instant::now() < until,
            "set {id} still {set} at the deadline"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn stored_cases(client: &reqwest::Client, base: &str, id: &str) -> Vec<CaseOutcome> {
    let text = client
        .get(format!("{base}/v1/montecarlo/{id}/cases"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// Two replicas (one worker each, 2-case chunks) share a set posted to one
/// of them: both run chunks, every case is stored exactly once and is the
/// engine's case, the summary is the engine's. A second set survives a
/// SIGKILL of one replica: the chunk it held is taken over once its lease
/// runs out, and the set completes with every case once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_replicas_share_a_monte_carlo_set() {
    let Some(db) = PgDb::create("replicas::two_replicas_share_a_monte_carlo_set").await else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    write_slow_mission(&dir.path().join("missions"));
    let client = reqwest::Client::new();
    let until = Instant::now() + Duration::from_secs(150);
    let chunk = [("CHANGO_MC_CHUNK_CASES", "2".to_string())];
    let a = replica_with(&db.url, dir.path(), "replica-a", &chunk);
    let b = replica_with(&db.url, dir.path(), "replica-b", &chunk);
    let cases_key = |r: &str| format!("chango_montecarlo_cases_total{{replica=\"{r}\"}} ");

    let spec = SetSpec::new(32, 404, 1, SolverKind::Newton);
    let expected = tokio::task::spawn_blocking({
        let spec = spec.clone();
        move || {
            let mc = MonteCarlo::prepare(&MissionData::reference(), spec).unwrap();
            let n = mc.spec().cases;
            let outcomes = run_cases(
                &mc,
                0..n,
                1,
                &std::sync::atomic::AtomicBool::new(false),
                |_| {},
            );
            (mc, outcomes)
        }
    });
    let body = json!({"cases": 32, "seed": 404, "month": 1, "solver": "newton"});
    let id = post_set(&client, &a.base, &body).await;
    // Polled through the other replica.
    let set = wait_set(&client, &b.base, &id, until).await;
    assert_eq!(set["state"], "succeeded", "{set}");
    assert_eq!(set["progress"]["cases_done"], 32, "{set}");
    let on_a = metric_on(&client, &a, &cases_key("replica-a")).await;
    let on_b = metric_on(&client, &b, &cases_key("replica-b")).await;
    assert!(
        on_a > 0 && on_b > 0,
        "both replicas ran chunks: {on_a} {on_b}"
    );
    assert_eq!(on_a + on_b, 32, "every case stored once: {on_a} + {on_b}");
    let (mc, expected) = expected.await.unwrap();
    let stored = stored_cases(&client, &a.base, &id).await;
    assert_eq!(stored.len(), 32);
    for (i, (got, want)) in stored.iter().zip(&expected).enumerate() {
        assert_eq!(got, want, "case {i}");
    }
    let got: Summary = serde_json::from_value(set["summary"].clone()).unwrap();
    let mut want = Summary::of(mc.spec(), mc.nominal_solution(), &expected);
    want.wall_time_s = got.wall_time_s;
    assert_eq!(got, want);
    let (_, from_a) = get(&client, &format!("{}/v1/montecarlo/{id}", a.base)).await;
    assert_eq!(from_a["summary"], set["summary"]);

    // A second set; replica b is killed while it works on it.
    let b_before = metric_on(&client, &b, &cases_key("replica-b")).await;
    let body = json!({"cases": 60, "seed": 405, "month": 1, "solver": "newton"});
    let id2 = post_set(&client, &a.base, &body).await;
    loop {
        let n = metric_on(&client, &b, &cases_key("replica-b")).await;
        if n > b_before {
            break;
        }
        assert!(
            Instant::now() < until,
            "replica b never ran a chunk of the second set"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let mut b = b;
    b.child.kill().unwrap(); // SIGKILL
    let status = b.child.wait().unwrap();
    assert_eq!(status.signal(), Some(9), "{status:?}");
    drop(b);
    let mut conn = sqlx::PgConnection::connect(&db.url).await.unwrap();
    let held: Vec<i64> = sqlx::query_scalar(
        "SELECT chunk FROM mc_chunks WHERE set_id = $1 AND state = 'running' AND claimed_by = 'replica-b'",
    )
    .bind(&id2)
    .fetch_all(&mut conn)
    .await
    .unwrap();
    let set2 = wait_set(&client, &a.base, &id2, until).await;
    assert_eq!(set2["state"], "succeeded", "{set2}");
    let stored = stored_cases(&client, &a.base, &id2).await;
    let indices: Vec<u32> = stored.iter().map(|c| c.index).collect();
    assert_eq!(indices, (0..60).collect::<Vec<_>>(), "every case once");
    assert_eq!(set2["summary"]["recorded"], 60);
    // The chunk b died holding was taken over by a.
    let rows: Vec<(i64, String, i64)> = sqlx::query_as(
        "SELECT chunk, claimed_by, attempt FROM mc_chunks WHERE set_id = $1 AND chunk = ANY($2)",
    )
    .bind(&id2)
    .bind(&held)
    .fetch_all(&mut conn)
    .await
    .unwrap();
    eprintln!("chunks replica b died holding, after the set: {rows:?}");
    for (chunk, by, attempt) in &rows {
        assert_eq!(
            (by.as_str(), *attempt >= 2),
            ("replica-a", true),
            "chunk {chunk}"
        );
    }
    let _ = conn.close().await;
    let status = a.terminate();
    assert!(status.success(), "{status:?}");
    drop(db);
}
