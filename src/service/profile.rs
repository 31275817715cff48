//! The measured profile of a post — JSON levels (`profile`) or sounding
//! text (`sounding`) — and the prepared environment it becomes, by the
//! engine's environment module (MODEL.md §11). This module only maps the
//! engine's errors to request fields. It takes the post's two fields, not
//! the post: [`super::request`] depends on it, never the reverse.

use serde_json::{json, Value};

use super::error::AppError;
use crate::engine::environment::{
    parse_profile_text, prepare_environment, MeanSource, MeasuredError, MeasuredProfile,
    MeasuredProfileJson, PrepareError, PrepareParams,
};
use crate::engine::models::case::{EnvironmentCase, MissionCase};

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

/// A measured-profile error as a request error under `field`.
fn measured_error(kind: ProfileKind, e: &MeasuredError) -> AppError {
    let root = kind.field();
    let field = match (kind, e) {
        (_, MeasuredError::Json { path, .. }) if !path.is_empty() => format!("{root}.{path}"),
        (ProfileKind::Levels, MeasuredError::Level { level, field, .. }) => {
            format!("{root}.levels[{level}].{field}")
        }
        (ProfileKind::Levels, MeasuredError::TooFewCompleteLevels { .. }) => {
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
    /// `min_levels` complete levels.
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
        let measured = parsed.map_err(|e| measured_error(kind, &e))?;
        let complete = measured.complete_level_count();
        if complete < min_levels {
            let field = match kind {
                ProfileKind::Levels => "profile.levels",
                ProfileKind::Sounding => "sounding",
            };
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

    fn prepare_error(&self, e: &PrepareError) -> AppError {
        match e {
            PrepareError::Measured(m) => measured_error(self.kind, m),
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
