//! The HTTP contract: routes, shared state, and the layers every request
//! passes (trace span keyed by the matched route, response compression,
//! latency metrics, timeout, body limit, JSON errors, bearer auth on `/v1`).

mod atmosphere;
mod backup;
mod board;
pub(crate) mod board_data;
mod chi_tables;
mod designs;
pub mod edge;
pub(crate) mod embed;
mod fit_lookup;
mod fits;
mod health;
pub use health::{starting_router, Starting};
mod job_view;
mod jobs;
mod missions;
mod montecarlo;
mod ops;
pub mod plots;
mod selecting;
mod selection;
mod table_figure;
mod version_body;
mod versions;

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::{DefaultBodyLimit, MatchedPath, Request, State};
use axum::handler::Handler;
use axum::http::{header, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{delete, get, post};
use axum::Router;
use tokio::sync::Semaphore;
use tower_http::compression::predicate::{DefaultPredicate, Predicate};
use tower_http::compression::CompressionLayer;
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;

use super::auth::{require_page, require_token, Auth};
use crate::service::base::metrics::Metrics;
use crate::service::config::Settings;
use crate::service::domain::error::AppError;
use crate::service::domain::missions::Missions;
use crate::service::store::Store;
use crate::service::work::cache::VersionCache;
use crate::service::work::jobs::WorkerPool;
use crate::service::work::montecarlo::McRuntime;

/// Shared state, behind one `Arc`: axum clones the state for every layer
/// and handler a request passes through, so a clone is one reference count
/// (a struct of eleven `Arc`s made each read pay 22 contended atomic
/// operations per clone and drop; they were 8 % of the service's CPU under
/// the read load of `benches/load.sh`).
#[derive(Clone)]
pub struct AppState(Arc<Shared>);

impl AppState {
    /// The state of one service.
    pub fn new(shared: Shared) -> AppState {
        AppState(Arc::new(shared))
    }
}

impl std::ops::Deref for AppState {
    type Target = Shared;
    fn deref(&self) -> &Shared {
        &self.0
    }
}

/// What the handlers share.
pub struct Shared {
    /// Jobs and versions.
    pub store: Arc<dyn Store>,
    /// The same store's guard: readiness probes and fault state.
    pub store_health: Arc<crate::service::store::guard::Guarded>,
    /// Configured missions.
    pub missions: Arc<Missions>,
    /// Design workers and their queue.
    pub pool: Arc<WorkerPool>,
    /// Metrics.
    pub metrics: Arc<Metrics>,
    /// Finished version bodies.
    pub versions: Arc<VersionCache>,
    /// Settings in force.
    pub settings: Arc<Settings>,
    /// Bound on concurrent short CPU work (assessments, adjusted tables,
    /// case preparation) off the runtime.
    pub cpu: Arc<Semaphore>,
    /// Computed plots (design spaces per version).
    pub plots: Arc<plots::PlotCache>,
    /// Prepared Monte Carlo sets, cancel flags of running chunks, set plots.
    pub montecarlo: Arc<McRuntime>,
    /// Tokens and browser sessions.
    pub auth: Arc<Auth>,
}

/// A route of the contract: method and path template.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct RouteSpec {
    /// `GET`, `POST`, `DELETE`.
    pub method: &'static str,
    /// Path template, `{param}` style.
    pub path: &'static str,
}

/// Builds a router and the list of what it serves at the same time, so the
/// OpenAPI test compares the document with the routes actually mounted.
struct Routes {
    router: Router<AppState>,
    list: Vec<RouteSpec>,
}

impl Routes {
    fn new() -> Self {
        Routes {
            router: Router::new(),
            list: Vec::new(),
        }
    }

