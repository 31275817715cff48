//! What every fault test asserts, whatever the fault: the answers it got
//! are in the contract (no 5xx but the documented 503s, each with
//! `Retry-After` and a JSON error), no version was lost or written twice,
//! and a refused request stored nothing. A fault test records every answer
//! in a [`Ledger`] and ends with these checks.
#![allow(dead_code)]

use std::sync::Mutex;
use std::time::{Duration, Instant};

use serde_json::Value;

/// The codes a 503 may carry (README, "Faults"); anything else in the 5xx
/// range is a bug. A new documented fault adds its code here.
pub const DOCUMENTED_503_CODES: &[&str] = &[
    // The design queue is full.
    "queue_full",
    // The process is stopping.
    "shutting_down",
    // The request took longer than request_timeout_s.
    "timeout",
    // The connection cap is reached (the reserve answers only the probes).
    "too_many_connections",
    // /readyz: something the service needs is missing.
    "not_ready",
    // The store cannot do what was asked (files unwritable, database gone
    // or without its schema); nothing was stored.
    "store_unavailable",
];

/// One answer a fault test received.
#[derive(Debug, Clone)]
pub struct Answer {
    /// What was asked (`GET /v1/...`).
    pub what: String,
    /// HTTP status.
    pub status: u16,
    /// `error.code` of a JSON error body.
    pub code: Option<String>,
    /// The `Retry-After` header.
    pub retry_after: Option<String>,
}

/// Every answer of a test, checked against the contract at the end.
#[derive(Debug, Default)]
pub struct Ledger {
    answers: Mutex<Vec<Answer>>,
}

impl Ledger {
    /// Record a response and hand back its status, headers and body.
    pub async fn record(
        &self,
        what: impl Into<String>,
        resp: reqwest::Response,
    ) -> (u16, reqwest::header::HeaderMap, bytes::Bytes) {
        let status = resp.status().as_u16();
        let headers = resp.headers().clone();
        let body = resp.bytes().await.unwrap_or_default();
        let code = serde_json::from_slice::<Value>(&body)
            .ok()
            .and_then(|v| v["error"]["code"].as_str().map(str::to_string));
        let retry_after = headers
            .get("retry-after")
            .and_then(|v| v.to_str().ok())
            .map(str::to_string);
        self.push(Answer {
            what: what.into(),
            status,
            code,
            retry_after,
        });
        (status, headers, body)
    }

    /// Record an answer read some other way (a raw socket).
    pub fn push(&self, a: Answer) {
        self.answers.lock().unwrap().push(a);
    }

    /// Every answer so far.
    pub fn answers(&self) -> Vec<Answer> {
        self.answers.lock().unwrap().clone()
    }

    /// No 5xx but a documented 503 with `Retry-After`; in particular no 500.
    pub fn assert_no_undocumented_5xx(&self) {
        let answers = self.answers();
        let bad: Vec<&Answer> = answers
            .iter()
            .filter(|a| a.status >= 500)
            .filter(|a| {
                !(a.status == 503
                    && a.retry_after.is_some()
                    && a.code
                        .as_deref()
                        .is_some_and(|c| DOCUMENTED_503_CODES.contains(&c)))
            })
            .collect();
        assert!(
            bad.is_empty(),
            "5xx answers outside the contract (only 503 + Retry-After with a code of {DOCUMENTED_503_CODES:?}): {bad:#?}"
        );
    }

    /// How many answers had this status.
    pub fn count(&self, status: u16) -> usize {
        self.answers().iter().filter(|a| a.status == status).count()
    }
}

/// The launch's versions are exactly 1..=n, each once, one per balloon
/// id, and the balloon ids are exactly `balloons` (in any order).
pub async fn assert_versions_exact(
    client: &reqwest::Client,
    base: &str,
    launch: &str,
    balloons: &[&str],
) {
    let r = client
        .get(format!("{base}/v1/launches/{launch}/chi-tables"))
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    let listing: Value = r.json().await.unwrap_or(Value::Null);
    if balloons.is_empty() {
        assert!(
            status == 404 || listing["versions"].as_array().is_some_and(|v| v.is_empty()),
            "{launch}: expected no version, got {status} {listing}"
        );
        return;
    }
    assert_eq!(status, 200, "{listing}");
    let versions = listing["versions"].as_array().unwrap();
    let mut numbers: Vec<i64> = versions
        .iter()
        .map(|v| v["version"].as_i64().unwrap())
        .collect();
    numbers.sort();
    let want: Vec<i64> = (1..=balloons.len() as i64).collect();
    assert_eq!(numbers, want, "{launch}: versions lost, doubled or gapped");
    let mut got: Vec<String> = versions
        .iter()
        .map(|v| v["balloon_id"].as_str().unwrap().to_string())
        .collect();
    got.sort();
    let mut want: Vec<String> = balloons.iter().map(|b| b.to_string()).collect();
    want.sort();
    assert_eq!(got, want, "{launch}: balloons of the versions");
}

/// A refused request stored nothing: no job of `balloon` on `launch`, and
/// so no version of it.
pub async fn assert_nothing_stored(
    client: &reqwest::Client,
    base: &str,
    launch: &str,
    balloon: &str,
) {
    let r = client
        .get(format!("{base}/v1/launches/{launch}/jobs"))
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    let jobs: Value = r.json().await.unwrap_or(Value::Null);
    if status == 404 {
        return;
    }
    assert_eq!(status, 200, "{jobs}");
    let stored: Vec<&Value> = jobs["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|j| j["balloon_id"] == balloon)
        .collect();
    assert!(
        stored.is_empty(),
        "a refused request for {launch}/{balloon} stored a job: {stored:?}"
    );
}

/// Poll `f` until it holds or `limit` passes; the time it took.
pub async fn within<F, Fut>(limit: Duration, what: &str, mut f: F) -> Duration
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    let start = Instant::now();
    loop {
        if f().await {
            return start.elapsed();
        }
        assert!(start.elapsed() < limit, "{what}: not within {limit:?}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}
