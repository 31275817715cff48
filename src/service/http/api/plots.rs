//! Plots of stored versions as SVG: the Chi Table (optionally over another
//! version), the winds it was designed on, the design space (computed off
//! the runtime once per version and cached), and assessment plots (kept in
//! memory for a while after the assessment that made them). Each answer
//! has an ETag (the SHA-256 of the SVG) and is compressed as the client
//! accepts (`representation`).

use std::collections::{BTreeMap, HashMap, VecDeque};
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
use crate::engine::models::case::EnvironmentCase;
use crate::engine::models::model::Model;
use crate::plot::{self, WindProfile};
use crate::service::domain::error::{ApiPath, ApiQuery, AppError};
use crate::service::domain::profile::ProfileInput;
use crate::service::domain::request::DesignRequest;
use crate::service::work::cache::version_url;
use crate::service::work::cpu::run_cpu;
use crate::service::work::representation::{Effort, Extra, Representation};

/// Grid points per axis of the service's design-space plot.
pub const DESIGN_SPACE_GRID: usize = 25;

/// Assessment plots kept (oldest dropped first).
const ASSESSMENT_PLOTS_KEPT: usize = 64;

/// Computed plots: design spaces per (launch, version), computed once even
/// under concurrent requests; recent assessment plots by id.
#[derive(Default)]
pub struct PlotCache {
    design_spaces: Mutex<HashMap<(String, i64), Arc<SvgCell>>>,
    assessments: Mutex<Assessments>,
}

/// A plot computed at most once.
type SvgCell = OnceCell<Arc<Representation>>;

/// Assessment plots in arrival order, and by id with their (launch, version).
type Assessments = (
    VecDeque<Uuid>,
    BTreeMap<Uuid, (String, i64, Arc<Representation>)>,
);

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

    /// Keep an assessment's plot; returns its id.
    pub fn put_assessment(&self, launch: &str, version: i64, svg: String) -> Uuid {
        let id = Uuid::new_v4();
        let rep = Arc::new(svg_representation(svg, Effort::Kept));
        let mut g = self.assessments.lock().unwrap_or_else(|e| e.into_inner());
        g.0.push_back(id);
        g.1.insert(id, (launch.to_string(), version, rep));
        while g.0.len() > ASSESSMENT_PLOTS_KEPT {
            if let Some(old) = g.0.pop_front() {
                g.1.remove(&old);
            }
        }
        id
    }

    fn assessment(&self, launch: &str, version: i64, id: Uuid) -> Option<Arc<Representation>> {
        let g = self.assessments.lock().unwrap_or_else(|e| e.into_inner());
        g.1.get(&id)
            .filter(|(l, v, _)| l == launch && *v == version)
            .map(|(_, _, s)| s.clone())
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

/// `GET /v1/launches/{launch}/chi-tables/{version}/assessments/{id}/plot.svg`.
pub async fn assessment_plot(
    State(st): State<AppState>,
    ApiPath((launch, version, id)): ApiPath<(String, String, String)>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let v = load_version(&st, &launch, &version).await?;
    let id = Uuid::parse_str(&id)
        .map_err(|_| AppError::bad_request("id must be a UUID").with_field("id"))?;
    match st.plots.assessment(&launch, v.head.version, id) {
        Some(svg) => svg_response(&st, &headers, &svg).await,
        None => Err(AppError::not_found(format!(
            "no assessment plot {id} for {} (plots are kept in memory for the {ASSESSMENT_PLOTS_KEPT} latest assessments)",
            version_url(&launch, v.head.version)
        ))),
    }
}
