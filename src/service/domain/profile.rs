//! The measured profile of a post — JSON levels (`profile`) or sounding
//! text (`sounding`) — and the prepared environment it becomes, by the
//! engine's environment module (MODEL.md §11). This module only maps the
//! engine's errors to request fields. It takes the post's two fields, not
//! the post: [`super::request`] depends on it, never the reverse. A wind
//! profiler's winds are put on the environment of an [`AtmosphereSource`],
//! the balloon version the handler looked up.

use serde_json::{json, Value};

use super::error::AppError;
use crate::engine::environment::measured::{GivenUnits, HeightUnit, PressureUnit, TemperatureUnit};
use crate::engine::environment::{
    parse_profile_text, prepare_environment, prepare_profiler_environment, MeanSource,
    MeasuredError, MeasuredProfile, MeasuredProfileJson, PrepareError, PrepareParams,
};
use crate::engine::models::case::{EnvironmentCase, MissionCase};

/// The balloon version a wind profiler's post takes its atmosphere from,
/// as the handler found it in the store.
#[derive(Debug, Clone)]
pub struct AtmosphereSource {
    /// The balloon version whose environment is used.
    pub version: i64,
    /// The version the post named (`None`: the launch's latest).
    pub requested: Option<i64>,
    /// The profiler version the named (or latest) version was, when it was
    /// one: its atmosphere is `version`'s, which is used instead (so that
    /// the winds outside the profiler's range are a balloon's, not an older
    /// profiler's).
    pub via_version: Option<i64>,
    /// The balloon's id.
    pub balloon_id: String,
    /// The balloon's release time (UTC), from the version's provenance.
    pub release_time: Option<String>,
    /// The mission the version was designed for.
    pub mission: Option<String>,
    /// The version's prepared environment.
    pub environment: EnvironmentCase,
    /// SHA-256 of the version's stored environment (its JSON text).
    pub environment_sha256: String,
    /// SHA-256 of the version's Chi Table CSV.
    pub chi_table_sha256: String,
}

impl AtmosphereSource {
    /// What the provenance records of it.
    pub fn provenance(&self) -> Value {
        json!({
            "version": self.version,
            "requested": self.requested.map_or(json!("latest"), |v| json!(v)),
            "via_version": self.via_version,
            "balloon_id": self.balloon_id,
            "release_time": self.release_time,
            "chi_table_sha256": self.chi_table_sha256,
            "environment_sha256": self.environment_sha256,
        })
    }
}

/// Which form the profile came in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProfileKind {
    /// JSON levels.
    Levels,
    /// Sounding text.
    Sounding,
}

impl ProfileKind {
    /// The request field it came in.
    pub fn field(self) -> &'static str {
        match self {
            ProfileKind::Levels => "profile",
            ProfileKind::Sounding => "sounding",
        }
    }

    /// What the provenance calls it.
    pub fn name(self) -> &'static str {
        match self {
            ProfileKind::Levels => "json_levels",
            ProfileKind::Sounding => "sounding_text",
        }
    }
}

/// A parsed, checked measured profile.
#[derive(Debug, Clone)]
pub struct ProfileInput {
    /// Where it came from.
    pub kind: ProfileKind,
    /// The profile.
    pub measured: MeasuredProfile,
}

/// The JSON body's name for the engine's field `field` of a level given in
/// `units`: the engine's checks after parsing (the profiler's, the merge's)
/// name its SI fields (`height_m`), which no body spells. Wind fields are
/// left as they are: a body gives either components (the engine's names)
/// or a speed and direction, which the units alone do not tell apart.
fn body_field<'a>(field: &'a str, units: Option<&GivenUnits>) -> &'a str {
    match (field, units) {
        ("height_m", Some(u)) if u.height == HeightUnit::Ft => "altitude_ft",
        ("height_m", _) => "altitude_m",
        ("pressure_pa", Some(u)) if u.pressure == PressureUnit::HPa => "pressure_hpa",
        ("temperature_k", Some(u)) if u.temperature == TemperatureUnit::C => "temperature_c",
        _ => field,
    }
}

/// A measured-profile error as a request error under `field`; `profile`
/// (when parsed) tells how each level was given, so a level's field is
/// named as the body sent it.
fn measured_error(
    kind: ProfileKind,
    e: &MeasuredError,
    profile: Option<&MeasuredProfile>,
) -> AppError {
    let root = kind.field();
    let field = match (kind, e) {
        (_, MeasuredError::Json { path, .. }) if !path.is_empty() => format!("{root}.{path}"),
        (ProfileKind::Levels, MeasuredError::Level { level, field, .. }) => {
            let units = profile
                .and_then(|p| p.origin.iter().find(|o| o.index == *level))
                .map(|o| &o.units);
            format!("{root}.levels[{level}].{}", body_field(field, units))
        }
        (
            ProfileKind::Levels,
            MeasuredError::TooFewCompleteLevels { .. } | MeasuredError::TooFewWindLevels { .. },
        ) => {
            format!("{root}.levels")
        }
        _ => root.to_string(),
    };
    AppError::invalid(field, e.to_string())
}

