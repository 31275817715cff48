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

use super::chi_tables::{load_version, table_and_case, version_url};
use super::AppState;
use crate::engine::design::engine_out_fit::EngineOutFit;
use crate::service::error::{ApiJson, ApiPath, AppError};
use crate::service::fits::{check_request, parse_id, result_of, spec_of, FitRequest};
use crate::service::jobs::run_cpu;
use crate::service::store::{FitRecord, JobState, NewFit};
use crate::service::time::now_rfc3339;

/// The URL of a fit.
pub fn fit_url(id: Uuid) -> String {
    format!("/v1/engine-out-fits/{id}")
}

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
        let rec = st.store.create_fit(fit).await?;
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

/// `GET /v1/engine-out-fits/{id}`.
pub async fn get_fit(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, AppError> {
    let rec = load(&st, &id).await?;
    fit_response(StatusCode::OK, rec)
}

/// A stored fit, or 404.
pub async fn load(st: &AppState, id: &str) -> Result<FitRecord, AppError> {
    let unknown = || AppError::not_found(format!("no engine-out fit {id:?}"));
    let uuid = parse_id(id).ok_or_else(unknown)?;
    st.store.get_fit(uuid).await?.ok_or_else(unknown)
}

/// The result of fit `id` for a table of `launch`: 404 for an unknown id,
/// 422 (field `fit`) for a fit of another launch or one not succeeded.
pub async fn usable_fit(
    st: &AppState,
    launch: &str,
    id: &str,
) -> Result<(FitRecord, EngineOutFit), AppError> {
    let rec = load(st, id).await?;
    if rec.launch != launch {
        return Err(AppError::invalid(
            "fit",
            format!(
                "fit {} was fitted on launch {:?}, not {launch:?}",
                rec.id, rec.launch
            ),
        ));
    }
    if rec.state != JobState::Succeeded {
        let why = match rec.state {
            JobState::Queued | JobState::Running => "has not finished".to_string(),
            state => format!(
                "is {}{}",
                state.as_str(),
                rec.error
                    .as_deref()
                    .map(|e| format!(": {e}"))
                    .unwrap_or_default()
            ),
        };
        return Err(AppError::invalid(
            "fit",
            format!(
                "fit {} {why}; only a succeeded fit has coefficients",
                rec.id
            ),
        ));
    }
    // Read back to check the stored request too.
    spec_of(&rec).map_err(AppError::internal)?;
    let fit = result_of(&rec)
        .map_err(AppError::internal)?
        .ok_or_else(|| {
            AppError::internal(anyhow::anyhow!("succeeded fit {} has no result", rec.id))
        })?;
    Ok((rec, fit))
}
