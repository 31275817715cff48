//! The statistical load check of the table in force on each balloon
//! (docs/MODEL.md §10, chango's choices: the statistical load check; the
//! engine's `montecarlo::protection`).
//!
//! For a launch's table in force (its latest selection, else its latest
//! version) and each balloon that already has the table's deterministic
//! verdict (the automatic check, or the version's own fly-back), an idle
//! worker runs `protect` with N draws, the configured percentile, the
//! balloon's month and the time span from its release to the planned
//! launch (the post's `planned_launch_time`, else a setting), from a seed
//! derived from the launch, the table's SHA-256 and the balloon id
//! ([`seed_of`]), and stores the result once per (table, balloon). Designs
//! come first: between two draws the worker runs every design waiting, so
//! the deterministic check of a new balloon (made when its design starts)
//! is never held behind it. Newest balloon first.
//!
//! Which launches to look at is kept in memory ([`ProtectionRuntime`]):
//! each automatic check, finished design and selection pushes its launch,
//! and the start pushes every launch (what is missing is read from the
//! store, which is the truth).

use std::ops::ControlFlow;
use std::sync::atomic::Ordering;
use std::time::Instant;

use serde_json::{json, Value};
use sha2::{Digest, Sha256};
use uuid::Uuid;

use super::checks::{selected, stored_verdict, table_of};
use super::worker::Worker;
use crate::engine::flight::verdict::Verdict;
use crate::engine::models::case::Case;
use crate::engine::montecarlo::protection::{protect, ProtectionError, ProtectionSpec, MAX_HOURS};
use crate::service::base::time::{now_rfc3339, parse_rfc3339};
use crate::service::store::{
    JobRecord, NewProtection, ProtectionRecord, VersionRecord, VersionSelector,
};

pub use super::worker::{ProtectionRuntime, ProtectionSettings};

/// The seed of the statistical check of the table with SHA-256 `sha256`
/// of `launch` on balloon `balloon_id`: the first 8 bytes, big-endian, of
/// SHA-256("chango protection\n{launch}\n{sha256}\n{balloon_id}"). The same
/// table on the same balloon always draws the same wind changes.
pub fn seed_of(launch: &str, sha256: &str, balloon_id: &str) -> u64 {
    let d = Sha256::digest(format!(
        "chango protection\n{launch}\n{sha256}\n{balloon_id}"
    ));
    let mut b = [0u8; 8];
    b.copy_from_slice(&d[..8]);
    u64::from_be_bytes(b)
}

/// The time span of a balloon's check \[h\]: from its release to the
/// planned launch (the post's, else `default_hours`), its magnitude,
/// clamped to the engine's [`MAX_HOURS`].
pub fn hours_of(job: &JobRecord, default_hours: f64) -> f64 {
    let prov: Value = serde_json::from_str(&job.provenance).unwrap_or(Value::Null);
    let req: Value = serde_json::from_str(&job.request).unwrap_or(Value::Null);
    let parse = |v: &Value| v.as_str().and_then(|s| parse_rfc3339(s).ok());
    let hours = match (
        parse(&prov["release_time"]),
        parse(&req["planned_launch_time"]),
    ) {
        (Some(r), Some(p)) => ((p - r).as_seconds_f64() / 3600.0).abs(),
        _ => default_hours,
    };
    hours.clamp(0.0, MAX_HOURS)
}

/// The spec of the check of `v` on `job`'s balloon.
pub fn spec_of(
    v: &VersionRecord,
    job: &JobRecord,
    s: &ProtectionSettings,
) -> Option<ProtectionSpec> {
    let prov: Value = serde_json::from_str(&job.provenance).ok()?;
    let month = u8::try_from(prov["month"].as_u64()?).ok()?;
    let mut spec = ProtectionSpec::new(
        s.draws,
        seed_of(&v.launch, &v.head.sha256, &job.balloon_id),
        month,
        hours_of(job, s.default_hours),
    );
    spec.percentile = s.percentile;
    Some(spec)
}

