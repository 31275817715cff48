//! The launch-day board over HTTP: each new balloon's automatic check
//! against the launch's selected table (latest version until one is
//! selected), stored with its verdict and margins; the selection log
//! (designer only, append-only, the table's SHA-256, a missing version
//! refused with nothing stored); the selected table for the 6-DOF consumer;
//! a strong wind change (3 RRA standard deviations) NO-GO against the
//! reference mission's limits; the board and the overview showing it; the
//! check surviving a store fault (PostgreSQL); the browser login's cookie,
//! CSRF and revocation over plain HTTP.

mod common;

use std::time::Duration;

use common::*;
use serde_json::{json, Value};

const DESIGN_LIMIT: Duration = Duration::from_secs(240);
const LAUNCH: &str = "artemis-board";
/// A note that would open an element if it were not escaped.
const XSS: &str = "\"><img src=x onerror=alert(1)><script>alert(1)</script>";

/// The value of attribute `name` in the tag that `tag` starts inside.
fn attr<'a>(tag: &'a str, name: &str) -> &'a str {
    let end = tag.find('>').unwrap();
    let at = tag[..end]
        .find(&format!(" {name}=\""))
        .unwrap_or_else(|| panic!("no {name} in {}", &tag[..end]));
    let v = &tag[at + name.len() + 3..end];
    &v[..v.find('"').unwrap()]
}

/// A `data:` URI's percent-encoded payload, decoded.
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            out.push(u8::from_str_radix(&s[i + 1..i + 3], 16).unwrap());
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).unwrap()
}

async fn post_and_wait(app: &TestApp, body: &Value) -> Value {
    let (s, job) = app
        .post_json(&format!("/v1/launches/{LAUNCH}/designs"), body)
        .await;
    assert_eq!(s, 202, "{job}");
    app.wait_job(job["id"].as_str().unwrap(), DESIGN_LIMIT)
        .await
}

async fn assessments(app: &TestApp) -> Vec<Value> {
    let (s, list) = app
        .get_json(&format!("/v1/launches/{LAUNCH}/assessments"))
        .await;
    assert_eq!(s, 200, "{list}");
    list["assessments"].as_array().unwrap().clone()
}

fn automatic_for<'a>(all: &'a [Value], job: &Value) -> Vec<&'a Value> {
    all.iter()
        .filter(|a| a["kind"] == "automatic" && a["job_id"] == job["id"])
        .collect()
}

/// The q·alpha_t peak in Mach [lo, hi] of a flight history, from its samples.
fn q_alpha_peak(history: &Value, lo: f64, hi: f64) -> f64 {
    history
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| (lo..=hi).contains(&s["mach"].as_f64().unwrap()))
        .map(|s| s["q_alpha_total_pa_deg"].as_f64().unwrap())
        .fold(f64::NEG_INFINITY, f64::max)
}

