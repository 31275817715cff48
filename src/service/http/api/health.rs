//! Liveness, readiness and metrics: open routes, no token.

use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;

use super::AppState;
use crate::service::base::metrics::Gauges;
use crate::service::domain::error::AppError;

/// `GET /healthz`: the process answers.
pub async fn healthz() -> Json<serde_json::Value> {
    Json(json!({ "status": "ok" }))
}

/// `GET /readyz`: the store takes a write (an upsert of this replica's
/// probe row, at most every 2 s; a fresher call gets the last answer) and
/// its schema is at this binary's migration, every worker is alive, the
/// missions are loaded; 503 naming what is not. The body names the
/// backend, the probe's time and age, and this replica.
pub async fn readyz(State(st): State<AppState>) -> Response {
    let mut problems = Vec::new();
    let backend = st.store.backend();
    let store = match tokio::time::timeout(READY_STORE_TIMEOUT, st.store_health.readiness()).await {
        Ok(r) => r,
        Err(_) => crate::service::store::guard::StoreReadiness {
            write: Err(format!(
                "the store did not answer the probe within {} ms",
                READY_STORE_TIMEOUT.as_millis()
            )),
            schema: None,
            schema_expected: st.store.schema_expected(),
            probe_ms: READY_STORE_TIMEOUT.as_secs_f64() * 1e3,
            age_s: 0.0,
        },
    };
    let store_problems = store.problems(backend);
    if !store_problems.is_empty() {
        tracing::warn!(backend = backend.as_str(), problems = ?store_problems, "readiness: store");
    }
    problems.extend(store_problems);
    // The breaker's word is fresher than a cached probe: a server found
    // gone makes the replica not ready at once.
    if let Some((reason, down_for)) = st.store_health.down() {
        problems.push(format!(
            "store ({}) is down ({reason}) for {:.1} s",
            backend.as_str(),
            down_for.as_secs_f64()
        ));
    }
    let alive = st.pool.alive();
    let workers = st.pool.workers();
    if alive < workers {
        problems.push(format!("{alive} of {workers} design workers running"));
    }
    if st.missions.is_empty() {
        problems.push("no mission loaded".to_string());
    }
    let round = |x: f64| (x * 1000.0).round() / 1000.0;
    let database = json!({
        "backend": backend.as_str(),
        "ok": store.ok(),
        "writes": store.write.is_ok(),
        "schema_version": store.schema,
        "schema_expected": store.schema_expected,
        "probe_ms": round(store.probe_ms),
        "probe_age_s": round(store.age_s),
    });
    if problems.is_empty() {
        Json(json!({
            "status": "ready",
            "replica": st.store.replica(),
            "database": database,
            "workers": workers,
            "workers_alive": alive,
            "missions": st.missions.len(),
            "queue_depth": st.pool.queue().depth(),
        }))
        .into_response()
    } else {
        let body = json!({
            "error": {
                "code": "not_ready",
                "message": problems.join("; "),
            },
            "status": "not_ready",
            "reason": problems.join("; "),
            "problems": problems,
            "replica": st.store.replica(),
            "database": database,
            "workers": workers,
            "workers_alive": alive,
        });
        (
            StatusCode::SERVICE_UNAVAILABLE,
            [(header::RETRY_AFTER, "5")],
            Json(body),
        )
            .into_response()
    }
}

/// Longest `/metrics` waits for the store's gauges.
const METRICS_STORE_TIMEOUT: std::time::Duration = std::time::Duration::from_millis(800);

/// Longest `/readyz` waits for the store's probe before answering that
/// the store did not answer.
const READY_STORE_TIMEOUT: std::time::Duration = std::time::Duration::from_millis(900);

