//! Monte Carlo sets: `POST /v1/montecarlo` (a set as a job whose chunks of
//! cases run on the workers of every replica), `GET /v1/montecarlo/{id}`
//! (progress; the summary and plot links once done), `DELETE` (cancel),
//! `…/cases` (the stored outcomes as JSON lines, in index order) and
//! `…/plots/{name}.svg`.

use std::sync::Arc;

use axum::body::Body;
use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use bytes::Bytes;
use serde::Serialize;
use serde_json::value::RawValue;
use tracing::Instrument;
use uuid::Uuid;

use super::AppState;
use crate::engine::montecarlo::{MonteCarlo, PrepareSetError, SetSpec, Summary};
use crate::engine::reference::REFERENCE_MISSION_ID;
use crate::service::base::time::now_rfc3339;
use crate::service::domain::error::{ApiJson, ApiPath, AppError};
use crate::service::domain::ids::check_id;
use crate::service::store::{JobState, McCreated, McSetRecord, NewMcSet};
use crate::service::work::cpu::run_cpu;
use crate::service::work::montecarlo::{
    load_outcomes, spec_of, MonteCarloRequest, SetPlot, CASES_PAGE,
};
use crate::service::work::representation::{self, Effort, Extra, Representation};

/// The URL of a set.
pub fn set_url(id: Uuid) -> String {
    format!("/v1/montecarlo/{id}")
}

#[derive(Debug, Serialize)]
struct Progress {
    cases_done: u32,
    cases_total: u32,
    fraction: f64,
    chunks_done: u32,
    chunks_total: u32,
}

#[derive(Debug, Serialize)]
struct PlotUrls {
    iterations: String,
    separation_errors: String,
    alpha_peaks: String,
}

/// A set as clients see it.
#[derive(Debug, Serialize)]
struct SetView {
    id: Uuid,
    url: String,
    state: JobState,
    mission: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    key: Option<String>,
    spec: Box<RawValue>,
    created_at: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    started_at: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    finished_at: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
    progress: Progress,
    cases_url: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    summary: Option<Box<RawValue>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    plots: Option<PlotUrls>,
}

fn raw(json: String) -> Result<Box<RawValue>, AppError> {
    RawValue::from_string(json).map_err(AppError::internal)
}

fn view(rec: McSetRecord) -> Result<SetView, AppError> {
    let done = rec.state == JobState::Succeeded;
    Ok(SetView {
        id: rec.id,
        url: set_url(rec.id),
        state: rec.state,
        mission: rec.mission,
        key: rec.key,
        spec: raw(rec.spec)?,
        created_at: rec.created_at,
        started_at: rec.started_at,
        finished_at: rec.finished_at,
        error: rec.error,
        progress: Progress {
            cases_done: rec.cases_done,
            cases_total: rec.cases_total,
            fraction: f64::from(rec.cases_done) / f64::from(rec.cases_total.max(1)),
            chunks_done: rec.chunks_done,
            chunks_total: rec.chunks_total,
        },
        cases_url: format!("{}/cases", set_url(rec.id)),
        summary: match (done, rec.summary) {
            (true, Some(s)) => Some(raw(s)?),
            _ => None,
        },
        plots: done.then(|| PlotUrls {
            iterations: plot_url(rec.id, SetPlot::Iterations),
            separation_errors: plot_url(rec.id, SetPlot::SeparationErrors),
            alpha_peaks: plot_url(rec.id, SetPlot::AlphaPeaks),
        }),
    })
}

fn set_response(status: StatusCode, rec: McSetRecord) -> Result<Response, AppError> {
    let url = set_url(rec.id);
    Ok((status, [(header::LOCATION, url)], Json(view(rec)?)).into_response())
}

fn plot_url(id: Uuid, which: SetPlot) -> String {
    format!("/v1/montecarlo/{id}/plots/{}.svg", which.name())
}

fn parse_id(s: &str) -> Result<Uuid, AppError> {
    Uuid::parse_str(s).map_err(|_| AppError::not_found(format!("no Monte Carlo set {s:?}")))
}

