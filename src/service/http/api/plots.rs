//! Plots of stored versions as SVG: the Chi Table (optionally over another
//! version), the winds it was designed on, the design space (computed off
//! the runtime once per version and cached), every stored assessment's plot
//! and every stored statistical check's plot, drawn again from what is
//! stored with them (so they answer after a restart, on any replica, the
//! same bytes). Each answer
//! has an ETag (the SHA-256 of the SVG) and is compressed as the client
//! accepts (`representation`).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use axum::extract::State;
use axum::http::HeaderMap;
use axum::response::Response;
use bytes::Bytes;
use serde::Deserialize;
use tokio::sync::OnceCell;
use uuid::Uuid;

use super::table_figure::{table_svg, version_label};
use super::versions::{load_version, table_and_case};
use super::AppState;
use crate::engine::design::{design, DesignOptions};
use crate::engine::environment::PrepareParams;
use crate::engine::flight::verdict::LoadVerdict;
use crate::engine::models::case::EnvironmentCase;
use crate::engine::models::model::Model;
use crate::engine::montecarlo::protection::ProtectionResult;
use crate::plot::{self, WindProfile};
use crate::service::domain::error::{ApiPath, ApiQuery, AppError};
use crate::service::domain::profile::ProfileInput;
use crate::service::domain::request::DesignRequest;
use crate::service::work::cache::version_url;
use crate::service::work::cpu::run_cpu;
use crate::service::work::representation::{Effort, Extra, Representation};

/// Grid points per axis of the service's design-space plot.
pub const DESIGN_SPACE_GRID: usize = 25;

/// Computed plots: design spaces per (launch, version), computed once even
/// under concurrent requests.
#[derive(Default)]
pub struct PlotCache {
    design_spaces: Mutex<HashMap<(String, i64), Arc<SvgCell>>>,
}

/// A plot computed at most once.
type SvgCell = OnceCell<Arc<Representation>>;

impl std::fmt::Debug for PlotCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlotCache").finish_non_exhaustive()
    }
}

impl PlotCache {
    fn design_space_cell(&self, launch: &str, version: i64) -> Arc<SvgCell> {
        self.design_spaces
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .entry((launch.to_string(), version))
            .or_default()
            .clone()
    }
}

fn svg_representation(svg: String, effort: Effort) -> Representation {
    Representation::hashed("image/svg+xml", Bytes::from(svg), effort)
}

const PLOT_HEADERS: Extra<'static> = Extra {
    vary_accept: false,
    cache_control: Some("private, max-age=60"),
    header: None,
};

async fn svg_response(
    st: &AppState,
    headers: &HeaderMap,
    rep: &Representation,
) -> Result<Response, AppError> {
    rep.respond(&st.cpu, headers, PLOT_HEADERS).await
}

/// Query of the table plot.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompareQuery {
    /// Another version of the same launch (or `latest`) drawn dashed.
    #[serde(default)]
    pub compare: Option<String>,
}

/// `GET /v1/launches/{launch}/chi-tables/{version}/plot.svg`.
pub async fn table_plot(
    State(st): State<AppState>,
    ApiPath((launch, version)): ApiPath<(String, String)>,
    ApiQuery(q): ApiQuery<CompareQuery>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let svg = table_svg(&st, &launch, &version, q.compare.as_deref()).await?;
    svg_response(&st, &headers, &svg_representation(svg, Effort::OnTheFly)).await
}

/// `GET /v1/launches/{launch}/chi-tables/{version}/winds.svg`: the measured
/// profile of the post, the month's mean and the prepared wind.
pub async fn winds_plot(
    State(st): State<AppState>,
    ApiPath((launch, version)): ApiPath<(String, String)>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let v = load_version(&st, &launch, &version).await?;
    let (_, case) = table_and_case(&st, &v).await?;
    let env: EnvironmentCase = serde_json::from_str(&v.environment).map_err(AppError::internal)?;
    let req: Option<DesignRequest> = serde_json::from_str(&v.request).ok();
    let title = format!("Winds: {launch} {}", version_label(&v));
    let svg = run_cpu(&st.cpu, move || {
        let mut profiles = Vec::new();
        // The post was checked when it was accepted; parsing it again
        // cannot fail short of a corrupted store, and then the measured
        // series is simply left out.
        if let Some(m) = req.and_then(|r| {
            ProfileInput::of(
                r.profile.as_ref(),
                r.sounding.as_deref(),
                r.sounding_pick.as_deref(),
                0,
            )
            .ok()
        }) {
            let n_g = PrepareParams::from_mission(&case.mission).geoid_undulation_m;
            let label = if m.measured.is_wind_only() {
                "measured (wind profiler)"
            } else {
                "measured (balloon)"
            };
            profiles.push(WindProfile::measured(label, &m.measured, n_g));
        }
        if let Some(mm) = &case.mission.monthly_mean {
            profiles.push(WindProfile::mean("monthly mean", mm));
        }
        profiles.push(WindProfile::prepared("prepared (design)", &env.wind));
        plot::winds_svg(&title, &profiles, 60_000.0)
    })
    .await?;
    svg_response(&st, &headers, &svg_representation(svg, Effort::OnTheFly)).await
}

