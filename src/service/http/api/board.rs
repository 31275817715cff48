//! The launch-day board at `/launches/{launch}`, and the browser login.
//!
//! Server-rendered HTML with no external assets, in type large enough to
//! read across a control room: the verdict of the selected table on the
//! newest balloon, the selected table and its SHA-256 with the selection
//! log, a timeline of the balloons with each one's verdict on the selected
//! table and on its own design, the selected table's q·alpha_t peak per
//! balloon against the limit (inline SVG), the wind change from the
//! balloon the selected table was designed on to the newest (the winds
//! plot of `src/plot`), and the jobs in flight. The part that changes is
//! polled every [`POLL_S`] seconds from `…/live` and swapped in place.
//!
//! Designers see a form that selects a table (CSRF token in a hidden field,
//! checked, on top of the `SameSite=Strict` session cookie and an `Origin`
//! check); readers see the board only.

use std::collections::HashMap;
use std::fmt::Write as _;

use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Redirect, Response};
use axum::Extension;
use bytes::Bytes;
use serde_json::Value;

use super::embed::data_uri;
use super::selecting::append_selection;
use super::{require_launch, AppState};
use crate::engine::models::case::{Case, EnvironmentCase};
use crate::plot::svg::esc;
use crate::plot::{self, WindProfile, WindSource};
use crate::service::domain::error::{ApiPath, AppError};
use crate::service::domain::ids::check_id;
use crate::service::http::auth::{cookie, over_tls, Auth, Caller, SESSION_COOKIE, SESSION_TTL};
use crate::service::store::{
    AssessmentKind, AssessmentRecord, JobRecord, JobState, SelectionRecord, VersionSelector,
    VersionSummary,
};
use crate::service::work::checks::{selected, Selected};
use crate::service::work::cpu::run_cpu;
use crate::service::work::protection::{combined_word, summary_json};

/// Seconds between two polls of the board's live part.
pub const POLL_S: u32 = 5;

/// The pages' style: large type, verdicts as coloured blocks.
pub const STYLE: &str = "body{font-family:sans-serif;margin:1em 1.5em;color:#111;font-size:22px;background:#fafafa}\
h1{font-size:1.6em;margin:.2em 0}h2{font-size:1.25em;margin:.8em 0 .3em}\
table{border-collapse:collapse;margin:.4em 0 1em}\
th,td{border:1px solid #bbb;padding:.3em .6em;text-align:left}th{background:#e8e8e8}\
code,.sha{font-family:monospace;font-size:.8em;word-break:break-all}\
.sha-head{font-family:monospace;font-size:1.6em;letter-spacing:.08em}\
.badge{display:inline-block;padding:.05em .45em;border-radius:.2em;font-weight:bold;color:#fff}\
.GO{background:#0a7d20}.NO-GO{background:#b00020}.none,.unknown{background:#666}\
.stale{opacity:.55}\
#verdict{padding:.4em .6em;border-radius:.3em;color:#fff;margin:.4em 0}\
#verdict .word{font-size:4.5em;font-weight:900;line-height:1.05;letter-spacing:.03em}\
#verdict .what{font-size:1.05em}\
header{display:flex;justify-content:space-between;align-items:center;gap:1em;flex-wrap:wrap}\
form.inline{display:inline}button,input{font-size:1em;padding:.2em .5em}\
.muted{color:#555}.err{color:#b00020;font-weight:bold}img{max-width:100%;border:1px solid #ccc;background:#fff}";

/// A verdict as the board shows it.
#[derive(Debug, Clone)]
pub struct Cell {
    /// `GO`, `NO-GO` or `none`.
    pub verdict: String,
    /// The table flown.
    pub version: i64,
    /// The indicators that failed, or why it could not be judged.
    pub detail: String,
    /// q·alpha_t peak \[Pa·deg\] and its limit and margin \[%\].
    pub q_alpha: Option<(f64, f64, f64)>,
    /// Where the verdict comes from.
    pub source: String,
    /// Flown with a table other than the one selected now.
    pub stale: bool,
    /// The deterministic verdict alone (`verdict` is the combined one:
    /// GO only when the statistical check is GO too; `PENDING` while it
    /// is not made yet).
    pub deterministic: String,
    /// The statistical check's summary (`work::protection::summary_json`),
    /// `None` while pending or for a verdict it does not apply to.
    pub statistical: Option<Value>,
}

