//! The load verdict over HTTP (the launch-day board): each new version's
//! fly-back on its own environment and each assessment carry, per
//! indicator, the peak, the limit, the margin and where the peak occurs,
//! and one GO / NO-GO; a mission with a tightened limit gives NO-GO naming
//! the indicator. Bad limits in a mission file stop the start naming the
//! field.

mod common;

use std::time::Duration;

use common::*;
use serde_json::{json, Value};

const DESIGN_LIMIT: Duration = Duration::from_secs(120);
const TIGHT: &str = "tight-limits";

/// The reference mission with q·alpha_t limited to 1 Pa·deg: any flight
/// with the slightest angle of attack in Mach 0.8-2.0 exceeds it.
fn tight_mission() -> Value {
    let mut m = serde_json::to_value(chango::engine::reference::MissionData::reference()).unwrap();
    m["id"] = json!(TIGHT);
    m["load_limits"]["q_alpha_total_pa_deg"]["limit"] = json!(1.0);
    m
}

/// Check a verdict's shape and arithmetic: three indicators, each margin
/// (limit − peak)/limit·100 (recomputed here, to 1e-9 %: one division of
/// numbers below 1e6), GO exactly when every margin is ≥ 0, `failed` the
/// indicators with a negative margin.
fn check_verdict(v: &Value) -> (String, Vec<String>) {
    let inds = v["indicators"].as_array().unwrap_or_else(|| panic!("{v}"));
    let names: Vec<&str> = inds
        .iter()
        .map(|i| i["indicator"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["q_alpha_total_pa_deg", "q_beta_pa_deg", "alpha_total_deg"],
        "{v}"
    );
    let mut failed = Vec::new();
    for i in inds {
        let limit = i["limit"].as_f64().unwrap();
        let peak = i["peak"]["value"].as_f64().unwrap_or_else(|| panic!("{i}"));
        assert!(
            i["peak"]["time_since_liftoff_s"].as_f64().unwrap() > 0.0,
            "{i}"
        );
        let mach = i["peak"]["mach"].as_f64().unwrap();
        let dh = i["peak"]["delta_altitude_m"].as_f64().unwrap();
        let range = i["range"].as_array().unwrap();
        let (lo, hi) = (range[0].as_f64().unwrap(), range[1].as_f64().unwrap());
        let x = match i["range_quantity"].as_str().unwrap() {
            "mach" => mach,
            "delta_altitude_m" => dh,
            other => panic!("range_quantity {other}"),
        };
        assert!(lo <= x && x <= hi, "peak outside its range: {i}");
        let margin = i["margin_pct"].as_f64().unwrap();
        let want = (limit - peak) / limit * 100.0;
        assert!((margin - want).abs() <= 1e-9, "{i}");
        assert_eq!(i["within_limit"].as_bool().unwrap(), margin >= 0.0, "{i}");
        if margin < 0.0 {
            failed.push(i["indicator"].as_str().unwrap().to_string());
        }
    }
    let got_failed: Vec<String> = serde_json::from_value(v["failed"].clone()).unwrap();
    assert_eq!(got_failed, failed, "{v}");
    let verdict = v["verdict"].as_str().unwrap().to_string();
    assert_eq!(verdict == "GO", failed.is_empty(), "{v}");
    assert!(verdict == "GO" || verdict == "NO-GO", "{v}");
    (verdict, failed)
}

/// The q·alpha_t peak over the samples in Mach [0.8, 2.0] of an
/// assessment's history, computed here from the samples.
fn q_alpha_peak_in_range(history: &Value) -> f64 {
    history
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| {
            let m = s["mach"].as_f64().unwrap();
            (0.8..=2.0).contains(&m)
        })
        .map(|s| s["q_alpha_total_pa_deg"].as_f64().unwrap())
        .fold(f64::NEG_INFINITY, f64::max)
}

async fn design(app: &TestApp, launch: &str, body: &Value) -> Value {
    let (s, job) = app
        .post_json(&format!("/v1/launches/{launch}/designs"), body)
        .await;
    assert_eq!(s, 202, "{job}");
    let done = app
        .wait_job(job["id"].as_str().unwrap(), DESIGN_LIMIT)
        .await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let (s, v) = app
        .get_json(&format!("/v1/launches/{launch}/chi-tables/latest"))
        .await;
    assert_eq!(s, 200, "{v}");
    v
}

