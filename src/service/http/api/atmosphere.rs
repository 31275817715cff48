//! The atmosphere a wind profiler's post flies on: a balloon version of the
//! launch (the one `atmosphere_from` names, else the latest). Used by the
//! design post and by the assessment of a posted profile.

use super::AppState;
use crate::engine::models::case::EnvironmentCase;
use crate::service::domain::error::AppError;
use crate::service::domain::request::{AtmosphereLookup, AtmosphereSource, DesignRequest};
use crate::service::store::{VersionRecord, VersionSelector};
use crate::service::work::cpu::run_cpu;

/// What [`atmosphere_lookup`] found.
pub struct Looked {
    /// The atmosphere's source for the post.
    pub atmosphere: AtmosphereLookup,
    /// The launch's latest version when the lookup read it (`Some(None)`:
    /// read, and the launch has none), so that the post need not read it
    /// again; `None` when it was not read.
    pub latest: Option<Option<VersionRecord>>,
}

/// The balloon version whose atmosphere a wind profiler's post uses: the
/// one `atmosphere_from` names (422 naming `atmosphere_from.version` when
/// the launch has no such version), else the launch's latest. A profiler
/// version stands for the balloon version it took its atmosphere from (its
/// provenance's `atmosphere_from.version`), which is used instead. Nothing
/// is looked up for a post that cannot be a profiler's
/// ([`DesignRequest::may_be_wind_only`]).
pub async fn atmosphere_lookup(
    st: &AppState,
    launch: &str,
    req: &DesignRequest,
) -> Result<Looked, AppError> {
    if !req.may_be_wind_only() {
        return Ok(Looked {
            atmosphere: AtmosphereLookup::NotNeeded,
            latest: None,
        });
    }
    let requested = req.atmosphere_from.map(|a| a.version);
    let selector = match requested {
        Some(v) if v < 1 => {
            return Err(AppError::invalid(
                "atmosphere_from.version",
                format!("must be a version number, 1 or more (got {v})"),
            ))
        }
        Some(v) => VersionSelector::Number(v),
        None => VersionSelector::Latest,
    };
    let Some(named) = st.store.get_version(launch, selector).await? else {
        return match requested {
            Some(v) => {
                let latest = st.store.latest_version(launch).await?;
                Err(AppError::invalid(
                    "atmosphere_from.version",
                    format!(
                        "launch {launch} has no version {v} ({})",
                        match latest {
                            Some(l) => format!("its latest is {l}"),
                            None => "it has none yet: post a balloon first".to_string(),
                        }
                    ),
                ))
            }
            None => Ok(Looked {
                atmosphere: AtmosphereLookup::NoVersion {
                    launch: launch.to_string(),
                },
                latest: Some(None),
            }),
        };
    };
    let named_provenance: serde_json::Value =
        serde_json::from_str(&named.provenance).map_err(AppError::internal)?;
    let source = match named_provenance["atmosphere_from"]["version"].as_i64() {
        Some(m) => {
            let b = st
                .store
                .get_version(launch, VersionSelector::Number(m))
                .await?
                .ok_or_else(|| {
                    AppError::internal(anyhow::anyhow!(
                        "version {} names atmosphere version {m}, which is not stored",
                        named.head.version
                    ))
                })?;
            let via = Some(named.head.version);
            run_cpu(&st.cpu, move || source_of(&b, requested, via)).await??
        }
        None => {
            let v = named.clone();
            run_cpu(&st.cpu, move || source_of(&v, requested, None)).await??
        }
    };
    Ok(Looked {
        atmosphere: AtmosphereLookup::Found(Box::new(source)),
        latest: requested.is_none().then_some(Some(named)),
    })
}

/// A stored balloon version as an atmosphere source (CPU work: its stored
/// environment is parsed and hashed).
fn source_of(
    v: &VersionRecord,
    requested: Option<i64>,
    via_version: Option<i64>,
) -> Result<AtmosphereSource, AppError> {
    let provenance: serde_json::Value =
        serde_json::from_str(&v.provenance).map_err(AppError::internal)?;
    let environment: EnvironmentCase =
        serde_json::from_str(&v.environment).map_err(AppError::internal)?;
    Ok(AtmosphereSource {
        version: v.head.version,
        requested,
        via_version,
        balloon_id: v.head.balloon_id.clone(),
        release_time: provenance["release_time"].as_str().map(str::to_string),
        mission: provenance["mission"].as_str().map(str::to_string),
        environment,
        environment_sha256: crate::engine::flight::chi_table::sha256_hex(v.environment.as_bytes()),
        chi_table_sha256: v.head.sha256.clone(),
    })
}
