//! `GET /v1/jobs/{id}`, `DELETE /v1/jobs/{id}` and a launch's job list.

use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use serde_json::json;
use uuid::Uuid;

use super::AppState;
use crate::service::error::{ApiPath, AppError};
use crate::service::ids::check_id;
use crate::service::store::{JobProgress, JobRecord, JobState};
use crate::service::time::now_rfc3339;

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

fn parse_id(s: &str) -> Result<Uuid, AppError> {
    Uuid::parse_str(s).map_err(|_| AppError::not_found(format!("no job {s:?}")))
}

/// `GET /v1/jobs/{id}`.
pub async fn get_job(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, AppError> {
    let id = parse_id(&id)?;
    let rec = st
        .store
        .get_job(id)
        .await?
        .ok_or_else(|| AppError::not_found(format!("no job {id}")))?;
    Ok(job_response(&st, StatusCode::OK, rec))
}

/// `DELETE /v1/jobs/{id}`: cancel a queued or running job (409 once it
/// has finished).
pub async fn cancel(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, AppError> {
    let id = parse_id(&id)?;
    // The store first: a worker that claims the job after this finds it
    // cancelled; one that claimed it before registered its cancel flag
    // before claiming, so the flag below reaches it.
    let before = st
        .store
        .cancel_job(id, &now_rfc3339())
        .await?
        .ok_or_else(|| AppError::not_found(format!("no job {id}")))?;
    if before.is_terminal() {
        return Err(AppError::conflict(format!(
            "job {id} has already {}",
            before.as_str()
        )));
    }
    st.pool.queue().remove(id);
    st.pool.live().cancel(id);
    tracing::info!(job_id = %id, was = before.as_str(), "job cancelled");
    let rec = st
        .store
        .get_job(id)
        .await?
        .ok_or_else(|| AppError::internal(anyhow::anyhow!("cancelled job {id} vanished")))?;
    Ok(job_response(&st, StatusCode::OK, rec))
}

/// `GET /v1/launches/{launch}/jobs`: the launch's jobs, newest first.
pub async fn list_for_launch(
    State(st): State<AppState>,
    ApiPath(launch): ApiPath<String>,
) -> Result<Response, AppError> {
    check_id("launch", &launch)?;
    let jobs = st.store.list_jobs(&launch).await?;
    if jobs.is_empty() {
        return Err(AppError::not_found(format!("unknown launch {launch:?}")));
    }
    let jobs: Vec<JobView> = jobs.into_iter().map(|r| view(&st, r)).collect();
    Ok(Json(json!({ "launch": launch, "jobs": jobs })).into_response())
}