    fn get<H, T>(mut self, path: &'static str, h: H) -> Self
    where
        H: Handler<T, AppState>,
        T: 'static,
    {
        self.list.push(RouteSpec {
            method: "GET",
            path,
        });
        self.router = self.router.route(path, get(h));
        self
    }

    fn post<H, T>(mut self, path: &'static str, h: H) -> Self
    where
        H: Handler<T, AppState>,
        T: 'static,
    {
        self.list.push(RouteSpec {
            method: "POST",
            path,
        });
        self.router = self.router.route(path, post(h));
        self
    }

    fn delete<H, T>(mut self, path: &'static str, h: H) -> Self
    where
        H: Handler<T, AppState>,
        T: 'static,
    {
        self.list.push(RouteSpec {
            method: "DELETE",
            path,
        });
        self.router = self.router.route(path, delete(h));
        self
    }
}

fn open_routes() -> Routes {
    Routes::new()
        .get("/healthz", health::healthz)
        .get("/readyz", health::readyz)
        .get("/metrics", health::metrics)
        // The browser login: open, the form's token is the credential.
        .get("/login", board::login_form)
        .post("/login", board::login)
        .post("/logout", board::logout)
        // A wall display's link: a reader token opens a session.
        .get("/kiosk", board::kiosk)
        // The pages' script: no secret in it, the same for everyone.
        .get("/static/board.js", board::board_js)
        .get("/static/ops.js", ops::ops_js)
}

/// The pages: a bearer token or a browser session (`auth::require_page`).
fn page_routes() -> Routes {
    Routes::new()
        // The operations page and the overview of the launches.
        .get("/", ops::page)
        .get("/launches/{launch}", board::board)
        .get("/launches/{launch}/live", board::live)
        .post("/launches/{launch}/selection", board::select_form)
}

fn v1_routes() -> Routes {
    Routes::new()
        .get("/v1/missions", missions::list)
        .post("/v1/backup", backup::post_backup)
        .get("/v1/missions/{mission}", missions::get_one)
        .post("/v1/launches/{launch}/designs", designs::post_design)
        .get("/v1/launches/{launch}/jobs", jobs::list_for_launch)
        .get("/v1/jobs/{id}", jobs::get_job)
        .delete("/v1/jobs/{id}", jobs::cancel)
        .get("/v1/launches/{launch}/chi-tables", chi_tables::list)
        .get(
            "/v1/launches/{launch}/chi-tables/{version}",
            chi_tables::get_one,
        )
        .get(
            "/v1/launches/{launch}/chi-tables/{version}/environment",
            chi_tables::environment,
        )
        .get(
            "/v1/launches/{launch}/chi-tables/{version}/adjusted",
            chi_tables::adjusted,
        )
        .post(
            "/v1/launches/{launch}/chi-tables/{version}/assessments",
            chi_tables::assess,
        )
        .get(
            "/v1/launches/{launch}/assessments",
            selection::list_assessments,
        )
        .get(
            "/v1/launches/{launch}/assessments/{id}",
            selection::get_assessment,
        )
        .get(
            "/v1/launches/{launch}/protections",
            selection::list_protections,
        )
        .get(
            "/v1/launches/{launch}/protections/{id}",
            selection::get_protection,
        )
        .get(
            "/v1/launches/{launch}/protections/{id}/plot.svg",
            plots::protection_plot,
        )
        .post("/v1/launches/{launch}/selection", selection::post_selection)
        .get("/v1/launches/{launch}/selection", selection::get_selection)
        .get(
            "/v1/launches/{launch}/chi-tables/selected",
            selection::get_selected,
        )
        .post(
            "/v1/launches/{launch}/chi-tables/{version}/engine-out-fit",
            fits::post_fit,
        )
        .get("/v1/engine-out-fits/{id}", fits::get_fit)
        .delete("/v1/engine-out-fits/{id}", fits::cancel_fit)
        .get(
            "/v1/launches/{launch}/chi-tables/{version}/plot.svg",
            plots::table_plot,
        )
        .get(
            "/v1/launches/{launch}/chi-tables/{version}/design-space.svg",
            plots::design_space_plot,
        )
        .get(
            "/v1/launches/{launch}/chi-tables/{version}/winds.svg",
            plots::winds_plot,
        )
        .get(
            "/v1/launches/{launch}/chi-tables/{version}/assessments/{id}/plot.svg",
            plots::assessment_plot,
        )
        .post("/v1/montecarlo", montecarlo::post_set)
        .get("/v1/montecarlo/{id}", montecarlo::get_set)
        .delete("/v1/montecarlo/{id}", montecarlo::cancel_set)
        .get("/v1/montecarlo/{id}/cases", montecarlo::cases)
        .get(
            "/v1/montecarlo/{id}/plots/iterations.svg",
            montecarlo::iterations_plot,
        )
        .get(
            "/v1/montecarlo/{id}/plots/separation_errors.svg",
            montecarlo::separation_errors_plot,
        )
        .get(
            "/v1/montecarlo/{id}/plots/alpha_peaks.svg",
            montecarlo::alpha_peaks_plot,
        )
}

/// Every route the router serves, sorted.
pub fn routes() -> Vec<RouteSpec> {
    let mut all = open_routes().list;
    all.extend(v1_routes().list);
    all.extend(page_routes().list);
    all.sort();
    all
}

/// The application router over `state`, with auth from `state.auth`.
pub fn router(state: AppState) -> Router {
    let settings = state.settings.clone();
    let v1 = v1_routes()
        .router
        .route_layer(middleware::from_fn_with_state(
            state.auth.clone(),
            require_token,
        ));
    let pages = page_routes()
        .router
        .route_layer(middleware::from_fn_with_state(
            state.auth.clone(),
            require_page,
        ));
    open_routes()
        .router
        .merge(v1)
        .merge(pages)
        .fallback(fallback)
        .layer(DefaultBodyLimit::max(settings.body_limit_bytes))
        .layer(TimeoutLayer::with_status_code(
            StatusCode::SERVICE_UNAVAILABLE,
            Duration::from_secs(settings.request_timeout_s),
        ))
        // Outside the timeout, so its bare 503 gets the JSON `timeout` body
        // and Retry-After too.
        .layer(middleware::map_response(json_error_bodies))
        .layer(middleware::from_fn(edge::browser_not_found))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            edge::check_host,
        ))
        .layer(middleware::from_fn(edge::finish))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            record_latency,
        ))
        // gzip or br as the client accepts, on the fly. Responses with an
        // ETag negotiate their coding themselves (`representation`): each
        // coding has its own ETag and immutable bodies are compressed once.
        .layer(
            CompressionLayer::new().compress_when(DefaultPredicate::new().and(
                |_: StatusCode,
                 _: axum::http::Version,
                 h: &axum::http::HeaderMap,
                 _: &axum::http::Extensions| { !h.contains_key(header::ETAG) },
            )),
        )
        .layer(TraceLayer::new_for_http().make_span_with(|req: &Request| {
            // The fields are only formatted when the span is enabled.
            tracing::info_span!(
                "http",
                method = %req.method(),
                route = req
                    .extensions()
                    .get::<MatchedPath>()
                    .map_or("unmatched", |m| m.as_str()),
                token = tracing::field::Empty,
            )
        }))
        .with_state(state)
}