impl Cell {
    fn of(load_verdict: &Value, stored: Option<&str>, version: i64, source: String) -> Cell {
        let verdict = stored
            .map(str::to_string)
            .or_else(|| load_verdict["verdict"].as_str().map(str::to_string))
            .unwrap_or_else(|| "none".to_string());
        let failed: Vec<&str> = load_verdict["failed"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
        let q = &load_verdict["indicators"][0];
        let q_alpha = match (
            q["peak"]["value"].as_f64(),
            q["limit"].as_f64(),
            q["margin_pct"].as_f64(),
        ) {
            (Some(p), Some(l), Some(m)) => Some((p, l, m)),
            _ => None,
        };
        let detail = if load_verdict.is_null() {
            "no limits to judge against".to_string()
        } else if failed.is_empty() {
            let min = load_verdict["indicators"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|i| i["margin_pct"].as_f64())
                .fold(f64::INFINITY, f64::min);
            format!("least margin {min:.0} %")
        } else {
            let names: Vec<&str> = failed.iter().map(|f| indicator_name(f)).collect();
            format!("over the limit: {}", names.join(", "))
        };
        Cell {
            verdict,
            version,
            detail,
            q_alpha,
            source,
            stale: false,
            deterministic: String::new(),
            statistical: None,
        }
    }

    fn of_assessment(a: &AssessmentRecord) -> Cell {
        let body: Value = serde_json::from_str(&a.body).unwrap_or(Value::Null);
        let source = match a.kind {
            AssessmentKind::Automatic => "automatic check",
            AssessmentKind::Selection => "checked when selected",
            AssessmentKind::Posted => "posted assessment",
        };
        let mut c = Cell::of(
            &body["load_verdict"],
            Some(&a.verdict),
            a.version,
            source.to_string(),
        );
        if let Some(e) = body["error"].as_str() {
            c.detail = e.to_string();
        }
        c
    }
}

/// An indicator's name as a person reads it.
fn indicator_name(id: &str) -> &str {
    match id {
        "q_alpha_total_pa_deg" => "q·alpha_t",
        "q_beta_pa_deg" => "q·beta",
        "alpha_total_deg" => "alpha_t at max q",
        other => other,
    }
}

/// One balloon of the timeline.
#[derive(Debug, Clone)]
pub struct Row {
    /// The design job.
    pub job: JobRecord,
    /// The balloon's release time, as posted.
    pub release_time: String,
    /// Its own design: the version's fly-back verdict.
    pub own: Option<Cell>,
    /// The selected table on it.
    pub on_selected: Option<Cell>,
}

/// Everything the board shows.
#[derive(Debug, Clone)]
pub struct BoardData {
    /// Launch id.
    pub launch: String,
    /// The table in force.
    pub selected: Option<Selected>,
    /// Its listing line.
    pub selected_summary: Option<VersionSummary>,
    /// The selection log, newest first.
    pub history: Vec<SelectionRecord>,
    /// The balloons, oldest first.
    pub rows: Vec<Row>,
    /// Versions, newest first.
    pub versions: Vec<VersionSummary>,
}

impl BoardData {
    /// The verdict of the selected table on the newest balloon that has one.
    pub fn current(&self) -> Option<(&Row, &Cell)> {
        self.rows
            .iter()
            .rev()
            .find_map(|r| r.on_selected.as_ref().map(|c| (r, c)))
    }
}

/// Gather the board of a launch (404 for an unknown launch).
pub async fn board_data(st: &AppState, launch: &str) -> Result<BoardData, AppError> {
    check_id("launch", launch)?;
    require_launch(st, launch).await?;
    let sel = selected(&*st.store, launch).await?;
    let history = st.store.list_selections(launch).await?;
    let versions = st.store.list_versions(launch).await?;
    let mut jobs = st.store.list_jobs(launch).await?;
    jobs.reverse();
    let assessments = st.store.list_assessments(launch).await?;
    let protections = st.store.list_protections(launch).await?;
    let protection_on = st.settings.protection_draws > 0;
    let by_job: HashMap<_, _> = versions.iter().map(|v| (v.job_id, v)).collect();
    let selected_summary = sel
        .as_ref()
        .and_then(|s| versions.iter().find(|v| v.version == s.version).cloned());
    let mut rows = Vec::with_capacity(jobs.len());
    for job in jobs {
        let prov: Value = serde_json::from_str(&job.provenance).unwrap_or(Value::Null);
        let release_time = prov["release_time"].as_str().unwrap_or("").to_string();
        let own = by_job.get(&job.id).map(|v| {
            let s: Value = serde_json::from_str(&v.summary).unwrap_or(Value::Null);
            Cell::of(
                &s["load_verdict"],
                None,
                v.version,
                "fly-back on its own environment".to_string(),
            )
        });
        let on_selected = sel.as_ref().and_then(|s| {
            if own.as_ref().is_some_and(|o| o.version == s.version) {
                let mut c = own.clone()?;
                c.source = "its own design (the selected table)".into();
                return Some(c);
            }
            let mine = |a: &&AssessmentRecord| {
                a.job_id == Some(job.id) || (a.job_id.is_none() && a.balloon_id == job.balloon_id)
            };
            // The selected table's: the automatic check first, else a
            // posted assessment on this balloon.
            let exact = assessments
                .iter()
                .filter(mine)
                .filter(|a| a.version == s.version)
                .min_by_key(|a| a.kind != AssessmentKind::Automatic);
            if let Some(a) = exact {
                return Some(Cell::of_assessment(a));
            }
            // Checked against another table (selected when it arrived).
            assessments
                .iter()
                .find(|a| a.job_id == Some(job.id))
                .map(|a| {
                    let mut c = Cell::of_assessment(a);
                    c.stale = true;
                    c.source =
                        format!("automatic check of v{} (selected then, not now)", a.version);
                    c
                })
        });
        // The board's verdict combines the deterministic check with the
        // statistical one of the same table on this balloon.
        let on_selected = on_selected.map(|mut c| {
            let p = protections
                .iter()
                .find(|p| p.version == c.version && p.balloon_id == job.balloon_id);
            c.deterministic = c.verdict.clone();
            if !c.stale {
                let word = combined_word(&c.deterministic, p, protection_on);
                if word != c.verdict {
                    c.detail = match (word, p) {
                        ("PENDING", _) => format!("{}; statistical check pending", c.detail),
                        (_, Some(p)) => format!(
                            "GO as measured, NO-GO statistically: {}",
                            summary_json(p)["failed"]
                                .as_array()
                                .into_iter()
                                .flatten()
                                .filter_map(Value::as_str)
                                .map(indicator_name)
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                        _ => c.detail,
                    };
                    c.verdict = word.to_string();
                }
            }
            c.statistical = p.map(summary_json);
            c
        });
        rows.push(Row {
            job,
            release_time,
            own,
            on_selected,
        });
    }
    Ok(BoardData {
        launch: launch.to_string(),
        selected: sel,
        selected_summary,
        history,
        rows,
        versions,
    })
}

fn badge(verdict: &str) -> String {
    let class = match verdict {
        "GO" | "NO-GO" | "none" => verdict,
        _ => "unknown",
    };
    format!(
        "<span class=\"badge {class}\" data-verdict=\"{v}\">{v}</span>",
        v = esc(verdict)
    )
}

fn cell_html(c: Option<&Cell>, what: &str) -> String {
    match c {
        None => format!("<td class=\"muted\" data-cell=\"{what}\">—</td>"),
        Some(c) => {
            let q = c
                .q_alpha
                .map(|(p, l, m)| {
                    format!(
                        "<br>q·α<sub>t</sub> {:.1} of {:.1} kPa·deg ({m:+.0} %)",
                        p / 1000.0,
                        l / 1000.0
                    )
                })
                .unwrap_or_default();
            format!(
                "<td class=\"{stale}\" data-cell=\"{what}\" data-version=\"{ver}\" data-verdict=\"{v}\">\
                 {b} v{ver}{q}<br><span class=\"muted\">{src}; {detail}</span></td>",
                stale = if c.stale { "stale" } else { "" },
                ver = c.version,
                v = esc(&c.verdict),
                b = badge(&c.verdict),
                src = esc(&c.source),
                detail = esc(&c.detail),
            )
        }
    }
}

/// The selected table's q·alpha_t peak per balloon against the limit.
pub fn q_alpha_svg(d: &BoardData) -> String {
    let points: Vec<(&Row, &Cell, f64, f64)> = d
        .rows
        .iter()
        .filter_map(|r| {
            let c = r.on_selected.as_ref()?;
            if c.stale {
                return None;
            }
            let (p, l, _) = c.q_alpha?;
            Some((r, c, p, l))
        })
        .collect();
    let (w, h) = (1100.0_f64, 380.0_f64);
    let (x0, x1, y0, y1) = (110.0, w - 30.0, h - 80.0, 30.0);
    let mut s = String::new();
    let _ = write!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"q-alpha\" width=\"{w}\" height=\"{h}\" \
         viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"18\" role=\"img\">\
         <title>q·alpha_t peak of the selected table per balloon, against the limit</title>\
         <rect width=\"{w}\" height=\"{h}\" fill=\"#fff\"/>"
    );
    let Some(limit) = points.first().map(|p| p.3) else {
        let _ = write!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">no balloon checked against the selected table yet</text></svg>",
            w / 2.0,
            h / 2.0
        );
        return s;
    };
    let (top, step) = nice_axis(points.iter().map(|p| p.2).fold(limit * 1.2, f64::max));
    let y = |v: f64| y0 - (v / top) * (y0 - y1);
    let n = points.len();
    let x = |i: usize| {
        if n == 1 {
            (x0 + x1) / 2.0
        } else {
            x0 + 30.0 + (x1 - x0 - 60.0) * i as f64 / (n - 1) as f64
        }
    };
    // Axes and ticks in kPa·deg.
    let _ = write!(
        s,
        "<line x1=\"{x0}\" y1=\"{y0}\" x2=\"{x1}\" y2=\"{y0}\" stroke=\"#333\"/>\
         <line x1=\"{x0}\" y1=\"{y0}\" x2=\"{x0}\" y2=\"{y1}\" stroke=\"#333\"/>\
         <text x=\"20\" y=\"{:.1}\" transform=\"rotate(-90 20 {:.1})\" text-anchor=\"middle\">q·αt peak [kPa·deg]</text>",
        (y0 + y1) / 2.0,
        (y0 + y1) / 2.0
    );
    let ticks = (top / step).round() as u32;
    for k in 0..=ticks {
        let v = step * f64::from(k);
        let _ = write!(
            s,
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\
             <line x1=\"{x0}\" y1=\"{yy:.1}\" x2=\"{x1}\" y2=\"{yy:.1}\" stroke=\"#ddd\"/>",
            x0 - 8.0,
            y(v) + 6.0,
            kpa(v),
            yy = y(v)
        );
    }
    let _ = write!(
        s,
        "<line class=\"limit\" data-value=\"{limit}\" x1=\"{x0}\" y1=\"{ly:.1}\" x2=\"{x1}\" y2=\"{ly:.1}\" \
         stroke=\"#b00020\" stroke-width=\"3\" stroke-dasharray=\"10,6\"/>\
         <text x=\"{:.1}\" y=\"{:.1}\" fill=\"#b00020\" text-anchor=\"end\" font-weight=\"bold\">limit {:.1} kPa·deg</text>",
        x1 - 4.0,
        y(limit) - 8.0,
        limit / 1000.0,
        ly = y(limit)
    );
    let path: Vec<String> = points
        .iter()
        .enumerate()
        .map(|(i, p)| format!("{:.1},{:.1}", x(i), y(p.2)))
        .collect();
    let _ = write!(
        s,
        "<polyline points=\"{}\" fill=\"none\" stroke=\"#333\" stroke-width=\"2\"/>",
        path.join(" ")
    );
    for (i, (r, c, p, _)) in points.iter().enumerate() {
        let color = if c.verdict == "GO" {
            "#0a7d20"
        } else {
            "#b00020"
        };
        let _ = write!(
            s,
            "<circle class=\"peak\" data-balloon=\"{b}\" data-value=\"{p}\" data-verdict=\"{v}\" cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"9\" fill=\"{color}\"/>\
             <text x=\"{cx:.1}\" y=\"{ty:.1}\" text-anchor=\"middle\">{b}</text>\
             <text x=\"{cx:.1}\" y=\"{vy:.1}\" text-anchor=\"middle\" font-weight=\"bold\">{pk:.1}</text>",
            b = esc(&r.job.balloon_id),
            v = esc(&c.verdict),
            cx = x(i),
            cy = y(*p),
            ty = y0 + 28.0,
            vy = y(*p) - 16.0,
            pk = p / 1000.0,
        );
    }
    s.push_str("</svg>");
    s
}

