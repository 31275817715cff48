//! The table that will fly, and the launch's stored assessments.
//!
//! - `POST /v1/launches/{launch}/selection` (designer): append a selection
//!   to the launch's audit log (who, when, which version and its SHA-256,
//!   a note). The log is never edited: a new selection is a new entry.
//! - `GET /v1/launches/{launch}/selection`: the table in force (the latest
//!   selection, or the latest version while none has been made) and the
//!   log, newest first.
//! - `GET /v1/launches/{launch}/chi-tables/selected`: for the 6-DOF
//!   consumer, the selected version's bodies exactly as
//!   `…/chi-tables/{version}` gives them (JSON views or the CSV), with
//!   `X-Chi-Table-Version` and `X-Chi-Table-Selection` saying which.
//! - `GET /v1/launches/{launch}/assessments[/{id}]`: the stored
//!   assessments (automatic checks of each balloon, and posted ones).

use axum::extract::State;
use axum::http::{HeaderMap, HeaderName, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use serde::Deserialize;
use serde_json::{json, Value};
use uuid::Uuid;

use super::selecting::append_selection;
use super::version_body::{respond_version, FormatQuery};
use super::{no_such_version, require_launch, AppState};
use crate::service::domain::error::{ApiJson, ApiPath, ApiQuery, AppError};
use crate::service::domain::ids::check_id;
use crate::service::http::auth::Caller;
use crate::service::store::{AssessmentKind, AssessmentRecord, ProtectionRecord, SelectionRecord};
use crate::service::work::cache::version_url;
use crate::service::work::checks::{selected, Selected};
use crate::service::work::protection::{combined_word, summary_json};

/// The body of a selection.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SelectionRequest {
    /// The version that will fly.
    pub version: i64,
    /// Why (optional; required with `confirm`).
    #[serde(default)]
    pub note: Option<String>,
    /// `"no-go"`: select a table that is not GO on the newest balloon
    /// anyway (with a note); refused with 409 `selection_not_go` without it.
    #[serde(default)]
    pub confirm: Option<String>,
}

/// A selection's JSON.
pub fn selection_json(s: &SelectionRecord) -> Value {
    json!({
        "seq": s.seq,
        "version": s.version,
        "version_url": version_url(&s.launch, s.version),
        "chi_table_sha256": s.chi_table_sha256,
        "note": s.note,
        "selected_by": { "label": s.selected_by, "role": s.role },
        "selected_at": s.created_at,
        "confirmed_over_no_go": s
            .over_no_go
            .as_deref()
            .map(|o| serde_json::from_str::<Value>(o).unwrap_or_else(|_| json!(o))),
        "prev_sha256": s.prev_sha256,
        "entry_sha256": s.entry_sha256,
    })
}

/// `POST /v1/launches/{launch}/selection`.
pub async fn post_selection(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    ApiPath(launch): ApiPath<String>,
    ApiJson(req): ApiJson<SelectionRequest>,
) -> Result<Response, AppError> {
    let s = append_selection(
        &st,
        &launch,
        &caller,
        req.version,
        req.note.as_deref().unwrap_or(""),
        req.confirm.as_deref(),
    )
    .await?;
    Ok((StatusCode::CREATED, Json(selection_json(&s))).into_response())
}

/// The table in force as JSON.
pub fn in_force_json(launch: &str, sel: Option<&Selected>) -> Value {
    match sel {
        None => Value::Null,
        Some(s) => json!({
            "version": s.version,
            "version_url": version_url(launch, s.version),
            "source": if s.selection.is_some() { "selection" } else { "latest" },
        }),
    }
}

/// `GET /v1/launches/{launch}/selection`.
pub async fn get_selection(
    State(st): State<AppState>,
    ApiPath(launch): ApiPath<String>,
) -> Result<Response, AppError> {
    check_id("launch", &launch)?;
    require_launch(&st, &launch).await?;
    let history = st.store.list_selections(&launch).await?;
    let sel = selected(&*st.store, &launch).await?;
    Ok(Json(json!({
        "launch": launch,
        "in_force": in_force_json(&launch, sel.as_ref()),
        "current": history.first().map(selection_json),
        "history": history.iter().map(selection_json).collect::<Vec<_>>(),
    }))
    .into_response())
}

/// `GET /v1/launches/{launch}/chi-tables/selected`.
pub async fn get_selected(
    State(st): State<AppState>,
    ApiPath(launch): ApiPath<String>,
    ApiQuery(q): ApiQuery<FormatQuery>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    check_id("launch", &launch)?;
    let Some(sel) = selected(&*st.store, &launch).await? else {
        return Err(no_such_version(&st, &launch, "no chi table yet").await);
    };
    let mut resp = respond_version(&st, &launch, &sel.version.to_string(), &q, &headers).await?;
    let h = resp.headers_mut();
    h.insert(
        HeaderName::from_static("x-chi-table-version"),
        HeaderValue::from(sel.version),
    );
    let why = match &sel.selection {
        Some(s) => format!("selection {}", s.seq),
        None => "latest (none selected)".to_string(),
    };
    h.insert(
        HeaderName::from_static("x-chi-table-selection"),
        HeaderValue::from_str(&why).map_err(AppError::internal)?,
    );
    // What `selected` names changes with the next selection.
    h.insert(
        axum::http::header::CACHE_CONTROL,
        HeaderValue::from_static("no-cache"),
    );
    Ok(resp)
}

