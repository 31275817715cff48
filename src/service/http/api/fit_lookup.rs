//! A stored engine-out fit for a handler: its URL, the 404 for an unknown
//! id, and the usable fit of a launch (the fit routes, and a table flown
//! or assessed with an engine out).

use uuid::Uuid;

use super::AppState;
use crate::engine::design::engine_out_fit::EngineOutFit;
use crate::service::domain::error::AppError;
use crate::service::store::{FitRecord, JobState};
use crate::service::work::fits::{parse_id, result_of, spec_of};

/// The URL of a fit.
pub fn fit_url(id: Uuid) -> String {
    format!("/v1/engine-out-fits/{id}")
}

/// A stored fit, or 404.
pub async fn load(st: &AppState, id: &str) -> Result<FitRecord, AppError> {
    let unknown = || AppError::not_found(format!("no engine-out fit {id:?}"));
    let uuid = parse_id(id).ok_or_else(unknown)?;
    st.store.get_fit(uuid).await?.ok_or_else(unknown)
}

/// The result of fit `id` for a table of `launch`: 404 for an unknown id,
/// 422 (field `fit`) for a fit of another launch or one not succeeded.
pub async fn usable_fit(
    st: &AppState,
    launch: &str,
    id: &str,
) -> Result<(FitRecord, EngineOutFit), AppError> {
    let rec = load(st, id).await?;
    if rec.launch != launch {
        return Err(AppError::invalid(
            "fit",
            format!(
                "fit {} was fitted on launch {:?}, not {launch:?}",
                rec.id, rec.launch
            ),
        ));
    }
    if rec.state != JobState::Succeeded {
        let why = match rec.state {
            JobState::Queued | JobState::Running => "has not finished".to_string(),
            state => format!(
                "is {}{}",
                state.as_str(),
                rec.error
                    .as_deref()
                    .map(|e| format!(": {e}"))
                    .unwrap_or_default()
            ),
        };
        return Err(AppError::invalid(
            "fit",
            format!(
                "fit {} {why}; only a succeeded fit has coefficients",
                rec.id
            ),
        ));
    }
    // Read back to check the stored request too.
    spec_of(&rec).map_err(AppError::internal)?;
    let fit = result_of(&rec)
        .map_err(AppError::internal)?
        .ok_or_else(|| {
            AppError::internal(anyhow::anyhow!("succeeded fit {} has no result", rec.id))
        })?;
    Ok((rec, fit))
}