/// Run one missing statistical check, if any launch has one; whether one
/// ran (or was tried). `run_designs` runs the designs waiting, between two
/// draws.
pub(super) fn run_next(w: &Worker, run_designs: &(dyn Fn() + Sync)) -> bool {
    if w.queue.is_closed() || w.protection.settings.draws == 0 {
        return false;
    }
    while let Some(launch) = w.protection.pop() {
        let found = next_missing(w, &launch);
        if !matches!(found, Ok(Some(_))) {
            w.protection.release(&launch);
        }
        match found {
            Ok(Some((v, job))) => {
                let span = tracing::info_span!(
                    "protection", launch = %launch, version = v.head.version,
                    balloon_id = %job.balloon_id, job_id = %job.id
                );
                span.in_scope(|| run_one(w, &v, &job, run_designs));
                w.protection.release(&launch);
                // There may be more for this launch.
                w.protection.push(&launch);
                return true;
            }
            Ok(None) => {}
            Err(e) => {
                tracing::warn!(launch = %launch, error = %e, "could not look for statistical checks to make");
                return false;
            }
        }
    }
    false
}

/// The table in force and the newest balloon that has its deterministic
/// verdict but no statistical check of it.
fn next_missing(w: &Worker, launch: &str) -> anyhow::Result<Option<(VersionRecord, JobRecord)>> {
    let rt = &w.runtime;
    let Some(sel) = rt.block_on(selected(&*w.store, launch))? else {
        return Ok(None);
    };
    let Some(v) = rt.block_on(
        w.store
            .get_version(launch, VersionSelector::Number(sel.version)),
    )?
    else {
        return Ok(None);
    };
    let done = rt.block_on(w.store.list_protections(launch))?;
    let assessments = rt.block_on(w.store.list_assessments(launch))?;
    for job in rt.block_on(w.store.list_jobs(launch))? {
        if done
            .iter()
            .any(|p| p.version == v.head.version && p.balloon_id == job.balloon_id)
        {
            continue;
        }
        // After the deterministic check, never before it.
        if stored_verdict(&v, &job, &assessments).is_none() {
            continue;
        }
        if serde_json::from_str::<Case>(&job.case_json).is_err() {
            continue;
        }
        return Ok(Some((v, job)));
    }
    Ok(None)
}

fn run_one(w: &Worker, v: &VersionRecord, job: &JobRecord, run_designs: &(dyn Fn() + Sync)) {
    let prov: Value = serde_json::from_str(&job.provenance).unwrap_or(Value::Null);
    let mission = prov["mission"].as_str().unwrap_or_default();
    let Some(limits) = w.missions.get(mission).map(|m| m.data.load_limits) else {
        tracing::info!("the balloon's mission has no load limits: no statistical check");
        return;
    };
    let (Ok(case), Ok(table), Some(spec)) = (
        serde_json::from_str::<Case>(&job.case_json),
        table_of(v),
        spec_of(v, job, &w.protection.settings),
    ) else {
        tracing::warn!("the balloon's case or the table cannot be read: no statistical check");
        return;
    };
    w.busy.fetch_add(1, Ordering::SeqCst);
    let started = Instant::now();
    let hard_stop = &w.hard_stop;
    let result = protect(&table, &case, &limits, &spec, 1, |_| {
        if hard_stop.load(Ordering::SeqCst) || w.queue.is_closed() {
            return ControlFlow::Break(());
        }
        run_designs();
        ControlFlow::Continue(())
    });
    w.busy.fetch_sub(1, Ordering::SeqCst);
    let seconds = started.elapsed().as_secs_f64();
    let result = match result {
        Ok(r) => r,
        Err(ProtectionError::Cancelled) => {
            tracing::info!("statistical check interrupted (shutdown); the next start makes it");
            return;
        }
        Err(e) => {
            tracing::warn!(error = %e, "statistical check refused");
            return;
        }
    };
    let verdict = match result.verdict {
        Verdict::Go => "GO",
        Verdict::NoGo => "NO-GO",
    };
    let (Ok(spec_json), Ok(result_json)) = (
        serde_json::to_string(&result.spec),
        serde_json::to_string(&result),
    ) else {
        tracing::error!("statistical check not serialisable");
        return;
    };
    let record = NewProtection {
        id: Uuid::new_v4(),
        launch: v.launch.clone(),
        version: v.head.version,
        chi_table_sha256: v.head.sha256.clone(),
        balloon_id: job.balloon_id.clone(),
        job_id: job.id,
        seed: spec.seed,
        spec: spec_json,
        verdict: verdict.to_string(),
        result: result_json,
        created_at: now_rfc3339(),
    };
    match w.runtime.block_on(w.store.store_protection(record)) {
        Ok(p) => tracing::info!(
            verdict = %p.verdict,
            draws = spec.draws,
            hours = spec.hours,
            seed = spec.seed,
            seconds,
            failed = ?result.failed,
            "statistical check stored"
        ),
        // Made again when the launch is next looked at.
        Err(e) => tracing::warn!(error = %e, seconds, "could not store the statistical check"),
    }
}

