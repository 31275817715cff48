//! Engine-out coefficient fits: `POST …/chi-tables/{version}/engine-out-fit`
//! (a fit of (c1, c2) on that version, run as a job on the workers) and
//! `GET /v1/engine-out-fits/{id}` (its state and, once done, its result).
//! A succeeded fit's coefficients can be used by `…/adjusted?fit={id}`.

use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use serde_json::value::RawValue;
use tracing::Instrument;
use uuid::Uuid;

use super::fit_lookup::{fit_url, load};
use super::versions::{load_version, table_and_case};
use super::AppState;
use crate::service::base::time::now_rfc3339;
use crate::service::domain::error::{ApiJson, ApiPath, AppError};
use crate::service::store::{FitRecord, JobState, NewFit};
use crate::service::work::cache::version_url;
use crate::service::work::cpu::run_cpu;
use crate::service::work::fits::{check_request, FitRequest};

/// A fit as clients see it.
#[derive(Serialize)]
struct FitView {
    id: Uuid,
    url: String,
    state: JobState,
    launch: String,
    version: i64,
    version_url: String,
    chi_table_sha256: String,
    request: Box<RawValue>,
    attempt: i64,
    created_at: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    started_at: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    finished_at: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    result: Option<Box<RawValue>>,
}

fn view(rec: FitRecord) -> Result<FitView, AppError> {
    let raw = |s: String| RawValue::from_string(s).map_err(AppError::internal);
    Ok(FitView {
        id: rec.id,
        url: fit_url(rec.id),
        state: rec.state,
        version_url: version_url(&rec.launch, rec.version),
        launch: rec.launch,
        version: rec.version,
        chi_table_sha256: rec.chi_table_sha256,
        request: raw(rec.request)?,
        attempt: rec.attempt,
        created_at: rec.created_at,
        started_at: rec.started_at,
        finished_at: rec.finished_at,
        error: rec.error,
        result: match (rec.state, rec.result) {
            (JobState::Succeeded, Some(r)) => Some(raw(r)?),
            _ => None,
        },
    })
}

fn fit_response(status: StatusCode, rec: FitRecord) -> Result<Response, AppError> {
    let url = fit_url(rec.id);
    Ok((status, [(header::LOCATION, url)], Json(view(rec)?)).into_response())
}

/// `POST /v1/launches/{launch}/chi-tables/{version}/engine-out-fit`:
/// check the request against the version's case, store the fit queued
/// and answer 202 with its URL. Nothing is stored for a refused post.
pub async fn post_fit(
    State(st): State<AppState>,
    ApiPath((launch, version)): ApiPath<(String, String)>,
    ApiJson(req): ApiJson<FitRequest>,
) -> Result<Response, AppError> {
    let v = load_version(&st, &launch, &version).await?;
    let (table, case) = table_and_case(&st, &v).await?;
    let spec = run_cpu(&st.cpu, move || check_request(&req, &table, &case))
        .await?
        .map_err(|e| AppError::from_case("", &e))?
        .0;
    let id = Uuid::new_v4();
    let span =
        tracing::info_span!("fit", fit_id = %id, launch = %v.launch, version = v.head.version);
    async move {
        let fit = NewFit {
            id,
            launch: v.launch.clone(),
            version: v.head.version,
            chi_table_sha256: v.head.sha256.clone(),
            request: serde_json::to_string(&spec).map_err(AppError::internal)?,
            created_at: now_rfc3339(),
        };
        let cap = st.settings.max_queued_fits_per_launch;
        let Some(rec) = st
            .store
            .create_fit_capped(fit, i64::try_from(cap).unwrap_or(i64::MAX))
            .await?
        else {
            // The launch's own backlog: 429, and the fit was not stored.
            let mut e = AppError::new(
                StatusCode::TOO_MANY_REQUESTS,
                "launch_fit_queue_full",
                format!(
                    "launch {} has {cap} engine-out fits queued already \
                     (max_queued_fits_per_launch); retry in about {FITS_FULL_RETRY_S} s",
                    v.launch
                ),
            );
            e.retry_after_s = Some(FITS_FULL_RETRY_S);
            return Err(e);
        };
        // Wake an idle worker: the fit is in the store.
        st.pool.queue().notify_work();
        tracing::info!(
            solver = spec.solver.as_str(),
            cases = spec.engine_out_times_s.len(),
            "engine-out fit accepted"
        );
        fit_response(StatusCode::ACCEPTED, rec)
    }
    .instrument(span)
    .await
}

/// When to post again after a refusal at the cap, s: a fit takes seconds
/// (Levenberg–Marquardt) to minutes (Powell).
const FITS_FULL_RETRY_S: u64 = 60;

/// `DELETE /v1/engine-out-fits/{id}`: cancel a queued or running fit (a
/// running one stops before its next flight here, or at its next lease
/// renewal on another replica; nothing of it is stored). 409 once the fit
/// has finished.
pub async fn cancel_fit(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, AppError> {
    let rec = load(&st, &id).await?;
    let id = rec.id;
    // The store first: a worker that claims the fit after this finds it
    // cancelled; one that runs it sees the flag below.
    let before = st
        .store
        .cancel_fit(id, &now_rfc3339())
        .await?
        .ok_or_else(|| AppError::not_found(format!("no engine-out fit {id}")))?;
    if before.is_terminal() {
        return Err(AppError::conflict(format!(
            "engine-out fit {id} has already {}",
            before.as_str()
        )));
    }
    let here = st.pool.cancel_fit(id);
    tracing::info!(fit_id = %id, launch = %rec.launch, was = before.as_str(), running_here = here, "engine-out fit cancelled");
    let rec = load(&st, &id.to_string()).await?;
    fit_response(StatusCode::OK, rec)
}

/// `GET /v1/engine-out-fits/{id}`.
pub async fn get_fit(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, AppError> {
    let rec = load(&st, &id).await?;
    fit_response(StatusCode::OK, rec)
}