async fn load(st: &AppState, id: &str) -> Result<McSetRecord, AppError> {
    let id = parse_id(id)?;
    st.store
        .get_mc_set(id)
        .await?
        .ok_or_else(|| AppError::not_found(format!("no Monte Carlo set {id}")))
}

/// A post with a key seen before: the same set (200) when it asks for the
/// same set, 409 when it asks for another.
fn existing(rec: McSetRecord, mission: &str, spec: &SetSpec) -> Result<Response, AppError> {
    let stored: Option<SetSpec> = serde_json::from_str(&rec.spec).ok();
    if rec.mission == mission && stored.as_ref() == Some(spec) {
        tracing::info!(set_id = %rec.id, "Monte Carlo key posted again: existing set");
        set_response(StatusCode::OK, rec)
    } else {
        Err(AppError::conflict(format!(
            "key {:?} belongs to set {} with another mission or spec",
            rec.key.as_deref().unwrap_or(""),
            rec.id
        ))
        .with_field("key"))
    }
}

/// `POST /v1/montecarlo`: check the set (the spec's rules, the mission,
/// then the preparation itself: the nominal design), store it queued with
/// its chunks and answer 202. Nothing is stored for a refused post.
pub async fn post_set(
    State(st): State<AppState>,
    ApiJson(req): ApiJson<MonteCarloRequest>,
) -> Result<Response, AppError> {
    let mission_id = req
        .mission
        .clone()
        .unwrap_or_else(|| REFERENCE_MISSION_ID.to_string());
    check_id("mission", &mission_id)?;
    if let Some(k) = &req.key {
        check_id("key", k)?;
    }
    let spec = req.spec();
    spec.validate().map_err(|e| AppError::from_case("", &e))?;
    let mission = st.missions.get(&mission_id).ok_or_else(|| {
        AppError::invalid(
            "mission",
            format!("unknown mission {mission_id:?} (see GET /v1/missions)"),
        )
    })?;
    if let Some(k) = &req.key {
        if let Some(rec) = st.store.find_mc_set(k).await? {
            return existing(rec, &mission_id, &spec);
        }
    }
    // The cap before the nominal design (seconds of CPU): a full queue
    // costs a refused post nothing. The insert checks it again, atomically.
    let cap = st.settings.max_queued_sets;
    let queued = st
        .store
        .mc_set_counts()
        .await?
        .into_iter()
        .find(|(s, _)| *s == JobState::Queued)
        .map_or(0, |(_, n)| n);
    if queued >= i64::try_from(cap).unwrap_or(i64::MAX) {
        return Err(sets_full(cap));
    }
    let id = Uuid::new_v4();
    let span = tracing::info_span!("montecarlo", set_id = %id);
    async move {
        let started = std::time::Instant::now();
        let month = spec.month;
        let mc = run_cpu(&st.cpu, move || MonteCarlo::prepare(&mission.data, spec))
            .await?
            .map_err(|e| match e {
                PrepareSetError::Case(e) => AppError::from_case("mission", &e),
                PrepareSetError::Nominal(e) => AppError::invalid(
                    "mission",
                    format!("the nominal design of the mission for month {month} failed: {e}"),
                ),
            })?;
        let set = NewMcSet {
            id,
            key: req.key.clone(),
            mission: mission_id.clone(),
            spec: serde_json::to_string(mc.spec()).map_err(AppError::internal)?,
            nominal: serde_json::to_string(&mc.nominal_solution()).map_err(AppError::internal)?,
            cases: mc.spec().cases,
            chunk_cases: st.settings.montecarlo_chunk_cases,
            created_at: now_rfc3339(),
        };
        let created = st
            .store
            .create_mc_set_capped(set, i64::try_from(cap).unwrap_or(i64::MAX))
            .await?
            .ok_or_else(|| sets_full(cap))?;
        match created {
            McCreated::New(rec) => {
                let spec = mc.spec().clone();
                st.montecarlo.insert_prepared(id, Arc::new(mc));
                st.pool.queue().notify_work();
                tracing::info!(
                    cases = spec.cases,
                    seed = spec.seed,
                    month = spec.month,
                    solver = spec.solver.as_str(),
                    chunks = rec.chunks_total,
                    prepare_s = started.elapsed().as_secs_f64(),
                    "Monte Carlo set accepted"
                );
                set_response(StatusCode::ACCEPTED, rec)
            }
            // A concurrent post with the same key won the insert.
            McCreated::Existing(rec) => existing(rec, &mission_id, mc.spec()),
        }
    }
    .instrument(span)
    .await
}