/// 404 `unknown launch` unless the store knows the launch.
async fn require_launch(st: &AppState, launch: &str) -> Result<(), AppError> {
    if st.store.launch_exists(launch).await? {
        Ok(())
    } else {
        Err(AppError::not_found(format!("unknown launch {launch:?}")))
    }
}

/// The 404 of a version the launch lacks (`what`, e.g. "no chi table yet"),
/// or `unknown launch` when the launch itself is unknown.
async fn no_such_version(st: &AppState, launch: &str, what: &str) -> AppError {
    match require_launch(st, launch).await {
        Ok(()) => AppError::not_found(format!("launch {launch:?} has {what}")),
        Err(e) => e,
    }
}

async fn fallback(req: Request) -> AppError {
    let (method, path) = (req.method().as_str(), req.uri().path());
    match edge::nearest_route(method, path, &routes()) {
        Some(near) => {
            AppError::not_found(format!("no route {method} {path}; did you mean {near}?"))
        }
        None => AppError::not_found(format!("no route {method} {path}")),
    }
}

/// Give the bodies axum and tower write themselves (405, timeouts) the
/// service's JSON error shape.
async fn json_error_bodies(resp: Response) -> Response {
    let status = resp.status();
    // axum's own rejections (a form route's 413, a body it cannot read)
    // are text/plain: they get the JSON shape too.
    let plain = resp
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("text/plain"));
    if !(status.is_client_error() || status.is_server_error())
        || (resp.headers().contains_key(header::CONTENT_TYPE) && !plain)
    {
        return resp;
    }
    let (code, message) = match status {
        StatusCode::METHOD_NOT_ALLOWED => {
            ("method_not_allowed", "this route does not take that method")
        }
        StatusCode::SERVICE_UNAVAILABLE => (
            "timeout",
            "the request took longer than the request timeout",
        ),
        StatusCode::PAYLOAD_TOO_LARGE => (
            "payload_too_large",
            "the request body is larger than the configured limit",
        ),
        _ => ("error", status.canonical_reason().unwrap_or("error")),
    };
    let allow = resp.headers().get(header::ALLOW).cloned();
    let mut e = AppError::new(status, code, message);
    if status == StatusCode::SERVICE_UNAVAILABLE {
        // Like every 503: when to try again.
        e.retry_after_s = Some(5);
    }
    let mut out = e.into_response();
    if let Some(a) = allow {
        out.headers_mut().insert(header::ALLOW, a);
    }
    out
}

async fn record_latency(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let started = Instant::now();
    // Both are cheap clones (a standard method is not allocated; a matched
    // path is a shared string).
    let method = req.method().clone();
    let route = req.extensions().get::<MatchedPath>().cloned();
    let resp = next.run(req).await;
    state.metrics.observe_http(
        method.as_str(),
        route.as_ref().map_or("unmatched", |m| m.as_str()),
        resp.status().as_u16(),
        started.elapsed().as_secs_f64(),
    );
    resp
}
