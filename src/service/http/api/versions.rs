//! Loading a stored version for a handler: the `latest`-or-number
//! selector, the 404 that names the launch or the version, and the table
//! with the case it was designed on. Below every route family that serves
//! or uses a version (tables, fits, plots, selection).

use crate::engine::flight::chi_table::ChiTable;
use crate::engine::models::case::Case;
use crate::service::domain::error::AppError;
use crate::service::domain::ids::check_id;
use crate::service::store::{VersionRecord, VersionSelector};

use super::{no_such_version, AppState};

/// `latest` or a version number.
pub fn parse_version(s: &str) -> Result<VersionSelector, AppError> {
    if s == "latest" {
        return Ok(VersionSelector::Latest);
    }
    match s.parse::<i64>() {
        Ok(n) if n >= 1 => Ok(VersionSelector::Number(n)),
        _ => Err(AppError::bad_request(format!(
            "version must be `latest` or a whole number from 1 (got {s:?})"
        ))
        .with_field("version")),
    }
}

/// Load a version or answer 404 naming the launch or the version.
pub async fn load_version(
    st: &AppState,
    launch: &str,
    version: &str,
) -> Result<VersionRecord, AppError> {
    check_id("launch", launch)?;
    let which = parse_version(version)?;
    match st.store.get_version(launch, which).await? {
        Some(v) => Ok(v),
        None => Err(no_such_version(
            st,
            launch,
            &match which {
                VersionSelector::Latest => "no chi table yet".to_string(),
                VersionSelector::Number(n) => format!("no chi table version {n}"),
            },
        )
        .await),
    }
}

/// The stored table and the case it was designed on.
pub async fn table_and_case(
    st: &AppState,
    v: &VersionRecord,
) -> Result<(ChiTable, Case), AppError> {
    let table = crate::service::work::checks::table_of(v).map_err(AppError::internal)?;
    let job = st.store.get_job(v.head.job_id).await?.ok_or_else(|| {
        AppError::internal(anyhow::anyhow!(
            "version's job {} is missing",
            v.head.job_id
        ))
    })?;
    let case: Case = serde_json::from_str(&job.case_json).map_err(AppError::internal)?;
    Ok((table, case))
}
