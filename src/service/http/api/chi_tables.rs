//! A launch's Chi Table versions: the listing, one version (the full or
//! the light JSON view, or the flight table CSV whose SHA-256 the listing
//! gives) and what it was designed on (`…/environment`).

use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Deserialize;
use serde_json::{json, Map, Value};
use uuid::Uuid;

use super::version_body::{
    cached_version, respond_version, version_headers, wants_csv, FormatQuery,
};
use super::versions::{load_version, table_and_case};
use super::{require_launch, AppState};
use crate::engine::design::Targets;
use crate::engine::error::SimError;
use crate::engine::flight::adjust::apply_slip;
use crate::engine::flight::fly::{engine_out_table, fly_table, EngineOut, FlyError};
use crate::engine::flight::verdict::load_verdict;
use crate::engine::models::model::Model;
use crate::service::domain::error::{ApiJson, ApiPath, ApiQuery, AppError};
use crate::service::domain::ids::check_id;
use crate::service::domain::request::DesignRequest;
use crate::service::work::cache::version_url;
use crate::service::work::cpu::run_cpu;
use crate::service::work::representation::Extra;

/// `GET /v1/launches/{launch}/chi-tables`: versions, newest first.
pub async fn list(
    State(st): State<AppState>,
    ApiPath(launch): ApiPath<String>,
) -> Result<Response, AppError> {
    check_id("launch", &launch)?;
    let versions = st.store.list_versions(&launch).await?;
    if versions.is_empty() {
        require_launch(&st, &launch).await?;
    }
    let mut out = Vec::with_capacity(versions.len());
    for v in versions {
        let mut item = Map::new();
        item.insert("version".into(), v.version.into());
        item.insert("url".into(), version_url(&launch, v.version).into());
        item.insert("job_id".into(), v.job_id.to_string().into());
        item.insert("created_at".into(), v.created_at.into());
        if let Value::Object(summary) =
            serde_json::from_str(&v.summary).map_err(AppError::internal)?
        {
            item.extend(summary);
        }
        item.insert("balloon_id".into(), v.balloon_id.into());
        item.insert("chi_table_sha256".into(), v.sha256.into());
        out.push(Value::Object(item));
    }
    Ok(Json(json!({ "launch": launch, "versions": out })).into_response())
}

/// `GET /v1/launches/{launch}/chi-tables/{version|latest}`: the full JSON
/// view, `?view=light`, or the CSV (`Accept: text/csv`, `?format=csv`).
/// Bodies come from the version cache once built, in the coding the client
/// accepts; `If-None-Match` with the ETag of the representation answers 304.
pub async fn get_one(
    State(st): State<AppState>,
    ApiPath((launch, version)): ApiPath<(String, String)>,
    ApiQuery(q): ApiQuery<FormatQuery>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    respond_version(&st, &launch, &version, &q, &headers).await
}

/// `GET /v1/launches/{launch}/chi-tables/{version|latest}/environment`:
/// what the table was designed on, the request as posted (its measured
/// profile) and the prepared environment.
pub async fn environment(
    State(st): State<AppState>,
    ApiPath((launch, version)): ApiPath<(String, String)>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let cv = cached_version(&st, &launch, &version).await?;
    let extra = Extra {
        vary_accept: false,
        ..version_headers(&cv)
    };
    cv.environment.respond(&st.cpu, &headers, extra).await
}

fn finite_param(field: &str, v: Option<f64>) -> Result<Option<f64>, AppError> {
    match v {
        Some(x) if !x.is_finite() => Err(AppError::invalid(
            field,
            format!("must be a finite number (got {x})"),
        )),
        other => Ok(other),
    }
}

