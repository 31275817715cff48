//! Liveness, readiness and metrics: open routes, no token.

use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;

use super::AppState;
use crate::service::error::AppError;
use crate::service::metrics::Gauges;

/// `GET /healthz`: the process answers.
pub async fn healthz() -> Json<serde_json::Value> {
    Json(json!({ "status": "ok" }))
}

/// `GET /readyz`: the database answers (within 5 s), every worker alive,
/// missions loaded; 503 naming what is not. The body names the backend,
/// the database's answer time and this replica.
pub async fn readyz(State(st): State<AppState>) -> Response {
    let mut problems = Vec::new();
    let backend = st.store.backend().as_str();
    let started = std::time::Instant::now();
    let ping = tokio::time::timeout(std::time::Duration::from_secs(5), st.store.ping()).await;
    let ping_ms = started.elapsed().as_secs_f64() * 1e3;
    let database_ok = match ping {
        Ok(Ok(())) => true,
        Ok(Err(e)) => {
            tracing::warn!(error = ?e, backend, "readiness: database unreachable");
            problems.push(format!("database ({backend}) unreachable"));
            false
        }
        Err(_) => {
            tracing::warn!(backend, "readiness: database did not answer within 5 s");
            problems.push(format!("database ({backend}) did not answer within 5 s"));
            false
        }
    };
    let alive = st.pool.alive();
    let workers = st.pool.workers();
    if alive < workers {
        problems.push(format!("{alive} of {workers} design workers running"));
    }
    if st.missions.is_empty() {
        problems.push("no mission loaded".to_string());
    }
    if problems.is_empty() {
        Json(json!({
            "status": "ready",
            "replica": st.store.replica(),
            "database": {
                "backend": backend,
                "ok": database_ok,
                "ping_ms": (ping_ms * 1000.0).round() / 1000.0,
            },
            "workers": workers,
            "missions": st.missions.len(),
            "queue_depth": st.pool.queue().depth(),
        }))
        .into_response()
    } else {
        let mut e = AppError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "not_ready",
            problems.join("; "),
        );
        e.retry_after_s = Some(5);
        e.into_response()
    }
}

/// `GET /metrics`: Prometheus text.
pub async fn metrics(State(st): State<AppState>) -> Result<Response, AppError> {
    let counts = st.store.job_counts().await?;
    let sets = st.store.mc_set_counts().await?;
    let g = Gauges {
        montecarlo_sets_by_state: sets.into_iter().map(|(s, n)| (s.as_str(), n)).collect(),
        jobs_by_state: counts.into_iter().map(|(s, n)| (s.as_str(), n)).collect(),
        queue_depth: st.pool.queue().depth(),
        workers_busy: st.pool.busy(),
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
