//! Test harness: the real application on port 0 with a fresh SQLite file.
#![allow(dead_code)]

use std::path::PathBuf;
use std::time::{Duration, Instant};

use chango::engine::data::rra::cape_canaveral_winds_2006;
use chango::service::config::Settings;
use chango::service::Application;
use serde_json::{json, Value};

pub mod child;
pub mod invariants;
pub mod pg;

pub const DESIGNER: &str = "designer-token-0123456789";
pub const READER: &str = "reader-token-0123456789ab";

pub struct TestApp {
    pub base: String,
    pub client: reqwest::Client,
    pub dir: tempfile::TempDir,
    pub token: Option<String>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<anyhow::Result<()>>>,
}

pub struct Options {
    pub tokens: bool,
    pub workers: usize,
    pub queue_bound: usize,
    pub body_limit_bytes: usize,
    pub job_timeout_s: f64,
    pub shutdown_grace_s: u64,
    /// Add the `slow-reference` mission (the reference at a 5x finer step).
    pub slow_mission: bool,
    /// Reuse this directory (and its database) instead of a fresh one.
    pub dir: Option<tempfile::TempDir>,
    /// Cases per Monte Carlo chunk.
    pub mc_chunk_cases: u32,
    /// Any other setting, changed after the ones above.
    pub tweak: Option<fn(&mut Settings)>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            tokens: false,
            workers: 2,
            queue_bound: 16,
            body_limit_bytes: 4 * 1024 * 1024,
            job_timeout_s: 600.0,
            shutdown_grace_s: 5,
            slow_mission: false,
            dir: None,
            mc_chunk_cases: 16,
            tweak: None,
        }
    }
}

pub const SLOW_MISSION: &str = "slow-reference";

/// Write the `slow-reference` mission into `dir`: the reference mission with
/// a 4 ms integration step, so a design takes several times as long.
pub fn write_slow_mission(dir: &std::path::Path) {
    let mut m = serde_json::to_value(chango::engine::reference::MissionData::reference()).unwrap();
    m["id"] = json!(SLOW_MISSION);
    m["description"] = json!("the reference mission at a 4 ms step (tests)");
    m["mission"]["integration_step_s"] = json!(0.004);
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(
        dir.join("slow.json"),
        serde_json::to_string_pretty(&m).unwrap(),
    )
    .unwrap();
}

impl TestApp {
    pub async fn spawn() -> TestApp {
        TestApp::spawn_with(Options::default()).await
    }

    pub async fn spawn_with(o: Options) -> TestApp {
        let dir = o.dir.unwrap_or_else(|| tempfile::tempdir().unwrap());
        let mut s = Settings {
            listen: "127.0.0.1:0".parse().unwrap(),
            database_url: format!("sqlite://{}", dir.path().join("chango.db").display()),
            workers: o.workers,
            queue_bound: o.queue_bound,
            body_limit_bytes: o.body_limit_bytes,
            shutdown_grace_s: o.shutdown_grace_s,
            job_timeout_s: o.job_timeout_s,
            montecarlo_chunk_cases: o.mc_chunk_cases,
            // Small statistical checks: they run on every test's balloons.
            protection_draws: 16,
            // The tests' balloons were released in 1999: the board's
            // balloon-age rule is off unless a test turns it on.
            board_max_balloon_age_min: 0.0,
            ..Settings::default()
        };
        if o.slow_mission {
            let md = dir.path().join("missions");
            write_slow_mission(&md);
            s.mission_dir = Some(md);
        }
        if let Some(tweak) = o.tweak {
            tweak(&mut s);
        }
        if o.tokens {
            let f = dir.path().join("tokens");
            std::fs::write(
                &f,
                format!("designer {DESIGNER} console\nreader {READER} display\n"),
            )
            .unwrap();
            s.tokens_file = Some(f);
        }
        let app = Application::build(s).await.expect("app builds");
        let base = format!("http://127.0.0.1:{}", app.port());
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(app.run_until(async move {
            let _ = rx.await;
        }));
        TestApp {
            base,
            client: reqwest::Client::new(),
            dir,
            token: o.tokens.then(|| DESIGNER.to_string()),
            stop: Some(tx),
            task: Some(task),
        }
    }