/// Query of the adjusted table.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdjustQuery {
    /// Launch slip [min] after the reference launch time (docs/MODEL.md §8).
    #[serde(default)]
    pub launch_slip_min: Option<f64>,
    /// Engine-out time since liftoff [s] (docs/MODEL.md §9).
    #[serde(default)]
    pub engine_out_s: Option<f64>,
    /// With `engine_out_s`: take (c1, c2) from this succeeded engine-out
    /// fit of the launch instead of the mission's.
    #[serde(default)]
    pub fit: Option<String>,
    /// `json` or `csv`.
    #[serde(default)]
    pub format: Option<String>,
}

/// `GET /v1/launches/{launch}/chi-tables/{version}/adjusted`: the table
/// with the launch-slip yaw bias and/or the engine-out I-Loads applied,
/// computed on request and never stored. The engine-out coefficients are
/// the mission's, or those of a stored fit (`fit=ID`: 404 for an unknown
/// fit, 422 for a fit of another launch or one not succeeded).
pub async fn adjusted(
    State(st): State<AppState>,
    ApiPath((launch, version)): ApiPath<(String, String)>,
    ApiQuery(q): ApiQuery<AdjustQuery>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let csv = wants_csv(
        &headers,
        &FormatQuery {
            format: q.format.clone(),
            view: None,
        },
    )?;
    let slip = finite_param("launch_slip_min", q.launch_slip_min)?;
    let t_eo = finite_param("engine_out_s", q.engine_out_s)?;
    if q.fit.is_some() && t_eo.is_none() {
        return Err(AppError::invalid(
            "fit",
            "a fit's coefficients apply to an engine out: give engine_out_s too",
        ));
    }
    if slip.is_none() && t_eo.is_none() {
        return Err(AppError::invalid(
            "launch_slip_min",
            "give launch_slip_min and/or engine_out_s",
        ));
    }
    let v = load_version(&st, &launch, &version).await?;
    let fit = match &q.fit {
        Some(id) => Some(super::fit_lookup::usable_fit(&st, &v.launch, id).await?),
        None => None,
    };
    let (table, case) = table_and_case(&st, &v).await?;
    let coefficients = fit
        .as_ref()
        .map_or(case.mission.engine_out, |(_, f)| f.coefficients());
    let adjusted = run_cpu(&st.cpu, move || -> Result<_, AppError> {
        let mut t = table;
        if let Some(s) = slip {
            t = apply_slip(&t, case.mission.launch_slip_yaw_bias.as_ref(), s)
                .map_err(|e| AppError::from_case("", &e))?;
        }
        let mut dh_eo_ft = None;
        if let Some(t_eo) = t_eo {
            let model = Model::from_case(&case).map_err(|e| AppError::from_case("case", &e))?;
            let (eo, dh) =
                engine_out_table(&model, &t, t_eo, &coefficients).map_err(|e| match e {
                    FlyError::Sim(SimError::Case(c)) => AppError::from_case("", &c),
                    other => AppError::invalid(
                        "engine_out_s",
                        format!("the flight to the engine out failed: {other}"),
                    ),
                })?;
            t = eo;
            dh_eo_ft = Some(dh);
        }
        Ok((t, dh_eo_ft, coefficients))
    })
    .await??;
    let (table, dh_eo_ft, coefficients) = adjusted;
    let text = table.to_csv();
    let sha = crate::engine::flight::chi_table::sha256_hex(text.as_bytes());
    if csv {
        let mut resp = (
            StatusCode::OK,
            [(header::CONTENT_TYPE, "text/csv; charset=utf-8")],
            text,
        )
            .into_response();
        resp.headers_mut().insert(
            "x-chi-table-sha256",
            HeaderValue::from_str(&sha).map_err(AppError::internal)?,
        );
        return Ok(resp);
    }
    Ok(Json(json!({
        "launch": v.launch,
        "version": v.head.version,
        "original_chi_table_sha256": v.head.sha256,
        "adjustments": {
            "launch_slip_min": slip,
            "engine_out_s": t_eo,
            "engine_out_delta_altitude_ft": dh_eo_ft,
            "engine_out_coefficients": t_eo.map(|_| coefficients),
            "engine_out_coefficients_source": t_eo.map(|_| if fit.is_some() { "fit" } else { "mission" }),
            "engine_out_fit": fit.as_ref().map(|(rec, _)| json!({
                "id": rec.id,
                "url": super::fit_lookup::fit_url(rec.id),
                "version": rec.version,
                "chi_table_sha256": rec.chi_table_sha256,
            })),
        },
        "chi_table_sha256": sha,
        "chi_table": table,
    }))
    .into_response())
}

