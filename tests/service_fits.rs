//! Engine-out coefficient fits through HTTP (port 0, fresh SQLite
//! database, one worker): a small fit (two engine-out cases) posted, run on
//! the worker and stored, equal to the engine's own fit of the same table
//! and case; its coefficients used by `…/adjusted?fit=ID` and equal to the
//! engine's adjusted table, and by an assessment with an engine out
//! (the engine-out flight against a newer balloon); refusals naming their field and storing
//! nothing; a fit of another launch or one not finished refused; and a
//! design posted while a (long) fit runs on the only worker finishing
//! while the fit is still running (designs come first).

// The service's fit and flights are the engine's own arithmetic on the same
// inputs, and JSON numbers round-trip exactly, so they compare exactly.
#![allow(clippy::float_cmp)]

mod common;

use std::time::{Duration, Instant};

use chango::engine::design::engine_out_fit::{fit_engine_out, FitOptions, FitSolver};
use chango::engine::flight::chi_table::ChiTable;
use chango::engine::flight::fly::{engine_out_table, fly_table, EngineOut};
use chango::engine::models::case::EngineOutCase;
use chango::engine::models::model::Model;
use chango::service::domain::missions::Missions;
use chango::service::domain::request::DesignRequest;
use common::*;
use serde_json::{json, Value};
use sqlx::Connection;

const LIMIT: Duration = Duration::from_secs(60);

fn field(v: &Value) -> &str {
    v["error"]["field"].as_str().unwrap_or("")
}

/// Post a design and wait for its version; the version number.
async fn designed(app: &TestApp, launch: &str, balloon: &str) -> i64 {
    let (status, job) = app
        .post_json(
            &format!("/v1/launches/{launch}/designs"),
            &design_body(balloon),
        )
        .await;
    assert_eq!(status, 202, "{job}");
    let done = app.wait_job(job["id"].as_str().unwrap(), LIMIT).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    done["version"].as_i64().unwrap()
}