/// An axis from 0 over `max` [Pa·deg]: its top and tick step, the step
/// 1, 2, 2.5 or 5 times a power of ten kPa·deg, about four ticks.
fn nice_axis(max: f64) -> (f64, f64) {
    let max = max.max(1.0);
    let raw = max / 4.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    ((max / step).ceil() * step, step)
}

/// Pa·deg in kPa·deg, without trailing zeros.
fn kpa(v: f64) -> String {
    let s = format!("{:.2}", v / 1000.0);
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A release time as `YYYY-MM-DD HH:MM:SSZ` (RFC 3339 shortened).
fn short_time(t: &str) -> String {
    match (t.get(..10), t.get(11..19)) {
        (Some(d), Some(h)) if t.len() >= 19 => format!("{d} {h}Z"),
        _ => t.to_string(),
    }
}

/// The winds of the balloon the selected table was designed on and of the
/// newest balloon (`None` when there is no selected table or no balloon).
async fn winds_figure(st: &AppState, d: &BoardData) -> Result<Option<String>, AppError> {
    let (Some(sel), Some(newest)) = (&d.selected, d.rows.last()) else {
        return Ok(None);
    };
    let Some(v) = st
        .store
        .get_version(&d.launch, VersionSelector::Number(sel.version))
        .await?
    else {
        return Ok(None);
    };
    // The stored environment and case are JSON of up to megabytes (a dense
    // profile): parsed on the pool with the plot, not on the runtime.
    let environment = v.environment.clone();
    let newest_case_json = newest.job.case_json.clone();
    let title = if newest.job.id == v.head.job_id {
        format!(
            "Winds: {} the newest balloon {} is the selected table v{}'s own",
            d.launch, newest.job.balloon_id, v.head.version
        )
    } else {
        format!(
            "Wind change: {} newest balloon {} vs {} (v{}'s design balloon)",
            d.launch, newest.job.balloon_id, v.head.balloon_id, v.head.version
        )
    };
    let labels = (
        format!(
            "{} — the selected table v{} was designed on it",
            v.head.balloon_id, v.head.version
        ),
        format!("{} — the newest balloon", newest.job.balloon_id),
    );
    let same = newest.job.id == v.head.job_id;
    let svg = run_cpu(&st.cpu, move || {
        let env: EnvironmentCase =
            serde_json::from_str(&environment).map_err(AppError::internal)?;
        let newest_case: Option<Case> = serde_json::from_str(&newest_case_json).ok();
        let mut profiles = vec![WindProfile::prepared(&labels.0, &env.wind)];
        if let Some(c) = newest_case.filter(|_| !same) {
            let mut p = WindProfile::prepared(&labels.1, &c.environment.wind);
            // Its own style: drawn as a solid line over the wide band.
            p.source = WindSource::Measured;
            profiles.push(p);
        }
        Ok::<_, AppError>(plot::winds_svg(&title, &profiles, 40_000.0))
    })
    .await??;
    Ok(Some(svg))
}

/// The board's live part.
async fn live_html(st: &AppState, d: &BoardData) -> Result<String, AppError> {
    let mut h = String::new();
    // The verdict, large.
    match d.current() {
        Some((row, c)) => {
            let _ = write!(
                h,
                "<section id=\"verdict\" class=\"{cls}\" data-verdict=\"{v}\" data-version=\"{ver}\" data-balloon=\"{b}\">\
                 <div class=\"word\">{v}</div>\
                 <div class=\"what\">selected table v{ver} on the newest balloon {b} — {detail}</div></section>",
                cls = if c.verdict == "GO" { "GO" } else { "NO-GO" },
                v = esc(&c.verdict),
                ver = c.version,
                b = esc(&row.job.balloon_id),
                detail = esc(&c.detail),
            );
        }
        None => h.push_str(
            "<section id=\"verdict\" class=\"none\" data-verdict=\"none\"><div class=\"word\">NO VERDICT</div>\
             <div class=\"what\">no balloon has been flown with a selected table yet</div></section>",
        ),
    }
    // The selected table.
    h.push_str("<section id=\"selected\"><h2>Selected table</h2>");
    match (&d.selected, &d.selected_summary) {
        (Some(s), Some(v)) => {
            let how = match &s.selection {
                Some(sel) => format!(
                    "selected by {} ({}) at {}{}",
                    esc(&sel.selected_by),
                    esc(&sel.role),
                    esc(&sel.created_at),
                    if sel.note.is_empty() {
                        String::new()
                    } else {
                        format!(": “{}”", esc(&sel.note))
                    }
                ),
                None => "none selected yet: the latest version is in force".to_string(),
            };
            let _ = write!(
                h,
                "<p id=\"selected-version\" data-version=\"{ver}\" data-source=\"{src}\"><b>v{ver}</b>, designed on balloon {b} — {how}</p>\
                 <p>SHA-256 of the flight table: <b class=\"sha-head\">{head}…</b><br><code id=\"selected-sha\">{sha}</code></p>",
                head = esc(v.sha256.get(..12).unwrap_or(&v.sha256)),
                ver = s.version,
                src = if s.selection.is_some() { "selection" } else { "latest" },
                b = esc(&v.balloon_id),
                sha = esc(&v.sha256),
            );
        }
        _ => h.push_str("<p id=\"selected-version\" data-version=\"\">no Chi Table yet</p>"),
    }
    if !d.history.is_empty() {
        h.push_str(
            "<details><summary>selection log</summary><table class=\"log\"><tr><th>#</th><th>version</th>\
             <th>by</th><th>at</th><th>SHA-256</th><th>note</th></tr>",
        );
        for s in &d.history {
            let _ = write!(
                h,
                "<tr><td>{}</td><td>v{}</td><td>{} ({})</td><td>{}</td><td class=\"sha\">{}</td><td>{}</td></tr>",
                s.seq,
                s.version,
                esc(&s.selected_by),
                esc(&s.role),
                esc(&s.created_at),
                esc(&s.chi_table_sha256),
                esc(&s.note)
            );
        }
        h.push_str("</table></details>");
    }
    h.push_str("</section>");
    // The timeline.
    let sel_label = d
        .selected
        .as_ref()
        .map(|s| format!("selected table (v{}) on it", s.version))
        .unwrap_or_else(|| "selected table on it".into());
    let _ = write!(
        h,
        "<section id=\"timeline\"><h2>Balloons</h2><table><tr><th>balloon</th><th>released</th>\
         <th>design job</th><th>{}</th><th>its own design</th></tr>",
        esc(&sel_label)
    );
    for r in d.rows.iter().rev() {
        let _ = write!(
            h,
            "<tr class=\"balloon\" data-balloon=\"{b}\"><td><b>{b}</b></td><td>{rel}</td><td>{state}</td>{sel}{own}</tr>",
            b = esc(&r.job.balloon_id),
            rel = esc(&short_time(&r.release_time)),
            state = esc(r.job.state.as_str()),
            sel = cell_html(r.on_selected.as_ref(), "selected"),
            own = cell_html(r.own.as_ref(), "own"),
        );
    }
    h.push_str("</table></section>");
    // q·alpha_t over the balloons.
    let _ = write!(
        h,
        "<section id=\"q-alpha\"><h2>q·α<sub>t</sub> peak of the selected table, balloon by balloon</h2>{}</section>",
        q_alpha_svg(d)
    );
    // The wind change.
    match winds_figure(st, d).await {
        Ok(Some(svg)) => {
            let _ = write!(
                h,
                "<section id=\"winds\"><h2>Wind change</h2><img class=\"plot\" id=\"winds-plot\" width=\"960\" height=\"720\" \
                 alt=\"winds of the newest balloon and of the selected table's design balloon\" src=\"{}\"></section>",
                data_uri(&svg)
            );
        }
        Ok(None) => {}
        Err(e) => {
            let _ = write!(
                h,
                "<section id=\"winds\"><p class=\"err\">wind plot unavailable: {}</p></section>",
                esc(&e.to_string())
            );
        }
    }
    // Jobs in flight.
    h.push_str("<section id=\"jobs\"><h2>Jobs in flight</h2>");
    let flying: Vec<&Row> = d
        .rows
        .iter()
        .filter(|r| matches!(r.job.state, JobState::Queued | JobState::Running))
        .collect();
    if flying.is_empty() {
        h.push_str("<p>none</p>");
    } else {
        h.push_str(
            "<table><tr><th>balloon</th><th>state</th><th>progress</th><th>accepted</th></tr>",
        );
        for r in flying {
            let p = st.pool.live().progress(r.job.id).or(r.job.progress);
            let progress = p
                .map(|p| format!("Powell iteration {}, cost {:.3e}", p.iteration, p.cost))
                .unwrap_or_else(|| "—".into());
            let _ = write!(
                h,
                "<tr class=\"job\"><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                esc(&r.job.balloon_id),
                r.job.state.as_str(),
                esc(&progress),
                esc(&r.job.created_at)
            );
        }
        h.push_str("</table>");
    }
    let _ = write!(
        h,
        "</section><p class=\"muted\" id=\"as-of\">as of {} · versions: {}</p>",
        esc(&crate::service::base::time::now_rfc3339()),
        d.versions.len()
    );
    Ok(h)
}

fn html_response(status: StatusCode, body: String) -> Response {
    let mut r = (status, body).into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/html; charset=utf-8"),
    );
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

fn page(title: &str, caller: Option<&Caller>, body: &str) -> String {
    let who = match caller {
        Some(c) => {
            let logout = match (&c.session, &c.csrf) {
                (Some(_), Some(csrf)) => format!(
                    " <form class=\"inline\" method=\"post\" action=\"/logout\">\
                     <input type=\"hidden\" name=\"csrf\" value=\"{}\"><button id=\"logout\">Log out</button></form>",
                    esc(csrf)
                ),
                _ => String::new(),
            };
            format!(
                "<span id=\"who\" data-role=\"{r}\">{} ({r}){logout}</span>",
                esc(&c.label),
                r = c.role.name()
            )
        }
        None => String::new(),
    };
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <title>{t}</title><style>{STYLE}</style></head><body>\
         <header><h1>{t}</h1>{who}</header>\n{body}\n</body></html>\n",
        t = esc(title)
    )
}

