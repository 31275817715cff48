//! The shipped reference mission `sls-block1-reference` and mission data
//! files: a vehicle and mission (MODEL.md §12) plus the monthly mean
//! profiles they are designed on (§11).
//!
//! The reference vehicle is built from public Artemis I era figures; every
//! value and its source is listed in `data/missions/README.md`. Its monthly
//! means are the Cape Canaveral RRA tables (winds: 2006 Table I to 70 km;
//! thermodynamics: 2019 Table II to 30 km, USSA-76 above), built at load time
//! by [`crate::data::rra`].

use serde::{Deserialize, Serialize};

use super::constants::R_AIR_J_KG_K;
use super::environment::measured::short_number;
use super::environment::{
    prepare_environment, MeanSource, MeasuredProfile, PrepareError, PrepareParams,
};
use super::error::CaseError;
use super::flight::verdict::LoadLimits;
use crate::data::rra;
use crate::models::case::{
    AtmosphereCase, Case, EnvironmentCase, MissionCase, MonthlyMeanCase, VehicleCase, WindCase,
};

/// The embedded reference mission's id.
pub const REFERENCE_MISSION_ID: &str = "sls-block1-reference";

const REFERENCE_JSON: &str = include_str!("../../data/missions/sls-block1-reference.json");

/// A mission data file: vehicle and mission without the day's environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionData {
    /// Mission id (used in URLs).
    pub id: String,
    /// What it is.
    pub description: String,
    /// PMBT used when a request gives none, per month January..December \[deg F\].
    pub default_pmbt_f_by_month: [f64; 12],
    /// The vehicle.
    pub vehicle: VehicleCase,
    /// The mission (its `monthly_mean`, if any, is replaced per month).
    pub mission: MissionCase,
    /// The load-indicator limits every flight is judged against (the launch-day board).
    pub load_limits: LoadLimits,
}

/// Lowest PMBT a request may give \[deg F\] (the service's and the CLI's
/// check, [`check_pmbt_f`]).
pub const MIN_PMBT_F: f64 = 0.0;

/// Highest PMBT a request may give \[deg F\]: above any propellant bulk
/// temperature a Florida launch day reaches (the reference mission's
/// monthly defaults span 62-81 °F).
pub const MAX_PMBT_F: f64 = 120.0;

/// Check a requested PMBT \[deg F\]: finite and within
/// [`MIN_PMBT_F`, `MAX_PMBT_F`]. The service and the CLI both call this.
pub fn check_pmbt_f(pmbt_f: f64) -> Result<f64, CaseError> {
    if !pmbt_f.is_finite() {
        return Err(CaseError::invalid(
            "pmbt_f",
            format!("must be a finite number (got {pmbt_f})"),
        ));
    }
    if !(MIN_PMBT_F..=MAX_PMBT_F).contains(&pmbt_f) {
        return Err(CaseError::invalid(
            "pmbt_f",
            format!(
                "must be within {}..{} deg F (got {})",
                short_number(MIN_PMBT_F),
                short_number(MAX_PMBT_F),
                short_number(pmbt_f)
            ),
        ));
    }
    Ok(pmbt_f)
}

/// Check a month number.
pub fn check_month(month: u8) -> Result<u8, CaseError> {
    if (1..=12).contains(&month) {
        Ok(month)
    } else {
        Err(CaseError::invalid(
            "month",
            format!("must be 1..12 (got {month})"),
        ))
    }
}

impl MissionData {
    /// The embedded reference mission.
    pub fn reference() -> MissionData {
        // The file is part of the binary and checked by the tests; a parse
        // failure here is a build defect, not an input error.
        serde_json::from_str(REFERENCE_JSON).expect("embedded reference mission parses")
    }

    /// Check the fields a case does not carry (the load limits); the case's
    /// own fields are checked by building its model.
    pub fn check(&self) -> Result<(), CaseError> {
        self.load_limits.check()
    }

    /// The month's mean profile: the mission's own `monthly_mean` if it has
    /// one, else (for the reference at the Cape) the RRA monthly mean.
    pub fn monthly_mean(&self, month: u8) -> Result<MonthlyMeanCase, CaseError> {
        check_month(month)?;
        if let Some(mm) = &self.mission.monthly_mean {
            return Ok(mm.clone());
        }
        rra::cape_canaveral_monthly_mean(month, self.mission.geoid_undulation_m)
            .map_err(|e| CaseError::invalid("monthly_mean", e.to_string()))
    }

