//! Launch-day input through the service (issue 14): the bodies that used to
//! be accepted (altitudes in km or ft, kelvin as °C, one level at 1e6 °C,
//! a density of 1e6 kg/m³, pressures in Pa as hPa) are refused 422 naming
//! the level and the rule, by designs and by assessments, and store
//! nothing; real formats posted as `sounding` become versions.

mod common;

use std::time::Duration;

use common::*;
use serde_json::{json, Value};

const DESIGN_LIMIT: Duration = Duration::from_secs(120);

fn field(v: &Value) -> &str {
    v["error"]["field"].as_str().unwrap_or("")
}

fn message_of(w: &Value) -> &str {
    w["message"].as_str().unwrap_or("")
}

fn message(v: &Value) -> &str {
    v["error"]["message"].as_str().unwrap_or("")
}

/// `design_body` with every level below 30 km edited by `edit`.
fn edited(balloon: &str, edit: impl Fn(&mut serde_json::Map<String, Value>)) -> Value {
    let mut b = design_body(balloon);
    let levels = b["profile"]["levels"].as_array_mut().unwrap();
    levels.retain(|l| l["altitude_m"].as_f64().unwrap() < 30_000.0);
    for l in levels.iter_mut() {
        edit(l.as_object_mut().unwrap());
    }
    b
}

fn scale(m: &mut serde_json::Map<String, Value>, f: &str, k: f64) {
    let v = m[f].as_f64().unwrap();
    m.insert(f.into(), json!(v * k));
}

/// (what, body, field suffix, words of the rule).
fn bad_bodies() -> Vec<(&'static str, Value, &'static str, &'static str)> {
    vec![
        (
            "altitudes in km",
            edited("K1", |m| scale(m, "altitude_m", 1e-3)),
            "altitude_m",
            "hydrostatic consistency",
        ),
        (
            "altitudes in ft",
            edited("K2", |m| scale(m, "altitude_m", 1.0 / 0.3048)),
            "altitude_m",
            "hydrostatic consistency",
        ),
        (
            "kelvin as °C",
            edited("K3", |m| {
                let t = m["temperature_c"].as_f64().unwrap();
                m.insert("temperature_c".into(), json!(t + 273.15));
            }),
            "temperature_c",
            "temperature envelope",
        ),
        (
            "one level at 1e6 °C",
            edited("K4", |m| {
                if m["altitude_m"] == json!(1513.0) {
                    m.insert("temperature_c".into(), json!(1e6));
                }
            }),
            "temperature_c",
            "1e6 °C",
        ),
        (
            "a density of 1e6 kg/m³",
            edited("K5", |m| {
                if m["altitude_m"] == json!(1513.0) {
                    m.insert("density_kg_m3".into(), json!(1e6));
                }
            }),
            "density_kg_m3",
            "p / (R T)",
        ),
        (
            "pressures in Pa as hPa",
            edited("K6", |m| scale(m, "pressure_hpa", 100.0)),
            "pressure_hpa",
            "pressure envelope",
        ),
    ]
}

async fn assert_nothing_stored(app: &TestApp, launch: &str) {
    let (s, _) = app.get_json(&format!("/v1/launches/{launch}/jobs")).await;
    assert_eq!(s, 404);
    let (s, _) = app
        .get_json(&format!("/v1/launches/{launch}/chi-tables"))
        .await;
    assert_eq!(s, 404);
}

#[tokio::test]
async fn unit_mistakes_are_refused_by_designs_and_assessments() {
    let app = TestApp::spawn().await;
    let refused = "unit-mistakes";
    for (what, body, suffix, rule) in bad_bodies() {
        let (s, e) = app
            .post_json(&format!("/v1/launches/{refused}/designs"), &body)
            .await;
        assert_eq!(s, 422, "{what}: {e}");
        assert!(
            field(&e).starts_with("profile.levels[") && field(&e).ends_with(suffix),
            "{what}: {e}"
        );
        assert!(message(&e).contains(rule), "{what}: {e}");
        // The message gives the level's height in the unit posted (m here).
        assert!(
            message(&e).contains(": at ") && message(&e).contains(" m"),
            "{what}: {e}"
        );
    }
    assert_nothing_stored(&app, refused).await;

    // Assessments: one good version, then the same bodies flown against it.
    let launch = "assessed";
    let (s, job) = app
        .post_json(
            &format!("/v1/launches/{launch}/designs"),
            &design_body("GOOD"),
        )
        .await;
    assert_eq!(s, 202, "{job}");
    let job = app
        .wait_job(job["id"].as_str().unwrap(), DESIGN_LIMIT)
        .await;
    assert_eq!(job["state"], "succeeded", "{job}");
    for (what, body, suffix, rule) in bad_bodies() {
        let (s, e) = app
            .post_json(
                &format!("/v1/launches/{launch}/chi-tables/1/assessments"),
                &body,
            )
            .await;
        assert_eq!(s, 422, "{what}: {e}");
        assert!(field(&e).ends_with(suffix), "{what}: {e}");
        assert!(message(&e).contains(rule), "{what}: {e}");
    }
    let (_, list) = app
        .get_json(&format!("/v1/launches/{launch}/chi-tables"))
        .await;
    assert_eq!(list["versions"].as_array().map(Vec::len), Some(1), "{list}");
    app.stop().await;
}

