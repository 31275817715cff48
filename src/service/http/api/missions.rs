//! `GET /v1/missions` and `GET /v1/missions/{mission}`: the configured
//! vehicles and mission data.

use axum::extract::State;
use axum::Json;
use serde_json::{json, Value};

use super::AppState;
use crate::service::domain::error::{ApiPath, AppError};

/// The missions, with where each came from.
pub async fn list(State(st): State<AppState>) -> Json<Value> {
    let missions: Vec<Value> = st
        .missions
        .iter()
        .map(|m| {
            json!({
                "id": m.data.id,
                "description": m.data.description,
                "vehicle": m.data.vehicle.name,
                "launch_site": m.data.mission.launch_site,
                "source": m.source,
                "url": format!("/v1/missions/{}", m.data.id),
            })
        })
        .collect();
    Json(json!({ "missions": missions }))
}

/// One mission's data in full (the mission data file shape).
pub async fn get_one(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Value>, AppError> {
    let m = st
        .missions
        .get(&id)
        .ok_or_else(|| AppError::not_found(format!("unknown mission {id:?}")))?;
    Ok(Json(json!({
        "id": m.data.id,
        "source": m.source,
        "data": m.data,
    })))
}