/// `GET /launches/{launch}`: the board.
pub async fn board(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    ApiPath(launch): ApiPath<String>,
) -> Result<Response, AppError> {
    let d = board_data(&st, &launch).await?;
    let live = live_html(&st, &d).await?;
    let l = esc(&launch);
    let form = if caller.role >= crate::service::http::auth::Role::Designer {
        let newest = d.versions.first().map(|v| v.version).unwrap_or(1);
        format!(
            "<section id=\"select\"><h2>Select the table that will fly</h2>\
             <form id=\"select-form\" method=\"post\" action=\"/launches/{l}/selection\">\
             <input type=\"hidden\" name=\"csrf\" value=\"{csrf}\">\
             <label>version <input id=\"select-version\" name=\"version\" type=\"number\" min=\"1\" value=\"{newest}\" required></label> \
             <label>note <input id=\"select-note\" name=\"note\" size=\"40\" maxlength=\"2000\"></label> \
             <button id=\"select-button\">Select</button></form></section>",
            csrf = esc(caller.csrf.as_deref().unwrap_or("")),
        )
    } else {
        "<section id=\"select\"><p class=\"muted\" id=\"reader-note\">Selecting the table that will fly needs a designer token.</p></section>"
            .to_string()
    };
    let body = format!(
        "<p><a href=\"/\">all launches</a> · <a href=\"/v1/launches/{l}/chi-tables/selected?format=csv\">selected table CSV</a></p>\
         <div id=\"live\" data-poll-s=\"{POLL_S}\">{live}</div>{form}\
         <p id=\"stale-note\" class=\"err\" hidden>the board could not be updated (signed out, or the service is down): reload</p>\
         <script>(function(){{var live=document.getElementById('live');\
         var url=location.pathname.replace(/\\/$/,'')+'/live';var n=0;\
         setInterval(function(){{fetch(url,{{credentials:'same-origin',cache:'no-store'}}).then(function(r){{\
         if(!r.ok)throw r.status;return r.text();}}).then(function(t){{live.innerHTML=t;n++;\
         live.setAttribute('data-polls',String(n));document.getElementById('stale-note').hidden=true;}})\
         .catch(function(){{document.getElementById('stale-note').hidden=false;}});}},{ms});}})();</script>",
        ms = POLL_S * 1000,
    );
    Ok(html_response(
        StatusCode::OK,
        page(
            &format!("{launch} — launch-day board"),
            Some(&caller),
            &body,
        ),
    ))
}

