//! `POST /v1/launches/{launch}/designs`: the DOL console's call after each
//! balloon release, and after each wind profiler scan (a profile that gives
//! winds only, on the atmosphere of a balloon version of the launch:
//! [`atmosphere_lookup`]).

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use uuid::Uuid;

use super::atmosphere::{atmosphere_lookup, Looked};
use super::job_view::job_response;
use super::AppState;
use crate::engine::environment::warnings::{rms_wind_change_m_s, wind_change_warning};
use crate::engine::models::case::EnvironmentCase;
use crate::service::base::time::now_rfc3339;
use crate::service::domain::error::{ApiJson, ApiPath, AppError};
use crate::service::domain::ids::check_id;
use crate::service::domain::request::{AtmosphereLookup, DesignRequest, PreparedCase};
use crate::service::store::{Created, NewJob, VersionRecord, VersionSelector};
use crate::service::work::cpu::run_cpu;
use crate::service::work::worker::{NoPlace, QueuedJob};

/// Accept a design: 202 with the new job, 200 with the existing job when
/// the (launch, balloon id) was posted before, 503 + Retry-After when the
/// queue is full or the store cannot write, 429 + Retry-After when the
/// launch has `max_queued_per_launch` designs queued. Nothing is stored for
/// a refused post.
pub async fn post_design(
    State(st): State<AppState>,
    ApiPath(launch): ApiPath<String>,
    ApiJson(req): ApiJson<DesignRequest>,
) -> Result<Response, AppError> {
    check_id("launch", &launch)?;
    check_id("balloon.id", &req.balloon.id)?;
    if let Some(existing) = st.store.find_job(&launch, &req.balloon.id).await? {
        tracing::info!(job_id = %existing.id, balloon_id = %req.balloon.id, "balloon posted again: existing job");
        return Ok(job_response(&st, StatusCode::OK, existing));
    }
    let request_json = serde_json::to_string(&req).map_err(AppError::internal)?;
    let missions = st.missions.clone();
    let min_levels = st.settings.min_profile_levels;
    let balloon_id = req.balloon.id.clone();
    let Looked { atmosphere, latest } = atmosphere_lookup(&st, &launch, &req).await?;
    // The launch's latest version: read by the lookup already, or now.
    let latest = match latest {
        Some(read) => read,
        None => {
            st.store
                .get_version(&launch, VersionSelector::Latest)
                .await?
        }
    };
    // Preparing the environment, checking the model and comparing the wind
    // with the latest version's (its stored environment is JSON of up to
    // megabytes) is CPU work.
    let prepared = run_cpu(&st.cpu, move || {
        let mut prepared = req.prepare_with(&missions, min_levels, &atmosphere)?;
        if let Some(previous) = latest {
            note_wind_change(&mut prepared, &previous, &atmosphere)?;
        }
        Ok::<_, AppError>(prepared)
    })
    .await??;
    let place = match st.pool.queue().reserve() {
        Ok(p) => p,
        Err(NoPlace::Full) => {
            let retry = retry_after_s(&st);
            return Err(AppError::unavailable(
                "queue_full",
                format!(
                    "the design queue is full ({} waiting); retry in about {retry} s",
                    st.settings.queue_bound
                ),
                retry,
            ));
        }
        Err(NoPlace::ShuttingDown) => {
            return Err(AppError::unavailable(
                "shutting_down",
                "the service is shutting down; retry against the next start",
                5,
            ));
        }
    };
    let job = NewJob {
        id: Uuid::new_v4(),
        launch: launch.clone(),
        balloon_id,
        request: request_json,
        case_json: serde_json::to_string(&prepared.case).map_err(AppError::internal)?,
        provenance: serde_json::to_string(&prepared.provenance).map_err(AppError::internal)?,
        created_at: now_rfc3339(),
    };
    let cap = st.settings.max_queued_per_launch;
    let created = st
        .store
        .create_job_capped(job, i64::try_from(cap).unwrap_or(i64::MAX))
        .await?;
    let Some(created) = created else {
        // This launch's own backlog, not the service's health: 429, and
        // the job was not stored.
        let retry = retry_after_s(&st);
        let mut e = AppError::new(
            StatusCode::TOO_MANY_REQUESTS,
            "launch_queue_full",
            format!(
                "launch {launch} has {cap} designs queued already (max_queued_per_launch); \
                 retry in about {retry} s"
            ),
        );
        e.retry_after_s = Some(retry);
        return Err(e);
    };
    match created {
        Created::New(rec) => {
            let queued = QueuedJob::of(&rec);
            queued
                .span
                .in_scope(|| tracing::info!(month = prepared.month, "design accepted"));
            place.push(queued);
            Ok(job_response(&st, StatusCode::ACCEPTED, rec))
        }
        // A concurrent post of the same balloon won the insert.
        Created::Existing(rec) => Ok(job_response(&st, StatusCode::OK, rec)),
    }
}

/// Record the r.m.s. wind change over 5-20 km from the launch's latest
/// version `previous` in the provenance, with a warning when it is large.
/// The latest version's wind is the atmosphere source's when the post is a
/// scan on it (parsed once), else read from its stored environment.
fn note_wind_change(
    prepared: &mut PreparedCase,
    previous: &VersionRecord,
    atmosphere: &AtmosphereLookup,
) -> Result<(), AppError> {
    let parsed;
    let previous_wind = match atmosphere {
        AtmosphereLookup::Found(src) if src.version == previous.head.version => {
            &src.environment.wind
        }
        _ => match serde_json::from_str::<EnvironmentCase>(&previous.environment) {
            Ok(env) => {
                parsed = env;
                &parsed.wind
            }
            Err(_) => return Ok(()),
        },
    };
    let Some(rms) = rms_wind_change_m_s(previous_wind, &prepared.case.environment.wind) else {
        return Ok(());
    };
    let version = previous.head.version;
    if let Some(p) = prepared.provenance.as_object_mut() {
        p.insert(
            "wind_change_from_previous".into(),
            serde_json::json!({ "version": version, "rms_m_s_5_20_km": rms }),
        );
        if let Some(w) = wind_change_warning(rms, version) {
            if let Some(list) = p.get_mut("warnings").and_then(|v| v.as_array_mut()) {
                list.push(serde_json::to_value(w).map_err(AppError::internal)?);
            }
        }
    }
    Ok(())
}

/// Seconds until a place is likely free: the mean design time times the
/// queue length over the workers, within 1..=600.
fn retry_after_s(st: &AppState) -> u64 {
    let mean = st.metrics.mean_design_s().unwrap_or(10.0);
    let waves = (st.pool.queue().depth() as f64 / st.pool.workers().max(1) as f64).max(1.0);
    (mean * waves).ceil().clamp(1.0, 600.0) as u64
}
