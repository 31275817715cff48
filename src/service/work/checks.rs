//! The launch's selected table and the automatic check of each new balloon
//! (the launch-day board).
//!
//! The table that will fly is the launch's latest *selection* (an
//! append-only log, `POST /v1/launches/{launch}/selection`), or its latest
//! version while none has been made. When a new balloon's design job
//! starts, the worker first flies that table on the balloon's prepared
//! environment (the job's case), judges it against the job's mission load
//! limits and stores the result as an *automatic* assessment linked to the
//! job, before it designs. So every balloon has "its own design" (the
//! version's fly-back verdict) and "the selected table on it" (this check),
//! and the check is on the board seconds after the post, long before the
//! design ends.
//!
//! The check is stored at once; if the store refuses it (a fault), it goes
//! with the job's outcome, which the worker retries and, failing that,
//! re-queues (the job is run again and the check with it): the check
//! survives store faults exactly as the design does. One check per job
//! (`UNIQUE job_id`): a re-run keeps the first.

use serde::Deserialize;
use serde_json::{json, Value};
use uuid::Uuid;

use super::worker::Worker;
use crate::engine::design::Targets;
use crate::engine::flight::chi_table::ChiTable;
use crate::engine::flight::fly::fly_table;
use crate::engine::flight::verdict::{load_verdict, LoadLimits, Verdict};
use crate::engine::models::case::Case;
use crate::engine::models::model::Model;
use crate::plot::{AssessmentFigure, LabelledFlight};
use crate::service::base::time::now_rfc3339;
use crate::service::store::{
    AssessmentKind, JobRecord, NewAssessment, SelectionRecord, Store, StoreResult, VersionRecord,
    VersionSelector, VersionSummary,
};

/// The table that will fly on a launch, and why it is that one.
#[derive(Debug, Clone, PartialEq)]
pub struct Selected {
    /// The version.
    pub version: i64,
    /// The selection in force (`None`: none made; the latest version).
    pub selection: Option<SelectionRecord>,
}

/// The launch's selected table: its latest selection, else its latest
/// version; `None` while it has no version.
pub async fn selected(store: &dyn Store, launch: &str) -> StoreResult<Option<Selected>> {
    if let Some(s) = store.list_selections(launch).await?.into_iter().next() {
        return Ok(Some(Selected {
            version: s.version,
            selection: Some(s),
        }));
    }
    Ok(store.latest_version(launch).await?.map(|version| Selected {
        version,
        selection: None,
    }))
}

/// The Chi Table of a stored version.
pub fn table_of(v: &VersionRecord) -> anyhow::Result<ChiTable> {
    #[derive(Deserialize)]
    struct JustTable {
        chi_table: ChiTable,
    }
    Ok(serde_json::from_str::<JustTable>(&v.result)?.chi_table)
}

/// The stored word of a verdict (`none`: no limits to judge against).
pub fn verdict_word(v: Option<Verdict>) -> &'static str {
    match v {
        Some(Verdict::Go) => "GO",
        Some(Verdict::NoGo) => "NO-GO",
        None => "none",
    }
}

/// The fields every assessment body starts with: which table, designed on
/// which balloon, flown on which.
pub fn assessment_head(v: &VersionRecord, balloon_id: &str) -> Value {
    json!({
        "launch": v.launch,
        "version": v.head.version,
        "chi_table_sha256": v.head.sha256,
        "designed_on_balloon_id": v.head.balloon_id,
        "balloon_id": balloon_id,
    })
}

/// The mission a job or version was posted for, from its stored
/// provenance (`None` when it does not say).
fn mission_of(provenance: &str) -> Option<String> {
    let p: Value = serde_json::from_str(provenance).ok()?;
    p["mission"].as_str().map(str::to_string)
}

/// Version `v` was designed for another mission than `mission`: its table
/// is not flown on that mission's balloons.
fn designed_for_another_mission(v: &VersionRecord, mission: &str) -> bool {
    mission_of(&v.provenance).is_some_and(|m| m != mission)
}

