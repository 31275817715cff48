//! The read-only operations page at `/`: health, jobs in flight (designs
//! and this process's running Monte Carlo chunks) with their
//! progress, every launch's versions newest first, and the latest
//! version's plots inline. Server-rendered HTML with no external assets
//! (the plots are embedded as `data:` URIs, so they show with a reader
//! token in the page request alone); it refreshes itself. The view is
//! maud's `html!` (every value escaped); the overview of the launches is
//! `http::pages::overview`, from the board's data.

use axum::extract::State;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use maud::{html, Markup, PreEscaped, DOCTYPE};
use serde_json::Value;

use super::board_data::board_data;
use super::embed::data_uri;
use super::table_figure::table_svg;
use super::AppState;
use crate::service::domain::error::AppError;
use crate::service::http::pages::html_response;
use crate::service::http::pages::overview::overview;
use crate::service::store::{JobState, VersionSummary};
use crate::service::work::cache::version_url;

/// Seconds between the page's reloads.
pub const REFRESH_S: u32 = 10;

fn fmt_num(v: &Value, decimals: usize) -> String {
    v.as_f64()
        .map(|x| format!("{x:.decimals$}"))
        .unwrap_or_else(|| "—".to_string())
}

fn fmt_sci(v: &Value) -> String {
    v.as_f64()
        .map(|x| format!("{x:+.2e}"))
        .unwrap_or_else(|| "—".to_string())
}

const STYLE: &str = "body{font-family:sans-serif;margin:1.5em;color:#222}\
table{border-collapse:collapse;margin:.5em 0 1em}\
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:left;font-size:.9em}\
th{background:#f3f3f3}td.sha{font-family:monospace;font-size:.8em}\
.ok{color:#087f23}.bad{color:#b00020}img{max-width:100%;border:1px solid #ddd}\
section{margin-bottom:2em}\
.badge{display:inline-block;padding:.05em .45em;border-radius:.2em;font-weight:bold;color:#fff}\
.GO{background:#0a7d20}.NO-GO{background:#b00020}.none,.unknown{background:#666}\
#boards td{font-size:1.3em}";

/// The workers' "busy" cell: how many, and on what, so that it agrees
/// with the jobs in flight below it (a Monte Carlo chunk is work in flight
/// too). `chunks` may briefly exceed `busy` as a chunk starts or ends.
fn busy_text(busy: usize, chunks: usize) -> String {
    let chunks = chunks.min(busy);
    match (busy - chunks, chunks) {
        (0, 0) => "none busy".to_string(),
        (d, 0) => format!("{d} busy designing"),
        (0, c) => format!("{c} busy on Monte Carlo chunks"),
        (d, c) => format!("{} busy: {d} designing, {c} on Monte Carlo chunks", d + c),
    }
}

/// One job in flight on the operations page.
struct FlightLine {
    launch: String,
    balloon: String,
    id: String,
    state: String,
    progress: String,
    accepted: String,
    chunk: bool,
}

/// One launch's versions and its latest table's figure.
struct LaunchView {
    launch: String,
    versions: Vec<VersionSummary>,
    figure: Option<Result<TableFigure, String>>,
}

/// The latest version's table plot, over the one before it.
struct TableFigure {
    latest: i64,
    previous: Option<String>,
    svg: String,
}

fn version_row(l: &str, v: &VersionSummary) -> Markup {
    let s: Value = serde_json::from_str(&v.summary).unwrap_or(Value::Null);
    let url = version_url(l, v.version);
    html! {
        tr class="version" data-version=(v.version) {
            td { a href=(url) { (v.version) } }
            td { (v.balloon_id) }
            td { (fmt_num(&s["pmbt_f"], 1)) }
            td { (v.created_at) }
            td {
                @match s["converged"].as_bool() {
                    Some(true) => { span class="ok" { "converged" } " (" (s["iterations"]) " it.)" }
                    Some(false) => {
                        span class="bad" { "NOT converged" } " (" (s["reason"].as_str().unwrap_or("?")) ")"
                    }
                    None => { "—" }
                }
            }
            td { (fmt_sci(&s["separation_errors"]["altitude_rate_m_s"])) }
            td { (fmt_sci(&s["separation_errors"]["heading_deg"])) }
            td class="sha" { (v.sha256) }
            td {
                a href={ (url) "/plot.svg" } { "table" } " · "
                a href={ (url) "/winds.svg" } { "winds" } " · "
                a href={ (url) "/design-space.svg" } { "design space" }
            }
        }
    }
}

