//! The KSC wind profiler through the service (docs/MODEL.md §11, chango's
//! choices: the wind profiler): a post whose profile gives winds only
//! becomes its own version, designed on the atmosphere of the balloon
//! version it names (or the launch's latest), with the profiler's winds
//! over its range and the balloon's outside it; the provenance records
//! both; posts that cannot be placed are refused 422 and store nothing.
//!
//! The project has no public wind profiler record, so the scans here are
//! built from real winds: the radiosonde winds of Charleston (KCHS) and
//! Brownsville (KBRO) at 1999-05-04 00Z below 18.5 km (the profiler's
//! reach), from the IEM RAOB document in `tests/data/soundings/`, given as
//! a profiler gives them: geometric heights and wind components, no
//! pressure or temperature. The balloon is Tampa's of the same hour.

mod common;

use std::process::Command;
use std::time::Duration;

use chango::engine::environment::{geopotential_to_geometric_m, parse_profile_text};
use common::invariants::{assert_nothing_stored, assert_versions_exact};
use common::*;
use serde_json::{json, Value};

const DESIGN_LIMIT: Duration = Duration::from_secs(180);

/// The profiler's reach, m (KSC's 50 MHz profiler: to about 18.5 km).
const PROFILER_TOP_M: f64 = 18_500.0;

/// (geometric height m, wind north m/s, wind east m/s) of `station`'s
/// levels with wind below the profiler's reach.
fn real_winds(station: &str) -> Vec<(f64, f64, f64)> {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/soundings/iem_raob_19990504_00Z_six_stations.json");
    let text = std::fs::read_to_string(path).unwrap();
    let p = parse_profile_text(&text, Some(station)).unwrap();
    p.levels
        .iter()
        .filter(|l| l.has_wind())
        .map(|l| {
            (
                geopotential_to_geometric_m(l.height_m),
                l.wind_north_m_s.unwrap(),
                l.wind_east_m_s.unwrap(),
            )
        })
        .filter(|&(z, _, _)| z < PROFILER_TOP_M)
        .collect()
}

fn scan_body(id: &str, time: &str, winds: &[(f64, f64, f64)]) -> Value {
    let levels: Vec<Value> = winds
        .iter()
        .map(|&(z, n, e)| json!({"altitude_m": z, "wind_north_m_s": n, "wind_east_m_s": e}))
        .collect();
    json!({
        "mission": "sls-block1-reference",
        "balloon": { "id": id, "release_time": time },
        "profile": { "height_kind": "geometric", "levels": levels,
                     "provenance": { "note": "radiosonde winds standing in for a profiler scan" } },
    })
}

fn field(v: &Value) -> &str {
    v["error"]["field"].as_str().unwrap_or("")
}

fn message(v: &Value) -> &str {
    v["error"]["message"].as_str().unwrap_or("")
}

/// A version's stored environment: parsed, and its SHA-256 as stored (the
/// environment view carries the stored JSON text verbatim).
async fn environment(app: &TestApp, launch: &str, version: i64) -> (Value, String) {
    #[derive(serde::Deserialize)]
    struct View {
        environment: Box<serde_json::value::RawValue>,
    }
    let r = app
        .get(&format!(
            "/v1/launches/{launch}/chi-tables/{version}/environment"
        ))
        .await;
    assert_eq!(r.status().as_u16(), 200);
    let text = r.text().await.unwrap();
    let view: View = serde_json::from_str(&text).unwrap();
    let raw = view.environment.get();
    (
        serde_json::from_str(raw).unwrap(),
        sha256_hex(raw.as_bytes()),
    )
}