/// The stored record of version `v` flown on job `job`'s balloon: the
/// flight's body and verdict ([`fly_and_judge`]) with the stored fields on
/// top. An automatic check is linked to its job (one per job); a
/// selection's flight names the job in its body only.
fn assessment_record(
    v: &VersionRecord,
    job: &JobRecord,
    kind: AssessmentKind,
    selection_seq: Option<i64>,
    environment_provenance: Value,
    flown: Flown,
) -> anyhow::Result<NewAssessment> {
    let Flown {
        mut body,
        verdict,
        figure,
    } = flown;
    let id = Uuid::new_v4();
    body["id"] = json!(id);
    if figure.is_some() {
        body["plot_url"] = json!(assessment_plot_url(v, id));
    }
    body["kind"] = json!(kind.as_str());
    body["job_id"] = json!(job.id);
    body["selection_seq"] = json!(selection_seq);
    body["environment_provenance"] = environment_provenance;
    Ok(NewAssessment {
        id,
        launch: v.launch.clone(),
        version: v.head.version,
        chi_table_sha256: v.head.sha256.clone(),
        balloon_id: job.balloon_id.clone(),
        job_id: (kind == AssessmentKind::Automatic).then_some(job.id),
        kind,
        verdict: verdict.to_string(),
        body: serde_json::to_string(&body)?,
        created_at: now_rfc3339(),
        figure,
    })
}

/// A table flown on a balloon and judged: what an assessment stores.
pub struct Flown {
    /// The assessment's JSON body.
    pub body: Value,
    /// Its verdict word.
    pub verdict: &'static str,
    /// Its plot's figure (`plot::AssessmentFigure` as JSON; `None` when the
    /// table could not be flown).
    pub figure: Option<String>,
}

/// The assessment plot's URL of assessment `id` of version `v`: the
/// plot is drawn from what is stored with that assessment.
pub fn assessment_plot_url(v: &VersionRecord, id: Uuid) -> String {
    format!(
        "{}/assessments/{id}/plot.svg",
        super::cache::version_url(&v.launch, v.head.version)
    )
}

/// The title of an assessment's plot.
pub fn assessment_title(v: &VersionRecord, balloon_id: &str) -> String {
    format!(
        "Assessment: {} v{} flown on balloon {balloon_id}",
        v.launch, v.head.version
    )
}

/// The legend label of a version's flight on its own design environment.
pub fn design_label(v: &VersionRecord) -> String {
    format!(
        "design environment (v{}, {})",
        v.head.version, v.head.balloon_id
    )
}

/// Fly version `v`'s table on `model` (balloon `balloon_id`'s environment)
/// and judge it against `limits`: the assessment's JSON body, its verdict
/// word and its plot's figure, whose flights are the table on its design
/// environment (`design`, when it can be flown) and on this balloon, the
/// verdict's. A flight that fails (the table cannot be flown in this
/// environment) is a NO-GO whose body says why, without a plot.
pub fn fly_and_judge(
    v: &VersionRecord,
    table: &ChiTable,
    model: &Model,
    design: Option<&Model>,
    limits: Option<&LoadLimits>,
    balloon_id: &str,
) -> Flown {
    let mut body = assessment_head(v, balloon_id);
    match fly_table(model, table, None) {
        Ok(report) => {
            let verdict = limits.map(|l| load_verdict(&report.history, l));
            let targets = Targets::of(model);
            body["peaks"] = json!(report.peaks);
            body["load_verdict"] = json!(verdict);
            body["separation"] = json!(report.separation);
            body["separation_errors"] = json!(targets.errors(&report.separation));
            body["cost"] = json!(targets.cost(&report.separation));
            body["events"] = json!(report.events);
            let designed = design.and_then(|m| fly_table(m, table, None).ok());
            let mut flights = Vec::new();
            if let Some(d) = &designed {
                flights.push(LabelledFlight {
                    label: design_label(v),
                    report: d,
                });
            }
            flights.push(LabelledFlight {
                label: format!("balloon {balloon_id}"),
                report: &report,
            });
            let figure = AssessmentFigure::of(
                &assessment_title(v, balloon_id),
                &flights,
                flights.len() - 1,
            );
            Flown {
                body,
                verdict: verdict_word(verdict.map(|x| x.verdict)),
                figure: serde_json::to_string(&figure).ok(),
            }
        }
        Err(e) => {
            body["load_verdict"] = Value::Null;
            body["error"] = json!(format!(
                "the table cannot be flown in this environment: {e}"
            ));
            Flown {
                body,
                verdict: "NO-GO",
                figure: None,
            }
        }
    }
}