/// `GET /v1/launches/{launch}/chi-tables/{version}/design-space.svg`: the
/// design re-run with its evaluated points recorded (it reproduces the
/// stored solution: the design is deterministic) and J on a grid around
/// it. CPU work off the runtime, computed once per version.
pub async fn design_space_plot(
    State(st): State<AppState>,
    ApiPath((launch, version)): ApiPath<(String, String)>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let v = load_version(&st, &launch, &version).await?;
    let cell = st.plots.design_space_cell(&launch, v.head.version);
    let svg = cell
        .get_or_try_init(|| async {
            let (_, case) = table_and_case(&st, &v).await?;
            let title = format!("Design space: {launch} {}", version_label(&v));
            let started = std::time::Instant::now();
            let svg = run_cpu(&st.cpu, move || -> Result<String, AppError> {
                let model = Model::from_case(&case).map_err(|e| AppError::from_case("case", &e))?;
                let run = design(
                    &model,
                    DesignOptions {
                        trace_points: true,
                        ..Default::default()
                    },
                    |_| std::ops::ControlFlow::Continue(()),
                )
                .map_err(|e| AppError::internal(anyhow::anyhow!("re-running the design: {e}")))?;
                let plot::DesignSpaceFrame {
                    solution: sol,
                    path,
                    window,
                } = plot::design_space_frame(run, &case);
                let ds =
                    plot::evaluate_design_space(&model, window, DESIGN_SPACE_GRID, 1, sol, path);
                Ok(plot::design_space_svg(&title, &ds))
            })
            .await??;
            tracing::info!(
                launch = %launch,
                version = v.head.version,
                seconds = started.elapsed().as_secs_f64(),
                "design space computed"
            );
            Ok::<_, AppError>(Arc::new(svg_representation(svg, Effort::Kept)))
        })
        .await?;
    svg_response(&st, &headers, svg).await
}

/// `GET /v1/launches/{launch}/chi-tables/{version}/assessments/{id}/plot.svg`:
/// the plot of stored assessment `id` (posted, automatic or at a
/// selection) of that version, drawn from its stored figure and its stored
/// `load_verdict` (`plot::assessment_svg`), off the runtime.
pub async fn assessment_plot(
    State(st): State<AppState>,
    ApiPath((launch, version, id)): ApiPath<(String, String, String)>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let v = load_version(&st, &launch, &version).await?;
    let id = Uuid::parse_str(&id).map_err(|_| {
        AppError::bad_request(format!("assessment id must be a UUID (got {id:?})")).with_field("id")
    })?;
    let here = version_url(&launch, v.head.version);
    let a = st
        .store
        .get_assessment(&launch, id)
        .await?
        .filter(|a| a.version == v.head.version)
        .ok_or_else(|| AppError::not_found(format!("{here} has no assessment {id}")))?;
    let Some(figure) = st.store.get_assessment_figure(&launch, id).await? else {
        return Err(AppError::not_found(format!(
            "assessment {id} of {here} has no plot (its table could not be flown, or it was stored before plots were)"
        )));
    };
    let svg = run_cpu(&st.cpu, move || -> Result<String, AppError> {
        let figure: plot::AssessmentFigure =
            serde_json::from_str(&figure).map_err(AppError::internal)?;
        let body: serde_json::Value = serde_json::from_str(&a.body).map_err(AppError::internal)?;
        let verdict: Option<LoadVerdict> =
            serde_json::from_value(body["load_verdict"].clone()).map_err(AppError::internal)?;
        Ok(plot::assessment_svg(&figure, verdict.as_ref()))
    })
    .await??;
    svg_response(&st, &headers, &svg_representation(svg, Effort::OnTheFly)).await
}

/// `GET /v1/launches/{launch}/protections/{id}/plot.svg`: the plot of
/// stored statistical check `id` (each indicator's peak over the draws,
/// the limit, the judged percentile and the balloon's own peak), drawn from
/// its stored result (`plot::protection::protection_svg`), off the runtime.
pub async fn protection_plot(
    State(st): State<AppState>,
    ApiPath((launch, id)): ApiPath<(String, String)>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    super::require_launch(&st, &launch).await?;
    let id = Uuid::parse_str(&id).map_err(|_| {
        AppError::bad_request(format!("statistical check id must be a UUID (got {id:?})"))
            .with_field("id")
    })?;
    let Some(p) = st
        .store
        .list_protections(&launch)
        .await?
        .into_iter()
        .find(|p| p.id == id)
    else {
        return Err(AppError::not_found(format!(
            "launch {launch:?} has no statistical check {id}"
        )));
    };
    let title = format!(
        "Statistical check: {launch} v{} on balloon {}",
        p.version, p.balloon_id
    );
    let svg = run_cpu(&st.cpu, move || -> Result<String, AppError> {
        let result: ProtectionResult =
            serde_json::from_str(&p.result).map_err(AppError::internal)?;
        Ok(plot::protection::protection_svg(&title, &result))
    })
    .await??;
    svg_response(&st, &headers, &svg_representation(svg, Effort::OnTheFly)).await
}