/// `GET /metrics`: Prometheus text.
pub async fn metrics(State(st): State<AppState>) -> Result<Response, AppError> {
    // The process's own metrics are served while the store is down; the
    // store's gauges are left out then, and `chango_store_up` says 0. The
    // store's part is bounded: a scrape never waits on a store that hangs.
    let store_part = async {
        let counts = st.store.job_counts().await?;
        let sets = st.store.mc_set_counts().await?;
        let stats = st.store.stats().await?;
        anyhow::Ok((counts, sets, stats))
    };
    let (store_up, (counts, sets, stats)) =
        match tokio::time::timeout(METRICS_STORE_TIMEOUT, store_part).await {
            Ok(Ok(part)) => (true, part),
            _ => (false, Default::default()),
        };
    let t = &st.auth.throttle;
    let g = Gauges {
        store_up,
        auth_failures: (
            t.failed_logins.load(std::sync::atomic::Ordering::Relaxed),
            t.failed_bearers.load(std::sync::atomic::Ordering::Relaxed),
            t.throttled.load(std::sync::atomic::Ordering::Relaxed),
        ),
        store_size_bytes: (!stats.rows.is_empty()).then_some(stats.size_bytes),
        deepest_launch_queue: store_up.then_some(stats.deepest_launch_queue),
        launch_queue_cap: st.settings.max_queued_per_launch,
        store_rows: stats.rows,
        montecarlo_sets_by_state: sets.into_iter().map(|(s, n)| (s.as_str(), n)).collect(),
        jobs_by_state: counts.into_iter().map(|(s, n)| (s.as_str(), n)).collect(),
        queue_depth: st.pool.queue().depth(),
        workers_busy: st.pool.busy(),
        workers_alive: st.pool.alive(),
        ready: store_up
            && st.store_health.down().is_none()
            && st.pool.alive() >= st.pool.workers()
            && !st.missions.is_empty(),
        workers: st.pool.workers(),
        backend: st.store.backend().as_str(),
    };
    Ok((
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        st.metrics.render(&g),
    )
        .into_response())
}

/// Why the service is not serving yet, while it waits for its store at
/// start (see `Application::build`): what the store said, how many tries,
/// when the next is.
#[derive(Debug, Clone, Default)]
pub struct Starting {
    /// The store's answer at the last try.
    pub reason: String,
    /// Tries so far.
    pub attempts: u32,
    /// Seconds to the next try, as of the last.
    pub retry_in_s: f64,
}

/// The router served while the service waits for its store: `/healthz`
/// 200 (the process is alive and retrying), `/readyz` 503 naming why, and
/// every other route 503 `starting` with Retry-After (JSON error bodies).
pub fn starting_router(why: std::sync::Arc<std::sync::RwLock<Starting>>) -> axum::Router {
    use axum::routing::get;
    let retry = |s: &Starting| s.retry_in_s.ceil().clamp(1.0, 60.0) as u64;
    let ready = {
        let why = why.clone();
        move || {
            let s = why.read().unwrap_or_else(|e| e.into_inner()).clone();
            async move {
                let message = format!(
                    "starting: the store cannot be used yet ({}); try {} of opening it, the next in {:.1} s",
                    s.reason, s.attempts, s.retry_in_s
                );
                (
                    StatusCode::SERVICE_UNAVAILABLE,
                    [(header::RETRY_AFTER, retry(&s).to_string())],
                    Json(json!({
                        "error": { "code": "not_ready", "message": message },
                        "status": "starting",
                        "reason": s.reason,
                        "problems": [message],
                        "store_attempts": s.attempts,
                        "retry_in_s": s.retry_in_s,
                    })),
                )
                    .into_response()
            }
        }
    };
    let other = move || {
        let s = why.read().unwrap_or_else(|e| e.into_inner()).clone();
        async move {
            AppError::unavailable(
                "starting",
                format!(
                    "the service is starting: its store cannot be used yet ({})",
                    s.reason
                ),
                retry(&s),
            )
            .into_response()
        }
    };
    axum::Router::new()
        .route("/healthz", get(healthz))
        .route("/readyz", get(ready))
        .fallback(other)
}