/// What became of a job's automatic check.
pub(super) enum Check {
    /// Stored, or nothing to check (no table yet, another mission's table,
    /// an unreadable case).
    Done,
    /// Made, but the store refused it: it goes with the job's outcome.
    Pending(Box<NewAssessment>),
    /// The store could not be read to make it: the job goes back to the
    /// queue, to be checked and designed once the store is back.
    StoreFault(anyhow::Error),
}

fn is_fault(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<crate::service::store::StoreUnavailable>()
            .is_some()
    })
}

/// The automatic check of job `rec`'s balloon against its launch's
/// selected table, made and stored.
pub(super) fn run_automatic(w: &Worker, rec: &JobRecord) -> Check {
    let check = match build(w, rec) {
        Ok(Some(c)) => c,
        Ok(None) => return Check::Done,
        Err(e) if is_fault(&e) => return Check::StoreFault(e),
        Err(e) => {
            tracing::warn!(error = %e, "automatic check skipped");
            return Check::Done;
        }
    };
    match w.runtime.block_on(w.store.store_assessment(check.clone())) {
        Ok(stored) => {
            tracing::info!(
                version = stored.version,
                verdict = %stored.verdict,
                assessment = %stored.id,
                "automatic check of the selected table stored"
            );
            Check::Done
        }
        Err(e) => {
            tracing::warn!(error = %e, "could not store the automatic check yet; it goes with the job's outcome");
            Check::Pending(Box::new(check))
        }
    }
}

fn build(w: &Worker, rec: &JobRecord) -> anyhow::Result<Option<NewAssessment>> {
    let Some(sel) = w.runtime.block_on(selected(&*w.store, &rec.launch))? else {
        tracing::info!("no Chi Table on the launch yet: no automatic check");
        return Ok(None);
    };
    let Some(v) = w.runtime.block_on(
        w.store
            .get_version(&rec.launch, VersionSelector::Number(sel.version)),
    )?
    else {
        anyhow::bail!("selected version {} is missing", sel.version);
    };
    let mission = mission_of(&rec.provenance).unwrap_or_default();
    if designed_for_another_mission(&v, &mission) {
        tracing::info!(
            version = sel.version,
            "the selected table is another mission's: no automatic check"
        );
        return Ok(None);
    }
    let case: Case = serde_json::from_str(&rec.case_json)?;
    let model = Model::from_case(&case)?;
    let table = table_of(&v)?;
    let design = design_model(w.runtime.block_on(design_job(&*w.store, &v))?.as_ref());
    let limits = w.missions.get(&mission).map(|m| m.data.load_limits);
    let flown = fly_and_judge(
        &v,
        &table,
        &model,
        design.as_ref(),
        limits.as_ref(),
        &rec.balloon_id,
    );
    let selection_seq = sel.selection.as_ref().map(|s| s.seq);
    let env = json!(case.environment.provenance);
    assessment_record(
        &v,
        rec,
        AssessmentKind::Automatic,
        selection_seq,
        env,
        flown,
    )
    .map(Some)
}

/// The design job of version `v` (its case is the design environment).
async fn design_job(store: &dyn Store, v: &VersionRecord) -> StoreResult<Option<JobRecord>> {
    store.get_job(v.head.job_id).await
}

/// The model of a design job's case, for the plot's design-environment
/// flight (`None`: the job or its case is gone; the plot then shows the
/// balloon's flight alone).
fn design_model(job: Option<&JobRecord>) -> Option<Model> {
    let case: Case = serde_json::from_str(&job?.case_json).ok()?;
    Model::from_case(&case).ok()
}

/// What [`check_earlier_balloons`] uses of the running service: the work
/// layer is handed these, it does not reach up into the HTTP state.
pub struct CheckDeps<'a> {
    /// The store.
    pub store: &'a dyn Store,
    /// The missions on file (for their load limits).
    pub missions: &'a crate::service::domain::missions::Missions,
    /// The CPU limit of [`super::cpu::run_cpu`].
    pub cpu: &'a tokio::sync::Semaphore,
}