/// `GET /`: the operations page.
pub async fn page(State(st): State<AppState>) -> Result<Response, AppError> {
    // The launch-day boards first: each launch's verdict now.
    let launches = st.store.list_launches().await?;
    let mut boards = Vec::with_capacity(launches.len());
    for l in &launches {
        boards.push(board_data(&st, l).await?);
    }
    // Work in flight: design jobs (below) and this process's Monte Carlo
    // chunks, which keep workers busy too.
    let chunks = st.montecarlo.running_chunks();
    let chunk_workers: usize = chunks.iter().map(|c| c.1).sum();
    // Health.
    let store_ok = st.store.ping().await.is_ok();
    let (alive, workers) = (st.pool.alive(), st.pool.workers());
    let ready = store_ok && alive == workers && !st.missions.is_empty();
    let busy = busy_text(st.pool.busy(), chunk_workers);
    let depth = st.pool.queue().depth();
    // Jobs in flight.
    let mut flight = Vec::new();
    for l in &launches {
        for j in st.store.list_jobs(l).await? {
            if !matches!(j.state, JobState::Queued | JobState::Running) {
                continue;
            }
            let p = st.pool.live().progress(j.id).or(j.progress);
            let progress = match p {
                Some(p) => format!(
                    "iteration {}, cost {:.3e}, {} evaluations",
                    p.iteration, p.cost, p.cost_evaluations
                ),
                None => "—".to_string(),
            };
            flight.push(FlightLine {
                launch: l.clone(),
                balloon: j.balloon_id.clone(),
                id: j.id.to_string(),
                state: j.state.as_str().to_string(),
                progress,
                accepted: j.created_at.clone(),
                chunk: false,
            });
        }
    }
    for (set, n) in &chunks {
        let progress = match st.store.get_mc_set(*set).await? {
            Some(r) => format!(
                "{} of {} cases, {} of {} chunks",
                r.cases_done, r.cases_total, r.chunks_done, r.chunks_total
            ),
            None => "—".to_string(),
        };
        flight.push(FlightLine {
            launch: "—".into(),
            balloon: "Monte Carlo set".into(),
            id: set.to_string(),
            state: format!("running ({n} chunk{} here)", if *n == 1 { "" } else { "s" }),
            progress,
            accepted: "—".into(),
            chunk: true,
        });
    }
    // Every launch's versions, and its latest table over the one before.
    let mut views = Vec::with_capacity(launches.len());
    for l in &launches {
        let versions = st.store.list_versions(l).await?;
        let figure = match versions.first() {
            None => None,
            Some(latest) => {
                let latest = latest.version;
                let previous = versions.get(1).map(|p| p.version.to_string());
                Some(
                    match table_svg(&st, l, &latest.to_string(), previous.as_deref()).await {
                        Ok(svg) => Ok(TableFigure {
                            latest,
                            previous,
                            svg,
                        }),
                        Err(e) => Err(e.to_string()),
                    },
                )
            }
        };
        views.push(LaunchView {
            launch: l.clone(),
            versions,
            figure,
        });
    }
    let page = html! {
        (DOCTYPE)
        html lang="en" {
            head {
                meta charset="utf-8";
                meta http-equiv="refresh" content=(REFRESH_S);
                title { "chango operations" }
                style { (PreEscaped(STYLE)) }
            }
            body {
                h1 { "chango operations" }
                (overview(&boards))
                section id="health" {
                    h2 { "Health" }
                    p class=(if ready { "ok" } else { "bad" }) id="ready" {
                        (if ready { "ready" } else { "NOT ready" })
                    }
                    table {
                        tr { th { "store" } td { (if store_ok { "reachable" } else { "UNREACHABLE" }) } }
                        tr { th { "design workers" } td { (alive) " of " (workers) " alive, " (busy) } }
                        tr { th { "queue depth" } td { (depth) } }
                        tr { th { "missions" } td { (st.missions.len()) } }
                    }
                }
                section id="jobs" {
                    h2 { "Jobs in flight" }
                    @if flight.is_empty() {
                        p { "none" }
                    } @else {
                        table {
                            tr { th { "launch" } th { "balloon" } th { "job" } th { "state" } th { "progress" } th { "accepted" } }
                            @for f in &flight {
                                tr class=[f.chunk.then_some("mc-chunk")] {
                                    td { (f.launch) } td { (f.balloon) } td { (f.id) } td { (f.state) }
                                    td { (f.progress) } td { (f.accepted) }
                                }
                            }
                        }
                    }
                }
                section id="launches" {
                    h2 { "Launches" }
                    @if views.is_empty() { p { "no launches yet" } }
                    @for v in &views {
                        h3 id={ "launch-" (v.launch) } { (v.launch) }
                        @if v.versions.is_empty() {
                            p { "no Chi Table yet" }
                        } @else {
                            table class="versions" {
                                tr {
                                    th { "version" } th { "balloon" } th { "PMBT [°F]" } th { "created" }
                                    th { "convergence" } th { "hdot error [m/s]" } th { "heading error [deg]" }
                                    th { "SHA-256 (flight table CSV)" } th { "plots" }
                                }
                                @for r in &v.versions { (version_row(&v.launch, r)) }
                            }
                        }
                        @match &v.figure {
                            Some(Ok(TableFigure { latest, previous, svg })) => {
                                figure {
                                    img class="plot" id={ "table-plot-" (v.launch) }
                                        alt={ "Chi Table of " (v.launch) " v" (latest) }
                                        width="960" height="780" src=(data_uri(svg));
                                    figcaption {
                                        "Chi Table v" (latest)
                                        @if let Some(p) = previous { " (dashed: v" (p) ")" }
                                    }
                                }
                            }
                            Some(Err(e)) => { p class="bad" { "table plot unavailable: " (e) } }
                            None => {}
                        }
                    }
                }
                // Each inline image's decoded size goes into the DOM (a
                // headless browser's --dump-dom shows it; nothing is fetched).
                script src="/static/ops.js" {}
            }
        }
    };
    Ok(html_response(StatusCode::OK, page))
}