// Peaks compared exactly: the same engine flight's samples, copied.
#[allow(clippy::float_cmp)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_balloon_is_checked_against_the_selected_table() {
    // The deterministic checks and the guard alone: the statistical check
    // (tests/service_decision.rs) would make a verdict wait on a worker.
    let app = TestApp::spawn_with(Options {
        tokens: true,
        tweak: Some(|s| s.protection_draws = 0),
        ..Options::default()
    })
    .await;
    let limits = chango::engine::reference::MissionData::reference().load_limits;
    let qa = limits.q_alpha_total_pa_deg;
    let [mach_lo, mach_hi] = qa.mach.expect("the reference q·alpha_t range is in Mach");

    // The first balloon: no table to check yet.
    let j1 = post_and_wait(&app, &design_body("B1")).await;
    assert_eq!(j1["state"], "succeeded", "{j1}");
    assert!(automatic_for(&assessments(&app).await, &j1).is_empty());
    let (_, v1) = app
        .get_json(&format!("/v1/launches/{LAUNCH}/chi-tables/1"))
        .await;
    let sha1 = v1["chi_table_sha256"].as_str().unwrap().to_string();

    // The second balloon (a 0.5-sigma change), none selected: checked
    // against the latest table, v1.
    let b2 = changed_body("B2", 0.5);
    let j2 = post_and_wait(&app, &b2).await;
    assert_eq!(j2["state"], "succeeded", "{j2}");
    let all = assessments(&app).await;
    let checks = automatic_for(&all, &j2);
    assert_eq!(checks.len(), 1, "one automatic check: {all:?}");
    let c2 = checks[0].clone();
    assert_eq!(c2["version"], 1);
    assert_eq!(c2["chi_table_sha256"], sha1.as_str());
    assert_eq!(c2["balloon_id"], "B2");
    assert_eq!(c2["designed_on_balloon_id"], "B1");
    // Stored: the same by its URL.
    let (s, again) = app.get_json(c2["url"].as_str().unwrap()).await;
    assert_eq!(s, 200, "{again}");
    assert_eq!(again, c2);
    // Its verdict and margins against an independent flight: the same
    // table posted as an assessment of the same balloon, its q·alpha_t
    // peak taken from the history's samples here, the margin recomputed
    // ((limit - peak) / limit x 100 to 1e-9 %: one division of numbers
    // below 1e6), GO exactly when every margin is >= 0.
    let (s, manual) = app
        .post_json(
            &format!("/v1/launches/{LAUNCH}/chi-tables/1/assessments?history=true"),
            &b2,
        )
        .await;
    assert_eq!(s, 200, "{manual}");
    let peak = q_alpha_peak(&manual["history"], mach_lo, mach_hi);
    let ind = &c2["load_verdict"]["indicators"][0];
    assert_eq!(ind["indicator"], "q_alpha_total_pa_deg");
    assert_eq!(ind["peak"]["value"].as_f64().unwrap(), peak);
    assert_eq!(ind["limit"].as_f64().unwrap(), qa.limit);
    let margin = ind["margin_pct"].as_f64().unwrap();
    assert!((margin - (qa.limit - peak) / qa.limit * 100.0).abs() <= 1e-9);
    let all_ok = c2["load_verdict"]["indicators"]
        .as_array()
        .unwrap()
        .iter()
        .all(|i| i["margin_pct"].as_f64().unwrap() >= 0.0);
    assert_eq!(c2["verdict"] == "GO", all_ok, "{c2}");
    assert_eq!(c2["verdict"], c2["load_verdict"]["verdict"]);
    assert_eq!(manual["load_verdict"], c2["load_verdict"]);
    // The posted assessment is stored too.
    let (s, posted) = app.get_json(manual["url"].as_str().unwrap()).await;
    assert_eq!(s, 200);
    assert_eq!(posted["kind"], "posted");

    // The selection: none yet, the latest (v2) in force.
    let (s, sel) = app
        .get_json(&format!("/v1/launches/{LAUNCH}/selection"))
        .await;
    assert_eq!(s, 200, "{sel}");
    assert_eq!(sel["in_force"]["version"], 2);
    assert_eq!(sel["in_force"]["source"], "latest");
    assert!(sel["current"].is_null());
    // Refused: a reader, a missing version, an unknown field; nothing stored.
    let r = app
        .client
        .post(app.url(&format!("/v1/launches/{LAUNCH}/selection")))
        .bearer_auth(READER)
        .json(&json!({"version": 1}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 403);
    let (s, e) = app
        .post_json(
            &format!("/v1/launches/{LAUNCH}/selection"),
            &json!({"version": 7}),
        )
        .await;
    assert_eq!(
        (s, e["error"]["field"].as_str()),
        (422, Some("version")),
        "{e}"
    );
    let (s, e) = app
        .post_json(
            &format!("/v1/launches/{LAUNCH}/selection"),
            &json!({"version": 1, "why": "x"}),
        )
        .await;
    assert!(s == 400 || s == 422, "{s} {e}");
    let (_, sel) = app
        .get_json(&format!("/v1/launches/{LAUNCH}/selection"))
        .await;
    assert!(sel["history"].as_array().unwrap().is_empty(), "{sel}");
    // Select v1 (not the latest).
    let (s, entry) = app
        .post_json(
            &format!("/v1/launches/{LAUNCH}/selection"),
            &json!({"version": 1, "note": "B2 within limits on v1"}),
        )
        .await;
    assert_eq!(s, 201, "{entry}");
    assert_eq!(entry["seq"], 1);
    assert_eq!(entry["chi_table_sha256"], sha1.as_str());
    assert_eq!(
        entry["selected_by"],
        json!({"label": "console", "role": "designer"})
    );
    let (_, sel) = app
        .get_json(&format!("/v1/launches/{LAUNCH}/selection"))
        .await;
    assert_eq!(
        sel["in_force"],
        json!({"version": 1, "version_url": format!("/v1/launches/{LAUNCH}/chi-tables/1"), "source": "selection"})
    );
    assert_eq!(sel["current"], entry);
    // The 6-DOF consumer's fetch: v1's bodies, byte for byte.
    let sel_csv = app
        .get(&format!(
            "/v1/launches/{LAUNCH}/chi-tables/selected?format=csv"
        ))
        .await;
    assert_eq!(sel_csv.status().as_u16(), 200);
    assert_eq!(sel_csv.headers()["x-chi-table-version"], "1");
    assert_eq!(sel_csv.headers()["x-chi-table-sha256"], sha1.as_str());
    let csv = sel_csv.text().await.unwrap();
    assert_eq!(sha256_hex(csv.as_bytes()), sha1);
    let (_, sel_json) = app
        .get_json(&format!("/v1/launches/{LAUNCH}/chi-tables/selected"))
        .await;
    assert_eq!(sel_json, v1);

    // A strong wind change (3 sigma over 6-18 km): checked against the
    // selected v1, not the latest v2, and NO-GO on q·alpha_t against the
    // reference limits.
    let j3 = post_and_wait(&app, &changed_body("B3", 3.0)).await;
    let all = assessments(&app).await;
    let checks = automatic_for(&all, &j3);
    assert_eq!(checks.len(), 1, "{all:?}");
    let c3 = checks[0];
    assert_eq!(c3["version"], 1, "the selected table, not the latest");
    assert_eq!(c3["selection_seq"], 1);
    assert_eq!(c3["verdict"], "NO-GO", "{c3}");
    let failed: Vec<String> = serde_json::from_value(c3["load_verdict"]["failed"].clone()).unwrap();
    assert!(
        failed.contains(&"q_alpha_total_pa_deg".to_string()),
        "{failed:?}"
    );
    let ind = &c3["load_verdict"]["indicators"][0];
    let peak3 = ind["peak"]["value"].as_f64().unwrap();
    assert!(peak3 > qa.limit, "{ind}");
    let m3 = ind["margin_pct"].as_f64().unwrap();
    assert!((m3 - (qa.limit - peak3) / qa.limit * 100.0).abs() <= 1e-9);
    assert!(m3 < 0.0);
    eprintln!(
        "v1 on B2 (0.5 sigma): {} q·alpha_t {:.0} Pa·deg ({:+.1} %); on B3 (3 sigma): {} {:.0} Pa·deg ({m3:+.1} %), failed {failed:?}",
        c2["verdict"], peak, margin, c3["verdict"], peak3
    );

    // The board and the overview.
    let html = app
        .get(&format!("/launches/{LAUNCH}"))
        .await
        .text()
        .await
        .unwrap();
    let verdict = html.find("id=\"verdict\"").expect("the verdict section");
    assert!(
        html[verdict..].starts_with("id=\"verdict\" class=\"NO-GO\" data-verdict=\"NO-GO\" data-version=\"1\" data-balloon=\"B3\""),
        "{}",
        &html[verdict..verdict + 200]
    );
    assert!(html.contains(&sha1), "the selected table's SHA-256");
    for b in ["B1", "B2", "B3"] {
        assert!(html.contains(&format!("data-balloon=\"{b}\"")), "{b}");
    }
    assert!(html.contains("class=\"q-alpha\""));
    assert!(html.contains(&format!("class=\"limit\" data-value=\"{}\"", qa.limit)));
    assert!(html.contains("id=\"winds-plot\""));
    // The wind-change figure is legible at the board's scale: its smallest
    // text, times the width it is shown at over its own, is 14 px or more.
    let img = &html[html.find("id=\"winds-plot\"").unwrap()..];
    let shown_w: f64 = attr(img, "width").parse().unwrap();
    let svg = percent_decode(
        attr(img, "src")
            .strip_prefix("data:image/svg+xml;charset=utf-8,")
            .unwrap(),
    );
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let own_w: f64 = doc
        .root_element()
        .attribute("width")
        .unwrap()
        .parse()
        .unwrap();
    let smallest = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|t| {
            t.ancestors()
                .find_map(|a| a.attribute("font-size"))
                .unwrap()
                .parse::<f64>()
                .unwrap()
        })
        .fold(f64::INFINITY, f64::min);
    assert!(
        smallest * shown_w / own_w >= 14.0,
        "the wind figure's smallest text is {smallest} px at {own_w} px shown at {shown_w} px"
    );
    assert!(html.contains("id=\"select-form\""), "a designer may select");
    let overview = app.get("/").await.text().await.unwrap();
    let row = overview
        .find(&format!("data-launch=\"{LAUNCH}\""))
        .expect("the launch is listed");
    assert!(overview[row..].contains("data-verdict=\"NO-GO\""));

    // The guard: v2 was never flown on the newest balloon B3 (it arrived
    // while v1 was selected), so selecting it is refused with 409 naming
    // the version and the balloon, and nothing is stored; a confirmation
    // other than "no-go", or one without a note, is a 422 naming the field.
    let sel_url = format!("/v1/launches/{LAUNCH}/selection");
    let (s, e) = app.post_json(&sel_url, &json!({"version": 2})).await;
    assert_eq!(s, 409, "{e}");
    assert_eq!(e["error"]["code"], "selection_not_go", "{e}");
    let msg = e["error"]["message"].as_str().unwrap();
    assert!(
        msg.contains("version 2") && msg.contains("B3") && msg.contains("not been checked"),
        "{msg}"
    );
    assert_eq!(
        e["error"]["failed"],
        json!([]),
        "nothing failed: not checked"
    );
    for (body, field) in [
        (
            json!({"version": 2, "confirm": "yes", "note": "x"}),
            "confirm",
        ),
        (json!({"version": 2, "confirm": "no-go"}), "note"),
        (
            json!({"version": 2, "confirm": "no-go", "note": "  "}),
            "note",
        ),
    ] {
        let (s, e) = app.post_json(&sel_url, &body).await;
        assert_eq!(
            (s, e["error"]["field"].as_str()),
            (422, Some(field)),
            "{body} {e}"
        );
    }
    let (_, sel) = app.get_json(&sel_url).await;
    assert_eq!(
        sel["history"].as_array().unwrap().len(),
        1,
        "nothing stored: {sel}"
    );
    assert_eq!(sel["in_force"]["version"], 1);
    // Selecting v2 (confirmed) flies it on the earlier balloons without a
    // verdict on it (B1 and B3; B2 is v2's own), in the background, kind
    // `selection`; the log says what it was confirmed over.
    let (s, entry) = app
        .post_json(
            &sel_url,
            &json!({"version": 2, "confirm": "no-go", "note": XSS}),
        )
        .await;
    assert_eq!(s, 201, "{entry}");
    assert_eq!(entry["confirmed_over_no_go"]["balloon_id"], "B3", "{entry}");
    assert_eq!(entry["confirmed_over_no_go"]["failed"], json!([]));
    assert_eq!(entry["note"], XSS);
    // The first selection (v1 GO on the newest balloon B2 then) was not
    // confirmed over anything.
    let (_, sel) = app.get_json(&sel_url).await;
    assert!(sel["history"][1]["confirmed_over_no_go"].is_null(), "{sel}");
    assert_eq!(
        sel["history"][0]["confirmed_over_no_go"],
        entry["confirmed_over_no_go"]
    );
    let start = std::time::Instant::now();
    let rechecked = loop {
        let all = assessments(&app).await;
        let r: Vec<Value> = all
            .into_iter()
            .filter(|a| a["kind"] == "selection" && a["version"] == 2)
            .collect();
        if r.len() >= 2 || start.elapsed() > Duration::from_secs(60) {
            break r;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    let mut balloons: Vec<&str> = rechecked
        .iter()
        .map(|a| a["balloon_id"].as_str().unwrap())
        .collect();
    balloons.sort();
    assert_eq!(balloons, ["B1", "B3"], "{rechecked:?}");
    for a in &rechecked {
        assert_eq!(a["selection_seq"], 2);
        assert_eq!(a["verdict"], a["load_verdict"]["verdict"], "{a}");
    }
    let html = app
        .get(&format!("/launches/{LAUNCH}/live"))
        .await
        .text()
        .await
        .unwrap();
    let b1 = html.find("data-balloon=\"B1\"").unwrap();
    assert!(
        html[b1..].contains("data-cell=\"selected\" data-version=\"2\""),
        "B1's verdict on the selected v2 is on the board"
    );
    // The note came back as text: escaped, never markup.
    assert!(!html.contains("<script>alert"), "{html}");
    assert!(
        html.contains("&lt;script&gt;alert(1)&lt;/script&gt;"),
        "the note is on the board, escaped"
    );

    // Back to v1, NO-GO on the newest balloon B3 (its automatic check
    // above): 409 naming the failed indicator, nothing stored; confirmed
    // with a note it is stored, and the log says over what.
    let (s, e) = app.post_json(&sel_url, &json!({"version": 1})).await;
    assert_eq!(s, 409, "{e}");
    assert_eq!(e["error"]["code"], "selection_not_go");
    assert_eq!(e["error"]["failed"], c3["load_verdict"]["failed"], "{e}");
    let msg = e["error"]["message"].as_str().unwrap();
    assert!(
        msg.contains("version 1")
            && msg.contains("NO-GO")
            && msg.contains("B3")
            && msg.contains("q_alpha_total_pa_deg"),
        "{msg}"
    );
    let (_, sel) = app.get_json(&sel_url).await;
    assert_eq!(
        sel["history"].as_array().unwrap().len(),
        2,
        "nothing stored: {sel}"
    );
    assert_eq!(sel["in_force"]["version"], 2);
    let (s, entry) = app
        .post_json(
            &sel_url,
            &json!({"version": 1, "confirm": "no-go", "note": "flying v1 over its NO-GO on B3"}),
        )
        .await;
    assert_eq!(s, 201, "{entry}");
    assert_eq!(entry["seq"], 3);
    assert_eq!(entry["confirmed_over_no_go"]["balloon_id"], "B3");
    assert_eq!(
        entry["confirmed_over_no_go"]["failed"],
        c3["load_verdict"]["failed"]
    );
    app.stop().await;
}

async fn job_state(client: &reqwest::Client, base: &str, id: &str) -> String {
    let j: Value = client
        .get(format!("{base}/v1/jobs/{id}"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    j["state"].as_str().unwrap().to_string()
}

async fn post_design(client: &reqwest::Client, base: &str, body: &Value) -> String {
    let r = client
        .post(format!("{base}/v1/launches/pg/designs"))
        .json(body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 202);
    let j: Value = r.json().await.unwrap();
    j["id"].as_str().unwrap().to_string()
}

async fn until_state(client: &reqwest::Client, base: &str, id: &str, want: &str, limit: Duration) {
    let start = std::time::Instant::now();
    loop {
        let s = job_state(client, base, id).await;
        if s == want {
            return;
        }
        assert!(
            start.elapsed() < limit,
            "job {id} is {s}, not {want}, after {limit:?}"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

async fn pg_exec(url: &str, sql: &str) {
    use sqlx::Connection;
    let mut c = sqlx::PgConnection::connect(url).await.unwrap();
    sqlx::query(sql).execute(&mut c).await.unwrap();
    let _ = c.close().await;
}

/// The automatic check survives a store fault as the design does: with
/// the assessments table gone (a fault of the store: PostgreSQL's
/// undefined table), the new balloon's check cannot be stored, its reads
/// answer a documented 503, and the job is not finished without its check
/// (it stays running while the worker retries); once the table is back the
/// check and the version are both stored, by the same process.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_automatic_check_survives_a_store_fault() {
    let Some(db) = common::pg::PgDb::create("service_board::check_fault").await else {
        return;
    };
    let server = common::child::Server::spawn(&[
        ("CHANGO_DATABASE_URL", db.url.clone()),
        ("CHANGO_WORKERS", "1".to_string()),
    ]);
    let base = server.base.clone();
    let client = reqwest::Client::new();
    let j1 = post_design(&client, &base, &design_body("B1")).await;
    until_state(&client, &base, &j1, "succeeded", DESIGN_LIMIT).await;

    pg_exec(
        &db.url,
        "ALTER TABLE assessments RENAME TO assessments_away",
    )
    .await;
    let j2 = post_design(&client, &base, &changed_body("B2", 1.0)).await;
    // The design takes about a second; the outcome waits for the check.
    tokio::time::sleep(Duration::from_secs(5)).await;
    assert_eq!(
        job_state(&client, &base, &j2).await,
        "running",
        "not finished without its check"
    );
    let r = client
        .get(format!("{base}/v1/launches/pg/assessments"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 503);
    assert!(r.headers().contains_key("retry-after"));
    let e: Value = r.json().await.unwrap();
    assert_eq!(e["error"]["code"], "store_unavailable", "{e}");

    pg_exec(
        &db.url,
        "ALTER TABLE assessments_away RENAME TO assessments",
    )
    .await;
    until_state(&client, &base, &j2, "succeeded", Duration::from_secs(60)).await;
    let all: Value = client
        .get(format!("{base}/v1/launches/pg/assessments"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let checks: Vec<&Value> = all["assessments"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|a| a["kind"] == "automatic" && a["job_id"] == j2.as_str())
        .collect();
    assert_eq!(checks.len(), 1, "{all}");
    assert_eq!(checks[0]["version"], 1);
    assert!(checks[0]["verdict"] == "GO" || checks[0]["verdict"] == "NO-GO");
    server.terminate();
}

/// The browser login over plain HTTP: the cookie's attributes (`Secure`
/// only behind a TLS proxy that says so), an unknown token refused, a
/// `next` off the site ignored, the page's selection form refused without
/// the session's CSRF token or from another origin, logout needing the
/// CSRF token, and a session ended by removing its token from the file.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn browser_sessions_cookies_csrf_and_revocation() {
    let app = TestApp::spawn_with(Options {
        tokens: true,
        ..Options::default()
    })
    .await;
    let j = post_and_wait(&app, &design_body("B1")).await;
    assert_eq!(j["state"], "succeeded");
    let plain = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap();
    let login = |token: &str, next: &str, tls: bool| {
        let mut rb = plain
            .post(app.url("/login"))
            .header("content-type", "application/x-www-form-urlencoded")
            .body(format!("token={token}&next={}", next.replace('/', "%2F")));
        if tls {
            rb = rb.header("x-forwarded-proto", "https");
        }
        rb.send()
    };
    // A browser without a session is sent to the form; a program gets 401.
    let board = format!("/launches/{LAUNCH}");
    let r = plain
        .get(app.url(&board))
        .header("accept", "text/html")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 303);
    assert_eq!(
        r.headers()["location"],
        format!("/login?next=%2Flaunches%2F{LAUNCH}").as_str()
    );
    assert_eq!(
        plain
            .get(app.url(&board))
            .send()
            .await
            .unwrap()
            .status()
            .as_u16(),
        401
    );
    // Unknown token.
    let r = login("not-a-known-token-at-all", "/", false).await.unwrap();
    assert_eq!(r.status().as_u16(), 401);
    assert!(r.headers().get("set-cookie").is_none());
    // Known: the cookie, HttpOnly and SameSite=Strict, Secure only over TLS.
    let r = login(READER, &board, false).await.unwrap();
    assert_eq!(r.status().as_u16(), 303);
    assert_eq!(r.headers()["location"], board.as_str());
    let cookie = r.headers()["set-cookie"].to_str().unwrap().to_string();
    for want in [
        "chango_session=",
        "HttpOnly",
        "SameSite=Strict",
        "Path=/",
        "Max-Age=43200",
    ] {
        assert!(cookie.contains(want), "{want}: {cookie}");
    }
    assert!(!cookie.contains("Secure"), "{cookie}");
    let tls = login(READER, "/", true).await.unwrap();
    assert!(tls.headers()["set-cookie"]
        .to_str()
        .unwrap()
        .contains("; Secure"));
    // A `next` off the site goes home instead.
    let r = login(READER, "//elsewhere.example/x", false).await.unwrap();
    assert_eq!(r.headers()["location"], "/");
    let session = cookie.split(';').next().unwrap().to_string();
    let page = plain
        .get(app.url(&board))
        .header("cookie", &session)
        .send()
        .await
        .unwrap();
    assert_eq!(page.status().as_u16(), 200);
    let html = page.text().await.unwrap();
    assert!(html.contains("data-role=\"reader\""));
    let csrf = html
        .split("name=\"csrf\" value=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .expect("the logout form carries the CSRF token")
        .to_string();

    // A designer's session: the selection form checks the CSRF token and Origin.
    let r = login(DESIGNER, &board, false).await.unwrap();
    let d_session = r.headers()["set-cookie"]
        .to_str()
        .unwrap()
        .split(';')
        .next()
        .unwrap()
        .to_string();
    let html = plain
        .get(app.url(&board))
        .header("cookie", &d_session)
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let form = html.find("id=\"select-form\"").expect("a designer's form");
    let d_csrf = html[form..]
        .split("name=\"csrf\" value=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .unwrap()
        .to_string();
    assert_ne!(d_csrf, csrf, "one CSRF token per session");
    let select = |csrf: String, origin: Option<String>| {
        let mut rb = plain
            .post(app.url(&format!("{board}/selection")))
            .header("cookie", &d_session)
            .header("content-type", "application/x-www-form-urlencoded")
            .body(format!("version=1&note=from+the+board&csrf={csrf}"));
        if let Some(o) = origin {
            rb = rb.header("origin", o);
        }
        rb.send()
    };
    assert_eq!(
        select("forged".into(), None)
            .await
            .unwrap()
            .status()
            .as_u16(),
        403
    );
    assert_eq!(
        select(d_csrf.clone(), Some("http://evil.example".to_string()))
            .await
            .unwrap()
            .status()
            .as_u16(),
        403
    );
    let (_, sel) = app
        .get_json(&format!("/v1/launches/{LAUNCH}/selection"))
        .await;
    assert!(
        sel["history"].as_array().unwrap().is_empty(),
        "nothing stored: {sel}"
    );
    let r = select(d_csrf.clone(), Some(app.base.clone()))
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 303);
    let (_, sel) = app
        .get_json(&format!("/v1/launches/{LAUNCH}/selection"))
        .await;
    assert_eq!(sel["current"]["selected_by"]["label"], "console");
    assert_eq!(sel["current"]["note"], "from the board");

    // Logout needs the session's CSRF token.
    let out = |csrf: String| {
        plain
            .post(app.url("/logout"))
            .header("cookie", &session)
            .header("content-type", "application/x-www-form-urlencoded")
            .body(format!("csrf={csrf}"))
            .send()
    };
    assert_eq!(out("forged".into()).await.unwrap().status().as_u16(), 403);
    let r = out(csrf).await.unwrap();
    assert_eq!(r.status().as_u16(), 303);
    assert!(r.headers()["set-cookie"]
        .to_str()
        .unwrap()
        .contains("Max-Age=0"));
    let after = plain
        .get(app.url(&board))
        .header("cookie", &session)
        .send()
        .await
        .unwrap();
    assert_eq!(after.status().as_u16(), 401, "the session is gone");

    // Removing the designer's token from the file ends its session (and the
    // bearer token) within the reload interval, without a restart.
    std::fs::write(
        app.dir.path().join("tokens"),
        format!("reader {READER} display\n"),
    )
    .unwrap();
    tokio::time::sleep(chango::service::http::auth::RELOAD_EVERY + Duration::from_millis(500))
        .await;
    let r = plain
        .get(app.url(&board))
        .header("cookie", &d_session)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 401);
    let r = app.get(&format!("/v1/launches/{LAUNCH}/selection")).await;
    assert_eq!(
        r.status().as_u16(),
        401,
        "the designer's bearer token is gone too"
    );
    app.stop().await;
}

/// The session cookie (`name=value`) a login or kiosk answer sets.
fn set_cookie_of(r: &reqwest::Response) -> String {
    r.headers()["set-cookie"]
        .to_str()
        .unwrap()
        .split(';')
        .next()
        .unwrap()
        .to_string()
}

/// Issue 24 item 1: browser sessions live in the store (only digests),
/// so a restart keeps them; a wall display's `/kiosk` link opens a
/// reader's session and redirects to an address without the token, and
/// refuses a designer token; a store that cannot read sessions answers
/// 503 JSON with Retry-After, not 500.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_survive_a_restart_and_kiosk_links_are_for_readers() {
    let app = TestApp::spawn_with(Options {
        tokens: true,
        ..Options::default()
    })
    .await;
    let j = post_and_wait(&app, &design_body("B1")).await;
    assert_eq!(j["state"], "succeeded");
    let plain = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap();
    let board = format!("/launches/{LAUNCH}");
    let kiosk = |token: &str| {
        plain
            .get(app.url(&format!(
                "/kiosk?token={token}&next={}",
                board.replace('/', "%2F")
            )))
            .send()
    };
    // A designer token opens nothing on a wall display; an unknown one neither.
    let r = kiosk(DESIGNER).await.unwrap();
    assert_eq!(r.status().as_u16(), 403);
    assert!(r.headers().get("set-cookie").is_none());
    let r = kiosk("not-a-known-token-at-all").await.unwrap();
    assert_eq!(r.status().as_u16(), 401);
    assert!(r.headers().get("set-cookie").is_none());
    // A reader's: a session, and the board's address without the token.
    let r = kiosk(READER).await.unwrap();
    assert_eq!(r.status().as_u16(), 303);
    assert_eq!(r.headers()["location"], board.as_str());
    assert_eq!(r.headers()["referrer-policy"], "no-referrer");
    let wall = set_cookie_of(&r);
    let wall_value = wall.split_once('=').unwrap().1.to_string();
    let page = |cookie: String| plain.get(app.url(&board)).header("cookie", cookie).send();
    let html = page(wall.clone()).await.unwrap().text().await.unwrap();
    assert!(html.contains("data-role=\"reader\""), "{html}");
    assert!(
        !html.contains("id=\"select-form\""),
        "a wall display has no form"
    );
    // It cannot write, through the form or /v1.
    let r = plain
        .post(app.url(&format!("{board}/selection")))
        .header("cookie", &wall)
        .header("content-type", "application/x-www-form-urlencoded")
        .body("version=1&note=x")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 403);
    // A designer's session through the form.
    let r = plain
        .post(app.url("/login"))
        .header("content-type", "application/x-www-form-urlencoded")
        .body(format!("token={DESIGNER}&next=%2F"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 303);
    let console = set_cookie_of(&r);
    let dir = app.stop().await;

    // Only digests are stored: neither cookie value nor token is in the file.
    let db = std::fs::read(dir.path().join("chango.db")).unwrap();
    let has = |s: &str| db.windows(s.len()).any(|w| w == s.as_bytes());
    assert!(!has(&wall_value), "the cookie value is stored");
    assert!(!has(READER) && !has(DESIGNER), "a token is stored");
    assert!(
        has(&sha256_hex(wall_value.as_bytes())),
        "its digest is stored"
    );

    // A restart on the same file: both sessions still open the board.
    let app = TestApp::spawn_with(Options {
        tokens: true,
        dir: Some(dir),
        ..Options::default()
    })
    .await;
    let page = |cookie: String| plain.get(app.url(&board)).header("cookie", cookie).send();
    let r = page(wall.clone()).await.unwrap();
    assert_eq!(
        r.status().as_u16(),
        200,
        "the wall display's session survived"
    );
    assert!(r.text().await.unwrap().contains("data-role=\"reader\""));
    let r = page(console.clone()).await.unwrap();
    assert_eq!(r.status().as_u16(), 200, "the designer's session survived");
    assert!(r.text().await.unwrap().contains("id=\"select-form\""));
    let dir = app.stop().await;

    // A store that cannot read sessions: 503 JSON with Retry-After.
    {
        use sqlx::Connection;
        let url = format!("sqlite://{}", dir.path().join("chango.db").display());
        let mut c = sqlx::SqliteConnection::connect(&url).await.unwrap();
        sqlx::query("DROP TABLE sessions")
            .execute(&mut c)
            .await
            .unwrap();
        c.close().await.unwrap();
    }
    let app = TestApp::spawn_with(Options {
        tokens: true,
        dir: Some(dir),
        ..Options::default()
    })
    .await;
    let r = plain
        .get(app.url(&board))
        .header("cookie", &wall)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 503);
    assert!(r.headers().contains_key("retry-after"));
    let e: Value = r.json().await.unwrap();
    assert_eq!(e["error"]["code"], "store_unavailable", "{e}");
    app.stop().await;
}

/// Issue 24 items 1, 3, 4 and the cheap poll: on the board, a NO-GO table
/// selected from the form gets a confirmation step naming the failed
/// indicators (nothing stored until it is confirmed with a note), and the
/// log says it was confirmed over NO-GO; the versions' list shows each
/// version's verdict on the newest balloon and the form is pre-filled with
/// the version in force; a balloon's warnings are on its row and in the
/// verdict; a newest balloon older than the setting makes the verdict
/// STALE; an unchanged live part answers 304 with no body.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_board_confirms_a_no_go_selection_and_shows_warnings_and_age() {
    let app = TestApp::spawn_with(Options {
        tokens: true,
        tweak: Some(|s| s.board_max_balloon_age_min = 60.0),
        ..Options::default()
    })
    .await;
    assert_eq!(
        post_and_wait(&app, &design_body("B-0900")).await["state"],
        "succeeded"
    );
    // The second balloon: a strong wind change, and released 30 h before
    // the planned launch.
    let mut second = changed_body("B-1130", 3.0);
    second["planned_launch_time"] = json!("1999-05-05T06:00:00Z");
    assert_eq!(post_and_wait(&app, &second).await["state"], "succeeded");
    let plain = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap();
    let board = format!("/launches/{LAUNCH}");
    let get = |path: String| {
        plain
            .get(app.url(&path))
            .header("authorization", format!("Bearer {DESIGNER}"))
            .send()
    };
    // Wait for v1's automatic check on B-1130 to be on the list: NO-GO.
    let start = std::time::Instant::now();
    let live = loop {
        let html = get(format!("{board}/live"))
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        if html.contains("tr class=\"version\" data-version=\"1\" data-verdict=\"NO-GO\"") {
            break html;
        }
        assert!(
            start.elapsed() < DESIGN_LIMIT,
            "v1 never NO-GO on the list: {html}"
        );
        tokio::time::sleep(Duration::from_millis(300)).await;
    };
    let line = &live[live
        .find("data-version=\"1\" data-verdict=\"NO-GO\"")
        .unwrap()..];
    let line = &line[..line.find("</tr>").unwrap()];
    assert!(line.contains("data-needs-confirm=\"true\""), "{line}");
    assert!(line.contains("over the limit on"), "{line}");
    // The warnings: on B-1130's row, and in the verdict (the newest).
    let row = &live[live
        .find("tr class=\"balloon\" data-balloon=\"B-1130\"")
        .unwrap()..];
    let row = &row[..row.find("</tr>").unwrap()];
    assert!(
        row.contains("data-code=\"release_time_far_from_planned\""),
        "{row}"
    );
    assert!(
        row.contains("data-code=\"wind_change_from_previous_version\""),
        "{row}"
    );
    let v = &live[live.find("id=\"verdict\"").unwrap()..];
    let v = &v[..v.find("</section>").unwrap()];
    assert!(v.contains("id=\"verdict-warnings\""), "{v}");
    assert!(v.contains("release_time_far_from_planned"), "{v}");
    // Released in 1999, the setting 60 min: STALE, grey, with why.
    assert!(v.starts_with("id=\"verdict\" class=\"STALE\""), "{v}");
    assert!(v.contains("data-stale=\"balloon-age\""), "{v}");
    assert!(v.contains("board_max_balloon_age_min"), "{v}");
    assert!(!v.contains("class=\"word\">GO<"), "{v}");
    // The ops page counts the warnings.
    let ops = get("/".into()).await.unwrap().text().await.unwrap();
    let ov = &ops[ops.find(&format!("data-launch=\"{LAUNCH}\"")).unwrap()..];
    let ov = &ov[..ov.find("</tr>").unwrap()];
    assert!(ov.contains("class=\"warnings-count\""), "{ov}");
    assert!(!ov.contains("data-newest=\"0\""), "{ov}");

    // The cheap poll: the same part again is a 304 without a body.
    let r = get(format!("{board}/live")).await.unwrap();
    let etag = r.headers()["etag"].to_str().unwrap().to_string();
    let full = r.bytes().await.unwrap().len();
    let r = plain
        .get(app.url(&format!("{board}/live")))
        .header("authorization", format!("Bearer {DESIGNER}"))
        .header("if-none-match", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 304);
    assert_eq!(r.headers()["etag"].to_str().unwrap(), etag);
    let empty = r.bytes().await.unwrap().len();
    assert_eq!(empty, 0);
    eprintln!("bytes per poll: {full} unchanged-before, {empty} with If-None-Match");

    // The form: at the top (after the verdict), pre-filled with the
    // version in force (v2, the latest: nothing selected yet).
    let page = get(board.clone()).await.unwrap().text().await.unwrap();
    let (at_verdict, at_form, at_live) = (
        page.find("id=\"verdict\"").unwrap(),
        page.find("id=\"select-form\"").unwrap(),
        page.find("id=\"live\"").unwrap(),
    );
    assert!(
        at_verdict < at_form && at_form < at_live,
        "the form is at the top"
    );
    let input = &page[page.find("id=\"select-version\"").unwrap()..];
    assert!(
        input[..input.find('>').unwrap()].contains("value=\"2\""),
        "{}",
        &input[..80]
    );

    // Selecting v1 (NO-GO on B-1130) from the form: the confirmation step.
    let post = |body: String| {
        plain
            .post(app.url(&format!("{board}/selection")))
            .header("authorization", format!("Bearer {DESIGNER}"))
            .header("content-type", "application/x-www-form-urlencoded")
            .body(body)
            .send()
    };
    let r = post("version=1&note=".into()).await.unwrap();
    assert_eq!(r.status().as_u16(), 409);
    let step = r.text().await.unwrap();
    assert!(step.contains("id=\"confirm-form\""), "{step}");
    assert!(step.contains("name=\"confirm\" value=\"no-go\""), "{step}");
    assert!(step.contains("id=\"confirm-failed\""), "{step}");
    assert!(
        step.contains("q·alpha_t") || step.contains("q·beta"),
        "{step}"
    );
    let (_, sel) = app
        .get_json(&format!("/v1/launches/{LAUNCH}/selection"))
        .await;
    assert!(
        sel["history"].as_array().unwrap().is_empty(),
        "nothing stored: {sel}"
    );
    // Confirmed without a note: refused, nothing stored.
    let r = post("version=1&confirm=no-go&note=".into()).await.unwrap();
    assert_eq!(r.status().as_u16(), 422);
    // Confirmed with a note: stored, and the log says over NO-GO.
    let r = post("version=1&confirm=no-go&note=flight+director+accepts".into())
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 303);
    let (_, sel) = app
        .get_json(&format!("/v1/launches/{LAUNCH}/selection"))
        .await;
    assert_eq!(sel["current"]["version"], 1, "{sel}");
    assert!(!sel["current"]["confirmed_over_no_go"].is_null(), "{sel}");
    let live = get(format!("{board}/live"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(live.contains("data-over-no-go=\"true\""), "{live}");
    assert!(live.contains("confirmed over NO-GO"), "{live}");
    assert!(live.contains("id=\"selected-over-no-go\""), "{live}");
    app.stop().await;
}