/// When to post again after a refusal at the cap, s: a chunk of cases
/// takes seconds to minutes, and the queue moves a set at a time.
const SETS_FULL_RETRY_S: u64 = 60;

/// 429 + Retry-After: `max_queued_sets` sets are queued (the service's
/// backlog, not its health, as a launch's designs at their cap).
fn sets_full(cap: usize) -> AppError {
    let mut e = AppError::new(
        StatusCode::TOO_MANY_REQUESTS,
        "montecarlo_queue_full",
        format!(
            "{cap} Monte Carlo sets are queued already (max_queued_sets); \
             retry in about {SETS_FULL_RETRY_S} s"
        ),
    );
    e.retry_after_s = Some(SETS_FULL_RETRY_S);
    e
}

/// `GET /v1/montecarlo/{id}`.
pub async fn get_set(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, AppError> {
    let rec = load(&st, &id).await?;
    set_response(StatusCode::OK, rec)
}

/// `DELETE /v1/montecarlo/{id}`: no further chunk runs; the outcomes
/// stored so far stay (409 once the set has ended).
pub async fn cancel_set(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, AppError> {
    let id = parse_id(&id)?;
    let before = st
        .store
        .cancel_mc_set(id, &now_rfc3339())
        .await?
        .ok_or_else(|| AppError::not_found(format!("no Monte Carlo set {id}")))?;
    if before.is_terminal() {
        return Err(AppError::conflict(format!(
            "Monte Carlo set {id} has already {}",
            before.as_str()
        )));
    }
    // Chunks running here stop after their case; elsewhere at their next
    // lease renewal (the store says cancelled).
    let stopped = st.montecarlo.cancel(id);
    tracing::info!(set_id = %id, was = before.as_str(), chunks_here = stopped, "Monte Carlo set cancelled");
    let rec = st
        .store
        .get_mc_set(id)
        .await?
        .ok_or_else(|| AppError::internal(anyhow::anyhow!("cancelled set {id} vanished")))?;
    set_response(StatusCode::OK, rec)
}

/// `GET /v1/montecarlo/{id}/cases`: every stored outcome, one JSON object
/// a line, in index order (read from the store a page at a time; while
/// the set runs, those stored so far).
pub async fn cases(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, AppError> {
    let rec = load(&st, &id).await?;
    let store = st.store.clone();
    let id = rec.id;
    let pages = futures_util::stream::unfold(Some(0u32), move |from| {
        let store = store.clone();
        async move {
            let from = from?;
            match store.list_mc_cases(id, from, CASES_PAGE).await {
                Ok(page) if page.is_empty() => None,
                Ok(page) => {
                    let next = (page.len() == CASES_PAGE as usize)
                        .then(|| page.last().map(|c| c.index + 1))
                        .flatten();
                    let mut buf =
                        Vec::with_capacity(page.iter().map(|c| c.outcome.len() + 1).sum());
                    for c in &page {
                        buf.extend_from_slice(c.outcome.as_bytes());
                        buf.push(b'\n');
                    }
                    Some((Ok::<_, std::io::Error>(Bytes::from(buf)), next))
                }
                Err(e) => {
                    tracing::error!(set_id = %id, error = ?e, "reading outcomes for /cases");
                    Some((Err(std::io::Error::other("store error")), None))
                }
            }
        }
    });
    // Fused: a consumer may poll again after the end (the compression
    // layer's reader does), and `unfold` panics when polled after it ended.
    let mut resp = Body::from_stream(futures_util::StreamExt::fuse(pages)).into_response();
    resp.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/x-ndjson"),
    );
    Ok(resp)
}

/// The tag of a set's plot (inside the quotes; the coding's suffix follows).
fn etag(id: Uuid, which: SetPlot) -> String {
    format!("mc-{id}-{}-{}", which.name(), env!("CARGO_PKG_VERSION"))
}

const PLOT_HEADERS: Extra<'static> = Extra {
    vary_accept: false,
    cache_control: Some("private, max-age=3600"),
    header: None,
};

fn title(rec: &McSetRecord, spec: &SetSpec) -> String {
    let short: String = rec.id.to_string().chars().take(8).collect();
    format!(
        "Monte Carlo {short}: {} cases, {}, month {}, seed {}",
        spec.cases,
        spec.solver.as_str(),
        spec.month,
        spec.seed
    )
}

/// A finished set's plot: rendered off the runtime from the stored summary
/// (the histogram) or outcomes (the others), once per process, then served
/// from memory; a finished set never changes, so the ETag is the set, the
/// plot and the service version.
async fn plot(
    st: &AppState,
    id: &str,
    which: SetPlot,
    headers: &HeaderMap,
) -> Result<Response, AppError> {
    let rec = load(st, id).await?;
    if rec.state != JobState::Succeeded {
        return Err(AppError::conflict(format!(
            "Monte Carlo set {} is {}: its plots exist once it has succeeded",
            rec.id,
            rec.state.as_str()
        )));
    }
    let tag = etag(rec.id, which);
    let coded = representation::etag(&tag, representation::negotiate(headers));
    if representation::not_modified(headers, &coded) {
        return representation::not_modified_response(&coded, PLOT_HEADERS);
    }
    let svg = match st.montecarlo.plot(rec.id, which) {
        Some(svg) => svg,
        None => {
            let (spec, _) = spec_of(&rec)?;
            let title = title(&rec, &spec);
            let started = std::time::Instant::now();
            let svg = match which {
                SetPlot::Iterations => {
                    let summary: Summary =
                        serde_json::from_str(rec.summary.as_deref().unwrap_or("null"))
                            .map_err(AppError::internal)?;
                    run_cpu(&st.cpu, move || {
                        crate::plot::montecarlo::iteration_histogram_svg(&title, &summary)
                    })
                    .await?
                }
                SetPlot::SeparationErrors | SetPlot::AlphaPeaks => {
                    let outcomes = load_outcomes(st.store.as_ref(), rec.id)
                        .await
                        .map_err(AppError::internal)?;
                    run_cpu(&st.cpu, move || match which {
                        SetPlot::SeparationErrors => {
                            crate::plot::montecarlo::separation_error_scatter_svg(&title, &outcomes)
                        }
                        _ => {
                            crate::plot::montecarlo::alpha_peak_distribution_svg(&title, &outcomes)
                        }
                    })
                    .await?
                }
            };
            tracing::info!(
                set_id = %rec.id,
                plot = which.name(),
                seconds = started.elapsed().as_secs_f64(),
                "Monte Carlo plot rendered"
            );
            let svg = Arc::new(svg);
            st.montecarlo.put_plot(rec.id, which, svg.clone());
            svg
        }
    };
    Representation::tagged(
        "image/svg+xml",
        tag,
        Bytes::from(svg.as_bytes().to_vec()),
        Effort::OnTheFly,
    )
    .respond(&st.cpu, headers, PLOT_HEADERS)
    .await
}

/// `GET /v1/montecarlo/{id}/plots/iterations.svg`.
pub async fn iterations_plot(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    plot(&st, &id, SetPlot::Iterations, &headers).await
}

/// `GET /v1/montecarlo/{id}/plots/separation_errors.svg`.
pub async fn separation_errors_plot(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    plot(&st, &id, SetPlot::SeparationErrors, &headers).await
}

/// `GET /v1/montecarlo/{id}/plots/alpha_peaks.svg`.
pub async fn alpha_peaks_plot(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    plot(&st, &id, SetPlot::AlphaPeaks, &headers).await
}
