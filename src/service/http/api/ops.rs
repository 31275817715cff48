//! The read-only operations page at `/`: health, jobs in flight (designs
//! and this process's running Monte Carlo chunks) with their
//! progress, every launch's versions newest first (the one in force
//! marked, each with its verdict on the newest balloon), and the plot of
//! the table in force inline, as of the time it was made (with its age).
//! The busy workers are counted from the same list as the jobs in flight,
//! so the two never disagree. Server-rendered HTML with no external assets
//! (the plots are embedded as `data:` URIs, so they show with a reader
//! token in the page request alone); it refreshes itself. The view is
//! maud's `html!` (every value escaped); the overview of the launches is
//! `http::pages::overview`, from the board's data.

use axum::extract::State;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Extension;
use maud::{html, Markup, PreEscaped, DOCTYPE};
use serde_json::Value;

use super::board_data::board_data;
use super::embed::data_uri;
use super::table_figure::table_svg;
use super::AppState;
use crate::service::base::time::now_rfc3339;
use crate::service::domain::error::AppError;
use crate::service::http::auth::Caller;
use crate::service::http::pages::overview::{clock, overview};
use crate::service::http::pages::{html_response, who};
use crate::service::store::{JobState, VersionSummary};
use crate::service::work::cache::version_url;
use crate::service::work::checks::stored_verdict_of;
use crate::service::work::protection::combined_word;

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
#boards td{font-size:1.3em}.muted{color:#555;font-size:.8em}\
tr.in-force td{background:#eef6ff;font-weight:bold}\
header{display:flex;justify-content:space-between;align-items:center;gap:1em;flex-wrap:wrap}\
form.inline{display:inline}";

/// The workers' "busy" cell: how many, and on what, counted from the
/// jobs in flight the page lists (`designing`: design jobs running;
/// `chunks`: this process's workers on Monte Carlo chunks), so that the
/// cell and the list agree.
fn busy_text(designing: usize, chunks: usize) -> String {
    match (designing, chunks) {
        (0, 0) => "none busy".to_string(),
        (d, 0) => format!("{d} busy designing"),
        (0, c) => format!("{c} busy on Monte Carlo chunks"),
        (d, c) => format!("{} busy: {d} designing, {c} on Monte Carlo chunks", d + c),
    }
}

/// The busy workers of the jobs in flight `flight`: the design jobs
/// running and the workers on this process's Monte Carlo chunks.
fn busy_of(flight: &[FlightLine]) -> (usize, usize) {
    let designing = flight
        .iter()
        .filter(|f| !f.chunk && f.state == JobState::Running.as_str())
        .count();
    let chunks = flight.iter().filter(|f| f.chunk).map(|f| f.workers).sum();
    (designing, chunks)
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
    /// Workers on it (1 for a design job, its chunks for a set).
    workers: usize,
}

/// One launch's versions and the figure of its table in force.
struct LaunchView {
    launch: String,
    versions: Vec<VersionSummary>,
    /// The version in force, and whether a designer selected it (else it
    /// is the latest, none selected).
    in_force: Option<(i64, bool)>,
    /// The newest balloon.
    newest: Option<String>,
    /// Each version's verdict on the newest balloon, by version.
    verdicts: Vec<(i64, String)>,
    figure: Option<Result<TableFigure, String>>,
}

/// The table in force's plot, over the latest version (or, when it is
/// the latest, the one before it).
struct TableFigure {
    shown: i64,
    dashed: Option<String>,
    dashed_is_latest: bool,
    svg: String,
}

fn version_row(l: &str, v: &VersionSummary, view: &LaunchView) -> Markup {
    let s: Value = serde_json::from_str(&v.summary).unwrap_or(Value::Null);
    let url = version_url(l, v.version);
    let in_force = view.in_force.filter(|(n, _)| *n == v.version);
    let verdict = view
        .verdicts
        .iter()
        .find(|(n, _)| *n == v.version)
        .map_or("not checked", |(_, w)| w.as_str());
    html! {
        tr class=(if in_force.is_some() { "version in-force" } else { "version" }) data-version=(v.version)
            data-in-force=(in_force.is_some()) {
            td {
                a href=(url) { (v.version) }
                @if let Some((_, chosen)) = in_force {
                    " "
                    span class="badge GO" style="background:#0b5cad" data-in-force="true" {
                        (if chosen { "IN FORCE (selected)" } else { "IN FORCE (latest; none selected)" })
                    }
                }
            }
            td class="verdict" data-verdict=(verdict) {
                @match verdict {
                    "GO" | "NO-GO" | "none" => { (super::super::pages::badge(verdict)) }
                    "PENDING" => { span class="badge none" data-verdict="pending" { "PENDING" } }
                    other => { span class="muted" { (other) } }
                }
            }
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
pub async fn page(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
) -> Result<Response, AppError> {
    let now = now_rfc3339();
    // The launch-day boards first: each launch's verdict now.
    let launches = st.store.list_launches().await?;
    let mut boards = Vec::with_capacity(launches.len());
    for l in &launches {
        boards.push(board_data(&st, l).await?);
    }
    // Work in flight: design jobs (below) and this process's Monte Carlo
    // chunks, which keep workers busy too.
    let chunks = st.montecarlo.running_chunks();
    // Health.
    let store_ok = st.store.ping().await.is_ok();
    let (alive, workers) = (st.pool.alive(), st.pool.workers());
    let ready = store_ok && alive == workers && !st.missions.is_empty();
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
                workers: 1,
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
            workers: *n,
        });
    }
    let (designing, on_chunks) = busy_of(&flight);
    let busy = busy_text(designing, on_chunks);
    // Every launch's versions with their verdict on the newest balloon,
    // and the plot of its table in force (over the latest version, or the
    // one before it when it is the latest).
    let protection_on = st.settings.protection_draws > 0;
    let mut views = Vec::with_capacity(launches.len());
    for (l, board) in launches.iter().zip(&boards) {
        let versions = st.store.list_versions(l).await?;
        let in_force = board
            .selected
            .as_ref()
            .map(|s| (s.version, s.selection.is_some()));
        let newest_job = board.rows.last().map(|r| &r.job);
        let mut verdicts = Vec::new();
        if let Some(job) = newest_job {
            let assessments = st.store.list_assessments(l).await?;
            let protections = st.store.list_protections(l).await?;
            for v in &versions {
                if let Some((word, _)) = stored_verdict_of(v, job, &assessments) {
                    let p = protections
                        .iter()
                        .find(|p| p.version == v.version && p.balloon_id == job.balloon_id);
                    verdicts.push((
                        v.version,
                        combined_word(&word, p, protection_on).to_string(),
                    ));
                }
            }
        }
        let figure = match in_force {
            None => None,
            Some((shown, _)) => {
                let latest = versions.first().map(|v| v.version);
                let (dashed, dashed_is_latest) = match latest {
                    Some(n) if n != shown => (Some(n.to_string()), true),
                    _ => (
                        versions
                            .iter()
                            .find(|v| v.version < shown)
                            .map(|v| v.version.to_string()),
                        false,
                    ),
                };
                Some(
                    match table_svg(&st, l, &shown.to_string(), dashed.as_deref()).await {
                        Ok(svg) => Ok(TableFigure {
                            shown,
                            dashed,
                            dashed_is_latest,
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
            in_force,
            newest: newest_job.map(|j| j.balloon_id.clone()),
            verdicts,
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
                header {
                    h1 { "chango operations" }
                    (who(&caller))
                }
                p id="as-of" data-at=(now) {
                    "as of " (clock(&now)) " ("
                    span class="ago" { "0 s ago" }
                    "; the page reloads every " (REFRESH_S) " s)"
                }
                (overview(&boards, &now))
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
                                    th { "version" }
                                    th { "verdict on the newest balloon"
                                        @if let Some(b) = &v.newest { " (" (b) ")" } }
                                    th { "balloon" } th { "PMBT [°F]" } th { "created" }
                                    th { "convergence" } th { "hdot error [m/s]" } th { "heading error [deg]" }
                                    th { "SHA-256 (flight table CSV)" } th { "plots" }
                                }
                                @for r in &v.versions { (version_row(&v.launch, r, v)) }
                            }
                        }
                        @match &v.figure {
                            Some(Ok(TableFigure { shown, dashed, dashed_is_latest, svg })) => {
                                figure {
                                    img class="plot" id={ "table-plot-" (v.launch) }
                                        data-version=(shown)
                                        alt={ "Chi Table of " (v.launch) " v" (shown) ", the table in force" }
                                        width="960" height="780" src=(data_uri(svg));
                                    figcaption {
                                        "Chi Table v" (shown) ", the table in force"
                                        @if let Some(p) = dashed {
                                            " (dashed: v" (p)
                                            @if *dashed_is_latest { ", the latest version" }
                                            ")"
                                        }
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
});\n\
// Every age on the page (the page's own and each verdict's) kept current.\n\
setInterval(function () {\n\
  document.querySelectorAll('[data-at]').forEach(function (e) {\n\
    var t = Date.parse(e.getAttribute('data-at'));\n\
    var a = e.querySelector('.ago');\n\
    if (!a || isNaN(t)) return;\n\
    var s = Math.max(0, Math.round((Date.now() - t) / 1000));\n\
    a.textContent = s < 120 ? s + ' s ago' : s < 7200 ? Math.round(s / 60) + ' min ago' : Math.round(s / 3600) + ' h ago';\n\
  });\n\
}, 1000);\n";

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
    use super::{busy_of, busy_text, FlightLine};

    fn line(state: &str, chunk: bool, workers: usize) -> FlightLine {
        FlightLine {
            launch: "l".into(),
            balloon: "b".into(),
            id: "i".into(),
            state: state.into(),
            progress: "—".into(),
            accepted: "—".into(),
            chunk,
            workers,
        }
    }

    #[test]
    fn busy_workers_say_what_they_run() {
        assert_eq!(busy_text(0, 0), "none busy");
        assert_eq!(busy_text(1, 0), "1 busy designing");
        assert_eq!(busy_text(0, 2), "2 busy on Monte Carlo chunks");
        assert_eq!(
            busy_text(1, 1),
            "2 busy: 1 designing, 1 on Monte Carlo chunks"
        );
    }

    /// The busy count is the jobs in flight's: a running design is one
    /// busy worker, a queued one none, a set's chunks their workers.
    #[test]
    fn busy_workers_are_counted_from_the_jobs_in_flight() {
        assert_eq!(busy_of(&[]), (0, 0));
        let flight = [
            line("running", false, 1),
            line("queued", false, 1),
            line("running (2 chunks here)", true, 2),
        ];
        assert_eq!(busy_of(&flight), (1, 2));
        assert_eq!(busy_of(&flight[..2]), (1, 0));
        assert_eq!(busy_of(&flight[1..2]), (0, 0));
    }
}
