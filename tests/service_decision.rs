//! The launch decision over HTTP (issue 24, item 5): the statistical load
//! check of the table in force on each balloon, made on the worker pool
//! after the deterministic check, stored once per (table, balloon) with
//! its seed (the rule: SHA-256 of the launch, the table's hash and the
//! balloon id), drawn again bit for bit from what is stored, and the
//! board's verdict GO only when both checks are.

mod common;

use std::time::{Duration, Instant};

use chango::engine::flight::chi_table::ChiTable;
use chango::engine::models::case::Case;
use chango::engine::montecarlo::protection::{protect, ProtectionResult, ProtectionSpec};
use chango::service::store::{StoreOptions, VersionSelector};
use common::*;
use serde_json::{json, Value};
use sha2::{Digest, Sha256};

const LIMIT: Duration = Duration::from_secs(300);
const LAUNCH: &str = "artemis-decision";

async fn post_and_wait(app: &TestApp, body: &Value) -> Value {
    let (s, job) = app
        .post_json(&format!("/v1/launches/{LAUNCH}/designs"), body)
        .await;
    assert_eq!(s, 202, "{job}");
    app.wait_job(job["id"].as_str().unwrap(), LIMIT).await
}

/// The stored statistical check of `version` on `balloon`, waited for.
async fn protection_of(app: &TestApp, version: i64, balloon: &str) -> Value {
    let start = Instant::now();
    loop {
        let (s, list) = app
            .get_json(&format!("/v1/launches/{LAUNCH}/protections"))
            .await;
        assert_eq!(s, 200, "{list}");
        let found: Vec<&Value> = list["protections"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| p["version"] == version && p["balloon_id"] == balloon)
            .collect();
        assert!(found.len() <= 1, "once per (table, balloon): {list}");
        if let Some(p) = found.first() {
            return (*p).clone();
        }
        assert!(
            start.elapsed() < LIMIT,
            "no statistical check of v{version} on {balloon}: {list}"
        );
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
}

/// The seed rule, written out independently of the service.
fn seed_rule(launch: &str, sha256: &str, balloon: &str) -> u64 {
    let d = Sha256::digest(format!("chango protection\n{launch}\n{sha256}\n{balloon}").as_bytes());
    u64::from_be_bytes(d[..8].try_into().unwrap())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_statistical_check_is_stored_redrawn_and_combined() {
    let app = TestApp::spawn().await;
    let j1 = post_and_wait(&app, &design_body("B1")).await;
    assert_eq!(j1["state"], "succeeded", "{j1}");
    // B2 released 2 h before the planned launch: the time span of its check.
    let mut b2 = changed_body("B2", 0.5);
    b2["planned_launch_time"] = json!("1999-05-04T02:00:00Z");
    let j2 = post_and_wait(&app, &b2).await;
    assert_eq!(j2["state"], "succeeded", "{j2}");
    let (_, v1) = app
        .get_json(&format!("/v1/launches/{LAUNCH}/chi-tables/1"))
        .await;
    let sha1 = v1["chi_table_sha256"].as_str().unwrap().to_string();

    // v1 (in force when B2 arrived) on B2: its statistical check, stored
    // with the settings' N (16 in the tests), the default percentile, the
    // balloon's month, 2 h, and the seed of the rule.
    let started = Instant::now();
    let p = protection_of(&app, 1, "B2").await;
    eprintln!(
        "statistical check of v1 on B2 found {:.1} s after its design ended",
        started.elapsed().as_secs_f64()
    );
    assert_eq!(p["chi_table_sha256"], sha1.as_str());
    let spec = &p["spec"];
    assert_eq!(spec["draws"], 16);
    assert_eq!(spec["percentile"], 99.865);
    assert_eq!(spec["month"], 5);
    assert!(
        (spec["hours"].as_f64().unwrap() - 2.0).abs() < 1e-12,
        "{spec}"
    );
    let seed = seed_rule(LAUNCH, &sha1, "B2");
    assert_eq!(p["seed"].as_u64(), Some(seed), "{p}");
    assert_eq!(spec["seed"].as_u64(), Some(seed));
    let (s, full) = app.get_json(p["url"].as_str().unwrap()).await;
    assert_eq!(s, 200, "{full}");
    let stored: ProtectionResult = serde_json::from_value(full["result"].clone()).unwrap();
    let stored_spec: ProtectionSpec = serde_json::from_value(full["spec"].clone()).unwrap();
    assert_eq!(stored.spec, stored_spec);
    assert_eq!(stored.indicators.len(), 3);
    assert!(stored.indicators.iter().all(|i| i.peaks.len() == 16));

    // The combined verdict of the automatic check: GO only when the
    // deterministic verdict and the statistical one both are.
    let (_, list) = app
        .get_json(&format!("/v1/launches/{LAUNCH}/assessments"))
        .await;
    let check = list["assessments"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["kind"] == "automatic" && a["balloon_id"] == "B2")
        .expect("the automatic check of B2")
        .clone();
    assert_eq!(check["version"], 1);
    assert_eq!(check["statistical"]["id"], p["id"], "{check}");
    let both_go = check["verdict"] == "GO" && p["verdict"] == "GO";
    assert_eq!(check["combined_verdict"] == "GO", both_go, "{check}");
    assert_eq!(
        check["statistical"]["indicators"][0]["p99_865"],
        json!(stored.indicators[0].p99_865)
    );
    eprintln!(
        "v1 on B2: deterministic {}, statistical {} (q·alpha_t p50 {:?} p99.865 {:?} Pa·deg, fraction over {}), combined {}",
        check["verdict"], p["verdict"], stored.indicators[0].p50, stored.indicators[0].p99_865,
        stored.indicators[0].fraction_over_limit, check["combined_verdict"]
    );

    // Drawn again from what is stored: the balloon's case (its job's) and
    // the table (v1's), with the stored spec, on another thread count:
    // the same result, every number to the bit (serde_json writes the
    // shortest string that reads back to the same f64).
    let dir = app.stop().await;
    let url = format!("sqlite://{}", dir.path().join("chango.db").display());
    // Not the service's exclusive lock: the restart below opens the file.
    let options = StoreOptions {
        sqlite_exclusive: false,
        ..StoreOptions::default()
    };
    let store = chango::service::store::connect(&url, options)
        .await
        .unwrap();
    let job = store.find_job(LAUNCH, "B2").await.unwrap().unwrap();
    let case: Case = serde_json::from_str(&job.case_json).unwrap();
    let v = store
        .get_version(LAUNCH, VersionSelector::Number(1))
        .await
        .unwrap()
        .unwrap();
    let table: ChiTable = serde_json::from_value(
        serde_json::from_str::<Value>(&v.result).unwrap()["chi_table"].clone(),
    )
    .unwrap();
    store.close().await;
    drop(store);
    let limits = chango::engine::reference::MissionData::reference().load_limits;
    let t = Instant::now();
    let again = protect(&table, &case, &limits, &stored_spec, 2, |_| {
        std::ops::ControlFlow::Continue(())
    })
    .unwrap();
    eprintln!(
        "re-drawn: {} draws in {:.2} s on 2 threads (load {})",
        stored_spec.draws,
        t.elapsed().as_secs_f64(),
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
    assert_eq!(again, stored);
    for (a, b) in again.indicators.iter().zip(&stored.indicators) {
        for (x, y) in a.peaks.iter().zip(&b.peaks) {
            assert_eq!(x.map(f64::to_bits), y.map(f64::to_bits));
        }
    }

    // After a restart: still one check of v1 on B2 (none made twice).
    let app = TestApp::spawn_with(Options {
        dir: Some(dir),
        ..Options::default()
    })
    .await;
    let p2 = protection_of(&app, 1, "B2").await;
    assert_eq!(p2["id"], p["id"]);
    app.stop().await;
}
