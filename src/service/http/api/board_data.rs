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
    AssessmentKind, AssessmentRecord, JobRecord, ProtectionRecord, SelectionRecord, VersionSummary,
};
use crate::service::work::checks::{selected, standing_on, stored_verdict_of, Selected, Standing};
use crate::service::work::protection::{combined_word, summary_json};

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
    /// When it was judged (RFC 3339): the check's time, or the version's.
    pub at: String,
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
            at: String::new(),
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
        c.at = a.created_at.clone();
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
    /// The warnings its post was answered with (the provenance's
    /// `warnings`: wind change since the last version, release far from the
    /// planned launch, balloon top below max q, wind gaps, …).
    pub warnings: Vec<Warning>,
}

/// One warning of a balloon's post, as stored in its job's provenance.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Warning {
    /// Its code (`wind_gap`, `balloon_top_below_max_q`,
    /// `release_time_far_from_planned`, `wind_change_from_previous_version`, …).
    pub code: String,
    /// What and where.
    pub message: String,
}

/// The warnings of a job's stored provenance (none when absent).
pub fn warnings_of(provenance: &str) -> Vec<Warning> {
    let p: Value = serde_json::from_str(provenance).unwrap_or(Value::Null);
    p["warnings"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|w| Warning {
            code: w["code"].as_str().unwrap_or("warning").to_string(),
            message: w["message"]
                .as_str()
                .map(str::to_string)
                .unwrap_or_else(|| w.to_string()),
        })
        .collect()
}

/// One version as the board's list shows it: where it stands on the
/// newest balloon (what the selection guard decides).
#[derive(Debug, Clone)]
pub struct VersionLine {
    /// The version.
    pub version: i64,
    /// The balloon it was designed on.
    pub balloon_id: String,
    /// `GO`, `NO-GO`, `PENDING` (GO as measured, the statistical check not
    /// made yet), `NOT CHECKED`, `none` (no limits), or `—` with no balloon.
    pub word: String,
    /// The failed indicators (ids).
    pub failed: Vec<String>,
    /// Why, for a person (the guard's reason).
    pub reason: String,
    /// Selecting it needs the confirmation (the guard would answer 409).
    pub needs_confirm: bool,
    /// GO as measured, NO-GO by the statistical check (`failed` are its).
    pub statistical: bool,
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
    /// What the verdict block says.
    pub now: Now,
    /// Every version (newest first) and where it stands on the newest balloon.
    pub lines: Vec<VersionLine>,
}

/// What the verdict block says about the newest balloon.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NowKind {
    /// The selected table's check on the newest balloon.
    Checked,
    /// A table is selected, its check on the newest balloon not made yet.
    Pending,
    /// Nothing selected: never GO; `cell` is what the latest version would
    /// give on the newest balloon.
    NoTableSelected,
    /// No balloon or no table yet.
    Nothing,
}

/// The verdict block's content.
#[derive(Debug, Clone)]
pub struct Now {
    /// Which case.
    pub kind: NowKind,
    /// The newest balloon.
    pub balloon: Option<String>,
    /// The table judged (the selected one, or the latest with none selected).
    pub version: Option<i64>,
    /// The check, when there is one.
    pub cell: Option<Cell>,
}

/// The verdict block from the rows: the table in force on the newest
/// balloon. Its check is the stored assessment of that table on that
/// balloon; the table's fly-back on its own design balloon counts only
/// once a designer has selected it (then it is the table that will fly,
/// on the winds it was designed on), never while nothing is selected.
fn now_of(sel: Option<&Selected>, rows: &[Row]) -> Now {
    let (Some(s), Some(newest)) = (sel, rows.last()) else {
        return Now {
            kind: NowKind::Nothing,
            balloon: rows.last().map(|r| r.job.balloon_id.clone()),
            version: sel.map(|s| s.version),
            cell: None,
        };
    };
    let checked = newest
        .on_selected
        .as_ref()
        .filter(|c| !c.stale && c.version == s.version)
        .cloned();
    let own = newest
        .own
        .as_ref()
        .filter(|c| c.version == s.version)
        .map(|c| {
            let mut c = c.clone();
            c.source = "fly-back on its own design balloon (not an independent check)".into();
            c
        });
    let cell = checked.or(own);
    let kind = match (&s.selection, &cell) {
        (None, _) => NowKind::NoTableSelected,
        (Some(_), Some(_)) => NowKind::Checked,
        (Some(_), None) => NowKind::Pending,
    };
    Now {
        kind,
        balloon: Some(newest.job.balloon_id.clone()),
        version: Some(s.version),
        cell,
    }
}