    /// The bound loopback address.
    pub fn addr(&self) -> std::net::SocketAddr {
        self.base
            .trim_start_matches("http://")
            .parse()
            .expect("the base is http://ip:port")
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    fn auth(&self, rb: reqwest::RequestBuilder) -> reqwest::RequestBuilder {
        match &self.token {
            Some(t) => rb.bearer_auth(t),
            None => rb,
        }
    }

    pub fn auth_get(&self, path: &str) -> reqwest::RequestBuilder {
        self.auth(self.client.get(self.url(path)))
    }

    /// GET an SVG route: asserts 200 and `image/svg+xml`, returns the body.
    pub async fn get_svg(&self, path: &str) -> String {
        let r = self.get(path).await;
        let status = r.status().as_u16();
        let ct = r
            .headers()
            .get("content-type")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_string();
        let body = r.text().await.unwrap();
        assert_eq!(status, 200, "{path}: {body}");
        assert_eq!(ct, "image/svg+xml", "{path}");
        body
    }

    pub async fn get(&self, path: &str) -> reqwest::Response {
        self.auth(self.client.get(self.url(path)))
            .send()
            .await
            .unwrap()
    }

    pub async fn get_json(&self, path: &str) -> (u16, Value) {
        let r = self.get(path).await;
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    pub async fn post_json(&self, path: &str, body: &Value) -> (u16, Value) {
        let r = self
            .auth(self.client.post(self.url(path)))
            .json(body)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    pub async fn post_raw(&self, path: &str, body: &str) -> (u16, Value) {
        let r = self
            .auth(self.client.post(self.url(path)))
            .header("content-type", "application/json")
            .body(body.to_string())
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    pub async fn delete(&self, path: &str) -> (u16, Value) {
        let r = self
            .auth(self.client.delete(self.url(path)))
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// Poll a job until it leaves queued/running.
    pub async fn wait_job(&self, id: &str, limit: Duration) -> Value {
        let start = Instant::now();
        loop {
            let (status, job) = self.get_json(&format!("/v1/jobs/{id}")).await;
            assert_eq!(status, 200, "{job}");
            let state = job["state"].as_str().unwrap().to_string();
            if state != "queued" && state != "running" {
                return job;
            }
            assert!(
                start.elapsed() < limit,
                "job {id} still {state} after {limit:?}: {job}"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    /// Poll a Monte Carlo set until it leaves queued/running; its last
    /// view and every `progress.cases_done` seen, in order.
    pub async fn wait_set(&self, id: &str, limit: Duration) -> (Value, Vec<u64>) {
        let start = Instant::now();
        let mut seen = Vec::new();
        loop {
            let (status, set) = self.get_json(&format!("/v1/montecarlo/{id}")).await;
            assert_eq!(status, 200, "{set}");
            seen.push(set["progress"]["cases_done"].as_u64().unwrap());
            let state = set["state"].as_str().unwrap().to_string();
            if state != "queued" && state != "running" {
                return (set, seen);
            }
            assert!(
                start.elapsed() < limit,
                "set {id} still {state} after {limit:?}: {set}"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Shut down gracefully; the directory (and database) is handed back.
    pub async fn stop(mut self) -> tempfile::TempDir {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(t) = self.task.take() {
            t.await.unwrap().unwrap();
        }
        self.dir
    }

    /// Wait until a job is running (a worker has claimed it).
    pub async fn wait_running(&self, id: &str, limit: Duration) -> Value {
        let start = Instant::now();
        loop {
            let (_, job) = self.get_json(&format!("/v1/jobs/{id}")).await;
            if job["state"] != "queued" {
                return job;
            }
            assert!(
                start.elapsed() < limit,
                "job {id} not started after {limit:?}"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
}

pub fn data_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join(rel)
}

pub fn sounding(name: &str) -> String {
    std::fs::read_to_string(data_path(&format!("soundings/{name}"))).unwrap()
}

pub const TAMPA: &str = "iem_raob_KTBW_1999050400Z.txt";
pub const BOISE: &str = "wyoming_BOI_72681_2010120912Z.txt";

/// The Tampa sounding's complete rows as JSON levels (geopotential
/// heights, hPa, deg C, knots and direction from).
pub fn tampa_levels() -> Value {
    let mut levels = Vec::new();
    for line in sounding(TAMPA).lines() {
        if line.trim_start().starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|x| x.parse::<f64>().unwrap_or(f64::NAN))
            .collect();
        if v.len() < 6 || v.iter().any(|x| !x.is_finite()) {
            continue;
        }
        levels.push(json!({
            "altitude_m": v[1], "pressure_hpa": v[0], "temperature_c": v[2],
            "wind_speed_kt": v[5], "wind_direction_deg": v[4],
        }));
    }
    json!({ "height_kind": "geopotential", "levels": levels })
}

pub fn slow_body(balloon: &str) -> Value {
    let mut b = design_body(balloon);
    b["mission"] = json!(SLOW_MISSION);
    b
}

pub fn design_body(balloon: &str) -> Value {
    json!({
        "mission": "sls-block1-reference",
        "pmbt_f": 72.0,
        "balloon": { "id": balloon, "release_time": "1999-05-04T00:00:00Z" },
        "profile": tampa_levels(),
    })
}

pub fn sounding_body(balloon: &str, file: &str) -> Value {
    json!({
        "mission": "sls-block1-reference",
        "balloon": { "id": balloon, "release_time": "1999-05-04T00:00:00Z" },
        "sounding": sounding(file),
    })
}

pub fn sha256_hex(bytes: &[u8]) -> String {
    chango::engine::flight::chi_table::sha256_hex(bytes)
}

/// A fresh application with one succeeded design per balloon on `launch`.
pub async fn designed_app(launch: &str, balloons: &[&str]) -> TestApp {
    let app = TestApp::spawn().await;
    for b in balloons {
        let (status, job) = app
            .post_json(&format!("/v1/launches/{launch}/designs"), &design_body(b))
            .await;
        assert_eq!(status, 202, "{job}");
        let done = app
            .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(120))
            .await;
        assert_eq!(done["state"], "succeeded", "{done}");
    }
    app
}

/// Standard deviations of May's wind components [m/s] at `z_m`, linearly
/// between the RRA rows (heights above mean sea level; the sounding's
/// geopotential heights are within tens of metres of them here).
pub fn may_sd(z_m: f64) -> (f64, f64) {
    let rows = cape_canaveral_winds_2006()
        .unwrap()
        .month(5)
        .unwrap()
        .rows();
    let i = rows
        .iter()
        .position(|r| r.altitude_msl_m >= z_m)
        .unwrap_or(rows.len() - 1)
        .max(1);
    let (a, b) = (&rows[i - 1], &rows[i]);
    let t = ((z_m - a.altitude_msl_m) / (b.altitude_msl_m - a.altitude_msl_m)).clamp(0.0, 1.0);
    (
        a.sd_u_m_s + t * (b.sd_u_m_s - a.sd_u_m_s),
        a.sd_v_m_s + t * (b.sd_v_m_s - a.sd_v_m_s),
    )
}

/// The Tampa sounding with a wind change of `k` RRA May standard
/// deviations added to both components (toward the east and the north)
/// over 6-18 km, with a cosine taper at each end (over 3 km), so the
/// shear stays inside the plausibility checks.
pub fn changed_body(balloon: &str, k: f64) -> Value {
    let mut body = design_body(balloon);
    const KT: f64 = 0.514_444;
    for l in body["profile"]["levels"].as_array_mut().unwrap() {
        let z = l["altitude_m"].as_f64().unwrap();
        let w = if (9_000.0..=15_000.0).contains(&z) {
            1.0
        } else if (6_000.0..9_000.0).contains(&z) {
            0.5 - 0.5 * (std::f64::consts::PI * (z - 6_000.0) / 3_000.0).cos()
        } else if (15_000.0..18_000.0).contains(&z) {
            0.5 + 0.5 * (std::f64::consts::PI * (z - 15_000.0) / 3_000.0).cos()
        } else {
            0.0
        };
        if w == 0.0 {
            continue;
        }
        let speed = l["wind_speed_kt"].as_f64().unwrap() * KT;
        let from = l["wind_direction_deg"].as_f64().unwrap().to_radians();
        // Toward east / north.
        let (mut u, mut v) = (-speed * from.sin(), -speed * from.cos());
        let (su, sv) = may_sd(z);
        u += w * k * su;
        v += w * k * sv;
        let s = u.hypot(v);
        let dir = (-u).atan2(-v).to_degrees().rem_euclid(360.0);
        l["wind_speed_kt"] = json!(s / KT);
        l["wind_direction_deg"] = json!(dir);
    }
    body
}

/// [`designed_app`] on launch `L` with one balloon, with tokens on.
pub async fn designed_app_with_tokens() -> TestApp {
    let app = TestApp::spawn_with(Options {
        tokens: true,
        ..Options::default()
    })
    .await;
    let (status, job) = app
        .post_json("/v1/launches/L/designs", &design_body("B-1"))
        .await;
    assert_eq!(status, 202, "{job}");
    let done = app
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(120))
        .await;
    assert_eq!(done["state"], "succeeded", "{done}");
    app
}
