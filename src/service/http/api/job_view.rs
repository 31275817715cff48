//! A design job as clients see it, and the response that carries it with
//! its `Location`: answered by the job routes and by the design post.

use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use uuid::Uuid;

use super::AppState;
use crate::service::store::{JobProgress, JobRecord, JobState};

/// A job as clients see it.
#[derive(Debug, Serialize)]
pub struct JobView {
    id: Uuid,
    url: String,
    launch: String,
    balloon_id: String,
    state: JobState,
    attempt: i64,
    created_at: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    started_at: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    finished_at: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    progress: Option<JobProgress>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    version: Option<i64>,
    /// The replica that claimed it last.
    #[serde(skip_serializing_if = "Option::is_none")]
    replica: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    chi_table_url: Option<String>,
    /// Warnings about the profile (stored in the job's provenance).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    warnings: Vec<serde_json::Value>,
    /// A wind profiler's job: the balloon version whose atmosphere its
    /// winds are put on (the provenance's `atmosphere_from`).
    #[serde(skip_serializing_if = "Option::is_none")]
    atmosphere_from: Option<serde_json::Value>,
}

/// The `warnings` of a stored provenance (empty when absent).
pub fn warnings_of(provenance: &str) -> Vec<serde_json::Value> {
    serde_json::from_str::<serde_json::Value>(provenance)
        .ok()
        .and_then(|p| p.get("warnings").and_then(|w| w.as_array()).cloned())
        .unwrap_or_default()
}

/// The URL of a job.
pub fn job_url(id: Uuid) -> String {
    format!("/v1/jobs/{id}")
}

/// The view of a record, with live progress when a worker has it.
pub fn view(st: &AppState, rec: JobRecord) -> JobView {
    let progress = if rec.state == JobState::Running {
        st.pool.live().progress(rec.id).or(rec.progress)
    } else {
        rec.progress
    };
    let provenance = serde_json::from_str::<serde_json::Value>(&rec.provenance).ok();
    JobView {
        warnings: warnings_of(&rec.provenance),
        atmosphere_from: provenance
            .and_then(|mut p| p.get_mut("atmosphere_from").map(serde_json::Value::take))
            .filter(|a| !a.is_null()),
        id: rec.id,
        url: job_url(rec.id),
        chi_table_url: rec
            .version
            .map(|v| format!("/v1/launches/{}/chi-tables/{v}", rec.launch)),
        launch: rec.launch,
        balloon_id: rec.balloon_id,
        state: rec.state,
        attempt: rec.attempt,
        created_at: rec.created_at,
        started_at: rec.started_at,
        finished_at: rec.finished_at,
        progress,
        error: rec.error,
        version: rec.version,
        replica: rec.replica,
    }
}

/// A job response with its `Location`.
pub fn job_response(st: &AppState, status: StatusCode, rec: JobRecord) -> Response {
    let url = job_url(rec.id);
    (status, [(header::LOCATION, url)], Json(view(st, rec))).into_response()
}
