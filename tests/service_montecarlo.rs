//! Monte Carlo sets on the real server (port 0, fresh SQLite database):
//! a set posted and polled to success whose every stored outcome is the
//! engine's own case and whose summary is the engine's; refusals naming
//! their field and storing nothing; a design posted while a set runs
//! finishing first; cancel; a restart finishing a set. Small sets of
//! Newton cases keep each test to seconds.

mod common;

use std::collections::BTreeSet;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use chango::engine::design::SolverKind;
use chango::engine::montecarlo::{run_cases, CaseOutcome, MonteCarlo, SetSpec, Summary};
use chango::engine::reference::MissionData;
use common::*;
use serde_json::{json, Value};

const LIMIT: Duration = Duration::from_secs(90);

fn field(v: &Value) -> &str {
    v["error"]["field"].as_str().unwrap_or("")
}

fn set_body(cases: u32, seed: u64) -> Value {
    json!({ "cases": cases, "seed": seed, "month": 1, "solver": "newton" })
}

/// The set as the engine runs it, outcomes in index order.
fn engine_run(spec: SetSpec) -> (MonteCarlo, Vec<CaseOutcome>) {
    let mc = MonteCarlo::prepare(&MissionData::reference(), spec).expect("prepares");
    let n = mc.spec().cases;
    let outcomes = run_cases(&mc, 0..n, 1, &AtomicBool::new(false), |_| {});
    (mc, outcomes)
}

/// The JSON lines of `/cases`, parsed.
async fn stored_cases(app: &TestApp, id: &str) -> Vec<CaseOutcome> {
    let r = app.get(&format!("/v1/montecarlo/{id}/cases")).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "application/x-ndjson");
    let text = r.text().await.unwrap();
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect()
}