/// After a selection: fly the newly selected version on every earlier
/// balloon of the launch that has no verdict on it yet (not its own
/// design's balloon, whose fly-back is that verdict), and store each as a
/// `selection` assessment. Runs in the background, off the runtime
/// (`run_cpu`); a balloon whose flight cannot be stored now (a store
/// fault) stays without it, logged. How many were stored.
pub async fn check_earlier_balloons(
    st: &CheckDeps<'_>,
    launch: &str,
    version: i64,
    selection_seq: i64,
) -> anyhow::Result<usize> {
    let Some(v) = st
        .store
        .get_version(launch, VersionSelector::Number(version))
        .await?
    else {
        return Ok(0);
    };
    let table = table_of(&v)?;
    let design_job = design_job(st.store, &v).await?;
    let done = st.store.list_assessments(launch).await?;
    let mut stored = 0;
    for job in st.store.list_jobs(launch).await? {
        if job.id == v.head.job_id {
            continue;
        }
        let has = done.iter().any(|a| {
            a.version == version
                && (a.job_id == Some(job.id)
                    || (a.job_id.is_none() && a.balloon_id == job.balloon_id))
        });
        if has {
            continue;
        }
        // A failed job's case may have been dropped by the retention.
        let Ok(case) = serde_json::from_str::<Case>(&job.case_json) else {
            continue;
        };
        let mission = mission_of(&job.provenance).unwrap_or_default();
        if designed_for_another_mission(&v, &mission) {
            continue;
        }
        let limits = st.missions.get(&mission).map(|m| m.data.load_limits);
        let (v2, t2, balloon) = (v.clone(), table.clone(), job.balloon_id.clone());
        let d2 = design_job.clone();
        let env = json!(case.environment.provenance);
        let flown = super::cpu::run_cpu(st.cpu, move || {
            let model = Model::from_case(&case).ok()?;
            let design = design_model(d2.as_ref());
            Some(fly_and_judge(
                &v2,
                &t2,
                &model,
                design.as_ref(),
                limits.as_ref(),
                &balloon,
            ))
        })
        .await
        .map_err(|e| anyhow::anyhow!("{}", e.message))?;
        let Some(flown) = flown else {
            continue;
        };
        let verdict = flown.verdict;
        let record = assessment_record(
            &v,
            &job,
            AssessmentKind::Selection,
            Some(selection_seq),
            env,
            flown,
        )?;
        st.store.store_assessment(record).await?;
        tracing::info!(balloon = %job.balloon_id, verdict, "selected table flown on an earlier balloon");
        stored += 1;
    }
    Ok(stored)
}

/// Where a version stands on the launch's newest balloon: what a
/// selection is guarded by (`POST …/selection`, the board's form).
#[derive(Debug, Clone, PartialEq)]
pub enum Standing {
    /// The launch has no balloon yet: nothing to stand on.
    NoBalloon,
    /// GO on the newest balloon.
    Go {
        /// The newest balloon.
        balloon_id: String,
    },
    /// Not GO on the newest balloon: NO-GO, not judged (no limits, the
    /// table could not be flown), or not checked on it at all.
    NotGo {
        /// The newest balloon.
        balloon_id: String,
        /// The indicators that failed (empty when it was not checked, or
        /// could not be judged).
        failed: Vec<String>,
        /// Why, for a person.
        reason: String,
    },
}