/// `GET /launches/{launch}/live`: the board's live part (HTML fragment).
pub async fn live(
    State(st): State<AppState>,
    ApiPath(launch): ApiPath<String>,
) -> Result<Response, AppError> {
    let d = board_data(&st, &launch).await?;
    Ok(html_response(StatusCode::OK, live_html(&st, &d).await?))
}

fn form_fields(body: &Bytes) -> HashMap<String, String> {
    form_urlencoded::parse(body).into_owned().collect()
}

/// A form post comes from this service's own pages: its `Origin` (when the
/// browser sends one) is this host.
fn same_origin(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN).and_then(|v| v.to_str().ok()) else {
        return true;
    };
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let bare = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))
        .unwrap_or("");
    !host.is_empty() && bare == host
}

fn refused_page(
    status: StatusCode,
    caller: Option<&Caller>,
    message: &str,
    back: &str,
) -> Response {
    html_response(
        status,
        page(
            "chango",
            caller,
            &format!(
                "<p class=\"err\" id=\"error\">{}</p><p><a href=\"{}\">back</a></p>",
                esc(message),
                esc(back)
            ),
        ),
    )
}

/// `POST /launches/{launch}/selection` (a form of the board; designer).
pub async fn select_form(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    ApiPath(launch): ApiPath<String>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Response, AppError> {
    check_id("launch", &launch)?;
    let back = format!("/launches/{launch}");
    let f = form_fields(&body);
    let csrf_ok = match &caller.csrf {
        // A cookie session (or auth off): the form must carry its token.
        Some(want) => f
            .get("csrf")
            .is_some_and(|got| crate::service::http::auth::same_secret(got, want)),
        // A bearer token is not sent by a browser on its own.
        None => true,
    };
    if !csrf_ok || !same_origin(&headers) {
        tracing::warn!(token = %caller.label, "selection form refused: CSRF token or origin does not match");
        return Ok(refused_page(
            StatusCode::FORBIDDEN,
            Some(&caller),
            "this form was not sent from this service's board (CSRF check failed): reload the board and try again",
            &back,
        ));
    }
    let version = match f.get("version").map(|v| v.trim().parse::<i64>()) {
        Some(Ok(v)) => v,
        _ => {
            return Ok(refused_page(
                StatusCode::UNPROCESSABLE_ENTITY,
                Some(&caller),
                "version: must be a whole number from 1",
                &back,
            ))
        }
    };
    let note = f.get("note").map(String::as_str).unwrap_or("");
    let confirm = f.get("confirm").map(String::as_str);
    match append_selection(&st, &launch, &caller, version, note, confirm).await {
        Ok(_) => Ok(Redirect::to(&back).into_response()),
        Err(e) if e.status.is_client_error() => {
            Ok(refused_page(e.status, Some(&caller), &e.message, &back))
        }
        Err(e) => Err(e),
    }
}

/// A `next` that stays on this site.
fn safe_next(next: Option<&String>) -> String {
    match next {
        Some(n) if n.starts_with('/') && !n.starts_with("//") && !n.contains('\\') => n.clone(),
        _ => "/".to_string(),
    }
}

fn login_page(auth: &Auth, next: &str, message: Option<&str>) -> String {
    if !auth.enabled() {
        return page(
            "chango — log in",
            None,
            "<p>No tokens are configured: auth is off (the service listens on loopback only). <a href=\"/\">Go to the launches</a>.</p>",
        );
    }
    page(
        "chango — log in",
        None,
        &format!(
            "{msg}<form id=\"login-form\" method=\"post\" action=\"/login\">\
             <input type=\"hidden\" name=\"next\" value=\"{next}\">\
             <p><label>token <input id=\"token\" name=\"token\" type=\"password\" size=\"40\" autocomplete=\"current-password\" required autofocus></label></p>\
             <p><button id=\"login-button\">Log in</button></p></form>\
             <p class=\"muted\">A reader token shows the boards; a designer token may also select the table that will fly. \
             The session lasts {h} h, until you log out, the service restarts or the token is removed.</p>",
            msg = message
                .map(|m| format!("<p class=\"err\" id=\"error\">{}</p>", esc(m)))
                .unwrap_or_default(),
            next = esc(next),
            h = SESSION_TTL.as_secs() / 3600,
        ),
    )
}

/// `GET /login`.
pub async fn login_form(
    State(st): State<AppState>,
    axum::extract::RawQuery(q): axum::extract::RawQuery,
) -> Response {
    let fields: HashMap<String, String> = q
        .map(|q| form_urlencoded::parse(q.as_bytes()).into_owned().collect())
        .unwrap_or_default();
    let next = safe_next(fields.get("next"));
    html_response(StatusCode::OK, login_page(&st.auth, &next, None))
}

fn session_cookie(value: &str, max_age_s: u64, tls: bool) -> HeaderValue {
    let v = format!(
        "{SESSION_COOKIE}={value}; Path=/; Max-Age={max_age_s}; HttpOnly; SameSite=Strict{}",
        if tls { "; Secure" } else { "" }
    );
    HeaderValue::from_str(&v).unwrap_or_else(|_| HeaderValue::from_static("invalid=1"))
}

/// `POST /login` (form: `token`, `next`).
pub async fn login(State(st): State<AppState>, headers: HeaderMap, body: Bytes) -> Response {
    let f = form_fields(&body);
    let next = safe_next(f.get("next"));
    if !st.auth.enabled() {
        return Redirect::to(&next).into_response();
    }
    if !same_origin(&headers) {
        return refused_page(
            StatusCode::FORBIDDEN,
            None,
            "log in from this service's own login page",
            "/login",
        );
    }
    let token = f.get("token").map(|t| t.trim()).unwrap_or("");
    match st.auth.login(token) {
        Some((id, caller)) => {
            tracing::info!(token = %caller.label, role = caller.role.name(), "browser session opened");
            let mut r = Redirect::to(&next).into_response();
            r.headers_mut().insert(
                header::SET_COOKIE,
                session_cookie(&id, SESSION_TTL.as_secs(), over_tls(&headers)),
            );
            r
        }
        None => {
            tracing::info!("browser login refused: unknown token");
            html_response(
                StatusCode::UNAUTHORIZED,
                login_page(&st.auth, &next, Some("unknown token")),
            )
        }
    }
}

/// `POST /logout` (form: `csrf`): ends the session.
pub async fn logout(State(st): State<AppState>, headers: HeaderMap, body: Bytes) -> Response {
    let f = form_fields(&body);
    if let Some(id) = cookie(&headers, SESSION_COOKIE) {
        match st.auth.session(&id) {
            Some(c)
                if f.get("csrf").is_some_and(|got| {
                    c.csrf
                        .as_deref()
                        .is_some_and(|w| crate::service::http::auth::same_secret(got, w))
                }) =>
            {
                st.auth.logout(&id);
                tracing::info!(token = %c.label, "browser session closed");
            }
            Some(c) => {
                return refused_page(
                    StatusCode::FORBIDDEN,
                    Some(&c),
                    "logout refused: CSRF check failed",
                    "/",
                )
            }
            None => {}
        }
    }
    let mut r = Redirect::to("/login").into_response();
    r.headers_mut().insert(
        header::SET_COOKIE,
        session_cookie("", 0, over_tls(&headers)),
    );
    r
}

/// The launches with their current verdict, for the overview at `/`.
pub async fn overview_html(st: &AppState, launches: &[String]) -> Result<String, AppError> {
    let mut h = String::from(
        "<section id=\"boards\"><h2>Launch-day boards</h2><table><tr><th>launch</th><th>verdict now</th>\
         <th>selected table</th><th>newest balloon</th></tr>",
    );
    if launches.is_empty() {
        h.push_str("<tr><td colspan=\"4\">no launches yet</td></tr>");
    }
    for l in launches {
        let d = board_data(st, l).await?;
        let (verdict, balloon) = match d.current() {
            Some((r, c)) => (badge(&c.verdict), esc(&r.job.balloon_id)),
            None => (badge("none"), "—".to_string()),
        };
        let sel = d
            .selected
            .as_ref()
            .map(|s| {
                format!(
                    "v{}{}",
                    s.version,
                    if s.selection.is_some() {
                        ""
                    } else {
                        " (latest; none selected)"
                    }
                )
            })
            .unwrap_or_else(|| "—".into());
        let _ = write!(
            h,
            "<tr class=\"launch\" data-launch=\"{l}\"><td><a href=\"/launches/{l}\">{l}</a></td><td>{verdict}</td><td>{sel}</td><td>{balloon}</td></tr>",
            l = esc(l),
        );
    }
    h.push_str("</table></section>\n");
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::{kpa, nice_axis, short_time};

    #[test]
    fn axes_have_round_ticks() {
        // 48 kPa·deg: raw step 12 -> 20 (the next of 1, 2, 2.5, 5 x 10^k), top 60.
        assert_eq!(nice_axis(48_000.0), (60_000.0, 20_000.0));
        assert_eq!(nice_axis(10_000.0), (10_000.0, 2_500.0));
        assert_eq!(kpa(12_500.0), "12.5");
        assert_eq!(kpa(40_000.0), "40");
        assert_eq!(
            short_time("1999-05-04T00:00:00.000000Z"),
            "1999-05-04 00:00:00Z"
        );
        assert_eq!(short_time("soon"), "soon");
    }
}
