//! `GET /v1/jobs/{id}`, `DELETE /v1/jobs/{id}` and a launch's job list.

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;
use uuid::Uuid;

use super::job_view::{job_response, view, JobView};
use super::AppState;
use crate::service::base::time::now_rfc3339;
use crate::service::domain::error::{ApiPath, AppError};
use crate::service::domain::ids::check_id;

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