// The peak compared exactly: copied from the same sample, not computed.
#[allow(clippy::float_cmp)]
#[tokio::test]
async fn versions_and_assessments_carry_the_load_verdict() {
    let dir = tempfile::tempdir().unwrap();
    let md = dir.path().join("missions");
    std::fs::create_dir_all(&md).unwrap();
    std::fs::write(
        md.join("tight.json"),
        serde_json::to_string_pretty(&tight_mission()).unwrap(),
    )
    .unwrap();
    // `slow_mission` points the service at dir/missions (adding slow.json).
    let app = TestApp::spawn_with(Options {
        dir: Some(dir),
        slow_mission: true,
        ..Options::default()
    })
    .await;

    // The reference mission: the table flown back on the balloon it was
    // designed on follows its own wind, so every margin is positive.
    let v = design(&app, "LV", &design_body("B-own")).await;
    let (verdict, _) = check_verdict(&v["load_verdict"]);
    assert_eq!(verdict, "GO", "{}", v["load_verdict"]);
    // Stored with the version: the listing and the light view carry the
    // same verdict.
    let (_, list) = app.get_json("/v1/launches/LV/chi-tables").await;
    assert_eq!(list["versions"][0]["load_verdict"], v["load_verdict"]);
    let (_, light) = app
        .get_json("/v1/launches/LV/chi-tables/1?view=light")
        .await;
    assert_eq!(light["load_verdict"], v["load_verdict"]);

    // An assessment against a later balloon: a verdict whose q·alpha_t
    // peak is the history's largest sample in the range.
    let (s, a) = app
        .post_json(
            "/v1/launches/LV/chi-tables/1/assessments?history=true",
            &sounding_body("B-later", BOISE),
        )
        .await;
    assert_eq!(s, 200, "{a}");
    check_verdict(&a["load_verdict"]);
    let peak = a["load_verdict"]["indicators"][0]["peak"]["value"]
        .as_f64()
        .unwrap();
    assert_eq!(
        peak,
        q_alpha_peak_in_range(&a["history"]),
        "exact: the same samples"
    );

    // The tightened mission: NO-GO on the fly-back and on an assessment,
    // naming q·alpha_t only.
    let mut body = design_body("B-tight");
    body["mission"] = json!(TIGHT);
    let t = design(&app, "LT", &body).await;
    let (verdict, failed) = check_verdict(&t["load_verdict"]);
    assert_eq!(verdict, "NO-GO", "{}", t["load_verdict"]);
    assert_eq!(failed, ["q_alpha_total_pa_deg"]);
    let mut later = sounding_body("B-tight-later", BOISE);
    later["mission"] = json!(TIGHT);
    let (s, a) = app
        .post_json("/v1/launches/LT/chi-tables/1/assessments", &later)
        .await;
    assert_eq!(s, 200, "{a}");
    let (verdict, failed) = check_verdict(&a["load_verdict"]);
    assert_eq!(verdict, "NO-GO");
    assert!(
        failed.contains(&"q_alpha_total_pa_deg".to_string()),
        "{failed:?}"
    );
    app.stop().await;
}

#[test]
fn bad_load_limits_stop_the_start_naming_the_field() {
    let cases = [
        (
            "q_beta_pa_deg",
            json!({"limit": 0.0, "mach": [0.8, 2.0]}),
            "load_limits.q_beta_pa_deg.limit",
        ),
        (
            "alpha_total_deg",
            json!({"limit": 2.0, "delta_altitude_m": [16000.0, 8000.0]}),
            "load_limits.alpha_total_deg.delta_altitude_m",
        ),
        (
            "q_alpha_total_pa_deg",
            json!({"limit": 2.0}),
            "load_limits.q_alpha_total_pa_deg",
        ),
    ];
    for (key, bad, field) in cases {
        let dir = tempfile::tempdir().unwrap();
        let mut m = tight_mission();
        m["load_limits"][key] = bad;
        std::fs::write(dir.path().join("m.json"), m.to_string()).unwrap();
        let e = chango::service::domain::missions::Missions::load(Some(dir.path()))
            .unwrap_err()
            .to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
    // Absent limits: refused by the parser, naming the field.
    let dir = tempfile::tempdir().unwrap();
    let mut m = tight_mission();
    m.as_object_mut().unwrap().remove("load_limits");
    std::fs::write(dir.path().join("m.json"), m.to_string()).unwrap();
    let e = chango::service::domain::missions::Missions::load(Some(dir.path()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("load_limits"), "{e}");
}