impl ProfileInput {
    /// Exactly one of a post's `profile` and `sounding`, parsed and
    /// checked (the sounding's format told from its content; `pick` names
    /// one sounding of a multi-sounding document), with at least
    /// `min_levels` complete levels, or, for a profile that gives winds
    /// only (a wind profiler's), `min_levels` levels with wind.
    pub fn of(
        profile: Option<&MeasuredProfileJson>,
        sounding: Option<&str>,
        pick: Option<&str>,
        min_levels: usize,
    ) -> Result<ProfileInput, AppError> {
        if pick.is_some() && sounding.is_none() {
            return Err(AppError::invalid(
                "sounding_pick",
                "only with `sounding` (it names one sounding of a multi-sounding document)",
            ));
        }
        let (kind, parsed) =
            match (profile, sounding) {
                (Some(p), None) => (ProfileKind::Levels, p.to_profile()),
                (None, Some(s)) => (ProfileKind::Sounding, parse_profile_text(s, pick)),
                (Some(_), Some(_)) => {
                    return Err(AppError::invalid(
                        "sounding",
                        "give the profile either as JSON levels (`profile`) or as sounding text (`sounding`), not both",
                    ))
                }
                (None, None) => return Err(AppError::invalid(
                    "profile",
                    "missing: give the measured profile as JSON levels (`profile`) or as sounding text (`sounding`)",
                )),
            };
        let measured = parsed.map_err(|e| measured_error(kind, &e, None))?;
        let field = match kind {
            ProfileKind::Levels => "profile.levels",
            ProfileKind::Sounding => "sounding",
        };
        if measured.is_wind_only() {
            let winds = measured.wind_level_count();
            if winds < min_levels {
                return Err(AppError::invalid(
                    field,
                    format!(
                        "{winds} level(s) with wind in a profile that gives winds only (a wind \
                         profiler's); at least {min_levels} required"
                    ),
                ));
            }
            return Ok(ProfileInput { kind, measured });
        }
        let complete = measured.complete_level_count();
        if complete < min_levels {
            return Err(AppError::invalid(
                field,
                format!(
                    "{complete} complete level(s) (height, pressure, temperature and wind); at least {min_levels} required"
                ),
            ));
        }
        Ok(ProfileInput { kind, measured })
    }

    /// The prepared environment on `mission` (its month's mean, blend
    /// fraction, band and geoid undulation), with the balloon's id and
    /// release time in its provenance.
    pub fn prepare(
        &self,
        mission: &MissionCase,
        pmbt_f: f64,
        balloon_id: &str,
        release_time_utc: &str,
    ) -> Result<EnvironmentCase, AppError> {
        let mean = MeanSource::from_mission(mission);
        let params = PrepareParams::from_mission(mission);
        let mut env = prepare_environment(&self.measured, &mean, &params, pmbt_f)
            .map_err(|e| self.prepare_error(&e))?;
        let mut prov = match env.provenance.take() {
            Some(Value::Object(m)) => m,
            Some(other) => {
                let mut m = serde_json::Map::new();
                m.insert("prepared".into(), other);
                m
            }
            None => serde_json::Map::new(),
        };
        prov.insert("balloon_id".into(), json!(balloon_id));
        prov.insert("release_time".into(), json!(release_time_utc));
        prov.insert("profile_field".into(), json!(self.kind.field()));
        env.provenance = Some(Value::Object(prov));
        Ok(env)
    }

    /// The environment of a wind profiler's winds (this profile, which
    /// gives winds only) on the environment of `source`'s balloon version
    /// (`engine::environment::profiler`), with the mission's N_g, blend
    /// fraction and band; its provenance records the profiler's id and
    /// time and the version.
    pub fn prepare_profiler(
        &self,
        mission: &MissionCase,
        pmbt_f: f64,
        profiler_id: &str,
        scan_time_utc: &str,
        source: &AtmosphereSource,
    ) -> Result<EnvironmentCase, AppError> {
        let mean = MeanSource::from_mission(mission);
        let params = PrepareParams::from_mission(mission);
        let mut env = prepare_profiler_environment(
            &self.measured,
            &source.environment,
            &mean,
            &params,
            pmbt_f,
        )
        .map_err(|e| self.prepare_error(&e))?;
        if let Some(Value::Object(prov)) = &mut env.provenance {
            prov.insert("profiler_id".into(), json!(profiler_id));
            prov.insert("scan_time".into(), json!(scan_time_utc));
            prov.insert("profile_field".into(), json!(self.kind.field()));
            prov.insert("atmosphere_from".into(), source.provenance());
        }
        Ok(env)
    }

    fn prepare_error(&self, e: &PrepareError) -> AppError {
        match e {
            PrepareError::WindOnly => AppError::invalid(
                "atmosphere_from",
                format!("missing: {e}; name its version with atmosphere_from {{\"version\": N}}"),
            ),
            PrepareError::Merged(_) => AppError::invalid(self.kind.field(), e.to_string()),
            // The stored version's environment is unusable: a store defect.
            PrepareError::BalloonEnvironment(_) => {
                AppError::internal(anyhow::anyhow!("stored environment unusable: {e}"))
            }
            PrepareError::Measured(m) => measured_error(self.kind, m, Some(&self.measured)),
            PrepareError::Param { field, rule } => {
                let field = match *field {
                    "mission.wind_blend_fraction" => "blend_fraction",
                    "pmbt_f" => "pmbt_f",
                    other => other,
                };
                AppError::invalid(field, rule.clone())
            }
            PrepareError::MeanCoverage { .. } => {
                AppError::invalid(self.kind.field(), e.to_string())
            }
            PrepareError::Output(c) => AppError::from_case("environment", c),
            // The mission's own mean profile is bad: a configuration defect.
            PrepareError::MeanProfile(_) | PrepareError::MeanTable(_) => {
                AppError::internal(anyhow::anyhow!("mission mean profile unusable: {e}"))
            }
        }
    }
}