/// Query of an assessment.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AssessQuery {
    /// Include the step-by-step histories.
    #[serde(default)]
    pub history: bool,
    /// Fly the engine-out flight (MODEL.md §9) with one core engine lost at
    /// this time since liftoff \[s\]: the table up to it, then the table
    /// modified at the flight's dh there.
    #[serde(default)]
    pub engine_out_s: Option<f64>,
    /// With `engine_out_s`: (c1, c2) of this succeeded fit of the launch
    /// instead of the mission's.
    #[serde(default)]
    pub fit: Option<String>,
}

/// `POST /v1/launches/{launch}/chi-tables/{version}/assessments`: fly the
/// version against a newer balloon profile, or a wind profiler's winds on a
/// balloon version's atmosphere (same body as a design), and report the
/// load indicators' peaks and the separation state. The assessment is
/// stored (kind `posted`, immutable, its verdict with it) and its `id` and
/// `url` returned.
pub async fn assess(
    State(st): State<AppState>,
    ApiPath((launch, version)): ApiPath<(String, String)>,
    ApiQuery(q): ApiQuery<AssessQuery>,
    ApiJson(req): ApiJson<DesignRequest>,
) -> Result<Response, AppError> {
    let t_eo = finite_param("engine_out_s", q.engine_out_s)?;
    if q.fit.is_some() && t_eo.is_none() {
        return Err(AppError::invalid(
            "fit",
            "a fit's coefficients apply to an engine out: give engine_out_s too",
        ));
    }
    let v = load_version(&st, &launch, &version).await?;
    let fit = match &q.fit {
        Some(id) => Some(super::fit_lookup::usable_fit(&st, &v.launch, id).await?),
        None => None,
    };
    let designed: Value = serde_json::from_str(&v.provenance).map_err(AppError::internal)?;
    if let Some(m) = designed["mission"].as_str() {
        if m != req.mission {
            return Err(AppError::invalid(
                "mission",
                format!(
                    "version {} was designed for mission {m:?}, not {:?}",
                    v.head.version, req.mission
                ),
            ));
        }
    }
    let (table, design_case) = table_and_case(&st, &v).await?;
    let engine_out = t_eo.map(|t| {
        EngineOut::modified(
            t,
            fit.as_ref()
                .map_or(design_case.mission.engine_out, |(_, f)| f.coefficients()),
        )
    });
    let fit_used = fit.as_ref().map(|(rec, _)| {
        json!({
            "id": rec.id,
            "url": super::fit_lookup::fit_url(rec.id),
            "version": rec.version,
            "chi_table_sha256": rec.chi_table_sha256,
        })
    });
    let missions = st.missions.clone();
    let min_levels = st.settings.min_profile_levels;
    let balloon_id = req.balloon.id.clone();
    // A wind profiler's winds fly on a balloon version's atmosphere, as in
    // a design post.
    let atmosphere = super::atmosphere::atmosphere_lookup(&st, &v.launch, &req)
        .await?
        .atmosphere;
    // The limits of the request's mission (the version's own, checked above).
    let limits = st.missions.get(&req.mission).map(|m| m.data.load_limits);
    let labels = (
        crate::service::work::checks::design_label(&v),
        format!("newer balloon ({balloon_id})"),
        crate::service::work::checks::assessment_title(&v, &balloon_id),
    );
    let (report, errors, cost, env_provenance, figure, verdict) =
        run_cpu(&st.cpu, move || -> Result<_, AppError> {
            let prepared = req.prepare_with(&missions, min_levels, &atmosphere)?;
            let model =
                Model::from_case(&prepared.case).map_err(|e| AppError::from_case("case", &e))?;
            let report = fly_table(&model, &table, engine_out.as_ref()).map_err(|e| match e {
                FlyError::Sim(SimError::Run(r)) => AppError::invalid(
                    prepared_field(&req),
                    format!("the table cannot be flown in this environment: {r}"),
                ),
                FlyError::Sim(SimError::Case(c)) if engine_out.is_some() => {
                    AppError::from_case("", &c)
                }
                other => AppError::internal(anyhow::anyhow!("flying a stored table: {other}")),
            })?;
            let verdict = limits.map(|l| load_verdict(&report.history, &l));
            let targets = Targets::of(&model);
            let errors = targets.errors(&report.separation);
            let cost = targets.cost(&report.separation);
            // The same table on the environment it was designed on, for the
            // plot: the two alpha_t histories side by side.
            let design_model =
                Model::from_case(&design_case).map_err(|e| AppError::from_case("case", &e))?;
            let designed = fly_table(&design_model, &table, engine_out.as_ref()).map_err(|e| {
                AppError::internal(anyhow::anyhow!(
                    "flying a stored table on its design case: {e}"
                ))
            })?;
            // The plot's figure: the verdict it draws is `verdict`, stored
            // below as the assessment's `load_verdict`.
            let figure = crate::plot::AssessmentFigure::of(
                &labels.2,
                &[
                    crate::plot::LabelledFlight {
                        label: labels.0,
                        report: &designed,
                    },
                    crate::plot::LabelledFlight {
                        label: labels.1,
                        report: &report,
                    },
                ],
                1,
            );
            Ok((
                report,
                errors,
                cost,
                prepared.case.environment.provenance,
                figure,
                verdict,
            ))
        })
        .await??;
    let id = Uuid::new_v4();
    let mut body = crate::service::work::checks::assessment_head(&v, &balloon_id);
    let flight = json!({
        "peaks": report.peaks,
        "load_verdict": verdict,
        "separation": report.separation,
        "separation_errors": errors,
        "cost": cost,
        "events": report.events,
        "engine_out": report.engine_out,
        "engine_out_fit": fit_used,
        "environment_provenance": env_provenance,
        "plot_url": crate::service::work::checks::assessment_plot_url(&v, id),
    });
    if let (Some(body), Value::Object(flight)) = (body.as_object_mut(), flight) {
        body.extend(flight);
    }
    // Stored as answered (without the history, which can be asked again),
    // with its plot's figure.
    body["id"] = json!(id);
    body["kind"] = json!("posted");
    body["url"] = json!(format!("/v1/launches/{}/assessments/{id}", v.launch));
    let verdict_word =
        crate::service::work::checks::verdict_word(verdict.as_ref().map(|x| x.verdict));
    st.store
        .store_assessment(crate::service::store::NewAssessment {
            id,
            launch: v.launch.clone(),
            version: v.head.version,
            chi_table_sha256: v.head.sha256.clone(),
            balloon_id: body["balloon_id"].as_str().unwrap_or_default().to_string(),
            job_id: None,
            kind: crate::service::store::AssessmentKind::Posted,
            verdict: verdict_word.to_string(),
            body: serde_json::to_string(&body).map_err(AppError::internal)?,
            created_at: crate::service::base::time::now_rfc3339(),
            figure: Some(serde_json::to_string(&figure).map_err(AppError::internal)?),
        })
        .await?;
    if q.history {
        body["history"] = serde_json::to_value(&report.history).map_err(AppError::internal)?;
    }
    Ok(Json(body).into_response())
}

fn prepared_field(req: &DesignRequest) -> &'static str {
    if req.sounding.is_some() {
        "sounding"
    } else {
        "profile"
    }
}
