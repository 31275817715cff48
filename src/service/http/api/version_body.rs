//! Answering a stored version: the JSON views or the CSV, negotiated from
//! `Accept` and the query, from the version cache once built (ETags, 304).
//! The version routes and the selected table's route both answer this way.

use std::sync::Arc;

use axum::http::{header, HeaderMap, HeaderName};
use axum::response::Response;
use serde::Deserialize;

use super::versions::{load_version, parse_version};
use super::AppState;
use crate::service::domain::error::AppError;
use crate::service::domain::ids::check_id;
use crate::service::store::{VersionRecord, VersionSelector};
use crate::service::work::cache::CachedVersion;
use crate::service::work::cpu::run_cpu;
use crate::service::work::representation::Extra;

/// Output format and view query.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormatQuery {
    /// `json` or `csv`.
    #[serde(default)]
    pub format: Option<String>,
    /// `full` (the default) or `light` (JSON only: no request, no environment).
    #[serde(default)]
    pub view: Option<String>,
}

/// Which JSON view of a version.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum View {
    Full,
    Light,
}

fn parse_view(q: &FormatQuery) -> Result<View, AppError> {
    match q.view.as_deref() {
        None | Some("full") => Ok(View::Full),
        Some("light") => Ok(View::Light),
        Some(other) => Err(AppError::invalid(
            "view",
            format!("must be `full` or `light` (got {other:?})"),
        )),
    }
}

pub fn wants_csv(headers: &HeaderMap, q: &FormatQuery) -> Result<bool, AppError> {
    match q.format.as_deref() {
        Some("csv") => return Ok(true),
        Some("json") => return Ok(false),
        Some(other) => {
            return Err(AppError::invalid(
                "format",
                format!("must be `json` or `csv` (got {other:?})"),
            ));
        }
        None => {}
    }
    let accept = headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    Ok(accept
        .split(',')
        .map(|m| m.split(';').next().unwrap_or("").trim())
        .any(|m| m.eq_ignore_ascii_case("text/csv")))
}

/// The number `latest` means now. The cache's number is exact only while
/// this process is the one writer (SQLite); replicas sharing a database
/// each write versions, so then the store answers (one index lookup).
async fn latest_number(st: &AppState, launch: &str) -> Result<Option<i64>, AppError> {
    if st.store.shared() {
        let n = st.store.latest_version(launch).await?;
        if let Some(n) = n {
            st.versions.note_version(launch, n);
        }
        Ok(n)
    } else {
        Ok(st.versions.latest(launch))
    }
}

/// A version's finished bodies: from the cache, or built from the store
/// and kept.
pub async fn cached_version(
    st: &AppState,
    launch: &str,
    version: &str,
) -> Result<Arc<CachedVersion>, AppError> {
    check_id("launch", launch)?;
    let number = match parse_version(version)? {
        VersionSelector::Number(n) => Some(n),
        VersionSelector::Latest => latest_number(st, launch).await?,
    };
    if let Some(c) = number.and_then(|n| st.versions.get(launch, n)) {
        return Ok(c);
    }
    let Some(n) = number else {
        // The launch's latest is not known yet (first use): one store read.
        let v = load_version(st, launch, version).await?;
        return keep(st, v).await;
    };
    // Concurrent misses of one version share one store read and one build
    // (200 readers of a new `latest` would otherwise each make both).
    let cell = st.versions.fill_cell(launch, n);
    let out = cell
        .get_or_try_init(|| async {
            match st.versions.get(launch, n) {
                Some(c) => Ok(c),
                None => keep(st, load_version(st, launch, &n.to_string()).await?).await,
            }
        })
        .await
        .cloned();
    st.versions.fill_done(launch, n, &cell);
    out
}

/// Build a loaded version's bodies off the runtime and keep them.
async fn keep(st: &AppState, v: VersionRecord) -> Result<Arc<CachedVersion>, AppError> {
    let (launch, number) = (v.launch.clone(), v.head.version);
    let cv = Arc::new(
        run_cpu(&st.cpu, move || CachedVersion::build(&v))
            .await?
            .map_err(AppError::internal)?,
    );
    st.versions.note_version(&launch, number);
    st.versions.put(&launch, number, cv.clone());
    Ok(cv)
}

/// A version's JSON view or CSV as `get_one` answers it (also the
/// selected table's route).
pub async fn respond_version(
    st: &AppState,
    launch: &str,
    version: &str,
    q: &FormatQuery,
    headers: &HeaderMap,
) -> Result<Response, AppError> {
    let csv = wants_csv(headers, q)?;
    let view = parse_view(q)?;
    let cv = cached_version(st, launch, version).await?;
    let rep = match (csv, view) {
        (true, _) => &cv.csv,
        (false, View::Full) => &cv.full,
        (false, View::Light) => &cv.light,
    };
    rep.respond(&st.cpu, headers, version_headers(&cv)).await
}

pub fn version_headers(cv: &CachedVersion) -> Extra<'_> {
    Extra {
        vary_accept: true,
        cache_control: None,
        header: Some((HeaderName::from_static("x-chi-table-sha256"), &cv.sha256)),
    }
}