/// Poll a fit until it leaves queued/running.
async fn wait_fit(app: &TestApp, id: &str) -> Value {
    let start = Instant::now();
    loop {
        let (status, fit) = app.get_json(&format!("/v1/engine-out-fits/{id}")).await;
        assert_eq!(status, 200, "{fit}");
        let state = fit["state"].as_str().unwrap().to_string();
        if state != "queued" && state != "running" {
            return fit;
        }
        assert!(start.elapsed() < LIMIT, "fit {id} still {state}: {fit}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Rows in the fits table, as the store counts them on `/metrics` (the
/// service holds its SQLite file in exclusive locking mode, so no second
/// connection can read it while it runs).
async fn stored_fits(app: &TestApp) -> i64 {
    let text = app.get("/metrics").await.text().await.unwrap();
    text.lines()
        .find(|l| l.starts_with("chango_store_rows{table=\"engine_out_fits\"}"))
        .and_then(|l| l.split_whitespace().last())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no engine_out_fits row count on /metrics:\n{text}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fit_runs_on_the_worker_and_its_coefficients_adjust_the_table() {
    let app = TestApp::spawn_with(Options {
        workers: 1,
        tokens: true,
        shutdown_grace_s: 1,
        ..Options::default()
    })
    .await;
    let v = designed(&app, "L1", "B1").await;
    assert_eq!(v, 1);
    let post = "/v1/launches/L1/chi-tables/1/engine-out-fit";

    // Refusals: each names its field, and none stores a fit.
    for (body, status, name) in [
        (json!({ "solver": "bfgs" }), 422, "solver"),
        (json!({ "bogus": 1 }), 422, "bogus"),
        (
            json!({ "engine_out_times_s": [] }),
            422,
            "engine_out_times_s",
        ),
        (
            json!({ "engine_out_times_s": [30, 20] }),
            422,
            "engine_out_times_s[1]",
        ),
        (
            json!({ "engine_out_times_s": [40, 500] }),
            422,
            "engine_out_times_s[1]",
        ),
        (
            json!({ "engine_out_times_s": [-1] }),
            422,
            "engine_out_times_s[0]",
        ),
        (
            json!({ "start": { "c1_deg_per_ft": 1e-4 } }),
            422,
            "start.c2_deg_per_ft2",
        ),
        (json!({ "launch_slip_min": 1e6 }), 422, "launch_slip_min"),
    ] {
        let (s, e) = app.post_json(post, &body).await;
        assert_eq!((s, field(&e)), (status, name), "{body}: {e}");
    }
    let (s, e) = app.post_raw(post, "{\"solver\": ").await;
    assert_eq!(s, 400, "{e}");
    let (s, _) = app
        .post_json("/v1/launches/L1/chi-tables/7/engine-out-fit", &json!({}))
        .await;
    assert_eq!(s, 404);
    let (s, _) = app
        .post_json("/v1/launches/nope/chi-tables/1/engine-out-fit", &json!({}))
        .await;
    assert_eq!(s, 404);
    let reader = app
        .client
        .post(app.url(post))
        .bearer_auth(READER)
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(reader.status(), 403, "a reader may not fit");
    assert_eq!(stored_fits(&app).await, 0, "a refused post stores nothing");

    // A small fit: two cases, Levenberg–Marquardt.
    let times = [40.0, 80.0];
    let (s, accepted) = app
        .post_json(
            post,
            &json!({ "engine_out_times_s": times, "solver": "lm" }),
        )
        .await;
    assert_eq!(s, 202, "{accepted}");
    let id = accepted["id"].as_str().unwrap().to_string();
    assert_eq!(accepted["url"], format!("/v1/engine-out-fits/{id}"));
    assert_eq!(accepted["request"]["solver"], "levenberg_marquardt");
    assert_eq!(accepted["request"]["engine_out_times_s"], json!(times));
    let fit = wait_fit(&app, &id).await;
    assert_eq!(fit["state"], "succeeded", "{fit}");
    let (_, version) = app.get_json("/v1/launches/L1/chi-tables/1").await;
    assert_eq!(fit["version"], 1);
    assert_eq!(fit["chi_table_sha256"], version["chi_table_sha256"]);
    let r = &fit["result"];
    assert_eq!(r["cases"].as_array().unwrap().len(), 2);
    assert!(r["converged"].as_bool().unwrap(), "{r}");

    // The engine's own fit of the same table and case, beside it. The fit
    // is deterministic whatever the threads, so the numbers are equal
    // bit for bit.
    let table: ChiTable = serde_json::from_value(version["result"]["chi_table"].clone()).unwrap();
    let req: DesignRequest = serde_json::from_value(design_body("B1")).unwrap();
    let missions = Missions::load(None).unwrap();
    let case = req
        .prepare(
            &missions,
            chango::service::config::Settings::default().min_profile_levels,
        )
        .unwrap()
        .case;
    let engine = tokio::task::spawn_blocking({
        let table = table.clone();
        let case = case.clone();
        move || {
            let model = Model::from_case(&case).unwrap();
            let fit = fit_engine_out(
                &model,
                &table,
                &FitOptions {
                    solver: FitSolver::LevenbergMarquardt,
                    times_s: Some(times.to_vec()),
                    start: None,
                    threads: 1,
                },
                |_| std::ops::ControlFlow::Continue(()),
            )
            .unwrap();
            let adjusted = engine_out_table(&model, &table, 60.0, &fit.coefficients())
                .unwrap()
                .0;
            let flown = fly_table(
                &model,
                &table,
                Some(&EngineOut::modified(60.0, fit.coefficients())),
            )
            .unwrap();
            (fit, adjusted, flown)
        }
    })
    .await
    .unwrap();
    let (efit, eadjusted, eflown) = engine;
    assert_eq!(r["c1_deg_per_ft"].as_f64().unwrap(), efit.c1_deg_per_ft);
    assert_eq!(r["c2_deg_per_ft2"].as_f64().unwrap(), efit.c2_deg_per_ft2);
    assert_eq!(r["summed_cost"].as_f64().unwrap(), efit.summed_cost);
    assert_eq!(
        r["iterations"].as_u64().unwrap(),
        u64::from(efit.iterations)
    );
    for (c, e) in r["cases"].as_array().unwrap().iter().zip(&efit.cases) {
        assert_eq!(c["t_eo_s"].as_f64().unwrap(), e.t_eo_s);
        assert_eq!(c["cost"].as_f64().unwrap(), e.cost);
        assert_eq!(
            c["errors"]["altitude_rate_m_s"].as_f64().unwrap(),
            e.errors.altitude_rate_m_s
        );
    }
    // The fit lowered the summed cost from the mission's (0, 0).
    assert!(efit.summed_cost < efit.summed_cost_start, "{efit:?}");

    // The adjusted table with the fit's coefficients is the engine's.
    let (s, adj) = app
        .get_json(&format!(
            "/v1/launches/L1/chi-tables/1/adjusted?engine_out_s=60&fit={id}"
        ))
        .await;
    assert_eq!(s, 200, "{adj}");
    let a = &adj["adjustments"];
    assert_eq!(a["engine_out_coefficients_source"], "fit");
    assert_eq!(a["engine_out_fit"]["id"], id.as_str());
    let coefficients: EngineOutCase =
        serde_json::from_value(a["engine_out_coefficients"].clone()).unwrap();
    assert_eq!(coefficients, efit.coefficients());
    assert_eq!(
        adj["chi_table_sha256"],
        sha256_hex(eadjusted.to_csv().as_bytes())
    );
    let (_, mission) = app
        .get_json("/v1/launches/L1/chi-tables/1/adjusted?engine_out_s=60")
        .await;
    assert_eq!(
        mission["adjustments"]["engine_out_coefficients_source"],
        "mission"
    );
    assert_ne!(mission["chi_table_sha256"], adj["chi_table_sha256"]);

    // An assessment with the engine out flies the engine-out flight with
    // the fit's coefficients: the engine's flight, to the bit.
    let assess = "/v1/launches/L1/chi-tables/1/assessments";
    let (s, a) = app
        .post_json(
            &format!("{assess}?engine_out_s=60&fit={id}"),
            &design_body("B9"),
        )
        .await;
    assert_eq!(s, 200, "{a}");
    assert_eq!(a["engine_out"]["table"], "modified");
    assert_eq!(a["engine_out_fit"]["id"], id.as_str());
    let flown: EngineOutCase =
        serde_json::from_value(a["engine_out"]["coefficients"].clone()).unwrap();
    assert_eq!(flown, efit.coefficients());
    assert_eq!(
        a["separation"]["altitude_rate_m_s"].as_f64().unwrap(),
        eflown.separation.altitude_rate_m_s
    );
    assert_eq!(
        a["separation"]["altitude_m"].as_f64().unwrap(),
        eflown.separation.altitude_m
    );
    let (s, e) = app
        .post_json(&format!("{assess}?engine_out_s=500"), &design_body("B9"))
        .await;
    assert_eq!((s, field(&e)), (422, "engine_out_s"), "{e}");
    let (s, e) = app
        .post_json(&format!("{assess}?fit={id}"), &design_body("B9"))
        .await;
    assert_eq!((s, field(&e)), (422, "fit"), "{e}");

    // Fits the adjusted table refuses.
    let adjusted = |q: String| format!("/v1/launches/L1/chi-tables/1/adjusted?{q}");
    let (s, e) = app.get_json(&adjusted(format!("fit={id}"))).await;
    assert_eq!((s, field(&e)), (422, "fit"), "no engine out: {e}");
    let (s, _) = app
        .get_json(&adjusted(format!(
            "engine_out_s=60&fit={}",
            uuid::Uuid::new_v4()
        )))
        .await;
    assert_eq!(s, 404, "unknown fit");
    let (s, _) = app
        .get_json(&adjusted("engine_out_s=60&fit=x".into()))
        .await;
    assert_eq!(s, 404, "not an id");
    designed(&app, "L2", "B1").await;
    let (s, e) = app
        .get_json(&format!(
            "/v1/launches/L2/chi-tables/1/adjusted?engine_out_s=60&fit={id}"
        ))
        .await;
    assert_eq!((s, field(&e)), (422, "fit"), "another launch's fit: {e}");

    // A long fit (Powell, the default cases: minutes) on the only worker:
    // not usable while it runs, and a design posted meanwhile finishes
    // while the fit is still running.
    let (s, long) = app.post_json(post, &json!({ "solver": "powell" })).await;
    assert_eq!(s, 202, "{long}");
    let long_id = long["id"].as_str().unwrap().to_string();
    let (s, e) = app
        .get_json(&adjusted(format!("engine_out_s=60&fit={long_id}")))
        .await;
    assert_eq!((s, field(&e)), (422, "fit"), "an unfinished fit: {e}");
    let start = Instant::now();
    loop {
        let (_, f) = app
            .get_json(&format!("/v1/engine-out-fits/{long_id}"))
            .await;
        if f["state"] == "running" {
            break;
        }
        assert!(start.elapsed() < LIMIT, "the fit did not start: {f}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let (s, job) = app
        .post_json("/v1/launches/L1/designs", &design_body("B2"))
        .await;
    assert_eq!(s, 202, "{job}");
    let done = app.wait_job(job["id"].as_str().unwrap(), LIMIT).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let (_, f) = app
        .get_json(&format!("/v1/engine-out-fits/{long_id}"))
        .await;
    assert_eq!(
        f["state"], "running",
        "the design did not wait for the fit: {f}"
    );
    assert_eq!(stored_fits(&app).await, 2);
    // Shutdown gives the running fit back, queued, for the next start.
    let dir = app.stop().await;
    let url = format!("sqlite://{}", dir.path().join("chango.db").display());
    let mut c = sqlx::SqliteConnection::connect(&url).await.unwrap();
    let state: String = sqlx::query_scalar("SELECT state FROM engine_out_fits WHERE id = $1")
        .bind(&long_id)
        .fetch_one(&mut c)
        .await
        .unwrap();
    assert_eq!(state, "queued");
}

/// Poll a fit until its state is `want`.
async fn wait_fit_state(app: &TestApp, id: &str, want: &str) -> Value {
    let start = Instant::now();
    loop {
        let (_, f) = app.get_json(&format!("/v1/engine-out-fits/{id}")).await;
        if f["state"] == want {
            return f;
        }
        assert!(start.elapsed() < LIMIT, "fit {id} not {want}: {f}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Issue 25's fit control: a fit that cannot start is refused at its post
/// (422 naming `start`); a launch's queued fits are capped
/// (`max_queued_fits_per_launch`, 429 + Retry-After and a JSON error, as a
/// design's cap); `DELETE` cancels a queued fit and a running one (which
/// stops: the only worker goes on to the next fit), both recorded
/// `cancelled` with no result; a finished fit's `DELETE` is 409 JSON, an
/// unknown one 404, a reader's 403.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fits_are_capped_cancelled_and_refused_when_they_cannot_start() {
    let app = TestApp::spawn_with(Options {
        workers: 1,
        tokens: true,
        shutdown_grace_s: 1,
        tweak: Some(|s| {
            s.max_queued_fits_per_launch = 2;
            s.max_queued_sets = 1;
        }),
        ..Options::default()
    })
    .await;
    designed(&app, "C1", "B1").await;
    let post = "/v1/launches/C1/chi-tables/1/engine-out-fit";

    // A start no case can be flown from: refused, nothing stored.
    let (s, e) = app
        .post_json(
            post,
            &json!({ "start": { "c1_deg_per_ft": IMPOSSIBLE_C1, "c2_deg_per_ft2": 0.0 } }),
        )
        .await;
    assert_eq!((s, field(&e)), (422, "start"), "{e}");
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .contains("cannot start"),
        "{e}"
    );
    assert_eq!(stored_fits(&app).await, 0, "a refused post stores nothing");

    // One long fit running, two queued: the cap.
    let powell = json!({ "solver": "powell" });
    let mut ids = Vec::new();
    for _ in 0..3 {
        let (s, f) = app.post_json(post, &powell).await;
        assert_eq!(s, 202, "{f}");
        ids.push(f["id"].as_str().unwrap().to_string());
        if ids.len() == 1 {
            wait_fit_state(&app, &ids[0], "running").await;
        }
    }
    let refused = app
        .client
        .post(app.url(post))
        .bearer_auth(DESIGNER)
        .json(&powell)
        .send()
        .await
        .unwrap();
    assert_eq!(refused.status(), 429);
    let retry: u64 = refused.headers()["retry-after"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!(retry >= 1, "{retry}");
    let body: Value = refused.json().await.unwrap();
    assert_eq!(body["error"]["code"], "launch_fit_queue_full", "{body}");
    assert_eq!(
        stored_fits(&app).await,
        3,
        "the refused post stored nothing"
    );

    // A reader may not cancel.
    let r = app
        .client
        .delete(app.url(&format!("/v1/engine-out-fits/{}", ids[1])))
        .bearer_auth(READER)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);

    // Cancel the first queued one, then the running one: the worker stops
    // it and takes the other queued fit.
    let (s, f) = app.delete(&format!("/v1/engine-out-fits/{}", ids[1])).await;
    assert_eq!((s, f["state"].as_str()), (200, Some("cancelled")), "{f}");
    let (s, f) = app.delete(&format!("/v1/engine-out-fits/{}", ids[0])).await;
    assert_eq!((s, f["state"].as_str()), (200, Some("cancelled")), "{f}");
    wait_fit_state(&app, &ids[2], "running").await;
    // Monte Carlo sets have their cap too (max_queued_sets = 1): with the
    // only worker on a fit, the first set stays queued, the second is
    // refused before its nominal design.
    let set = json!({ "cases": 2, "seed": 1, "month": 1, "solver": "newton" });
    let (s, queued) = app.post_json("/v1/montecarlo", &set).await;
    assert_eq!(
        (s, queued["state"].as_str()),
        (202, Some("queued")),
        "{queued}"
    );
    let refused = app
        .client
        .post(app.url("/v1/montecarlo"))
        .bearer_auth(DESIGNER)
        .json(&set)
        .send()
        .await
        .unwrap();
    assert_eq!(refused.status(), 429);
    assert!(refused.headers().contains_key("retry-after"));
    let body: Value = refused.json().await.unwrap();
    assert_eq!(body["error"]["code"], "montecarlo_queue_full", "{body}");
    for id in &ids[..2] {
        let (_, f) = app.get_json(&format!("/v1/engine-out-fits/{id}")).await;
        assert_eq!(f["state"], "cancelled", "{f}");
        assert!(f.get("result").is_none(), "{f}");
        assert!(f["finished_at"].is_string(), "{f}");
        // Finished: a second cancel is a conflict, answered in JSON.
        let (s, e) = app.delete(&format!("/v1/engine-out-fits/{id}")).await;
        assert_eq!(
            (s, e["error"]["code"].as_str()),
            (409, Some("conflict")),
            "{e}"
        );
    }
    let (s, _) = app
        .delete(&format!("/v1/engine-out-fits/{}", uuid::Uuid::new_v4()))
        .await;
    assert_eq!(s, 404);
    // With the cap's places free again, a post is accepted.
    let (s, f) = app.post_json(post, &powell).await;
    assert_eq!(s, 202, "{f}");
    app.stop().await;
}

/// A start coefficient no engine-out flight survives [deg/ft].
const IMPOSSIBLE_C1: f64 = 1.0;