fn column(env: &Value, table: &str, c: &str) -> Vec<f64> {
    env[table][c]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

/// The wind table as (h, north, east) rows.
fn wind_rows(env: &Value) -> Vec<(f64, f64, f64)> {
    let (h, n, e) = (
        column(env, "wind", "altitude_m"),
        column(env, "wind", "north_m_s"),
        column(env, "wind", "east_m_s"),
    );
    (0..h.len()).map(|i| (h[i], n[i], e[i])).collect()
}

async fn post_and_wait(app: &TestApp, launch: &str, body: &Value) -> Value {
    let (s, job) = app
        .post_json(&format!("/v1/launches/{launch}/designs"), body)
        .await;
    assert_eq!(s, 202, "{job}");
    let done = app
        .wait_job(job["id"].as_str().unwrap(), DESIGN_LIMIT)
        .await;
    assert_eq!(done["state"], "succeeded", "{done}");
    done
}

#[tokio::test]
async fn profiler_winds_become_versions_on_a_balloons_atmosphere() {
    let app = TestApp::spawn().await;
    let launch = "drwp";
    let path = format!("/v1/launches/{launch}/designs");
    let (_, mission) = app.get_json("/v1/missions/sls-block1-reference").await;
    let m = &mission["data"]["mission"];
    let n_g = m["geoid_undulation_m"].as_f64().unwrap();
    let band_m = m["wind_blend_band_m"].as_f64().unwrap();
    // The expectations below are for the reference's b = 0 (no blend of
    // the measured wind toward the mean).
    assert_eq!(m["wind_blend_fraction"].as_f64(), Some(0.0), "{m}");

    // Version 1: the Tampa balloon.
    post_and_wait(&app, launch, &design_body("B-0000")).await;
    let (env1, env1_sha) = environment(&app, launch, 1).await;
    let (_, v1) = app
        .get_json(&format!("/v1/launches/{launch}/chi-tables/1"))
        .await;

    // Version 2: Charleston's winds as a scan five minutes later, naming
    // version 1.
    let winds = real_winds("KCHS");
    assert!(winds.len() > 50, "{}", winds.len());
    let mut scan = scan_body("DRWP-0005", "1999-05-04T00:05:00Z", &winds);
    scan["atmosphere_from"] = json!({"version": 1});
    let done = post_and_wait(&app, launch, &scan).await;
    assert_eq!(done["version"], 2, "{done}");
    assert_eq!(done["atmosphere_from"]["version"], 1, "{done}");
    let (env2, _) = environment(&app, launch, 2).await;

    // The atmosphere is version 1's, table for table; so is the PMBT (the
    // scan gives none).
    assert_eq!(env2["atmosphere"], env1["atmosphere"]);
    assert_eq!(env2["pmbt_f"], env1["pmbt_f"]);

    // Inside the profiler's range the wind rows are exactly its levels at
    // h = z + N_g (geometric heights); the values as posted. Tolerances:
    // 1e-6 m on a height is a few ulps of 1e4 m after one addition; the
    // winds pass through unchanged (b = 0), 1e-12 m/s for the JSON round
    // trip's last bit.
    let rows2 = wind_rows(&env2);
    let (h_p0, h_ptop) = (winds[0].0 + n_g, winds[winds.len() - 1].0 + n_g);
    let inside: Vec<&(f64, f64, f64)> = rows2
        .iter()
        .filter(|r| r.0 >= h_p0 - 1e-6 && r.0 <= h_ptop + 1e-6)
        .collect();
    assert_eq!(inside.len(), winds.len());
    for (row, &(z, n, e)) in inside.iter().zip(&winds) {
        assert!((row.0 - (z + n_g)).abs() < 1e-6, "{row:?} vs {z}");
        assert!(
            (row.1 - n).abs() < 1e-12 && (row.2 - e).abs() < 1e-12,
            "{row:?}"
        );
    }
    // Above the band (h_ptop + H), version 1's rows unchanged; within it,
    // (1 - s) w(h_ptop) + s w_balloon(h) at version 1's rows, s = (h -
    // h_ptop)/H. Tolerance 1e-9 m/s: a few operations on values below
    // 100 m/s.
    let (w_top_n, w_top_e) = (winds[winds.len() - 1].1, winds[winds.len() - 1].2);
    let rows1 = wind_rows(&env1);
    let mut in_band = 0;
    for &(h, n1, e1) in rows1.iter().filter(|r| r.0 > h_ptop) {
        let row = rows2
            .iter()
            .find(|r| (r.0 - h).abs() < 1e-9)
            .unwrap_or_else(|| panic!("version 1's row at {h} m is missing"));
        let s = ((h - h_ptop) / band_m).min(1.0);
        if s < 1.0 {
            in_band += 1;
        }
        let (n, e) = ((1.0 - s) * w_top_n + s * n1, (1.0 - s) * w_top_e + s * e1);
        assert!(
            (row.1 - n).abs() < 1e-9 && (row.2 - e).abs() < 1e-9,
            "at {h} m: {row:?}, expected ({n}, {e})"
        );
    }
    assert!(in_band > 3, "{in_band} rows in the band");
    // The profiler's winds replaced the balloon's: Charleston's are not
    // Tampa's (their r.m.s. difference over the profiler's levels, on
    // version 1's table, is several m/s).
    let rms = (winds
        .iter()
        .map(|&(z, n, e)| {
            let h = z + n_g;
            let j = rows1.partition_point(|r| r.0 <= h).max(1);
            let (a, b) = (rows1[j - 1], rows1[j]);
            let f = (h - a.0) / (b.0 - a.0);
            let (bn, be) = (a.1 + f * (b.1 - a.1), a.2 + f * (b.2 - a.2));
            (n - bn).powi(2) + (e - be).powi(2)
        })
        .sum::<f64>()
        / winds.len() as f64)
        .sqrt();
    assert!(rms > 2.0, "r.m.s. {rms} m/s");

    // Both sources in the version's provenance and in the environment's.
    let (_, v2) = app
        .get_json(&format!("/v1/launches/{launch}/chi-tables/2"))
        .await;
    let p = &v2["provenance"];
    assert_eq!(p["profile_kind"], "wind_profiler", "{p}");
    assert_eq!(p["winds_from"]["id"], "DRWP-0005");
    assert_eq!(p["winds_from"]["time"], "1999-05-04T00:05:00.000000Z");
    let a = &p["atmosphere_from"];
    assert_eq!(a["version"], 1, "{a}");
    assert_eq!(a["requested"], 1);
    assert_eq!(a["via_version"], Value::Null);
    assert_eq!(a["balloon_id"], "B-0000");
    assert_eq!(a["release_time"], v1["provenance"]["release_time"]);
    assert_eq!(a["chi_table_sha256"], v1["chi_table_sha256"]);
    assert_eq!(a["environment_sha256"], env1_sha.as_str());
    assert_eq!(p["wind_change_from_previous"]["version"], 1, "{p}");
    let ep = &env2["provenance"];
    assert_eq!(ep["kind"], "wind_profiler", "{ep}");
    assert_eq!(ep["profiler_id"], "DRWP-0005");
    assert_eq!(ep["atmosphere"], env1["provenance"]);
    assert_eq!(ep["atmosphere_from"], *a);
    assert_eq!(
        ep["winds"]["measured"]["supplied"]["note"],
        "radiosonde winds standing in for a profiler scan"
    );

    // Version 3: Brownsville's winds as the next scan, naming nothing: the
    // latest is version 2, a profiler's, which stands for its balloon,
    // version 1.
    let scan3 = scan_body("DRWP-0010", "1999-05-04T00:10:00Z", &real_winds("KBRO"));
    let done = post_and_wait(&app, launch, &scan3).await;
    assert_eq!(done["version"], 3, "{done}");
    let (_, v3) = app
        .get_json(&format!("/v1/launches/{launch}/chi-tables/3"))
        .await;
    // The wind change is still from the launch's latest version: 2.
    assert_eq!(
        v3["provenance"]["wind_change_from_previous"]["version"], 2,
        "{v3}"
    );
    let a3 = &v3["provenance"]["atmosphere_from"];
    assert_eq!(a3["version"], 1, "{a3}");
    assert_eq!(a3["requested"], "latest");
    assert_eq!(a3["via_version"], 2);
    let (env3, _) = environment(&app, launch, 3).await;
    assert_eq!(env3["atmosphere"], env1["atmosphere"]);
    // Outside its band the wind is version 1's, not version 2's.
    let top3 = real_winds("KBRO").last().unwrap().0 + n_g;
    for &(h, n1, e1) in rows1.iter().filter(|r| r.0 > top3 + band_m) {
        let row = wind_rows(&env3)
            .into_iter()
            .find(|r| (r.0 - h).abs() < 1e-9)
            .unwrap();
        assert_eq!((row.1, row.2), (n1, e1), "at {h} m");
    }

    // The same scan again is the same job; the listing says which balloon
    // each profiler version stands on.
    let (s, again) = app.post_json(&path, &scan).await;
    assert_eq!(s, 200, "{again}");
    assert_eq!(again["version"], 2, "{again}");
    assert_versions_exact(
        &app.client,
        &app.base,
        launch,
        &["B-0000", "DRWP-0005", "DRWP-0010"],
    )
    .await;
    let (_, list) = app
        .get_json(&format!("/v1/launches/{launch}/chi-tables"))
        .await;
    for v in list["versions"].as_array().unwrap() {
        let want = if v["version"] == 1 {
            Value::Null
        } else {
            json!(1)
        };
        assert_eq!(v["atmosphere_from_version"], want, "{v}");
    }

    // An assessment takes a scan too: version 1 flown on the scan's winds
    // over the latest balloon's atmosphere.
    let (s, assessed) = app
        .post_json(
            &format!("/v1/launches/{launch}/chi-tables/1/assessments"),
            &scan_body("DRWP-0015", "1999-05-04T00:15:00Z", &winds),
        )
        .await;
    assert_eq!(s, 200, "{assessed}");
    assert_eq!(assessed["environment_provenance"]["kind"], "wind_profiler");
    assert_eq!(
        assessed["environment_provenance"]["atmosphere_from"]["version"],
        1
    );

    // Refusals on a launch with a version, each storing nothing:
    // a balloon's profile naming an atmosphere;
    let mut b = design_body("B-BAD1");
    b["atmosphere_from"] = json!({"version": 1});
    let (s, e) = app.post_json(&path, &b).await;
    assert_eq!((s, field(&e)), (422, "atmosphere_from"), "{e}");
    assert!(message(&e).contains("winds only"), "{e}");
    // a version the launch does not have;
    let mut b = scan_body("DRWP-BAD2", "1999-05-04T00:20:00Z", &winds);
    b["atmosphere_from"] = json!({"version": 7});
    let (s, e) = app.post_json(&path, &b).await;
    assert_eq!((s, field(&e)), (422, "atmosphere_from.version"), "{e}");
    assert!(
        message(&e).contains("no version 7 (its latest is 3)"),
        "{e}"
    );
    b["atmosphere_from"] = json!({"version": 0});
    let (s, e) = app.post_json(&path, &b).await;
    assert_eq!((s, field(&e)), (422, "atmosphere_from.version"), "{e}");
    // a scan with a spike of 60 m/s at one gate (the shear check: 256 m
    // below it, Charleston's level 19, allows 0.1 1/s * 256 m + 5 m/s).
    let mut spiked = winds.clone();
    spiked[20].1 += 60.0;
    let b = scan_body("DRWP-BAD3", "1999-05-04T00:25:00Z", &spiked);
    let (s, e) = app.post_json(&path, &b).await;
    assert_eq!(s, 422, "{e}");
    assert_eq!(field(&e), "profile.levels[20].wind_north_m_s", "{e}");
    assert!(message(&e).contains("wind shear"), "{e}");
    // Winds at 60-78 km are no profiler's (issue 25: accepted and designed).
    let mut high = winds.clone();
    high.extend((0..10).map(|k| (60_000.0 + 2000.0 * f64::from(k), 10.0, -5.0)));
    let b = scan_body("DRWP-BAD4", "1999-05-04T00:30:00Z", &high);
    let (s, e) = app.post_json(&path, &b).await;
    assert_eq!(s, 422, "{e}");
    // The field is named as the body sent it (`altitude_m`), not as the
    // engine calls it (`height_m`, a name the client never used).
    assert_eq!(
        field(&e),
        format!("profile.levels[{}].altitude_m", winds.len()),
        "{e}"
    );
    assert!(message(&e).contains("wind profiler"), "{e}");
    // The same scan with its heights in feet names `altitude_ft`.
    let mut in_feet = b.clone();
    for level in in_feet["profile"]["levels"].as_array_mut().unwrap() {
        let m = level["altitude_m"].as_f64().unwrap();
        level.as_object_mut().unwrap().remove("altitude_m");
        level["altitude_ft"] = json!(m / 0.3048);
    }
    in_feet["balloon"]["id"] = json!("DRWP-BAD5");
    let (s, e) = app.post_json(&path, &in_feet).await;
    assert_eq!(s, 422, "{e}");
    assert_eq!(
        field(&e),
        format!("profile.levels[{}].altitude_ft", winds.len()),
        "{e}"
    );
    for id in ["B-BAD1", "DRWP-BAD2", "DRWP-BAD3", "DRWP-BAD4", "DRWP-BAD5"] {
        assert_nothing_stored(&app.client, &app.base, launch, id).await;
    }
    assert_versions_exact(
        &app.client,
        &app.base,
        launch,
        &["B-0000", "DRWP-0005", "DRWP-0010"],
    )
    .await;
    app.stop().await;
}

#[tokio::test]
async fn a_scan_without_a_balloon_version_is_refused_and_stores_nothing() {
    let app = TestApp::spawn().await;
    let launch = "no-balloon";
    let path = format!("/v1/launches/{launch}/designs");
    let winds = real_winds("KCHS");
    let b = scan_body("DRWP-0001", "1999-05-04T00:05:00Z", &winds);
    let (s, e) = app.post_json(&path, &b).await;
    assert_eq!((s, field(&e)), (422, "atmosphere_from"), "{e}");
    assert!(
        message(&e).contains("launch no-balloon has no version yet"),
        "{e}"
    );
    let mut named = b.clone();
    named["atmosphere_from"] = json!({"version": 1});
    let (s, e) = app.post_json(&path, &named).await;
    assert_eq!((s, field(&e)), (422, "atmosphere_from.version"), "{e}");
    assert!(message(&e).contains("has none yet"), "{e}");
    // The same scan as sounding text (its content tells it is winds only).
    let mut text = b.clone();
    let profile = text["profile"].take();
    text.as_object_mut().unwrap().remove("profile");
    text["sounding"] = json!(profile.to_string());
    let (s, e) = app.post_json(&path, &text).await;
    assert_eq!((s, field(&e)), (422, "atmosphere_from"), "{e}");
    // One gate is not a profile.
    let one = scan_body("DRWP-0002", "1999-05-04T00:05:00Z", &winds[..1]);
    let (s, e) = app.post_json(&path, &one).await;
    assert_eq!((s, field(&e)), (422, "profile.levels"), "{e}");
    assert!(message(&e).contains("with wind"), "{e}");
    // An assessment of a version the launch does not have is still a 404.
    let (s, _) = app
        .post_json(
            &format!("/v1/launches/{launch}/chi-tables/1/assessments"),
            &b,
        )
        .await;
    assert_eq!(s, 404);
    for id in ["DRWP-0001", "DRWP-0002"] {
        assert_nothing_stored(&app.client, &app.base, launch, id).await;
    }
    assert_versions_exact(&app.client, &app.base, launch, &[]).await;
    app.stop().await;
}

#[test]
fn the_cli_puts_profiler_winds_on_the_sounding_balloon() {
    // `chango case --sounding TAMPA --profiler SCAN`: Tampa's atmosphere,
    // the scan's winds over its range.
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan.json");
    let winds = real_winds("KCHS");
    std::fs::write(
        &scan,
        serde_json::to_string(&scan_body("S", "1999-05-04T00:05:00Z", &winds)["profile"]).unwrap(),
    )
    .unwrap();
    let tampa = data_path(&format!("soundings/{TAMPA}"));
    let case = |extra: &[&std::ffi::OsStr]| -> Value {
        let out = Command::new(env!("CARGO_BIN_EXE_chango"))
            .args(["case", "--month", "5", "--sounding"])
            .arg(&tampa)
            .args(extra)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let balloon = case(&[]);
    let merged = case(&["--profiler".as_ref(), scan.as_os_str()]);
    assert_eq!(
        merged["environment"]["atmosphere"],
        balloon["environment"]["atmosphere"]
    );
    assert_eq!(merged["environment"]["provenance"]["kind"], "wind_profiler");
    let n_g = balloon["mission"]["geoid_undulation_m"].as_f64().unwrap();
    let rows = wind_rows(&merged["environment"]);
    for &(z, n, e) in &winds {
        let row = rows
            .iter()
            .find(|r| (r.0 - (z + n_g)).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no row at {z} m"));
        assert!((row.1 - n).abs() < 1e-12 && (row.2 - e).abs() < 1e-12);
    }
    // A scan alone has no atmosphere to prepare.
    let out = Command::new(env!("CARGO_BIN_EXE_chango"))
        .args(["case", "--sounding"])
        .arg(&scan)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("gives winds only"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A balloon's profile is not a profiler's.
    let out = Command::new(env!("CARGO_BIN_EXE_chango"))
        .args(["case", "--sounding"])
        .arg(&tampa)
        .arg("--profiler")
        .arg(&tampa)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("winds only"));
}