    /// The default PMBT for a month \[deg F\].
    pub fn default_pmbt_f(&self, month: u8) -> Result<f64, CaseError> {
        Ok(self.default_pmbt_f_by_month[check_month(month)? as usize - 1])
    }

    /// The mission with the month's mean profile in `monthly_mean`.
    pub fn mission_for_month(&self, month: u8) -> Result<MissionCase, CaseError> {
        let mut mission = self.mission.clone();
        mission.monthly_mean = Some(self.monthly_mean(month)?);
        Ok(mission)
    }

    /// The complete case of a design on the month's mean environment (no
    /// balloon): atmosphere and wind are the mean profile itself, with
    /// rho = p / (R T).
    pub fn case_for_month(&self, month: u8, pmbt_f: Option<f64>) -> Result<Case, CaseError> {
        let mission = self.mission_for_month(month)?;
        let mm = mission
            .monthly_mean
            .clone()
            .unwrap_or_else(unreachable_mean);
        let pmbt_f = match pmbt_f {
            Some(p) => p,
            None => self.default_pmbt_f(month)?,
        };
        let environment = mean_environment(&mm, pmbt_f, month, &self.id);
        Ok(Case {
            vehicle: self.vehicle.clone(),
            mission,
            environment,
        })
    }
}

/// Why a case could not be built from mission data and a balloon profile.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CaseBuildError {
    /// A mission-level rule.
    #[error("{0}")]
    Case(#[from] CaseError),
    /// The environment preparation (MODEL.md §11) refused the profile.
    #[error("{0}")]
    Prepare(#[from] PrepareError),
}

impl MissionData {
    /// The complete case of a design on a measured balloon profile: the
    /// month's mean profile and the mission's blend settings prepare the
    /// environment (MODEL.md §11). PMBT from the request if given, else the
    /// mission's default for the month.
    pub fn case_for_profile(
        &self,
        month: u8,
        measured: &MeasuredProfile,
        pmbt_f: Option<f64>,
        blend_fraction: Option<f64>,
    ) -> Result<Case, CaseBuildError> {
        let mut mission = self.mission_for_month(month)?;
        if let Some(b) = blend_fraction {
            mission.wind_blend_fraction = b;
        }
        let pmbt_f = match pmbt_f {
            Some(p) => p,
            None => self.default_pmbt_f(month)?,
        };
        let mut environment = prepare_environment(
            measured,
            &MeanSource::from_mission(&mission),
            &PrepareParams::from_mission(&mission),
            pmbt_f,
        )?;
        if let Some(serde_json::Value::Object(p)) = environment.provenance.as_mut() {
            p.insert("mission".into(), serde_json::json!(self.id));
            p.insert("month".into(), serde_json::json!(month));
        }
        Ok(Case {
            vehicle: self.vehicle.clone(),
            mission,
            environment,
        })
    }
}

/// `mission_for_month` always sets the mean; this keeps the code panic-free.
#[cold]
fn unreachable_mean() -> MonthlyMeanCase {
    MonthlyMeanCase {
        altitude_m: vec![],
        wind_north_m_s: vec![],
        wind_east_m_s: vec![],
        pressure_pa: vec![],
        temperature_k: vec![],
    }
}

/// An environment that is the mean profile itself.
pub fn mean_environment(
    mm: &MonthlyMeanCase,
    pmbt_f: f64,
    month: u8,
    mission_id: &str,
) -> EnvironmentCase {
    let density: Vec<f64> = mm
        .pressure_pa
        .iter()
        .zip(&mm.temperature_k)
        .map(|(p, t)| p / (R_AIR_J_KG_K * t))
        .collect();
    EnvironmentCase {
        pmbt_f,
        atmosphere: AtmosphereCase {
            altitude_m: mm.altitude_m.clone(),
            pressure_pa: mm.pressure_pa.clone(),
            density_kg_m3: density,
            temperature_k: mm.temperature_k.clone(),
        },
        wind: WindCase {
            altitude_m: mm.altitude_m.clone(),
            north_m_s: mm.wind_north_m_s.clone(),
            east_m_s: mm.wind_east_m_s.clone(),
        },
        provenance: Some(serde_json::json!({
            "source": "monthly mean (no balloon)",
            "mission": mission_id,
            "month": month,
        })),
    }
}