/// A metric's value from the exposition (the first line starting `prefix`).
fn metric(text: &str, prefix: &str) -> Option<f64> {
    text.lines()
        .find(|l| l.starts_with(prefix))
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|v| v.parse().ok())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_set_runs_on_the_workers_and_is_the_engines_set() {
    let app = TestApp::spawn_with(Options {
        workers: 2,
        mc_chunk_cases: 3,
        ..Options::default()
    })
    .await;
    let spec = SetSpec::new(8, 2026, 1, SolverKind::Newton);
    // The engine's own run, beside the service's.
    let expected = tokio::task::spawn_blocking({
        let spec = spec.clone();
        move || engine_run(spec)
    });

    let mut body = set_body(8, 2026);
    body["key"] = json!("nightly-2026-01");
    let r = app
        .client
        .post(app.url("/v1/montecarlo"))
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let set: Value = r.json().await.unwrap();
    let id = set["id"].as_str().unwrap().to_string();
    assert_eq!(location, format!("/v1/montecarlo/{id}"));
    assert_eq!(set["url"], location);
    assert_eq!(set["mission"], "sls-block1-reference");
    assert_eq!(set["key"], "nightly-2026-01");
    // The stored spec has every default filled in.
    assert_eq!(set["spec"], serde_json::to_value(&spec).unwrap(), "{set}");
    assert_eq!(set["progress"]["cases_total"], 8);
    assert_eq!(set["progress"]["chunks_total"], 3);
    assert!(set.get("summary").is_none() && set.get("plots").is_none());
    // The key finds the set again; the key with another spec is refused.
    let (s, again) = app.post_json("/v1/montecarlo", &body).await;
    assert_eq!(
        (s, again["id"].as_str()),
        (200, Some(id.as_str())),
        "{again}"
    );
    let mut other = body.clone();
    other["seed"] = json!(1);
    let (s, e) = app.post_json("/v1/montecarlo", &other).await;
    assert_eq!((s, field(&e)), (409, "key"), "{e}");

    let (done, seen) = app.wait_set(&id, LIMIT).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    assert!(
        seen.windows(2).all(|w| w[0] <= w[1]),
        "progress went back: {seen:?}"
    );
    assert_eq!(done["progress"]["cases_done"], 8);
    assert_eq!(done["progress"]["chunks_done"], 3);
    assert_eq!(done["progress"]["fraction"], 1.0);
    assert!(done["finished_at"].is_string() && done["started_at"].is_string());

    // Every stored outcome is the engine's case of that index, in order.
    let (mc, expected) = expected.await.unwrap();
    let stored = stored_cases(&app, &id).await;
    assert_eq!(stored.len(), 8);
    for (i, (got, want)) in stored.iter().zip(&expected).enumerate() {
        assert_eq!(got.index as usize, i);
        assert_eq!(got, want, "case {i}");
    }
    // The summary is the engine's summary of those outcomes (its wall time
    // is the service's measurement).
    let got: Summary = serde_json::from_value(done["summary"].clone()).unwrap();
    let mut want = Summary::of(mc.spec(), mc.nominal_solution(), &expected);
    assert!(got.wall_time_s.is_some_and(|t| t > 0.0), "{done}");
    want.wall_time_s = got.wall_time_s;
    assert_eq!(got, want);

    // The plots: SVG, cached by ETag.
    for name in ["iterations", "separation_errors", "alpha_peaks"] {
        let url = done["plots"][name].as_str().unwrap().to_string();
        assert_eq!(url, format!("/v1/montecarlo/{id}/plots/{name}.svg"));
        let r = app.get(&url).await;
        assert_eq!(r.status(), 200, "{url}");
        assert_eq!(r.headers()["content-type"], "image/svg+xml");
        let tag = r.headers()["etag"].to_str().unwrap().to_string();
        let svg = r.text().await.unwrap();
        let doc = roxmltree::Document::parse(&svg).expect("well-formed SVG");
        assert!(doc.root_element().has_tag_name("svg"), "{url}");
        let r = app
            .auth_get(&url)
            .header("if-none-match", &tag)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 304, "{url}");
    }

    let metrics = app.get("/metrics").await.text().await.unwrap();
    assert_eq!(
        metric(&metrics, "chango_montecarlo_cases_total{"),
        Some(8.0),
        "{metrics}"
    );
    assert_eq!(
        metric(&metrics, "chango_montecarlo_sets{state=\"succeeded\"}"),
        Some(1.0)
    );
    assert!(metric(&metrics, "chango_montecarlo_chunks_total{").is_some());
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refused_sets_name_their_field_and_store_nothing() {
    let app = TestApp::spawn_with(Options {
        tokens: true,
        ..Options::default()
    })
    .await;
    let with = |f: &dyn Fn(&mut Value)| {
        let mut b = set_body(8, 1);
        f(&mut b);
        b
    };
    let cases: Vec<(Value, u16, &str)> = vec![
        (with(&|b| b["cases"] = json!(0)), 422, "cases"),
        (with(&|b| b["cases"] = json!(-3)), 422, "cases"),
        (with(&|b| b["cases"] = json!(100_001)), 422, "cases"),
        (with(&|b| b["month"] = json!(13)), 422, "month"),
        (with(&|b| b["casez"] = json!(8)), 422, "casez"),
        (with(&|b| b["solver"] = json!("bfgs")), 422, "solver"),
        (
            with(&|b| b["dispersions"] = json!({"pmbt": {"sd_f": -1.0}})),
            422,
            "dispersions.pmbt.sd_f",
        ),
        (
            with(&|b| b["dispersions"] = json!({"wind": {"lenght_m": 1.0}})),
            422,
            "dispersions.wind.lenght_m",
        ),
        (with(&|b| b["mission"] = json!("saturn-v")), 422, "mission"),
        (with(&|b| b["key"] = json!("no spaces")), 422, "key"),
        (
            with(&|b| {
                b.as_object_mut().unwrap().remove("seed");
            }),
            422,
            "seed",
        ),
    ];
    for (body, status, name) in &cases {
        let (s, e) = app.post_json("/v1/montecarlo", body).await;
        assert_eq!((s, field(&e)), (*status, *name), "{body}: {e}");
        assert_eq!(e["error"]["code"], "invalid", "{e}");
        assert!(!e["error"]["message"].as_str().unwrap().is_empty());
    }
    let (s, e) = app.post_raw("/v1/montecarlo", "{\"cases\": 8,").await;
    assert_eq!((s, e["error"]["code"].as_str()), (400, Some("bad_json")));
    // A reader may read but not post.
    let r = app
        .client
        .post(app.url("/v1/montecarlo"))
        .bearer_auth(READER)
        .json(&set_body(8, 1))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
    let r = app
        .client
        .post(app.url("/v1/montecarlo"))
        .json(&set_body(8, 1))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401);

    // Nothing was stored.
    let metrics = app.get("/metrics").await.text().await.unwrap();
    for state in ["queued", "running", "succeeded", "failed", "cancelled"] {
        assert_eq!(
            metric(
                &metrics,
                &format!("chango_montecarlo_sets{{state=\"{state}\"}}")
            ),
            Some(0.0),
            "{metrics}"
        );
    }
    // Unknown sets: 404 JSON on every route.
    let unknown = uuid::Uuid::new_v4();
    for path in [
        format!("/v1/montecarlo/{unknown}"),
        format!("/v1/montecarlo/{unknown}/cases"),
        format!("/v1/montecarlo/{unknown}/plots/iterations.svg"),
        "/v1/montecarlo/not-a-set".to_string(),
    ] {
        let (s, e) = app.get_json(&path).await;
        assert_eq!(
            (s, e["error"]["code"].as_str()),
            (404, Some("not_found")),
            "{path}"
        );
    }
    let (s, _) = app.delete(&format!("/v1/montecarlo/{unknown}")).await;
    assert_eq!(s, 404);
    let r = app
        .client
        .delete(app.url(&format!("/v1/montecarlo/{unknown}")))
        .bearer_auth(READER)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
    app.stop().await;
}

