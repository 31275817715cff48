//! The read-only operations page at `/`: health, jobs in flight (designs
//! and this process's running Monte Carlo chunks) with their
//! progress, every launch's versions newest first, and the latest
//! version's plots inline. Server-rendered HTML with no external assets
//! (the plots are embedded as `data:` URIs, so they show with a reader
//! token in the page request alone); it refreshes itself.

use std::fmt::Write as _;

use axum::extract::State;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde_json::Value;

use super::embed::data_uri;
use super::table_figure::table_svg;
use super::AppState;
use crate::plot::svg::esc;
use crate::service::domain::error::AppError;
use crate::service::store::JobState;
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

/// `GET /`: the operations page.
pub async fn page(State(st): State<AppState>) -> Result<Response, AppError> {
    let mut h = String::new();
    let _ = writeln!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta http-equiv=\"refresh\" content=\"{REFRESH_S}\">\
         <title>chango operations</title><style>{STYLE}</style></head><body>\n\
         <h1>chango operations</h1>"
    );
    // The launch-day boards first: each launch's verdict now.
    let launches = st.store.list_launches().await?;
    h.push_str(&super::board::overview_html(&st, &launches).await?);
    // Work in flight: design jobs (below) and this process's Monte Carlo
    // chunks, which keep workers busy too.
    let chunks = st.montecarlo.running_chunks();
    let chunk_workers: usize = chunks.iter().map(|c| c.1).sum();
    // Health.
    let store_ok = st.store.ping().await.is_ok();
    let (alive, workers) = (st.pool.alive(), st.pool.workers());
    let ready = store_ok && alive == workers && !st.missions.is_empty();
    let _ = writeln!(
        h,
        "<section id=\"health\"><h2>Health</h2><p class=\"{}\" id=\"ready\">{}</p>\
         <table><tr><th>store</th><td>{}</td></tr>\
         <tr><th>design workers</th><td>{alive} of {workers} alive, {}</td></tr>\
         <tr><th>queue depth</th><td>{}</td></tr>\
         <tr><th>missions</th><td>{}</td></tr></table></section>",
        if ready { "ok" } else { "bad" },
        if ready { "ready" } else { "NOT ready" },
        if store_ok { "reachable" } else { "UNREACHABLE" },
        busy_text(st.pool.busy(), chunk_workers),
        st.pool.queue().depth(),
        st.missions.len(),
    );
    // Jobs in flight.
    h.push_str("<section id=\"jobs\"><h2>Jobs in flight</h2>\n");
    let mut in_flight = 0;
    let mut rows = String::new();
    for l in &launches {
        for j in st.store.list_jobs(l).await? {
            if !matches!(j.state, JobState::Queued | JobState::Running) {
                continue;
            }
            in_flight += 1;
            let p = st.pool.live().progress(j.id).or(j.progress);
            let progress = match p {
                Some(p) => format!(
                    "iteration {}, cost {:.3e}, {} evaluations",
                    p.iteration, p.cost, p.cost_evaluations
                ),
                None => "—".to_string(),
            };
            let _ = writeln!(
                rows,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                esc(l),
                esc(&j.balloon_id),
                j.id,
                j.state.as_str(),
                esc(&progress),
                esc(&j.created_at)
            );
        }
    }
    for (set, n) in &chunks {
        in_flight += 1;
        let progress = match st.store.get_mc_set(*set).await? {
            Some(r) => format!(
                "{} of {} cases, {} of {} chunks",
                r.cases_done, r.cases_total, r.chunks_done, r.chunks_total
            ),
            None => "—".to_string(),
        };
        let _ = writeln!(
            rows,
            "<tr class=\"mc-chunk\"><td>—</td><td>Monte Carlo set</td><td>{set}</td>\
             <td>running ({n} chunk{} here)</td><td>{}</td><td>—</td></tr>",
            if *n == 1 { "" } else { "s" },
            esc(&progress)
        );
    }
    if in_flight == 0 {
        h.push_str("<p>none</p>\n");
    } else {
        let _ = writeln!(
            h,
            "<table><tr><th>launch</th><th>balloon</th><th>job</th><th>state</th>\
             <th>progress</th><th>accepted</th></tr>\n{rows}</table>"
        );
    }
    h.push_str("</section>\n<section id=\"launches\"><h2>Launches</h2>\n");
    if launches.is_empty() {
        h.push_str("<p>no launches yet</p>\n");
    }
    for l in &launches {
        let versions = st.store.list_versions(l).await?;
        let _ = writeln!(h, "<h3 id=\"launch-{0}\">{0}</h3>", esc(l));
        if versions.is_empty() {
            h.push_str("<p>no Chi Table yet</p>\n");
            continue;
        }
        h.push_str(
            "<table class=\"versions\"><tr><th>version</th><th>balloon</th><th>PMBT [°F]</th>\
             <th>created</th><th>convergence</th><th>hdot error [m/s]</th>\
             <th>heading error [deg]</th><th>SHA-256 (flight table CSV)</th><th>plots</th></tr>\n",
        );
        for v in &versions {
            let s: Value = serde_json::from_str(&v.summary).unwrap_or(Value::Null);
            let converged = match s["converged"].as_bool() {
                Some(true) => format!(
                    "<span class=\"ok\">converged</span> ({} it.)",
                    s["iterations"]
                ),
                Some(false) => format!(
                    "<span class=\"bad\">NOT converged</span> ({})",
                    esc(s["reason"].as_str().unwrap_or("?"))
                ),
                None => "—".to_string(),
            };
            let url = version_url(l, v.version);
            let _ = writeln!(
                h,
                "<tr class=\"version\" data-version=\"{ver}\"><td><a href=\"{url}\">{ver}</a></td>\
                 <td>{balloon}</td><td>{pmbt}</td><td>{created}</td><td>{converged}</td>\
                 <td>{eh}</td><td>{ep}</td><td class=\"sha\">{sha}</td>\
                 <td><a href=\"{url}/plot.svg\">table</a> · <a href=\"{url}/winds.svg\">winds</a> · \
                 <a href=\"{url}/design-space.svg\">design space</a></td></tr>",
                ver = v.version,
                balloon = esc(&v.balloon_id),
                pmbt = fmt_num(&s["pmbt_f"], 1),
                created = esc(&v.created_at),
                eh = fmt_sci(&s["separation_errors"]["altitude_rate_m_s"]),
                ep = fmt_sci(&s["separation_errors"]["heading_deg"]),
                sha = esc(&v.sha256),
            );
        }
        h.push_str("</table>\n");
        // The latest version's table, over the one before it if any.
        let latest = versions[0].version;
        let previous = versions.get(1).map(|p| p.version.to_string());
        match table_svg(&st, l, &latest.to_string(), previous.as_deref()).await {
            Ok(svg) => {
                let _ = writeln!(
                    h,
                    "<figure><img class=\"plot\" id=\"table-plot-{id}\" alt=\"Chi Table of {id} v{latest}\" \
                     width=\"960\" height=\"780\" src=\"{src}\"><figcaption>Chi Table v{latest}{cmp}</figcaption></figure>",
                    id = esc(l),
                    src = data_uri(&svg),
                    cmp = previous
                        .as_ref()
                        .map(|p| format!(" (dashed: v{p})"))
                        .unwrap_or_default(),
                );
            }
            Err(e) => {
                let _ = writeln!(
                    h,
                    "<p class=\"bad\">table plot unavailable: {}</p>",
                    esc(&e.to_string())
                );
            }
        }
    }
    // Record each inline image's decoded size in the DOM (a headless
    // browser's --dump-dom shows it; nothing is fetched).
    h.push_str(
        "</section>\n<script>window.addEventListener('load',function(){\
         document.querySelectorAll('img.plot').forEach(function(i){\
         i.setAttribute('data-natural-size',i.naturalWidth+'x'+i.naturalHeight);\
         i.setAttribute('data-complete',String(i.complete));});});</script>\n\
         </body></html>\n",
    );
    let mut r = (StatusCode::OK, h).into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/html; charset=utf-8"),
    );
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(r)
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