/// The operations page's script: records each inline image's decoded
/// size in the DOM (served as `/static/ops.js`: no inline script).
pub const OPS_JS: &str = "window.addEventListener('load', function () {\n\
  document.querySelectorAll('img.plot').forEach(function (i) {\n\
    i.setAttribute('data-natural-size', i.naturalWidth + 'x' + i.naturalHeight);\n\
    i.setAttribute('data-complete', String(i.complete));\n\
  });\n\
});\n";

/// `GET /static/ops.js`.
pub async fn ops_js() -> Response {
    let mut r = (StatusCode::OK, OPS_JS).into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/javascript; charset=utf-8"),
    );
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    r
}

#[cfg(test)]
mod tests {
    use super::busy_text;

    #[test]
    fn busy_workers_say_what_they_run() {
        assert_eq!(busy_text(0, 0), "none busy");
        assert_eq!(busy_text(1, 0), "1 busy designing");
        assert_eq!(busy_text(2, 2), "2 busy on Monte Carlo chunks");
        assert_eq!(
            busy_text(2, 1),
            "2 busy: 1 designing, 1 on Monte Carlo chunks"
        );
        // A chunk registered a moment before the worker counts as busy.
        assert_eq!(busy_text(1, 2), "1 busy on Monte Carlo chunks");
    }
}