#[tokio::test]
async fn bounds_print_short_and_real_formats_are_taken() {
    let app = TestApp::spawn().await;
    let launch = "formats";
    let path = format!("/v1/launches/{launch}/designs");
    // solver.ftol's range prints in short form.
    let mut b = design_body("F0");
    b["solver"] = json!({ "ftol": 0.0 });
    let (s, e) = app.post_json(&path, &b).await;
    assert_eq!((s, field(&e)), (422, "solver.ftol"), "{e}");
    assert!(message(&e).contains("2.22507e-308..1"), "{e}");
    assert!(message(&e).len() < 80, "{e}");
    // A multi-station IEM document needs its pick; a Wyoming HTML page,
    // IGRA2 text and CSV are taken as `sounding`.
    let iem = std::fs::read_to_string(data_path(
        "../tests/data/soundings/iem_raob_19990504_00Z_six_stations.json",
    ))
    .unwrap();
    let mut b = sounding_body("F1", TAMPA);
    b["sounding"] = json!(iem);
    let (s, e) = app.post_json(&path, &b).await;
    assert_eq!((s, field(&e)), (422, "sounding"), "{e}");
    assert!(message(&e).contains("stations"), "{e}");
    b["sounding_pick"] = json!("KTBW");
    let (s, job) = app.post_json(&path, &b).await;
    assert_eq!(s, 202, "{job}");
    let job = app
        .wait_job(job["id"].as_str().unwrap(), DESIGN_LIMIT)
        .await;
    assert_eq!(job["state"], "succeeded", "{job}");
    app.stop().await;
}

#[tokio::test]
async fn warnings_are_stored_and_shown_in_the_job_and_the_listing() {
    let app = TestApp::spawn().await;
    let launch = "warned";
    let path = format!("/v1/launches/{launch}/designs");
    // Version 1: Tampa's complete levels, released on time. Only wind
    // gaps: those levels have no wind from 7457 to 9484 m.
    let mut b = design_body("W1");
    b["planned_launch_time"] = json!("1999-05-04T01:00:00Z");
    let (s, job) = app.post_json(&path, &b).await;
    assert_eq!(s, 202, "{job}");
    let warnings = job["warnings"].as_array().unwrap();
    assert!(warnings.iter().all(|w| w["code"] == "wind_gap"), "{job}");
    assert!(
        message_of(&warnings[0]).contains("levels[26] at 7457 m and levels[27] at 9484 m"),
        "{job}"
    );
    let job = app
        .wait_job(job["id"].as_str().unwrap(), DESIGN_LIMIT)
        .await;
    assert_eq!(job["state"], "succeeded", "{job}");
    // Version 2: the same levels up to 12 km only (the top below the
    // reference max-q at 13.7 km), released 12 h before the planned time:
    // warnings, not refusals.
    let mut b = design_body("W2");
    b["planned_launch_time"] = json!("1999-05-04T12:00:00Z");
    let levels = b["profile"]["levels"].as_array_mut().unwrap();
    levels.retain(|l| l["altitude_m"].as_f64().unwrap() < 12_000.0);
    let (s, job) = app.post_json(&path, &b).await;
    assert_eq!(s, 202, "{job}");
    let codes: Vec<&str> = job["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w["code"].as_str().unwrap())
        .collect();
    assert!(codes.contains(&"balloon_top_below_max_q"), "{job}");
    assert!(codes.contains(&"release_time_far_from_planned"), "{job}");
    let id = job["id"].as_str().unwrap().to_string();
    let done = app.wait_job(&id, DESIGN_LIMIT).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(done["warnings"], job["warnings"]);
    // The listing and the version carry them too, with the r.m.s. change
    // from version 1 over 5-20 km recorded.
    let (_, list) = app
        .get_json(&format!("/v1/launches/{launch}/chi-tables"))
        .await;
    let v2 = list["versions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["version"] == 2)
        .unwrap()
        .clone();
    assert_eq!(v2["warnings"], job["warnings"], "{list}");
    let (_, version) = app
        .get_json(&format!("/v1/launches/{launch}/chi-tables/2"))
        .await;
    let change = &version["provenance"]["wind_change_from_previous"];
    assert_eq!(change["version"], 1, "{version}");
    assert!(
        change["rms_m_s_5_20_km"].as_f64().unwrap() > 0.0,
        "{version}"
    );
    app.stop().await;
}