/// A stored deterministic verdict of a version on one balloon: the word
/// and the failed indicators of its `load_verdict`.
fn verdict_of(word: &str, load_verdict: &Value) -> (String, Vec<String>) {
    let failed = load_verdict["failed"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(Value::as_str)
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default();
    (word.to_string(), failed)
}

/// The deterministic verdict of version `v` on job `job`'s balloon, as
/// stored: the version's own fly-back when the balloon is its design's,
/// else an assessment of the version on that balloon without an engine out
/// (the automatic check first, then the selection-time flight, then a
/// posted one). `None`: not checked on it.
pub fn stored_verdict(
    v: &VersionRecord,
    job: &JobRecord,
    assessments: &[crate::service::store::AssessmentRecord],
) -> Option<(String, Vec<String>)> {
    stored_verdict_of(&v.head, job, assessments)
}

/// [`stored_verdict`] of a version's listing line (all it reads).
pub fn stored_verdict_of(
    head: &VersionSummary,
    job: &JobRecord,
    assessments: &[crate::service::store::AssessmentRecord],
) -> Option<(String, Vec<String>)> {
    if head.job_id == job.id {
        let s: Value = serde_json::from_str(&head.summary).unwrap_or(Value::Null);
        let lv = &s["load_verdict"];
        let word = verdict_word(lv["verdict"].as_str().and_then(|w| match w {
            "GO" => Some(Verdict::Go),
            "NO-GO" => Some(Verdict::NoGo),
            _ => None,
        }));
        return Some(verdict_of(word, lv));
    }
    let rank = |k: AssessmentKind| match k {
        AssessmentKind::Automatic => 0,
        AssessmentKind::Selection => 1,
        AssessmentKind::Posted => 2,
    };
    assessments
        .iter()
        .filter(|a| a.version == head.version && a.chi_table_sha256 == head.sha256)
        .filter(|a| {
            a.job_id == Some(job.id) || (a.job_id.is_none() && a.balloon_id == job.balloon_id)
        })
        .filter_map(|a| {
            let body: Value = serde_json::from_str(&a.body).ok()?;
            // An engine-out flight is not the check of the table as flown.
            if !body["engine_out"].is_null() {
                return None;
            }
            Some((rank(a.kind), verdict_of(&a.verdict, &body["load_verdict"])))
        })
        .min_by_key(|(r, _)| *r)
        .map(|(_, v)| v)
}

/// Where version `v` stands on the launch's newest balloon (the newest
/// design job posted): GO only when its stored deterministic verdict there
/// is GO.
pub async fn standing(store: &dyn Store, v: &VersionRecord) -> StoreResult<Standing> {
    let Some(newest) = store.list_jobs(&v.launch).await?.into_iter().next() else {
        return Ok(Standing::NoBalloon);
    };
    let assessments = store.list_assessments(&v.launch).await?;
    let protections = store.list_protections(&v.launch).await?;
    Ok(standing_on(&v.head, &newest, &assessments, &protections))
}

/// [`standing`] from what is already read: version `head` on the newest
/// balloon's job `newest` (the board's list of versions calls this, so
/// that it shows what the selection guard decides).
pub fn standing_on(
    head: &VersionSummary,
    newest: &JobRecord,
    assessments: &[crate::service::store::AssessmentRecord],
    protections: &[crate::service::store::ProtectionRecord],
) -> Standing {
    let v = head;
    let balloon_id = newest.balloon_id.clone();
    let statistical = protections
        .iter()
        .find(|p| p.version == v.version && p.balloon_id == balloon_id);
    match stored_verdict_of(v, newest, assessments) {
        Some((w, _)) if w == "GO" => match statistical.filter(|p| p.verdict != "GO") {
            None => Standing::Go { balloon_id },
            Some(p) => {
                let r: Value = serde_json::from_str(&p.result).unwrap_or(Value::Null);
                let failed: Vec<String> = r["failed"]
                    .as_array()
                    .map(|a| a.iter().filter_map(Value::as_str).map(str::to_string).collect())
                    .unwrap_or_default();
                Standing::NotGo {
                    reason: format!(
                        "version {} is GO on the newest balloon {balloon_id} as measured but NO-GO statistically (the p{} peak over {} wind changes over {:.1} h): over the limit on {}",
                        v.version,
                        r["spec"]["percentile"],
                        r["spec"]["draws"],
                        r["spec"]["hours"].as_f64().unwrap_or(0.0),
                        failed.join(", ")
                    ),
                    balloon_id,
                    failed,
                }
            }
        },
        Some((w, failed)) if w == "NO-GO" => Standing::NotGo {
            reason: if failed.is_empty() {
                format!(
                    "version {} is NO-GO on the newest balloon {balloon_id} (the table could not be flown in its environment)",
                    v.version
                )
            } else {
                format!(
                    "version {} is NO-GO on the newest balloon {balloon_id}: over the limit on {}",
                    v.version,
                    failed.join(", ")
                )
            },
            balloon_id,
            failed,
        },
        Some(_) => Standing::NotGo {
            reason: format!(
                "version {} has no verdict on the newest balloon {balloon_id} (no load limits to judge it against)",
                v.version
            ),
            balloon_id,
            failed: Vec::new(),
        },
        None => Standing::NotGo {
            reason: format!(
                "version {} has not been checked on the newest balloon {balloon_id}",
                v.version
            ),
            balloon_id,
            failed: Vec::new(),
        },
    }
}