/// A stored assessment's JSON: its body, with the stored fields on top.
pub fn assessment_json(a: &AssessmentRecord) -> Value {
    let mut body: Value = serde_json::from_str(&a.body).unwrap_or_else(|_| json!({}));
    body["id"] = json!(a.id);
    body["url"] = json!(format!("/v1/launches/{}/assessments/{}", a.launch, a.id));
    body["kind"] = json!(a.kind.as_str());
    body["job_id"] = json!(a.job_id);
    body["verdict"] = json!(a.verdict);
    body["version"] = json!(a.version);
    body["chi_table_sha256"] = json!(a.chi_table_sha256);
    body["balloon_id"] = json!(a.balloon_id);
    body["created_at"] = json!(a.created_at);
    // The plot is the assessment's own, drawn from what is stored with it
    // (an assessment stored before that named an in-memory plot's id).
    if body.get("plot_url").is_some() {
        body["plot_url"] = json!(format!(
            "{}/assessments/{}/plot.svg",
            crate::service::work::cache::version_url(&a.launch, a.version),
            a.id
        ));
    }
    body
}

/// An automatic or selection-time check's JSON with its statistical check
/// (`statistical`: the summary, or `{"state": "pending"}`) and the
/// combined verdict (`combined_verdict`: GO only when both are GO). A
/// posted assessment has neither.
fn with_statistical(st: &AppState, a: &AssessmentRecord, all: &[ProtectionRecord]) -> Value {
    let mut body = assessment_json(a);
    if a.kind == AssessmentKind::Posted {
        return body;
    }
    let on = st.settings.protection_draws > 0;
    let p = all
        .iter()
        .find(|p| p.version == a.version && p.balloon_id == a.balloon_id);
    body["statistical"] = match p {
        Some(p) => summary_json(p),
        None if on && a.verdict == "GO" => json!({"state": "pending"}),
        None => Value::Null,
    };
    body["combined_verdict"] = json!(combined_word(&a.verdict, p, on));
    body
}

/// `GET /v1/launches/{launch}/assessments`: oldest first.
pub async fn list_assessments(
    State(st): State<AppState>,
    ApiPath(launch): ApiPath<String>,
) -> Result<Response, AppError> {
    check_id("launch", &launch)?;
    require_launch(&st, &launch).await?;
    let all = st.store.list_assessments(&launch).await?;
    let protections = st.store.list_protections(&launch).await?;
    Ok(Json(json!({
        "launch": launch,
        "assessments": all.iter().map(|a| with_statistical(&st, a, &protections)).collect::<Vec<_>>(),
    }))
    .into_response())
}

/// `GET /v1/launches/{launch}/protections`: the launch's statistical
/// checks (summaries), oldest first.
pub async fn list_protections(
    State(st): State<AppState>,
    ApiPath(launch): ApiPath<String>,
) -> Result<Response, AppError> {
    check_id("launch", &launch)?;
    require_launch(&st, &launch).await?;
    let all = st.store.list_protections(&launch).await?;
    Ok(Json(json!({
        "launch": launch,
        "protections": all.iter().map(summary_json).collect::<Vec<_>>(),
    }))
    .into_response())
}

/// `GET /v1/launches/{launch}/protections/{id}`: one statistical check in
/// full: its summary, the engine's spec and result (every draw's peaks) as
/// stored, so that it can be drawn again from its seed.
pub async fn get_protection(
    State(st): State<AppState>,
    ApiPath((launch, id)): ApiPath<(String, String)>,
) -> Result<Response, AppError> {
    check_id("launch", &launch)?;
    let id = Uuid::parse_str(&id).map_err(|_| {
        AppError::bad_request(format!("statistical check id must be a UUID (got {id:?})"))
            .with_field("id")
    })?;
    let all = st.store.list_protections(&launch).await?;
    let Some(p) = all.iter().find(|p| p.id == id) else {
        return Err(AppError::not_found(format!(
            "launch {launch:?} has no statistical check {id}"
        )));
    };
    let mut body = summary_json(p);
    body["job_id"] = json!(p.job_id);
    body["spec"] = serde_json::from_str(&p.spec).map_err(AppError::internal)?;
    body["result"] = serde_json::from_str(&p.result).map_err(AppError::internal)?;
    Ok(Json(body).into_response())
}

/// `GET /v1/launches/{launch}/assessments/{id}`.
pub async fn get_assessment(
    State(st): State<AppState>,
    ApiPath((launch, id)): ApiPath<(String, String)>,
) -> Result<Response, AppError> {
    check_id("launch", &launch)?;
    let id = Uuid::parse_str(&id).map_err(|_| {
        AppError::bad_request(format!("assessment id must be a UUID (got {id:?})")).with_field("id")
    })?;
    match st.store.get_assessment(&launch, id).await? {
        Some(a) => {
            let protections = st.store.list_protections(&launch).await?;
            Ok(Json(with_statistical(&st, &a, &protections)).into_response())
        }
        None => Err(AppError::not_found(format!(
            "launch {launch:?} has no assessment {id}"
        ))),
    }
}
