//! The launch-day board's data: what the board and the overview on the
//! operations page show, gathered from the store (the selected table, the
//! selection log, each balloon with its verdicts). The views are in
//! `http::pages`; this module knows no HTML.

use std::collections::HashMap;

use serde_json::Value;

use super::{require_launch, AppState};
use crate::service::domain::error::AppError;
use crate::service::domain::ids::check_id;
use crate::service::store::{
    AssessmentKind, AssessmentRecord, JobRecord, SelectionRecord, VersionSummary,
};
use crate::service::work::checks::{selected, Selected};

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
pub fn indicator_name(id: &str) -> &str {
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