/// A stored check's summary, as the assessments and the board show it:
/// the verdict, the spec (N, seed, month, hours, percentile), rho_t, the
/// failed indicators and per indicator its percentiles and the fraction of
/// draws over the limit (without every draw's peak, which
/// `GET …/protections/{id}` gives).
pub fn summary_json(p: &ProtectionRecord) -> Value {
    let r: Value = serde_json::from_str(&p.result).unwrap_or(Value::Null);
    let indicators: Vec<Value> = r["indicators"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|i| {
            json!({
                "indicator": i["indicator"],
                "limit": i["limit"],
                "p50": i["p50"],
                "p99": i["p99"],
                "p99_865": i["p99_865"],
                "at_percentile": i["at_percentile"],
                "over_limit": i["over_limit"],
                "fraction_over_limit": i["fraction_over_limit"],
                "within_limit": i["within_limit"],
            })
        })
        .collect();
    json!({
        "state": "done",
        "id": p.id,
        "url": protection_url(p),
        "plot_url": format!("{}/plot.svg", protection_url(p)),
        "version": p.version,
        "chi_table_sha256": p.chi_table_sha256,
        "balloon_id": p.balloon_id,
        "verdict": p.verdict,
        "seed": p.seed,
        "spec": r["spec"],
        "rho_t": r["rho_t"],
        "failed": r["failed"],
        "indicators": indicators,
        "wind_change_rms_m_s": r["wind_change_rms_m_s"],
        "draws_without_flight": r["failures"].as_array().map_or(0, Vec::len),
        "created_at": p.created_at,
    })
}

/// Where a stored check is read in full.
pub fn protection_url(p: &ProtectionRecord) -> String {
    format!("/v1/launches/{}/protections/{}", p.launch, p.id)
}

/// The board's verdict of a table on a balloon (docs/MODEL.md §10): GO
/// only when the deterministic verdict `deterministic` and the statistical
/// check `statistical` are both GO; `PENDING` while the deterministic one
/// is GO and the statistical one is not made yet (and the check is on);
/// NO-GO otherwise (`none` stays `none`: nothing to judge against).
pub fn combined_word(
    deterministic: &str,
    statistical: Option<&ProtectionRecord>,
    on: bool,
) -> &'static str {
    match (deterministic, statistical) {
        ("GO", Some(p)) if p.verdict == "GO" => "GO",
        ("GO", Some(_)) => "NO-GO",
        ("GO", None) if on => "PENDING",
        ("GO", None) => "GO",
        ("none", _) => "none",
        _ => "NO-GO",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The seed is the rule's (SHA-256 written out here by its bytes'
    /// order) and changes with each of its three inputs.
    #[test]
    fn the_seed_follows_its_rule() {
        let d = Sha256::digest(b"chango protection\nL\nabc\nB-1");
        let want = u64::from_be_bytes(d[..8].try_into().unwrap());
        assert_eq!(seed_of("L", "abc", "B-1"), want);
        assert_ne!(seed_of("L", "abc", "B-2"), want);
        assert_ne!(seed_of("L", "abd", "B-1"), want);
        assert_ne!(seed_of("M", "abc", "B-1"), want);
    }

    fn record(verdict: &str) -> ProtectionRecord {
        ProtectionRecord {
            id: Uuid::nil(),
            launch: "L".into(),
            version: 1,
            chi_table_sha256: "s".into(),
            balloon_id: "B".into(),
            job_id: Uuid::nil(),
            seed: 1,
            spec: "{}".into(),
            verdict: verdict.into(),
            result: "{}".into(),
            created_at: String::new(),
        }
    }

    /// GO only when both are GO; a GO waiting for its statistical check is
    /// PENDING, never GO.
    #[test]
    fn the_combined_verdict() {
        let (go, nogo) = (record("GO"), record("NO-GO"));
        assert_eq!(combined_word("GO", Some(&go), true), "GO");
        assert_eq!(combined_word("GO", Some(&nogo), true), "NO-GO");
        assert_eq!(combined_word("NO-GO", Some(&go), true), "NO-GO");
        assert_eq!(combined_word("NO-GO", None, true), "NO-GO");
        assert_eq!(combined_word("GO", None, true), "PENDING");
        assert_eq!(
            combined_word("GO", None, false),
            "GO",
            "the check switched off"
        );
        assert_eq!(combined_word("none", None, true), "none");
    }
}