/// One worker, a set of two 16-case chunks running: a design posted then
/// takes the worker at the next case boundary and is done while the set
/// still runs; the set then resumes where it stopped and stores every
/// case exactly once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_design_posted_while_a_set_runs_finishes_first() {
    let app = TestApp::spawn_with(Options {
        workers: 1,
        mc_chunk_cases: 16,
        ..Options::default()
    })
    .await;
    let (s, set) = app.post_json("/v1/montecarlo", &set_body(32, 7)).await;
    assert_eq!(s, 202, "{set}");
    let id = set["id"].as_str().unwrap().to_string();
    let until = Instant::now() + LIMIT;
    loop {
        let (_, v) = app.get_json(&format!("/v1/montecarlo/{id}")).await;
        if v["state"] == "running" {
            break;
        }
        assert_eq!(v["state"], "queued", "{v}");
        assert!(Instant::now() < until, "{v}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let posted = Instant::now();
    let (s, job) = app
        .post_json("/v1/launches/priority/designs", &design_body("P1"))
        .await;
    assert_eq!(s, 202, "{job}");
    let done = app.wait_job(job["id"].as_str().unwrap(), LIMIT).await;
    let design_s = posted.elapsed().as_secs_f64();
    assert_eq!(done["state"], "succeeded", "{done}");
    let (_, during) = app.get_json(&format!("/v1/montecarlo/{id}")).await;
    assert_eq!(
        during["state"], "running",
        "the set finished before the design ({design_s:.2} s): {during}"
    );

    let (set, _) = app.wait_set(&id, LIMIT).await;
    assert_eq!(set["state"], "succeeded", "{set}");
    assert!(
        done["finished_at"].as_str().unwrap() < set["finished_at"].as_str().unwrap(),
        "{done} {set}"
    );
    let stored = stored_cases(&app, &id).await;
    let indices: Vec<u32> = stored.iter().map(|c| c.index).collect();
    assert_eq!(indices, (0..32).collect::<Vec<_>>());
    assert_eq!(set["summary"]["recorded"], 32);
    let metrics = app.get("/metrics").await.text().await.unwrap();
    eprintln!(
        "design done {design_s:.2} s after its post; chunk given back for it: {:?}",
        metrics
            .lines()
            .find(|l| l.starts_with("chango_montecarlo_chunks_total{") && l.contains("released"))
    );
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_stops_a_set() {
    let app = TestApp::spawn_with(Options {
        workers: 1,
        mc_chunk_cases: 2,
        ..Options::default()
    })
    .await;
    let (s, set) = app.post_json("/v1/montecarlo", &set_body(60, 11)).await;
    assert_eq!(s, 202, "{set}");
    let id = set["id"].as_str().unwrap().to_string();
    // No plots before the set is done.
    let (s, e) = app
        .get_json(&format!("/v1/montecarlo/{id}/plots/alpha_peaks.svg"))
        .await;
    assert_eq!(
        (s, e["error"]["code"].as_str()),
        (409, Some("conflict")),
        "{e}"
    );
    let until = Instant::now() + LIMIT;
    loop {
        let (_, v) = app.get_json(&format!("/v1/montecarlo/{id}")).await;
        if v["progress"]["cases_done"].as_u64().unwrap() >= 2 {
            break;
        }
        assert!(Instant::now() < until, "{v}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // The operations page counts the running chunk as work in flight: the
    // busy worker and the jobs list agree. The one worker may be between
    // two chunks, and a chunk starting or ending is counted busy a moment
    // apart from being listed, so look until a page shows the chunk and
    // fail on a disagreement that lasts three pages running.
    let until = Instant::now() + LIMIT;
    let mut disagreeing = 0;
    loop {
        let html = app.get("/").await.text().await.unwrap();
        let jobs = &html[html.find("id=\"jobs\"").expect("jobs section")..];
        let jobs = &jobs[..jobs.find("</section>").expect("end of jobs")];
        let busy = html.contains("1 busy on Monte Carlo chunks");
        let listed = jobs.contains("class=\"mc-chunk\"") && jobs.contains(&id);
        if busy && listed {
            assert!(!jobs.contains("<p>none</p>"), "{jobs}");
            break;
        }
        disagreeing = if busy == listed { 0 } else { disagreeing + 1 };
        assert!(disagreeing < 3, "busy worker vs jobs in flight:\n{html}");
        assert!(Instant::now() < until, "the chunk never showed: {html}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let (s, cancelled) = app.delete(&format!("/v1/montecarlo/{id}")).await;
    assert_eq!(
        (s, cancelled["state"].as_str()),
        (200, Some("cancelled")),
        "{cancelled}"
    );
    let at_cancel = cancelled["progress"]["cases_done"].as_u64().unwrap();
    assert!(at_cancel < 60, "{cancelled}");
    let (s, _) = app.delete(&format!("/v1/montecarlo/{id}")).await;
    assert_eq!(s, 409, "cancelling twice");
    tokio::time::sleep(Duration::from_millis(600)).await;
    let (_, after) = app.get_json(&format!("/v1/montecarlo/{id}")).await;
    assert_eq!(after["state"], "cancelled");
    assert_eq!(
        after["progress"]["cases_done"].as_u64(),
        Some(at_cancel),
        "nothing stored after the cancel: {after}"
    );
    assert!(after.get("summary").is_none(), "{after}");
    assert_eq!(stored_cases(&app, &id).await.len() as u64, at_cancel);
    let (s, _) = app
        .get_json(&format!("/v1/montecarlo/{id}/plots/iterations.svg"))
        .await;
    assert_eq!(s, 409);
    // The worker is free: a small set after it runs to the end.
    let (s, next) = app.post_json("/v1/montecarlo", &set_body(2, 12)).await;
    assert_eq!(s, 202, "{next}");
    let (next, _) = app.wait_set(next["id"].as_str().unwrap(), LIMIT).await;
    assert_eq!(next["state"], "succeeded", "{next}");
    let metrics = app.get("/metrics").await.text().await.unwrap();
    assert_eq!(
        metric(&metrics, "chango_montecarlo_sets{state=\"cancelled\"}"),
        Some(1.0)
    );
    app.stop().await;
}

/// Stop mid-set with no grace: the running chunk keeps what it stored and
/// goes back to queued; the next start (a process that never prepared the
/// set) finishes it, every case once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_finishes_a_set() {
    let options = || Options {
        workers: 1,
        mc_chunk_cases: 4,
        shutdown_grace_s: 0,
        ..Options::default()
    };
    let app = TestApp::spawn_with(options()).await;
    let (s, set) = app.post_json("/v1/montecarlo", &set_body(20, 5)).await;
    assert_eq!(s, 202, "{set}");
    let id = set["id"].as_str().unwrap().to_string();
    let until = Instant::now() + LIMIT;
    let before = loop {
        let (_, v) = app.get_json(&format!("/v1/montecarlo/{id}")).await;
        let n = v["progress"]["cases_done"].as_u64().unwrap();
        if n >= 4 {
            break v;
        }
        assert!(Instant::now() < until, "{v}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let dir = app.stop().await;
    let app = TestApp::spawn_with(Options {
        dir: Some(dir),
        ..options()
    })
    .await;
    let (_, after_restart) = app.get_json(&format!("/v1/montecarlo/{id}")).await;
    assert!(
        after_restart["progress"]["cases_done"].as_u64()
            >= before["progress"]["cases_done"].as_u64(),
        "{before} {after_restart}"
    );
    let (set, _) = app.wait_set(&id, LIMIT).await;
    assert_eq!(set["state"], "succeeded", "{set}");
    let stored = stored_cases(&app, &id).await;
    let distinct: BTreeSet<u32> = stored.iter().map(|c| c.index).collect();
    assert_eq!(stored.len(), 20);
    assert_eq!(distinct, (0..20).collect());
    assert_eq!(set["summary"]["recorded"], 20);
    app.stop().await;
}