/// Combine a deterministic verdict `c` with the statistical check `p` of
/// the same table on the same balloon (`work::protection::combined_word`):
/// GO only when both are; PENDING while the statistical one is missing.
/// A check of another table (`stale`) is left as it is.
fn combine(c: &mut Cell, p: Option<&ProtectionRecord>, on: bool) {
    c.deterministic = c.verdict.clone();
    if !c.stale {
        let word = combined_word(&c.deterministic, p, on);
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
                _ => std::mem::take(&mut c.detail),
            };
            c.verdict = word.to_string();
        }
    }
    c.statistical = p.map(summary_json);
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
            let mut c = Cell::of(
                &s["load_verdict"],
                None,
                v.version,
                "fly-back on its own environment".to_string(),
            );
            c.at = v.created_at.clone();
            c
        });
        let mine = |a: &&AssessmentRecord| {
            a.job_id == Some(job.id) || (a.job_id.is_none() && a.balloon_id == job.balloon_id)
        };
        // The table in force now on this balloon: its automatic check
        // first, else a selection-time or posted assessment. A table's
        // fly-back on its own balloon never stands in for a check.
        let on_selected = sel.as_ref().and_then(|s| {
            assessments
                .iter()
                .filter(mine)
                .filter(|a| a.version == s.version)
                .min_by_key(|a| a.kind != AssessmentKind::Automatic)
                .map(Cell::of_assessment)
        });
        // Else the check made when it arrived, with the table in force
        // then: kept, marked as another table's.
        let on_selected = on_selected.or_else(|| {
            assessments
                .iter()
                .filter(|a| a.job_id == Some(job.id) && a.kind == AssessmentKind::Automatic)
                .min_by_key(|a| a.created_at.clone())
                .map(|a| {
                    let mut c = Cell::of_assessment(a);
                    c.stale = true;
                    c.source = format!(
                        "automatic check of v{} (in force when it arrived)",
                        a.version
                    );
                    c
                })
        });
        // The board's verdict combines the deterministic check with the
        // statistical one of the same table on this balloon.
        let on_selected = on_selected.map(|mut c| {
            let p = protections
                .iter()
                .find(|p| p.version == c.version && p.balloon_id == job.balloon_id);
            combine(&mut c, p, protection_on);
            c
        });
        let warnings = warnings_of(&job.provenance);
        rows.push(Row {
            job,
            release_time,
            own,
            on_selected,
            warnings,
        });
    }
    let mut now = now_of(sel.as_ref(), &rows);
    // A fly-back standing in for the check (the selected table on its own
    // design balloon, or what the latest would give) is combined with the
    // statistical check too: never GO while that is NO-GO or pending.
    if let (Some(c), Some(newest)) = (now.cell.as_mut(), rows.last()) {
        if c.deterministic.is_empty() {
            let p = protections
                .iter()
                .find(|p| p.version == c.version && p.balloon_id == newest.job.balloon_id);
            combine(c, p, protection_on);
        }
    }

    let lines = versions
        .iter()
        .map(|v| {
            let Some(newest) = rows.last() else {
                return VersionLine {
                    version: v.version,
                    balloon_id: v.balloon_id.clone(),
                    word: "—".into(),
                    failed: Vec::new(),
                    reason: "no balloon yet".into(),
                    needs_confirm: false,
                    statistical: false,
                };
            };
            let measured = stored_verdict_of(v, &newest.job, &assessments);
            let statistical = measured.as_ref().is_some_and(|(w, _)| w == "GO");
            let (word, failed, reason, needs_confirm) =
                match standing_on(v, &newest.job, &assessments, &protections) {
                    Standing::NoBalloon => ("—".to_string(), Vec::new(), String::new(), false),
                    Standing::Go { balloon_id } => {
                        let p = protections
                            .iter()
                            .find(|p| p.version == v.version && p.balloon_id == balloon_id);
                        let w = combined_word("GO", p, protection_on);
                        let why = if w == "PENDING" {
                            format!("GO on {balloon_id} as measured; statistical check pending")
                        } else {
                            format!("GO on {balloon_id}")
                        };
                        (w.to_string(), Vec::new(), why, false)
                    }
                    Standing::NotGo { failed, reason, .. } => {
                        let w = match &measured {
                            None => "NOT CHECKED",
                            Some((w, _)) if w == "GO" || w == "NO-GO" => "NO-GO",
                            Some(_) => "none",
                        };
                        (w.to_string(), failed, reason, true)
                    }
                };
            VersionLine {
                statistical: statistical && word == "NO-GO",
                version: v.version,
                balloon_id: v.balloon_id.clone(),
                word,
                failed,
                reason,
                needs_confirm,
            }
        })
        .collect();
    Ok(BoardData {
        lines,
        now,
        launch: launch.to_string(),
        selected: sel,
        selected_summary,
        history,
        rows,
        versions,
    })
}
